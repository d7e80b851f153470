"""``aerogs airframe -c CONFIG``: the report, and the bad-airframe table (each case one
line on stderr, exit 2)."""

from __future__ import annotations

import re
import shutil

import pytest
from typer.testing import CliRunner

from aerogs_cli.cli import app

from .conftest import ROOT

AIRFRAMES = ROOT / "configs" / "airframes"
ENV = {"COLUMNS": "400", "TERM": "xterm"}

BODY = """
  <link name="body"><inertial><origin xyz="0 0 0"/><mass value="{mass}"/>
    <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.03"/></inertial></link>
"""
ARM = """
  <link name="arm"><inertial><origin xyz="0 0 -0.1"/><mass value="0.2"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.0001"/></inertial></link>
  <joint name="j1" type="revolute"><origin xyz="0 0 -0.05"/><parent link="body"/><child link="arm"/>
    <axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="2" velocity="10"/></joint>
  <link name="tool"/>
  <joint name="jt" type="fixed"><origin xyz="0 0 -0.2"/><parent link="arm"/><child link="tool"/></joint>
"""


def urdf(body=BODY.format(mass=1.5), arm=ARM, extra="") -> str:
    return f'<?xml version="1.0"?>\n<robot name="t">{body}{arm}{extra}\n</robot>\n'


def rotors(thrust_max=10.0, tilt=None) -> str:
    rows = []
    for i, (x, y, s) in enumerate([(0.2, 0.2, "ccw"), (-0.2, 0.2, "cw"), (-0.2, -0.2, "ccw"), (0.2, -0.2, "cw")]):
        axis = f", axis = {tilt}" if tilt and i == 2 else ""
        rows.append(f'  {{ name = "r{i}", position = [{x}, {y}, 0.0], spin = "{s}", k = 0.02, thrust_max = {thrust_max}{axis} }},')
    return "rotors = [\n" + "\n".join(rows) + "\n]\n"


def config(urdf_name="v.urdf", grasp="tool", rotor_text=None, extra="") -> str:
    return (f'[airframe]\nkind = "urdf"\nurdf = "{urdf_name}"\ngrasp_frame = "{grasp}"\n{extra}'
            f'{rotors() if rotor_text is None else rotor_text}\n[simulate]\nengine = "python"\n')  # fmt: skip


def run(tmp_path, cfg_text, urdf_text=None):
    if urdf_text is not None:
        (tmp_path / "v.urdf").write_text(urdf_text)
    (tmp_path / "c.toml").write_text(cfg_text)
    return CliRunner().invoke(app, ["airframe", "-c", str(tmp_path / "c.toml")], env=ENV)


def test_good_airframe_report(tmp_path):
    res = run(tmp_path, config(), urdf())
    assert res.exit_code == 0, res.output
    assert "n = 5 degrees of freedom" in res.output and "total mass 1.7 kg" in res.output
    assert "allocation rank 4 of 4" in res.output and "hover feasible" in res.output
    # hover thrust per rotor: 1.7 kg * 9.81 / 4 with the arm hanging under the centre
    assert len(re.findall(r"4\.169", res.output)) == 4


def test_base_mass_on_a_fixed_child_link(tmp_path):
    """A massless root link whose mass sits on a link fixed to it (RotorS's base_link --
    fixed -- base_link_inertia) is the base body: same report as the mass on the root."""
    moved = ('<link name="body"/><joint name="bi" type="fixed"><origin xyz="0 0 0"/><parent link="body"/>'
             '<child link="inertia"/></joint>' + BODY.format(mass=1.5).replace('name="body"', 'name="inertia"'))
    direct = run(tmp_path, config(), urdf())
    res = run(tmp_path, config(), urdf(body=moved))
    assert res.exit_code == 0, res.output
    assert "total mass 1.7 kg" in res.output and len(re.findall(r"4\.169", res.output)) == 4
    assert res.output.splitlines()[0] == direct.output.splitlines()[0]


def test_borinot_report():
    res = CliRunner().invoke(app, ["airframe", "-c", str(ROOT / "configs" / "borinot.toml")], env=ENV)
    assert res.exit_code == 0, res.output
    assert "total mass 2.9105 kg" in res.output and "rotor5" in res.output and "rank 4 of 4" in res.output


def test_firefly_report():
    """configs/firefly.toml (RotorS's AscTec Firefly): six rotors from the URDF's rotor links,
    their continuous joints locked, so n = 4; 1.53 kg hovers at 1.53 * 9.81 / 6 N a rotor."""
    res = CliRunner().invoke(app, ["airframe", "-c", str(ROOT / "configs" / "firefly.toml")], env=ENV)
    assert res.exit_code == 0, res.output
    assert "n = 4 degrees of freedom" in res.output and "total mass 1.53 kg" in res.output
    assert len(re.findall(r"2\.502 ", res.output)) == 6 and "rank 4 of 4" in res.output and "hover feasible" in res.output
    assert "-0.1862" in res.output and "0.037" in res.output  # rotor positions from the tree


def test_dji_m100_report():
    """configs/dji_m100.toml: the gimbal's roll and pitch are the arm, its yaw is locked, the
    four rotor joints are locked by the rotor frames; 2.715 kg in all."""
    res = CliRunner().invoke(app, ["airframe", "-c", str(ROOT / "configs" / "dji_m100.toml")], env=ENV)
    assert res.exit_code == 0, res.output
    assert "n = 6 degrees of freedom" in res.output and "total mass 2.715 kg" in res.output
    assert "gimbal_roll_joint" in res.output and "gimbal_pitch_joint" in res.output and "gimbal_yaw_joint" not in res.output
    assert res.output.count("12.98") == 4 and "rank 4 of 4" in res.output and "hover feasible" in res.output


def test_report_in_a_log_keeps_every_number():
    """Not a terminal (a log, a pipe) at 80 columns: the rotor table is not squeezed into
    "0.18..." cells; round-off in the centre of mass prints as 0."""
    res = CliRunner().invoke(app, ["airframe", "-c", str(ROOT / "configs" / "firefly.toml")], env={"COLUMNS": "80"})
    assert res.exit_code == 0, res.output
    assert "…" not in res.output and "front_right" in res.output and res.output.count("58.3 %") == 6
    assert "centre of mass [0, 0, 0.0007255] m" in res.output


CASES = {
    "missing file": (config(urdf_name="nowhere.urdf"), None, "nowhere.urdf (airframe.urdf is relative to the config file's folder)"),
    "not XML": (config(), "<robot><link name='a'>", "not valid XML"),
    "not a URDF": (config(), "<?xml version='1.0'?><sdf/>", "not a URDF"),
    "missing inertia": (config(), urdf(arm=ARM.replace('<inertial><origin xyz="0 0 -0.1"/><mass value="0.2"/>\n'
                                                       '    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.0001"/></inertial>', "")),
                        "link 'arm' (moved by joint 'j1') has no <inertial>"),
    "zero mass": (config(), urdf(body=BODY.format(mass=0.0)), "base link 'body' and the links fixed to it have zero mass"),
    "massless base body": (config(), urdf(body='<link name="body"/><link name="frame"/><joint name="bf" type="fixed">'
                                              '<parent link="body"/><child link="frame"/></joint>'),
                           "base link 'body' and the links fixed to it have no <inertial>"),
    "negative mass": (config(), urdf(arm=ARM.replace('mass value="0.2"', 'mass value="-0.2"')), "negative mass"),
    "closed chain": (config(), urdf(extra='<joint name="loop" type="fixed"><parent link="body"/><child link="tool"/></joint>'),
                     "closed chain: link 'tool'"),
    "floating joint inside": (config(), urdf(extra='<link name="m"><inertial><mass value="0.1"/><inertia ixx="1e-4" ixy="0" ixz="0" '
                                               'iyy="1e-4" iyz="0" izz="1e-4"/></inertial></link><joint name="fl" type="floating">'
                                               '<parent link="arm"/><child link="m"/></joint>'),
                              "joint 'fl' is floating inside the tree"),
    "unexpanded xacro macro": (config(), urdf(arm=ARM.replace('<joint name="j1" type="revolute">', '<gimbal_joint name="j1" type="revolute">')
                                                .replace('velocity="10"/></joint>', 'velocity="10"/></gimbal_joint>')),
                               "the top level holds <gimbal_joint>: a xacro macro call left unexpanded?"),
    "grasp frame missing": (config(grasp="hand"), urdf(), "grasp frame 'hand' does not exist"),
    "cannot hover": (config(rotor_text=rotors(thrust_max=3.0)), urdf(), "cannot hover the vehicle"),
    "tilted rotor": (config(rotor_text=rotors(tilt="[0.0, 0.3, 0.95]")), urdf(), "rotor 'r2' is tilted"),
    "rotor-like joint": (config(), urdf(extra='<link name="prop0"><inertial><mass value="0.01"/><inertia ixx="1e-6" ixy="0" ixz="0" '
                                            'iyy="1e-6" iyz="0" izz="1e-6"/></inertial></link><joint name="jp" type="continuous">'
                                            '<parent link="body"/><child link="prop0"/><axis xyz="0 0 1"/></joint>'),
                         "looks like a rotor"),
    "unknown joint": (config(extra='joints = ["j9"]\n'), urdf(), "no joint named 'j9'"),
    "misspelt rotor key": (config(rotor_text=rotors().replace("thrust_max", "thrustmax", 1)), urdf(),
                           "airframe.rotors[0].thrustmax: unknown key (did you mean thrust_max?)"),
    "paper with urdf keys": ('[airframe]\ngrasp_frame = "tool"\n', None, "only for kind"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_bad_airframe_is_one_line_exit_2(tmp_path, case):
    cfg_text, urdf_text, message = CASES[case]
    res = run(tmp_path, cfg_text, urdf_text)
    assert res.exit_code == 2, (case, res.output)
    out = res.output.strip()
    assert "Traceback" not in out and len(out.splitlines()) == 1, out
    assert message in out, out


def test_rotors_from_urdf_frames_lock_rotor_joints(tmp_path):
    """Rotors named by URDF links: their joints are locked, the positions come from the tree."""
    extra = "".join(
        f'<link name="rotor_{i}"><inertial><mass value="0.01"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" '
        f'izz="1e-6"/></inertial></link><joint name="jr{i}" type="continuous"><origin xyz="{x} {y} 0.03"/>'
        f'<parent link="body"/><child link="rotor_{i}"/><axis xyz="0 0 1"/></joint>'
        for i, (x, y) in enumerate([(0.2, 0.2), (-0.2, 0.2), (-0.2, -0.2), (0.2, -0.2)])
    )
    rot = "rotors = [\n" + "\n".join(
        f'  {{ name = "r{i}", frame = "rotor_{i}", spin = "{s}", k = 0.02, thrust_max = 10.0 }},'
        for i, s in enumerate(["ccw", "cw", "ccw", "cw"])
    ) + "\n]\n"
    res = run(tmp_path, config(rotor_text=rot), urdf(extra=extra))
    assert res.exit_code == 0, res.output
    assert "n = 5 degrees of freedom" in res.output  # the four continuous rotor joints are not DOFs
    assert res.output.count("0.03 ") >= 4 or res.output.count("0.03") >= 4


def test_misnamed_rotor_frame_is_named(tmp_path):
    """A rotor frame that is not in the URDF is the error, not the rotor joints it leaves unlocked."""
    text = (ROOT / "configs" / "firefly.toml").read_text().replace("firefly/rotor_3", "firefly/rotor_9")
    (tmp_path / "airframes").mkdir()
    shutil.copy(AIRFRAMES / "firefly.urdf", tmp_path / "airframes")
    (tmp_path / "c.toml").write_text(text)
    res = CliRunner().invoke(app, ["airframe", "-c", str(tmp_path / "c.toml")], env=ENV)
    assert res.exit_code == 2 and len(res.output.strip().splitlines()) == 1, res.output
    assert "rotor 'back_right': frame 'firefly/rotor_9' does not exist" in res.output


def test_urdf_path_is_relative_to_the_config(tmp_path):
    sub = tmp_path / "cfg"
    sub.mkdir()
    shutil.copy(AIRFRAMES / "borinot_flying_arm_2.urdf", sub / "b.urdf")
    text = (ROOT / "configs" / "borinot.toml").read_text().replace("airframes/borinot_flying_arm_2.urdf", "b.urdf")
    (sub / "c.toml").write_text(text)
    res = CliRunner().invoke(app, ["airframe", "-c", str(sub / "c.toml")], env=ENV)
    assert res.exit_code == 0, res.output


def test_five_dof_arm_is_described():
    # its design runs through every stage (docs/airframes.md); tests/test_arm_n.py runs a
    # smaller arm of the same URDF stage by stage
    cfg = ROOT / "configs" / "borinot-arm5.toml"
    res = CliRunner().invoke(app, ["airframe", "-c", str(cfg)], env=ENV)
    assert res.exit_code == 0, res.output
    assert "n = 9 degrees of freedom" in res.output and "flying_arm_5__j_link_4_link_5" in res.output
