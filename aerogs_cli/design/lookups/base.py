"""What a scheduler lookup is: the key it searches and the points it searches.

A lookup (:class:`LookupKind`) answers, for the scheduler, two questions:

- the *key* of a raw schedule vector: the columns the distance is measured in, before
  each is scaled to [0, 1] by its range and weighted (:meth:`LookupKind.key`), and, for
  the C law, where each key column comes from (:attr:`LookupKind.c_sources`, an index
  into the C law's 19 key sources: the 12 schedule variables, the payload's central
  inertias 12-14 and the square roots of the payload mass and inertias 15-18);
- whether the points searched are the clusters' schedule centroids (their index is the
  answer) or the training samples (their labels vote: the first ``k`` distinct
  clusters among the nearest samples, each at its nearest sample's distance),
  :attr:`LookupKind.searches`.

:class:`~aerogs_cli.design.scheduler.ScheduleLookup` and the C tables
(:mod:`aerogs_cli.flight.lookup`) read these and nothing else, so a new lookup is one
module of this package calling :func:`register` plus its test.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...core.registry import LOOKUPS

__all__ = ["LookupKind", "register", "lookup_kind", "SEARCHES"]

#: What a lookup can search: the schedule centroids or the training samples' vote.
SEARCHES = ("centroids", "samples")


@dataclass(frozen=True)
class LookupKind:
    """One scheduler lookup.

    Attributes
    ----------
    name : str
        The config's ``scheduler.lookup`` value.
    searches : {"centroids", "samples"}
    c_sources : tuple of (int or None), length 12
        Per schedule slot, the C law's key source of that key column (None: the column
        is zero for this lookup, e.g. velocities of the ``dynamics`` key).
    own_range : bool
        The key columns are scaled by the training keys' own range (a key other than the
        schedule vector), not by the sampled schedule range.
    doc : str
        One line for messages and docs.
    """

    name: str
    searches: str
    c_sources: tuple
    own_range: bool = False
    doc: str = ""

    def __post_init__(self):
        if self.searches not in SEARCHES:
            raise ValueError(f"lookup {self.name!r}: searches must be one of {SEARCHES}, got {self.searches!r}")
        if self.own_range and not self.needs_samples:
            raise ValueError(f"lookup {self.name!r}: only a samples lookup has training keys to take a range from")
        if len(self.c_sources) != 12:
            raise ValueError(f"lookup {self.name!r}: c_sources needs one entry per schedule slot (12)")

    @property
    def needs_samples(self) -> bool:
        """Whether the lookup needs the training schedule and labels."""
        return self.searches == "samples"

    def sources(self, width: int) -> tuple:
        """:attr:`c_sources` for a schedule of ``width = 2 n`` variables.

        :attr:`c_sources` is written for the paper's layout (n = 6: two joints, six
        velocities, the payload; sources 12-14 the central inertias, 15-18 their square
        roots and the mass's).  At any n, every joint slot takes the rule of the paper's
        joint slots and every velocity slot that of its velocity slots (their own schedule
        variable, or None), the payload slots theirs; sources past the schedule move with
        it (``2 n + (s - 12)``).
        """
        c, n = self.c_sources, width // 2
        m = n - 4
        if width == 12:
            return tuple(c)

        def moved(slot, paper_slot):
            s = c[paper_slot]
            if s is None:
                return None
            if paper_slot < 8:  # a joint or velocity slot reads its own variable, or nothing
                if s != paper_slot:
                    raise ValueError(f"lookup {self.name!r}: slot {paper_slot} reads source {s}; only its own "
                                     "variable or none has a meaning at another n")  # fmt: skip
                return slot
            return width - 4 + (s - 8) if s < 12 else width + (s - 12)

        out = [moved(j, 0 if j < m else 2) for j in range(width - 4)]
        return tuple(out + [moved(width - 4 + i, 8 + i) for i in range(4)])

    def key(self, schedule: np.ndarray) -> np.ndarray:
        """Raw schedule vectors (n, 12) -> raw key (n, 12); the identity by default."""
        return np.atleast_2d(np.asarray(schedule, float))


def register(kind: LookupKind) -> LookupKind:
    """Add ``kind`` to :data:`~aerogs_cli.core.registry.LOOKUPS` (a taken name is refused)."""
    return LOOKUPS.register(kind.name, kind)


def lookup_kind(name: str, error=None) -> LookupKind:
    """The registered lookup ``name`` (``error``: the exception type for an unknown one)."""
    from ...core.errors import InputError

    return LOOKUPS.lookup(name, error or InputError)
