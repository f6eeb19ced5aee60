"""The integral sliding mode observer: the Section IV reproduction and its contracts."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import ismo
from ismo import IntegralSlidingModeObserver, ISMOGains
from ismo.metrics import recovery_times, rms_error, settling_time
from ismo.observers.ismo import shrink_factor
from ismo.sim.scenarios import computed_torque_pd, paper_scenario
from ismo.sim.simulation import simulate

ROOT = Path(__file__).resolve().parents[1]
PAPER_X0 = {"q0_hat": np.zeros(3), "v0_hat": np.zeros(3)}


@pytest.fixture(scope="module")
def run_1khz() -> ismo.SimulationResult:
    # RK4 plant at 5 kHz, observer and controller at 1 kHz.
    return paper_scenario("sin", dt=1e-3).run(substeps=5)


@pytest.fixture(scope="module")
def run_500hz() -> ismo.SimulationResult:
    return paper_scenario("sin", dt=2e-3).run(substeps=10)


@pytest.fixture(scope="module")
def run_square() -> ismo.SimulationResult:
    return paper_scenario("square", dt=1e-3, duration=3.0).run(substeps=5)


def _estimate(robot: ismo.Robot, run: ismo.SimulationResult, **options: object):
    obs = IntegralSlidingModeObserver(robot, ISMOGains.paper(), dt=run.dt, **options)
    return obs.estimate(run.q, run.tau, **PAPER_X0)


# -- Section IV accuracy (the targets, with a little slack) ----------------------


def test_section4_settles_within_paper_time(paper_arm, run_1khz):
    res = _estimate(paper_arm, run_1khz)
    assert settling_time(res.t, res.tau_ext, run_1khz.tau_ext) <= 0.0625 * 1.1


def test_section4_rms_error_below_half_percent(paper_arm, run_1khz):
    res = _estimate(paper_arm, run_1khz)
    rms = rms_error(res.t, res.tau_ext, run_1khz.tau_ext, start=0.1)
    assert rms.shape == (3,)
    assert np.all(rms <= 0.005 * 1.2), rms


def test_section4_switching_function_stays_small(paper_arm, run_1khz):
    res = _estimate(paper_arm, run_1khz)
    late = res.t >= 0.1
    assert np.linalg.norm(res.sliding[late], axis=1).max() <= 4e-4


def test_500hz_rms_error_below_two_percent(paper_arm, run_500hz):
    res = _estimate(paper_arm, run_500hz)
    rms = rms_error(res.t, res.tau_ext, run_500hz.tau_ext, start=0.2)
    assert np.all(rms <= 0.02), rms


def test_square_disturbance_recovers_within_30ms(paper_arm, run_square):
    res = _estimate(paper_arm, run_square)
    rec = recovery_times(res.t, res.tau_ext, run_square.tau_ext, [0.5, 2.5])
    assert np.all(rec <= 0.03), rec


def test_velocity_estimate_tracks_truth(paper_arm, run_1khz):
    res = _estimate(paper_arm, run_1khz)
    late = res.t >= 0.1
    err = np.abs(res.velocity[late] - run_1khz.velocity[late])
    # Inside the boundary layer e2 ≈ −d/(Γ2 + ε_s/δ_u): a few hundredths of a rad/s.
    assert np.sqrt(np.mean(err**2)) < 0.05


# -- Findings the issue asks to verify ------------------------------------------------------


def test_explicit_euler_chatters_at_the_paper_rate(paper_arm, run_1khz):
    # The paper's scheme: explicit Euler, and its filter (25).
    res = _estimate(
        paper_arm,
        run_1khz,
        discretization="euler",
        extraction_filter="first_order",
        filter_time_constant=2e-3,
    )
    rms = rms_error(res.t, res.tau_ext, run_1khz.tau_ext, start=0.1)
    # dt·(ϱ_s + ‖x̂2‖)/δ_s ≈ 2.4 > 2: the s-loop oscillates at the sample rate.
    assert np.all(rms > 1.0), rms


def test_explicit_euler_works_when_the_loop_gain_is_small(paper_arm):
    run = paper_scenario("sin", dt=2e-4, duration=1.5).run(substeps=2)
    obs = IntegralSlidingModeObserver(paper_arm, ISMOGains.paper(), 2e-4, discretization="euler")
    res = obs.estimate(run.q, run.tau, **PAPER_X0)
    rms = rms_error(res.t, res.tau_ext, run.tau_ext, start=0.1)
    assert np.all(rms < 0.01), rms


def test_u2_alone_underestimates_the_disturbance(paper_arm, run_1khz):
    # The paper's extraction (23), without disturbance feedback: with feedback the
    # injection is driven to zero and u2 alone is unbiased too.
    whole = _estimate(paper_arm, run_1khz, disturbance_feedback=False)
    u2 = _estimate(paper_arm, run_1khz, extraction="u2", disturbance_feedback=False)
    on = (whole.t > 1.0) & (whole.t < 2.0)  # inside the first pulse
    d = run_1khz.tau_ext[on]
    gain_whole = np.sum(whole.tau_ext[on] * d) / np.sum(d * d)
    gain_u2 = np.sum(u2.tau_ext[on] * d) / np.sum(d * d)
    assert abs(gain_whole - 1.0) < 0.01
    assert gain_u2 < 0.85  # about a quarter of the disturbance is missing
    # docs/theory.md quotes both figures.
    theory = " ".join((ROOT / "docs" / "theory.md").read_text(encoding="utf-8").split())
    assert (
        f"**{gain_whole:.3f} with the whole injection and {gain_u2:.3f} with u2 alone**" in theory
    )


def test_low_rate_uses_substeps_and_stays_accurate(paper_arm):
    run = paper_scenario("sin", dt=4e-3, duration=3.0).run(substeps=20)
    obs = IntegralSlidingModeObserver(paper_arm, ISMOGains.paper(), 4e-3)
    assert obs.substeps >= 2
    res = obs.estimate(run.q, run.tau, **PAPER_X0)
    rms = rms_error(res.t, res.tau_ext, run.tau_ext, start=0.3)
    assert np.all(rms < 0.05), rms
    # Without disturbance feedback, so that the injection loop alone is at stake.
    one = IntegralSlidingModeObserver(
        paper_arm, ISMOGains.paper(), 4e-3, substeps=1, disturbance_feedback=False
    )
    res1 = one.estimate(run.q, run.tau, **PAPER_X0)
    # Without substeps the explicit e2 loop (dt·(Γ2 + ε_s/δ_u) = 3.2 > 2) oscillates at
    # the sample rate: x̂2 jumps between samples instead of following the motion.
    late = res.t >= 0.3
    assert np.abs(np.diff(res.velocity[late], axis=0)).max() < 0.02
    assert np.abs(np.diff(res1.velocity[late], axis=0)).max() > 0.1


# -- API contracts -------------------------------------------------------------------------


def test_result_shapes_and_time(paper_arm, run_1khz):
    n = 200
    obs = IntegralSlidingModeObserver(paper_arm, ISMOGains.paper(), dt=1e-3)
    res = obs.estimate(run_1khz.q[:n], run_1khz.tau[:n])
    for arr in (res.velocity, res.tau_ext, res.sliding):
        assert arr.shape == (n, 3)
    assert res.t.shape == (n,) and res.valid.shape == (n,)
    np.testing.assert_allclose(res.t, 1e-3 * np.arange(n))
    assert res.joint_names == paper_arm.joint_names


@pytest.mark.parametrize(
    "discretization, backend", [("implicit", "numpy"), ("implicit", "auto"), ("euler", "auto")]
)
def test_streaming_equals_batch(paper_arm, run_1khz, discretization, backend):
    n = 500
    obs = IntegralSlidingModeObserver(
        paper_arm, ISMOGains.paper(), dt=1e-3, discretization=discretization, backend=backend
    )
    q, tau = run_1khz.q[:n], run_1khz.tau[:n]
    res = obs.estimate(q, tau, **PAPER_X0)
    obs.reset(q[0], **PAPER_X0)
    for k in range(n):
        step = obs.update(q[k], tau[k])
        assert step.k == k
        np.testing.assert_array_equal(step.velocity, res.velocity[k])
        np.testing.assert_array_equal(step.tau_ext, res.tau_ext[k])
        np.testing.assert_array_equal(step.sliding, res.sliding[k])


@pytest.mark.parametrize("substeps", [None, 3])
def test_compiled_and_numpy_backends_agree(paper_arm, run_1khz, substeps):
    pytest.importorskip("numba", reason="the compiled backend needs numba (ismo[fast])")
    out = {}
    for backend in ("numpy", "numba"):
        obs = IntegralSlidingModeObserver(
            paper_arm, ISMOGains.paper(), dt=1e-3, backend=backend, substeps=substeps
        )
        assert obs.backend == backend
        out[backend] = obs.estimate(run_1khz.q[:2000], run_1khz.tau[:2000], **PAPER_X0)
    # One source for both backends (ismo.observers.step): bit-identical, not just close.
    for field in ("velocity", "tau_ext", "sliding", "faults"):
        np.testing.assert_array_equal(getattr(out["numba"], field), getattr(out["numpy"], field))


def test_unknown_backend_is_refused(paper_arm):
    with pytest.raises(ismo.InvalidParameterError, match="backend"):
        IntegralSlidingModeObserver(paper_arm, ISMOGains.paper(), dt=1e-3, backend="cuda")


def test_default_initial_state_is_first_measurement(paper_arm, run_1khz):
    obs = IntegralSlidingModeObserver(paper_arm, ISMOGains.paper(), dt=1e-3)
    res = obs.estimate(run_1khz.q[:50], run_1khz.tau[:50])
    np.testing.assert_array_equal(res.velocity[0], np.zeros(3))
    # x̂1(0) = q0, so e1 = 0 and x̂1 = q0 exactly after the first sample.
    obs.reset(run_1khz.q[0])
    obs.update(run_1khz.q[0], run_1khz.tau[0])
    np.testing.assert_array_equal(obs.position_error, np.zeros(3))
    np.testing.assert_array_equal(obs.position_estimate, run_1khz.q[0])
    # With a given x̂1(0), e1(0) = x̂1(0) − q0.
    q0_hat = run_1khz.q[0] + np.array([0.1, -0.2, 0.3])
    obs.reset(run_1khz.q[0], q0_hat=q0_hat)
    obs.update(run_1khz.q[0], run_1khz.tau[0])
    np.testing.assert_array_equal(obs.position_error, q0_hat - run_1khz.q[0])
    # s(0) = 0 by construction of (18).
    np.testing.assert_array_equal(res.sliding[0], np.zeros(3))


def test_estimate_uses_only_past_samples(paper_arm, run_1khz):
    obs = IntegralSlidingModeObserver(paper_arm, ISMOGains.paper(), dt=1e-3)
    q, tau = run_1khz.q[:300].copy(), run_1khz.tau[:300].copy()
    a = obs.estimate(q, tau)
    q[200:] += 0.1
    tau[200:] *= -1.0
    b = obs.estimate(q, tau)
    np.testing.assert_array_equal(a.tau_ext[:200], b.tau_ext[:200])
    np.testing.assert_array_equal(a.velocity[:200], b.velocity[:200])


def test_panda_velocity_converges_with_gravity(panda):
    rng = np.random.default_rng(0)
    q0 = np.array([0.0, -0.4, 0.0, -2.0, 0.0, 1.8, 0.8])
    amp = 0.2 * rng.uniform(0.5, 1.0, size=7)

    def reference(t: float):
        w = 2.0
        return q0 + amp * np.sin(w * t), amp * w * np.cos(w * t), -amp * w * w * np.sin(w * t)

    ctrl = computed_torque_pd(panda, reference, 100.0, 20.0)
    run = simulate(panda, ctrl, q0=q0, v0=amp * 2.0, duration=1.0, dt=1e-3, substeps=2)
    gains = ISMOGains.paper()
    obs = IntegralSlidingModeObserver(panda, gains, dt=1e-3)
    res = obs.estimate(run.q, run.tau)  # x̂2(0) = 0 while q̇(0) ≠ 0
    late = res.t >= 0.3
    assert np.abs(res.velocity[late] - run.velocity[late]).max() < 1e-2
    assert np.abs(res.velocity[0] - run.velocity[0]).max() > 0.1  # it did have to converge
    assert np.abs(res.tau_ext[late]).max() < 0.2  # no disturbance, no false torque


def test_continuous_joint_robot():
    robot = ismo.Robot.from_example_robot_data("double_pendulum_continuous")
    assert robot.continuous.all()
    rng = np.random.default_rng(0)

    def reference(t: float):
        return np.array([np.sin(t), 2.0 * t]), np.array([np.cos(t), 2.0]), np.array([-np.sin(t), 0])

    ctrl = computed_torque_pd(robot, reference, 50.0, 15.0)
    d_ext = np.array([0.03, -0.02])  # M(q) is about 0.01 kg m²
    run = simulate(
        robot,
        ctrl,
        q0=np.array([0.0, 0.0]),
        v0=rng.normal(size=2) * 0.1 + np.array([1.0, 2.0]),
        duration=2.0,
        dt=1e-3,
        substeps=2,
        disturbance=lambda t, q, v: d_ext if t > 1.0 else 0.0 * d_ext,
    )
    assert run.q[:, 1].max() > math.pi  # the second joint passes its ±π wrap
    obs = IntegralSlidingModeObserver(robot, ISMOGains.paper(), dt=1e-3)
    res = obs.estimate(run.q, run.tau)
    late = res.t > 1.3
    np.testing.assert_allclose(res.tau_ext[late], np.tile(d_ext, (late.sum(), 1)), atol=2e-3)
    quiet = (res.t > 0.3) & (res.t <= 1.0)
    assert np.abs(res.velocity[quiet] - run.velocity[quiet]).max() < 0.01
    # Under a constant push, without disturbance feedback, inside the boundary layers
    # e2 ≈ −M⁻¹d_ext/(Γ2 + ε_s/δ_u); with feedback (the default) e2 → 0.
    g = ISMOGains.paper()
    off = IntegralSlidingModeObserver(robot, g, dt=1e-3, disturbance_feedback=False)
    res_off = off.estimate(run.q, run.tau)
    k = np.flatnonzero(late)[-1]
    e2_theory = -np.linalg.solve(robot.mass_matrix(run.q[k]), d_ext) / (
        g.gamma2 + g.eps_s / g.delta_u
    )
    np.testing.assert_allclose(res_off.velocity[k] - run.velocity[k], e2_theory, rtol=0.3)
    assert np.abs(res.velocity[k] - run.velocity[k]).max() < 0.1 * np.abs(e2_theory).max()


# -- Bad input -------------------------------------------------------------------------------


def test_wrong_shapes_are_refused(paper_arm):
    obs = IntegralSlidingModeObserver(paper_arm, ISMOGains.paper(), dt=1e-3)
    with pytest.raises(ismo.ShapeError, match="'q'"):
        obs.estimate(np.zeros((10, 2)), np.zeros((10, 3)))
    with pytest.raises(ismo.ShapeError, match="'tau'"):
        obs.estimate(np.zeros((10, 3)), np.zeros((9, 3)))
    obs.reset(np.zeros(3))
    with pytest.raises(ismo.ShapeError, match=r"\(3,\)"):
        obs.update(np.zeros(4), np.zeros(3))


def test_non_finite_samples_name_argument_and_index(paper_arm):
    obs = IntegralSlidingModeObserver(paper_arm, ISMOGains.paper(), dt=1e-3)
    q = np.zeros((20, 3))
    q[7, 1] = np.nan
    with pytest.raises(ismo.NonFiniteError, match="'q'.*sample 7") as info:
        obs.estimate(q, np.zeros((20, 3)))
    assert isinstance(info.value, ValueError)
    obs.reset(np.zeros(3))
    obs.update(np.zeros(3), np.zeros(3))
    with pytest.raises(ismo.NonFiniteError, match="'tau'.*sample 1"):
        obs.update(np.zeros(3), np.array([0.0, np.inf, 0.0]))


@pytest.mark.parametrize("dt", [0.0, -1e-3, float("nan")])
def test_non_positive_dt_is_refused(paper_arm, dt):
    with pytest.raises(ismo.InvalidParameterError, match="dt"):
        IntegralSlidingModeObserver(paper_arm, ISMOGains.paper(), dt=dt)


@pytest.mark.parametrize(
    "field, value",
    [
        ("alpha_s", 0.0),
        ("rho_s", -1.0),
        ("eps_s", float("inf")),
        ("gamma1", (1.0, -2.0, 1.0)),
        ("gamma2", 0.0),
        ("delta_s", -0.1),
    ],
)
def test_bad_gains_are_refused(field, value):
    with pytest.raises(ismo.InvalidParameterError, match=field):
        ISMOGains.paper().replace(**{field: value})


def test_wrong_length_per_joint_gain_is_refused(paper_arm):
    gains = ISMOGains.paper().replace(gamma2=(175.0, 175.0))
    with pytest.raises(ismo.ShapeError, match="gamma2"):
        IntegralSlidingModeObserver(paper_arm, gains, dt=1e-3)


def test_update_before_reset_is_refused(paper_arm):
    obs = IntegralSlidingModeObserver(paper_arm, ISMOGains.paper(), dt=1e-3)
    with pytest.raises(ismo.ObserverStateError, match="reset"):
        obs.update(np.zeros(3), np.zeros(3))


def test_divergence_raises_with_the_step(paper_arm, run_1khz):
    # Explicit Euler with a much too large sample period blows up; it must say where.
    obs = IntegralSlidingModeObserver(
        paper_arm, ISMOGains.paper(), dt=2e-2, discretization="euler", divergence_threshold=1e3
    )
    with pytest.raises(ismo.ObserverDivergedError) as info:
        obs.estimate(run_1khz.q[::20], run_1khz.tau[::20], **PAPER_X0)
    assert info.value.step > 0
    assert "sample" in str(info.value)


def test_shrink_factor_solves_the_implicit_step():
    rng = np.random.default_rng(0)
    for _ in range(200):
        w = rng.normal(size=3) * rng.uniform(1e-6, 10)
        g, delta = rng.uniform(0, 5), rng.choice([0.0, rng.uniform(1e-4, 1)])
        x = shrink_factor(float(np.linalg.norm(w)), g, delta) * w
        nx = np.linalg.norm(x)
        if delta == 0.0 and nx == 0.0:
            assert np.linalg.norm(w) <= g + 1e-12
            continue
        np.testing.assert_allclose(x, w - g * x / (nx + delta), atol=1e-12 * (1 + np.abs(w).max()))


@pytest.mark.parametrize("kind", ["butterworth", "critically_damped"])
def test_second_order_extraction_filters(paper_arm, run_1khz, kind):
    obs = IntegralSlidingModeObserver(
        paper_arm, ISMOGains.paper(), dt=1e-3, extraction_filter=kind, filter_time_constant=2e-3
    )
    res = obs.estimate(run_1khz.q, run_1khz.tau, **PAPER_X0)
    # Unit DC gain: the slowly varying pulses are extracted without bias.
    rms = rms_error(res.t, res.tau_ext, run_1khz.tau_ext, start=0.1)
    assert np.all(rms < 0.01), rms
    # The backends' agreement on these filters: tests/test_step.py.


def test_unknown_extraction_filter_is_refused(paper_arm):
    with pytest.raises(ismo.InvalidParameterError, match="extraction_filter"):
        IntegralSlidingModeObserver(paper_arm, ISMOGains.paper(), 1e-3, extraction_filter="x")


# -- disturbance feedback (issue 15) ---------------------------------------------------------

PANDA_STATIC_Q = np.array([0.0, -0.5, 0.0, -2.0, 0.0, 1.5, 0.5])


def _static_panda(panda: ismo.Robot, n: int = 1500) -> tuple[np.ndarray, np.ndarray]:
    """The Panda at rest with 5 N m on every joint, balanced by τ = G − d_ext."""
    tau = panda.gravity(PANDA_STATIC_Q) - 5.0
    return np.tile(PANDA_STATIC_Q, (n, 1)), np.tile(tau, (n, 1))


def _static_bias(robot: ismo.Robot, gains: ISMOGains, q: np.ndarray, d_ext: np.ndarray):
    """e2 = −u1 with Γ2 u1 + ε_s u1/(‖u1‖+δ_u) = d + M⁻¹ C(q, e2) e2 (docs/theory.md)."""
    from scipy.optimize import fsolve

    m = robot.mass_matrix(q)
    d = np.linalg.solve(m, d_ext)

    def residual(e2: np.ndarray) -> np.ndarray:
        u1 = -e2
        y = gains.gamma2 * u1 + gains.eps_s * u1 / (np.linalg.norm(u1) + gains.delta_u)
        return y - d - np.linalg.solve(m, robot.coriolis_matrix(q, e2) @ e2)

    return fsolve(residual, -d / (gains.gamma2 + gains.eps_s / gains.delta_u), xtol=1e-13)


def test_static_bias_is_the_derived_fixed_point(panda):
    q, tau = _static_panda(panda)
    g = ISMOGains.paper()
    off = IntegralSlidingModeObserver(panda, g, 1e-3, disturbance_feedback=False)
    res = off.estimate(q, tau)
    want = _static_bias(panda, g, PANDA_STATIC_Q, np.full(7, 5.0))
    np.testing.assert_allclose(res.velocity[-1], want, rtol=1e-6, atol=1e-9)
    assert abs(want[6]) > 3.0  # −3.59 rad/s on joint 7: the bias is large
    # With feedback the injection balances only changes of d: no bias, d̂_ext exact.
    on = IntegralSlidingModeObserver(panda, g, 1e-3).estimate(q, tau)
    late = on.t >= 0.5
    assert np.abs(on.velocity[late]).max() < 1e-6
    np.testing.assert_allclose(on.tau_ext[-1], 5.0, atol=1e-6)


def test_static_bias_figures_of_the_docs_are_the_fixed_point(panda):
    # docs/theory.md quotes the bias on joints 5–7 for Table V and for the gains designed
    # for a 30 N contact at the hand; both are the derived fixed point (test above).
    from ismo.design.rule import design_gains

    designed = design_gains(panda, contact_force_bound=30.0, contact_frame="panda_hand", dt=1e-3)
    theory = " ".join((ROOT / "docs" / "theory.md").read_text(encoding="utf-8").split())
    quoted = []
    for g in (ISMOGains.paper(), designed):
        e2 = _static_bias(panda, g, PANDA_STATIC_Q, np.full(7, 5.0))[4:]
        quoted.append(", ".join(f"{x:.2f}" for x in e2[:2]) + f" and {e2[2]:.2f}")
    quoted = [q.replace("-", "−") for q in quoted]
    assert f"this gives {quoted[0]} rad/s on joints 5–7 with Table V gains" in theory
    assert f"and {quoted[1]} rad/s with the gains designed for a 30 N contact" in theory


def test_feedback_stability_limit_separates_stable_from_divergent():
    # One joint at rest, started 1e-6 rad/s off: inside every layer the loop is linear, so
    # just inside the limit the error dies out and just outside it grows without bound.
    from ismo.observers.bandwidth import calibration_joint
    from ismo.observers.ismo import feedback_stability_limit

    joint = calibration_joint()
    g = ISMOGains.paper()
    n = 3000
    for kind in ("butterworth", "critically_damped"):
        limit = feedback_stability_limit(g, 1e-3, kind)
        assert 2e-4 < limit < 2e-3, (kind, limit)
        peaks = {}
        for factor in (1.1, 0.9):
            obs = IntegralSlidingModeObserver(
                joint, g, 1e-3, extraction_filter=kind, filter_time_constant=factor * limit
            )
            res = obs.estimate(np.zeros((n, 1)), np.zeros((n, 1)), v0_hat=np.array([1e-6]))
            peaks[factor] = float(np.abs(res.velocity[-200:]).max())
        assert peaks[1.1] < 1e-9, (kind, peaks)
        assert peaks[0.9] > 1e-4, (kind, peaks)


K_DST = np.array([15.0, 18.0, 12.0])


@pytest.fixture(scope="module")
def arm_design(paper_arm):
    from ismo.design.bounds import compute_bounds

    bounds = compute_bounds(paper_arm, samples=64)
    return ismo.design_report(
        paper_arm, dt=1e-3, disturbance_bound=ismo.Box(K_DST), bounds=bounds, samples=64
    )


def _pulses(paper_arm, d_norm: float, duration: float, windows: tuple[tuple[float, float], ...]):
    """Section IV with d = M⁻¹ d_ext of norm ``d_norm`` [rad/s²] (along (1, −1, 1)/√3)
    inside ``windows``: a disturbance measured in the norm of the design bound d_O (15)."""
    import dataclasses

    unit = np.array([1.0, -1.0, 1.0]) / math.sqrt(3.0)

    def d_ext(t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        on = any(a < t <= b for a, b in windows)
        return paper_arm.mass_matrix(q) @ (d_norm * unit) if on else np.zeros(3)

    sc = paper_scenario("square", duration=duration, plant=paper_arm, onsets=())
    return dataclasses.replace(sc, disturbance=d_ext).run(substeps=2)


def test_out_of_bounds_flags_three_times_the_design_bound_within_20_ms(paper_arm, arm_design):
    run = _pulses(paper_arm, 3.0 * arm_design.d_max, 0.6, ((0.3, 0.5),))
    obs = IntegralSlidingModeObserver(paper_arm, arm_design.gains, 1e-3)
    res = obs.estimate(run.q, run.tau, v0_hat=run.velocity[0])
    flagged = (res.faults & ismo.Fault.OUT_OF_BOUNDS) != 0
    assert not flagged[res.t <= 0.3].any()
    first = float(res.t[flagged][0])
    assert first - 0.3 <= 0.02, first
    assert not res.valid[flagged].any()
    # The torque flag ends with the disturbance (after OUT_OF_BOUNDS_TIME of d̂ back inside
    # the set); but the push left the arm far faster than the design's velocity set, and an
    # estimate beyond it is never valid (ISMOGains.velocity_bound), so the flag stays
    # exactly where the velocity estimate is beyond it.
    late = res.t > 0.55
    fast = (np.abs(res.velocity) > np.asarray(arm_design.gains.velocity_bound)).any(axis=1)
    assert fast[late].all()
    np.testing.assert_array_equal(flagged[late], fast[late])
    torque_out = (np.abs(res.tau_ext) > np.asarray(arm_design.gains.torque_bound)).any(axis=1)
    assert not torque_out[late].any()


def test_out_of_bounds_never_flags_half_the_design_bound(paper_arm, arm_design):
    # Pulses of ½ d_O, on and off, in 6 s; the 60 s run is in tests/benchmarks/bench_sensors.py.
    windows = ((0.3, 1.3), (2.0, 2.5), (3.0, 4.5), (5.0, 5.2))
    run = _pulses(paper_arm, 0.5 * arm_design.d_max, 6.0, windows)
    # The injection's capacity (the d_O norm of (15)) alone: gains without the design
    # set's per-joint torque and velocity bounds.
    bare = arm_design.gains.replace(torque_bound=None, velocity_bound=None)
    obs = IntegralSlidingModeObserver(paper_arm, bare, 1e-3)
    res = obs.estimate(run.q, run.tau, v0_hat=run.velocity[0])
    assert not np.any(res.faults & ismo.Fault.OUT_OF_BOUNDS)
    # ½ d_O along (1, −1, 1) is M(q)·d: up to 127 N m on joint 1, far outside the box
    # K_DST the gains were designed for. With the bounds those samples are never valid,
    # and exactly they (and those beyond the velocity set) are flagged.
    full = IntegralSlidingModeObserver(paper_arm, arm_design.gains, 1e-3)
    res = full.estimate(run.q, run.tau, v0_hat=run.velocity[0])
    g = arm_design.gains
    outside = (np.abs(res.tau_ext) > np.asarray(g.torque_bound)).any(axis=1) | (
        np.abs(res.velocity) > np.asarray(g.velocity_bound)
    ).any(axis=1)
    assert outside.any()
    np.testing.assert_array_equal((res.faults & ismo.Fault.OUT_OF_BOUNDS) != 0, outside)


def test_output_filter_is_a_first_order_low_pass_of_the_extraction():
    # On a unit joint (M = 1) d̂_ext is d̂ itself: the output stage must be exactly the
    # held-input first-order filter of the estimate without it, and leave x̂2 alone.
    from ismo.observers.bandwidth import calibration_joint
    from ismo.observers.filters import FirstOrderLowPass, filter_samples

    joint = calibration_joint()
    n = 400
    t = 1e-3 * np.arange(n)
    q = (0.5 * np.where(t > 0.1, (t - 0.1) ** 2, 0.0))[:, None]
    plain = IntegralSlidingModeObserver(joint, ISMOGains.paper(), 1e-3).estimate(q, 0 * q)
    obs = IntegralSlidingModeObserver(
        joint, ISMOGains.paper(), 1e-3, output_filter_time_constant=4e-3
    )
    res = obs.estimate(q, 0 * q)
    want = filter_samples(FirstOrderLowPass(4e-3, 1e-3, 1), plain.tau_ext)
    np.testing.assert_allclose(res.tau_ext, want, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(res.velocity, plain.velocity)
    # With delay= from 7.5 ms on the output stage takes 0.35 of the delay.
    assert IntegralSlidingModeObserver(
        joint, ISMOGains.paper(), 1e-3, delay=0.01
    ).output_filter_time_constant == pytest.approx(3.5e-3)


def test_a_measured_velocity_enters_the_model_terms(paper_arm, run_1khz):
    # The model's Ĉ(q, v)v (and F̂(v)) at the measured velocity instead of x̂2: the
    # estimate changes, and with the true velocity it is no worse.
    gains = ismo.ISMOGains.paper()
    obs = ismo.IntegralSlidingModeObserver(paper_arm, gains, dt=run_1khz.dt)
    plain = obs.estimate(run_1khz.q, run_1khz.tau)
    given = obs.estimate(run_1khz.q, run_1khz.tau, v=run_1khz.velocity)
    m = run_1khz.t >= 0.1
    assert not np.array_equal(plain.tau_ext, given.tau_ext)
    e_plain = np.sqrt(np.mean((plain.tau_ext[m] - run_1khz.tau_ext[m]) ** 2))
    e_given = np.sqrt(np.mean((given.tau_ext[m] - run_1khz.tau_ext[m]) ** 2))
    assert e_given <= 1.05 * e_plain
    # The streaming path takes it the same way.
    obs.reset(run_1khz.q[0])
    for k in range(50):
        step = obs.update(run_1khz.q[k], run_1khz.tau[k], v=run_1khz.velocity[k])
    np.testing.assert_array_equal(step.tau_ext, given.tau_ext[49])
