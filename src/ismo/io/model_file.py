"""The model file: what a URDF cannot carry (friction, rotor inertia, drive gains).

A URDF holds the links' inertials and the joints' limits; a robot's identified model has
more: joint friction (:class:`ismo.Friction`), the rotor inertias reflected through the
gears (armature, :meth:`ismo.Robot.with_armature`) and, for an arm without joint torque
sensors, the drive gains K [N m/A] that turn its logged motor currents into joint
torques, τ = K·i. The model file is a TOML file beside the URDF that holds these, read by
every command with one flag (``--model-file FILE.toml``) and written by ``ismo identify
--model-out``::

    format = "ismo"
    version = 1

    [model]
    joints = ["shoulder_pan_joint", ...]  # the order of every list below
    urdf = "ur10e.urdf"                   # optional: the URDF it belongs to (as written)
    armature = [0.0, 3.7434, ...]         # optional: rotor inertia [kg m^2] (kg: prismatic)
    drive_gains = [10.0, 10.6956, ...]    # optional: K [N m/A], tau = K i

    [friction]                            # optional: ismo.io.config.save_friction's table
    joints = [...]
    viscous = [...]                       # [N m s/rad]
    coulomb = [...]                       # [N m]
    offset = [...]                        # [N m]
    sign_velocity = [...]                 # [rad/s]
    dead_band = [...]                     # [rad/s]

Numbers are written with ``repr``, so :func:`load_model_file` of a file written by
:func:`save_model_file` gives back exactly the same values. A friction file of ``ismo
identify --friction-out`` (only ``[friction]``) is a model file too. The lists may be in
any joint order: they are matched to the robot's joints by name.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ismo._types import FloatArray
from ismo.errors import ConfigError
from ismo.io.config import _exact_keys, _header, _read, _write, load_friction
from ismo.model.friction import Friction

if TYPE_CHECKING:
    from ismo.model.robot import Robot

__all__ = ["ModelFile", "load_model_file", "save_model_file"]

_MODEL_KEYS = ("joints", "urdf", "armature", "drive_gains")


@dataclass(frozen=True)
class ModelFile:
    """The contents of a model file (module docstring).

    Attributes:
        joint_names: the joints of the file's lists, in their order.
        friction: joint friction, or None (the file has no ``[friction]`` table).
        armature: rotor inertia per joint [kg m² or kg], shape (n,), or None.
        drive_gains: drive gain per joint K [N m/A] (τ = K·i), shape (n,), or None.
        urdf: the URDF the file belongs to, as written in it (relative paths are
            relative to the file), or None.
    """

    joint_names: tuple[str, ...]
    friction: Friction | None = None
    armature: FloatArray | None = None
    drive_gains: FloatArray | None = None
    urdf: str | None = None

    def __post_init__(self) -> None:
        """Check the lengths and signs; store read-only float arrays."""
        n = len(self.joint_names)
        if len(set(self.joint_names)) != n:
            raise ConfigError(f"A model file's joints repeat a name: {list(self.joint_names)}.")
        if self.friction is not None and self.friction.nv != n:
            raise ConfigError(
                f"The model file's friction has {self.friction.nv} joints, its joints {n}."
            )
        for name, unit in (("armature", "kg m^2"), ("drive_gains", "N m/A")):
            value = getattr(self, name)
            if value is None:
                continue
            arr = np.array(value, dtype=np.float64)
            if arr.shape != (n,) or not np.all(np.isfinite(arr)):
                raise ConfigError(
                    f"The model file's {name} must be {n} finite numbers [{unit}], one per "
                    f"joint of {list(self.joint_names)}, but got {value!r}."
                )
            if name == "armature" and (arr < 0).any():
                raise ConfigError(
                    f"The model file's armature must be >= 0 (a rotor inertia), got {value!r}."
                )
            if name == "drive_gains" and (arr == 0).any():
                raise ConfigError(f"The model file's drive_gains must be non-zero, got {value!r}.")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    def _order(self, joint_names: Any, what: str) -> list[int]:
        wanted = [str(j) for j in joint_names]
        if sorted(wanted) != sorted(self.joint_names):
            raise ConfigError(
                f"The model file is for the joints {list(self.joint_names)}, but {what} has "
                f"{wanted}; write a model file for this robot (ismo identify --model-out)."
            )
        return [self.joint_names.index(j) for j in wanted]

    def apply(self, robot: Robot) -> Robot:
        """Return ``robot`` with the file's friction and armature (those it has).

        Raises:
            ConfigError: the file is for other joints.
        """
        idx = self._order(robot.joint_names, "the robot")
        out = robot
        if self.friction is not None:
            out = out.with_friction(self.friction.subset(idx))
        if self.armature is not None:
            out = out.with_armature(self.armature[idx])
        return out

    def gains_for(self, joint_names: Any) -> tuple[float, ...] | None:
        """The drive gains in the order of ``joint_names`` [N m/A], or None if absent."""
        if self.drive_gains is None:
            return None
        return tuple(float(self.drive_gains[i]) for i in self._order(joint_names, "the robot"))


def save_model_file(
    path: str | Path,
    joint_names: Any,
    *,
    friction: Friction | None = None,
    armature: Any = None,
    drive_gains: Any = None,
    urdf: str | Path | None = None,
) -> Path:
    """Write a model file (module docstring); return the path.

    Args:
        path: the output file.
        joint_names: the joint of each list entry (e.g. ``robot.joint_names``).
        friction: joint friction, or None.
        armature: rotor inertia per joint [kg m² or kg], or None (e.g. ``robot.armature``).
        drive_gains: K per joint [N m/A], or None.
        urdf: the URDF the model belongs to, written as given, or None.

    Raises:
        ConfigError: lists of the wrong length, a negative armature, a zero gain.
    """
    names = tuple(str(n) for n in joint_names)
    content = ModelFile(names, friction, armature, drive_gains, None if urdf is None else str(urdf))
    table: dict[str, Any] = {"joints": list(names)}
    if content.urdf is not None:
        table["urdf"] = content.urdf
    if content.armature is not None:
        table["armature"] = [float(x) for x in content.armature]
    if content.drive_gains is not None:
        table["drive_gains"] = [float(x) for x in content.drive_gains]
    data: dict[str, Any] = {**_header(), "model": table}
    if friction is not None:
        data["friction"] = {
            "joints": list(names),
            "viscous": [float(x) for x in friction.viscous],
            "coulomb": [float(x) for x in friction.coulomb],
            "offset": [float(x) for x in friction.offset],
            "sign_velocity": [float(x) for x in friction.sign_velocity],
            "dead_band": [float(x) for x in friction.dead_band],
        }
    return _write(path, data)


def load_model_file(path: str | Path) -> ModelFile:
    """Read a model file (module docstring), or a friction file (``[friction]`` only).

    Raises:
        ConfigError: a missing file, neither ``[model]`` nor ``[friction]``, an unknown
            key, a list of the wrong length, a negative armature, a zero drive gain, or
            ``[model]`` and ``[friction]`` for different joints.
    """
    data = _read(path)
    if "model" not in data and "friction" not in data:
        raise ConfigError(
            f"Model file {str(path)!r} has neither a [model] nor a [friction] table; write it "
            "with ismo identify --model-out (docs/identify.md, 'The model file')."
        )
    friction = load_friction(path) if "friction" in data else None
    fric_names = tuple(data["friction"]["joints"]) if friction is not None else None
    if "model" not in data:
        assert fric_names is not None
        return ModelFile(fric_names, friction)
    table = _exact_keys(data["model"], _MODEL_KEYS, "[model]", optional=_MODEL_KEYS[1:])
    names = table["joints"]
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise ConfigError(f"[model].joints of {str(path)!r} must be a list of joint names.")
    names_t = tuple(names)
    if friction is not None and fric_names != names_t:
        if sorted(fric_names or ()) != sorted(names_t):
            raise ConfigError(
                f"Model file {str(path)!r}: [friction] is for the joints {list(fric_names or ())}"
                f", [model] for {names}; both must name the same joints."
            )
        assert fric_names is not None
        friction = friction.subset([fric_names.index(n) for n in names_t])
    for key in ("armature", "drive_gains"):
        value = table.get(key)
        if value is not None and (
            not isinstance(value, list)
            or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in value)
        ):
            raise ConfigError(f"[model].{key} of {str(path)!r} must be a list of numbers.")
    urdf = table.get("urdf")
    if urdf is not None and not isinstance(urdf, str):
        raise ConfigError(f"[model].urdf of {str(path)!r} must be a path (a string).")
    try:
        return ModelFile(names_t, friction, table.get("armature"), table.get("drive_gains"), urdf)
    except ConfigError as exc:
        raise ConfigError(f"Model file {str(path)!r}: {exc}") from None
