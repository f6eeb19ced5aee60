"""Tests of ismo.metrics on signals whose metrics have closed-form values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ismo.errors import InvalidParameterError, IsmoError, ShapeError
from ismo.metrics import (
    delay,
    noise_rms,
    peak,
    peak_error,
    recovery_times,
    rms_error,
    settling_time,
)

DT = 1e-3


def times(n: int, dt: float = DT) -> np.ndarray:
    return dt * np.arange(n)


def first_sample_at_or_after(t_star: float, dt: float = DT) -> float:
    """Time of the first sample k·dt ≥ t_star (t_star kept away from a sample time)."""
    k = t_star / dt
    assert abs(k - round(k)) > 1e-6, "pick parameters whose crossing is not on a sample"
    return math.ceil(k) * dt


# ---------------------------------------------------------------------------------------
# peak


def test_peak_is_per_joint_max_abs(rng: np.random.Generator) -> None:
    truth = rng.normal(size=(200, 3))
    truth[17, 1] = -9.0  # a negative extreme counts by its magnitude
    p = peak(truth)
    assert p.shape == (3,)
    assert p[1] == 9.0
    for j in range(3):
        assert p[j] == max(abs(float(x)) for x in truth[:, j])


# ---------------------------------------------------------------------------------------
# rms_error


def test_rms_of_constant_offset_is_its_magnitude() -> None:
    t = times(500)
    truth = np.column_stack([np.cos(2 * np.pi * 4 * t), 3.0 * np.ones_like(t)])
    est = truth + np.array([0.2, -0.6])
    np.testing.assert_allclose(rms_error(t, est, truth, relative=False), [0.2, 0.6], rtol=1e-12)
    # Relative: divided by each joint's peak |truth| (1 and 3).
    np.testing.assert_allclose(rms_error(t, est, truth), [0.2, 0.2], rtol=1e-12)


def test_rms_of_sine_error_over_whole_periods_is_amplitude_over_sqrt2() -> None:
    # 10 Hz at 1 kHz: 100 samples per period; 700 samples are 7 whole periods, over which
    # the sampled mean of sin² is exactly 1/2.
    t = times(700)
    amp = np.array([0.3, 1.7])
    truth = np.column_stack([2.0 + 0 * t, -5.0 + 0 * t])
    est = truth + amp * np.sin(2 * np.pi * 10 * t + 0.4)[:, None]
    np.testing.assert_allclose(
        rms_error(t, est, truth, relative=False), amp / np.sqrt(2), rtol=1e-12
    )
    np.testing.assert_allclose(
        rms_error(t, est, truth), amp / np.sqrt(2) / np.array([2.0, 5.0]), rtol=1e-12
    )


def test_rms_window_start_stop_are_inclusive() -> None:
    t = times(1000)
    truth = np.ones((1000, 1))
    err = np.where(t < 0.4 - DT / 2, 0.5, 0.1)[:, None]
    est = truth + err
    # Only the later level.
    np.testing.assert_allclose(rms_error(t, est, truth, start=0.5, relative=False), [0.1])
    # [0.3, 0.5] (both ends inclusive): samples 300..500, 100 at 0.5 and 101 at 0.1.
    expected = math.sqrt((100 * 0.5**2 + 101 * 0.1**2) / 201)
    got = rms_error(t, est, truth, start=0.3 - DT / 2, stop=0.5 + DT / 2, relative=False)
    np.testing.assert_allclose(got, [expected], rtol=1e-12)


def test_relative_rms_uses_peak_over_whole_run() -> None:
    t = times(1000)
    truth = np.where(t < 0.1, 4.0, 1.0)[:, None]  # peak 4 lies outside the window
    est = truth + 0.2
    got = rms_error(t, est, truth, start=0.5)
    np.testing.assert_allclose(got, [0.2 / 4.0], rtol=1e-12)


def test_relative_rms_is_nan_for_identically_zero_truth() -> None:
    t = times(100)
    truth = np.column_stack([np.ones(100), np.zeros(100)])
    est = truth + 0.1
    rel = rms_error(t, est, truth)
    assert rel[0] == pytest.approx(0.1)
    assert math.isnan(rel[1])
    np.testing.assert_allclose(rms_error(t, est, truth, relative=False), [0.1, 0.1])


@pytest.mark.parametrize(
    ("est_shape", "truth_shape"),
    [((100, 2), (100, 3)), ((99, 2), (100, 2)), ((100,), (100,)), ((100, 2, 1), (100, 2, 1))],
)
def test_metrics_refuse_mismatched_or_non_2d_arrays(
    est_shape: tuple[int, ...], truth_shape: tuple[int, ...]
) -> None:
    t = times(100)
    est, truth = np.ones(est_shape), np.ones(truth_shape)
    calls = [
        lambda: rms_error(t, est, truth),
        lambda: peak_error(t, est, truth),
        lambda: settling_time(t, est, truth),
        lambda: recovery_times(t, est, truth, [0.01]),
        lambda: delay(t, est, truth),
    ]
    for call in calls:
        with pytest.raises(ShapeError, match="'estimate'"):
            call()


@pytest.mark.parametrize(
    "name", ["settling_time", "rms_error", "peak_error", "recovery_times", "delay"]
)
def test_metrics_refuse_times_of_wrong_length(name: str) -> None:
    n = 100
    t = times(n + 1)
    truth = np.ones((n, 1))
    est = truth.copy()
    est[-1] = 5.0  # still outside the band at the last sample: settling_time should be inf
    calls = {
        "settling_time": lambda: settling_time(t, est, truth),
        "rms_error": lambda: rms_error(t, est, truth),
        "peak_error": lambda: peak_error(t, est, truth),
        "recovery_times": lambda: recovery_times(t, est, truth, [0.05]),
        "delay": lambda: delay(t, est, truth, max_lag=0.01),
    }
    with pytest.raises(ShapeError):
        calls[name]()


# ---------------------------------------------------------------------------------------
# peak_error


def test_peak_error_absolute_relative_and_window() -> None:
    t = times(1000)
    truth = np.column_stack([np.where(t < 0.1, 5.0, 1.0), -2.0 * np.ones_like(t)])
    err = np.zeros_like(truth)
    err[50] = [3.0, -1.0]  # early spike, before the window
    err[700] = [-0.4, 0.25]  # inside the window
    est = truth + err
    np.testing.assert_allclose(peak_error(t, est, truth), [3.0, 1.0])
    np.testing.assert_allclose(peak_error(t, est, truth, start=0.2), [0.4, 0.25])
    # Relative to the peak |truth| over the whole run (5 and 2), not over the window.
    np.testing.assert_allclose(
        peak_error(t, est, truth, start=0.2, relative=True), [0.4 / 5.0, 0.25 / 2.0]
    )
    # stop excludes the later spike.
    np.testing.assert_allclose(peak_error(t, est, truth, start=0.2, stop=0.6), [0.0, 0.0])


def test_peak_error_refuses_empty_window() -> None:
    t = times(100)
    with pytest.raises(InvalidParameterError, match="no sample"):
        peak_error(t, np.ones((100, 1)), np.ones((100, 1)), start=1.0, stop=2.0)


# ---------------------------------------------------------------------------------------
# settling_time


def test_settling_time_of_exponential_errors_is_the_later_joint_crossing() -> None:
    t = times(1000)
    truth = np.column_stack([2.0 * np.cos(2 * np.pi * 3 * t), np.ones_like(t)])  # peaks 2, 1
    e0, tau0, e1, tau1 = 1.3, 0.031, 0.8, 0.047
    est = truth + np.column_stack([e0 * np.exp(-t / tau0), -e1 * np.exp(-t / tau1)])
    for fraction in (0.05, 0.02):
        # |e_j(t)| = E_j e^{-t/τ_j} ≤ fraction·peak_j from t_j = τ_j ln(E_j/(fraction·peak_j)).
        cross0 = tau0 * math.log(e0 / (fraction * 2.0))
        cross1 = tau1 * math.log(e1 / (fraction * 1.0))
        expected = first_sample_at_or_after(max(cross0, cross1))
        got = settling_time(t, est, truth, fraction=fraction)
        assert got == pytest.approx(expected, abs=1e-12)


def test_settling_time_is_after_the_last_violation() -> None:
    t = times(500)
    truth = np.ones((500, 2))
    est = truth.copy()
    est[:20, 0] += 1.0
    est[300, 1] += 0.06  # a single late excursion beyond the 5 % band of joint 1
    assert settling_time(t, est, truth) == t[301]
    est[300, 1] = truth[300, 1] + 0.04  # inside the band: only joint 0's transient is left
    assert settling_time(t, est, truth) == t[20]


def test_settling_time_stop_examines_only_the_earlier_samples() -> None:
    t = np.arange(1000) * 1e-3
    truth = np.zeros((1000, 1))
    truth[500:] = 10.0  # a jump at 0.5 s; the band is 5 % of the whole run's peak
    est = truth.copy()
    est[:60] = 3.0  # an initial transient, settled at 0.06 s
    est[500:510] = 0.0  # the jump: the estimate is late by 10 samples
    assert settling_time(t, est, truth) == t[510]
    assert settling_time(t, est, truth, stop=0.5) == t[60]
    with pytest.raises(InvalidParameterError, match="no sample before stop"):
        settling_time(t, est, truth, stop=0.0)


def test_settling_time_already_settled_and_never_settled() -> None:
    t = 0.25 + times(200)  # a run not starting at 0
    truth = np.ones((200, 1))
    assert settling_time(t, truth + 0.01, truth) == t[0]
    est = truth.copy()
    est[-1] += 1.0
    assert settling_time(t, est, truth) == math.inf


# ---------------------------------------------------------------------------------------
# recovery_times


def test_recovery_times_after_each_jump_are_analytic() -> None:
    t = times(1200)
    truth = np.where(t < 0.5, 1.0, -1.0)[:, None]  # peak 1
    jumps = [0.2005, 0.6005]  # between samples: the first examined sample is the next one
    e0, tau = 0.9, 0.013
    err = np.zeros_like(t)
    err[t < jumps[0]] = 7.0  # before the first jump: not examined
    for a, b, e in [(jumps[0], jumps[1], e0), (jumps[1], np.inf, 2 * e0)]:
        m = (t > a) & (t < b)
        err[m] = e * np.exp(-(t[m] - a) / tau)
    est = truth + err[:, None]
    got = recovery_times(t, est, truth, jumps, horizon=0.3)  # (a, a + 0.3] holds one jump
    band = 0.05 * 1.0
    expected = [
        first_sample_at_or_after(jumps[0] + tau * math.log(e0 / band)) - jumps[0],
        first_sample_at_or_after(jumps[1] + tau * math.log(2 * e0 / band)) - jumps[1],
    ]
    assert got.shape == (2,)
    np.testing.assert_allclose(got, expected, atol=1e-12)
    # A horizon shorter than the second recovery: that one never settles inside it.
    short = recovery_times(t, est, truth, jumps, horizon=0.5 * (expected[0] + expected[1]))
    assert short[0] == pytest.approx(expected[0], abs=1e-12)
    assert short[1] == math.inf


def test_recovery_time_is_first_examined_sample_when_error_is_in_band() -> None:
    t = times(300)
    truth = np.ones((300, 1))
    est = truth + 0.01
    # Jumps between samples: the first sample after each is 0.7 ms and 0.3 ms later.
    got = recovery_times(t, est, truth, [0.1003, 0.2007])
    np.testing.assert_allclose(got, [0.0007, 0.0003], atol=1e-12)


# ---------------------------------------------------------------------------------------
# noise_rms


def test_noise_rms_of_sine_with_and_without_mean_removal() -> None:
    t = times(2000)
    amp, bias = np.array([0.2, 0.05]), np.array([1.0, -0.3])
    est = bias + amp * np.sin(2 * np.pi * 20 * t)[:, None]  # 50 samples per period
    # Two windows of 300 and 200 samples (whole periods), ends between samples.
    windows = [(0.1 - DT / 2, 0.4 - DT / 2), (1.0 - DT / 2, 1.2 - DT / 2)]
    np.testing.assert_allclose(noise_rms(t, est, windows), amp / np.sqrt(2), rtol=1e-10)
    np.testing.assert_allclose(
        noise_rms(t, est, windows, remove_mean=False),
        np.sqrt(amp**2 / 2 + bias**2),
        rtol=1e-10,
    )


def test_noise_rms_removes_each_windows_own_mean(rng: np.random.Generator) -> None:
    t = times(1000)
    noise = rng.normal(0.0, 0.1, size=(1000, 2))
    est = noise + np.where(t < 0.5, 3.0, -2.0)[:, None]  # a different bias per window
    windows = [(0.0, 0.3), (0.6, 0.9)]
    parts = []
    for a, b in windows:
        seg = noise[(t >= a) & (t <= b)]
        parts.append(seg - seg.mean(axis=0))
    expected = np.sqrt(np.mean(np.concatenate(parts) ** 2, axis=0))
    np.testing.assert_allclose(noise_rms(t, est, windows), expected, rtol=1e-12)
    # A window entirely outside the run contributes nothing.
    np.testing.assert_allclose(noise_rms(t, est, [*windows, (5.0, 6.0)]), expected, rtol=1e-12)


def test_noise_rms_refusals() -> None:
    t = times(100)
    with pytest.raises(InvalidParameterError, match="no sample"):
        noise_rms(t, np.zeros((100, 1)), [(1.0, 2.0)])
    with pytest.raises(ShapeError, match="'estimate'"):
        noise_rms(t, np.zeros((99, 1)), [(0.0, 0.05)])
    with pytest.raises(ShapeError, match="'estimate'"):
        noise_rms(t, np.zeros(100), [(0.0, 0.05)])


# ---------------------------------------------------------------------------------------
# delay


def lowpass_pulse(t: np.ndarray, on: float, off: float, tc: float) -> tuple[np.ndarray, ...]:
    """A unit pulse on [on, off) and its response through 1/(tc·s + 1), both sampled."""
    x = ((t >= on) & (t < off)).astype(float)
    y_high = -np.expm1(-(off - on) / tc)
    y = np.where(
        t < on,
        0.0,
        np.where(t < off, -np.expm1(-(t - on) / tc), y_high * np.exp(-(t - off) / tc)),
    )
    return x, y


@pytest.mark.parametrize("tc", [2e-3, 1e-2])
def test_delay_of_lowpassed_long_pulse_is_tc_ln2(tc: float) -> None:
    # Continuous analysis: with x the pulse on [0, P], P ≫ T, and the window wide enough that
    # Σ y² does not depend on the lag, c(L) ∝ ∫_L^{P+L} y; its derivative 2e^{−L/T} − 1
    # vanishes at L = T ln 2, where the step response crosses 1/2. Edges between samples make
    # the sums midpoint rules, so the discrete maximiser is within a small fraction of dt.
    dt = 1e-4
    t = dt * np.arange(5000)
    x, y = lowpass_pulse(t, 0.05 + dt / 2, 0.25 + dt / 2, tc)
    truth = np.column_stack([x, -3.0 * x])
    est = np.column_stack([y, -3.0 * y])
    got = delay(t, est, truth, max_lag=0.03)
    assert got == pytest.approx(tc * math.log(2.0), abs=0.05 * dt)


@pytest.mark.parametrize("shift", [0, 1, 7, 40])
def test_delay_of_pure_shift_is_shift_times_dt(shift: int) -> None:
    t = times(600)
    x, _ = lowpass_pulse(t, 0.1 + DT / 2, 0.3 + DT / 2, 1.0)
    truth = np.column_stack([x, 0.5 * x])
    est = np.zeros_like(truth)
    est[shift:] = truth[: len(t) - shift]
    assert delay(t, est, truth, max_lag=0.05) == pytest.approx(shift * DT, abs=1e-12)


def test_delay_parabola_refines_below_one_sample() -> None:
    # A Gaussian bump (σ = 20 samples) delayed by 2.3 samples: the correlation in the lag is
    # a Gaussian of width σ√2 ≫ dt, so the parabola through three lags finds 2.3 dt closely,
    # while the best integer lag alone would give 2 dt.
    t = times(800)
    sigma, t0, true_delay = 20 * DT, 0.3, 2.3 * DT
    truth = np.exp(-0.5 * ((t - t0) / sigma) ** 2)[:, None]
    est = np.exp(-0.5 * ((t - t0 - true_delay) / sigma) ** 2)[:, None]
    assert delay(t, est, truth, max_lag=0.02) == pytest.approx(true_delay, abs=0.02 * DT)


def test_delay_is_non_negative_and_capped_at_max_lag() -> None:
    t = times(600)
    x, _ = lowpass_pulse(t, 0.1 + DT / 2, 0.3 + DT / 2, 1.0)
    truth = x[:, None]
    lead = np.zeros_like(truth)
    lead[: len(t) - 5] = truth[5:]  # the estimate leads by 5 samples: L ≥ 0 gives 0
    assert delay(t, lead, truth, max_lag=0.02) == 0.0
    late = np.zeros_like(truth)
    late[50:] = truth[:-50]  # lags by 50 samples, beyond max_lag = 20 samples
    assert delay(t, late, truth, max_lag=20 * DT) == pytest.approx(20 * DT, abs=1e-12)


def test_delay_window_selects_the_disturbance() -> None:
    t = times(1000)
    x1, _ = lowpass_pulse(t, 0.1 + DT / 2, 0.2 + DT / 2, 1.0)
    x2, _ = lowpass_pulse(t, 0.6 + DT / 2, 0.7 + DT / 2, 1.0)
    truth = (x1 + x2)[:, None]
    est = np.zeros_like(truth)
    est[3:500] = x1[:497, None]  # the first pulse lags by 3 samples
    est[508:] = x2[500:-8, None]  # the second by 8
    assert delay(t, est, truth, stop=0.45, max_lag=0.02) == pytest.approx(3 * DT, abs=1e-12)
    assert delay(t, est, truth, start=0.5, max_lag=0.02) == pytest.approx(8 * DT, abs=1e-12)


def test_delay_refusals() -> None:
    t = times(100)
    truth = np.ones((100, 1))
    truth[:50] = 0.0
    with pytest.raises(InvalidParameterError, match="fewer than 3 samples"):
        delay(t, truth, truth, start=0.0105, stop=0.0125)  # samples 11 and 12 only
    with pytest.raises(InvalidParameterError, match="truth is zero"):
        delay(t, truth, truth, stop=0.04)


def test_delay_refuses_single_sample_log() -> None:
    with pytest.raises(IsmoError, match="fewer than 3 samples"):
        delay(np.array([0.0]), np.ones((1, 1)), np.ones((1, 1)))


def test_recovery_after_a_jump_at_the_end_is_not_shown() -> None:
    # No sample after the jump: no evidence of recovery, so inf (it was 0.0).
    t = times(100)
    truth = np.ones((100, 1))
    assert recovery_times(t, truth, truth, [float(t[-1])])[0] == np.inf


def test_empty_rms_window_and_zero_estimate_are_refused() -> None:
    t = times(100)
    truth = np.zeros((100, 1))
    truth[40:60] = 1.0
    with pytest.raises(IsmoError, match="no sample"):
        rms_error(t, truth, truth, start=5.0, stop=6.0)
    with pytest.raises(IsmoError, match="estimate is zero"):
        delay(t, np.zeros_like(truth), truth, max_lag=0.01)


def test_relative_peak_error_is_nan_for_identically_zero_truth() -> None:
    t = times(50)
    truth = np.zeros((50, 2))
    truth[:, 1] = 2.0
    est = truth + 0.5
    e = peak_error(t, est, truth, relative=True)
    assert np.isnan(e[0]) and e[1] == pytest.approx(0.25)
