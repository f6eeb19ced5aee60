"""Force-sensorless admittance control with an observer in the loop (Section V.C, (57)).

The admittance law (57) shapes a joint reference q_r from the desired trajectory q_d and
the observer's external torque estimate d̂_ext::

    q̇_r = q̇_d + K_d⁻¹ (K_p (q_d − q_r) + d̂_ext)                          (57)

and an inner computed-torque loop (Section V.C, the law under (57)) tracks q_r using the
observer's velocity estimate x̂2 instead of a measured velocity::

    τ = M̂(q) (q̈_r + K_D ė_r + K_P e_r) + Ĉ(q, x̂2) x̂2 + Ĝ(q) + F̂(x̂2),
    e_r = q_r − q,  ė_r = q̇_r − x̂2.

The paper prints the inner law without Ĝ; on a robot with gravity it is needed (as in (51)).

Discretisation. With z = q_r − q_d, (57) reads ż = −K_d⁻¹K_p z + K_d⁻¹ d̂_ext. It is
integrated exactly over each sample with d̂_ext held (zero-order hold),
z_{k+1} = e^{−a dt} z_k + (1 − e^{−a dt}) K_p⁻¹ d̂_ext,k with a = K_p/K_d per joint, so
the reference itself is stable for every K_d > 0 and any instability comes from the
observer loop. q̈_r = q̈_d − a (q̇_r − q̇_d) omits the derivative of d̂_ext (which
would amplify the estimate's noise).

Stability. d̂_ext lags d_ext through the filter (25) and the boundary layers (50), so the
loop is not stable for all K_d, K_p, as the paper warns; ``examples/admittance.py`` sweeps
K_d downward to find the limit.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ismo._types import FloatArray
from ismo._validation import as_vector, positive_diagonal, positive_scalar
from ismo.errors import InvalidParameterError, NonFiniteError, ObserverDivergedError
from ismo.sim.simulation import Disturbance, simulate

if TYPE_CHECKING:
    from ismo.model.robot import Robot
    from ismo.observers.base import Observer

__all__ = [
    "AdmittanceController",
    "AdmittanceResult",
    "AdmittanceSettings",
    "Reference",
    "constant_reference",
    "simulate_admittance",
]

#: reference(t [s]) -> (q_d [rad], q̇_d [rad/s], q̈_d [rad/s²]), each shape (nv,).
Reference = Callable[[float], tuple[FloatArray, FloatArray, FloatArray]]


def _gain(name: str, value: Any) -> float | FloatArray:
    """Validate a scalar or per-joint positive gain; keep its form."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        return positive_scalar(name, value)
    return positive_diagonal(name, arr, arr.shape[0])


@dataclass(frozen=True)
class AdmittanceSettings:
    """Gains of the admittance law (57) and of its inner tracking loop.

    Each gain is a scalar (times the identity) or a per-joint vector (a diagonal matrix).

    Attributes:
        kp: admittance stiffness K_p of (57) [N m/rad]; the paper uses 50 I.
        kd: admittance damping K_d of (57) [N m s/rad]; the paper uses 50 I.
        KP: inner proportional gain K_P [1/s²], as in (51); default 200.
        KD: inner derivative gain K_D [1/s], as in (51); default 36.
    """

    kp: float | FloatArray = 50.0
    kd: float | FloatArray = 50.0
    KP: float | FloatArray = 200.0
    KD: float | FloatArray = 36.0

    def __post_init__(self) -> None:
        """Check that every gain is finite and positive."""
        for name in ("kp", "kd", "KP", "KD"):
            object.__setattr__(self, name, _gain(name, getattr(self, name)))

    def resolved(self, nv: int) -> dict[str, FloatArray]:
        """Return the four gains as (nv,) diagonals."""
        return {n: positive_diagonal(n, getattr(self, n), nv) for n in ("kp", "kd", "KP", "KD")}


def constant_reference(q_d: Any) -> Reference:
    """A reference that holds ``q_d`` [rad] at rest."""
    q = np.array(q_d, dtype=np.float64)
    zero = np.zeros_like(q)

    def reference(t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        return q, zero, zero

    return reference


class AdmittanceController:
    """The sensorless admittance controller (57) with its computed-torque inner loop.

    See the module docstring for the equations and their discretisation.

    Args:
        robot: the controller's model (M̂, Ĉ, Ĝ, F̂).
        settings: gains.
        dt: sample period [s].
    """

    def __init__(self, robot: Robot, settings: AdmittanceSettings, dt: float) -> None:
        """Resolve the gains and reset the reference state."""
        if not isinstance(settings, AdmittanceSettings):
            raise InvalidParameterError(
                f"settings must be an ismo.sim.control.AdmittanceSettings, but got "
                f"{type(settings).__name__}.",
                name="settings",
                value=settings,
            )
        self.robot = robot
        self.settings = settings
        self.dt = positive_scalar("dt", dt)
        self.nv = int(robot.nv)
        g = settings.resolved(self.nv)
        self._kp, self._kd, self._KP, self._KD = g["kp"], g["kd"], g["KP"], g["KD"]
        self._a = self._kp / self._kd
        self._decay = np.exp(-self._a * self.dt)
        self._z = np.zeros(self.nv)
        #: q_r at the last step [rad].
        self.q_r = np.zeros(self.nv)
        #: q̇_r at the last step [rad/s].
        self.v_r = np.zeros(self.nv)

    def reset(self, offset: Any = None) -> None:
        """Restart with q_r = q_d + ``offset`` [rad] (default 0)."""
        self._z = np.zeros(self.nv) if offset is None else as_vector("offset", offset, self.nv)

    @property
    def offset(self) -> FloatArray:
        """Admittance deflection z = q_r − q_d for the next step [rad] (a copy)."""
        return self._z.copy()

    def step(
        self,
        t: float,
        q: Any,
        velocity_estimate: Any,
        tau_ext_estimate: Any,
        reference: Reference | tuple[Any, Any, Any],
    ) -> FloatArray:
        """Compute the torque at one sample and advance the reference (57) by one period.

        Args:
            t: sample time [s].
            q: measured joint positions [rad], shape (nv,).
            velocity_estimate: observer's x̂2 [rad/s], shape (nv,).
            tau_ext_estimate: observer's d̂_ext [N m], shape (nv,).
            reference: ``reference(t) -> (q_d, q̇_d, q̈_d)`` or that tuple at ``t``.

        Returns:
            The commanded torque τ [N m], shape (nv,).
        """
        n = self.nv
        q = as_vector("q", q, n)
        v_hat = as_vector("velocity_estimate", velocity_estimate, n)
        d_hat = as_vector("tau_ext_estimate", tau_ext_estimate, n)
        ref = reference(t) if callable(reference) else reference
        q_d = as_vector("q_d", ref[0], n)
        v_d = as_vector("qd_d", ref[1], n)
        a_d = as_vector("qdd_d", ref[2], n)
        z = self._z
        q_r = q_d + z
        v_r = v_d + (d_hat - self._kp * z) / self._kd  # (57)
        a_r = a_d - self._a * (v_r - v_d)
        a_cmd = a_r + self._KD * (v_r - v_hat) + self._KP * (q_r - q)
        # M̂ a + Ĉ(q, x̂2) x̂2 + Ĝ + F̂(x̂2) in one RNEA call.
        tau = self.robot.inverse_dynamics(q, v_hat, a_cmd)
        self.q_r = q_r
        self.v_r = v_r
        # Exact ZOH step of ż = −a z + d̂/K_d.
        self._z = self._decay * z + (1.0 - self._decay) * d_hat / self._kp
        return tau


@dataclass(frozen=True)
class AdmittanceResult:
    """A closed-loop admittance run; per-joint arrays have shape (N, nv).

    Attributes:
        t: sample times [s], shape (N,).
        q: true joint positions [rad].
        velocity: true joint velocities [rad/s] (``v`` is its deprecated alias).
        tau: commanded torque [N m].
        tau_ext: true external joint torque [N m].
        q_d: desired positions [rad].
        q_r: admittance reference positions (57) [rad].
        velocity_hat: observer's velocity estimate used by the controller [rad/s].
        tau_ext_hat: observer's external torque estimate used by (57) [N m].
        dt: sample period [s].
    """

    t: FloatArray
    q: FloatArray
    velocity: FloatArray
    tau: FloatArray
    tau_ext: FloatArray
    q_d: FloatArray
    q_r: FloatArray
    velocity_hat: FloatArray
    tau_ext_hat: FloatArray
    dt: float

    @property
    def v(self) -> FloatArray:
        """Deprecated name of :attr:`velocity` [rad/s]; removed in the next release."""
        warnings.warn(
            "AdmittanceResult.v is deprecated and will be removed in the next release; use "
            ".velocity "
            "(the name ObserverResult uses for the joint velocity).",
            DeprecationWarning,
            stacklevel=2,
        )
        return self.velocity


def simulate_admittance(
    robot: Robot,
    observer: Observer,
    settings: AdmittanceSettings,
    reference: Reference,
    *,
    push: Disturbance | None,
    duration: float,
    dt: float,
    substeps: int = 10,
    plant: Robot | None = None,
    q0: Any = None,
    v0: Any = None,
) -> AdmittanceResult:
    """Simulate plant, observer and admittance controller together, sample by sample.

    The plant is :func:`ismo.sim.simulation.simulate` (RK4, ZOH torque). At each sample t_k
    the observer first processes q_k (:meth:`~ismo.Observer.observe`, which needs only
    τ_0..τ_{k−1}), the controller computes τ_k from that estimate of sample k, and the
    observer takes τ_k (:meth:`~ismo.Observer.command`), held over [t_k, t_{k+1}): the
    loop has no one-sample delay. The controller never sees the true velocity.

    Args:
        robot: the controller's model.
        observer: the observer (e.g. an ISMO); it is reset at the start.
        settings: admittance gains.
        reference: ``reference(t) -> (q_d, q̇_d, q̈_d)``.
        push: external joint torque d_ext(t, q, v) [N m] applied to the plant, or None.
        duration: simulated time [s].
        dt: sample period of controller and observer [s]; must equal ``observer.dt``.
        substeps: RK4 steps per sample.
        plant: the simulated robot; default ``robot``.
        q0: initial positions [rad]; default q_d(0).
        v0: initial velocities [rad/s]; default q̇_d(0).

    Returns:
        The run, including q_r, q_d and the estimates the controller used.

    Raises:
        ObserverDivergedError: the plant or the observer diverged (an unstable loop); its
            ``step`` is the sample index.
    """
    dt = positive_scalar("dt", dt)
    if not math.isclose(dt, observer.dt, rel_tol=1e-12):
        raise InvalidParameterError(
            f"dt = {dt!r} s differs from the observer's dt = {observer.dt!r} s; build the "
            "observer with the controller's sample period.",
            name="dt",
            value=dt,
        )
    nv = robot.nv
    ctrl = AdmittanceController(robot, settings, dt)
    qd0, vd0, _ = reference(0.0)
    q_start = as_vector("q0", qd0 if q0 is None else q0, nv, nq=robot.nq)
    v_start = as_vector("v0", vd0 if v0 is None else v0, nv)
    observer.reset(q_start)
    log_qd: list[FloatArray] = []
    log_qr: list[FloatArray] = []
    log_v: list[FloatArray] = []
    log_d: list[FloatArray] = []

    def control(t: float, q: FloatArray, v: FloatArray) -> FloatArray:
        # v (the true velocity) is deliberately unused: the loop is velocity-sensorless.
        est = observer.observe(q)
        ref = reference(t)
        tau = ctrl.step(t, q, est.velocity, est.tau_ext, ref)
        observer.command(tau)
        log_qd.append(np.asarray(ref[0], dtype=np.float64))
        log_qr.append(ctrl.q_r)
        log_v.append(est.velocity)
        log_d.append(est.tau_ext)
        return tau

    try:
        sim = simulate(
            plant if plant is not None else robot,
            control,
            q0=q_start,
            v0=v_start,
            duration=duration,
            dt=dt,
            disturbance=push,
            substeps=substeps,
        )
    except NonFiniteError as exc:
        # The RK4 stages of an exploding plant hit NaN before simulate's own check.
        k = max(len(log_qd) - 1, 0)
        raise ObserverDivergedError(
            f"The closed admittance loop diverged near sample {k} (t = {k * dt:.4f} s): "
            f"{exc} Raise kd, or lower the observer's filter time constant.",
            step=k,
        ) from exc
    return AdmittanceResult(
        t=sim.t,
        q=sim.q,
        velocity=sim.velocity,
        tau=sim.tau,
        tau_ext=sim.tau_ext,
        q_d=np.array(log_qd),
        q_r=np.array(log_qr),
        velocity_hat=np.array(log_v),
        tau_ext_hat=np.array(log_d),
        dt=dt,
    )
