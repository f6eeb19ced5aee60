"""Accuracy metrics of an estimate against the truth, per joint.

All functions take sample times t, shape (N,) [s], and per-joint arrays of shape (N, nv).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ismo.errors import ShapeError

__all__ = ["peak", "recovery_times", "rms_error", "settling_time"]

FloatArray = NDArray[np.float64]


def _check(estimate: FloatArray, truth: FloatArray) -> tuple[FloatArray, FloatArray]:
    est = np.asarray(estimate, dtype=float)
    tru = np.asarray(truth, dtype=float)
    if est.shape != tru.shape or est.ndim != 2:
        raise ShapeError("estimate", tru.shape, est.shape, hint="Compare (N, nv) arrays.")
    return est, tru


def peak(truth: FloatArray) -> FloatArray:
    """Per-joint peak |truth| over the run, shape (nv,)."""
    return np.abs(np.asarray(truth, dtype=float)).max(axis=0)


def settling_time(
    t: FloatArray, estimate: FloatArray, truth: FloatArray, *, fraction: float = 0.05
) -> float:
    """Earliest time after which |estimate − truth| ≤ fraction·peak on every joint [s].

    Returns ``inf`` if the error band is still violated at the last sample.
    """
    est, tru = _check(estimate, truth)
    band = fraction * peak(tru)
    bad = np.flatnonzero((np.abs(est - tru) > band).any(axis=1))
    if bad.size == 0:
        return float(t[0])
    if bad[-1] + 1 >= len(t):
        return float("inf")
    return float(t[bad[-1] + 1])


def rms_error(
    t: FloatArray,
    estimate: FloatArray,
    truth: FloatArray,
    *,
    start: float = -np.inf,
    stop: float = np.inf,
    relative: bool = True,
) -> FloatArray:
    """Per-joint RMS error over start ≤ t ≤ stop, relative to each joint's peak if asked."""
    est, tru = _check(estimate, truth)
    m = (t >= start) & (t <= stop)
    r = np.sqrt(np.mean((est[m] - tru[m]) ** 2, axis=0))
    return r / peak(tru) if relative else r


def recovery_times(
    t: FloatArray,
    estimate: FloatArray,
    truth: FloatArray,
    jumps: list[float] | tuple[float, ...],
    *,
    fraction: float = 0.05,
    horizon: float = 0.5,
) -> FloatArray:
    """Time after each jump until the error stays within fraction·peak on every joint [s].

    The error is examined on (jump, jump + horizon]; ``inf`` if it never settles there.
    """
    est, tru = _check(estimate, truth)
    band = fraction * peak(tru)
    out = []
    for tj in jumps:
        m = np.flatnonzero((t > tj) & (t <= tj + horizon))
        bad = np.flatnonzero((np.abs(est[m] - tru[m]) > band).any(axis=1))
        if bad.size == 0:
            out.append(float(t[m[0]] - tj) if m.size else 0.0)
        elif bad[-1] + 1 >= m.size:
            out.append(float("inf"))
        else:
            out.append(float(t[m[bad[-1] + 1]] - tj))
    return np.array(out)
