"""Real URDFs from the full example-robot-data package (optional extra ``robots``).

Skipped unless the package's robot folder is found: ``$AEROGS_ERD_ROBOTS``, or the wheel's
install location ``<prefix>/cmeel.prefix/share/example-robot-data/robots``.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest

from aerogs_cli.airframe.urdf import UrdfAirframe
from aerogs_cli.core.config import AirframeConfig, RotorConfig
from aerogs_cli.core.errors import InputError

from .conftest import ROOT


def _robots() -> Path | None:
    env = os.environ.get("AEROGS_ERD_ROBOTS")
    for p in ([Path(env)] if env else []) + [Path(sys.prefix) / "cmeel.prefix/share/example-robot-data/robots"]:
        if (p / "borinot_description").is_dir():
            return p
    return None


ROBOTS = _robots()
pytestmark = pytest.mark.skipif(ROBOTS is None, reason="example-robot-data is not installed (pip install '.[robots]' "
                                                       "or set AEROGS_ERD_ROBOTS to its robots folder)")  # fmt: skip

QUAD = [(0.13, -0.22, "ccw"), (-0.13, 0.2, "ccw"), (0.13, 0.22, "cw"), (-0.13, -0.2, "cw")]


def _rotors(frames=None):
    return tuple(
        RotorConfig(name=f"r{i}", spin=s, k=0.016, thrust_max=15.0,
                    **({"frame": frames[i]} if frames else {"position": (x, y, 0.023)}))
        for i, (x, y, s) in enumerate(QUAD)
    )  # fmt: skip


def test_published_borinot_equals_the_shipped_copy():
    """The shipped URDF (visuals removed) has the published dynamics exactly."""
    from .test_airframe_urdf import borinot

    shipped = borinot()
    cfg = shipped.config.model_copy(update={"urdf": str(ROBOTS / "borinot_description/urdf/borinot_flying_arm_2.urdf")})
    published = UrdfAirframe(cfg)
    q = np.random.default_rng(0).normal(size=(20, 6))
    np.testing.assert_array_equal(published.mass_matrix(q, np.zeros(4)), shipped.mass_matrix(q, np.zeros(4)))


def test_iris_rotor_joints_are_a_trap_that_is_refused_then_locked():
    path = str(ROBOTS / "iris_description/robots/iris.urdf")
    with pytest.raises(InputError, match="looks like a rotor"):
        UrdfAirframe(AirframeConfig(kind="urdf", urdf=path, grasp_frame="iris__base_link", rotors=_rotors()))
    af = UrdfAirframe(AirframeConfig(kind="urdf", urdf=path, grasp_frame="iris__base_link",
                                     rotors=_rotors([f"iris__rotor_{i}" for i in range(4)])))  # fmt: skip
    assert af.n == 4 and len(af.locked_joints) == 4
    np.testing.assert_allclose(af.rotors.position[:, 2], 0.023)
    assert af.hover().feasible


def test_hector_base_alone():
    af = UrdfAirframe(AirframeConfig(kind="urdf", urdf=str(ROBOTS / "hector_description/robots/quadrotor_base.urdf"),
                                     grasp_frame="base_link", rotors=_rotors()))  # fmt: skip
    assert af.n == 4 and af.total_mass() == pytest.approx(1.477)


def test_hextilt_arm_has_five_joints():
    path = str(ROBOTS / "hextilt_description/urdf/hextilt_flying_arm_5.urdf")
    af = UrdfAirframe(AirframeConfig(kind="urdf", urdf=path, grasp_frame="flying_arm_5__gripper", rotors=_rotors()))
    assert af.n == 9
