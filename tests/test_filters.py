"""Low-pass filters of ismo.observers.filters: exact step responses, DC gain, offline filtering."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ismo import InvalidParameterError, ShapeError
from ismo.observers.filters import FirstOrderLowPass, SecondOrderLowPass, filter_samples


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


# -- FirstOrderLowPass: the paper's filter (25), F(s) = 1/(τ s + 1) ------------------------


@pytest.mark.parametrize("dt", [1e-4, 1e-3, 3e-3])
def test_first_order_step_response_is_exact_at_any_sample_period(dt: float) -> None:
    # Zero-order hold: u_k is held over (t_{k-1}, t_k], so y_k is the continuous step
    # response 1 − e^{−t/τ} at t = (k + 1)·dt, whatever dt is (forward Euler, β = dt/τ,
    # would be off by O(dt/τ)).
    tau = 4e-3
    n = int(round(5 * tau / dt))
    f = FirstOrderLowPass(tau, dt, 2)
    assert f.beta == pytest.approx(1.0 - math.exp(-dt / tau), rel=1e-14)
    y = filter_samples(f, np.ones((n, 2)))
    t = (np.arange(n) + 1) * dt
    exact = 1.0 - np.exp(-t / tau)
    assert np.abs(y - exact[:, None]).max() < 1e-12


def test_first_order_dc_gain_is_one() -> None:
    c = np.array([2.5, -7.0, 0.0, 1e3])
    f = FirstOrderLowPass(2e-3, 1e-3, 4)
    # (1 − β)^N = e^{−N dt/τ} < 1e-15 after N = 80 samples: only the DC gain is left.
    y = filter_samples(f, np.tile(c, (80, 1)))
    np.testing.assert_allclose(y[-1], c, rtol=1e-12, atol=1e-12)
    # A filter at rest on its input stays there exactly.
    f.reset(c)
    np.testing.assert_array_equal(f.update(c.copy()), c)
    # In z: H(1) = Γ0/(1 − Φ00) = 1.
    phi, gamma = f.transition
    assert gamma[0] / (1.0 - phi[0, 0]) == pytest.approx(1.0, rel=1e-12)


def test_first_order_transition_reproduces_update() -> None:
    rng = np.random.default_rng(0)
    dt, tau, n = 1e-3, 2.5e-3, 3
    f = FirstOrderLowPass(tau, dt, n)
    y0 = rng.normal(size=n)
    f.reset(y0)
    u = rng.normal(size=(200, n))
    expected = filter_samples(f, u)
    phi, gamma = f.transition
    assert phi.shape == (2, 2) and gamma.shape == (2,)
    assert phi[0, 0] == pytest.approx(math.exp(-dt / tau), rel=1e-14)
    # The two-state form the observer runs: x_k = Φ x_{k−1} + Γ u_k, y_k = x_k[0].
    x = np.vstack([y0, np.zeros(n)])
    for k in range(len(u)):
        x = phi @ x + np.outer(gamma, u[k])
        np.testing.assert_allclose(x[0], expected[k], rtol=0, atol=1e-13)
        assert not x[1].any()  # the second state of a first-order filter stays zero


def test_first_order_reset_sets_the_state_in_place() -> None:
    dt, tau = 1e-3, 4e-3
    f = FirstOrderLowPass(tau, dt, 3)
    state = f.state
    f.reset(0.5)
    assert f.state is state
    np.testing.assert_array_equal(f.state, [0.5, 0.5, 0.5])
    f.reset(np.array([1.0, -2.0, 3.0]))
    np.testing.assert_array_equal(state, [1.0, -2.0, 3.0])
    # From y0, a step to u: y_k = u + (y0 − u) e^{−(k+1) dt/τ}.
    y0, u = np.array([1.0, -2.0, 3.0]), np.array([0.0, 1.0, -1.0])
    out = f.update(u)
    assert np.shares_memory(out, f.state)  # a view of the state, as documented
    first = out.copy()
    f.update(u)
    assert not np.array_equal(out, first)  # ... updated in place by the next sample
    np.testing.assert_allclose(out, u + (y0 - u) * math.exp(-2 * dt / tau), atol=1e-14)
    f.reset()
    np.testing.assert_array_equal(f.state, 0.0)


@pytest.mark.parametrize("bad", [0.0, -1e-3, float("nan"), float("inf"), "1e-3"])
def test_first_order_refuses_bad_time_constant_and_dt(bad: object) -> None:
    with pytest.raises(InvalidParameterError, match="'filter_time_constant'"):
        FirstOrderLowPass(bad, 1e-3, 1)  # type: ignore[arg-type]
    with pytest.raises(InvalidParameterError, match="'dt'"):
        FirstOrderLowPass(1e-3, bad, 1)  # type: ignore[arg-type]


@pytest.mark.parametrize("n", [-1, 2.5, "3"])
@pytest.mark.parametrize("make", [FirstOrderLowPass, SecondOrderLowPass])
def test_bad_channel_count_is_an_ismo_error(make: type, n: object) -> None:
    with pytest.raises(InvalidParameterError):
        make(1e-3 if make is FirstOrderLowPass else 100.0, 1e-3, n)


@pytest.mark.parametrize("shape", [(3,), (4, 3, 1)])
def test_filter_samples_refuses_other_shapes_without_touching_the_state(
    shape: tuple[int, ...],
) -> None:
    f = FirstOrderLowPass(2e-3, 1e-3, 3)
    f.reset(np.array([1.0, 2.0, 3.0]))
    with pytest.raises(ShapeError, match=r"\(N, 3\)"):
        filter_samples(f, np.ones(shape))
    np.testing.assert_array_equal(f.state, [1.0, 2.0, 3.0])


@pytest.mark.parametrize("u", [[[1.0, 2.0], [3.0]], [["a", "b"]]])
def test_filter_samples_refuses_non_numeric_input_with_shape_error(u: object) -> None:
    with pytest.raises(ShapeError, match="'u'"):
        filter_samples(FirstOrderLowPass(2e-3, 1e-3, 2), u)


@pytest.mark.parametrize("kind", ["first", "second"])
def test_filter_samples_equals_repeated_update_from_current_state(kind: str) -> None:
    rng = np.random.default_rng(0)

    def make() -> FirstOrderLowPass | SecondOrderLowPass:
        if kind == "first":
            return FirstOrderLowPass(3e-3, 1e-3, 3)
        return SecondOrderLowPass.butterworth(50.0, 1e-3, 3)

    y0 = rng.normal(size=3)
    u = rng.normal(size=(120, 3))
    batch, stream = make(), make()
    batch.reset(y0)
    stream.reset(y0)
    out = filter_samples(batch, u.tolist())  # any array-like of shape (N, n)
    assert out.shape == u.shape
    for k in range(len(u)):
        np.testing.assert_array_equal(out[k], stream.update(u[k]))
    # The filter was advanced to its last output; the rows are copies, not views.
    np.testing.assert_array_equal(batch.state, out[-1])
    assert not np.shares_memory(out, batch.state)
    assert not np.array_equal(out[0], out[-1])
