"""Compiled inner loop of the ISMO (optional, needs the extra ``ismo[fast]``: numba).

The kernel does the same arithmetic, in the same order, as
``IntegralSlidingModeObserver._implicit_substep``; it only removes the per-operation
dispatch cost of NumPy on short vectors. Without numba the NumPy path is used.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["HAVE_NUMBA", "ROWS", "implicit_kernel"]

#: Row layout of the packed state array ``S`` (shape (len(ROWS), nv)).
ROWS = (
    "x2",
    "s",
    "e1",
    "hacc",
    "dh",
    "q_prev",
    "c1",
    "g2",
    "sm",
    "w",
    "u1",
    "q_prev2",
    "inv_effort",
    "q_used",
    "dh2",
)
#: Layout of the parameter vector ``P``.
PARAMS = (
    "h",
    "rho_s",
    "alpha_s",
    "eps_s",
    "delta_e",
    "delta_s",
    "delta_u",
    "substeps",
    "glitch_threshold",
    "check_saturation",
    "faults_out",
    "history",
    "phi00",
    "phi01",
    "phi10",
    "phi11",
    "gam0",
    "gam1",
)
_I = {name: i for i, name in enumerate(PARAMS)}
_H, _RHO, _ALPHA, _EPS = _I["h"], _I["rho_s"], _I["alpha_s"], _I["eps_s"]
_DE, _DS, _DU, _M = _I["delta_e"], _I["delta_s"], _I["delta_u"], _I["substeps"]
_GLITCH_THR, _CHECK_SAT = _I["glitch_threshold"], _I["check_saturation"]
_FAULTS, _HISTORY = _I["faults_out"], _I["history"]
_PHI00, _PHI01, _PHI10, _PHI11 = _I["phi00"], _I["phi01"], _I["phi10"], _I["phi11"]
_GAM0, _GAM1 = _I["gam0"], _I["gam1"]
#: Fault bits, as in ``ismo.observers.base.Fault``.
_GLITCH = 4
_SATURATION = 8


def _shrink(p: float, g: float, delta: float) -> float:  # pragma: no cover - compiled
    if p <= 0.0:
        return 1.0
    bq = delta + g - p
    if bq > 0.0:
        r = 2.0 * p * delta / (bq + math.sqrt(bq * bq + 4.0 * p * delta))
    else:
        r = 0.5 * (-bq + math.sqrt(bq * bq + 4.0 * p * delta))
    return r / p


def _implicit(
    S: Any, P: Any, q_in: Any, tau: Any, u2_only: bool
) -> float:  # pragma: no cover - compiled
    """Screen one sample, advance all its substeps in place; return ‖x̂2‖ [rad/s].

    Writes the fault bits to ``P[faults_out]`` and the position it used to row q_used;
    ``P[faults_out] = −1`` means a non-finite q or τ, and nothing else was changed.
    """
    n = S.shape[1]
    x2 = S[0]
    s = S[1]
    e1 = S[2]
    hacc = S[3]
    dh = S[4]
    q_prev = S[5]
    c1 = S[6]
    g2 = S[7]
    sm = S[8]
    w = S[9]
    u1 = S[10]
    q_prev2 = S[11]
    inv_effort = S[12]
    q = S[13]
    dh2 = S[14]
    phi00 = P[_PHI00]
    phi01 = P[_PHI01]
    phi10 = P[_PHI10]
    phi11 = P[_PHI11]
    gam0 = P[_GAM0]
    gam1 = P[_GAM1]
    # Non-finite input: leave the state untouched and signal it (the caller raises).
    for i in range(n):
        if not (math.isfinite(q_in[i]) and math.isfinite(tau[i])):
            P[_FAULTS] = -1.0
            return 0.0
    # Same rules as Observer._screen: saturation flag, then spike rejection.
    faults = 0
    if P[_CHECK_SAT] > 0.0:
        for i in range(n):
            if abs(tau[i]) * inv_effort[i] >= 1.0:
                faults |= _SATURATION
                break
    glitch = False
    if P[_HISTORY] >= 2.0:
        for i in range(n):
            if abs(q_in[i] - (2.0 * q_prev[i] - q_prev2[i])) > P[_GLITCH_THR]:
                glitch = True
                break
    for i in range(n):
        q[i] = 2.0 * q_prev[i] - q_prev2[i] if glitch else q_in[i]
    if glitch:
        faults |= _GLITCH
    h = P[_H]
    rho = P[_RHO]
    alpha = P[_ALPHA]
    eps = P[_EPS]
    de = P[_DE]
    ds = P[_DS]
    du = P[_DU]
    m = int(P[_M])
    for _ in range(m):
        nsm2 = 0.0
        nx2 = 0.0
        for i in range(n):
            dq = q[i] - q_prev[i]
            if m > 1:
                dq = dq / m
            v = h * x2[i] + s[i] - dq
            sm[i] = v
            nsm2 += v * v
            x2[i] += hacc[i]
            nx2 += x2[i] * x2[i]
        ks = rho + math.sqrt(nx2)
        f = _shrink(math.sqrt(nsm2), h * ks, ds)
        nw2 = 0.0
        for i in range(n):
            si = sm[i] * f
            wi = c1[i] * e1[i] - s[i] + si
            s[i] = si
            w[i] = wi
            nw2 += wi * wi
        fe = _shrink(math.sqrt(nw2), h * alpha, de)
        ca = (fe - 1.0) / h
        cb = (f - 1.0) / h
        nu2 = 0.0
        for i in range(n):
            ui = w[i] * ca + sm[i] * cb
            u1[i] = ui
            e1[i] = w[i] * fe
            nu2 += ui * ui
        den = math.sqrt(nu2) + du
        u2g = eps / den if den > 0.0 else 0.0
        for i in range(n):
            y = u1[i] * (g2[i] + u2g)
            x2[i] += y * h
            ext = u1[i] * u2g if u2_only else y
            # Extraction filter, two-state form x ← Φx + Γ·ext (first order: Φ01 = Γ1 = 0).
            z1 = dh[i]
            z2 = dh2[i]
            dh[i] = phi00 * z1 + phi01 * z2 + gam0 * ext
            dh2[i] = phi10 * z1 + phi11 * z2 + gam1 * ext
    nx2 = 0.0
    for i in range(n):
        q_prev2[i] = q_prev[i]
        q_prev[i] = q[i]
        nx2 += x2[i] * x2[i]
    P[_FAULTS] = faults
    P[_HISTORY] += 1.0
    return math.sqrt(nx2)


try:  # numba is optional: ``pip install 'ismo[fast]'``
    import numba
except ImportError:  # pragma: no cover - depends on the environment
    HAVE_NUMBA = False
    implicit_kernel = None
else:
    HAVE_NUMBA = True
    _shrink = numba.njit(cache=True, nogil=True)(_shrink)
    implicit_kernel = numba.njit(cache=True, nogil=True)(_implicit)


def pack_params(values: dict[str, float]) -> np.ndarray:
    """Return the parameter vector ``P`` in the order of :data:`PARAMS`."""
    return np.array([float(values[k]) for k in PARAMS])
