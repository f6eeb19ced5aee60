"""Write a Robot's kinematics, inertias, limits and friction to a URDF file.

The URDF is generated from the Pinocchio model itself, so an identified model (whose
bodies no longer match the original file's links) is written exactly: one link per
joint body carrying that body's whole inertia (links that Pinocchio merged into it
become massless links on fixed joints, so every body frame survives for contact and
payload frames), the joint placements, axes, types and limits, and
``<dynamics damping friction>`` = the viscous and Coulomb coefficients (the offset and the
smooth sign have no URDF field; save them with :func:`ismo.io.config.save_friction`).
Numbers are printed with ``digits`` significant digits. Visual and collision geometry is
not written.

Rounding keeps every body consistent: an inertia is written about its centre of mass,
each printed tensor is checked, and a body whose rounded tensor would break positive
definiteness or the triangle inequality is widened isotropically by the smallest
multiple of 10⁻ᵈ of its trace that survives (far below the parameters' uncertainty).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ismo._validation import whole_number
from ismo.model.robot import Robot

__all__ = ["urdf_text", "write_urdf"]

_AXES = {"X": "1 0 0", "Y": "0 1 0", "Z": "0 0 1"}


def _fmt(x: float, digits: int) -> str:
    if x == 0.0 or not math.isfinite(x):
        return "0" if x == 0.0 else repr(float(x))
    return f"{float(x):.{digits}g}"


def _vec(v: Any, digits: int) -> str:
    return " ".join(_fmt(float(x), digits) for x in v)


def _rounded(x: float, digits: int) -> float:
    return float(_fmt(x, digits))


def _survives(mass: float, tensor: np.ndarray) -> bool:
    """Rounded mass/inertia about the COM is a strictly consistent body."""
    if mass <= 0.0:
        return False
    eig = np.linalg.eigvalsh(tensor)
    return bool(eig[0] > 0.0 and eig[0] + eig[1] > eig[2] * (1.0 + 1e-9))


def _inertia_element(parent: ET.Element, inertia: Any, digits: int) -> None:
    mass = float(inertia.mass)
    if mass <= 0.0:
        return
    el = ET.SubElement(parent, "inertial")
    ET.SubElement(el, "origin", xyz=_vec(inertia.lever, digits), rpy="0 0 0")
    ET.SubElement(el, "mass", value=_fmt(mass, digits))
    tensor = np.asarray(inertia.inertia, dtype=float)
    scale = float(np.trace(tensor)) / 3.0
    widen = 0.0
    for k in range(12):
        t = tensor + widen * np.eye(3)
        r = np.array([[_rounded(t[i, j], digits) for j in range(3)] for i in range(3)])
        if _survives(_rounded(mass, digits), r):
            break
        widen = scale * 10.0 ** (k - digits)
    t = tensor + widen * np.eye(3)
    ET.SubElement(
        el,
        "inertia",
        ixx=_fmt(t[0, 0], digits),
        ixy=_fmt(t[0, 1], digits),
        ixz=_fmt(t[0, 2], digits),
        iyy=_fmt(t[1, 1], digits),
        iyz=_fmt(t[1, 2], digits),
        izz=_fmt(t[2, 2], digits),
    )


def _origin(parent: ET.Element, placement: Any, digits: int) -> None:
    rpy = pin.rpy.matrixToRpy(np.asarray(placement.rotation))
    ET.SubElement(parent, "origin", xyz=_vec(placement.translation, digits), rpy=_vec(rpy, digits))


def _joint_type(shortname: str, continuous: bool) -> tuple[str, str | None]:
    """URDF type and axis of a Pinocchio one-DOF joint (None: read from the model)."""
    if continuous:
        kind = "continuous"
    elif "Prismatic" in shortname:
        kind = "prismatic"
    else:
        kind = "revolute"
    letter = shortname[-1]
    return kind, _AXES.get(letter) if "Unaligned" not in shortname else None


def urdf_text(robot: Robot, *, digits: int = 6, name: str | None = None) -> str:
    """The URDF of ``robot`` as text (module docstring).

    Args:
        robot: the model to write (not mutated).
        digits: significant digits of every number [-].
        name: the ``<robot name>``; default the Pinocchio model's name.

    Returns:
        The URDF document.
    """
    digits = whole_number("digits", digits, minimum=3, maximum=17)
    model = robot.model
    root = ET.Element("robot", name=name or str(model.name) or "robot")
    body_link: dict[int, str] = {}
    links: list[tuple[str, int, Any]] = []  # (link name, parent joint, placement in joint)
    for frame in model.frames:
        if frame.type != pin.FrameType.BODY:
            continue
        jid = int(frame.parentJoint)
        if jid not in body_link and (jid == 0 or frame.placement.isIdentity(1e-12)):
            body_link[jid] = str(frame.name)
        links.append((str(frame.name), jid, frame.placement))
    if 0 not in body_link:
        body_link[0] = "world"
        links.insert(0, ("world", 0, pin.SE3.Identity()))
    for jid in range(1, model.njoints):
        if jid not in body_link:
            body_link[jid] = f"{model.names[jid]}_link"
            links.append((body_link[jid], jid, pin.SE3.Identity()))
    for link, jid, _ in links:
        el = ET.SubElement(root, "link", name=link)
        if jid > 0 and body_link[jid] == link:
            _inertia_element(el, model.inertias[jid], digits)
    limits = robot.joint_limits
    fric = robot.friction
    for jid in range(1, model.njoints):
        joint = model.joints[jid]
        i = int(joint.idx_v)
        kind, axis = _joint_type(joint.shortname(), bool(robot.continuous[i]))
        el = ET.SubElement(root, "joint", name=str(model.names[jid]), type=kind)
        ET.SubElement(el, "parent", link=body_link[int(model.parents[jid])])
        ET.SubElement(el, "child", link=body_link[jid])
        _origin(el, model.jointPlacements[jid], digits)
        if axis is None:
            axis = _vec(np.asarray(joint.extract().axis, dtype=float), digits)
        ET.SubElement(el, "axis", xyz=axis)
        attrs: dict[str, str] = {}
        if kind != "continuous":
            attrs["lower"] = _fmt(float(limits.lower[i]), digits)
            attrs["upper"] = _fmt(float(limits.upper[i]), digits)
        attrs["effort"] = (
            _fmt(float(limits.effort[i]), digits) if math.isfinite(float(limits.effort[i])) else "0"
        )
        attrs["velocity"] = (
            _fmt(float(limits.velocity[i]), digits)
            if math.isfinite(float(limits.velocity[i]))
            else "0"
        )
        ET.SubElement(el, "limit", attrs)
        ET.SubElement(
            el,
            "dynamics",
            damping=_fmt(float(fric.viscous[i]), digits),
            friction=_fmt(float(fric.coulomb[i]), digits),
        )
    for link, jid, placement in links:
        if link == body_link[jid]:
            continue
        el = ET.SubElement(root, "joint", name=f"{link}_fixed", type="fixed")
        ET.SubElement(el, "parent", link=body_link[jid])
        ET.SubElement(el, "child", link=link)
        _origin(el, placement, digits)
    ET.indent(root)
    return (
        '<?xml version="1.0"?>\n<!-- written by ismo (ismo.identification.write_urdf) -->\n'
        + ET.tostring(root, encoding="unicode")
        + "\n"
    )


def write_urdf(robot: Robot, path: str | Path, *, digits: int = 6) -> Path:
    """Write ``robot`` to a URDF file (module docstring).

    Args:
        robot: the model to write (not mutated).
        path: the output file.
        digits: significant digits of every number [-].

    Returns:
        The path written.
    """
    from ismo.io.output import atomic_path

    out = Path(path)
    text = urdf_text(robot, digits=digits, name=out.stem)
    with atomic_path(out) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return out
