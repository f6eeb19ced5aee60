"""Second-order low-pass filters: exact step responses, DC gain, offline filtering."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ismo import InvalidParameterError, ShapeError
from ismo.filters import FirstOrderLowPass, SecondOrderLowPass, filter_samples


def _step(filt: SecondOrderLowPass | FirstOrderLowPass, n: int) -> np.ndarray:
    return filter_samples(filt, np.ones((n, filt.state.shape[0])))[:, 0]


def test_critically_damped_step_response_is_exact() -> None:
    dt, tau = 1e-3, 4e-3
    y = _step(SecondOrderLowPass.critically_damped(tau, dt, 2), 60)
    # u_k is held over (t_{k-1}, t_k], so y_k is the continuous response at (k + 1)·dt.
    t = (np.arange(60) + 1) * dt
    w = 1.0 / tau
    assert np.abs(y - (1.0 - (1.0 + w * t) * np.exp(-w * t))).max() < 1e-12


def test_butterworth_step_response_is_exact() -> None:
    dt, fc = 1e-3, 40.0
    y = _step(SecondOrderLowPass.butterworth(fc, dt, 1), 80)
    t = (np.arange(80) + 1) * dt
    w, z = 2 * math.pi * fc, 1 / math.sqrt(2)
    wd = w * math.sqrt(1 - z * z)
    exact = 1 - np.exp(-z * w * t) * (np.cos(wd * t) + z / math.sqrt(1 - z * z) * np.sin(wd * t))
    assert np.abs(y - exact).max() < 1e-12
    assert y.max() > 1.04  # a Butterworth overshoots ~4.3 %


def test_second_order_attenuates_noise_more_than_first_order_at_equal_rise() -> None:
    rng = np.random.default_rng(0)
    dt = 1e-3
    noise = rng.normal(size=(20000, 1))
    first = FirstOrderLowPass(2e-3, dt, 1)
    second = SecondOrderLowPass.critically_damped(2e-3 / 1.678, dt, 1)  # same 50 % rise time
    rise1 = np.argmax(_step(FirstOrderLowPass(2e-3, dt, 1), 50) >= 0.5)
    rise2 = np.argmax(_step(SecondOrderLowPass.critically_damped(2e-3 / 1.678, dt, 1), 50) >= 0.5)
    assert abs(int(rise1) - int(rise2)) <= 1
    assert filter_samples(second, noise).std() < filter_samples(first, noise).std()


def test_reset_and_validation() -> None:
    f = SecondOrderLowPass(100.0, 1e-3, 3)
    f.reset(np.array([1.0, 2.0, 3.0]))
    out = f.update(np.array([1.0, 2.0, 3.0]))
    assert np.allclose(out, [1.0, 2.0, 3.0])  # at rest on its input: stays there
    with pytest.raises(InvalidParameterError, match="natural_frequency"):
        SecondOrderLowPass(-1.0, 1e-3, 1)
    with pytest.raises(ShapeError, match="'u'"):
        filter_samples(f, np.ones((5, 2)))
