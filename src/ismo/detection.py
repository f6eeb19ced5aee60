"""Contact detection on estimated external joint torques, with hysteresis and a minimum duration.

A per-joint Schmitt trigger with time qualification, run causally on d̂_ext (an observer's
``tau_ext``):

* **onset**: contact is *confirmed* once some joint has exceeded its threshold,
  ``|d̂_ext,i| > θ_i``, on ``n_on`` consecutive samples, ``n_on = ⌈min_duration/dt⌉`` (at
  least 1). Shorter pulses are never reported.
* **release**: contact ends once every joint has been below the release level,
  ``|d̂_ext,i| < r·θ_i`` (``r = release_ratio``), on ``n_off`` consecutive samples,
  ``n_off = ⌈hold_time/dt⌉`` (at least 1). Chatter between ``r·θ`` and ``θ``, or dips below
  ``r·θ`` shorter than ``hold_time``, do not split a contact.

The flag is causal: ``active[k]`` only uses samples 0..k, so it lags the true onset by
about ``min_duration`` plus the observer delay. :meth:`ContactDetector.detect` (batch) and
:meth:`ContactDetector.update` (streaming) run the same state machine and give the same flags.

Thresholds can be derived from a contact-free run (:meth:`ContactDetector.from_contact_free_run`)
as θ_i = k · RMS_i, where RMS_i is the root mean square of d̂_ext,i about zero, so that a
model-error bias counts as noise as well.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from ismo._types import FloatArray
from ismo._validation import (
    as_samples,
    as_vector,
    check_increasing,
    check_median_interval,
    nonnegative_scalar,
    positive_scalar,
)
from ismo.errors import InvalidParameterError, ShapeError

__all__ = [
    "ContactDetector",
    "ContactReport",
    "DetectionMetrics",
    "DetectorSettings",
    "detection_metrics",
]

Interval = tuple[float, float]


def _count(duration: float, dt: float) -> int:
    """Number of samples that span ``duration`` (at least one)."""
    return max(1, math.ceil(duration / dt - 1e-9))


@dataclass(frozen=True)
class DetectorSettings:
    """Settings of :class:`ContactDetector`.

    Attributes:
        thresholds: onset threshold θ_i per joint, shape (nv,) [N m or N], each > 0.
        release_ratio: r in (0, 1]; contact is released below r·θ_i in every joint.
        min_duration: time a threshold must be exceeded before a contact is confirmed [s].
        hold_time: time every joint must stay below its release level before the contact
            ends [s].
    """

    thresholds: FloatArray
    release_ratio: float = 0.5
    min_duration: float = 0.01
    hold_time: float = 0.02

    def __post_init__(self) -> None:
        """Validate and store read-only values."""
        thr = np.array(self.thresholds, dtype=np.float64)
        if thr.ndim != 1 or thr.shape[0] < 1:
            raise ShapeError(
                "thresholds", "(nv,)", thr.shape, hint="Give one threshold per joint [N m]."
            )
        bad = ~(np.isfinite(thr) & (thr > 0.0))
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise InvalidParameterError(
                f"thresholds must be finite and > 0 in every joint, but entry {i} is "
                f"{float(thr[i])!r}; raise it (e.g. k times the noise RMS of that joint).",
                name="thresholds",
                value=self.thresholds,
            )
        thr.setflags(write=False)
        object.__setattr__(self, "thresholds", thr)
        if isinstance(self.release_ratio, (bool, np.bool_, str, bytes)):
            raise InvalidParameterError(
                f"release_ratio must be a real number, but got {self.release_ratio!r}.",
                name="release_ratio",
                value=self.release_ratio,
            )
        ratio = float(self.release_ratio)
        if not (0.0 < ratio <= 1.0):
            raise InvalidParameterError(
                f"release_ratio must be in (0, 1], but got {self.release_ratio!r}; "
                "0.5 releases a contact below half the onset threshold.",
                name="release_ratio",
                value=self.release_ratio,
            )
        object.__setattr__(self, "release_ratio", ratio)
        for name in ("min_duration", "hold_time"):
            value = nonnegative_scalar(name, getattr(self, name), unit="[s]")
            object.__setattr__(self, name, value)

    @property
    def nv(self) -> int:
        """Number of joints."""
        return int(self.thresholds.shape[0])


@dataclass(frozen=True)
class ContactReport:
    """Result of :meth:`ContactDetector.detect`.

    Attributes:
        t: sample times, shape (N,) [s].
        active: causal contact flag per sample, shape (N,).
        intervals: ``(start, end)`` [s] of each run of ``active``: start is the first
            sample flagged, end the first sample no longer flagged (``t[-1]`` if the
            contact lasts to the end of the record, see ``open_end``).
        onsets: per interval, the time the confirming threshold crossing began [s]
            (``start`` minus the minimum duration qualification).
        joints: per interval, the indices of the joints that exceeded their threshold.
        open_end: True if the last interval is still active at the end of the record.
    """

    t: FloatArray
    active: NDArray[np.bool_]
    intervals: tuple[Interval, ...]
    onsets: tuple[float, ...]
    joints: tuple[tuple[int, ...], ...]
    open_end: bool


class DetectionMetrics(NamedTuple):
    """Detection quality against known contact intervals.

    Attributes:
        delays: per true interval, detected start minus true start [s]; NaN if missed.
        false_positives: detected intervals that overlap no true interval.
        missed: true intervals that no detected interval overlaps.
    """

    delays: FloatArray
    false_positives: int
    missed: int


class ContactDetector:
    """Per-joint threshold contact detector with hysteresis and a minimum duration.

    See the module docstring for the rule.

    Args:
        settings: thresholds and timing.
        dt: sample period [s] of the torque estimates.
    """

    def __init__(self, settings: DetectorSettings, dt: float) -> None:
        """Store the settings and reset the streaming state."""
        if not isinstance(settings, DetectorSettings):
            raise InvalidParameterError(
                f"settings must be an ismo.DetectorSettings, but got {type(settings).__name__}.",
                name="settings",
                value=settings,
            )
        self.settings = settings
        self.dt = positive_scalar("dt", dt)
        self.nv = settings.nv
        self._n_on = _count(settings.min_duration, self.dt)
        self._n_off = _count(settings.hold_time, self.dt)
        self._on = settings.thresholds
        self._off = settings.release_ratio * settings.thresholds
        self.reset()

    @classmethod
    def from_contact_free_run(
        cls,
        result_or_tau_ext: Any,
        dt: float,
        *,
        k: float = 5.0,
        skip: float = 0.0,
        floor: float = 0.0,
        release_ratio: float = 0.5,
        min_duration: float = 0.01,
        hold_time: float = 0.02,
    ) -> ContactDetector:
        """Build a detector whose thresholds are k times the noise RMS of a contact-free run.

        Args:
            result_or_tau_ext: an :class:`~ismo.ObserverResult` (its ``tau_ext`` is used)
                or estimated external torques, shape (N, nv) [N m], without contact.
            dt: sample period [s].
            k: threshold in multiples of the RMS (> 0).
            skip: initial time to ignore (the observer's convergence transient) [s].
            floor: smallest threshold [N m]; use it when a joint's RMS can be zero.
            release_ratio: see :class:`DetectorSettings`.
            min_duration: see :class:`DetectorSettings` [s].
            hold_time: see :class:`DetectorSettings` [s].

        Returns:
            The detector, with θ_i = max(k·RMS_i, floor).

        Raises:
            InvalidParameterError: a threshold comes out as 0 (raise ``floor``), or
                ``skip`` leaves no samples.
        """
        dt = positive_scalar("dt", dt)
        k = positive_scalar("k", k)
        tau = getattr(result_or_tau_ext, "tau_ext", result_or_tau_ext)
        arr = np.asarray(tau, dtype=np.float64)
        if arr.ndim != 2:
            raise ShapeError(
                "result_or_tau_ext", "(N, nv)", arr.shape, hint="Pass an ObserverResult or (N, nv)."
            )
        arr = as_samples("result_or_tau_ext", arr, arr.shape[1])
        first = int(round(float(skip) / dt)) if skip > 0 else 0
        if first >= arr.shape[0]:
            raise InvalidParameterError(
                f"skip={skip!r} s drops all {arr.shape[0]} samples of the contact-free run; "
                "use a shorter skip or a longer run.",
                name="skip",
                value=skip,
            )
        rms = np.sqrt(np.mean(arr[first:] ** 2, axis=0))
        thr = np.maximum(k * rms, float(floor))
        if not (thr > 0.0).all():
            i = int(np.flatnonzero(~(thr > 0.0))[0])
            raise InvalidParameterError(
                f"Joint {i} has zero RMS in the contact-free run, so its threshold would be 0; "
                "pass floor=... [N m] (a positive smallest threshold).",
                name="floor",
                value=floor,
            )
        settings = DetectorSettings(
            thresholds=thr,
            release_ratio=release_ratio,
            min_duration=min_duration,
            hold_time=hold_time,
        )
        return cls(settings, dt)

    # -- streaming -----------------------------------------------------------------------
    def reset(self) -> None:
        """Forget all past samples (no contact)."""
        self._active = False
        self._run_on = 0
        self._run_off = 0

    @property
    def active(self) -> bool:
        """The contact flag after the last :meth:`update`."""
        return self._active

    def _advance(self, above: bool, below: bool) -> bool:
        # One step of the state machine on the sample's two comparisons.
        if self._active:
            self._run_off = self._run_off + 1 if below else 0
            if self._run_off >= self._n_off:
                self._active = False
                self._run_off = 0
                self._run_on = 0
        else:
            self._run_on = self._run_on + 1 if above else 0
            if self._run_on >= self._n_on:
                self._active = True
                self._run_on = 0
                self._run_off = 0
        return self._active

    def update(self, tau_ext: Any, *, valid: bool = True) -> bool:
        """Process one sample of estimated external torque and return the contact flag.

        Args:
            tau_ext: d̂_ext at this sample, shape (nv,) [N m].
            valid: the observer's validity flag of the sample (``ObserverStep.valid``).
                An invalid sample (a fault, or the start-up transient flagged
                ``RECOVERING``) changes nothing but the runs: it neither confirms nor
                releases a contact, and a run towards either starts again after it.

        Returns:
            True while in contact.
        """
        a = np.abs(as_vector("tau_ext", tau_ext, self.nv))
        if not valid:
            return self._hold()
        return self._advance(bool((a > self._on).any()), bool((a < self._off).all()))

    def _check_times(self, times: FloatArray) -> None:
        """Refuse times that do not increase, or whose median interval is not near dt.

        Onset and release count samples (``min_duration``/dt, ``hold_time``/dt), so the
        times must come at about dt: within a factor 4, as the observers accept.
        """
        check_increasing(times, "sort the estimates.", who="ContactDetector.detect: ")
        check_median_interval(
            times, self.dt, "the detector (min_duration and hold_time count samples of dt)"
        )

    def _hold(self) -> bool:
        # An invalid sample: keep the flag, restart both runs.
        self._run_on = 0
        self._run_off = 0
        return self._active

    # -- batch ---------------------------------------------------------------------------
    def detect(self, t: Any, tau_ext: Any, *, valid: Any = None) -> ContactReport:
        """Run the detector over a record, from a reset state.

        Args:
            t: sample times, shape (N,) [s], spaced by ``dt``.
            tau_ext: estimated external torques, shape (N, nv) [N m].
            valid: per-sample validity, shape (N,) (``ObserverResult.valid``); invalid
                samples are treated as in :meth:`update`. ``None``: all valid.

        Returns:
            The per-sample flags and the contact intervals. The streaming state is left as
            after the last sample.
        """
        tau = as_samples("tau_ext", tau_ext, self.nv)
        n = tau.shape[0]
        times = as_samples("t", np.asarray(t, dtype=np.float64).reshape(-1, 1), 1)[:, 0]
        if times.shape[0] != n:
            raise ShapeError("t", (n,), times.shape, hint="t needs one time per tau_ext row.")
        self._check_times(times)
        ok = np.ones(n, dtype=bool)
        if valid is not None:
            ok = np.asarray(valid)
            if ok.dtype != np.bool_:
                raise InvalidParameterError(
                    f"valid must be booleans, one per sample (ObserverResult.valid), but got "
                    f"dtype {ok.dtype}; for fault bits pass faults == 0.",
                    name="valid",
                    value=ok.dtype,
                )
            if ok.shape != (n,):
                raise ShapeError("valid", (n,), ok.shape, hint="valid is one bool per tau_ext row.")
        a = np.abs(tau)
        exceed = a > self._on
        above: NDArray[np.bool_] = np.asarray(exceed.any(axis=1))
        below: NDArray[np.bool_] = np.asarray((a < self._off).all(axis=1))
        self.reset()
        active = np.empty(n, dtype=bool)
        step = self._advance
        hold = self._hold
        for i in range(n):
            active[i] = step(bool(above[i]), bool(below[i])) if ok[i] else hold()
        edges = np.diff(active.astype(np.int8), prepend=np.int8(0), append=np.int8(0))
        starts = np.flatnonzero(edges == 1)
        ends = np.flatnonzero(edges == -1)
        intervals: list[Interval] = []
        onsets: list[float] = []
        joints: list[tuple[int, ...]] = []
        for s, e in zip(starts, ends, strict=True):
            onset = max(0, int(s) - self._n_on + 1)
            intervals.append((float(times[s]), float(times[e]) if e < n else float(times[-1])))
            onsets.append(float(times[onset]))
            joints.append(tuple(int(j) for j in np.flatnonzero(exceed[onset:e].any(axis=0))))
        return ContactReport(
            t=times,
            active=active,
            intervals=tuple(intervals),
            onsets=tuple(onsets),
            joints=tuple(joints),
            open_end=bool(n and active[-1]),
        )


def detection_metrics(
    intervals_true: Sequence[Interval],
    intervals_detected: Sequence[Interval],
    *,
    tolerance: float = 0.0,
) -> DetectionMetrics:
    """Compare detected contact intervals with the true ones.

    A detected interval matches a true interval ``(a, b)`` if it overlaps
    ``(a, b + tolerance)``; the delay of a true interval is the start of its first
    matching detection minus ``a``.

    Args:
        intervals_true: known contact intervals ``(start, end)`` [s].
        intervals_detected: detected intervals, e.g. ``ContactReport.intervals`` [s].
        tolerance: extension of each true interval's end [s], for a detection that
            starts just after a short contact ended.

    Returns:
        ``(delays, false_positives, missed)`` as a :class:`DetectionMetrics`.
    """
    tol = nonnegative_scalar("tolerance", tolerance, unit="[s]")
    true = [(float(a), float(b)) for a, b in intervals_true]
    det = [(float(a), float(b)) for a, b in intervals_detected]
    for name, ivs in (("intervals_true", true), ("intervals_detected", det)):
        for i, (a, b) in enumerate(ivs):
            if not b >= a:
                raise InvalidParameterError(
                    f"{name}[{i}] = ({a}, {b}) ends before it starts; give (start, end) [s].",
                    name=name,
                    value=(a, b),
                )
    delays = np.full(len(true), np.nan)
    matched = np.zeros(len(det), dtype=bool)
    for i, (a, b) in enumerate(true):
        hits = [j for j, (c, d) in enumerate(det) if c < b + tol and d > a]
        matched[hits] = True
        if hits:
            delays[i] = min(det[j][0] for j in hits) - a
    missed = int(np.count_nonzero(np.isnan(delays)))
    return DetectionMetrics(delays, int(np.count_nonzero(~matched)), missed)
