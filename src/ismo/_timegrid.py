"""Timestamps on a regular tick: which tick each sample belongs to, despite jitter.

A logger stamps sample k at t_k = t_0 + h·n_k + j_k: a tick h [s], an integer tick index
n_k (n_k − n_{k−1} > 1 where samples were dropped) and a jitter j_k. Counting each interval
as round(Δt_k / h) ticks is right only while |j_k − j_{k−1}| < h/2, i.e. jitter below a
quarter of a tick; a jitter of ±0.3 ms at 1 kHz then counts intervals of 1.6 ms as two
ticks (a false gap) and pulls the tick estimate down (0.988 ms).

:func:`grid_ticks` assigns n_k from the position of each stamp on the tick grid instead, so
that any jitter below half a tick is taken as jitter: it fits t_0 and h by least squares
to the stamps of a growing prefix of the log (256 samples, then twice as many each round),
each time rounding (t_k − t_0)/h with the fit of the round before, so the tick is known
well enough before it is extrapolated further. The result is accepted only when every
stamp lies within half a tick of its grid point; otherwise (a clock that wanders by more
than half a tick, or jitter beyond it) it returns None and the caller keeps counting
intervals.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ismo._types import FloatArray

__all__ = ["GRID_TOLERANCE", "grid_ticks", "interval_ticks", "sample_ticks"]

#: Largest distance of a stamp from its grid point for the grid to be accepted [ticks].
GRID_TOLERANCE = 0.5
#: Samples of the first prefix fitted by :func:`grid_ticks`.
_FIRST_PREFIX = 2048
#: Stamps over which the coherence search ends (then least squares on rounded ticks).
_COHERENT_PREFIX = 1 << 17
#: Stamps per block of :func:`_refine` [-].
_BLOCK = 1024
#: Relative range searched around the first estimate of the tick [-].
_SEARCH = 0.05


def _coherence(x: FloatArray, hs: FloatArray) -> FloatArray:
    """|Σ_k exp(2πi·x_k/h)| for each trial tick h of ``hs`` (x, hs in s)."""
    out = np.empty(hs.shape[0])
    for a in range(0, hs.shape[0], 16):
        z = np.exp((2j * np.pi) * (x[None, :] / hs[a : a + 16, None]))
        out[a : a + 16] = np.abs(z.sum(axis=1))
    return out


def _coarse(x: FloatArray, h: float) -> tuple[float, float, int]:
    """Tick and origin of the stamps ``x`` [s] from their phase coherence on trial ticks.

    On the right tick h the phases 2π·x_k/h cluster (jitter ±J spreads them over ±2πJ/h),
    so |Σ exp(2πi·x_k/h)| peaks there, with a width of about h/W over W stamps; on a wrong
    tick they wind around the circle. Trial ticks within ±:data:`_SEARCH` of ``h`` over the
    first :data:`_FIRST_PREFIX` stamps, spaced a quarter of the peak's width; then on
    4 times as many stamps within two widths of the last peak, until
    :data:`_COHERENT_PREFIX` stamps or all. The origin is the phase of the sum. Returns
    (tick [s], origin [s], the stamps used).
    """
    w = min(x.shape[0], _FIRST_PREFIX)
    step = h / (4.0 * w)
    k = int(_SEARCH * h / step)
    best = h
    while True:
        hs = best + step * np.arange(-k, k + 1)
        best = float(hs[int(np.argmax(_coherence(x[:w], hs)))])
        if w >= min(x.shape[0], _COHERENT_PREFIX):
            break
        w = min(x.shape[0], _COHERENT_PREFIX, 4 * w)
        step, k = h / (4.0 * w), 32
    theta = float(np.angle(np.exp((2j * np.pi) * (x[:w] / best)).sum()))
    return best, theta / (2.0 * np.pi) * best, w


def _refine(x: FloatArray, h: float, origin: float) -> tuple[float, float]:
    """Tick and origin from the drift of the stamps' phase over the whole log.

    The phase of each stamp on the trial tick, averaged over blocks of
    :data:`_BLOCK` stamps (where jitter averages out), drifts linearly by 1 − h/H per
    tick when the true tick is H; a weighted least-squares line through the unwrapped
    block phases gives H and the origin.
    """
    z = np.exp((2j * np.pi) * ((x - origin) / h))
    block = min(_BLOCK, max(128, x.shape[0] // 32))
    m = max(1, x.shape[0] // block)
    size = m * block if x.shape[0] >= block else x.shape[0]
    blocks = z[:size].reshape(m, -1).sum(axis=1)
    centre = x[:size].reshape(m, -1).mean(axis=1)
    weight = np.abs(blocks)
    psi = np.unwrap(np.angle(blocks)) / (2.0 * np.pi)
    if m == 1:
        return h, origin + float(psi[0]) * h
    u = (centre - origin) / h
    sw = float(weight.sum())
    um, pm = float(np.dot(weight, u)) / sw, float(np.dot(weight, psi)) / sw
    var = float(np.dot(weight, (u - um) ** 2))
    if not var > 0.0:
        return h, origin
    b = float(np.dot(weight, (u - um) * (psi - pm))) / var
    a = pm - b * um
    # phase ψ ≈ a + b·u: stamps sit at origin + h·(u − ψ) = origin + a'·h + (1 − b)·h·u
    tick = h / (1.0 - b) if b < 1.0 else h
    return tick, origin + a * h


def interval_ticks(t: FloatArray, h: float) -> NDArray[np.int64]:
    """Ticks per interval counted one interval at a time: max(1, round(Δt_k / h)), (N−1,)."""
    with np.errstate(over="ignore", invalid="ignore"):
        return np.maximum(1, np.rint(np.diff(t) / h)).astype(np.int64)


def _ordered(x: FloatArray) -> NDArray[np.int64]:
    """round(x) made strictly increasing from 0: n_k ≥ n_{k−1} + 1 (x_0 ≈ 0)."""
    n = np.rint(x).astype(np.int64)
    n -= n[0]
    k = np.arange(n.shape[0], dtype=np.int64)
    return np.maximum.accumulate(n - k) + k


def grid_ticks(t: FloatArray, h: float) -> tuple[NDArray[np.int64], float, float] | None:
    """The tick index of every stamp, the tick and the grid's origin (module docstring).

    Args:
        t: strictly increasing sample times, shape (N,) [s].
        h: a first estimate of the tick [s] (the median interval, or a known period).

    Returns:
        ``(n, tick, t0)``: tick indices (N,) with n_0 = 0, strictly increasing; the fitted
        tick [s]; the grid's origin [s], so that t_k ≈ t0 + tick·n_k. None when the stamps
        do not fit one grid within :data:`GRID_TOLERANCE` of a tick (or N < 3, or h is
        not a positive finite number).
    """
    t = np.asarray(t, dtype=np.float64)
    size = t.shape[0]
    if size < 3 or not (math.isfinite(h) and h > 0.0):
        return None
    rel = t - t[0]
    tick, origin, _ = _coarse(rel, float(h))
    for _ in range(3):
        tick, origin = _refine(rel, tick, origin)
    n = _ordered((rel - origin) / tick)
    # With every stamp on its tick, the least-squares line through all of them.
    nf = n.astype(np.float64)
    nm, tm = float(nf.mean()), float(rel.mean())
    var = float(np.dot(nf - nm, nf - nm))
    if var > 0.0:
        tick = float(np.dot(nf - nm, rel - tm)) / var
        origin = tm - tick * nm
    if not float(np.max(np.abs(rel - origin - tick * nf))) < GRID_TOLERANCE * tick:
        if size > _MINIMAX_SIZE:
            return None
        polished = _minimax(rel, tick, origin)
        if polished is None:
            return None
        n, tick, origin = polished
    return n, tick, float(t[0] + origin)


#: Largest log whose grid is polished by the minimax fit when least squares misses.
_MINIMAX_SIZE = 50_000


def _minimax(
    x: FloatArray, h: float, origin: float
) -> tuple[NDArray[np.int64], float, float] | None:
    """The line t0 + h·n with the smallest largest distance to the stamps (a linear program).

    Least squares weighs every stamp; the question is whether all of them lie within half a
    tick of one grid, which the minimax (Chebyshev) line answers directly. Rounded again
    with each new line until the ticks stop changing (at most 5 rounds).
    """
    from scipy.optimize import linprog

    n = _ordered((x - origin) / h)
    for _ in range(5):
        nf = n.astype(np.float64)
        ones = np.ones_like(nf)
        # variables (origin, h, r): minimise r with |x − origin − h·n| ≤ r
        a = np.block([[-ones[:, None], -nf[:, None], -ones[:, None]],
                      [ones[:, None], nf[:, None], -ones[:, None]]])  # fmt: skip
        b = np.concatenate([-x, x])
        res = linprog([0.0, 0.0, 1.0], A_ub=a, b_ub=b, bounds=[(None, None), (0.0, None),
                      (0.0, None)], method="highs")  # fmt: skip
        if not res.success:
            return None
        origin, h, r = (float(v) for v in res.x)
        new = _ordered((x - origin) / h)
        if np.array_equal(new, n):
            return (n, h, origin) if r < GRID_TOLERANCE * h else None
        n = new
    return None


def sample_ticks(t: FloatArray, h: float) -> NDArray[np.int64]:
    """Ticks per interval of the stamps ``t`` [s] on a tick near ``h`` [s], shape (N−1,).

    Counted one interval at a time (:func:`interval_ticks`) when every interval is within a
    quarter of a tick of a whole number of ticks (then that count is unambiguous); else
    from the stamps' places on the grid (:func:`grid_ticks`), so that jitter up to half a
    tick is not taken for dropped samples; else (no grid fits) one interval at a time.
    """
    steps = interval_ticks(t, h)
    with np.errstate(over="ignore", invalid="ignore"):
        off = np.abs(np.diff(t) / h - steps)
    if t.shape[0] < 3 or bool(np.all(off < 0.25)):
        return steps
    grid = grid_ticks(t, h)
    return steps if grid is None else np.diff(grid[0])
