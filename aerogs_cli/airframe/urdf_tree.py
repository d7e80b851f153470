"""Reading a URDF file as a kinematic tree, with the checks a bad airframe fails.

Every check raises :class:`~aerogs_cli.errors.InputError` with one line naming the
file and the offending link or joint: the file does not exist or is not URDF XML; a
link has two parents (a closed chain) or the links do not form one tree; a floating
(or planar) joint inside the tree; a moving link with no ``<inertial>``; a negative
mass, or a zero mass on the base (its root link and the links fixed to it) or on a link
moved by an arm joint.

The URDF's own floating joint from a massless root link (``world`` -- floating --
``base``) is accepted and dropped: aerogs adds the root joint itself.  Visual and
collision elements are dropped before the text is given to Pinocchio (no mesh is read).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from ..core.errors import InputError

__all__ = ["UrdfTree", "read_urdf"]

MOVABLE = ("revolute", "continuous", "prismatic")


@dataclass(frozen=True)
class UrdfTree:
    """The tree of a URDF.

    Attributes
    ----------
    path : Path
    xml : str
        The cleaned URDF text (no visual/collision, no root floating joint).
    root : str
        The base link.
    joints : dict of str to (type, parent, child)
        In document order.
    masses : dict of str to float or None
        Each link's mass (None: no ``<inertial>``).
    """

    path: Path
    xml: str
    root: str
    joints: dict
    masses: dict

    def movable(self) -> list[str]:
        """Joints of a movable type, in document order."""
        return [j for j, (t, _, _) in self.joints.items() if t in MOVABLE]

    def child_of(self, joint: str) -> str:
        return self.joints[joint][2]


def _fail(path: Path, msg: str) -> InputError:
    return InputError(f"airframe {path}: {msg}")


def read_urdf(path) -> UrdfTree:
    """Parse and check a URDF file (module docstring); returns its :class:`UrdfTree`."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"airframe URDF not found: {path} (airframe.urdf is relative to the config file's folder)")
    try:
        root_el = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise _fail(path, f"not valid XML ({exc})") from None
    except OSError as exc:
        raise _fail(path, f"cannot read ({exc.strerror})") from None
    if root_el.tag != "robot":
        raise _fail(path, f"not a URDF (root element <{root_el.tag}>, expected <robot>)")
    masses: dict[str, float | None] = {}
    for link in root_el.findall("link"):
        name = link.get("name")
        if not name:
            raise _fail(path, "a <link> has no name")
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                link.remove(el)
        inertial = link.find("inertial")
        if inertial is None:
            masses[name] = None
            continue
        m = inertial.find("mass")
        try:
            masses[name] = float(m.get("value")) if m is not None else None
        except (TypeError, ValueError):
            raise _fail(path, f"link {name!r}: mass is not a number") from None
        if inertial.find("inertia") is None:
            masses[name] = None
    joints: dict[str, tuple[str, str, str]] = {}
    parent_of: dict[str, str] = {}
    for j in root_el.findall("joint"):
        name, kind = j.get("name"), j.get("type")
        par, chi = j.find("parent"), j.find("child")
        if not name or par is None or chi is None:
            raise _fail(path, f"joint {name!r} lacks a name, parent or child")
        p, c = par.get("link"), chi.get("link")
        for link in (p, c):
            if link not in masses:
                raise _fail(path, f"joint {name!r} names the link {link!r}, which is not defined")
        if c in parent_of:
            raise _fail(path, f"closed chain: link {c!r} is the child of both {parent_of[c]!r} and {name!r}")
        parent_of[c] = name
        joints[name] = (kind, p, c)
    roots = [link for link in masses if link not in parent_of]
    if len(roots) != 1:
        known = {"link", "joint", "material", "gazebo", "transmission"}
        odd = sorted({el.tag for el in root_el if isinstance(el.tag, str) and el.tag not in known})
        hint = (f"; the top level holds <{'>, <'.join(odd)}>: a xacro macro call left unexpanded?"
                " (xacro 2 expands only calls written <xacro:name .../>)") if odd else ""
        raise _fail(path, f"the links do not form one tree (roots: {', '.join(roots) or 'none, a loop'}){hint}")
    root = roots[0]
    # the URDF's own floating root joint from a massless link: drop both, aerogs adds the root
    first = [j for j, (_, p, _) in joints.items() if p == root]
    if len(first) == 1 and joints[first[0]][0] == "floating" and not masses.get(root):
        jname = first[0]
        root_el.remove(next(e for e in root_el.findall("joint") if e.get("name") == jname))
        root_el.remove(next(e for e in root_el.findall("link") if e.get("name") == root))
        root = joints.pop(jname)[2]
        masses = {k: v for k, v in masses.items() if k != roots[0]}
    for jname, (kind, _, _) in joints.items():
        if kind in ("floating", "planar"):
            raise _fail(path, f"joint {jname!r} is {kind} inside the tree (only the root may float)")
        if kind not in MOVABLE + ("fixed",):
            raise _fail(path, f"joint {jname!r} has the unknown type {kind!r}")
    for link, m in masses.items():
        if m is not None and m < 0:
            raise _fail(path, f"link {link!r} has a negative mass ({m:g} kg)")
    # the base body: the root link and every link fixed to it (a massless root link with
    # its mass on a fixed child, base_link -- fixed -- base_link_inertia, is common)
    body, stack = [], [root]
    while stack:
        link = stack.pop()
        body.append(link)
        stack.extend(c for (t, p, c) in joints.values() if p == link and t == "fixed")
    if sum(masses[link] or 0.0 for link in body) <= 0:
        what = "no <inertial> (mass and inertia)" if all(masses[x] is None for x in body) else "zero mass"
        raise _fail(path, f"base link {root!r} and the links fixed to it have {what}: give the base its <inertial>")
    return UrdfTree(path=path, xml=ET.tostring(root_el, encoding="unicode"), root=root, joints=joints, masses=masses)


def subtree_links(tree: UrdfTree, joint: str, locked: set[str]) -> list[str]:
    """Links moved by ``joint``: its child and every link below through any joint."""
    out, stack = [], [tree.child_of(joint)]
    while stack:
        link = stack.pop()
        out.append(link)
        stack.extend(c for (_, p, c) in tree.joints.values() if p == link)
    return out


def check_arm_inertia(tree: UrdfTree, arm: list[str]) -> None:
    """Every arm joint moves some mass, and the link it moves declares its inertia."""
    for j in arm:
        child = tree.child_of(j)
        if tree.masses.get(child) is None:
            raise _fail(tree.path, f"link {child!r} (moved by joint {j!r}) has no <inertial> (mass and inertia)")
        total = sum(tree.masses.get(x) or 0.0 for x in subtree_links(tree, j, set()))
        if total <= 0:
            raise _fail(tree.path, f"joint {j!r} moves zero mass (link {child!r} and below)")
