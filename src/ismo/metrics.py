"""Accuracy metrics of an estimate against the truth, per joint.

All functions take sample times t, shape (N,) [s], and per-joint arrays of shape (N, nv).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from ismo._types import FloatArray
from ismo.errors import InvalidParameterError, ShapeError

__all__ = [
    "delay",
    "noise_rms",
    "peak",
    "peak_error",
    "recovery_times",
    "rms_error",
    "settling_time",
]


def _check(
    t: FloatArray, estimate: FloatArray, truth: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Return (t, estimate, truth) as float arrays of shapes (N,), (N, nv), (N, nv)."""
    est = np.asarray(estimate, dtype=float)
    tru = np.asarray(truth, dtype=float)
    if est.shape != tru.shape or est.ndim != 2:
        raise ShapeError("estimate", tru.shape, est.shape, hint="Compare (N, nv) arrays.")
    tt = np.asarray(t, dtype=float)
    if tt.shape != (est.shape[0],):
        raise ShapeError("t", (est.shape[0],), tt.shape, hint="Give one time per sample row.")
    return tt, est, tru


def _window(t: FloatArray, start: float, stop: float, what: str) -> NDArray[np.bool_]:
    """Mask of start ≤ t ≤ stop; refuse an empty window."""
    m = (t >= start) & (t <= stop)
    if not m.any():
        raise InvalidParameterError(
            f"{what}: no sample in [{start}, {stop}] s; pick a window inside the run.",
            name="start, stop",
            value=(start, stop),
        )
    return m


def peak(truth: FloatArray) -> FloatArray:
    """Per-joint peak |truth| over the run, shape (nv,)."""
    return np.abs(np.asarray(truth, dtype=float)).max(axis=0)


def settling_time(
    t: FloatArray,
    estimate: FloatArray,
    truth: FloatArray,
    *,
    fraction: float = 0.05,
    stop: float = np.inf,
) -> float:
    """Earliest time after which |estimate − truth| ≤ fraction·peak on every joint [s].

    The band is fraction times each joint's peak |truth| over the whole run; only samples
    at t < ``stop`` are examined, so ``stop`` at a disturbance's first jump measures the
    initial transient alone (the recovery after each jump is :func:`recovery_times`).

    Returns ``inf`` if the error band is still violated at the last sample examined.

    Raises:
        InvalidParameterError: no sample lies before ``stop``.
    """
    t, est, tru = _check(t, estimate, truth)
    band = fraction * peak(tru)
    m = t < stop
    if not m.any():
        raise InvalidParameterError(
            f"settling_time: no sample before stop = {stop} s; pick a later stop.",
            name="stop",
            value=stop,
        )
    tm = t[m]
    bad = np.flatnonzero((np.abs(est[m] - tru[m]) > band).any(axis=1))
    if bad.size == 0:
        return float(tm[0])
    if bad[-1] + 1 >= tm.size:
        return float("inf")
    return float(tm[bad[-1] + 1])


def rms_error(
    t: FloatArray,
    estimate: FloatArray,
    truth: FloatArray,
    *,
    start: float = -np.inf,
    stop: float = np.inf,
    relative: bool = True,
) -> FloatArray:
    """Per-joint RMS error over start ≤ t ≤ stop, relative to each joint's peak if asked.

    A joint whose truth is identically zero has no relative error: it is NaN there.

    Raises:
        InvalidParameterError: no sample lies in [start, stop].
    """
    t, est, tru = _check(t, estimate, truth)
    m = _window(t, start, stop, "rms_error")
    r = np.sqrt(np.mean((est[m] - tru[m]) ** 2, axis=0))
    if not relative:
        return r
    p = peak(tru)
    return np.divide(r, p, out=np.full_like(r, np.nan), where=p > 0.0)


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

    The error is examined on (jump, jump + horizon]; ``inf`` if it never settles there,
    or if no sample lies there (a jump at the end of the log shows no recovery).
    """
    t, est, tru = _check(t, estimate, truth)
    band = fraction * peak(tru)
    out = []
    for tj in jumps:
        m = np.flatnonzero((t > tj) & (t <= tj + horizon))
        if m.size == 0:
            out.append(float("inf"))
            continue
        bad = np.flatnonzero((np.abs(est[m] - tru[m]) > band).any(axis=1))
        if bad.size == 0:
            out.append(float(t[m[0]] - tj))
        elif bad[-1] + 1 >= m.size:
            out.append(float("inf"))
        else:
            out.append(float(t[m[bad[-1] + 1]] - tj))
    return np.array(out)


def peak_error(
    t: FloatArray,
    estimate: FloatArray,
    truth: FloatArray,
    *,
    start: float = -np.inf,
    stop: float = np.inf,
    relative: bool = False,
) -> FloatArray:
    """Per-joint max |estimate − truth| over start ≤ t ≤ stop, shape (nv,).

    With ``relative`` it is divided by each joint's peak |truth| over the whole run; a
    joint whose truth is identically zero is NaN there, as in :func:`rms_error`.
    """
    t, est, tru = _check(t, estimate, truth)
    m = _window(t, start, stop, "peak_error")
    e = np.abs(est[m] - tru[m]).max(axis=0)
    if not relative:
        return e
    p = peak(tru)
    return np.divide(e, p, out=np.full_like(e, np.nan), where=p > 0.0)


def delay(
    t: FloatArray,
    estimate: FloatArray,
    truth: FloatArray,
    *,
    start: float = -np.inf,
    stop: float = np.inf,
    max_lag: float = 0.1,
) -> float:
    """Lag of best normalised cross-correlation of the estimate against the truth [s].

    For lags L = 0, 1, …, round(max_lag/dt) samples, the correlation
    c(L) = Σ_k ⟨x̂_{k+L}, x_k⟩ / √(Σ‖x̂_{k+L}‖² Σ‖x_k‖²) over the samples k in
    [start, stop] (all joints pooled) is computed; the maximising lag is refined by a
    parabola through its neighbours. A causal estimate lags, so L ≥ 0. A sharp
    disturbance (the square pulse (55)) gives a well-defined peak; a slow one a flat one.

    Returns:
        The delay [s].

    Raises:
        InvalidParameterError: fewer than 3 samples in the window, or the truth (or the
            estimate at every lag) is zero there.
    """
    t, est, tru = _check(t, estimate, truth)
    idx = np.flatnonzero((t >= start) & (t <= stop))
    if idx.size < 3:
        raise InvalidParameterError(
            f"delay: fewer than 3 samples in [{start}, {stop}] s; widen the window.",
            name="start, stop",
            value=(start, stop),
        )
    dt = float(t[1] - t[0])
    nlag = int(round(max_lag / dt))
    i0, i1 = int(idx[0]), int(idx[-1]) + 1
    x = tru[i0:i1]
    sx = float(np.sum(x * x))
    if sx == 0.0:
        raise InvalidParameterError(
            "delay: the truth is zero in the window; pick a window with a disturbance.",
            name="truth",
            value=truth,
        )
    c = np.full(nlag + 1, -np.inf)
    for lag in range(nlag + 1):
        j1 = min(i1 + lag, len(t))
        y = est[i0 + lag : j1]
        xx = x[: y.shape[0]]
        sy = float(np.sum(y * y))
        if y.shape[0] < 2 or sy == 0.0:
            continue
        c[lag] = float(np.sum(y * xx)) / np.sqrt(sy * float(np.sum(xx * xx)))
    if not np.isfinite(c).any():
        raise InvalidParameterError(
            "delay: the estimate is zero in the window at every lag; there is nothing to "
            "correlate (did the observer run?).",
            name="estimate",
            value=estimate,
        )
    best = int(np.argmax(c))
    frac = 0.0
    if 0 < best < nlag and np.isfinite(c[best - 1]) and np.isfinite(c[best + 1]):
        a, b, d = c[best - 1], c[best], c[best + 1]
        den = a - 2.0 * b + d
        if den < 0.0:
            frac = 0.5 * (a - d) / den
    return (best + frac) * dt


def noise_rms(
    t: FloatArray,
    estimate: FloatArray,
    windows: Sequence[tuple[float, float]],
    *,
    remove_mean: bool = True,
) -> FloatArray:
    """Per-joint RMS of an estimate inside windows where the truth is zero, shape (nv,).

    Args:
        t: sample times [s].
        estimate: estimate, shape (N, nv), e.g. d̂_ext [N m].
        windows: (start, end) intervals [s] with no disturbance.
        remove_mean: subtract each window's per-joint mean first, so a bias (e.g. from
            model mismatch) is not counted as noise.
    """
    est = np.asarray(estimate, dtype=float)
    t = np.asarray(t, dtype=float)
    if t.ndim != 1:
        raise ShapeError("t", "(N,)", t.shape, hint="Give one time per sample row.")
    if est.ndim != 2 or est.shape[0] != len(t):
        raise ShapeError("estimate", f"({len(t)}, nv)", est.shape)
    parts = []
    for a, b in windows:
        m = (t >= a) & (t <= b)
        if m.any():
            seg = est[m]
            parts.append(seg - seg.mean(axis=0) if remove_mean else seg)
    if not parts:
        raise InvalidParameterError(
            f"noise_rms: no sample in the windows {list(windows)}; pick windows inside the run.",
            name="windows",
            value=windows,
        )
    allp = np.concatenate(parts)
    return np.sqrt(np.mean(allp**2, axis=0))
