"""Tests of the contact detector: hysteresis, minimum duration, thresholds, streaming."""

from __future__ import annotations

import numpy as np
import pytest

from ismo.detection import ContactDetector, DetectorSettings, detection_metrics
from ismo.errors import InvalidParameterError, ShapeError

DT = 1e-3


def _detector(**kw: float) -> ContactDetector:
    settings = DetectorSettings(thresholds=np.array([1.0, 2.0]), **kw)
    return ContactDetector(settings, DT)


def _signal(n: int) -> tuple[np.ndarray, np.ndarray]:
    return np.arange(n) * DT, np.zeros((n, 2))


def test_short_pulse_not_reported() -> None:
    det = _detector(min_duration=0.01, hold_time=0.0)
    t, tau = _signal(500)
    tau[100:109, 0] = 5.0  # 9 ms, shorter than 10 ms
    tau[300:310, 1] = -5.0  # exactly 10 ms: reported
    report = det.detect(t, tau)
    assert len(report.intervals) == 1
    start, end = report.intervals[0]
    # Confirmed on the 10th sample above threshold, released on the first sample below.
    assert start == pytest.approx(t[309])
    assert end == pytest.approx(t[310])
    assert report.onsets[0] == pytest.approx(t[300])
    assert report.joints == ((1,),)
    assert report.active.sum() == 1


def test_chatter_does_not_split_an_interval() -> None:
    det = _detector(min_duration=0.005, release_ratio=0.5, hold_time=0.02)
    t, tau = _signal(1000)
    rng = np.random.default_rng(0)
    # Contact 200..600: chatters between 0.6 and 1.4 times the threshold of joint 0 (always
    # above the release level 0.5), plus dips below release shorter than hold_time.
    tau[200:600, 0] = 1.0 + 0.4 * np.sign(np.sin(np.arange(400) * 0.7)) * rng.uniform(0.5, 1, 400)
    tau[400:410, 0] = 0.1  # a 10 ms dip below the release level, shorter than 20 ms
    report = det.detect(t, tau)
    assert len(report.intervals) == 1, report.intervals
    start, end = report.intervals[0]
    assert t[200] <= start < t[230]
    # Released 20 ms after the signal dropped to zero at sample 600.
    assert end == pytest.approx(t[600 + 19])
    # Without hysteresis (release at the threshold) and no hold time, the chatter splits it.
    plain = _detector(min_duration=0.005, release_ratio=1.0, hold_time=0.0)
    assert len(plain.detect(t, tau).intervals) > 1


def test_long_dip_releases() -> None:
    det = _detector(min_duration=0.0, hold_time=0.02)
    t, tau = _signal(600)
    tau[100:200, 0] = 3.0
    tau[230:300, 0] = 3.0  # a 30 ms gap > hold_time: two contacts
    report = det.detect(t, tau)
    assert len(report.intervals) == 2


def test_streaming_equals_batch() -> None:
    rng = np.random.default_rng(0)
    t, _ = _signal(3000)
    tau = rng.normal(0.0, 0.4, (3000, 2))
    tau[500:900, 0] += 3.0
    tau[1500:1700, 1] -= 4.0
    tau[2500:2504, 0] += 10.0  # spike
    det = _detector(min_duration=0.01, hold_time=0.015)
    batch = det.detect(t, tau)
    det.reset()
    stream = np.array([det.update(row) for row in tau])
    np.testing.assert_array_equal(stream, batch.active)
    assert len(batch.intervals) == 2
    assert batch.active.any() and not batch.active.all()


def test_thresholds_from_contact_free_run() -> None:
    rng = np.random.default_rng(0)
    sigma = np.array([0.2, 1.0, 0.05])
    free = rng.normal(0.0, 1.0, (20000, 3)) * sigma + np.array([0.0, 0.5, 0.0])
    free[:100] = 50.0  # observer transient, skipped
    det = ContactDetector.from_contact_free_run(free, DT, k=5.0, skip=0.1)
    rms = np.sqrt(np.mean(free[100:] ** 2, axis=0))
    np.testing.assert_allclose(det.settings.thresholds, 5.0 * rms)
    # The bias of joint 1 counts as noise: RMS about zero, not the standard deviation.
    assert det.settings.thresholds[1] > 5.0 * free[100:, 1].std()
    # No false contact on a fresh contact-free run of the same noise.
    free2 = rng.normal(0.0, 1.0, (20000, 3)) * sigma + np.array([0.0, 0.5, 0.0])
    report = det.detect(np.arange(20000) * DT, free2)
    assert report.intervals == ()

    # An ObserverResult-like object with tau_ext works as well.
    class _Res:
        tau_ext = free

    det2 = ContactDetector.from_contact_free_run(_Res(), DT, k=5.0, skip=0.1)
    np.testing.assert_array_equal(det2.settings.thresholds, det.settings.thresholds)


def test_zero_rms_needs_floor() -> None:
    free = np.zeros((100, 2))
    free[:, 0] = 1.0
    with pytest.raises(InvalidParameterError, match="floor"):
        ContactDetector.from_contact_free_run(free, DT)
    det = ContactDetector.from_contact_free_run(free, DT, floor=0.3)
    np.testing.assert_allclose(det.settings.thresholds, [5.0, 0.3])


def test_detection_metrics() -> None:
    true = [(1.0, 2.0), (4.0, 5.0), (7.0, 7.5)]
    detected = [(1.02, 2.1), (3.0, 3.1), (4.005, 5.2), (7.6, 7.7)]
    m = detection_metrics(true, detected)
    np.testing.assert_allclose(m.delays[:2], [0.02, 0.005])
    assert np.isnan(m.delays[2])
    assert m.false_positives == 2 and m.missed == 1
    delays, fp, missed = detection_metrics(true, detected, tolerance=0.2)
    assert fp == 1 and missed == 0
    assert delays[2] == pytest.approx(0.6)


def test_settings_validation() -> None:
    with pytest.raises(InvalidParameterError, match="thresholds"):
        DetectorSettings(thresholds=np.array([1.0, 0.0]))
    with pytest.raises(InvalidParameterError, match="release_ratio"):
        DetectorSettings(thresholds=np.ones(2), release_ratio=1.5)
    with pytest.raises(InvalidParameterError, match="min_duration"):
        DetectorSettings(thresholds=np.ones(2), min_duration=-1.0)
    for name in ("release_ratio", "min_duration", "hold_time"):  # booleans are not numbers
        with pytest.raises(InvalidParameterError, match=name) as info:
            DetectorSettings(thresholds=np.ones(2), **{name: True})
        assert (info.value.name, info.value.value) == (name, True)
    det = _detector()
    with pytest.raises(ShapeError, match="tau_ext"):
        det.update(np.zeros(3))
    with pytest.raises(ShapeError, match="'t'"):
        det.detect(np.arange(5) * DT, np.zeros((4, 2)))


def test_detect_checks_its_times() -> None:
    det = ContactDetector(DetectorSettings(thresholds=np.array([1.0])), 1e-3)
    tau = np.zeros((5, 1))
    with pytest.raises(InvalidParameterError, match="increase strictly"):
        det.detect(np.array([0.0, 1e-3, 1e-3, 3e-3, 4e-3]), tau)
    with pytest.raises(InvalidParameterError, match="median interval"):
        det.detect(np.arange(5) * 1.0, tau)  # times in ms read as s
    # Uneven intervals (a logger dropping ticks) are normal input.
    det.detect(np.array([0.0, 1e-3, 3e-3, 4e-3, 6e-3]), tau)
