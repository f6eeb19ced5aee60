"""Simulation of a robot plant (6) under a sampled controller and an external torque.

The plant is integrated with classical RK4 at a step finer than the sample period; the
controller is evaluated at the sample times on the true state and its torque is held
(zero-order hold) over the sample interval, as on a real controller running at 1/dt.
The external torque d_ext(t, q, v) is evaluated inside the integrator, so a disturbance
that switches in the middle of a sample interval is resolved at the fine step.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from ismo._types import FloatArray
from ismo._validation import as_vector, positive_scalar, whole_number
from ismo.errors import NonFiniteError, ObserverDivergedError

if TYPE_CHECKING:
    from ismo.model.robot import Robot

__all__ = ["Controller", "Disturbance", "EffortLimitWarning", "SimulationResult", "simulate"]

#: τ = controller(t [s], q [rad], v [rad/s]) -> commanded torque [N m], shape (nv,).
Controller = Callable[[float, FloatArray, FloatArray], FloatArray]
#: d_ext = disturbance(t [s], q [rad], v [rad/s]) -> external joint torque [N m].
Disturbance = Callable[[float, FloatArray, FloatArray], FloatArray]


@dataclass(frozen=True)
class SimulationResult:
    """Sampled ground truth of a simulated run; per-joint arrays have shape (N, nv).

    Attributes:
        t: sample times t_k = k·dt, shape (N,) [s].
        q: true joint positions at t_k [rad].
        velocity: true joint velocities at t_k [rad/s] (``v`` is its deprecated alias).
        tau: commanded torque τ_k, held over [t_k, t_{k+1}) [N m].
        tau_ext: external joint torque d_ext(t_k) [N m].
        dt: sample period [s].
    """

    t: FloatArray
    q: FloatArray
    velocity: FloatArray
    tau: FloatArray
    tau_ext: FloatArray
    dt: float

    @property
    def v(self) -> FloatArray:
        """Deprecated name of :attr:`velocity` [rad/s]; removed in the next release."""
        warnings.warn(
            "SimulationResult.v is deprecated and will be removed in the next release; use "
            ".velocity "
            "(the name ObserverResult uses for the joint velocity).",
            DeprecationWarning,
            stacklevel=2,
        )
        return self.velocity


def simulate(
    robot: Robot,
    controller: Controller,
    *,
    q0: FloatArray,
    v0: FloatArray,
    duration: float,
    dt: float,
    disturbance: Disturbance | None = None,
    substeps: int = 10,
) -> SimulationResult:
    """Simulate M q̈ + C q̇ + G + F(q̇) = τ + d_ext, (6), with RK4.

    Args:
        robot: the plant (its friction, if any, is part of the plant).
        controller: sampled controller, evaluated at each t_k on the true state.
        q0: initial joint positions [rad], shape (nv,).
        v0: initial joint velocities [rad/s], shape (nv,).
        duration: simulated time [s]; the run has round(duration/dt) + 1 samples.
        dt: sample period of controller and measurements [s].
        disturbance: external joint torque d_ext(t, q, v) [N m]; None for none.
        substeps: RK4 steps per sample period.

    Returns:
        The sampled ground truth.

    Warns:
        EffortLimitWarning: once per run, if the controller commanded a torque beyond the
            robot's effort limits (the plant applies it unclipped, but an observer flags
            those samples ``SATURATION``); the message gives the share of samples and the
            worst joint.

    Raises:
        ObserverDivergedError: the plant state became non-finite (an unstable controller).
    """
    nv = robot.nv
    dt = positive_scalar("dt", dt)
    duration = positive_scalar("duration", duration)
    substeps = whole_number("substeps", substeps)
    q = as_vector("q0", q0, nv, nq=robot.nq)
    v = as_vector("v0", v0, nv)
    n = int(round(duration / dt)) + 1
    model = robot.model
    data = model.createData()
    fric = None if robot.friction.is_zero else robot.friction
    to_pin = robot.to_pinocchio
    zero = np.zeros(nv)

    def dext(t: float, q: FloatArray, v: FloatArray) -> FloatArray:
        return zero if disturbance is None else np.asarray(disturbance(t, q, v), dtype=float)

    def acc(t: float, q: FloatArray, v: FloatArray, tau: FloatArray) -> FloatArray:
        u = tau + dext(t, q, v)
        if fric is not None:
            u = u - fric(v)
        return np.array(pin.aba(model, data, to_pin(q), v, u))

    out_q = np.empty((n, nv))
    out_v = np.empty((n, nv))
    out_tau = np.empty((n, nv))
    out_d = np.empty((n, nv))
    h = dt / substeps
    for k in range(n):
        t = k * dt
        tau = as_vector("controller output", controller(t, q, v), nv)
        out_q[k] = q
        out_v[k] = v
        out_tau[k] = tau
        out_d[k] = dext(t, q, v)
        if k == n - 1:
            break
        try:
            for j in range(substeps):
                tj = t + j * h
                a1 = acc(tj, q, v, tau)
                q2, v2 = q + 0.5 * h * v, v + 0.5 * h * a1
                a2 = acc(tj + 0.5 * h, q2, v2, tau)
                q3, v3 = q + 0.5 * h * v2, v + 0.5 * h * a2
                a3 = acc(tj + 0.5 * h, q3, v3, tau)
                q4, v4 = q + h * v3, v + h * a3
                a4 = acc(tj + h, q4, v4, tau)
                q = q + (h / 6.0) * (v + 2.0 * v2 + 2.0 * v3 + v4)
                v = v + (h / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        except NonFiniteError:
            q = np.full(nv, np.nan)  # a stage went non-finite: report it below
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
            raise ObserverDivergedError(
                f"The simulated plant diverged after sample {k} (t = {t:.4f} s); "
                "check the controller gains.",
                step=k,
            )
    warn_effort_limits(robot, out_tau)
    return SimulationResult(
        t=np.arange(n, dtype=np.float64) * dt,
        q=out_q,
        velocity=out_v,
        tau=out_tau,
        tau_ext=out_d,
        dt=dt,
    )


class EffortLimitWarning(UserWarning):
    """A simulated controller commanded torques beyond the robot's effort limits."""


def warn_effort_limits(robot: Robot, tau: FloatArray) -> None:
    """Warn once (:class:`EffortLimitWarning`) if a commanded torque exceeds its limit.

    Args:
        robot: the robot; joints without a finite, positive effort limit are skipped.
        tau: the commanded torques of a run, shape (N, nv) [N m or N].
    """
    limit = np.asarray(robot.effort_limits, dtype=np.float64)
    known = np.isfinite(limit) & (limit > 0.0)
    if not known.any():
        return
    over = np.abs(tau[:, known]) > limit[known]
    if not over.any():
        return
    share = 100.0 * float(np.mean(over.any(axis=1)))
    ratio = np.abs(tau[:, known]).max(axis=0) / limit[known]
    worst = int(np.argmax(ratio))
    name = np.asarray(robot.joint_names, dtype=object)[known][worst]
    warnings.warn(
        f"The controller commanded torques beyond the effort limits on {share:.3g} % of the "
        f"samples (worst: {name}, {ratio[worst]:.3g}× its limit of "
        f"{limit[known][worst]:.6g} [N m or N]). The plant applied them unclipped; an "
        "observer flags those samples SATURATION (FaultSettings.flag_saturation). Lower "
        "the controller gains or the disturbance.",
        EffortLimitWarning,
        stacklevel=3,
    )
