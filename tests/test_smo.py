"""The conventional sliding mode observer: its equations, its reaching phase, its gains.

Shapes, streaming = batch, convergence without disturbance and input errors are shared by
every observer and live in test_observers_common.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from _helpers import check_divergence_at_first_crossing
from ismo import (
    IntegralSlidingModeObserver,
    InvalidParameterError,
    ISMOGains,
    Robot,
)
from ismo.observers.smo import SlidingModeObserver, SMOGains
from ismo.observers.step import DEFAULT_FILTER_TIME_CONSTANT
from ismo.sim.scenarios import PAPER_K_DST, paper_scenario
from ismo.sim.simulation import SimulationResult

#: A wrong initial position estimate, x̂1(0) − x1(0) [rad]; ‖OFFSET‖ ≈ 0.47 > δ_s.
OFFSET = np.array([0.3, -0.3, 0.2])


@pytest.fixture(scope="module")
def const_run(paper_arm: Robot) -> SimulationResult:
    """Section IV trajectory, 0.5 s at 1 kHz, under the constant d_ext = k_dst."""
    # The square pulse (55) from −0.5 s lasts until 1.5 s: constant over the whole run.
    run = paper_scenario("square", duration=0.5, plant=paper_arm, onsets=(-0.5,)).run(substeps=4)
    np.testing.assert_array_equal(run.tau_ext, np.tile(PAPER_K_DST, (len(run.t), 1)))
    return run


def model_acceleration(robot: Robot, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """f̂ = M̂⁻¹(τ − Ĉ v − Ĝ − F̂), by CRBA and a linear solve (not the observer's ABA)."""
    return np.linalg.solve(robot.mass_matrix(q), tau - robot.nonlinear_effects(q, v))


# -- gains and defaults -------------------------------------------------------------------


def test_defaults_are_table_v_without_the_integral_gains(paper_arm: Robot) -> None:
    paper = ISMOGains.paper()
    g = SMOGains()
    assert (g.rho, g.eps, g.gamma1, g.gamma2) == (
        paper.rho_s,
        paper.eps_s,
        paper.gamma1,
        paper.gamma2,
    )
    assert (g.delta_s, g.delta_u) == (paper.delta_s, paper.delta_u)
    assert SMOGains.from_ismo(paper) == g
    obs = SlidingModeObserver(paper_arm, 1e-3)
    assert obs.name == "smo" and obs.gains == g
    assert obs.filter_time_constant == DEFAULT_FILTER_TIME_CONSTANT == 2.5e-3
    assert obs.divergence_threshold == 1e4


def test_from_ismo_keeps_the_first_entry_of_per_joint_gains() -> None:
    gains = ISMOGains.paper().replace(gamma1=(100.0, 110.0, 120.0), gamma2=(150.0, 160.0, 170.0))
    g = SMOGains.from_ismo(gains)
    assert (g.gamma1, g.gamma2) == (100.0, 150.0)
    assert (g.rho, g.eps) == (gains.rho_s, gains.eps_s)


@pytest.mark.parametrize("field", ["rho", "eps", "gamma1", "gamma2"])
@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_switching_and_linear_gains_must_be_finite_and_positive(field: str, bad: float) -> None:
    with pytest.raises(InvalidParameterError, match=repr(field)):
        SMOGains(**{field: bad})


@pytest.mark.parametrize("field", ["delta_s", "delta_u"])
@pytest.mark.parametrize("bad", [-0.1, float("nan"), float("inf"), "wide", None])
def test_boundary_layers_must_be_finite_and_non_negative(field: str, bad: object) -> None:
    with pytest.raises(InvalidParameterError, match=repr(field)):
        SMOGains(**{field: bad})
    assert getattr(SMOGains(**{field: 0}), field) == 0.0  # 0 is the discontinuous case


@pytest.mark.parametrize("field, value", [("rho", True), ("gamma2", True), ("delta_s", False)])
def test_boolean_gains_are_refused_as_by_ismo_gains(field: str, value: bool) -> None:
    with pytest.raises(InvalidParameterError, match="boolean"):
        SMOGains(**{field: value})


def test_observer_options_are_validated(paper_arm: Robot) -> None:
    with pytest.raises(InvalidParameterError, match="from_ismo"):
        SlidingModeObserver(paper_arm, 1e-3, gains=ISMOGains.paper())  # type: ignore[arg-type]
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(InvalidParameterError, match="filter_time_constant"):
            SlidingModeObserver(paper_arm, 1e-3, filter_time_constant=bad)
        with pytest.raises(InvalidParameterError, match="divergence_threshold"):
            SlidingModeObserver(paper_arm, 1e-3, divergence_threshold=bad)


@pytest.mark.parametrize("dt", [1e-3, 2e-3, 5e-3, 1e-2])
def test_substeps_keep_the_explicit_loop_gain_below_1_5(paper_arm: Robot, dt: float) -> None:
    g = SMOGains()
    m = SlidingModeObserver(paper_arm, dt).substeps
    loop = g.gamma2 + g.eps / g.delta_u  # 808.3 1/s
    assert (dt / m) * loop <= 1.5  # enough substeps ...
    assert m == 1 or (dt / (m - 1)) * loop > 1.5  # ... and no more than needed


# -- the equations of the class docstring --------------------------------------------------


def test_each_sample_is_the_documented_semi_implicit_step(
    paper_arm: Robot, const_run: SimulationResult
) -> None:
    """Rebuild u1, u2, x̂2 and d̂ from the outputs and check them against the docstring.

    ė1 = x̂2 − Γ1 e1 + u1 − ẋ1 by Euler with u1 = −(ϱ + ‖x̂2‖) e1/(‖e1‖ + δ_s) at the new
    e1 (backward Euler); x̂2 gains h (f̂ + Γ2 u1 + u2), u2 = ε u1/(‖u1‖ + δ_u); d̂ is the
    first-order low-pass 1/(τ_f s + 1) of Γ2 u1 + u2 and d̂_ext = M̂(q) d̂.
    """
    run = const_run
    obs = SlidingModeObserver(paper_arm, run.dt)
    assert obs.substeps == 1
    res = obs.estimate(run.q, run.tau, q0_hat=run.q[0] + OFFSET)
    g, h = obs.gains, run.dt
    e1, x2 = res.sliding, res.velocity
    beta = 1.0 - math.exp(-h / obs.filter_time_constant)
    d_prev = np.zeros(3)
    for k in range(1, 150):
        x2_pred = x2[k - 1] + h * model_acceleration(
            paper_arm, run.q[k - 1], x2[k - 1], run.tau[k - 1]
        )
        dq = run.q[k] - run.q[k - 1]
        u1 = (e1[k] - (1.0 - h * g.gamma1) * e1[k - 1] - h * x2[k - 1] + dq) / h
        ks = g.rho + np.linalg.norm(x2_pred)
        np.testing.assert_allclose(
            u1, -ks * e1[k] / (np.linalg.norm(e1[k]) + g.delta_s), rtol=1e-9, atol=1e-9
        )
        y = g.gamma2 * u1 + g.eps * u1 / (np.linalg.norm(u1) + g.delta_u)
        np.testing.assert_allclose(x2[k], x2_pred + h * y, rtol=1e-12, atol=1e-9)
        d = np.linalg.solve(paper_arm.mass_matrix(run.q[k]), res.tau_ext[k])
        np.testing.assert_allclose(d, d_prev + beta * (y - d_prev), rtol=1e-9, atol=1e-8)
        d_prev = d


# -- Remark 3: the reaching phase ----------------------------------------------------------


def test_reaching_phase_of_smo_against_none_for_ismo(
    paper_arm: Robot, const_run: SimulationResult
) -> None:
    run = const_run
    q0_hat = run.q[0] + OFFSET
    smo = SlidingModeObserver(paper_arm, run.dt)
    delta_s, rho = smo.gains.delta_s, smo.gains.rho
    s_smo = smo.estimate(run.q, run.tau, q0_hat=q0_hat).sliding
    # s = e1: it starts at the initial position error, outside the boundary layer.
    np.testing.assert_array_equal(s_smo[0], q0_hat - run.q[0])
    norm = np.linalg.norm(s_smo, axis=1)
    assert norm[0] > delta_s
    reached = int(np.argmax(norm <= delta_s))
    # Outside the layer the unit-vector term alone pulls ‖s‖ in at (ϱ + ‖x̂2‖)‖s‖/(‖s‖+δ_s)
    # ≥ ϱ/2, so the layer is reached within 2(‖s(0)‖ − δ_s)/ϱ (3.1 ms here): finite time.
    assert 0 < reached <= 2.0 * (norm[0] - delta_s) / rho / run.dt
    assert norm[reached:].max() <= delta_s  # and it stays inside

    # The ISMO from the same wrong x̂1(0): s(0) = 0 by construction of (18).
    ismo = IntegralSlidingModeObserver(paper_arm, ISMOGains.paper(), run.dt)
    ismo.reset(run.q[0], q0_hat=q0_hat)
    step = ismo.update(run.q[0], run.tau[0])
    np.testing.assert_array_equal(step.sliding, 0.0)
    np.testing.assert_array_equal(ismo.position_error, q0_hat - run.q[0])  # but e1(0) ≠ 0
    s_ismo = ismo.estimate(run.q, run.tau, q0_hat=q0_hat).sliding
    norm_ismo = np.linalg.norm(s_ismo, axis=1)
    assert norm_ismo.max() < delta_s  # inside the boundary layer from the start
    assert norm_ismo.max() < 0.01 * norm[0]

    # Without an initial position error the SMO has no reaching phase either.
    s_exact = smo.estimate(run.q, run.tau).sliding
    np.testing.assert_array_equal(s_exact[0], 0.0)


def test_discontinuous_switching_slides_exactly(
    paper_arm: Robot, const_run: SimulationResult
) -> None:
    # δ_s = 0: the backward-Euler sign step is r = max(‖e1⁻‖ − h(ϱ + ‖x̂2‖), 0), so e1 is
    # exactly zero once the prediction falls within h ϱ: an ideal sliding mode, no layer.
    run = const_run
    obs = SlidingModeObserver(paper_arm, run.dt, gains=SMOGains(delta_s=0.0))
    res = obs.estimate(run.q, run.tau, q0_hat=run.q[0] + OFFSET)
    nonzero = np.flatnonzero(np.any(res.sliding != 0.0, axis=1))
    first_zero = int(nonzero.max()) + 1
    bound = math.ceil(np.linalg.norm(OFFSET) / (run.dt * obs.gains.rho)) + 1
    assert 0 < first_zero <= bound
    assert not res.sliding[first_zero:].any()
    late = run.t >= 0.2
    assert np.all(np.abs(res.tau_ext[late] - PAPER_K_DST) <= 0.005 * PAPER_K_DST)


def test_constant_disturbance_and_boundary_layer_bias(
    paper_arm: Robot, const_run: SimulationResult
) -> None:
    """Inside the boundary layers the observer settles where the injection balances M⁻¹d.

    With ė1 ≈ 0, ė2 ≈ 0 and f = M⁻¹ d_ext the acceleration the model misses:
    y = (Γ2 + ε/(‖u1‖ + δ_u)) u1 = f fixes ‖u1‖ (a quadratic), u1 = −k_s e1/(‖e1‖ + δ_s)
    fixes e1, and e2 = Γ1 e1 − u1: a velocity bias of about −f/(Γ2 + ε/(‖u1‖ + δ_u)).
    """
    run = const_run
    obs = SlidingModeObserver(paper_arm, run.dt)
    g = obs.gains
    res = obs.estimate(run.q, run.tau)
    late = run.t >= 0.2
    # The disturbance estimate tends to d_ext.
    assert np.all(np.abs(res.tau_ext[late] - PAPER_K_DST) <= 0.005 * PAPER_K_DST)

    f = np.array([np.linalg.solve(paper_arm.mass_matrix(q), PAPER_K_DST) for q in run.q[late]])
    nf = np.linalg.norm(f, axis=1)
    # Γ2 u² + (Γ2 δ_u + ε − ‖f‖) u − ‖f‖ δ_u = 0.
    b = g.gamma2 * g.delta_u + g.eps - nf
    nu = (-b + np.sqrt(b * b + 4.0 * g.gamma2 * g.delta_u * nf)) / (2.0 * g.gamma2)
    u1 = f * (nu / nf)[:, None]
    ks = g.rho + np.linalg.norm(res.velocity[late], axis=1)
    ne1 = nu * g.delta_s / (ks - nu)
    e1 = -u1 * ((ne1 + g.delta_s) / ks)[:, None]
    e2 = g.gamma1 * e1 - u1
    np.testing.assert_allclose(res.sliding[late], e1, rtol=0.01, atol=0)
    bias = res.velocity[late] - run.velocity[late]
    assert np.all(np.abs(bias - e2) <= 0.1 * np.abs(e2)), np.abs(bias - e2) / np.abs(e2)
    assert np.abs(e2).min() > 0.01  # the bias is real: above 10 mrad/s on every joint


# -- divergence ---------------------------------------------------------------------------


def test_divergence_threshold_raises_at_the_first_sample_beyond_it(
    paper_arm: Robot, const_run: SimulationResult
) -> None:
    check_divergence_at_first_crossing(
        SlidingModeObserver, paper_arm, const_run, np.array([0.0, 0.6, 0.0])
    )
