"""The super-twisting observer: implicit discretisation, finite-time exact convergence, gains.

Shapes, streaming = batch, convergence without disturbance and input errors are shared by
every observer and live in test_observers_common.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from _helpers import check_divergence_at_first_crossing
from ismo import InvalidParameterError, Robot
from ismo.observers.smo import SMOGains
from ismo.observers.step import DEFAULT_FILTER_TIME_CONSTANT
from ismo.observers.super_twisting import SuperTwistingGains, SuperTwistingObserver
from ismo.sim.scenarios import PAPER_K_DST, paper_scenario
from ismo.sim.simulation import SimulationResult

#: A wrong initial position estimate, x̂1(0) − x1(0) [rad].
OFFSET = np.array([0.1, -0.1, 0.05])


@pytest.fixture(scope="module")
def const_run(paper_arm: Robot) -> SimulationResult:
    """Section IV trajectory, 0.5 s at 1 kHz, noise-free, under the constant d_ext = k_dst."""
    # The square pulse (55) from −0.5 s lasts until 1.5 s: constant over the whole run.
    run = paper_scenario("square", duration=0.5, plant=paper_arm, onsets=(-0.5,)).run(substeps=4)
    np.testing.assert_array_equal(run.tau_ext, np.tile(PAPER_K_DST, (len(run.t), 1)))
    return run


def unknown_acceleration(robot: Robot, run: SimulationResult) -> np.ndarray:
    """M⁻¹(q) d_ext along the run: what the model misses [rad/s²], shape (N, nv)."""
    return np.array(
        [np.linalg.solve(robot.mass_matrix(q), d) for q, d in zip(run.q, run.tau_ext, strict=True)]
    )


def model_acceleration(robot: Robot, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """f̂ = M̂⁻¹(τ − Ĉ v − Ĝ − F̂), by CRBA and a linear solve (not the observer's ABA)."""
    return np.linalg.solve(robot.mass_matrix(q), tau - robot.nonlinear_effects(q, v))


# -- gains and defaults -------------------------------------------------------------------


def test_documented_defaults(paper_arm: Robot) -> None:
    g = SuperTwistingGains()
    assert g.alpha == 2000.0
    assert g.lam == pytest.approx(1.5 * math.sqrt(g.alpha), rel=1e-15)
    obs = SuperTwistingObserver(paper_arm, 1e-3)
    assert obs.name == "super_twisting" and obs.gains == g
    assert obs.filter_time_constant == DEFAULT_FILTER_TIME_CONSTANT == 2.5e-3
    assert obs.divergence_threshold == 1e4


def test_default_alpha_covers_the_section_iv_disturbance(paper_arm: Robot) -> None:
    # Levant's rule α = 1.1 f⁺ with f⁺ ≈ 1800 rad/s²; f⁺ must bound M⁻¹ d_ext of (52).
    alpha = SuperTwistingGains().alpha
    f_plus = alpha / 1.1
    assert f_plus == pytest.approx(1800.0, rel=0.02)
    run = paper_scenario("sin", plant=paper_arm).run(substeps=1)  # (52): 6 s, two pulses
    f = unknown_acceleration(paper_arm, run)
    assert np.abs(f).max() <= f_plus
    assert np.abs(f).max() > 0.5 * np.abs(PAPER_K_DST).max()  # the pulses were there


@pytest.mark.parametrize("field", ["alpha", "lam"])
@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf"), "2000"])
def test_gains_must_be_finite_and_positive(field: str, bad: object) -> None:
    with pytest.raises(InvalidParameterError, match=repr(field)):
        SuperTwistingGains(**{field: bad})


@pytest.mark.parametrize("field", ["alpha", "lam"])
def test_boolean_gains_are_refused_as_by_ismo_gains(field: str) -> None:
    with pytest.raises(InvalidParameterError, match="boolean"):
        SuperTwistingGains(**{field: True})


def test_observer_options_are_validated(paper_arm: Robot) -> None:
    with pytest.raises(InvalidParameterError, match="SuperTwistingGains"):
        SuperTwistingObserver(paper_arm, 1e-3, gains=SMOGains())  # type: ignore[arg-type]
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(InvalidParameterError, match="filter_time_constant"):
            SuperTwistingObserver(paper_arm, 1e-3, filter_time_constant=bad)
        with pytest.raises(InvalidParameterError, match="divergence_threshold"):
            SuperTwistingObserver(paper_arm, 1e-3, divergence_threshold=bad)


# -- the implicit discretisation ----------------------------------------------------------


def test_each_sample_solves_the_implicit_euler_equations(
    paper_arm: Robot, const_run: SimulationResult
) -> None:
    """Backward Euler of both sign terms, checked from the outputs (e = x1 − x̂1):

    x̂2_k = x̂2_{k−1} + h f̂_{k−1} + h α ξ_k,  x̂1_k = x̂1_{k−1} + h x̂2_k + h λ |e_k|^{1/2} ξ_k,
    ξ_k ∈ Sign(e_k), and d̂ is the first-order low-pass 1/(τ_f s + 1) of α ξ.
    """
    run = const_run
    obs = SuperTwistingObserver(paper_arm, run.dt)
    res = obs.estimate(run.q, run.tau, q0_hat=run.q[0] + OFFSET, v0_hat=run.velocity[0] + 3.0)
    g, h = obs.gains, run.dt
    e, x2 = res.sliding, res.velocity
    x1 = run.q - e
    beta = 1.0 - math.exp(-h / obs.filter_time_constant)
    d_prev = np.zeros(3)
    branches = set()
    for k in range(1, 100):
        f_hat = model_acceleration(paper_arm, run.q[k - 1], x2[k - 1], run.tau[k - 1])
        xi = (x2[k] - x2[k - 1] - h * f_hat) / (h * g.alpha)
        on = e[k] != 0.0
        np.testing.assert_allclose(xi[on], np.sign(e[k][on]), rtol=0, atol=1e-9)
        assert np.all(np.abs(xi[~on]) <= 1.0 + 1e-9)
        branches.update(on.tolist())
        np.testing.assert_allclose(
            x1[k],
            x1[k - 1] + h * x2[k] + h * g.lam * np.sqrt(np.abs(e[k])) * xi,
            rtol=0,
            atol=1e-12,
        )
        d = np.linalg.solve(paper_arm.mass_matrix(run.q[k]), res.tau_ext[k])
        np.testing.assert_allclose(d, d_prev + beta * (g.alpha * xi - d_prev), rtol=1e-9, atol=1e-8)
        d_prev = d
    assert branches == {True, False}  # both the e ≠ 0 and the e = 0 branch were checked


# -- finite-time exact convergence --------------------------------------------------------


def test_finite_time_convergence_to_the_exact_velocity(
    paper_arm: Robot, const_run: SimulationResult
) -> None:
    run = const_run
    obs = SuperTwistingObserver(paper_arm, run.dt)
    # The gain condition of Davila et al.: α above the unknown acceleration M⁻¹ d_ext.
    assert np.abs(unknown_acceleration(paper_arm, run)).max() < obs.gains.alpha
    res = obs.estimate(run.q, run.tau, q0_hat=run.q[0] + OFFSET)
    e = res.sliding
    assert np.all(e[1] != 0.0)  # the initial error is real
    nonzero = np.flatnonzero(np.any(e != 0.0, axis=1))
    k_conv = int(nonzero.max()) + 1
    # Finite time, not asymptotic: e is exactly zero on every sample from k_conv on.
    assert run.t[k_conv] <= 0.05
    assert not e[k_conv:].any()
    # With e_{k−1} = e_k = 0 the x̂1 equation gives x̂2_k = (q_k − q_{k−1})/h exactly: the
    # sampled velocity, which differs from q̇(t_k) by at most (h/2) max|q̈|.
    h = run.dt
    backward = np.diff(run.q, axis=0) / h
    k0 = k_conv + 1
    np.testing.assert_allclose(res.velocity[k0:], backward[k0 - 1 :], rtol=0, atol=1e-9)
    qdd = np.abs(np.diff(run.velocity, axis=0) / h).max(axis=0)
    err = np.abs(res.velocity[k0:] - run.velocity[k0:]).max(axis=0)
    assert np.all(err <= 1.1 * 0.5 * h * qdd), (err, 0.5 * h * qdd)
    early = np.abs(res.velocity[1:k_conv] - run.velocity[1:k_conv]).max()
    assert early > 10 * err.max()  # it converged from a real error


def test_disturbance_estimate_tends_to_the_disturbance(
    paper_arm: Robot, const_run: SimulationResult
) -> None:
    # In the sliding mode α ξ_k = (q_k − 2q_{k−1} + q_{k−2})/h² − f̂_{k−1} → M⁻¹ d_ext,
    # so d̂_ext = M̂ F(s)[α ξ] → d_ext once the filter (τ_f = 2.5 ms) has settled.
    run = const_run
    res = SuperTwistingObserver(paper_arm, run.dt).estimate(
        run.q, run.tau, q0_hat=run.q[0] + OFFSET
    )
    np.testing.assert_array_equal(res.tau_ext[0], 0.0)
    late = run.t >= 0.1
    assert np.all(np.abs(res.tau_ext[late] - PAPER_K_DST) <= 0.01 * PAPER_K_DST)


def test_without_the_gain_condition_the_error_never_reaches_zero(
    paper_arm: Robot, const_run: SimulationResult
) -> None:
    run = const_run
    alpha = 30.0
    gains = SuperTwistingGains(alpha=alpha, lam=1.5 * math.sqrt(alpha))
    late = run.t >= 0.2
    f = unknown_acceleration(paper_arm, run)
    assert np.abs(f[late, 2]).min() > alpha  # joint 3 needs more than α throughout
    obs = SuperTwistingObserver(paper_arm, run.dt, gains=gains, divergence_threshold=1e9)
    res = obs.estimate(run.q, run.tau, q0_hat=run.q[0] + OFFSET)
    assert np.all(res.sliding[late, 2] != 0.0)
    assert abs(res.velocity[-1, 2] - run.velocity[-1, 2]) > 1.0


# -- divergence ---------------------------------------------------------------------------


def test_divergence_threshold_raises_at_the_first_sample_beyond_it(
    paper_arm: Robot, const_run: SimulationResult
) -> None:
    check_divergence_at_first_crossing(
        SuperTwistingObserver, paper_arm, const_run, np.array([0.0, 0.0, 0.6])
    )
