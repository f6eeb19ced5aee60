"""Reading URDF files: the checks Pinocchio's parser skips, limits and friction.

Pinocchio's URDF parser drops an ``<inertial>`` it cannot parse (a missing ``ixy``,
``mass value="nan"``) without raising, so :func:`read_urdf` parses every ``<inertial>``
and moving-joint ``<axis>`` itself first and refuses what it cannot read; with
``check_inertia`` the values are also checked for physical consistency
(:func:`ismo.model.plausibility.check_body`). Limits and ``<dynamics>`` are read with
yourdfpy. :meth:`ismo.Robot.from_urdf` builds a robot from what this module reads.
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ismo._types import FloatArray
from ismo.errors import (
    InvalidParameterError,
    UnknownJointError,
    UnsupportedModelError,
    URDFError,
    URDFNotFoundError,
)
from ismo.model.friction import Friction
from ismo.model.plausibility import check_body

__all__ = [
    "PAPER_ARM_FILE",
    "UrdfModel",
    "friction_from_urdf",
    "limits_from_urdf",
    "lock_joints",
    "read_urdf",
    "robots_dir",
]

#: File name of the paper's planar 3-DOF arm in :func:`robots_dir`.
PAPER_ARM_FILE = "paper_arm.urdf"
_UNSUPPORTED_URDF_TYPES = ("floating", "planar")
_MOVING_URDF_TYPES = ("revolute", "continuous", "prismatic")


def robots_dir() -> Path:
    """Return the directory holding the URDF files shipped with ismo.

    In a wheel the files live in ``ismo/robots`` next to this module; in an editable
    install (or a source checkout) they live in the repository's top-level ``robots/``.
    """
    here = Path(__file__).resolve()
    candidates = (here.parents[1] / "robots", here.parents[3] / "robots")
    for candidate in candidates:
        if (candidate / PAPER_ARM_FILE).is_file():
            return candidate
    raise URDFNotFoundError(
        "Cannot find the shipped robots directory; looked in "
        + " and ".join(str(c) for c in candidates)
        + ". Reinstall ismo (pip install -e .) so the 'robots' folder is available."
    )


def _not_a_urdf_file(path: Path) -> str:
    """Message for a URDF path that is not a regular file: missing, a directory, or other."""
    resolved = f" (resolved to {str(path.resolve())!r})" if not path.is_absolute() else ""
    if path.is_dir():
        found = sorted(p.name for p in path.glob("*.urdf") if p.is_file())
        if not found:
            return (
                f"URDF path {str(path)!r}{resolved} is a directory, not a URDF file, and holds "
                "no .urdf file; pass the path of the robot's .urdf file."
            )
        listing = ", ".join(repr(n) for n in found[:5]) + (" ..." if len(found) > 5 else "")
        return (
            f"URDF path {str(path)!r}{resolved} is a directory, not a URDF file; pass the path "
            f"of a .urdf file, e.g. {str(path / found[0])!r} (the directory holds {listing})."
        )
    if path.exists():
        return (
            f"URDF path {str(path)!r}{resolved} is not a regular file; pass the path of a "
            ".urdf file."
        )
    return f"URDF file {str(path)!r} does not exist; check the path{resolved}."


@dataclass(frozen=True)
class UrdfModel:
    """What :func:`read_urdf` read from a URDF file.

    Attributes:
        path: the URDF file.
        model: the full ``pinocchio.Model`` built from it (no joint locked).
        root: the parsed XML ``<robot>`` element.
        joints: yourdfpy's joints, keyed by joint name (limits and ``<dynamics>``).
    """

    path: Path
    model: Any
    root: ET.Element
    joints: Mapping[str, Any]


def read_urdf(path: str | Path, *, check_inertia: bool = True) -> UrdfModel:
    """Parse a fixed-base URDF file, refusing what Pinocchio would silently misread.

    Args:
        path: URDF file.
        check_inertia: also refuse impossible masses and inertias of the ``<inertial>``
            elements. Unreadable numbers are refused regardless.

    Returns:
        The full Pinocchio model, the XML tree and yourdfpy's joints.

    Raises:
        URDFNotFoundError: the path does not exist, is a directory or is not a regular file.
        URDFError: the file is not well-formed XML, an ``<inertial>``, ``<origin>`` or
            ``<axis>`` has unreadable numbers, a moving joint has a zero axis, or
            Pinocchio or yourdfpy cannot parse it.
        InertiaError: ``check_inertia`` and a link's mass or inertia is impossible.
        UnsupportedModelError: the URDF has a floating or planar joint.
    """
    path = Path(path)
    if not path.is_file():
        raise URDFNotFoundError(_not_a_urdf_file(path))
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise URDFError(f"URDF file {str(path)!r} is not well-formed XML: {exc}.") from exc
    if root.tag != "robot":
        raise URDFError(f"URDF file {str(path)!r} has root element <{root.tag}>, expected <robot>.")
    for joint_el in root.iter("joint"):
        jtype = joint_el.get("type", "")
        if jtype in _UNSUPPORTED_URDF_TYPES:
            raise UnsupportedModelError(
                f"Joint {joint_el.get('name')!r} in {str(path)!r} has type {jtype!r}; ismo "
                "supports fixed-base robots with revolute, prismatic or continuous joints "
                "only. Remove the floating joint so the root link is the fixed base."
            )
    _check_urdf_numbers(root, path, check_inertia=check_inertia)
    with _CapturedStderr() as urdfdom_log:
        try:
            full_model = pin.buildModelFromUrdf(str(path))
            failure: Exception | None = None
        except (ValueError, RuntimeError) as exc:
            failure = exc
    if failure is not None:
        reasons = [
            line.split("Error:", 1)[1].strip()
            for line in urdfdom_log.text.splitlines()
            if "Error:" in line
        ]
        why = "; ".join(r.rstrip(".") for r in reasons) if reasons else str(failure)
        raise URDFError(
            f"Pinocchio could not parse URDF file {str(path)!r}: {why}. Fix that element "
            "of the file."
        ) from failure
    return UrdfModel(path, full_model, root, _read_urdf_joints(path))


def lock_joints(urdf: UrdfModel, locked_joints: Iterable[str]) -> Any:
    """Return the model with the named joints locked at the neutral configuration.

    A new, reduced model is built with ``pinocchio.buildReducedModel``; ``urdf.model`` is
    not changed (and is returned as it is when nothing is locked).

    Args:
        urdf: what :func:`read_urdf` read.
        locked_joints: names of moving joints to lock (a single string is one name).

    Returns:
        The ``pinocchio.Model``.

    Raises:
        UnknownJointError: a name is not a moving joint of the model.
        InvalidParameterError: a name is not a string or is given twice.
    """
    full_model, path = urdf.model, urdf.path
    locked = tuple(locked_joints)
    if isinstance(locked_joints, str):
        locked = (locked_joints,)
    valid = tuple(full_model.names[1:])
    fixed = {j.get("name") for j in urdf.root.iter("joint") if j.get("type") == "fixed"}
    for name in locked:
        if not isinstance(name, str):
            raise InvalidParameterError(
                f"locked_joints must be joint names (str), but got {name!r}.",
                name="locked_joints",
                value=name,
            )
        if name in fixed:
            raise UnknownJointError(
                name, valid, source=f"{str(path)} (it is a fixed joint: nothing to lock)"
            )
        if name not in valid:
            raise UnknownJointError(name, valid, source=str(path))
    if len(set(locked)) != len(locked):
        dup = sorted({n for n in locked if locked.count(n) > 1})
        raise InvalidParameterError(
            f"locked_joints names {dup} more than once; give each joint once.",
            name="locked_joints",
            value=locked_joints,
        )
    if not locked:
        return full_model
    ids = [full_model.getJointId(name) for name in locked]
    return pin.buildReducedModel(full_model, ids, pin.neutral(full_model))


def _read_urdf_joints(path: Path) -> Mapping[str, Any]:
    """Read the URDF's joints with yourdfpy, keyed by joint name."""
    import yourdfpy

    try:
        urdf = yourdfpy.URDF.load(
            str(path), build_scene_graph=False, load_meshes=False, load_collision_meshes=False
        )
    except Exception as exc:  # yourdfpy raises a variety of errors
        raise URDFError(f"yourdfpy could not read URDF file {str(path)!r}: {exc}") from exc
    return {joint.name: joint for joint in urdf.robot.joints}


def _limit_value(value: Any, default: float) -> float:
    if value is None:
        return default
    value = float(value)
    return default if math.isnan(value) else value


def limits_from_urdf(
    names: Sequence[str], continuous: NDArray[np.bool_], joints: Mapping[str, Any], path: Path
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Read the joint limits of ``names`` from yourdfpy's joints.

    Args:
        names: joint names in joint-vector order.
        continuous: True for continuous joints (no position limits), shape (nv,).
        joints: yourdfpy's joints by name (:attr:`UrdfModel.joints`).
        path: the URDF file, for messages.

    Returns:
        ``(lower, upper, velocity, effort)``: position limits [rad or m] (infinite where
        absent), velocity [rad/s or m/s] and effort [N m or N] magnitudes (``inf`` where
        absent), each shape (nv,).

    Raises:
        URDFError: a joint is missing from yourdfpy's parse.
    """
    n = len(names)
    lower = np.full(n, -np.inf)
    upper = np.full(n, np.inf)
    velocity = np.full(n, np.inf)
    effort = np.full(n, np.inf)
    for i, name in enumerate(names):
        joint = joints.get(name)
        if joint is None:
            raise URDFError(
                f"Joint {name!r} built by Pinocchio is missing from the yourdfpy parse of "
                f"{str(path)!r}; the two URDF readers disagree."
            )
        limit = joint.limit
        if limit is None:
            continue
        if not continuous[i] and joint.type != "continuous":
            lower[i] = _limit_value(limit.lower, -np.inf)
            upper[i] = _limit_value(limit.upper, np.inf)
        velocity[i] = abs(_limit_value(limit.velocity, np.inf))
        effort[i] = abs(_limit_value(limit.effort, np.inf))
    return lower, upper, velocity, effort


def friction_from_urdf(names: Sequence[str], joints: Mapping[str, Any]) -> Friction:
    """Viscous (``damping``) and Coulomb (``friction``) coefficients of ``<dynamics>``.

    Args:
        names: joint names in joint-vector order.
        joints: yourdfpy's joints by name (:attr:`UrdfModel.joints`).

    Returns:
        The friction model; joints without ``<dynamics>`` have none.
    """
    viscous = np.zeros(len(names))
    coulomb = np.zeros(len(names))
    for i, name in enumerate(names):
        dyn = joints[name].dynamics
        if dyn is None:
            continue
        viscous[i] = _limit_value(dyn.damping, 0.0)
        coulomb[i] = _limit_value(dyn.friction, 0.0)
    return Friction(viscous, coulomb)


class _CapturedStderr:
    """Capture what C++ code writes to file descriptor 2 (urdfdom prints its reasons there)."""

    text = ""

    def __enter__(self) -> _CapturedStderr:
        self._tmp = tempfile.TemporaryFile(mode="w+b")
        try:
            sys.stderr.flush()
            self._saved: int | None = os.dup(2)
            os.dup2(self._tmp.fileno(), 2)
        except OSError:  # no usable fd 2 (embedded interpreters): just do not capture
            self._saved = None
        return self

    def __exit__(self, *exc: object) -> None:
        if self._saved is not None:
            os.dup2(self._saved, 2)
            os.close(self._saved)
        self._tmp.seek(0)
        self.text = self._tmp.read().decode("utf-8", errors="replace")
        self._tmp.close()


_INERTIA_ATTRS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


def _numbers(text: str | None, count: int, what: str, path: Path) -> list[float]:
    """Parse ``count`` finite floats from an attribute (``None`` = all zeros)."""
    if text is None:
        return [0.0] * count
    parts = text.split()
    try:
        values = [float(x) for x in parts]
    except ValueError:
        values = []
    if len(values) != count or not all(math.isfinite(v) for v in values):
        raise URDFError(
            f"URDF file {str(path)!r}: {what} = {text!r} is not {count} finite number(s); "
            "fix the value (Pinocchio would silently drop it)."
        )
    return values


def _check_urdf_numbers(root: ET.Element, path: Path, *, check_inertia: bool) -> None:
    """Parse every ``<inertial>`` and moving-joint ``<axis>``; refuse what is unreadable.

    urdfdom (inside Pinocchio) skips an ``<inertial>`` it cannot parse and leaves the link
    massless, so the numbers are checked here first. With ``check_inertia`` the values
    are also checked for physical consistency.
    """
    for link in root.iter("link"):
        name = link.get("name")
        inertials = link.findall("inertial")
        if len(inertials) > 1:
            raise URDFError(
                f"URDF file {str(path)!r}: link {name!r} has {len(inertials)} <inertial> "
                "elements; Pinocchio keeps only the first. Merge them into one."
            )
        if not inertials:
            continue
        inertial = inertials[0]
        where = f"link {name!r} <inertial>"
        origin = inertial.find("origin")
        if origin is not None:
            _numbers(origin.get("xyz"), 3, f"{where} <origin xyz>", path)
            _numbers(origin.get("rpy"), 3, f"{where} <origin rpy>", path)
        mass_el = inertial.find("mass")
        inertia_el = inertial.find("inertia")
        if mass_el is None or inertia_el is None:
            missing = "<mass>" if mass_el is None else "<inertia>"
            raise URDFError(
                f"URDF file {str(path)!r}: {where} has no {missing} element; give both "
                '<mass value="..."/> [kg] and <inertia ixx=... izz=.../> [kg m²].'
            )
        mass = _numbers(mass_el.get("value", ""), 1, f"{where} <mass value>", path)[0]
        moments = []
        for attr in _INERTIA_ATTRS:
            if attr not in inertia_el.attrib:
                raise URDFError(
                    f"URDF file {str(path)!r}: {where} <inertia> lacks the attribute {attr!r}; "
                    "give all six of ixx, ixy, ixz, iyy, iyz, izz [kg m²]."
                )
            moments.append(_numbers(inertia_el.get(attr), 1, f"{where} <inertia {attr}>", path)[0])
        if check_inertia:
            ixx, ixy, ixz, iyy, iyz, izz = moments
            tensor = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
            check_body(mass, tensor, f"URDF file {str(path)!r}: link {name!r}")
    for joint in root.iter("joint"):
        if joint.get("type") not in _MOVING_URDF_TYPES:
            continue
        axis_el = joint.find("axis")
        if axis_el is None:
            continue  # URDF default axis (1, 0, 0)
        axis = _numbers(axis_el.get("xyz"), 3, f"joint {joint.get('name')!r} <axis xyz>", path)
        if not any(axis):
            raise URDFError(
                f"URDF file {str(path)!r}: joint {joint.get('name')!r} has the zero axis "
                f"{axis_el.get('xyz')!r}; give a unit axis such as '0 0 1'."
            )
