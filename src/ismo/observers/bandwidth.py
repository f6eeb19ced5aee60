r"""Bandwidth by delay: set an observer's bandwidth parameter from the delay a user accepts.

Every observer takes ``delay=`` [s]: the time its torque estimate needs to reach ½ of a
step of the external torque. It is measured, not modelled: the observer itself is run on
a calibration plant, a single joint of unit inertia about a vertical axis (no gravity,
no friction), whose position under a step d of acceleration starting right after
sample 0 is the exact q_k = ½ d (k Δt)², at rest before. The half-crossing time of d̂_ext
(linear interpolation between samples, counted from the step) is :func:`half_step_delay`;
:func:`solve_for_delay` finds the bandwidth parameter that gives the requested delay by
bisection on its logarithm.

Why one unit joint stands for any robot: every observer here estimates the disturbance
in acceleration units, d = M⁻¹ d_ext, and multiplies by M̂ at the end, so in the linear
regime its step response from d to d̂ does not depend on M. The calibration step is small
(:data:`CALIBRATION_STEP`), inside every boundary layer, so the figure is the linear
(small-signal) delay; a disturbance that saturates a sliding-mode injection is slower.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from ismo._types import FloatArray
from ismo._validation import positive_scalar
from ismo.errors import InvalidParameterError, ObserverDivergedError

if TYPE_CHECKING:
    from ismo.model.robot import Robot
    from ismo.observers.base import Observer

__all__ = [
    "CALIBRATION_STEP",
    "STARTUP_MARGIN",
    "STARTUP_SPAN",
    "STARTUP_SPEED",
    "calibration_joint",
    "half_step_delay",
    "solve_for_delay",
    "startup_envelope",
]

#: Height of the calibration step d [rad/s²], small enough for every boundary layer.
CALIBRATION_STEP = 1.0
#: Relative tolerance of :func:`solve_for_delay` on the delay [-].
DELAY_TOLERANCE = 1e-3
#: Speed of the calibration joint in :func:`startup_envelope` [rad/s]; the envelope is
#: per unit of it. The sliding-mode observers' transients are not linear in the speed
#: (k_s = ϱ_s + ‖x̂2‖). Without the margin below, the error left after the window
#: exceeded the observer's steady error by up to 3.3× the tolerance when calibrated at
#: 0.1 rad/s (the ISMO on the paper arm at 0.88 rad/s), and by 0.84× at 1 rad/s (starts at
#: 0–1.5 rad/s, paper arm and Panda, all five observers; tests/benchmarks/bench_startup.py).
STARTUP_SPEED = 1.0
#: Margin of the start-up rule: RECOVERING until STARTUP_MARGIN × the bound is below
#: ``startup_tolerance`` [-]; with it the excess above was at most 0.50×.
STARTUP_MARGIN = 2.0
#: Length of the run of :func:`startup_envelope` [s]; beyond it the envelope is 0, so no
#: start-up is flagged for longer.
STARTUP_SPAN = 1.0


@functools.lru_cache(maxsize=1)
def calibration_joint() -> Robot:
    """One revolute joint about the vertical axis, unit inertia about it [kg m²].

    Gravity acts along the axis, so G = 0; C = 0 for one joint. Read-only and cached.
    """
    from ismo.model.robot import JointLimits, Robot

    model = pin.Model()
    model.name = "calibration_joint"
    jid = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "joint")
    model.appendBodyToJoint(jid, pin.Inertia(1.0, np.zeros(3), np.eye(3)), pin.SE3.Identity())
    model.lowerPositionLimit = np.array([-math.pi])
    model.upperPositionLimit = np.array([math.pi])
    return Robot(model, joint_limits=JointLimits.unbounded(1), source="calibration joint")


def half_step_delay(observer: Observer, *, duration: float) -> float:
    """Time for an observer's d̂_ext to reach ½ of a step, on :func:`calibration_joint` [s].

    Args:
        observer: an observer built for :func:`calibration_joint` (it is reset and run).
        duration: how long to run after the step [s]; must exceed the delay.

    Returns:
        The half-crossing time counted from the step [s], or ``inf`` if d̂_ext does not
        reach ½ of the step within ``duration``.
    """
    dt = observer.dt
    n = int(math.ceil(duration / dt)) + 2
    t = dt * np.arange(n)
    q = (0.5 * CALIBRATION_STEP * t * t)[:, None]
    res = observer.estimate(q, np.zeros((n, 1)))
    y = res.tau_ext[:, 0] / CALIBRATION_STEP
    above = np.flatnonzero(y >= 0.5)
    if above.size == 0:
        return math.inf
    k = int(above[0])
    if k == 0:
        return 0.0
    y0, y1 = float(y[k - 1]), float(y[k])
    return dt * (k - 1 + (0.5 - y0) / (y1 - y0))


def startup_envelope(observers: Sequence[Observer], *, span: float = STARTUP_SPAN) -> FloatArray:
    """The start-up envelope G of the start-up rule (:class:`~ismo.FaultSettings`).

    Each observer, built for :func:`calibration_joint`, is reset at q = 0 with its
    default initial state (x̂2(0) = 0) while the joint already turns at
    :data:`STARTUP_SPEED`, with no torque: the true d_ext is 0, so all of d̂_ext is the
    start-up transient of an initial velocity error. Its size per unit of that error,
    on a unit inertia, is g_k = |d̂_ext,k| / STARTUP_SPEED; G_k = max over the observers
    and over k' ≥ k of g_k', so G falls monotonically and bounds the rest of the
    transient. In the linear regime (inside every boundary layer, as at
    STARTUP_SPEED) the transient scales with the velocity error and, in acceleration
    units, does not depend on M, which the rule multiplies back in as ‖M(q_0)‖₂.

    Args:
        observers: one-joint versions of an observer (one per distinct joint's gains);
            they are reset and run.
        span: run length [s].

    Returns:
        G, shape (n,) with n = span/dt + 1 samples [N m per (rad/s) per kg m², i.e. 1/s];
        empty without observers; ``inf`` throughout when one of them diverges.
    """
    if not observers:
        return np.zeros(0)
    envelopes = []
    for obs in observers:
        n = int(math.ceil(span / obs.dt)) + 1
        q = (STARTUP_SPEED * obs.dt * np.arange(n))[:, None]
        try:
            res = obs.estimate(q, np.zeros((n, 1)))
        except ObserverDivergedError:
            # Its start-up transient does not decay: flag the whole span.
            envelopes.append(np.full(n, math.inf))
            continue
        g = np.abs(res.tau_ext[:, 0]) / STARTUP_SPEED
        envelopes.append(np.maximum.accumulate(g[::-1])[::-1])
    size = min(e.shape[0] for e in envelopes)
    return np.max([e[:size] for e in envelopes], axis=0)


def solve_for_delay(
    delay: float,
    build: Callable[[Robot, float], Observer],
    *,
    lower: float,
    upper: float,
    increasing: bool,
    what: str,
) -> float:
    """Find the bandwidth parameter p whose observer has the half-step delay ``delay``.

    Args:
        delay: the requested delay [s].
        build: (joint, p) ↦ an observer for ``joint`` (the :func:`calibration_joint`,
            built once here) with parameter p.
        lower: smallest p searched (same unit as p).
        upper: largest p searched.
        increasing: True when the delay grows with p (a filter time constant), False
            when it falls (a gain such as K_O).
        what: name of the parameter, for error messages.

    Returns:
        p, within :data:`DELAY_TOLERANCE` of the requested delay.

    Raises:
        InvalidParameterError: ``delay`` is outside what the range of p reaches; the
            message gives the reachable range.
    """
    delay = positive_scalar("delay", delay)
    span = 4.0 * delay + 0.02
    joint = calibration_joint()

    def measured(p: float) -> float:
        return half_step_delay(build(joint, p), duration=span)

    lo, hi = math.log(lower), math.log(upper)
    d_lo, d_hi = measured(lower), measured(upper)
    d_min, d_max = (d_lo, d_hi) if increasing else (d_hi, d_lo)
    if not d_min <= delay <= d_max:
        raise InvalidParameterError(
            f"delay = {delay!r} [s] is out of reach: {what} in [{lower:.3g}, {upper:.3g}] "
            f"gives delays from {d_min:.4g} to {d_max:.4g} [s]. Ask for a delay in that "
            "range (the shortest is set by the observer's own loop and the sample period).",
            name="delay",
            value=delay,
        )
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        d_mid = measured(math.exp(mid))
        if abs(d_mid - delay) <= DELAY_TOLERANCE * delay:
            return math.exp(mid)
        if (d_mid < delay) == increasing:
            lo = mid
        else:
            hi = mid
    return math.exp(0.5 * (lo + hi))
