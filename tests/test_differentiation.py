"""Tests of ismo.observers.differentiation: backward difference + exact-ZOH first-order low-pass."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import lfilter

from ismo.errors import InvalidParameterError, NonFiniteError, ShapeError
from ismo.observers.differentiation import BackwardDifference, DifferentiatorSettings, differentiate

DT = 1e-3


def test_default_time_constant_is_2ms() -> None:
    assert DifferentiatorSettings().time_constant == 2e-3


@pytest.mark.parametrize(
    "tc", [-1e-3, math.nan, math.inf, -math.inf, "abc", None, [1e-3], True, False, np.True_]
)
def test_settings_refuse_negative_or_non_finite_time_constant(tc: object) -> None:
    with pytest.raises(InvalidParameterError, match="time_constant"):
        DifferentiatorSettings(tc)  # type: ignore[arg-type]


def test_settings_store_a_float() -> None:
    s = DifferentiatorSettings(np.float32(0.5))  # type: ignore[arg-type]
    assert type(s.time_constant) is float
    assert DifferentiatorSettings(0).time_constant == 0.0


@pytest.mark.parametrize(("dt", "tc"), [(1e-3, 2e-3), (1e-3, 1e-4), (2e-3, 0.5), (1e-9, 1e3)])
def test_beta_is_one_minus_exp(dt: float, tc: float) -> None:
    b = DifferentiatorSettings(tc).beta(dt)
    assert b == pytest.approx(1.0 - math.exp(-dt / tc), rel=1e-9)
    # For dt ≪ τ_v the series dt/τ − (dt/τ)²/2 holds to full relative precision (no
    # cancellation in 1 − e^{−x}).
    x = dt / tc
    if x < 1e-6:
        assert b == pytest.approx(x - x * x / 2, rel=1e-14)


def test_beta_is_one_without_lowpass() -> None:
    assert DifferentiatorSettings(0.0).beta(1e-3) == 1.0


def test_backward_difference_is_exact_on_a_ramp_after_first_sample() -> None:
    t = DT * np.arange(400)
    c = np.array([0.7, -2.5, 0.0])
    q = 0.3 + c * t[:, None]
    v = differentiate(q, DT, DifferentiatorSettings(0.0))
    np.testing.assert_array_equal(v[0], 0.0)  # v0 defaults to 0
    np.testing.assert_allclose(v[1:], np.broadcast_to(c, (399, 3)), rtol=0, atol=1e-9)


def test_backward_difference_of_a_velocity_ramp_lags_half_a_sample_exactly() -> None:
    # q = a t²/2: (q_k − q_{k−1})/dt = a (t_k − dt/2) = q̇(t_k − dt/2), with no O(dt²) term.
    a = 3.0
    t = DT * np.arange(500)
    v = differentiate((0.5 * a * t**2)[:, None], DT, DifferentiatorSettings(0.0))
    np.testing.assert_allclose(v[1:, 0], a * (t[1:] - DT / 2), rtol=0, atol=1e-9)


@pytest.mark.parametrize("tc", [1e-3, 4e-3, 2e-2])
def test_lowpass_step_response_matches_continuous_filter_at_samples(tc: float) -> None:
    # A velocity step c at sample k0: w_k = c for k > k0, held over (t_{k−1}, t_k]. The exact
    # ZOH discretisation of 1/(τs + 1) gives the continuous step response at every sample.
    c, k0 = 1.5, 100
    t = DT * np.arange(600)
    q = c * np.maximum(t - t[k0], 0.0)
    v = differentiate(q[:, None], DT, DifferentiatorSettings(tc))[:, 0]
    expected = np.where(t > t[k0], c * -np.expm1(-(t - t[k0]) / tc), 0.0)
    np.testing.assert_allclose(v, expected, rtol=0, atol=1e-9)


@pytest.mark.parametrize("tc", [2e-3, 5e-3, 2e-2])
def test_steady_state_lag_on_a_velocity_ramp(tc: float) -> None:
    # q̇ = a t. In steady state v̂_k = a (t_k − D). The backward difference gives a(t_k − dt/2);
    # the recursion v_k − v_{k−1} = a dt = β (w_k − v_{k−1}) then gives the low-pass lag
    # dt (1/β − 1) = dt / (e^{dt/τ} − 1) = τ − dt/2 + dt²/(12 τ) + O(dt⁴/τ³).
    a = 3.0
    n = int(40 * tc / DT) + 200  # e^{−40} of the start transient is left
    t = DT * np.arange(n)
    v = differentiate((0.5 * a * t**2)[:, None], DT, DifferentiatorSettings(tc))[:, 0]
    lag = t[-1] - v[-1] / a
    expected = DT / 2 + DT / math.expm1(DT / tc)
    assert lag == pytest.approx(expected, rel=1e-8)
    # The total is τ_v to second order in dt: the half-sample of the difference cancels.
    assert lag == pytest.approx(tc + DT**2 / (12 * tc), abs=DT**4 / tc**3)


@pytest.mark.parametrize("tc", [0.0, 3e-3])
def test_differentiate_equals_an_independent_iir_filter(
    rng: np.random.Generator, tc: float
) -> None:
    q = np.cumsum(rng.normal(size=(300, 2)), axis=0) * 1e-3
    v0 = np.array([0.4, -1.1])
    v = differentiate(q, DT, DifferentiatorSettings(tc), v0=v0)
    beta = 1.0 if tc == 0.0 else 1.0 - math.exp(-DT / tc)
    w = np.diff(q, axis=0) / DT
    # v_k = (1 − β) v_{k−1} + β w_k, from v_0 = v0.
    expected = np.empty_like(q)
    expected[0] = v0
    for j in range(2):
        zi = [(1.0 - beta) * v0[j]]
        expected[1:, j], _ = lfilter([beta], [1.0, -(1.0 - beta)], w[:, j], zi=zi)
    np.testing.assert_allclose(v, expected, rtol=1e-10, atol=1e-10)


def test_noise_variance_gain(rng: np.random.Generator) -> None:
    # White position noise σ²: v̂ = β(1 − z⁻¹)/(1 − (1 − β) z⁻¹)/dt · n has impulse response
    # g_0 = β/dt, g_k = −β² (1 − β)^{k−1}/dt, so Var v̂ = σ² Σ g² = 2β²σ²/((2 − β) dt²).
    sigma, tc, n = 1e-4, 2e-3, 100_000
    q = rng.normal(0.0, sigma, size=(n, 1))
    for s in (DifferentiatorSettings(0.0), DifferentiatorSettings(tc)):
        beta = s.beta(DT)
        v = differentiate(q, DT, s)[1000:, 0]
        expected = 2 * beta**2 * sigma**2 / ((2 - beta) * DT**2)
        assert np.var(v) == pytest.approx(expected, rel=0.03)


def test_batch_equals_streaming_sample_by_sample(rng: np.random.Generator) -> None:
    q = np.cumsum(rng.normal(size=(250, 3)), axis=0) * 1e-3
    v0 = rng.normal(size=3)
    settings = DifferentiatorSettings(4e-3)
    batch = differentiate(q, DT, settings, v0=v0)
    d = BackwardDifference(DT, 3, settings)
    d.reset(q[0], v0)
    stream = [v0.copy()] + [d.update(q[k]).copy() for k in range(1, len(q))]
    np.testing.assert_array_equal(batch, np.array(stream))


def test_differentiate_is_causal(rng: np.random.Generator) -> None:
    q = np.cumsum(rng.normal(size=(300, 2)), axis=0) * 1e-3
    v = differentiate(q, DT)
    q2 = q.copy()
    q2[150:] += rng.normal(size=(150, 2))
    v2 = differentiate(q2, DT)
    np.testing.assert_array_equal(v[:150], v2[:150])
    assert np.all(v[150] != v2[150])


def test_update_returns_the_state_updated_in_place() -> None:
    d = BackwardDifference(DT, 2, DifferentiatorSettings(0.0))
    d.reset([0.0, 0.0])
    first = d.update(np.array([1e-3, 2e-3]))
    np.testing.assert_allclose(first, [1.0, 2.0])
    second = d.update(np.array([1e-3, 2e-3]))
    assert second is first  # a view of the state: copy it to keep a sample
    np.testing.assert_allclose(first, [0.0, 0.0])


def test_reset_restarts_from_q0_and_v0() -> None:
    tc = 5e-3
    d = BackwardDifference(DT, 1, DifferentiatorSettings(tc))
    d.reset([0.0])
    for k in range(1, 50):
        d.update(np.array([0.01 * k]))
    d.reset([2.0], [3.0])
    # From v̂ = 3 with a constant position (w = 0), one step gives (1 − β)·3.
    out = d.update(np.array([2.0]))
    assert out[0] == pytest.approx(3.0 * math.exp(-DT / tc), rel=1e-12)
    d.reset([2.0])  # v0 defaults to 0
    assert d.update(np.array([2.0]))[0] == 0.0


def test_differentiate_accepts_one_dimensional_log_for_one_joint() -> None:
    t = DT * np.arange(50)
    v = differentiate(0.5 * t, DT, DifferentiatorSettings(0.0))
    assert v.shape == (50, 1)
    np.testing.assert_allclose(v[1:, 0], 0.5, atol=1e-9)


def test_differentiate_first_row_is_v0() -> None:
    q = np.zeros((5, 2))
    np.testing.assert_array_equal(differentiate(q, DT, v0=[1.0, -2.0])[0], [1.0, -2.0])


def test_differentiate_refusals() -> None:
    with pytest.raises(NonFiniteError, match="'q'"):
        differentiate(np.array([[0.0], [math.nan], [0.0]]), DT)
    with pytest.raises(ShapeError, match="'q'"):
        differentiate(np.zeros((0, 2)), DT)
    with pytest.raises(ShapeError, match="'v0'"):
        differentiate(np.zeros((5, 2)), DT, v0=[0.0])
    with pytest.raises(InvalidParameterError, match="'dt'"):
        differentiate(np.zeros((5, 2)), 0.0)
    with pytest.raises(InvalidParameterError, match="'dt'"):
        differentiate(np.zeros((5, 2)), math.nan)


def test_backward_difference_refuses_wrong_settings_type() -> None:
    with pytest.raises(InvalidParameterError, match="DifferentiatorSettings"):
        BackwardDifference(DT, 2, 2e-3)  # type: ignore[arg-type]
