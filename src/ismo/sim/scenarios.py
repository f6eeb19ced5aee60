"""Reusable simulated runs: the paper's Section IV and its disturbance waveforms.

A :class:`Scenario` bundles a plant, a sampled controller, a disturbance and initial
conditions; :meth:`Scenario.run` returns the sampled ground truth (t, q, v, τ, d_ext).

Disturbance waveforms, each a unit-amplitude pulse of 2 s scaled by k_dst:
    * ``"sin"``: (54), sin(π/2 (t − t_on)) for t_on < t ≤ t_on + 2;
    * ``"square"``: (55), 1 for t_on < t ≤ t_on + 2;
    * ``"triangle"``: (56), t − t_on rising for 1 s, then falling for 1 s.

The Section IV disturbance (52) is the ``"sin"`` pulse at onsets 0.5 s and 4 s. As printed,
(52) has two typos: its first case must read 0 ≤ t ≤ 0.5, and the disturbance is zero on
(2.5, 4] (docs/theory.md).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ismo._types import FloatArray
from ismo.errors import InvalidParameterError
from ismo.model.robot import Robot
from ismo.sim.simulation import Controller, Disturbance, SimulationResult, simulate

__all__ = [
    "PANDA_K_DST",
    "PAPER_K_DST",
    "PAPER_K_POS",
    "Scenario",
    "computed_torque_pd",
    "panda_scenario",
    "paper_scenario",
    "pulse_disturbance",
    "scaled_inertia",
    "waveform",
]

#: k_dst of (52) [N m].
PAPER_K_DST = np.array([15.0, 18.0, 12.0])
#: k_pos of the Section IV trajectory [rad].
PAPER_K_POS = np.array([0.5, 0.8, 0.2])
WAVEFORMS = ("sin", "square", "triangle")


def waveform(kind: str, tau: float) -> float:
    """Unit pulse of (54)–(56) at time ``tau`` [s] after its onset; zero outside (0, 2]."""
    if kind not in WAVEFORMS:
        raise InvalidParameterError(
            f"Unknown waveform {kind!r}; choose one of {WAVEFORMS}.", name="kind", value=kind
        )
    if not 0.0 < tau <= 2.0:
        return 0.0
    if kind == "sin":
        return math.sin(0.5 * math.pi * tau)
    if kind == "square":
        return 1.0
    if kind == "triangle":
        return tau if tau <= 1.0 else 2.0 - tau
    raise InvalidParameterError(
        f"Unknown waveform {kind!r}; choose one of {WAVEFORMS}.", name="kind", value=kind
    )


def pulse_disturbance(
    kind: str, amplitude: Sequence[float] | FloatArray, onsets: Sequence[float]
) -> Disturbance:
    """Return d_ext(t) = Σ_i w(t − t_i)·k, pulses of waveform ``kind`` [N m].

    Args:
        kind: ``"sin"`` (54), ``"square"`` (55) or ``"triangle"`` (56).
        amplitude: k_dst, per-joint amplitude [N m].
        onsets: pulse onsets t_i [s].
    """
    if kind not in WAVEFORMS:
        raise InvalidParameterError(
            f"Unknown waveform {kind!r}; choose one of {WAVEFORMS}.", name="kind", value=kind
        )
    k = np.asarray(amplitude, dtype=float).copy()
    ons = tuple(float(t) for t in onsets)

    def d_ext(t: float, q: FloatArray, v: FloatArray) -> FloatArray:
        return sum((waveform(kind, t - t0) for t0 in ons), 0.0) * k

    return d_ext


def computed_torque_pd(
    robot: Robot,
    reference: object,
    kp: float | FloatArray,
    kd: float | FloatArray,
) -> Controller:
    """PD tracking with model feedforward, (51): τ = M(q)(q̈_d + K_D ė + K_P e) + n(q, q̇).

    Args:
        robot: the controller's model.
        reference: callable t -> (q_d [rad], q̇_d [rad/s], q̈_d [rad/s²]).
        kp: proportional gain K_P [1/s²].
        kd: derivative gain K_D [1/s].
    """

    def control(t: float, q: FloatArray, v: FloatArray) -> FloatArray:
        qd, vd, ad = reference(t)  # type: ignore[operator]
        a = ad + kd * (vd - v) + kp * (qd - q)
        return robot.mass_matrix(q) @ a + robot.nonlinear_effects(q, v)

    return control


def paper_reference(t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Section IV trajectory q_d(t) = (1 + sin(π/3 t − π/6)) k_pos and its derivatives."""
    w = math.pi / 3.0
    ph = w * t - math.pi / 6.0
    return (
        (1.0 + math.sin(ph)) * PAPER_K_POS,
        w * math.cos(ph) * PAPER_K_POS,
        -w * w * math.sin(ph) * PAPER_K_POS,
    )


@dataclass(frozen=True)
class Scenario:
    """A simulated run: plant, sampled controller, disturbance and initial state.

    Attributes:
        name: label used in tables and plots.
        plant: the simulated robot (may differ from the observer's model).
        controller: sampled controller τ(t, q, q̇) [N m].
        disturbance: external joint torque d_ext(t, q, q̇) [N m].
        q0: initial joint positions [rad]. v0: initial joint velocities [rad/s].
        duration: run length [s]. dt: sample period [s].
        disturbance_windows: (start, end) intervals [s] where d_ext may be non-zero.
    """

    name: str
    plant: Robot
    controller: Controller
    disturbance: Disturbance
    q0: FloatArray
    v0: FloatArray
    duration: float
    dt: float
    disturbance_windows: tuple[tuple[float, float], ...] = field(default=())

    def run(self, *, substeps: int = 10) -> SimulationResult:
        """Simulate the scenario with ``substeps`` RK4 steps per sample."""
        return simulate(
            self.plant,
            self.controller,
            q0=self.q0,
            v0=self.v0,
            duration=self.duration,
            dt=self.dt,
            disturbance=self.disturbance,
            substeps=substeps,
        )


def paper_scenario(
    kind: str = "sin",
    *,
    dt: float = 1e-3,
    duration: float = 6.0,
    plant: Robot | None = None,
    onsets: Sequence[float] = (0.5, 4.0),
) -> Scenario:
    """The paper's Section IV run on the 3-DOF planar arm.

    Trajectory q_d(t) = (1 + sin(π/3 t − π/6)) k_pos, PD (51) with K_P = 200 I, K_D = 36 I,
    q(0) = [0.25, 0.4, 0.1] rad, q̇(0) = [0.45, 0.73, 0.18] rad/s, and pulses of waveform
    ``kind`` with amplitude k_dst = [15, 18, 12] N m at ``onsets``. The default is (52).

    Args:
        kind: ``"sin"`` (52)/(54), ``"square"`` (55) or ``"triangle"`` (56).
        dt: sample period [s] (the paper uses 1 ms).
        duration: run length [s] (the paper uses 6 s).
        plant: the simulated robot; default the shipped paper arm.
        onsets: pulse onsets [s].
    """
    robot = plant if plant is not None else Robot.paper_arm()
    ctrl = computed_torque_pd(robot, paper_reference, 200.0, 36.0)
    return Scenario(
        name=f"paper-{kind}",
        plant=robot,
        controller=ctrl,
        disturbance=pulse_disturbance(kind, PAPER_K_DST, onsets),
        q0=np.array([0.25, 0.4, 0.1]),
        v0=np.array([0.45, 0.73, 0.18]),
        duration=duration,
        dt=dt,
        disturbance_windows=tuple((t0, t0 + 2.0) for t0 in onsets),
    )


#: Panda home configuration used by :func:`panda_scenario` [rad].
PANDA_Q_HOME = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])
#: Amplitude of the sinusoidal joint motion of :func:`panda_scenario` [rad].
PANDA_K_POS = np.array([0.4, 0.3, 0.4, 0.3, 0.4, 0.3, 0.4])
#: Disturbance amplitude k_dst of :func:`panda_scenario` [N m].
PANDA_K_DST = np.array([6.0, 10.0, 6.0, 8.0, 2.0, 2.0, 1.0])
#: Joint friction of the Panda plant in :func:`panda_scenario`.
PANDA_VISCOUS = np.array([0.6, 0.6, 0.6, 0.6, 0.3, 0.3, 0.3])  # [N m s/rad]
PANDA_COULOMB = np.array([0.5, 0.5, 0.5, 0.5, 0.3, 0.3, 0.3])  # [N m]


def panda_scenario(
    kind: str = "square",
    *,
    dt: float = 1e-3,
    duration: float = 4.0,
    friction: bool = True,
    onsets: Sequence[float] = (1.0,),
) -> Scenario:
    """A Franka Panda run with gravity, a tracking controller and joint friction.

    The 7 arm joints (fingers locked) follow q_d(t) = q_home + k_pos sin(π/2 t) under the
    computed-torque PD (51) with K_P = 100 I [1/s²], K_D = 20 I [1/s], built on the
    frictionless model, so the plant's friction F(q̇) = 0.6/0.3 q̇ + 0.5/0.3 sign(q̇)
    is a disturbance to the controller. Pulses of waveform ``kind`` with amplitude
    ``PANDA_K_DST`` start at ``onsets``. The scenario's plant carries the friction; pass
    ``plant.with_friction(None)`` to an observer for unmodelled friction.

    Args:
        kind: ``"sin"`` (54), ``"square"`` (55) or ``"triangle"`` (56).
        dt: sample period [s].
        duration: run length [s].
        friction: include the joint friction in the plant.
        onsets: pulse onsets [s].
    """
    from ismo.model.friction import Friction

    nominal = Robot.from_example_robot_data(
        "panda", locked_joints=("panda_finger_joint1", "panda_finger_joint2")
    )
    plant = (
        nominal.with_friction(Friction(viscous=PANDA_VISCOUS, coulomb=PANDA_COULOMB))
        if friction
        else nominal
    )
    w = 0.5 * math.pi

    def reference(t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        return (
            PANDA_Q_HOME + math.sin(w * t) * PANDA_K_POS,
            w * math.cos(w * t) * PANDA_K_POS,
            -w * w * math.sin(w * t) * PANDA_K_POS,
        )

    return Scenario(
        name=f"panda-{kind}" + ("" if friction else "-nofriction"),
        plant=plant,
        controller=computed_torque_pd(nominal, reference, 100.0, 20.0),
        disturbance=pulse_disturbance(kind, PANDA_K_DST, onsets),
        q0=PANDA_Q_HOME.copy(),
        v0=w * PANDA_K_POS,
        duration=duration,
        dt=dt,
        disturbance_windows=tuple((t0, t0 + 2.0) for t0 in onsets),
    )


def scaled_inertia(robot: Robot, factor: float) -> Robot:
    """Return a model-mismatch copy of ``robot`` with every body's mass and inertia scaled.

    Each link's mass m and rotational inertia I (about its centre of mass, which is kept)
    become factor·m and factor·I, on a NEW pinocchio model; ``robot.model`` is not
    changed. Use ``factor = 1.1`` or ``0.9`` for ±10 % mismatch. Joint limits and
    friction are kept.

    Args:
        robot: the nominal robot.
        factor: the scale factor [1], > 0.
    """
    import pinocchio as pin

    from ismo._validation import positive_scalar

    f = positive_scalar("factor", factor)
    model = pin.Model(robot.model)
    for i in range(len(model.inertias)):
        body = model.inertias[i]
        model.inertias[i] = pin.Inertia(f * body.mass, body.lever.copy(), f * body.inertia)
    return Robot(
        model,
        joint_limits=robot.joint_limits,
        friction=robot.friction,
        source=f"{robot.source} (mass and inertia x{f:g})",
    )
