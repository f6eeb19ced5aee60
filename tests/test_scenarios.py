"""Tests of ismo.sim.scenarios: waveforms (52)/(54)–(56), the Section IV run, PD (51), mismatch."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ismo import Robot
from ismo.errors import InvalidParameterError
from ismo.model.friction import Friction
from ismo.sim.scenarios import (
    PANDA_COULOMB,
    PANDA_K_DST,
    PANDA_K_POS,
    PANDA_Q_HOME,
    PANDA_VISCOUS,
    PAPER_K_DST,
    PAPER_K_POS,
    Scenario,
    computed_torque_pd,
    panda_scenario,
    paper_reference,
    paper_scenario,
    pulse_disturbance,
    scaled_inertia,
    waveform,
)
from ismo.sim.simulation import simulate


def _pulse(kind: str, tau: np.ndarray) -> np.ndarray:
    """(54)–(56) written out independently: a 2 s unit pulse, zero outside (0, 2]."""
    tau = np.asarray(tau, dtype=float)
    inside = (tau > 0.0) & (tau <= 2.0)
    shape = {
        "sin": np.sin(0.5 * np.pi * tau),
        "square": np.ones_like(tau),
        "triangle": 1.0 - np.abs(tau - 1.0),
    }[kind]
    return np.where(inside, shape, 0.0)


# ------------------------------------------------------------------ waveforms
@pytest.mark.parametrize(
    ("kind", "tau", "expected"),
    [
        ("sin", 0.5, math.sqrt(0.5)),
        ("sin", 1.0, 1.0),  # peak in the middle of the pulse
        ("sin", 1.5, math.sqrt(0.5)),
        ("square", 1e-9, 1.0),
        ("square", 1.3, 1.0),
        ("square", 2.0, 1.0),  # the window is closed on the right
        ("triangle", 0.25, 0.25),
        ("triangle", 1.0, 1.0),  # peak in the middle
        ("triangle", 1.75, 0.25),
        ("triangle", 2.0, 0.0),
    ],
)
def test_waveform_values(kind, tau, expected):
    assert waveform(kind, tau) == pytest.approx(expected, abs=1e-15)


@pytest.mark.parametrize("kind", ["sin", "square", "triangle"])
@pytest.mark.parametrize("tau", [-1.0, -1e-12, 0.0, 2.0 + 1e-9, 3.0, 100.0])
def test_waveform_is_zero_outside_its_window(kind, tau):
    assert waveform(kind, tau) == 0.0


@pytest.mark.parametrize("kind", ["sin", "triangle"])
def test_continuous_waveforms_vanish_at_both_ends(kind):
    assert abs(waveform(kind, 1e-9)) < 1e-8
    assert abs(waveform(kind, 2.0)) < 1e-12


def test_unknown_waveform_is_refused():
    with pytest.raises(InvalidParameterError, match="'saw'.*sin"):
        waveform("saw", 1.0)
    with pytest.raises(InvalidParameterError, match="'saw'"):
        pulse_disturbance("saw", PAPER_K_DST, (0.5,))  # refused when built, not when called


def test_unknown_waveform_is_refused_at_any_time():
    with pytest.raises(InvalidParameterError):
        waveform("saw", 3.0)


@pytest.mark.parametrize("kind", ["sin", "square", "triangle"])
def test_pulse_disturbance_is_the_sum_of_scaled_pulses(kind, rng):
    k = rng.uniform(1.0, 20.0, 3)
    onsets = (0.5, 1.7, 4.0)  # the first two overlap on (1.7, 2.5]
    d = pulse_disturbance(kind, k, onsets)
    for t in rng.uniform(-1.0, 7.0, 200):
        expected = sum(_pulse(kind, t - t0) for t0 in onsets) * k
        out = d(float(t), np.zeros(3), np.zeros(3))
        assert out.shape == (3,)
        np.testing.assert_allclose(out, expected, rtol=1e-12, atol=1e-12)
    # In the overlap two square pulses add up.
    if kind == "square":
        np.testing.assert_allclose(d(2.0, np.zeros(3), np.zeros(3)), 2.0 * k)


def test_pulse_disturbance_copies_its_arguments():
    k = np.array([1.0, 2.0, 3.0])
    onsets = [0.0]
    d = pulse_disturbance("square", k, onsets)
    k[:] = 100.0
    onsets.append(0.5)
    np.testing.assert_array_equal(d(1.0, np.zeros(3), np.zeros(3)), [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(d(2.2, np.zeros(3), np.zeros(3)), np.zeros(3))


def test_section4_disturbance_is_52_with_its_corrections():
    # (52): 0 on [0, 0.5], k sin(π/2 (t − 0.5)) on (0.5, 2.5], 0 on (2.5, 4],
    # k sin(π/2 (t − 4)) on (4, 6] (docs/theory.md, corrections to the paper).
    s = paper_scenario()
    assert s.disturbance_windows == ((0.5, 2.5), (4.0, 6.0))
    for t in np.linspace(0.0, 6.0, 1201):
        if 0.5 < t <= 2.5:
            expected = math.sin(0.5 * math.pi * (t - 0.5)) * PAPER_K_DST
        elif 4.0 < t <= 6.0:
            expected = math.sin(0.5 * math.pi * (t - 4.0)) * PAPER_K_DST
        else:
            expected = np.zeros(3)
        np.testing.assert_allclose(
            s.disturbance(float(t), s.q0, s.v0), expected, rtol=1e-12, atol=1e-12
        )
    np.testing.assert_allclose(s.disturbance(1.5, s.q0, s.v0), PAPER_K_DST)  # the peak is k_dst


# ------------------------------------------------------------------ reference and control
def test_paper_reference_derivatives_match_finite_differences(rng):
    h = 1e-5
    for t in rng.uniform(0.0, 6.0, 10):
        q, v, a = paper_reference(float(t))
        qp, vp, _ = paper_reference(float(t) + h)
        qm, vm, _ = paper_reference(float(t) - h)
        np.testing.assert_allclose(v, (qp - qm) / (2 * h), atol=1e-9)
        np.testing.assert_allclose(a, (vp - vm) / (2 * h), atol=1e-8)
        np.testing.assert_allclose(a, (qp - 2 * q + qm) / h**2, atol=1e-4)
        # q_d = (1 + sin(·)) k_pos stays within [0, 2 k_pos].
        assert np.all(q >= 0.0) and np.all(q <= 2.0 * PAPER_K_POS)


def test_paper_scenario_starts_on_the_reference():
    # q_d(0) = (1 − 1/2) k_pos exactly; q̇_d(0) = (π/3)(√3/2) k_pos, which Section IV
    # prints rounded to two decimals as q̇(0) = [0.45, 0.73, 0.18].
    s = paper_scenario()
    qd, vd, _ = paper_reference(0.0)
    np.testing.assert_allclose(s.q0, qd, rtol=1e-15)
    np.testing.assert_allclose(s.q0, 0.5 * PAPER_K_POS, rtol=1e-15)
    np.testing.assert_allclose(s.v0, vd, atol=0.005)
    np.testing.assert_allclose(vd, math.pi / 3 * math.sqrt(3) / 2 * PAPER_K_POS, rtol=1e-12)


@pytest.mark.parametrize("friction", [False, True])
def test_computed_torque_pd_is_inverse_dynamics_of_the_pd_acceleration(friction, rng):
    robot = Robot.paper_arm(
        friction=Friction(viscous=[0.2, 0.1, 0.05], coulomb=[0.3, 0.2, 0.1]) if friction else None
    )
    kp = rng.uniform(50.0, 300.0, 3)
    kd = 12.0
    ctrl = computed_torque_pd(robot, paper_reference, kp, kd)
    for _ in range(5):
        t = float(rng.uniform(0.0, 6.0))
        q, v = rng.uniform(-2.0, 2.0, 3), rng.uniform(-2.0, 2.0, 3)
        qd, vd, ad = paper_reference(t)
        a = ad + kd * (vd - v) + kp * (qd - q)
        np.testing.assert_allclose(ctrl(t, q, v), robot.inverse_dynamics(q, v, a), atol=1e-10)


def _pd_tracking_deviation(robot: Robot, dt: float) -> tuple[float, np.ndarray, float]:
    """Run (51) on its own model from an offset start; compare e with ë + 36ė + 200e = 0."""
    ctrl = computed_torque_pd(robot, paper_reference, 200.0, 36.0)
    e0 = np.array([0.1, -0.1, 0.05])
    qd0, vd0, _ = paper_reference(0.0)
    run = simulate(robot, ctrl, q0=qd0 - e0, v0=vd0, duration=1.0, dt=dt, substeps=4)
    e = np.array([paper_reference(t)[0] for t in run.t]) - run.q
    # s² + 36 s + 200 = 0; e(0) = e0, ė(0) = 0.
    l1, l2 = -18.0 + math.sqrt(124.0), -18.0 - math.sqrt(124.0)
    exact = np.outer(np.exp(l1 * run.t), e0 * -l2 / (l1 - l2)) + np.outer(
        np.exp(l2 * run.t), e0 * l1 / (l1 - l2)
    )
    return float(np.abs(e - exact).max()), e, float(np.abs(e0).max())


def test_computed_torque_pd_on_the_exact_model_gives_the_linear_error_dynamics(paper_arm):
    dev_1ms, e, e0 = _pd_tracking_deviation(paper_arm, 1e-3)
    dev_half, _, _ = _pd_tracking_deviation(paper_arm, 5e-4)
    assert np.abs(e[-1]).max() < 0.01 * e0  # decays like exp(−6.9 t)
    assert np.all(np.diff(np.abs(e[:, 0])) <= 1e-9)  # overdamped: monotone decay
    assert dev_1ms < 0.01 * e0  # the sampled loop is close to the continuous one
    assert 1.6 < dev_1ms / dev_half < 2.4  # and the zero-order hold costs O(dt)


# ------------------------------------------------------------------ model mismatch
@pytest.mark.parametrize("factor", [0.9, 1.1, 2.5])
def test_scaled_inertia_scales_the_dynamics(paper_arm, factor, rng):
    scaled = scaled_inertia(paper_arm, factor)
    for _ in range(5):
        q, v = rng.uniform(-np.pi, np.pi, 3), rng.uniform(-2.0, 2.0, 3)
        np.testing.assert_allclose(
            scaled.mass_matrix(q), factor * paper_arm.mass_matrix(q), rtol=1e-12, atol=1e-14
        )
        # C(q, q̇) is linear in the inertial parameters too (G = 0, no friction here).
        np.testing.assert_allclose(
            scaled.nonlinear_effects(q, v),
            factor * paper_arm.nonlinear_effects(q, v),
            rtol=1e-12,
            atol=1e-14,
        )
    for body, ref in zip(scaled.model.inertias, paper_arm.model.inertias, strict=True):
        np.testing.assert_allclose(body.lever, ref.lever, atol=1e-15)  # centre of mass kept
    assert f"x{factor:g}" in scaled.source


def test_scaled_inertia_leaves_the_original_robot_alone(paper_arm, rng):
    masses = [float(b.mass) for b in paper_arm.model.inertias]
    scaled_inertia(paper_arm, 1.5)
    fresh = Robot.paper_arm()
    assert [float(b.mass) for b in paper_arm.model.inertias] == masses
    assert scaled_inertia(paper_arm, 1.5).model is not paper_arm.model
    for _ in range(3):
        q = rng.uniform(-np.pi, np.pi, 3)
        np.testing.assert_array_equal(paper_arm.mass_matrix(q), fresh.mass_matrix(q))


def test_scaled_inertia_keeps_limits_and_friction():
    friction = Friction(viscous=[0.2, 0.1, 0.05], coulomb=[0.3, 0.2, 0.1])
    robot = Robot.paper_arm(friction=friction)
    scaled = scaled_inertia(robot, 0.9)
    assert scaled.friction == friction
    for name in ("lower", "upper", "velocity", "effort"):
        np.testing.assert_array_equal(
            getattr(scaled.joint_limits, name), getattr(robot.joint_limits, name)
        )
    assert scaled.joint_names == robot.joint_names


@pytest.mark.parametrize("factor", [0.0, -1.1, math.nan, math.inf, "1.1"])
def test_scaled_inertia_refuses_a_bad_factor(paper_arm, factor):
    with pytest.raises(InvalidParameterError, match="factor"):
        scaled_inertia(paper_arm, factor)


# ------------------------------------------------------------------ scenarios
def test_paper_scenario_run_shapes_and_recorded_disturbance():
    dt = 2e-3
    s = paper_scenario("triangle", dt=dt, duration=1.0, onsets=(0.3,))
    assert s.name == "paper-triangle"
    assert s.disturbance_windows == ((0.3, 2.3),)
    run = s.run(substeps=2)
    n = round(1.0 / dt) + 1
    assert run.t.shape == (n,) and run.dt == dt
    for arr in (run.q, run.velocity, run.tau, run.tau_ext):
        assert arr.shape == (n, 3)
    np.testing.assert_array_equal(run.q[0], s.q0)
    np.testing.assert_array_equal(run.velocity[0], s.v0)
    expected = np.outer(_pulse("triangle", run.t - 0.3), PAPER_K_DST)
    np.testing.assert_allclose(run.tau_ext, expected, rtol=1e-12, atol=1e-12)
    # The disturbance is non-zero only inside its window.
    outside = ~((run.t > 0.3) & (run.t <= 2.3))
    assert not run.tau_ext[outside].any() and np.all(run.tau_ext[~outside] > 0.0)


def test_scenario_run_is_simulate_with_its_fields():
    s = paper_scenario("square", dt=1e-3, duration=0.05, onsets=(0.02,))
    run = s.run(substeps=3)
    ref = simulate(
        s.plant,
        s.controller,
        q0=s.q0,
        v0=s.v0,
        duration=s.duration,
        dt=s.dt,
        disturbance=s.disturbance,
        substeps=3,
    )
    for name in ("t", "q", "velocity", "tau", "tau_ext"):
        np.testing.assert_array_equal(getattr(run, name), getattr(ref, name))
    coarse = s.run(substeps=1)
    assert np.abs(coarse.q - run.q).max() > 0.0  # substeps is passed on


def test_paper_scenario_takes_a_plant_and_refuses_unknown_kinds(paper_arm):
    heavy = scaled_inertia(paper_arm, 1.1)
    s = paper_scenario(plant=heavy)
    assert s.plant is heavy
    assert isinstance(s, Scenario)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.dt = 2e-3  # type: ignore[misc]
    with pytest.raises(InvalidParameterError, match="'zigzag'"):
        paper_scenario("zigzag")


def test_panda_scenario_plant_friction_and_nominal_controller():
    s = panda_scenario("sin", duration=0.05)
    assert s.name == "panda-sin"
    assert s.disturbance_windows == ((1.0, 3.0),)
    np.testing.assert_array_equal(s.plant.friction.viscous, PANDA_VISCOUS)
    np.testing.assert_array_equal(s.plant.friction.coulomb, PANDA_COULOMB)
    # The run starts on q_d(t) = q_home + k_pos sin(π/2 t): q_d(0), q̇_d(0) = π/2 k_pos.
    np.testing.assert_array_equal(s.q0, PANDA_Q_HOME)
    np.testing.assert_allclose(s.v0, 0.5 * math.pi * PANDA_K_POS, rtol=1e-15)
    # On the reference the PD terms vanish: τ = M q̈_d + C q̇ + G of the FRICTIONLESS model.
    nominal = s.plant.with_friction(None)
    t = 0.3
    w = 0.5 * math.pi
    q = PANDA_Q_HOME + math.sin(w * t) * PANDA_K_POS
    v = w * math.cos(w * t) * PANDA_K_POS
    a = -w * w * math.sin(w * t) * PANDA_K_POS
    tau = s.controller(t, q, v)
    np.testing.assert_allclose(tau, nominal.inverse_dynamics(q, v, a), atol=1e-9)
    assert np.abs(tau - s.plant.inverse_dynamics(q, v, a)).max() > 0.1  # friction is left out
    np.testing.assert_allclose(s.disturbance(2.0, q, v), PANDA_K_DST)  # sin peak at onset + 1


def test_panda_scenario_without_friction():
    s = panda_scenario("square", friction=False)
    assert s.name == "panda-square-nofriction"
    assert s.plant.friction.is_zero
