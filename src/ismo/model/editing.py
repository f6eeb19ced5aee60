"""Model edits on the URDF: remove a tool, add a payload.

These implement :meth:`Robot.without_subtree` and :meth:`Robot.with_payload`.

A robot loaded from a URDF keeps the URDF text it was built from. An edit changes a copy
of that XML and builds a new :class:`~ismo.model.robot.Robot` from it with the same
locked joints (those that still exist), friction (restricted to the joints that remain)
and inertia checks, so the result is exactly the robot of a URDF edited by hand; the
original robot is not touched.

* **Removing a subtree** deletes a link, every link below it and every joint between
  them (for example ``panda_hand`` with both fingers: the bare arm with its flange).
* **Adding a payload** attaches a new link by a fixed joint to a frame (a link of the
  URDF), with ``<inertial>`` mass m [kg], centre of mass c [m] in the frame and inertia I
  [kg m²] about the centre of mass in the frame's axes, like Franka's end-effector load
  setting (mass, F_x_Cload, I_load).
"""

from __future__ import annotations

import copy
import math
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ismo.errors import InvalidParameterError, UnknownFrameError, UnsupportedModelError

if TYPE_CHECKING:
    from ismo.model.robot import Robot

__all__ = ["UrdfInfo", "add_payload", "check_payload", "rebuild", "remove_subtree"]

#: Relative tolerance of the symmetry check of a payload inertia [-].
_SYMMETRY_RTOL = 1e-9


@dataclass(frozen=True)
class UrdfInfo:
    """What a Robot loaded from a URDF remembers to be rebuilt after an edit.

    Attributes:
        xml: the URDF as parsed (UTF-8 bytes of the ``<robot>`` element).
        locked_joints: the joints locked at their neutral position.
        check_inertia: whether the inertia checks were on.
    """

    xml: bytes
    locked_joints: tuple[str, ...]
    check_inertia: bool

    def root(self) -> ET.Element:
        """Return a fresh parse of the URDF's ``<robot>`` element."""
        return ET.fromstring(self.xml)


def _links(root: ET.Element) -> list[str]:
    return [str(el.get("name")) for el in root.findall("link")]


def _root_links(root: ET.Element) -> list[str]:
    children = set()
    for j in root.findall("joint"):
        child = j.find("child")
        if child is not None:
            children.add(str(child.get("link")))
    return [name for name in _links(root) if name not in children]


def remove_subtree(root: ET.Element, link: str, source: str) -> tuple[ET.Element, set[str]]:
    """Return a copy of the URDF ``root`` without ``link`` and everything below it.

    Args:
        root: the ``<robot>`` element (not modified).
        link: the link to remove with its descendants.
        source: the robot's source, for messages.

    Returns:
        The edited copy and the names of the removed joints.

    Raises:
        UnknownFrameError: ``link`` is not a link of the URDF (the message lists them).
        UnsupportedModelError: ``link`` is the root link (nothing would be left).
    """
    links = _links(root)
    if link not in links:
        raise UnknownFrameError(link, links, source=f"{source} (links of the URDF)")
    if link in _root_links(root):
        raise UnsupportedModelError(
            f"{link!r} is the root link of {source}; removing it would remove the whole "
            "robot. Name the first link of the tool instead."
        )
    out = copy.deepcopy(root)
    joints = out.findall("joint")
    below: dict[str, list[tuple[ET.Element, str]]] = {}
    for j in joints:
        parent, child = j.find("parent"), j.find("child")
        if parent is None or child is None:
            continue
        below.setdefault(str(parent.get("link")), []).append((j, str(child.get("link"))))
    removed_links = {link}
    removed_joints: set[str] = set()
    stack = [link]
    while stack:
        for joint_el, child_link in below.get(stack.pop(), []):
            removed_joints.add(str(joint_el.get("name")))
            if child_link not in removed_links:
                removed_links.add(child_link)
                stack.append(child_link)
    for j in joints:
        child_el = j.find("child")
        if child_el is not None and child_el.get("link") == link:
            removed_joints.add(str(j.get("name")))
    for el in list(out):
        if (el.tag == "link" and el.get("name") in removed_links) or (
            el.tag == "joint" and el.get("name") in removed_joints
        ):
            out.remove(el)
    return out, removed_joints


def _vector3(what: str, value: Any, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float) if value is not None else np.zeros(3)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise InvalidParameterError(
            f"The payload's {what} must be 3 finite numbers [m], but got {value!r}.",
            name=name,
            value=value,
        )
    return arr


def check_payload(
    mass: Any,
    com: Any,
    inertia: Any,
    *,
    names: tuple[str, str, str] = ("mass", "com", "inertia"),
) -> tuple[float, np.ndarray, np.ndarray]:
    """Validate a payload: mass [kg] > 0, com (3,) [m], inertia 3×3 [kg m²] SPD or None.

    Args:
        mass: payload mass [kg].
        com: centre of mass in the frame [m], shape (3,), or None for the frame origin.
        inertia: inertia about the centre of mass [kg m²], 3×3 or the 6 URDF values, or
            None for a point mass.
        names: the three parameters' names as the user gave them, for the errors'
            ``name`` (keywords by default; the command line passes its flags).

    Returns:
        (mass, com, inertia) as floats and arrays; a None inertia is a point mass (zeros).

    Raises:
        InvalidParameterError: a non-positive or non-finite mass, a com that is not 3
            numbers, or an inertia that is not a symmetric positive-definite 3×3 matrix.
    """
    if isinstance(mass, bool) or not isinstance(mass, (int, float, np.floating)):
        raise InvalidParameterError(
            f"The payload mass must be a number [kg], but got {mass!r}.", name=names[0], value=mass
        )
    m = float(mass)
    if not (math.isfinite(m) and m > 0.0):
        raise InvalidParameterError(
            f"The payload mass must be > 0 [kg], but got {m!r}; to remove a tool use "
            "without_subtree (--remove-subtree) instead of a negative mass.",
            name=names[0],
            value=mass,
        )
    c = _vector3("com", com, names[1])
    if inertia is None:
        return m, c, np.zeros((3, 3))
    a = np.asarray(inertia, dtype=float)
    if a.shape == (6,):  # ixx, ixy, ixz, iyy, iyz, izz as in a URDF <inertia>
        ixx, ixy, ixz, iyy, iyz, izz = a
        a = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    if a.shape != (3, 3) or not np.all(np.isfinite(a)):
        raise InvalidParameterError(
            f"The payload inertia must be a finite 3×3 matrix [kg m²] (or the 6 values ixx ixy "
            f"ixz iyy iyz izz), but got shape {a.shape}.",
            name=names[2],
            value=inertia,
        )
    scale = max(float(np.max(np.abs(a))), 1e-300)
    if not np.allclose(a, a.T, rtol=0.0, atol=_SYMMETRY_RTOL * scale):
        raise InvalidParameterError(
            "The payload inertia must be symmetric; give I about the centre of mass in the "
            "frame's axes, as in a URDF <inertia>.",
            name=names[2],
            value=inertia,
        )
    a = 0.5 * (a + a.T)
    low = float(np.linalg.eigvalsh(a)[0])
    if not low > 0.0:
        raise InvalidParameterError(
            f"The payload inertia is not positive definite (smallest eigenvalue {low:.6g} "
            "kg m²); give I about the centre of mass, or omit it for a point mass.",
            name=names[2],
            value=inertia,
        )
    return m, c, a


def add_payload(
    root: ET.Element,
    frame: str,
    mass: float,
    com: np.ndarray,
    inertia: np.ndarray,
    source: str,
) -> ET.Element:
    """Return a copy of the URDF ``root`` with a payload link fixed to ``frame``.

    Args:
        root: the ``<robot>`` element (not modified).
        frame: the link the payload is attached to.
        mass: payload mass [kg] (validated by :func:`check_payload`).
        com: centre of mass in ``frame`` [m], shape (3,).
        inertia: inertia about the centre of mass in ``frame``'s axes [kg m²], (3, 3).
        source: the robot's source, for messages.

    Raises:
        UnknownFrameError: ``frame`` is not a link of the URDF (the message lists them).
    """
    links = _links(root)
    if frame not in links:
        raise UnknownFrameError(frame, links, source=f"{source} (links of the URDF)")
    out = copy.deepcopy(root)
    names = set(links) | {str(j.get("name")) for j in out.findall("joint")}
    base = "payload"
    name, k = base, 1
    while name in names or f"{name}_joint" in names:
        name, k = f"{base}_{k}", k + 1
    r = repr
    link = ET.SubElement(out, "link", {"name": name})
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "origin", {"xyz": " ".join(r(float(x)) for x in com), "rpy": "0 0 0"})
    ET.SubElement(inertial, "mass", {"value": r(float(mass))})
    ET.SubElement(
        inertial,
        "inertia",
        {
            "ixx": r(float(inertia[0, 0])),
            "ixy": r(float(inertia[0, 1])),
            "ixz": r(float(inertia[0, 2])),
            "iyy": r(float(inertia[1, 1])),
            "iyz": r(float(inertia[1, 2])),
            "izz": r(float(inertia[2, 2])),
        },
    )
    joint = ET.SubElement(out, "joint", {"name": f"{name}_joint", "type": "fixed"})
    ET.SubElement(joint, "parent", {"link": frame})
    ET.SubElement(joint, "child", {"link": name})
    ET.SubElement(joint, "origin", {"xyz": "0 0 0", "rpy": "0 0 0"})
    return out


def rebuild(robot: Robot, root: ET.Element, removed_joints: Sequence[str], what: str) -> Robot:
    """Build a new Robot from the edited URDF ``root`` with ``robot``'s other settings.

    Args:
        robot: the original robot (not modified).
        root: the edited ``<robot>`` element.
        removed_joints: joints the edit removed (dropped from the locked joints).
        what: a description of the edit, appended to the source in messages.
    """
    urdf = robot.urdf_info
    locked = tuple(j for j in urdf.locked_joints if j not in set(removed_joints))
    with tempfile.TemporaryDirectory(prefix="ismo-urdf-") as tmp:
        path = Path(tmp) / "edited.urdf"
        path.write_bytes(ET.tostring(root, encoding="utf-8", xml_declaration=True))
        # type(robot), not an import of Robot: robot.py imports this module.
        new = type(robot).from_urdf(path, locked_joints=locked, check_inertia=urdf.check_inertia)
    fr = robot.friction
    if not fr.is_zero:
        idx = [robot.joint_names.index(j) for j in new.joint_names]
        new = new.with_friction(fr.subset(idx))
    arm = robot.armature
    if arm.any():
        new = new.with_armature(arm[[robot.joint_names.index(j) for j in new.joint_names]])
    new._source = f"{robot.source} {what}"
    return new
