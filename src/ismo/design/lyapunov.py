"""Lyapunov functions of Theorems 1 and 2 along an observer run, and checks of their claims.

Along a simulated run (where the true velocity and M(q) are known) this module evaluates

    V_s = ½ sᵀ s                    (28), Theorem 1
    V_1 = ½ e1ᵀ e1                  proof of Theorem 2
    V_2 = ½ e2ᵀ M(x1) e2            proof of Theorem 2, with the TRUE M and e2 = x̂2 − x2

and checks, with the boundary layers of (50) in place of the exact equilibria:

* :func:`check_sliding_from_start`: ‖s(t)‖ ≤ δ_s for all t ≥ 0 (Theorem 1, (27) and
  Remark 3: no reaching phase);
* :func:`check_v1_rate`: ‖e1‖ = √(2V_1) decreases at least at the rate α_s of (39)
  until e1 enters its layer ‖e1‖ ≤ δ_e;
* :func:`check_convergence_times`: e1 enters its layer before t1 of (36) and e2 enters
  ‖e2‖ ≤ δ_u before t2 of (36), and both stay there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ismo._types import FloatArray
from ismo.errors import InvalidParameterError
from ismo.observers.gains import ISMOGains

if TYPE_CHECKING:
    from ismo.model.robot import Robot
    from ismo.observers.ismo import IntegralSlidingModeObserver
    from ismo.sim.simulation import SimulationResult

__all__ = [
    "CheckResult",
    "LyapunovTrace",
    "check_convergence_times",
    "check_sliding_from_start",
    "check_v1_rate",
    "lyapunov_trace",
]


@dataclass(frozen=True)
class LyapunovTrace:
    """V_s, V_1, V_2 and the errors along a run; per-joint arrays have shape (N, nv).

    Attributes:
        t: sample times [s], shape (N,).
        s: switching function s of (18)/(50) [rad].
        e1: position error x̂1 − x1 [rad].
        e2: velocity error x̂2 − x2 with the true x2 [rad/s].
        v_s: V_s = ½‖s‖² (28) [rad²], shape (N,).
        v_1: V_1 = ½‖e1‖² [rad²], shape (N,).
        v_2: V_2 = ½ e2ᵀ M(x1) e2 with the true M [J], shape (N,).
        gains: the observer's gains.
        dt: sample period [s].
    """

    t: FloatArray
    s: FloatArray
    e1: FloatArray
    e2: FloatArray
    v_s: FloatArray
    v_1: FloatArray
    v_2: FloatArray
    gains: ISMOGains
    dt: float

    @property
    def s_norm(self) -> FloatArray:
        """‖s‖ = √(2V_s) [rad], shape (N,)."""
        return np.sqrt(2.0 * self.v_s)

    @property
    def e1_norm(self) -> FloatArray:
        """‖e1‖ = √(2V_1) [rad], shape (N,)."""
        return np.sqrt(2.0 * self.v_1)

    @property
    def e2_norm(self) -> FloatArray:
        """‖e2‖ [rad/s], shape (N,)."""
        return np.linalg.norm(self.e2, axis=1)

    @property
    def e2_bar_norm(self) -> FloatArray:
        """‖ē2‖ = ‖L_M e2‖ = √(2V_2) of (37) [√J], shape (N,)."""
        return np.sqrt(2.0 * self.v_2)


@dataclass(frozen=True)
class CheckResult:
    """Outcome of a check of a theorem's claim along a run.

    Attributes:
        passed: True if the claim holds along the run.
        claim: the claim checked, with its equation number.
        detail: the measured figures (worst value, entry times, bounds).
        worst_index: sample index of the worst violation or closest call (−1 if none).
    """

    passed: bool
    claim: str
    detail: str
    worst_index: int = -1

    def __bool__(self) -> bool:
        """True if the claim holds."""
        return self.passed


def lyapunov_trace(
    observer: IntegralSlidingModeObserver,
    truth: SimulationResult,
    *,
    q_measured: Any = None,
    plant: Robot | None = None,
    **initial: Any,
) -> LyapunovTrace:
    """Run ``observer`` over a simulated run sample by sample and evaluate V_s, V_1, V_2.

    Args:
        observer: an ISMO (reset here with ``truth.q[0]``, ``t0 = truth.t[0]`` and
            ``initial``, e.g. ``q0_hat``, ``v0_hat``).
        truth: the simulated ground truth (true q, v, τ).
        q_measured: positions fed to the observer, shape (N, nv) [rad] (e.g. quantised);
            default ``truth.q``. e1 is still taken against the observer's input.
        plant: model whose M(q) enters V_2 (the true one); default the observer's robot.
        **initial: initial-state keywords of the observer's reset.

    Returns:
        The trace.
    """
    q_meas = truth.q if q_measured is None else np.asarray(q_measured, dtype=np.float64)
    if q_meas.shape != truth.q.shape:
        raise InvalidParameterError(
            f"q_measured must have the shape of truth.q {truth.q.shape}, got {q_meas.shape}.",
            name="q_measured",
            value=q_measured,
        )
    robot = plant if plant is not None else observer.robot
    n_samples, nv = truth.q.shape
    s = np.empty((n_samples, nv))
    e1 = np.empty((n_samples, nv))
    e2 = np.empty((n_samples, nv))
    v2 = np.empty(n_samples)
    observer.reset(q_meas[0], t0=float(truth.t[0]), **initial)
    for k in range(n_samples):
        step = observer.update(q_meas[k], truth.tau[k])
        s[k] = step.sliding
        e1[k] = observer.position_error
        e2[k] = step.velocity - truth.velocity[k]
        v2[k] = 0.5 * float(e2[k] @ robot.mass_matrix(truth.q[k]) @ e2[k])
    return LyapunovTrace(
        t=np.asarray(truth.t, dtype=np.float64).copy(),
        s=s,
        e1=e1,
        e2=e2,
        v_s=0.5 * np.sum(s * s, axis=1),
        v_1=0.5 * np.sum(e1 * e1, axis=1),
        v_2=v2,
        gains=observer.gains,
        dt=float(truth.dt),
    )


def check_sliding_from_start(trace: LyapunovTrace, *, delta_s: float | None = None) -> CheckResult:
    """Theorem 1 with the layer of (50): ‖s(t)‖ ≤ δ_s for every t ≥ 0 (no reaching phase).

    Args:
        trace: the run.
        delta_s: layer width [rad]; default the gains' δ_s.
    """
    ds = trace.gains.delta_s if delta_s is None else float(delta_s)
    ns = trace.s_norm
    k = int(np.argmax(ns))
    ok = bool(ns[k] <= ds)
    return CheckResult(
        ok,
        "(27)/(34) with (50): ‖s(t)‖ ≤ δ_s for all t ≥ 0",
        f"max ‖s‖ = {ns[k]:.3e} rad at t = {trace.t[k]:.4f} s; δ_s = {ds:.3e} rad",
        k,
    )


def _entry(norms: FloatArray, layer: float) -> int:
    """First sample index from which ``norms`` stays ≤ layer to the end (−1 if never)."""
    outside = np.flatnonzero(norms > layer)
    if outside.size == 0:
        return 0
    last = int(outside[-1])
    return last + 1 if last + 1 < norms.shape[0] else -1


def check_v1_rate(trace: LyapunovTrace, *, tolerance: float = 0.0) -> CheckResult:
    """(39): while ‖e1‖ > δ_e, d‖e1‖/dt ≤ −α_s, i.e. V̇_1 ≤ −α_s √(2V_1).

    Checked sample to sample: ‖e1(t_{k+1})‖ ≤ ‖e1(t_k)‖ − (1 − tolerance)·α_s·dt for every
    k before e1 first enters its layer ‖e1‖ ≤ δ_e.

    Args:
        trace: the run.
        tolerance: relative slack on the rate (0: the rate of (39) exactly).
    """
    g = trace.gains
    r = trace.e1_norm
    inside = np.flatnonzero(r <= g.delta_e)
    stop = int(inside[0]) if inside.size else r.shape[0] - 1
    if stop == 0:
        return CheckResult(
            True,
            "(39): V̇_1 ≤ −α_s√(2V_1) outside the e1 layer",
            "e1 starts inside its layer",
        )
    dr = np.diff(r[: stop + 1])
    need = -(1.0 - tolerance) * g.alpha_s * trace.dt
    slack = need - dr  # ≥ 0 where the rate holds
    k = int(np.argmin(slack))
    ok = bool(slack[k] >= 0.0)
    return CheckResult(
        ok,
        "(39): V̇_1 ≤ −α_s√(2V_1) outside the e1 layer",
        f"worst d‖e1‖/dt = {dr[k] / trace.dt:.4g} rad/s at t = {trace.t[k]:.4f} s (need ≤ "
        f"{need / trace.dt:.4g}); e1 enters δ_e = {g.delta_e:.3g} at t = {trace.t[stop]:.4f} s",
        k,
    )


def check_convergence_times(trace: LyapunovTrace, *, eps_0: float, m_min: float) -> CheckResult:
    """(36): e1 reaches ‖e1‖ ≤ δ_e before t1 and e2 reaches ‖e2‖ ≤ δ_u before t2.

    t1 = ‖e1(0)‖/α_s; t2 = t1* + ‖ē2(t1*)‖/(ε_0√m_o) with t1* the measured entry time of
    e1 and ē2 = L_M e2 from the true M (proof of Theorem 2). Each error must stay in its
    layer once it has entered.

    Args:
        trace: the run.
        eps_0: ε_0 = ε_s − d_O − h_O of (35) [rad/s²].
        m_min: m_o of (10) [kg m²].
    """
    g = trace.gains
    t0 = float(trace.t[0])
    t1_bound = float(trace.e1_norm[0]) / g.alpha_s
    k1 = _entry(trace.e1_norm, g.delta_e)
    k2 = _entry(trace.e2_norm, g.delta_u)
    if k1 < 0 or k2 < 0 or eps_0 <= 0.0:
        which = "e1" if k1 < 0 else "e2"
        return CheckResult(
            False,
            "(36): layers reached before t1 and t2",
            f"{which} never settles in its layer (or ε_0 = {eps_0:.3g} ≤ 0)",
            -1,
        )
    t1 = float(trace.t[k1]) - t0
    t2_bound = t1 + float(trace.e2_bar_norm[k1]) / (eps_0 * math.sqrt(m_min))
    t2 = float(trace.t[k2]) - t0
    ok = t1 <= t1_bound + trace.dt and t2 <= t2_bound + trace.dt
    return CheckResult(
        bool(ok),
        "(36): layers reached before t1 and t2",
        f"e1 in δ_e from {t1:.4f} s (t1 bound {t1_bound:.4f} s); e2 in δ_u from {t2:.4f} s "
        f"(t2 bound {t2_bound:.4f} s)",
        k2 if t2 > t2_bound + trace.dt else k1,
    )
