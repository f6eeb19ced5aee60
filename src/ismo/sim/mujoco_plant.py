"""MuJoCo as an independent plant: the robot's own URDF simulated by another engine.

The observer's model is Pinocchio; this module loads the SAME URDF into MuJoCo (no meshes,
locked joints made fixed) so that M(q) and the bias forces C(q, q̇) q̇ + G(q) of the two
engines agree to round-off (:meth:`MujocoPlant.compare_dynamics`), then simulates with
MuJoCo's own integrator and constraint solver at a step finer than the observer's
sample period. On top of the rigid-body model (6) the plant can have what the observer
does not know: joint damping, friction loss (dry friction), a real obstacle the arm
collides with, and pushes through ``xfrc_applied``. See ``docs/mujoco.md``.

``mujoco`` is imported lazily: ``import ismo`` works without it, and only building a
:class:`MujocoPlant` raises :class:`~ismo.errors.MissingDependencyError`.
"""

from __future__ import annotations

import importlib
import math
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import NDArray

from ismo._types import FloatArray
from ismo._validation import as_vector, positive_scalar
from ismo.errors import (
    InvalidParameterError,
    MissingDependencyError,
    ObserverDivergedError,
    ShapeError,
    UnsupportedModelError,
    URDFError,
)
from ismo.sim.simulation import warn_effort_limits

if TYPE_CHECKING:
    from ismo.model.robot import Robot
    from ismo.sim.sensors import SensorModel

__all__ = [
    "DynamicsMismatch",
    "MujocoPlant",
    "MujocoRun",
    "Obstacle",
    "Push",
    "mujoco_urdf",
]

#: τ = controller(t [s], q [rad], v [rad/s]) -> commanded torque [N m], shape (nv,).
Controller = Callable[[float, FloatArray, FloatArray], Any]

_INTEGRATORS = ("euler", "implicit", "implicitfast", "rk4")


def _mujoco() -> Any:
    """Import mujoco, or say how to install it."""
    try:
        return importlib.import_module("mujoco")
    except ImportError as exc:
        raise MissingDependencyError(
            "The MuJoCo plant needs the 'mujoco' package, which is not installed; "
            "install it with: pip install 'ismo[mujoco]'."
        ) from exc


def _vec3(name: str, x: Any) -> FloatArray:
    arr = np.array(x, dtype=np.float64).reshape(-1) if np.ndim(x) else np.array([x], float)
    if arr.shape != (3,):
        raise ShapeError(name, (3,), np.shape(x))
    if not np.all(np.isfinite(arr)):
        raise InvalidParameterError(
            f"{name} must be finite, but got {arr.tolist()!r}.", name=name, value=x
        )
    return arr


def _nonneg_per_joint(name: str, x: Any, n: int, unit: str) -> FloatArray:
    arr = np.full(n, float(x)) if np.ndim(x) == 0 else np.array(x, dtype=np.float64)
    if arr.shape != (n,):
        raise ShapeError(
            name, (n,), arr.shape, hint=f"Give a scalar or one value per joint {unit}."
        )
    bad = ~np.isfinite(arr) | (arr < 0.0)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InvalidParameterError(
            f"{name} entry {i} is {arr[i]!r}; it must be finite and >= 0 {unit}.",
            name=name,
            value=x,
        )
    return arr


# ---------------------------------------------------------------------- settings
@dataclass(frozen=True)
class Push:
    """A known external force applied to a link through MuJoCo's ``xfrc_applied``.

    The force is world-aligned, acts at ``point`` (given in the link frame of ``frame``)
    and has a trapezoidal profile: it rises linearly over ``ramp`` from ``start``, holds
    ``force`` and falls over ``ramp`` to zero at ``start + duration``; ``ramp = 0`` is a
    rectangular pulse, active on [start, start + duration).

    Attributes:
        start: onset [s].
        duration: length of the push [s] (> 0, >= 2·ramp).
        force: force on the robot, world frame, shape (3,) [N].
        frame: URDF link that is pushed (a MuJoCo body of the same name).
        point: point of application in the link frame, shape (3,) [m].
        ramp: rise and fall time [s].
    """

    start: float
    duration: float
    force: Any
    frame: str = "panda_hand"
    point: Any = (0.0, 0.0, 0.0)
    ramp: float = 0.0

    def __post_init__(self) -> None:
        """Validate times, force and point; store float arrays."""
        start = float(self.start)
        if not math.isfinite(start):
            raise InvalidParameterError(
                f"Push start must be finite [s], but got {start!r}.",
                name="start",
                value=self.start,
            )
        object.__setattr__(self, "start", start)
        object.__setattr__(self, "duration", positive_scalar("duration", self.duration))
        ramp = float(self.ramp)
        if not math.isfinite(ramp) or ramp < 0.0 or 2.0 * ramp > self.duration:
            raise InvalidParameterError(
                f"Push ramp must be in [0, duration/2] = [0, {self.duration / 2}] [s], "
                f"but got {self.ramp!r}.",
                name="ramp",
                value=self.ramp,
            )
        object.__setattr__(self, "ramp", ramp)
        object.__setattr__(self, "force", _vec3("force", self.force))
        object.__setattr__(self, "point", _vec3("point", self.point))
        if not isinstance(self.frame, str) or not self.frame:
            raise InvalidParameterError(
                f"Push frame must be a link name, got {self.frame!r}.",
                name="frame",
                value=self.frame,
            )

    def scale(self, t: float) -> float:
        """Profile in [0, 1] at time ``t`` [s]."""
        u = t - self.start
        if u < 0.0 or u >= self.duration:
            return 0.0
        if self.ramp <= 0.0:
            return 1.0
        return min(1.0, u / self.ramp, (self.duration - u) / self.ramp)


@dataclass(frozen=True)
class Obstacle:
    """A fixed obstacle in the world and the collision sphere on the robot that hits it.

    The URDF's own collision meshes are dropped; collisions happen only between one
    sphere attached to ``collider_frame`` and this obstacle (no self-collision, no floor).
    The geometries add no mass (``inertiafromgeom`` is off).

    Attributes:
        shape: ``"box"`` or ``"sphere"``.
        size: half-extents (3,) of a box, or (1,) radius of a sphere [m].
        position: centre of the obstacle in the world frame, shape (3,) [m].
        collider_frame: URDF link carrying the collision sphere.
        collider_radius: radius of the collision sphere [m].
        collider_offset: centre of the sphere in the link frame, shape (3,) [m].
        friction: sliding friction coefficient of the contact [1].
    """

    shape: Literal["box", "sphere"] = "box"
    size: Any = (0.1, 0.1, 0.1)
    position: Any = (0.5, 0.0, 0.3)
    collider_frame: str = "panda_hand"
    collider_radius: float = 0.04
    collider_offset: Any = (0.0, 0.0, 0.06)
    friction: float = 0.5

    def __post_init__(self) -> None:
        """Validate shape, sizes and positions."""
        if self.shape not in ("box", "sphere"):
            raise InvalidParameterError(
                f"Obstacle shape must be 'box' or 'sphere', but got {self.shape!r}.",
                name="shape",
                value=self.shape,
            )
        size = np.array(self.size, dtype=np.float64).reshape(-1)
        want = 3 if self.shape == "box" else 1
        if size.shape != (want,):
            raise ShapeError("size", (want,), size.shape, hint=f"A {self.shape} needs {want}.")
        if not np.all(np.isfinite(size)) or np.any(size <= 0.0):
            raise InvalidParameterError(
                f"Obstacle size must be > 0 [m], got {size.tolist()!r}.",
                name="size",
                value=self.size,
            )
        object.__setattr__(self, "size", size)
        object.__setattr__(self, "position", _vec3("position", self.position))
        object.__setattr__(self, "collider_offset", _vec3("collider_offset", self.collider_offset))
        object.__setattr__(
            self, "collider_radius", positive_scalar("collider_radius", self.collider_radius)
        )
        object.__setattr__(self, "friction", positive_scalar("friction", self.friction))


@dataclass(frozen=True)
class DynamicsMismatch:
    """Largest differences between Pinocchio and MuJoCo at one state.

    Attributes:
        mass_matrix: max |M_pin(q) − M_mj(q)| [kg m²].
        bias: max |(C q̇ + G)_pin − qfrc_bias_mj| [N m].
    """

    mass_matrix: float
    bias: float


@dataclass(frozen=True)
class MujocoRun:
    """Sampled result of :meth:`MujocoPlant.simulate`; per-joint arrays are (N, nv).

    ``tau_ext_true`` is the external joint torque the observer should estimate: the
    joint-space torque of obstacle contacts (the contact rows of ``qfrc_constraint``)
    plus Jᵀ of the pushes. Joint-limit and friction-loss constraint rows, joint damping
    and the commanded torque are NOT external (see ``docs/mujoco.md``). All truth values
    are evaluated at t_k on the state at t_k with the torque τ_k that is then held.

    Attributes:
        t: sample times t_k = k·dt, shape (N,) [s].
        q: sampled joint positions the observer sees (after ``quantization``) [rad].
        q_true: true joint positions [rad].
        velocity: true joint velocities [rad/s] (``v`` is its deprecated alias).
        tau: commanded torque τ_k, held over [t_k, t_{k+1}) [N m].
        tau_ext_true: tau_contact + tau_push [N m].
        tau_contact: joint torque of the obstacle contact forces [N m].
        tau_push: Jᵀ(q) F of the pushes [N m].
        tau_friction: joint torque of damping and friction loss (not external) [N m].
        push_force: total applied push force, world frame, shape (N, 3) [N].
        contact_force: total obstacle contact force on the robot, world frame, (N, 3) [N].
        contact_active: a push or an obstacle contact is acting, shape (N,) bool.
        dt: sample period [s].
        timestep: MuJoCo integration step [s].
    """

    t: FloatArray
    q: FloatArray
    q_true: FloatArray
    velocity: FloatArray
    tau: FloatArray
    tau_ext_true: FloatArray
    tau_contact: FloatArray
    tau_push: FloatArray
    tau_friction: FloatArray
    push_force: FloatArray
    contact_force: FloatArray
    contact_active: NDArray[np.bool_]
    dt: float
    timestep: float = field(default=1e-4)

    @property
    def v(self) -> FloatArray:
        """Deprecated name of :attr:`velocity` [rad/s]; removed in the next release."""
        warnings.warn(
            "MujocoRun.v is deprecated and will be removed in the next release; use "
            ".velocity "
            "(the name ObserverResult uses for the joint velocity).",
            DeprecationWarning,
            stacklevel=2,
        )
        return self.velocity


# ---------------------------------------------------------------------- URDF
def _urdf_path(robot: Robot) -> Path:
    source = robot.source
    if source.startswith("example-robot-data:"):
        import example_robot_data

        return Path(example_robot_data.load(source.split(":", 1)[1]).urdf)
    return Path(source)


def mujoco_urdf(urdf: str | Path, keep_joints: Sequence[str]) -> str:
    """Return a mesh-free copy of a URDF for MuJoCo, with the other joints made fixed.

    ``<visual>`` and ``<collision>`` elements are removed (dynamics need no meshes), every
    movable joint not in ``keep_joints`` becomes a fixed joint at coordinate 0 (Pinocchio's
    ``buildReducedModel`` locks joints at the neutral configuration, which is 0 for
    revolute and prismatic joints), and a ``<mujoco><compiler>`` element turns off
    everything that would change the inertias: ``balanceinertia``, ``inertiafromgeom``
    and ``fusestatic`` (so every link stays a MuJoCo body of the same name).

    Args:
        urdf: the URDF file the Robot was built from.
        keep_joints: the Robot's joint names.

    Returns:
        The URDF text.
    """
    try:
        root = ET.parse(str(urdf)).getroot()
    except (ET.ParseError, OSError) as exc:
        raise URDFError(f"Cannot read URDF {str(urdf)!r} for MuJoCo: {exc}.") from exc
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                link.remove(el)
    keep = set(keep_joints)
    for joint in root.iter("joint"):
        if joint.get("type") != "fixed" and joint.get("name") not in keep:
            joint.set("type", "fixed")
            for tag in ("limit", "mimic", "axis", "dynamics", "safety_controller", "calibration"):
                for el in joint.findall(tag):
                    joint.remove(el)
    for old in root.findall("mujoco"):
        root.remove(old)
    mj = ET.Element("mujoco")
    ET.SubElement(
        mj,
        "compiler",
        discardvisual="true",
        fusestatic="false",
        balanceinertia="false",
        inertiafromgeom="false",
        strippath="false",
    )
    root.insert(0, mj)  # MuJoCo's URDF reader wants <mujoco> before the links
    return ET.tostring(root, encoding="unicode")


# ---------------------------------------------------------------------- plant
class MujocoPlant:
    """The robot's URDF in MuJoCo, an independent plant for the observers.

    Model: MuJoCo integrates M(q) q̈ + C(q, q̇) q̇ + G(q) = τ + J_cᵀ f_c + Jᵀ F_push
    − D q̇ − f_loss, i.e. (6) with the external torque made of contact and push forces,
    plus joint damping D and friction loss f_loss (a dry-friction constraint) that the
    observer's model does not contain. τ is applied as ``qfrc_applied``, held over each
    sample period dt (zero-order hold), and integrated with ``timestep`` < dt.

    Args:
        robot: the robot (its URDF is found from ``robot.source``; joints not in
            ``robot.joint_names`` are made fixed, as Pinocchio locked them).
        timestep: MuJoCo integration step [s].
        joint_damping: viscous damping D per joint [N m s/rad], scalar or (nv,); None = 0
            (the URDF's ``<dynamics damping>`` is overridden so the plant matches the
            rigid-body model unless asked otherwise).
        friction_loss: dry friction per joint [N m], scalar or (nv,); None = 0.
        obstacle: an obstacle the arm can hit, or None.
        integrator: MuJoCo integrator: ``"implicitfast"`` (default), ``"implicit"``,
            ``"euler"`` or ``"rk4"``.
        urdf: override of the URDF file (default: found from ``robot.source``).

    Raises:
        MissingDependencyError: mujoco is not installed.
        UnsupportedModelError: MuJoCo's model does not have the Robot's joints.
    """

    def __init__(
        self,
        robot: Robot,
        *,
        timestep: float = 1e-4,
        joint_damping: Any = None,
        friction_loss: Any = None,
        obstacle: Obstacle | None = None,
        integrator: str = "implicitfast",
        urdf: str | Path | None = None,
    ) -> None:
        """Load the URDF into MuJoCo; see the class docstring for the arguments."""
        mujoco = _mujoco()
        self._mj = mujoco
        self.robot = robot
        n = robot.nv
        self.timestep = positive_scalar("timestep", timestep)
        self.joint_damping = (
            np.zeros(n)
            if joint_damping is None
            else _nonneg_per_joint("joint_damping", joint_damping, n, "[N m s/rad]")
        )
        self.friction_loss = (
            np.zeros(n)
            if friction_loss is None
            else _nonneg_per_joint("friction_loss", friction_loss, n, "[N m]")
        )
        if obstacle is not None and not isinstance(obstacle, Obstacle):
            raise InvalidParameterError(
                f"obstacle must be an ismo.sim.mujoco_plant.Obstacle or None, got {obstacle!r}.",
                name="obstacle",
                value=obstacle,
            )
        self.obstacle = obstacle
        if integrator not in _INTEGRATORS:
            raise InvalidParameterError(
                f"integrator must be one of {_INTEGRATORS}, but got {integrator!r}.",
                name="integrator",
                value=integrator,
            )
        self.integrator = integrator
        self.urdf = Path(urdf) if urdf is not None else _urdf_path(robot)
        text = mujoco_urdf(self.urdf, robot.joint_names)
        try:
            spec = mujoco.MjSpec.from_string(text)
        except ValueError as exc:
            raise URDFError(f"MuJoCo cannot read URDF {str(self.urdf)!r}: {exc}") from exc
        if obstacle is not None:
            self._add_obstacle(spec, obstacle)
        try:
            model = spec.compile()
        except ValueError as exc:
            raise URDFError(f"MuJoCo cannot compile URDF {str(self.urdf)!r}: {exc}") from exc
        names = [model.joint(i).name for i in range(model.njnt)]
        if model.nv != n or sorted(names) != sorted(robot.joint_names):
            raise UnsupportedModelError(
                f"MuJoCo built joints {names} from {str(self.urdf)!r}, but the Robot has "
                f"{list(robot.joint_names)}; pass urdf= with the file the Robot came from."
            )
        self._qadr = np.array([model.joint(j).qposadr[0] for j in robot.joint_names], np.intp)
        self._dadr = np.array([model.joint(j).dofadr[0] for j in robot.joint_names], np.intp)
        model.opt.timestep = self.timestep
        model.opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{integrator.upper()}")
        model.opt.jacobian = mujoco.mjtJacobian.mjJAC_DENSE  # efc_J as an (nefc, nv) matrix
        model.opt.gravity[:] = np.asarray(robot.model.gravity.linear, dtype=np.float64)
        model.dof_damping[self._dadr] = self.joint_damping
        model.dof_frictionloss[self._dadr] = self.friction_loss
        model.dof_armature[:] = 0.0
        self.model = model
        self.data = mujoco.MjData(model)
        self._check_data = mujoco.MjData(model)
        cnstr = mujoco.mjtConstraint
        self._contact_types = (
            int(cnstr.mjCNSTR_CONTACT_FRICTIONLESS),
            int(cnstr.mjCNSTR_CONTACT_PYRAMIDAL),
            int(cnstr.mjCNSTR_CONTACT_ELLIPTIC),
        )

    def _add_obstacle(self, spec: Any, obstacle: Obstacle) -> None:
        mujoco = self._mj
        body = spec.body(obstacle.collider_frame)
        if body is None:
            names = ", ".join(repr(b.name) for b in spec.bodies if b.name)
            raise InvalidParameterError(
                f"Obstacle collider_frame {obstacle.collider_frame!r} is not a link of "
                f"{str(self.urdf)!r}; valid links are: {names}.",
                name="collider_frame",
                value=obstacle.collider_frame,
            )
        friction = [obstacle.friction, 0.005, 0.0001]
        body.add_geom(
            name="ismo_collider",
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[obstacle.collider_radius, 0.0, 0.0],
            pos=obstacle.collider_offset,
            contype=1,
            conaffinity=0,
            friction=friction,
        )
        size = obstacle.size if obstacle.shape == "box" else [obstacle.size[0], 0.0, 0.0]
        spec.worldbody.add_geom(
            name="ismo_obstacle",
            type=mujoco.mjtGeom.mjGEOM_BOX
            if obstacle.shape == "box"
            else mujoco.mjtGeom.mjGEOM_SPHERE,
            size=list(size),
            pos=obstacle.position,
            contype=0,
            conaffinity=1,
            friction=friction,
        )

    # -- model checks --------------------------------------------------------------------
    def _set_state(self, data: Any, q: FloatArray, v: FloatArray) -> None:
        data.qpos[self._qadr] = q
        data.qvel[self._dadr] = v

    def mass_matrix(self, q: Any) -> FloatArray:
        """MuJoCo's joint-space inertia M(q) in Robot joint order [kg m²], (nv, nv)."""
        mj, d = self._mj, self._check_data
        n = self.robot.nv
        self._set_state(d, as_vector("q", q, n), np.zeros(n))
        mj.mj_forward(self.model, d)
        full = np.zeros((self.model.nv, self.model.nv))
        mj.mj_fullM(self.model, d, full)
        return full[np.ix_(self._dadr, self._dadr)]

    def bias_forces(self, q: Any, v: Any) -> FloatArray:
        """MuJoCo's ``qfrc_bias`` = C(q, q̇) q̇ + G(q) in Robot joint order [N m], (nv,)."""
        mj, d = self._mj, self._check_data
        n = self.robot.nv
        self._set_state(d, as_vector("q", q, n), as_vector("v", v, n))
        mj.mj_forward(self.model, d)
        return np.array(d.qfrc_bias[self._dadr])

    def compare_dynamics(self, q: Any, v: Any) -> DynamicsMismatch:
        """Compare MuJoCo's M and bias forces with the Robot's (Pinocchio) at (q, v).

        Args:
            q: joint positions [rad], shape (nv,).
            v: joint velocities [rad/s], shape (nv,).

        Returns:
            The largest absolute differences; both are round-off (< 1e-9) when the
            two engines read the same model.
        """
        robot = self.robot
        m_err = np.abs(self.mass_matrix(q) - robot.mass_matrix(q)).max()
        h_pin = robot.nonlinear_effects(q, v) - robot.friction_torque(v)
        b_err = np.abs(self.bias_forces(q, v) - h_pin).max()
        return DynamicsMismatch(mass_matrix=float(m_err), bias=float(b_err))

    # -- simulation ----------------------------------------------------------------------
    def _body_id(self, name: str) -> int:
        bid = int(self._mj.mj_name2id(self.model, self._mj.mjtObj.mjOBJ_BODY, name))
        if bid < 0:
            names = ", ".join(repr(self.model.body(i).name) for i in range(1, self.model.nbody))
            raise InvalidParameterError(
                f"Push frame {name!r} is not a link of {str(self.urdf)!r}; valid links are: "
                f"{names}.",
                name="frame",
                value=name,
            )
        return bid

    def _apply_pushes(self, pushes: Sequence[tuple[Push, int]], t: float) -> FloatArray:
        """Write the pushes at time t into xfrc_applied (kinematics must be current)."""
        d = self.data
        d.xfrc_applied[:] = 0.0
        total = np.zeros(3)
        for push, bid in pushes:
            a = push.scale(t)
            if a == 0.0:
                continue
            f = a * push.force
            # xfrc_applied acts at the body's CoM: move the force there with its moment.
            point = d.xpos[bid] + d.xmat[bid].reshape(3, 3) @ push.point
            d.xfrc_applied[bid, :3] += f
            d.xfrc_applied[bid, 3:] += np.cross(point - d.xipos[bid], f)
            total += f
        return total

    def simulate(
        self,
        controller: Controller,
        *,
        q0: Any,
        v0: Any,
        duration: float,
        dt: float,
        pushes: Sequence[Push] = (),
        quantization: SensorModel | None = None,
    ) -> MujocoRun:
        """Simulate a sampled controller on the MuJoCo plant.

        At each t_k = k·dt the controller is evaluated on the TRUE state (as in
        :func:`ismo.simulate`), its torque is held over dt, and MuJoCo takes
        dt/timestep steps; pushes are re-evaluated at every MuJoCo step. The observer
        should be given only ``run.q`` (sampled, quantised) and ``run.tau``.

        Args:
            controller: τ = controller(t [s], q [rad], v [rad/s]) [N m].
            q0: initial joint positions [rad], shape (nv,).
            v0: initial joint velocities [rad/s], shape (nv,).
            duration: simulated time [s]; round(duration/dt) + 1 samples.
            dt: sample period [s]; an integer multiple of ``timestep``.
            pushes: known external forces through ``xfrc_applied``.
            quantization: sensor model(s) applied to the sampled positions, e.g.
                ``EncoderQuantization.paper()``; None gives q = q_true.

        Returns:
            The run with its ground truth.

        Warns:
            EffortLimitWarning: once per run, if the controller commanded torques beyond
                the robot's effort limits, as :func:`ismo.simulate` does.

        Raises:
            InvalidParameterError: dt is not a multiple of the timestep.
            ObserverDivergedError: the plant state became non-finite.
        """
        mj, m, d = self._mj, self.model, self.data
        robot = self.robot
        n = robot.nv
        dt = positive_scalar("dt", dt)
        duration = positive_scalar("duration", duration)
        sub = int(round(dt / self.timestep))
        if sub < 1 or abs(sub * self.timestep - dt) > 1e-9 * dt:
            raise InvalidParameterError(
                f"dt = {dt!r} s must be an integer multiple of the MuJoCo timestep "
                f"{self.timestep!r} s; choose timestep = dt / k.",
                name="dt",
                value=dt,
            )
        push_list = []
        for p in pushes:
            if not isinstance(p, Push):
                raise InvalidParameterError(
                    f"pushes must be ismo.sim.mujoco_plant.Push, got {p!r}.", name="pushes", value=p
                )
            push_list.append((p, self._body_id(p.frame)))
        n_samples = int(round(duration / dt)) + 1
        mj.mj_resetData(m, d)
        q_start = as_vector("q0", q0, n, nq=self.robot.nq)
        self._set_state(d, q_start, as_vector("v0", v0, n))
        dadr, qadr = self._dadr, self._qadr
        jacp = np.zeros((3, m.nv))
        out = {
            k: np.zeros((n_samples, n)) for k in ("q", "v", "tau", "contact", "push", "friction")
        }
        push_force = np.zeros((n_samples, 3))
        contact_force = np.zeros((n_samples, 3))
        active = np.zeros(n_samples, dtype=bool)
        collider = (
            int(mj.mj_name2id(m, mj.mjtObj.mjOBJ_GEOM, "ismo_collider"))
            if self.obstacle is not None
            else -1
        )
        frc6 = np.zeros(6)
        h = self.timestep
        for k in range(n_samples):
            t = k * dt
            q = np.array(d.qpos[qadr])
            v = np.array(d.qvel[dadr])
            tau = as_vector("controller output", controller(t, q, v), n)
            d.time = t
            d.qfrc_applied[:] = 0.0
            d.qfrc_applied[dadr] = tau
            mj.mj_kinematics(m, d)
            f_push = self._apply_pushes(push_list, t)
            mj.mj_forward(m, d)
            # Truth at t_k, on the state at t_k with tau_k (the forces of the next step).
            out["q"][k] = q
            out["v"][k] = v
            out["tau"][k] = tau
            push_force[k] = f_push
            tau_push = np.zeros(m.nv)
            for push, bid in push_list:
                a = push.scale(t)
                if a == 0.0:
                    continue
                point = d.xpos[bid] + d.xmat[bid].reshape(3, 3) @ push.point
                mj.mj_jac(m, d, jacp, None, point, bid)
                tau_push += jacp.T @ (a * push.force)
            out["push"][k] = tau_push[dadr]
            nefc = int(d.nefc)
            if nefc:
                jac = np.asarray(d.efc_J).reshape(-1)[: nefc * m.nv].reshape(nefc, m.nv)
                force = np.asarray(d.efc_force)[:nefc]
                types = np.asarray(d.efc_type)[:nefc]
                is_contact = np.isin(types, self._contact_types)
                is_fric = types == int(mj.mjtConstraint.mjCNSTR_FRICTION_DOF)
                out["contact"][k] = (jac[is_contact].T @ force[is_contact])[dadr]
                out["friction"][k] = (jac[is_fric].T @ force[is_fric])[dadr]
                if is_contact.any() and np.any(force[is_contact] != 0.0):
                    active[k] = True
            out["friction"][k] -= m.dof_damping[dadr] * v
            for i in range(int(d.ncon)):
                con = d.contact[i]
                if collider not in (int(con.geom1), int(con.geom2)):
                    continue
                mj.mj_contactForce(m, d, i, frc6)
                # frc6 is in the contact frame (rows of con.frame); it acts on geom2.
                f_world = con.frame.reshape(3, 3).T @ frc6[:3]
                contact_force[k] += f_world if int(con.geom2) == collider else -f_world
            active[k] |= bool(np.any(f_push != 0.0))
            if k == n_samples - 1:
                break
            for j in range(sub):
                if push_list and j > 0:
                    mj.mj_kinematics(m, d)
                    self._apply_pushes(push_list, t + j * h)
                mj.mj_step(m, d)
            if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
                raise ObserverDivergedError(
                    f"The MuJoCo plant diverged after sample {k} (t = {t:.4f} s); "
                    "check the controller gains and the timestep.",
                    step=k,
                )
        warn_effort_limits(robot, out["tau"])
        q_true = out["q"]
        q_meas = q_true.copy() if quantization is None else _measure(q_true, quantization)
        return MujocoRun(
            t=np.arange(n_samples, dtype=np.float64) * dt,
            q=q_meas,
            q_true=q_true,
            velocity=out["v"],
            tau=out["tau"],
            tau_ext_true=out["contact"] + out["push"],
            tau_contact=out["contact"],
            tau_push=out["push"],
            tau_friction=out["friction"],
            push_force=push_force,
            contact_force=contact_force,
            contact_active=active,
            dt=dt,
            timestep=self.timestep,
        )


def _measure(q: FloatArray, quantization: Any) -> FloatArray:
    from ismo.sim.sensors import measure

    models = tuple(quantization) if isinstance(quantization, (tuple, list)) else (quantization,)
    return measure(q, *models)
