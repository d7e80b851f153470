"""The value types every section uses (strict numbers, bounded ranges) and the section base."""

from __future__ import annotations

from typing import Annotated

from pydantic import AllowInfNan, BaseModel, ConfigDict, Field, Strict

__all__ = ["Real", "Whole", "Flag", "Text", "Pos", "NonNeg", "Seed", "Jobs", "Mass", "Length", "Coord", "Seconds", "Section"]


# Every number of a config is checked at load: a float must be a finite number (TOML's
# ``inf`` and ``nan`` are refused) and an int a whole number (``"24"``, ``24.0`` and
# ``true`` are refused: strict mode); each field also has a physical range.
Real = Annotated[float, Strict(), AllowInfNan(False)]
Whole = Annotated[int, Strict()]
Flag = Annotated[bool, Strict()]
Text = Annotated[str, Strict()]
Pos = Annotated[Real, Field(gt=0)]
NonNeg = Annotated[Real, Field(ge=0)]
Seed = Annotated[Whole, Field(ge=0, le=2**32 - 1)]
Jobs = Annotated[Whole, Field(ge=1, le=256)]
#: kg, m, kg m^2, N (a generous physical range for a multirotor with an arm)
Mass = Annotated[Pos, Field(le=1e3)]
Length = Annotated[Pos, Field(le=100.0)]
Coord = Annotated[Real, Field(ge=-1e3, le=1e3)]  # a position (m) or an angle (rad)
Seconds = Annotated[NonNeg, Field(le=1e6)]


class Section(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")
