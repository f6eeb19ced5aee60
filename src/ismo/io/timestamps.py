"""Timestamps of real logs: the sample period, its plausibility, repeats and jitter.

Real loggers rarely write a clean ``t_k = t_0 + k·dt``:

    * **Repeated samples.** A logger that polls faster than the robot publishes writes the
      same state twice (every signal equal to the previous row's, with a new timestamp).
      :func:`repeated_samples` finds them; they carry no information and make the observer
      see a standstill followed by a jump.
    * **Stale positions.** A logger that joins signals from different sources can write a
      new torque beside the previous sample's positions: q (and often q̇) equals the previous
      row's on every joint while the arm moves, and the next row jumps by the motion that
      was missed. :func:`stale_positions` finds them: a run of equal rows is stale when,
      on some joint, q steps in the same direction over the interval before the run and
      over the interval after it, both steps at least ``STALE_MIN_STEPS`` times that
      joint's typical second difference (the median |Δ²q| of the log). Stopping for
      exactly the run between two such steps, on every joint at once, changes the step by
      the step itself: an acceleration spike tens of times the log's typical one. An arm
      at rest or creeping, whose q repeats legitimately, steps by about its second
      difference, and one that reverses steps the other way. On the Gaz et al. Panda log
      there are 122 such rows while the arm moves at 0.3–1 rad/s (steps 500–1000 times the
      median second difference); each left in gives a transient of 32–127 N m (10th–90th
      percentile) in the ISMO's estimate. The beam_handling logs, at rest or creeping where
      q repeats, have none.
    * **Jitter.** A timestamp taken by the logging computer scatters around the robot's
      regular tick. :func:`tick` estimates the tick robustly: each interval counts as
      m_k = max(1, round(Δt_k / Δt_med)) ticks (Δt_med the median interval), or, when some
      interval is ambiguous (jitter beyond a quarter of a tick), m_k from the stamps' places
      on the grid (:func:`ismo._timegrid.grid_ticks`: jitter up to half a tick stays
      jitter), and the tick is the span over the number of ticks, (t_{N−1} − t_0) / Σ m_k.
      The jitter of single intervals cancels (only the two end stamps enter), and a dropped
      sample counts as the two ticks it spans instead of pulling a median or mean up.
    * **Snapping.** :func:`snap_to_tick` moves every timestamp to the nearest tick
      t_0 + n_k·tick, keeping the order (n_k ≥ n_{k−1} + 1), so jitter disappears and real
      gaps (n_k − n_{k−1} > 1) stay gaps.
    * **Time from the velocity.** Where the log has a measured velocity, the robot's own
      clock is in the data: over the interval k the positions moved by Δq_k, and with the
      mean velocity v̄_k = (v_k + v_{k+1})/2 the interval lasted d_k = Δq_k·v̄_k / ‖v̄_k‖²
      [s] (the least-squares duration over the joints). :func:`ticks_from_velocity`
      counts n_k = max(1, round(d_k / h)) ticks per interval, the tick h being the
      least-squares fit Σ d_k‖v̄_k‖² / Σ n_k‖v̄_k‖² of those durations, and rebuilds
      t_k = t_0 + h·Σ n_i. Intervals that Δq cannot time (a duration error, estimated from
      the joints' disagreement ‖Δq_k − d_k v̄_k‖ / (‖v̄_k‖ √(nv − 1)), above
      1/``VELOCITY_TIMING_RESOLUTION`` of the tick: slow motion, rounding of q) keep the
      count of their timestamps: each run of them is snapped to the tick as
      :func:`snap_to_tick` does, so the jitter enters only at the run's ends. On the Gaz et al.
      Panda log (jitter 0.7–1.6 ms around a 1 ms tick) this recovers the 1 ms tick to
      ±0.01 ms per interval and finds 1714 missing ticks, where snapping finds 1499.
    * **Units.** A time column in ms, µs or ns read as seconds gives a sample period no
      robot log has: :func:`check_sample_period` refuses it and names the unit that fits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ismo._timegrid import sample_ticks
from ismo._types import FloatArray
from ismo.errors import LogFormatError
from ismo.io.formats import TIME_UNITS

__all__ = [
    "MAX_SAMPLE_PERIOD",
    "MIN_SAMPLE_PERIOD",
    "SNAP_DISAGREEMENT",
    "STALE_MIN_STEPS",
    "TimestampRepairs",
    "check_sample_period",
    "repeated_samples",
    "stale_positions",
    "snap_to_tick",
    "tick",
    "ticks_from_velocity",
    "velocity_disagreements",
]

#: Longest sample period accepted for a robot log [s]; 10 Hz is slower than any joint
#: torque loop, while a ms column read as seconds gives 1 s.
MAX_SAMPLE_PERIOD = 0.1
#: Shortest sample period accepted [s] (100 kHz); an s column read as ns would be 1e-12.
MIN_SAMPLE_PERIOD = 1e-5
_UNIT_HINTS = (("ms", 1e-3), ("us", 1e-6), ("ns", 1e-9))
#: An interval is timed from Δq when its duration error is below 1/this of the tick [-].
VELOCITY_TIMING_RESOLUTION = 20.0
#: Step on both sides of a run of equal positions, in units of the joint's typical second
#: difference, above which the run is stale (:func:`stale_positions`) [-].
STALE_MIN_STEPS = 50.0
#: Share of snapped intervals the log's velocity may count differently before snapping is
#: called unreliable (:attr:`TimestampRepairs.snap_unreliable`) [-].
SNAP_DISAGREEMENT = 0.01


@dataclass(frozen=True)
class TimestampRepairs:
    """What was done to a log's timestamps (reported by the CLI).

    Attributes:
        repeated: samples dropped because every signal equalled the previous sample's.
        stale: samples dropped because their positions were the previous sample's while
            the arm moved (:func:`stale_positions`).
        snapped: timestamps moved onto the tick (by more than 1e-9 of the tick).
        max_shift: largest move of a timestamp [s].
        missing_ticks: ticks without a sample after snapping (the gaps that remain).
        tick: the tick the timestamps were snapped to [s] (0 when not snapped).
        from_velocity: the ticks were counted from the velocity
            (:func:`ticks_from_velocity`), not from the timestamps.
        velocity_disagreements: snapped intervals whose tick count the log's velocity
            gives differently (:func:`velocity_disagreements`); None when not checked
            (no velocity, or the ticks came from it).
        intervals: intervals between the samples kept.
    """

    repeated: int = 0
    stale: int = 0
    snapped: int = 0
    max_shift: float = 0.0
    missing_ticks: int = 0
    tick: float = 0.0
    from_velocity: bool = False
    velocity_disagreements: int | None = None
    intervals: int = 0

    def summary(self) -> str:
        """One line describing the repairs."""
        parts = [f"dropped {self.repeated} repeated sample(s)"]
        if self.stale:
            parts.append(f"dropped {self.stale} sample(s) with stale positions")
        if self.tick > 0:
            how = "rebuilt from the velocity" if self.from_velocity else "snapped"
            parts.append(
                f"{how} {self.snapped} timestamp(s) to the {self.tick * 1e3:.6g} ms tick "
                f"(largest shift {self.max_shift * 1e3:.3g} ms, {self.missing_ticks} missing "
                "tick(s) left as gaps)"
            )
        if self.snap_unreliable:
            parts.append(self.snap_hint())
        return "; ".join(parts)

    def snap_hint(self) -> str:
        """What the log's velocity says of the snapped intervals, and the repair that fits."""
        return (
            f"the log's velocity counts {self.velocity_disagreements} of the "
            f"{self.intervals} intervals differently: the stamps jitter too much to snap, "
            "pass --time-from-velocity (repair_timestamps='velocity')"
        )

    @property
    def snap_unreliable(self) -> bool:
        """More than ``SNAP_DISAGREEMENT`` of the snapped intervals contradict the velocity."""
        d = self.velocity_disagreements
        return d is not None and d > SNAP_DISAGREEMENT * max(self.intervals, 1)


def tick(t: FloatArray) -> float:
    """Return the robust sample period of increasing timestamps ``t`` [s] (module docstring).

    Args:
        t: strictly increasing sample times, shape (N,) with N ≥ 2 [s].

    Returns:
        The tick [s].
    """
    with np.errstate(over="ignore", invalid="ignore"):
        d = np.diff(t)
        med = float(np.median(d))
        if not (math.isfinite(med) and med > 0.0):
            return med
        ticks = sample_ticks(t, med)
        return float(t[-1] - t[0]) / float(np.sum(ticks))


def check_sample_period(dt: float, source: str, time_column: str, unit: str) -> None:
    """Refuse a sample period no robot log has, naming the unit that would fit.

    Args:
        dt: the sample period in seconds after applying ``unit`` [s].
        source: the log, for the message.
        time_column: the time column's name, for the message.
        unit: the unit the column was read in.

    Raises:
        LogFormatError: ``dt`` is outside [MIN_SAMPLE_PERIOD, MAX_SAMPLE_PERIOD).
    """
    if MIN_SAMPLE_PERIOD <= dt < MAX_SAMPLE_PERIOD:
        return
    hint = ""
    if dt >= MAX_SAMPLE_PERIOD:
        for name, factor in _UNIT_HINTS:
            if MIN_SAMPLE_PERIOD <= dt * factor / _per(unit) * 1.0 < MAX_SAMPLE_PERIOD:
                # dt·factor/(seconds per current unit): the period if the column were `name`
                hint = (
                    f" It looks like {name}: pass --time-unit {name} "
                    f"(LogFormat(time_unit={name!r})), or --preset franka for a libfranka log."
                )
                break
    raise LogFormatError(
        f"Log {source!r}: the time column {time_column!r} read in {unit} gives a sample "
        f"period of {dt:.6g} s, implausible for a robot log (accepted: "
        f"{MIN_SAMPLE_PERIOD:g} s to {MAX_SAMPLE_PERIOD:g} s).{hint or ' Check its unit.'}"
    )


def _per(unit: str) -> float:
    return TIME_UNITS[unit]


def repeated_samples(*signals: FloatArray | None) -> NDArray[np.bool_]:
    """Mask of samples whose every signal equals the previous sample's exactly.

    Args:
        *signals: arrays of shape (N, n) (or None, skipped), e.g. q, τ, v, reference.

    Returns:
        Boolean mask, shape (N,); sample 0 is never a repeat.
    """
    arrays = [s for s in signals if s is not None]
    n = arrays[0].shape[0]
    same = np.ones(max(n - 1, 0), dtype=bool)
    for a in arrays:
        # NaN != NaN: a NaN-voided reference never makes two samples equal by itself.
        same &= np.all(a[1:] == a[:-1], axis=1)
    return np.concatenate(([False], same))


def stale_positions(q: FloatArray, min_steps: float = STALE_MIN_STEPS) -> NDArray[np.bool_]:
    """Mask of samples whose positions are the previous sample's while the arm moves.

    A run of rows a..b with q_a = … = q_b (every joint) is stale from a + 1 to b when, on
    some joint j, the step before it, q_a − q_{a−1}, and the step after it,
    q_{b+1} − q_b, have the same sign and are both at least ``min_steps``·s_j (module
    docstring). s_j is joint j's typical second difference, the median of |Δ²q_j| over the
    log, and at least its resolution, the smallest non-zero |Δq_j|: a stop within a tick
    changes the step by the step itself, far more than the arm's acceleration and the
    rounding of q change it elsewhere. Runs at either end of the log have no step on one
    side and are never stale.

    Args:
        q: joint positions, shape (N, nv) [rad or m]; exactly repeated samples already
            dropped (:func:`repeated_samples`).
        min_steps: the step needed on both sides, in units of s_j [-].

    Returns:
        Boolean mask, shape (N,).
    """
    q = np.asarray(q, dtype=np.float64)
    n = q.shape[0]
    stale = np.zeros(n, dtype=bool)
    if n < 4:
        return stale
    dq = np.diff(q, axis=0)
    steps = np.abs(dq)
    with np.errstate(invalid="ignore"):
        resolution = np.where(steps > 0, steps, np.inf).min(axis=0)
    floor = min_steps * np.maximum(np.median(np.abs(np.diff(dq, axis=0)), axis=0), resolution)
    equal = np.all(dq == 0.0, axis=1)  # equal[i]: q_{i+1} = q_i
    edges = np.flatnonzero(np.diff(np.concatenate(([0], equal.astype(np.int8), [0]))))
    first, last = edges[0::2], edges[1::2]  # runs: rows first..last are equal
    inner = (first > 0) & (last < n - 1)
    first, last = first[inner], last[inner]
    before, after = dq[first - 1], dq[last]  # the steps before and after each run
    moving = (np.sign(before) == np.sign(after)) & (np.abs(before) >= floor)
    hit = np.any(moving & (np.abs(after) >= floor), axis=1)
    for a, b in zip(first[hit], last[hit], strict=True):
        stale[a + 1 : b + 1] = True
    return stale


def snap_to_tick(t: FloatArray) -> tuple[FloatArray, TimestampRepairs]:
    """Snap jittered timestamps to the regular tick t_0 + n_k·tick (module docstring).

    Args:
        t: strictly increasing sample times, shape (N,) [s].

    Returns:
        The snapped times, shape (N,) [s], and what was changed.
    """
    h = tick(t)
    n = np.rint((t - t[0]) / h).astype(np.int64)
    k = np.arange(n.shape[0], dtype=np.int64)
    # keep the order: n_k ≥ n_{k−1} + 1
    n = np.maximum.accumulate(n - k) + k
    snapped = t[0] + h * n.astype(np.float64)
    shift = np.abs(snapped - t)
    repairs = TimestampRepairs(
        snapped=int(np.count_nonzero(shift > 1e-9 * h)),
        max_shift=float(shift.max()) if shift.size else 0.0,
        missing_ticks=int(n[-1] - (n.shape[0] - 1)) if n.size else 0,
        tick=h,
    )
    return snapped, repairs


def ticks_from_velocity(
    t: FloatArray, q: FloatArray, v: FloatArray
) -> tuple[FloatArray, TimestampRepairs]:
    """Rebuild the timestamps from the positions and the measured velocity (module docstring).

    Args:
        t: strictly increasing logged sample times, shape (N,) [s]; repeated samples
            already dropped.
        q: joint positions, shape (N, nv) [rad or m].
        v: measured joint velocities, shape (N, nv) [rad/s or m/s].

    Returns:
        The rebuilt times t_0 + h·n_k, shape (N,) [s], and what was changed
        (``from_velocity=True``, ``tick`` = h).
    """
    h0 = tick(t)
    dq = np.diff(np.asarray(q, dtype=np.float64), axis=0)
    vm = 0.5 * (np.asarray(v, dtype=np.float64)[1:] + np.asarray(v, dtype=np.float64)[:-1])
    speed2 = np.sum(vm**2, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        duration = np.sum(dq * vm, axis=1) / speed2
    # The duration's error: from the joints' disagreement, ‖Δq − d v̄‖ / ‖v̄‖ / √(nv − 1)
    # [s] (rounding of q, noise of v); one joint: from its resolution, the smallest
    # non-zero |Δq|, r / |v̄|. Time only the intervals where it is small.
    nv = dq.shape[1]
    with np.errstate(invalid="ignore", divide="ignore"):
        if nv > 1:
            misfit = np.linalg.norm(dq - duration[:, None] * vm, axis=1)
            error = misfit / np.sqrt(speed2) / math.sqrt(nv - 1)
        else:
            steps = np.abs(dq[:, 0])
            res = float(steps[steps > 0].min()) if np.any(steps > 0) else math.inf
            error = res / np.sqrt(speed2)
    timed = (speed2 > 0.0) & (error * VELOCITY_TIMING_RESOLUTION <= h0)
    timed &= np.isfinite(duration) & (duration > 0.0)
    counts = np.ones(dq.shape[0])
    h = h0
    if np.count_nonzero(timed) >= 2:
        n_v = np.maximum(1.0, np.rint(duration[timed] / h0))
        h = float(np.sum(duration[timed] * speed2[timed]) / np.sum(n_v * speed2[timed]))
        counts[timed] = np.maximum(1.0, np.rint(duration[timed] / h))
    # Runs of untimed intervals: snap their stamps to the tick within the run, so that the
    # jitter enters only at the run's two ends (as in snap_to_tick).
    edges = np.flatnonzero(np.diff(np.concatenate(([0], (~timed).astype(np.int8), [0]))))
    for a, b in zip(edges[0::2], edges[1::2], strict=True):
        seg, _ = snap_to_tick(t[a : b + 1])
        counts[a:b] = np.maximum(1.0, np.rint(np.diff(seg) / h0))
    n = np.concatenate(([0.0], np.cumsum(counts)))
    rebuilt = t[0] + h * n
    shift = np.abs(rebuilt - t)
    repairs = TimestampRepairs(
        snapped=int(np.count_nonzero(shift > 1e-9 * h)),
        max_shift=float(shift.max()) if shift.size else 0.0,
        missing_ticks=int(n[-1] - (n.shape[0] - 1)),
        tick=h,
        from_velocity=True,
    )
    return rebuilt, repairs


def velocity_disagreements(t: FloatArray, snapped: FloatArray, q: FloatArray, v: FloatArray) -> int:
    """Snapped intervals whose tick count the positions and velocity give differently.

    Args:
        t: the logged sample times, shape (N,) [s].
        snapped: the same samples snapped to the tick (:func:`snap_to_tick`), shape (N,) [s].
        q: joint positions, shape (N, nv) [rad or m].
        v: measured joint velocities, shape (N, nv) [rad/s or m/s].

    Returns:
        The number of intervals, of N − 1, that :func:`ticks_from_velocity` counts as a
        different number of ticks.
    """
    rebuilt, rep = ticks_from_velocity(t, q, v)
    h = tick(snapped)
    n_snap = np.rint(np.diff(snapped) / h)
    n_vel = np.rint(np.diff(rebuilt) / rep.tick)
    return int(np.count_nonzero(n_snap != n_vel))
