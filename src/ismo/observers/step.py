"""The ISMO's sample update and the input screen, each written once.

Plain functions over arrays: numba compiles them when it is installed (the extra
``ismo[fast]``), and Python runs the very same source otherwise (``backend="numpy"``, on
lists, which pure Python indexes several times faster than NumPy arrays). Both backends
therefore give bit-identical numbers. Comments name the step of ``docs/theory.md``
("Discretisation") each line implements; equation numbers are the paper's.

State layout. ``S`` holds one row per vector of :data:`ROWS` (shape (len(ROWS), nv)); ``P``
holds the scalars of :data:`PARAMS`. :class:`~ismo.observers.ismo.IntegralSlidingModeObserver`
owns both; :func:`compiled` returns the compiled functions.
"""

from __future__ import annotations

import math
import types
from typing import Any

__all__ = [
    "DEFAULT_FILTER_TIME_CONSTANT",
    "GLITCH",
    "PARAMS",
    "ROWS",
    "NOT_FINITE",
    "OUT_OF_BOUNDS",
    "SATURATION",
    "compiled",
    "finite",
    "first_order_gain",
    "have_numba",
    "inject",
    "ismo_sample",
    "lowpass_transition",
    "output",
    "saturation",
    "screen",
    "set_interval",
    "shrink_factor",
]

#: Rows of the state array ``S``; ``c1``, ``g1`` and ``g2`` are constant.
ROWS = (
    "x2",  # x̂2, velocity estimate [rad/s]
    "s",  # s, integral switching function (18) [rad]
    "e1",  # e1 = x̂1 − x1 [rad]
    "acc",  # model acceleration a = ABA(q, x̂2, τ − F̂(x̂2)) of the interval [rad/s²]
    "dh",  # d̂, first state of the extraction filter [rad/s²]
    "dh2",  # second state of the extraction filter
    "q_prev",  # q_{k−1} as used [rad]
    "q_prev2",  # q_{k−2} as used [rad]
    "q_used",  # q_k after the screen [rad]
    "x1_0",  # x̂1(0) of the last (re)set [rad]
    "c1",  # 1 − hΓ1 per joint
    "g1",  # Γ1 per joint [1/s]
    "g2",  # Γ2 per joint [1/s]
    "sm",  # scratch: s⁻, then (s − s⁻)/h
    "w",  # scratch: e1 prediction w
    "u1",  # u1 of (50) [rad/s]
    "b",  # s term of u1 (Euler scheme) [rad/s]
    "y",  # whole injection Γ2 u1 + u2 (Euler scheme) [rad/s²]
    "ext",  # input of the extraction filter [rad/s²]
    "dh_out",  # d̂ after the output low-pass (d̂ itself without one) [rad/s²]
    "vmax",  # the design's velocity bound per joint [rad/s] (inf for none)
)
#: Entries of the parameter vector ``P``.
PARAMS = (
    "h",  # (sub)step [s]: dt/substeps (implicit) or dt (Euler)
    "rho_s",
    "alpha_s",
    "eps_s",
    "delta_e",
    "delta_s",
    "delta_u",
    "substeps",
    "glitch_threshold",  # [rad]; inf disables the spike test
    "faults_out",  # output: the screen's fault bits
    "history",  # samples screened since the last (re)set
    "phi00",
    "phi01",
    "phi10",
    "phi11",
    "gam0",
    "gam1",
    "u2_only",  # 1.0: the filter extracts u2 alone (23)
    "euler",  # 1.0: the paper's forward-Euler scheme
    "feedback",  # 1.0: d̂ is fed back into the x̂2 dynamics (disturbance feedback)
    "y_max",  # [rad/s²] with feedback: largest ‖Γ2 u1 + u2‖ the extraction integrates
    "u1_norm",  # output: largest ‖u1‖ over the sample's (sub)steps [rad/s]
    "out_a",  # pole a = exp(−dt/τ_o) of the output low-pass on d̂; 0 for none
    "oob_u1",  # [rad/s] OUT_OF_BOUNDS: ‖u1‖ beyond this saturates the injection
    "oob_capacity",  # [rad/s²] OUT_OF_BOUNDS: ‖d̂‖ beyond this leaves the design set
    "oob_samples",  # OUT_OF_BOUNDS after this many such samples in a row
    "oob_run",  # state: such samples in a row; negative while the start is not checked
    "check_q",  # 1.0: ismo_sample tests q_k for NaN and inf first (the compiled backend)
    "x2_norm",  # output: ‖x̂2‖ at t_k [rad/s]
    "interval",  # input: t_k − t_{k−1} of this sample [s], set by the caller
    "interval_used",  # the interval h, substeps, c1, Φ, Γ and out_a were set for [s]
    "loop_gain",  # Γ2 + ε_s/δ_u [1/s]: the automatic substeps keep h·loop_gain ≤ max_step_gain
    "max_step_gain",  # largest h·loop_gain of an explicit (sub)step [-] (2)
    "fixed_substeps",  # > 0: this many substeps whatever the interval; 0: automatic
    "filter_tc",  # τ of the extraction filter [s]
    "filter_zeta",  # its damping ratio ζ; 0 for the first-order (25)
    "out_tc",  # τ_o of the output low-pass on d̂ [s]; 0 for none
)
_R = {name: i for i, name in enumerate(ROWS)}
_X2, _S, _E1, _ACC, _DH, _DH2 = _R["x2"], _R["s"], _R["e1"], _R["acc"], _R["dh"], _R["dh2"]
_QP, _QP2, _QU, _X10 = _R["q_prev"], _R["q_prev2"], _R["q_used"], _R["x1_0"]
_C1, _G1, _G2 = _R["c1"], _R["g1"], _R["g2"]
_SM, _W, _U1, _B, _EXT, _Y = _R["sm"], _R["w"], _R["u1"], _R["b"], _R["ext"], _R["y"]
_P = {name: i for i, name in enumerate(PARAMS)}
_H, _RHO, _ALPHA, _EPS = _P["h"], _P["rho_s"], _P["alpha_s"], _P["eps_s"]
_DE, _DS, _DU, _M = _P["delta_e"], _P["delta_s"], _P["delta_u"], _P["substeps"]
_GLITCH_THR = _P["glitch_threshold"]
_FAULTS, _HISTORY = _P["faults_out"], _P["history"]
_PHI00, _PHI01, _PHI10, _PHI11 = _P["phi00"], _P["phi01"], _P["phi10"], _P["phi11"]
_GAM0, _GAM1, _U2_ONLY, _EULER = _P["gam0"], _P["gam1"], _P["u2_only"], _P["euler"]
_FEEDBACK, _Y_MAX, _U1_NORM = _P["feedback"], _P["y_max"], _P["u1_norm"]
_OUT_A, _OOB_U1, _OOB_CAP = _P["out_a"], _P["oob_u1"], _P["oob_capacity"]
_OOB_SAMPLES, _OOB_RUN, _CHECK_Q = _P["oob_samples"], _P["oob_run"], _P["check_q"]
_X2_NORM = _P["x2_norm"]
_INTERVAL, _INTERVAL_USED, _LOOP = _P["interval"], _P["interval_used"], _P["loop_gain"]
_MAX_STEP, _FIXED_M = _P["max_step_gain"], _P["fixed_substeps"]
_FTC, _FZETA, _OUT_TC = _P["filter_tc"], _P["filter_zeta"], _P["out_tc"]
_DHO = _R["dh_out"]
_VMAX = _R["vmax"]
#: Default τ of the sliding-mode observers' extraction filter [s] (docs/theory.md,
#: "Extraction filter").
DEFAULT_FILTER_TIME_CONSTANT = 2.5e-3
#: Fault bits set by :func:`screen` and :func:`saturation` (:class:`ismo.Fault`).
GLITCH = 4
SATURATION = 8
OUT_OF_BOUNDS = 32
#: Returned by :func:`saturation` for a torque with a NaN or infinite entry.
NOT_FINITE = -1


def first_order_gain(h: float, time_constant: float) -> float:
    """The weight β = 1 − e^(−h/τ) of a first-order low-pass 1/(τ s + 1) over a step h.

    y ← y + β (u − y) is exact for an input held over the step (zero-order hold). This
    is the one definition of the coefficient; every first-order stage of the observers,
    differentiators and filters takes it from here.

    Args:
        h: step [s].
        time_constant: τ [s]; 0 gives β = 1 (no filtering).

    Returns:
        β in (0, 1].
    """
    if time_constant <= 0.0:
        return 1.0
    return -math.expm1(-h / time_constant)


def lowpass_transition(time_constant: float, zeta: float, h: float, out: Any) -> None:
    """(Φ, Γ) of a unit-DC-gain low-pass over a step h, exact for a held input.

    The two-state form x ← Φx + Γu, y = x[0], of F(s) = 1/(τ s + 1) for ``zeta`` = 0, and
    of F(s) = ω²/(s² + 2ζω s + ω²) with ω = 1/τ otherwise: Φ = exp(A h) with
    A = [[0, 1], [−ω², −2ζω]], written in closed form (critically damped, under- and
    overdamped), and Γ = (I − Φ)·[1, 0]ᵀ, because the state at rest under a unit input is
    [1, 0]. The one definition of the extraction filters' coefficients
    (:mod:`ismo.observers.filters` uses it too).

    Args:
        time_constant: τ [s].
        zeta: damping ratio ζ [-]; 0 selects the first-order filter.
        h: step [s].
        out: receives (Φ00, Φ01, Φ10, Φ11, Γ0, Γ1), a sequence of 6 floats.
    """
    if zeta <= 0.0:
        b = first_order_gain(h, time_constant)
        out[0] = 1.0 - b
        out[1] = 0.0
        out[2] = 0.0
        out[3] = 0.0
        out[4] = b
        out[5] = 0.0
        return
    w = 1.0 / time_constant
    sg = zeta * w
    e = math.exp(-sg * h)
    if zeta == 1.0:
        # e^(Ah) = e^(−ωh) [[1 + ωh, h], [−ω²h, 1 − ωh]]
        x = w * h
        p00 = e * (1.0 + x)
        p01 = e * h
        p10 = -e * w * x
        p11 = e * (1.0 - x)
        # 1 − e(1 + x) without cancellation: −expm1(−x) − x·e.
        g0 = -math.expm1(-x) - x * e
    else:
        if zeta < 1.0:
            wd = w * math.sqrt(1.0 - zeta * zeta)
            c = math.cos(wd * h)
            sn = math.sin(wd * h) / wd
        else:
            wd = w * math.sqrt(zeta * zeta - 1.0)
            c = math.cosh(wd * h)
            sn = math.sinh(wd * h) / wd
        p00 = e * (c + sg * sn)
        p01 = e * sn
        p10 = -e * w * w * sn
        p11 = e * (c - sg * sn)
        g0 = 1.0 - p00
    out[0] = p00
    out[1] = p01
    out[2] = p10
    out[3] = p11
    out[4] = g0
    out[5] = -p10


def set_interval(S: Any, P: Any) -> None:
    """Set the (sub)step h and every coefficient that depends on it for ``P[interval]``.

    Each sample is integrated over its own interval t_k − t_{k−1} (uneven intervals and
    dropped ticks are normal input): the implicit scheme splits it into the fewest
    substeps m with (interval/m)·(Γ2 + ε_s/δ_u) ≤ ``max_step_gain`` (or
    ``fixed_substeps``), the Euler scheme takes it whole; then c1 = 1 − hΓ1, the
    extraction filter's (Φ, Γ) for h and the output low-pass pole e^(−interval/τ_o)
    follow. Cheap to skip: the caller's sample runs it only when the interval changed.
    """
    interval = P[_INTERVAL]
    if P[_EULER] > 0.0:
        m = 1.0
    elif P[_FIXED_M] > 0.0:
        m = P[_FIXED_M]
    else:
        need = interval * P[_LOOP] / P[_MAX_STEP]
        m = 1.0 if not need < math.inf else max(1.0, math.ceil(need))
    h = interval / m
    P[_M] = m
    P[_H] = h
    c1 = S[_C1]
    g1 = S[_G1]
    for i in range(len(c1)):
        c1[i] = 1.0 - h * g1[i]
    coef6 = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    lowpass_transition(P[_FTC], P[_FZETA], h, coef6)
    P[_PHI00] = coef6[0]
    P[_PHI01] = coef6[1]
    P[_PHI10] = coef6[2]
    P[_PHI11] = coef6[3]
    P[_GAM0] = coef6[4]
    P[_GAM1] = coef6[5]
    tau_o = P[_OUT_TC]
    P[_OUT_A] = math.exp(-interval / tau_o) if tau_o > 0.0 else 0.0
    P[_INTERVAL_USED] = interval


def shrink_factor(p: float, g: float, delta: float) -> float:
    """Solve the backward-Euler step of a boundary-layer unit-vector term in closed form.

    The implicit update x = w − g·x/(‖x‖ + δ) has a solution parallel to w, x = f·w,
    whose norm r = f·‖w‖ is the positive root of r² + (δ + g − p) r − p δ = 0 with
    p = ‖w‖ (docs/theory.md, step 3). For δ = 0 it is r = max(p − g, 0), the exact
    sign-function step.

    Args:
        p: ‖w‖, norm of the explicit prediction.
        g: step times gain, dt·k [same unit as p].
        delta: boundary layer δ [same unit as p].

    Returns:
        The factor f = r/p in [0, 1] (1 when p = 0).
    """
    if p <= 0.0:
        return 1.0
    bq = delta + g - p
    if bq > 0.0:
        # Stable form of the positive root when b > 0 (no cancellation).
        r = 2.0 * p * delta / (bq + math.sqrt(bq * bq + 4.0 * p * delta))
    else:
        r = 0.5 * (-bq + math.sqrt(bq * bq + 4.0 * p * delta))
    return r / p


def screen(
    q_in: Any,
    q_prev: Any,
    q_prev2: Any,
    history: float,
    glitch_threshold: float,
    q_out: Any,
) -> int:
    """Reject a position spike (docs/theory.md, "Input screening and faults").

    With two samples of history, a q_k whose second difference
    ``|q_k − 2 q_{k−1} + q_{k−2}|`` exceeds ``glitch_threshold`` [rad] on any joint is replaced
    by the linear extrapolation 2q_{k−1} − q_{k−2} (docs/reliability.md). The input must be
    finite (the observer checks it first).

    Args:
        q_in: measured q_k [rad], shape (nv,).
        q_prev: q_{k−1} as used [rad].
        q_prev2: q_{k−2} as used [rad].
        history: samples screened since the last (re)set.
        glitch_threshold: spike threshold [rad]; ``inf`` disables the test.
        q_out: receives the q_k to use [rad].

    Returns:
        :data:`GLITCH` when q_k was replaced, else 0.
    """
    n = len(q_in)
    glitch = False
    if history >= 2.0:
        for i in range(n):
            if abs(q_in[i] - (2.0 * q_prev[i] - q_prev2[i])) > glitch_threshold:
                glitch = True
                break
    if not glitch:
        q_out[:] = q_in
        return 0
    for i in range(n):
        q_out[i] = 2.0 * q_prev[i] - q_prev2[i]
    return GLITCH


def saturation(tau: Any, inv_effort: Any) -> int:
    """Flag a saturated torque command (docs/theory.md, "Input screening and faults").

    Args:
        tau: τ_k [N m], shape (nv,).
        inv_effort: 1/effort limit per joint [1/(N m)], 0 where a joint has none.

    Returns:
        :data:`NOT_FINITE` when some τ_i is NaN or infinite; else :data:`SATURATION`
        when some |τ_i|·inv_effort_i ≥ 1, else 0.
    """
    bits = 0
    for i in range(len(tau)):
        a = abs(tau[i])
        if not a < math.inf:
            return NOT_FINITE
        if a * inv_effort[i] >= 1.0:
            bits = SATURATION
    return bits


def finite(x: Any) -> bool:
    """Whether every entry of ``x`` is finite (neither NaN nor ±inf)."""
    for i in range(len(x)):
        if not abs(x[i]) < math.inf:
            return False
    return True


def inject(S: Any, P: Any, u2g: float, nu2: float, gu2: float, gu: float, advance: bool) -> None:
    """Steps 5 and 6 from u1: the injection, x̂2's step and the extraction filter, in place.

    Step 5: y = Γ2 u1 + u2 with u2 = u2g·u1 (50), into row ``y``; with ``advance`` (the
    implicit scheme) x̂2 = x̂2⁻ + h·y. Step 6: the filter's input is the whole injection y
    (24), or u2 alone (23). With disturbance feedback (``P[feedback]``) it is the whole
    estimate y + d̂ instead: the injection y then balances only d − d̂, and the filter F
    extracts d̂ = F·(y + d̂), i.e. d̂ = F/(1 − F)·y (docs/theory.md, "Disturbance
    feedback"); y is first scaled down to ‖y‖ ≤ ``y_max`` [rad/s²], the injection's
    capacity, so that the velocity correction of a reaching phase does not wind d̂ up.
    Then x ← Φx + Γ·input on (d̂, its second state), exact for an input held over the
    (sub)step (first order (25): Φ01 = Φ10 = Φ11 = 0 and Γ1 = 0; docs/theory.md,
    "Extraction filter").

    Args:
        S: the state rows (:data:`ROWS`).
        P: the parameters (:data:`PARAMS`).
        u2g: ε_s/(‖u1‖ + δ_u), the factor of u1 in u2 [1/s].
        nu2: Σ u1_i² [(rad/s)²]. With ``gu2`` and ``gu`` the norm of the filter's
            input before the feedback follows without another pass: ‖u2‖² = u2g² nu2
            and ‖y‖² = gu2 + 2 u2g gu + u2g² nu2.
        gu2: Σ (Γ2,i u1_i)² [(rad/s²)²].
        gu: Σ Γ2,i u1_i² [rad²/s³].
        advance: take x̂2's step h·y (the implicit scheme; the Euler scheme steps later).
    """
    x2 = S[_X2]
    g2 = S[_G2]
    u1 = S[_U1]
    y = S[_Y]
    ext = S[_EXT]
    dh = S[_DH]
    dh2 = S[_DH2]
    h = P[_H]
    u2_only = P[_U2_ONLY] > 0.0
    feedback = P[_FEEDBACK] > 0.0
    phi00 = P[_PHI00]
    phi01 = P[_PHI01]
    phi10 = P[_PHI10]
    phi11 = P[_PHI11]
    gam0 = P[_GAM0]
    gam1 = P[_GAM1]
    scale = 1.0
    if feedback:
        ny2 = u2g * u2g * nu2 if u2_only else gu2 + 2.0 * u2g * gu + u2g * u2g * nu2
        norm = math.sqrt(ny2)
        y_max = P[_Y_MAX]
        if norm > y_max:
            scale = y_max / norm
    for i in range(len(x2)):
        ui = u1[i]
        # Step 5: y = Γ2 u1 + u2; x̂2 = x̂2⁻ + h·y.
        yi = ui * (g2[i] + u2g)
        y[i] = yi
        if advance:
            x2[i] += yi * h
        # Step 6 input: the whole injection (24), or u2 alone (23); plus d̂ with feedback.
        e = ui * u2g if u2_only else yi
        z1 = dh[i]
        z2 = dh2[i]
        if feedback:
            e = scale * e + z1
        ext[i] = e
        # Step 6: the extraction filter.
        dh[i] = phi00 * z1 + phi01 * z2 + gam0 * e
        dh2[i] = phi10 * z1 + phi11 * z2 + gam1 * e


def implicit_interval(S: Any, P: Any) -> None:
    """Advance the implicit scheme from t_{k−1} to t_k (docs/theory.md, steps 1–6).

    Runs ``substeps`` (sub)steps of length h with the positions interpolated linearly
    between ``q_prev`` and ``q_used``.
    """
    x2 = S[_X2]
    s = S[_S]
    e1 = S[_E1]
    acc = S[_ACC]
    q = S[_QU]
    q_prev = S[_QP]
    c1 = S[_C1]
    g2 = S[_G2]
    sm = S[_SM]
    w = S[_W]
    u1 = S[_U1]
    dh = S[_DH]
    n = len(x2)
    h = P[_H]
    feedback = P[_FEEDBACK] > 0.0
    m = int(P[_M])
    nu1_max = 0.0
    for _ in range(m):
        nsm2 = 0.0
        nx2 = 0.0
        for i in range(n):
            dq = q[i] - q_prev[i]
            if m > 1:
                dq = dq / m
            xi = x2[i]
            # Step 1: s⁻ = s_{k−1} + h·x̂2 − Δq (the Γ1 terms of ṡ cancel).
            v = h * xi + s[i] - dq
            sm[i] = v
            nsm2 += v * v
            # Step 2: x̂2⁻ = x̂2 + h·a, plus h·d̂ with disturbance feedback.
            xi += h * acc[i]
            if feedback:
                xi += h * dh[i]
            x2[i] = xi
            nx2 += xi * xi
        # Step 3: s = f·s⁻, backward Euler on the s unit vector, k_s = ϱ_s + ‖x̂2‖.
        ks = P[_RHO] + math.sqrt(nx2)
        f = shrink_factor(math.sqrt(nsm2), h * ks, P[_DS])
        nw2 = 0.0
        for i in range(n):
            si = sm[i] * f
            # Step 4: w = (1 − hΓ1) e1_{k−1} + (s − s_{k−1}).
            wi = c1[i] * e1[i] - s[i] + si
            s[i] = si
            w[i] = wi
            nw2 += wi * wi
        # Step 4: e1 = fe·w, backward Euler on the α_s unit vector.
        fe = shrink_factor(math.sqrt(nw2), h * P[_ALPHA], P[_DE])
        ca = (fe - 1.0) / h
        cb = (f - 1.0) / h
        nu2 = 0.0
        gu2 = 0.0
        gu = 0.0
        for i in range(n):
            # Step 5: u1 = a + b, a = (e1 − w)/h, b = (s − s⁻)/h.
            wi = w[i]
            ui = wi * ca + sm[i] * cb
            u1[i] = ui
            e1[i] = wi * fe
            nu2 += ui * ui
            gi = g2[i] * ui
            gu2 += gi * gi
            gu += gi * ui
        # Step 5: u2 = ε_s u1/(‖u1‖ + δ_u) (50).
        nu1 = math.sqrt(nu2)
        if nu1 > nu1_max:
            nu1_max = nu1
        den = nu1 + P[_DU]
        u2g = P[_EPS] / den if den > 0.0 else 0.0
        # Steps 5–6: y, x̂2 = x̂2⁻ + h·y, and the extraction filter.
        inject(S, P, u2g, nu2, gu2, gu, True)
    P[_U1_NORM] = nu1_max


def euler_inputs(S: Any, P: Any) -> None:
    """The paper's scheme: evaluate u1, u2 (50) and y at the current state, then filter."""
    x2 = S[_X2]
    s = S[_S]
    e1 = S[_E1]
    g2 = S[_G2]
    u1 = S[_U1]
    b = S[_B]
    n = len(x2)
    ne1 = 0.0
    ns = 0.0
    nx2 = 0.0
    for i in range(n):
        ne1 += e1[i] * e1[i]
        ns += s[i] * s[i]
        nx2 += x2[i] * x2[i]
    ne1 = math.sqrt(ne1)
    ns = math.sqrt(ns)
    ca = -P[_ALPHA] / (ne1 + P[_DE]) if ne1 > 0.0 else 0.0
    ks = P[_RHO] + math.sqrt(nx2)
    cb = -ks / (ns + P[_DS]) if ns > 0.0 else 0.0
    nu2 = 0.0
    gu2 = 0.0
    gu = 0.0
    for i in range(n):
        b[i] = cb * s[i]
        ui = ca * e1[i] + b[i]
        u1[i] = ui
        nu2 += ui * ui
        gi = g2[i] * ui
        gu2 += gi * gi
        gu += gi * ui
    nu1 = math.sqrt(nu2)
    P[_U1_NORM] = nu1
    u2g = P[_EPS] / (nu1 + P[_DU]) if nu1 > 0.0 else 0.0
    # y and the extraction filter; x̂2 steps with this y in the next euler_interval.
    inject(S, P, u2g, nu2, gu2, gu, False)


def euler_interval(S: Any, P: Any) -> None:
    """The paper's scheme: forward Euler on (16)–(18) over one sample, inputs at t_{k−1}."""
    x2 = S[_X2]
    s = S[_S]
    e1 = S[_E1]
    acc = S[_ACC]
    q = S[_QU]
    q_prev = S[_QP]
    g1 = S[_G1]
    u1 = S[_U1]
    b = S[_B]
    y = S[_Y]
    dh = S[_DH]
    h = P[_H]
    feedback = P[_FEEDBACK] > 0.0
    for i in range(len(x2)):
        dq = q[i] - q_prev[i]
        # ṡ = e2 − k_s s/(‖s‖+δ_s) and ė1 = x̂2 − ẋ1 − Γ1 e1 + u1, both at t_{k−1}.
        s[i] += h * x2[i] + h * b[i] - dq
        e1[i] += h * (x2[i] - g1[i] * e1[i] + u1[i]) - dq
        x2[i] += h * acc[i] + h * y[i]
        if feedback:
            x2[i] += h * dh[i]
    euler_inputs(S, P)


def ismo_sample(S: Any, P: Any, q_in: Any, first: bool) -> float:
    """The ISMO's sample update: screen q_k, then advance the state to t_k.

    ``first`` marks the first sample after a (re)set: there s(0) = 0 by construction of
    (18) (no reaching phase) and e1(0) = x̂1(0) − q_0. Step 7 (d̂_ext = M̂ d̂, and the model
    acceleration for the next interval once τ_k is known) needs Pinocchio and is done by
    the caller, which writes a to row ``acc``.

    Returns:
        ‖x̂2‖ at t_k [rad/s]. ``P[faults_out]`` receives the screen's fault bits and row
        ``q_used`` the q_k used. With ``P[check_q]``, :data:`NOT_FINITE` (< 0), with
        nothing changed, when q_k has a NaN or inf entry (the Python backend's caller
        tests q_k itself, faster there).
    """
    if P[_CHECK_Q] > 0.0 and not finite(q_in):
        return float(NOT_FINITE)
    if P[_INTERVAL] != P[_INTERVAL_USED]:
        set_interval(S, P)
    history = P[_HISTORY]
    faults = screen(q_in, S[_QP], S[_QP2], history, P[_GLITCH_THR], S[_QU])
    x2 = S[_X2]
    q = S[_QU]
    q_prev = S[_QP]
    q_prev2 = S[_QP2]
    euler = P[_EULER] > 0.0
    if first:
        e1 = S[_E1]
        s = S[_S]
        x1_0 = S[_X10]
        for i in range(len(x2)):
            e1[i] = x1_0[i] - q[i]
            s[i] = 0.0
        if euler:
            euler_inputs(S, P)
    elif euler:
        euler_interval(S, P)
    else:
        implicit_interval(S, P)
    q_prev2[:] = q_prev
    q_prev[:] = q
    P[_FAULTS] = faults | output(S, P)
    P[_HISTORY] = history + 1.0
    return P[_X2_NORM]


def output(S: Any, P: Any) -> int:
    """Step 7's outputs: ‖x̂2‖, d̂ (row ``dh_out``) and the OUT_OF_BOUNDS test; its bit.

    ‖x̂2‖ [rad/s] goes to ``P[x2_norm]``, for the caller's divergence test.

    With an output low-pass (``out_a`` > 0), d̂_o ← a·d̂_o + (1 − a)·d̂, exact for a held
    input; without one d̂_o = d̂. The sample counts as out of bounds when ‖u1‖ exceeds
    ``oob_u1`` (the injection saturated) or ‖d̂‖ exceeds ``oob_capacity`` (more than it
    balances inside its layer); :data:`OUT_OF_BOUNDS` is set after ``oob_samples`` such
    samples in a row. ``oob_run`` < 0 counts down the samples after a (re)set that are
    not tested, because x̂2 converging from its initial value saturates the injection.
    A velocity estimate beyond the design's velocity bound (row ``vmax``,
    ``ISMOGains.velocity_bound``) on any joint is :data:`OUT_OF_BOUNDS` at once.
    """
    dh = S[_DH]
    d_out = S[_DHO]
    vmax = S[_VMAX]
    a = P[_OUT_A]
    x2 = S[_X2]
    nd = 0.0
    nx2 = 0.0
    bits = 0
    for i in range(len(dh)):
        d_out[i] = a * d_out[i] + (1.0 - a) * dh[i] if a > 0.0 else dh[i]
        nd += dh[i] * dh[i]
        xi = x2[i]
        nx2 += xi * xi
        if abs(xi) > vmax[i]:
            bits = OUT_OF_BOUNDS
    P[_X2_NORM] = math.sqrt(nx2)
    run = P[_OOB_RUN]
    if P[_U1_NORM] > P[_OOB_U1] or math.sqrt(nd) > P[_OOB_CAP]:
        run += 1.0
        if run >= P[_OOB_SAMPLES]:
            bits = OUT_OF_BOUNDS
    elif run > 0.0:
        run = 0.0
    else:
        run = min(run + 1.0, 0.0)
    P[_OOB_RUN] = run
    return bits


# -- compilation -----------------------------------------------------------------------------
#: The functions above, in call order; :func:`compiled` builds numba versions of exactly these.
_FUNCTIONS = (
    "first_order_gain",
    "lowpass_transition",
    "set_interval",
    "shrink_factor",
    "screen",
    "saturation",
    "finite",
    "inject",
    "implicit_interval",
    "euler_inputs",
    "euler_interval",
    "output",
    "ismo_sample",
)
_COMPILED: dict[str, Any] | None = None


def have_numba() -> bool:
    """Whether numba is installed, so that :func:`compiled` can compile the step."""
    try:
        import numba  # noqa: F401
    except ImportError:  # pragma: no cover - depends on the environment
        return False
    return True


def compiled() -> dict[str, Any]:
    """The numba-compiled versions of this module's functions, by name (built once).

    Each is compiled from the same code object as its Python function, with the other
    functions resolved to their compiled versions: one source, two backends.

    Raises:
        ImportError: numba is not installed.
    """
    global _COMPILED
    if _COMPILED is None:
        import numba

        namespace = dict(globals())
        for name in _FUNCTIONS:
            py = globals()[name]
            clone = types.FunctionType(py.__code__, namespace, name, py.__defaults__)
            clone.__module__ = __name__
            clone.__qualname__ = py.__qualname__
            namespace[name] = numba.njit(cache=True, nogil=True)(clone)
        _COMPILED = {name: namespace[name] for name in _FUNCTIONS}
    return _COMPILED
