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
    "beta",
    "substeps",
    "glitch_threshold",
    "check_saturation",
    "faults_out",
    "history",
)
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

    Writes the fault bits to ``P[faults_out]`` and the position it used to row q_used.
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
    # Same rules as Observer._screen: saturation flag, then spike rejection.
    faults = 0
    if P[10] > 0.0:
        for i in range(n):
            if abs(tau[i]) * inv_effort[i] >= 1.0:
                faults |= _SATURATION
                break
    glitch = False
    if P[12] >= 2.0:
        for i in range(n):
            if abs(q_in[i] - (2.0 * q_prev[i] - q_prev2[i])) > P[9]:
                glitch = True
                break
    for i in range(n):
        q[i] = 2.0 * q_prev[i] - q_prev2[i] if glitch else q_in[i]
    if glitch:
        faults |= _GLITCH
    h = P[0]
    rho = P[1]
    alpha = P[2]
    eps = P[3]
    de = P[4]
    ds = P[5]
    du = P[6]
    beta = P[7]
    m = int(P[8])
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
            dh[i] += (ext - dh[i]) * beta
    nx2 = 0.0
    for i in range(n):
        q_prev2[i] = q_prev[i]
        q_prev[i] = q[i]
        nx2 += x2[i] * x2[i]
    P[11] = faults
    P[12] += 1.0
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
