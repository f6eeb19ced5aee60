"""Fixed-base robot model: a thin, read-only owner of a Pinocchio model.

:class:`Robot` wraps a ``pinocchio.Model`` (never mutated) and its own ``pinocchio.Data``
and evaluates the terms of the Euler-Lagrange equation (6) of Zhang, Leibold, Wollherr::

    M(q) q̈ + C(q, q̇) q̇ + G(q) + F(q̇) = τ + d_ext

Conventions:
    * Every joint has exactly one degree of freedom (revolute, prismatic or continuous).
      Floating bases and multi-DOF joints are refused with
      :class:`~ismo.errors.UnsupportedModelError`.
    * ``q`` is always a vector of ``nv`` joint coordinates in the order of
      :attr:`Robot.joint_names`. For continuous joints it is the (unbounded) angle; Pinocchio
      stores ``(cos, sin)`` internally, see :meth:`Robot.to_pinocchio`.
    * All methods return new arrays, never views into ``pinocchio.Data``.

URDF files are read by :mod:`ismo.model.urdf`; the model checks run with
``check_inertia=True`` (default) are those of :mod:`ismo.model.plausibility`.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from ismo._types import FloatArray
from ismo._validation import as_vector
from ismo.errors import (
    InvalidParameterError,
    ShapeError,
    UnknownRobotError,
    UnsupportedModelError,
    URDFError,
)
from ismo.model.dynamics import Dynamics
from ismo.model.editing import UrdfInfo
from ismo.model.friction import Friction
from ismo.model.plausibility import check_model_inertia
from ismo.model.urdf import (
    PAPER_ARM_FILE,
    friction_from_urdf,
    limits_from_urdf,
    lock_joints,
    read_urdf,
)
from ismo.model.urdf import robots_dir as robots_dir

__all__ = ["JointLimits", "Robot"]


def _readonly(x: Any) -> FloatArray:
    arr = np.array(x, dtype=np.float64)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits, each an array of shape (nv,) in :attr:`Robot.joint_names` order.

    Attributes:
        lower: lower position limit [rad or m]; ``-inf`` if unbounded (continuous joints).
        upper: upper position limit [rad or m]; ``+inf`` if unbounded.
        velocity: maximum absolute velocity [rad/s or m/s]; ``inf`` if not given.
        effort: maximum absolute torque/force [N m or N]; ``inf`` if not given.
    """

    lower: FloatArray
    upper: FloatArray
    velocity: FloatArray
    effort: FloatArray

    def __post_init__(self) -> None:
        """Validate shapes and ordering, store read-only float64 arrays."""
        arrays = {}
        for name in ("lower", "upper", "velocity", "effort"):
            arr = np.array(getattr(self, name), dtype=np.float64)
            if arr.ndim != 1:
                raise ShapeError(name, "(nv,)", arr.shape)
            if np.isnan(arr).any():
                i = int(np.flatnonzero(np.isnan(arr))[0])
                raise URDFError(f"Joint limit {name!r} entry {i} is NaN; give a number or omit it.")
            arrays[name] = arr
        n = arrays["lower"].shape[0]
        for name, arr in arrays.items():
            if arr.shape != (n,):
                raise ShapeError(name, (n,), arr.shape)
        bad = arrays["lower"] > arrays["upper"]
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise URDFError(
                f"Joint limit entry {i} has lower {arrays['lower'][i]!r} > upper "
                f"{arrays['upper'][i]!r}; swap or fix the limits."
            )
        for name in ("velocity", "effort"):
            if (arrays[name] < 0).any():
                i = int(np.flatnonzero(arrays[name] < 0)[0])
                raise URDFError(
                    f"Joint limit {name!r} entry {i} is negative ({arrays[name][i]!r}); "
                    "limits are magnitudes and must be >= 0."
                )
        for name, arr in arrays.items():
            object.__setattr__(self, name, _readonly(arr))

    @classmethod
    def unbounded(cls, nv: int) -> JointLimits:
        """Return limits that are infinite for every joint."""
        inf = np.full(nv, np.inf)
        return cls(-inf, inf, inf, inf)


class Robot:
    """A fixed-base robot with one-DOF joints, backed by Pinocchio.

    Args:
        model: the Pinocchio model. It is never mutated; the Robot creates its own Data.
        joint_limits: per-joint limits in joint order. ``None`` takes them from the model
            (``lowerPositionLimit``/``upperPositionLimit``/``velocityLimit``/``effortLimit``),
            with continuous joints unbounded.
        friction: joint friction; ``None`` means no friction (as in the paper's simulation).
        source: path or name of where the model came from, used in messages.
        check_inertia: refuse physically impossible inertias and a singular M(q) (see
            the module docstring). Only turn it off to inspect a broken model.

    Raises:
        UnsupportedModelError: a joint has ``nv != 1`` (free flyer, planar, spherical, ...),
            or the model has no moving joint.
        InertiaError: ``check_inertia`` and a body's inertia is impossible, a moving joint
            moves no mass, or M(q) is not positive definite.
        ShapeError: ``joint_limits`` or ``friction`` do not have ``nv`` entries.
    """

    def __init__(
        self,
        model: Any,
        *,
        joint_limits: JointLimits | None = None,
        friction: Friction | None = None,
        source: str | Path | None = None,
        check_inertia: bool = True,
    ) -> None:
        """Validate the model and precompute the configuration index maps."""
        self._source = str(source) if source is not None else str(getattr(model, "name", ""))
        if int(model.nv) == 0:
            raise UnsupportedModelError(
                f"{self._source or 'The model'} has no moving joint (nv = 0); ismo needs at "
                "least one revolute, prismatic or continuous joint. Do not lock every joint."
            )
        joints = []
        for jid in range(1, model.njoints):  # joints[0] is the 'universe' placeholder
            joint = model.joints[jid]
            name = model.names[jid]
            if joint.nv != 1:
                raise UnsupportedModelError(
                    f"Joint {name!r} of {self._source or 'the model'} is a {joint.shortname()} "
                    f"with {joint.nv} degrees of freedom; ismo supports fixed-base robots with "
                    "revolute, prismatic or continuous joints only. Build the model without a "
                    "root joint, or lock this joint."
                )
            joints.append((joint.idx_v, joint.idx_q, joint.nq, name))
        joints.sort()
        if [j[0] for j in joints] != list(range(model.nv)):
            raise UnsupportedModelError(
                f"The velocity indices of {self._source or 'the model'} are not contiguous; "
                "ismo cannot map joint vectors onto it."
            )
        self._model = model
        self._data = model.createData()
        self._nv = int(model.nv)
        self._nq = int(model.nq)
        self._joint_names: tuple[str, ...] = tuple(j[3] for j in joints)
        continuous = np.array([j[2] == 2 for j in joints], dtype=bool)
        if any(j[2] not in (1, 2) for j in joints):
            raise UnsupportedModelError(
                f"{self._source or 'The model'} has a joint with an unexpected configuration "
                "size; only revolute, prismatic and continuous joints are supported."
            )
        continuous.setflags(write=False)
        if check_inertia:
            check_model_inertia(model, self._source or "the model")
        self._continuous = continuous
        idx_q = np.array([j[1] for j in joints], dtype=np.intp)
        v_idx = np.arange(self._nv, dtype=np.intp)
        self._plain_v = v_idx[~continuous]
        self._plain_q = idx_q[~continuous]
        self._cont_v = v_idx[continuous]
        self._cont_cos = idx_q[continuous]
        self._cont_sin = idx_q[continuous] + 1
        self._has_continuous = bool(continuous.any())

        if joint_limits is None:
            joint_limits = self._limits_from_model()
        elif joint_limits.lower.shape != (self._nv,):
            raise ShapeError("joint_limits", (self._nv,), joint_limits.lower.shape)
        self._limits = joint_limits

        if friction is None:
            friction = Friction.none(self._nv)
        elif friction.nv != self._nv:
            raise ShapeError(
                "friction",
                (self._nv,),
                (friction.nv,),
                hint=f"Give one coefficient per joint of {self._joint_names}.",
            )
        self._friction = friction
        # The Robot's own workspace: its validating methods check and delegate to it.
        self._dyn = self.dynamics()
        self._data = self._dyn.data

    def dynamics(self) -> Dynamics:
        """Return a new dynamics workspace with its own ``pinocchio.Data``.

        The analogue of Pinocchio's ``model.createData()``: the workspace's methods (M, C,
        G, ABA, RNEA, M·x, frame Jacobians, q → Pinocchio configuration) do not validate
        their arguments and are meant for loops that checked their input once
        (:mod:`ismo.model.dynamics`). The model is shared, never mutated.
        """
        maps = (
            (self._plain_v, self._plain_q, self._cont_v, self._cont_cos, self._cont_sin)
            if self._has_continuous
            else None
        )
        return Dynamics(self._model, self._friction, maps)

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        *,
        locked_joints: Iterable[str] = (),
        package_dirs: Sequence[str | Path] | None = None,
        friction: Friction | Literal["urdf"] | None = None,
        check_inertia: bool = True,
    ) -> Robot:
        """Load a fixed-base robot from a URDF file.

        Args:
            path: URDF file.
            locked_joints: names of joints to lock at the neutral configuration (a new,
                reduced model is built with ``pinocchio.buildReducedModel``).
            package_dirs: directories for resolving ``package://`` mesh URIs; accepted for
                compatibility and not used (dynamics need no meshes).
            friction: ``None`` (no friction), ``"urdf"`` (read ``<dynamics damping=...
                friction=...>`` per joint: damping -> viscous, friction -> Coulomb), or a
                :class:`~ismo.model.friction.Friction` for the joints left after locking.
            check_inertia: refuse impossible masses/inertias and a singular M(q) (module
                docstring). Unreadable ``<inertial>`` numbers are refused regardless.

        Returns:
            The robot, with limits read from the URDF by yourdfpy.

        Raises:
            URDFNotFoundError: the path does not exist, is a directory or is not a regular
                file.
            URDFError: the file is not well-formed XML, an ``<inertial>``, ``<origin>`` or
                ``<axis>`` has unreadable numbers, a moving joint has a zero axis, or
                Pinocchio cannot parse it.
            InertiaError: ``check_inertia`` and a link's mass or inertia is impossible, a
                moving joint moves no mass, or M(q) is not positive definite.
            UnsupportedModelError: the URDF has a floating/planar or multi-DOF joint, or no
                moving joint.
            UnknownJointError: a locked joint is not in the model.
        """
        urdf = read_urdf(path, check_inertia=check_inertia)
        model = lock_joints(urdf, locked_joints)
        path, urdf_joints = urdf.path, urdf.joints

        # Check the joints before mapping limits (gives the UnsupportedModelError first).
        probe = cls(model, source=str(path), check_inertia=False)
        names = probe.joint_names
        limits = JointLimits(*limits_from_urdf(names, probe.continuous, urdf_joints, path))
        if isinstance(friction, str):
            if friction != "urdf":
                raise InvalidParameterError(
                    f"friction={friction!r} is not understood; use None, 'urdf' or a Friction.",
                    name="friction",
                    value=friction,
                )
            fric: Friction | None = friction_from_urdf(names, urdf_joints)
        else:
            fric = friction
        robot = cls(
            model,
            joint_limits=limits,
            friction=fric,
            source=str(path),
            check_inertia=check_inertia,
        )
        locked = (locked_joints,) if isinstance(locked_joints, str) else tuple(locked_joints)
        robot._urdf_info = UrdfInfo(ET.tostring(urdf.root, encoding="utf-8"), locked, check_inertia)
        return robot

    @classmethod
    def from_example_robot_data(
        cls,
        name: str,
        *,
        locked_joints: Iterable[str] = (),
        friction: Friction | Literal["urdf"] | None = None,
        check_inertia: bool = True,
        fixed_base: bool = True,
    ) -> Robot:
        """Load a fixed-base robot shipped with the ``example-robot-data`` package.

        ``example_robot_data.load`` is only used to locate the URDF; the model is then built
        by :meth:`from_urdf`, so limits come from the URDF as well.

        Args:
            name: robot name, e.g. ``"panda"``, ``"ur5"``, ``"double_pendulum_continuous"``.
            locked_joints: joints to lock at the neutral configuration.
            friction: see :meth:`from_urdf`.
            check_inertia: see :meth:`from_urdf`. A few shipped models (e.g. the Allegro
                hand, Tiago's antennas) break the triangle inequality and need ``False``.
            fixed_base: fix a model that example-robot-data loads with a floating base
                (so100, so101, talos, ...) at its root link, as its URDF describes it
                without the free-flyer joint. With False such a model is refused.

        Raises:
            UnknownRobotError: ``name`` is not an example-robot-data robot.
            UnsupportedModelError: example-robot-data models the robot with a floating base
                and ``fixed_base`` is False.
        """
        import example_robot_data

        known = sorted(getattr(example_robot_data, "ROBOTS", {}).keys())
        if known and name not in known:
            preview = ", ".join(known[:12])
            raise UnknownRobotError(
                f"Unknown example-robot-data robot {name!r}; valid names include: {preview}, "
                f"... ({len(known)} in total; see example_robot_data.ROBOTS)."
            )
        try:
            wrapper = example_robot_data.load(name)
        except ValueError as exc:
            raise UnknownRobotError(f"example-robot-data cannot load {name!r}: {exc}") from exc
        first = wrapper.model.joints[1] if wrapper.model.njoints > 1 else None
        if first is not None and first.shortname() == "JointModelFreeFlyer" and not fixed_base:
            raise UnsupportedModelError(
                f"example-robot-data models {name!r} with a floating base; ismo supports "
                "fixed-base robots only: pass fixed_base=True (the default; --robot does) "
                "to fix it at its root link."
            )
        urdf = Path(wrapper.urdf).resolve()
        robot = cls.from_urdf(
            urdf,
            locked_joints=locked_joints,
            friction=friction,
            check_inertia=check_inertia,
        )
        robot._source = f"example-robot-data:{name}"
        return robot

    @classmethod
    def paper_arm(cls, *, friction: Friction | None = None) -> Robot:
        """Load the 3-DOF planar arm of Section IV of the paper (``robots/paper_arm.urdf``).

        Its ``M(q)`` and ``C(q, q̇) q̇`` reproduce Tables I-IV (with the corrected ``m22``,
        see ``docs/paper_arm.md``); gravity acts along the joint axes, so ``G(q) = 0``.
        """
        return cls.from_urdf(robots_dir() / PAPER_ARM_FILE, friction=friction)

    def with_friction(self, friction: Friction | None) -> Robot:
        """Return a new Robot sharing the same (unmutated) model, with other friction."""
        robot = Robot(
            self._model,
            joint_limits=self._limits,
            friction=friction,
            source=self._source,
            check_inertia=False,  # this model was already accepted
        )
        robot._urdf_info = self._urdf_info
        return robot

    def with_armature(self, armature: Any) -> Robot:
        """Return a new Robot with rotor inertias (armature) on its joints.

        A geared motor's rotor inertia reflected through the gear, I_rotor·N² [kg m²]
        (kg for a prismatic joint), adds to the diagonal of the joint-space inertia:
        ``M(q) = M_links(q) + diag(armature)``. It is held in Pinocchio's
        ``model.armature``, which CRBA, RNEA and ABA include (and so M(q), M·x, the
        inverse and forward dynamics and every observer built on them), so this is its
        one definition in ismo. URDF cannot carry it: it is read from and written to a
        model file (:mod:`ismo.io.model_file`). This robot is not modified (the new one
        has its own copy of the Pinocchio model).

        Args:
            armature: one value per joint [kg m² or kg], ≥ 0, in :attr:`joint_names`
                order, or a scalar for every joint.

        Raises:
            InvalidParameterError: a negative or non-finite value.
            ShapeError: not one value per joint.
        """
        import pinocchio as pin

        arr = np.array(armature, dtype=np.float64)
        if arr.ndim == 0:
            arr = np.full(self._nv, float(arr))
        arr = as_vector("armature", arr, self._nv)
        if (arr < 0.0).any():
            i = int(np.flatnonzero(arr < 0.0)[0])
            raise InvalidParameterError(
                f"armature must be >= 0 on every joint (a rotor inertia), but the entry of "
                f"{self._joint_names[i]!r} is {float(arr[i])!r} kg m^2.",
                name="armature",
                value=armature,
            )
        model = pin.Model(self._model)
        model.armature = arr.copy()
        robot = Robot(
            model,
            joint_limits=self._limits,
            friction=self._friction,
            source=self._source,
            check_inertia=False,  # the links were accepted; armature >= 0 only adds to M
        )
        robot._urdf_info = self._urdf_info
        return robot

    @property
    def armature(self) -> FloatArray:
        """Rotor inertia per joint [kg m² or kg], shape (nv,), read-only (zeros if none).

        The constant diagonal ``M(q)`` includes (:meth:`with_armature`).
        """
        return _readonly(np.asarray(self._model.armature, dtype=np.float64))

    def without_subtree(self, link: str) -> Robot:
        """Return a new Robot without ``link`` and everything below it (a tool, a hand).

        The edit is made on the URDF this robot was loaded from (``ismo.model.editing``),
        so the result equals the robot of the URDF edited by hand; this robot is not
        modified. Locked joints inside the subtree are dropped from the locked set.

        Args:
            link: the first link of the subtree, e.g. ``"panda_hand"``.

        Raises:
            UnknownFrameError: ``link`` is not a link of the URDF (the message lists them).
            UnsupportedModelError: ``link`` is the root link, the robot was not loaded from
                a URDF, or no moving joint is left.
        """
        from ismo.model import editing

        root, removed = editing.remove_subtree(self.urdf_info.root(), link, self._source)
        return editing.rebuild(self, root, sorted(removed), f"without subtree {link!r}")

    def with_payload(
        self, frame: str, mass: float, *, com: Any = None, inertia: Any = None
    ) -> Robot:
        """Return a new Robot carrying a rigid payload fixed to ``frame``.

        Like Franka's end-effector load setting: the payload is a new link fixed to the
        link ``frame`` (``ismo.model.editing``); this robot is not modified.

        Args:
            frame: the URDF link the payload is attached to, e.g. ``"panda_link8"``.
            mass: payload mass [kg], > 0.
            com: centre of mass in ``frame`` [m], shape (3,); default the frame's origin.
            inertia: inertia about the centre of mass in ``frame``'s axes [kg m²], a
                symmetric positive-definite 3×3 matrix (or ixx, ixy, ixz, iyy, iyz, izz as
                in a URDF ``<inertia>``); default None, a point mass.

        Raises:
            InvalidParameterError: a mass ≤ 0, a com that is not 3 numbers, or an inertia
                that is not symmetric positive definite.
            UnknownFrameError: ``frame`` is not a link of the URDF (the message lists them).
            UnsupportedModelError: the robot was not loaded from a URDF.
        """
        from ismo.model import editing

        m, c, inertia_c = editing.check_payload(mass, com, inertia)
        root = editing.add_payload(self.urdf_info.root(), frame, m, c, inertia_c, self._source)
        return editing.rebuild(self, root, (), f"with a {m:g} kg payload at {frame!r}")

    @property
    def urdf_info(self) -> UrdfInfo:
        """The URDF this robot was loaded from, with its locked joints (for edits).

        Raises:
            UnsupportedModelError: the robot was built from a Pinocchio model directly.
        """
        if self._urdf_info is None:
            raise UnsupportedModelError(
                f"{self._source or 'This robot'} was built from a Pinocchio model, not a URDF, "
                "so it cannot be edited; load it with Robot.from_urdf to remove a subtree or "
                "add a payload."
            )
        return self._urdf_info

    # ------------------------------------------------------------------ facts
    _urdf_info: UrdfInfo | None = None

    @property
    def model(self) -> Any:
        """The underlying ``pinocchio.Model`` (do not mutate it)."""
        return self._model

    @property
    def data(self) -> Any:
        """The ``pinocchio.Data`` owned by this Robot (scratch space for its methods)."""
        return self._data

    @property
    def nv(self) -> int:
        """Number of joints (= degrees of freedom = length of every joint vector)."""
        return self._nv

    @property
    def nq(self) -> int:
        """Size of Pinocchio's configuration vector (``nv`` + number of continuous joints)."""
        return self._nq

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joint names, in the order of every joint vector."""
        return self._joint_names

    @property
    def continuous(self) -> NDArray[np.bool_]:
        """Boolean mask, shape (nv,): True for continuous (unbounded revolute) joints."""
        return self._continuous

    @property
    def joint_limits(self) -> JointLimits:
        """All joint limits as a :class:`JointLimits`."""
        return self._limits

    @property
    def position_limits(self) -> tuple[FloatArray, FloatArray]:
        """``(lower, upper)`` position limits [rad or m], each shape (nv,), read-only."""
        return self._limits.lower, self._limits.upper

    @property
    def velocity_limits(self) -> FloatArray:
        """Velocity limits [rad/s or m/s], shape (nv,), read-only; ``inf`` if unknown."""
        return self._limits.velocity

    @property
    def effort_limits(self) -> FloatArray:
        """Torque/force limits [N m or N], shape (nv,), read-only; ``inf`` if unknown."""
        return self._limits.effort

    @property
    def friction(self) -> Friction:
        """The friction model ``F(q̇)``."""
        return self._friction

    @property
    def source(self) -> str:
        """Where the model came from (URDF path or example-robot-data name)."""
        return self._source

    def __repr__(self) -> str:
        """Short description: source, joint count and names."""
        return f"Robot(source={self._source!r}, nv={self._nv}, joint_names={self._joint_names})"

    # ------------------------------------------------------------------ configurations
    def to_pinocchio(self, q: Any) -> FloatArray:
        """Convert joint coordinates to Pinocchio's configuration vector.

        Args:
            q: joint positions [rad or m], shape (nv,); continuous joints as angles.

        Returns:
            Pinocchio configuration, shape (nq,) (``(cos, sin)`` for continuous joints).
        """
        q = as_vector("q", q, self._nv, nq=self._nq)
        return self._to_pin(q)

    def from_pinocchio(self, q_pin: Any) -> FloatArray:
        """Convert Pinocchio's configuration vector to joint coordinates.

        Args:
            q_pin: Pinocchio configuration, shape (nq,).

        Returns:
            Joint positions [rad or m], shape (nv,); continuous joints as
            ``atan2(sin, cos)`` in ``(-pi, pi]``.
        """
        q_pin = as_vector("q_pin", q_pin, self._nq)
        if not self._has_continuous:
            return q_pin
        q = np.empty(self._nv)
        q[self._plain_v] = q_pin[self._plain_q]
        q[self._cont_v] = np.arctan2(q_pin[self._cont_sin], q_pin[self._cont_cos])
        return q

    def _to_pin(self, q: FloatArray) -> FloatArray:
        return self._dyn.configuration(q)

    def _qv(self, q: Any, v: Any) -> tuple[FloatArray, FloatArray]:
        return as_vector("q", q, self._nv, nq=self._nq), as_vector("v", v, self._nv)

    # ------------------------------------------------------------------ dynamics
    def mass_matrix(self, q: Any) -> FloatArray:
        """Joint-space inertia matrix ``M(q)`` (Property 1: symmetric positive definite).

        Args:
            q: joint positions [rad or m], shape (nv,).

        Returns:
            ``M(q)`` [kg m² / kg], shape (nv, nv), exactly symmetric.
        """
        return self._dyn.mass_matrix(as_vector("q", q, self._nv, nq=self._nq))

    def coriolis_matrix(self, q: Any, v: Any) -> FloatArray:
        """Coriolis/centrifugal matrix ``C(q, q̇)`` built from Christoffel symbols.

        It is linear in ``v``, makes ``Ṁ - 2C`` skew-symmetric (Property 4) and satisfies
        ``C(q, a) b = C(q, b) a`` (Property 5).

        Args:
            q: joint positions [rad or m], shape (nv,).
            v: joint velocities [rad/s or m/s], shape (nv,).

        Returns:
            ``C(q, v)`` [N m s/rad], shape (nv, nv).
        """
        return self._dyn.coriolis_matrix(*self._qv(q, v))

    def gravity(self, q: Any) -> FloatArray:
        """Generalized gravity torque ``G(q)``.

        Args:
            q: joint positions [rad or m], shape (nv,).

        Returns:
            ``G(q)`` [N m or N], shape (nv,).
        """
        return self._dyn.gravity(as_vector("q", q, self._nv, nq=self._nq))

    def friction_torque(self, v: Any) -> FloatArray:
        """Friction torque ``F(v)``.

        Args:
            v: joint velocities [rad/s or m/s], shape (nv,).

        Returns:
            ``F(v)`` [N m or N], shape (nv,).
        """
        return self._friction(as_vector("v", v, self._nv))

    def nonlinear_effects(self, q: Any, v: Any) -> FloatArray:
        """Velocity and gravity terms ``C(q, v) v + G(q) + F(v)``.

        Args:
            q: joint positions [rad or m], shape (nv,).
            v: joint velocities [rad/s or m/s], shape (nv,).

        Returns:
            Torque [N m or N], shape (nv,).
        """
        return self._dyn.nonlinear_effects(*self._qv(q, v))

    def inverse_dynamics(self, q: Any, v: Any, a: Any) -> FloatArray:
        """Joint torque ``τ = M(q) a + C(q, v) v + G(q) + F(v)`` (RNEA + friction).

        Args:
            q: joint positions [rad or m], shape (nv,).
            v: joint velocities [rad/s or m/s], shape (nv,).
            a: joint accelerations [rad/s² or m/s²], shape (nv,).

        Returns:
            ``τ`` [N m or N], shape (nv,).
        """
        q, v = self._qv(q, v)
        return self._dyn.inverse_dynamics(q, v, as_vector("a", a, self._nv))

    def forward_dynamics(self, q: Any, v: Any, tau: Any) -> FloatArray:
        """Joint acceleration ``q̈ = M(q)⁻¹ (τ - C(q, v) v - G(q) - F(v))`` via ABA, O(n).

        Args:
            q: joint positions [rad or m], shape (nv,).
            v: joint velocities [rad/s or m/s], shape (nv,).
            tau: joint torques [N m or N], shape (nv,).

        Returns:
            ``q̈`` [rad/s² or m/s²], shape (nv,).
        """
        q, v = self._qv(q, v)
        return self._dyn.forward_dynamics(q, v, as_vector("tau", tau, self._nv))

    # ------------------------------------------------------------------ helpers
    def _limits_from_model(self) -> JointLimits:
        m = self._model
        lower = np.empty(self._nv)
        upper = np.empty(self._nv)
        lower[self._plain_v] = np.asarray(m.lowerPositionLimit)[self._plain_q]
        upper[self._plain_v] = np.asarray(m.upperPositionLimit)[self._plain_q]
        lower[self._cont_v] = -np.inf
        upper[self._cont_v] = np.inf
        return JointLimits(
            lower, upper, np.abs(np.asarray(m.velocityLimit)), np.abs(np.asarray(m.effortLimit))
        )
