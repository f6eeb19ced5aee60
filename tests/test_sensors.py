"""Sensor models and the causal differentiator."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ismo import InvalidParameterError, ShapeError
from ismo.observers.differentiation import DifferentiatorSettings, differentiate
from ismo.sim.sensors import EncoderQuantization, GaussianNoise, SampleDelay, measure


@pytest.fixture
def q_log(rng: np.random.Generator) -> np.ndarray:
    return np.cumsum(rng.normal(0.0, 1e-3, (2000, 3)), axis=0)


def test_paper_encoder_resolution() -> None:
    enc = EncoderQuantization.paper()
    assert enc.counts_per_revolution == 8000 and enc.gear_ratio == 100
    assert enc.resolution == pytest.approx(2 * math.pi / 800_000)
    assert EncoderQuantization.paper(quadrature=False).resolution == pytest.approx(
        2 * math.pi / 200_000
    )


def test_quantisation_is_on_grid_and_within_half_a_count(q_log: np.ndarray) -> None:
    enc = EncoderQuantization(counts_per_revolution=2000, gear_ratio=10)
    qm = enc.apply(q_log)
    counts = qm / enc.resolution
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-9)
    err = qm - q_log
    assert np.abs(err).max() <= 0.5 * enc.resolution * (1 + 1e-12)
    # A zero-mean error, uniform on ±Δ/2: RMS Δ/√12.
    assert np.sqrt(np.mean(err**2)) == pytest.approx(enc.resolution / math.sqrt(12), rel=0.05)


def test_gaussian_noise_is_seeded_with_the_right_std(q_log: np.ndarray) -> None:
    noise = GaussianNoise(std=1e-4, seed=3)
    a, b = noise.apply(q_log), noise.apply(q_log)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, GaussianNoise(std=1e-4, seed=4).apply(q_log))
    # 6000 samples: the sample std is within ±3 % of σ with overwhelming probability.
    assert np.std(a - q_log) == pytest.approx(1e-4, rel=0.03)
    assert abs(np.mean(a - q_log)) < 1e-5


def test_one_sample_delay(q_log: np.ndarray) -> None:
    qm = SampleDelay(1).apply(q_log)
    np.testing.assert_array_equal(qm[1:], q_log[:-1])
    np.testing.assert_array_equal(qm[0], q_log[0])
    np.testing.assert_array_equal(SampleDelay(0).apply(q_log), q_log)


def test_measure_applies_in_order(q_log: np.ndarray) -> None:
    enc = EncoderQuantization.paper()
    out = measure(q_log, SampleDelay(1), enc)
    np.testing.assert_array_equal(out, enc.apply(SampleDelay(1).apply(q_log)))
    with pytest.raises(InvalidParameterError, match="apply"):
        measure(q_log, 3.0)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "build",
    [
        lambda: EncoderQuantization(counts_per_revolution=0),
        lambda: EncoderQuantization(gear_ratio=-100),
        lambda: GaussianNoise(std=-1.0),
        lambda: GaussianNoise(std=float("nan")),
        lambda: GaussianNoise(std=1e-3, seed=1.5),
        lambda: SampleDelay(-1),
        lambda: SampleDelay(1.0),
        lambda: DifferentiatorSettings(time_constant=-1e-3),
    ],
)
def test_bad_settings_are_clear(build) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(InvalidParameterError):
        build()


def test_sensor_needs_a_log() -> None:
    with pytest.raises(ShapeError, match="'q'"):
        EncoderQuantization().apply(np.zeros(3))


def test_backward_difference_of_a_sine_lags_half_a_sample() -> None:
    dt, w = 1e-3, 2.0
    t = dt * np.arange(3000)
    q = np.sin(w * t)[:, None]
    v = differentiate(q, dt, DifferentiatorSettings(0.0))
    # (q_k − q_{k−1})/dt = q̇(t_k − dt/2) + O(dt²).
    np.testing.assert_allclose(v[1:, 0], w * np.cos(w * (t[1:] - dt / 2)), atol=1e-6)


def test_lowpass_lag_on_a_ramp() -> None:
    dt, tc, c = 1e-3, 5e-3, 0.7
    t = dt * np.arange(500)
    v = differentiate((c * t)[:, None], dt, DifferentiatorSettings(tc))
    # From v̂(0) = 0 the filtered constant c rises as c(1 − e^{−t/τ}) exactly.
    np.testing.assert_allclose(v[:, 0], c * -np.expm1(-t / tc), atol=1e-12)


def test_differentiator_is_causal(q_log: np.ndarray) -> None:
    v = differentiate(q_log, 1e-3)
    q2 = q_log.copy()
    q2[1000:] += 1.0
    v2 = differentiate(q2, 1e-3)
    np.testing.assert_array_equal(v[:1000], v2[:1000])
    assert not np.array_equal(v[1000:], v2[1000:])
