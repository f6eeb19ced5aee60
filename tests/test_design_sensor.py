"""Tests of ismo.design.sensor: the position sensor read off a log."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ismo.design.sensor import estimate_sensor


def _motion(dt: float, seconds: float = 6.0) -> np.ndarray:
    t = np.arange(0.0, seconds, dt)
    return np.c_[0.2 * np.sin(2 * math.pi * 0.25 * t), 0.5 * np.sin(t) + 1.0, 0.0 * t + 0.3]


@pytest.mark.parametrize("dt", [1e-3, 1e-2])
def test_an_encoder_step_is_found_even_when_every_change_is_several_steps(dt: float) -> None:
    step = 2.0 * math.pi / 2**17
    q = np.round(_motion(dt) / step) * step
    est = estimate_sensor(q)
    assert est.quantization == pytest.approx(step, rel=1e-6)
    np.testing.assert_allclose(est.steps[:2], step, rtol=1e-6)
    assert math.isnan(est.steps[2])  # the joint that never moves has no estimate
    # At 100 Hz the arm moves by several steps per sample: no change is a single step.
    if dt == 1e-2:
        assert np.min(np.abs(np.diff(q[:, 0]))[np.diff(q[:, 0]) != 0]) > 1.5 * step


def test_a_log_with_four_decimals_has_a_resolution_of_1e_4() -> None:
    est = estimate_sensor(np.round(_motion(1e-2), 4))
    assert est.quantization == pytest.approx(1e-4, rel=1e-6)


def test_white_noise_on_a_float_signal_is_noise_not_a_grid() -> None:
    rng = np.random.default_rng(3)
    sigma = 2e-5
    q = _motion(1e-3) + sigma * rng.standard_normal((6000, 3))
    est = estimate_sensor(q)
    assert est.quantization == 0.0
    assert est.position_noise == pytest.approx(sigma, rel=0.1)
    np.testing.assert_allclose(est.noise, sigma, rtol=0.1)


def test_quantisation_alone_leaves_little_noise_beyond_it() -> None:
    step = 1e-4
    q = np.round(_motion(1e-3) / step) * step
    est = estimate_sensor(q)
    # The rounding error's own variance Δ²/12 is taken out of σ² (module docstring).
    assert est.position_noise < 0.5 * step / math.sqrt(12.0)
    assert "resolution 0.0001 rad" in est.describe()
