"""Tests of ismo.sim.simulation: the RK4 plant under a sampled, zero-order-hold controller.

The paper arm moves in the horizontal plane (G = 0) without friction, so with no torque its
kinetic energy ½ q̇ᵀM(q)q̇ is conserved, and because joint 1 sits at the base, M(q) does not
depend on q1: the generalized momentum p1 = (M(q) q̇)_1 obeys dp1/dt = τ1 + d_ext,1 exactly
(Lagrange's equation of a cyclic coordinate). These two facts give reference values that
do not come from the integrator under test.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from ismo import Robot
from ismo.errors import (
    InvalidParameterError,
    NonFiniteError,
    ObserverDivergedError,
    ShapeError,
)
from ismo.model.friction import Friction
from ismo.sim.simulation import SimulationResult, simulate

Q0 = np.array([0.3, -0.5, 0.8])
V0 = np.array([1.0, -1.5, 2.0])


def _zero(t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.zeros(3)


def _energy(robot: Robot, q: np.ndarray, v: np.ndarray) -> float:
    return 0.5 * float(v @ robot.mass_matrix(q) @ v)


def _base_momentum(robot: Robot, run: SimulationResult) -> np.ndarray:
    return np.array(
        [(robot.mass_matrix(q) @ v)[0] for q, v in zip(run.q, run.velocity, strict=True)]
    )


# ------------------------------------------------------------------ physics of the plant
def test_zero_torque_conserves_kinetic_energy_and_base_momentum(paper_arm):
    run = simulate(paper_arm, _zero, q0=Q0, v0=V0, duration=1.0, dt=1e-3, substeps=10)
    energy = np.array([_energy(paper_arm, q, v) for q, v in zip(run.q, run.velocity, strict=True)])
    assert np.ptp(run.q, axis=0).min() > 0.5  # every joint swung through a large motion
    assert np.abs(energy - energy[0]).max() <= 1e-10 * energy[0]
    p1 = _base_momentum(paper_arm, run)
    assert np.abs(p1 - p1[0]).max() <= 1e-10 * abs(p1[0])


def test_mass_matrix_does_not_depend_on_the_base_joint(paper_arm, rng):
    # The premise of the momentum checks in this file: q1 is a cyclic coordinate.
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, 3)
        shifted = q + np.array([rng.uniform(-np.pi, np.pi), 0.0, 0.0])
        np.testing.assert_allclose(
            paper_arm.mass_matrix(shifted), paper_arm.mass_matrix(q), atol=1e-12
        )


def test_rk4_error_is_fourth_order_in_the_internal_step(paper_arm):
    dt, duration = 0.02, 0.5
    ref = simulate(paper_arm, _zero, q0=Q0, v0=V0, duration=duration, dt=dt, substeps=64)
    errors = []
    for substeps in (1, 2, 4):
        run = simulate(paper_arm, _zero, q0=Q0, v0=V0, duration=duration, dt=dt, substeps=substeps)
        errors.append(max(np.abs(run.q - ref.q).max(), np.abs(run.velocity - ref.velocity).max()))
    orders = [math.log2(errors[i] / errors[i + 1]) for i in range(2)]
    assert all(3.6 <= p <= 4.4 for p in orders), (errors, orders)


def test_viscous_friction_of_the_plant_dissipates_its_power(rng):
    # dE/dt = τ·q̇ − q̇ᵀ B q̇ with τ = 0: E(t) − E(0) = −∫ q̇ᵀ B q̇ dt.
    b = rng.uniform(0.05, 0.2, 3)
    robot = Robot.paper_arm(friction=Friction(viscous=b, coulomb=np.zeros(3)))
    run = simulate(robot, _zero, q0=Q0, v0=V0, duration=0.5, dt=1e-3, substeps=5)
    energy = np.array([_energy(robot, q, v) for q, v in zip(run.q, run.velocity, strict=True)])
    power = np.einsum("kj,j,kj->k", run.velocity, b, run.velocity)
    dissipated = np.concatenate(([0.0], np.cumsum(0.5 * (power[1:] + power[:-1]) * run.dt)))
    assert energy[-1] < 0.9 * energy[0]  # friction did take a visible share
    np.testing.assert_allclose(energy - energy[0], -dissipated, atol=1e-5 * energy[0])


# ------------------------------------------------------------------ sampling and hold
def test_result_shapes_and_uniform_sample_times(paper_arm):
    duration, dt = 0.0237, 1e-3
    n = round(duration / dt) + 1  # 25 samples, as documented
    q0 = Q0.copy()
    run = simulate(paper_arm, _zero, q0=q0, v0=V0, duration=duration, dt=dt, substeps=2)
    assert isinstance(run, SimulationResult)
    assert run.t.shape == (n,)
    for arr in (run.q, run.velocity, run.tau, run.tau_ext):
        assert arr.shape == (n, 3)
    np.testing.assert_allclose(run.t, dt * np.arange(n), rtol=0, atol=1e-15)
    np.testing.assert_allclose(np.diff(run.t), dt, rtol=1e-12)
    assert run.dt == dt
    np.testing.assert_array_equal(run.q[0], Q0)
    np.testing.assert_array_equal(run.velocity[0], V0)
    np.testing.assert_array_equal(q0, Q0)  # the caller's array is not touched
    assert not run.tau_ext.any()  # no disturbance given: d_ext = 0


def test_a_duration_below_half_a_sample_gives_one_sample(paper_arm):
    calls = []

    def ctrl(t, q, v):
        calls.append(t)
        return np.zeros(3)

    run = simulate(paper_arm, ctrl, q0=Q0, v0=V0, duration=0.4e-3, dt=1e-3)
    assert run.t.shape == (1,) and run.q.shape == (1, 3)
    assert calls == [0.0]


def test_controller_is_called_once_per_sample_on_the_true_state(paper_arm, rng):
    gain = rng.uniform(1.0, 3.0, 3)
    seen: list[tuple[float, np.ndarray, np.ndarray, np.ndarray]] = []

    def ctrl(t, q, v):
        tau = -gain * v + np.array([math.sin(7.0 * t), 0.5, -0.25])
        seen.append((t, q.copy(), v.copy(), tau))
        return tau

    run = simulate(paper_arm, ctrl, q0=Q0, v0=V0, duration=0.05, dt=1e-3, substeps=7)
    assert len(seen) == len(run.t)  # not once per RK4 stage or substep
    np.testing.assert_allclose([s[0] for s in seen], run.t, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(np.array([s[1] for s in seen]), run.q)
    np.testing.assert_array_equal(np.array([s[2] for s in seen]), run.velocity)
    np.testing.assert_array_equal(np.array([s[3] for s in seen]), run.tau)


def test_torque_is_held_over_the_sample_interval(paper_arm):
    # τ1 = c sin(w t_k) held over [t_k, t_k+1): p1(t_k) − p1(0) = dt Σ_{i<k} τ1(t_i),
    # which differs visibly from the continuous integral c (1 − cos w t)/w.
    c, w, dt = 2.0, 20.0, 1e-2

    def ctrl(t, q, v):
        return np.array([c * math.sin(w * t), 0.0, 0.0])

    run = simulate(paper_arm, ctrl, q0=Q0, v0=V0, duration=0.5, dt=dt, substeps=10)
    p1 = _base_momentum(paper_arm, run)
    held = dt * np.concatenate(([0.0], np.cumsum(run.tau[:-1, 0])))
    continuous = c * (1.0 - np.cos(w * run.t)) / w
    np.testing.assert_allclose(p1 - p1[0], held, atol=1e-8)
    assert np.abs(continuous - held).max() > 1e-3  # the check can tell the two apart


def test_disturbance_switching_inside_a_sample_is_resolved_at_the_fine_step(paper_arm):
    # d_ext,1 = D from t_on = 1.37 dt: p1(T) = D (T − t_on). A disturbance sampled only at
    # t_k would be off by D (2 dt − t_on) = 63 % of a sample, i.e. 6.3 fine steps.
    big_d, dt, substeps, t_on = 3.0, 1e-2, 10, 0.0137
    h = dt / substeps

    def push(t, q, v):
        return np.array([big_d if t >= t_on else 0.0, 0.0, 0.0])

    run = simulate(
        paper_arm,
        _zero,
        q0=Q0,
        v0=np.zeros(3),
        duration=0.1,
        dt=dt,
        disturbance=push,
        substeps=substeps,
    )
    p1 = _base_momentum(paper_arm, run)
    expected = big_d * np.maximum(run.t - t_on, 0.0)
    assert np.abs(p1 - expected).max() <= big_d * h
    np.testing.assert_array_equal(run.tau_ext[:, 0], np.where(run.t >= t_on, big_d, 0.0))
    assert not run.tau_ext[:, 1:].any()


# ------------------------------------------------------------------ errors
@pytest.mark.parametrize(
    ("changes", "error", "fragment"),
    [
        ({"dt": 0.0}, InvalidParameterError, "'dt'"),
        ({"dt": -1e-3}, InvalidParameterError, "'dt'"),
        ({"dt": math.nan}, InvalidParameterError, "'dt'"),
        ({"dt": "1e-3"}, InvalidParameterError, "'dt'"),
        ({"duration": 0.0}, InvalidParameterError, "'duration'"),
        ({"duration": math.inf}, InvalidParameterError, "'duration'"),
        ({"substeps": 0}, InvalidParameterError, "substeps"),
        ({"substeps": -2}, InvalidParameterError, "substeps"),
        ({"substeps": 1.5}, InvalidParameterError, "substeps"),
        ({"substeps": "2"}, InvalidParameterError, "substeps"),
        ({"q0": np.zeros(2)}, ShapeError, "q0"),
        ({"v0": np.zeros((3, 1))}, ShapeError, "v0"),
        ({"v0": [math.nan, 0.0, 0.0]}, NonFiniteError, "v0"),
    ],
)
def test_bad_arguments_are_refused(paper_arm, changes, error, fragment):
    args = {"q0": Q0, "v0": V0, "duration": 0.01, "dt": 1e-3, **changes}
    with pytest.raises(error, match=fragment):
        simulate(paper_arm, _zero, **args)


@pytest.mark.parametrize(
    ("output", "error"),
    [(np.zeros(2), ShapeError), (np.array([0.0, math.inf, 0.0]), NonFiniteError)],
)
def test_bad_controller_output_is_refused(paper_arm, output, error):
    with pytest.raises(error, match="controller output"):
        simulate(paper_arm, lambda t, q, v: output, q0=Q0, v0=V0, duration=0.01, dt=1e-3)


def test_non_finite_state_raises_diverged_with_the_sample_index(paper_arm):
    dt, t_bad = 1e-3, 4.3e-3  # NaN from inside the interval [t_4, t_5)

    def bad(t, q, v):
        return np.full(3, math.nan) if t > t_bad else np.zeros(3)

    with pytest.raises(ObserverDivergedError, match="diverged") as info:
        simulate(paper_arm, _zero, q0=Q0, v0=V0, duration=0.02, dt=dt, disturbance=bad)
    assert info.value.step == math.floor(t_bad / dt)


def test_unstable_controller_raises_diverged(paper_arm):
    # Cubic positive feedback blows up in finite time.
    with pytest.raises(ObserverDivergedError) as info:
        simulate(
            paper_arm,
            lambda t, q, v: 1e4 * q**3,
            q0=np.ones(3),
            v0=np.zeros(3),
            duration=2.0,
            dt=1e-3,
            substeps=1,
        )
    assert 0 <= info.value.step < 2000


@pytest.mark.parametrize("substeps", [math.nan, math.inf])
def test_non_finite_substeps_is_an_invalid_parameter(paper_arm, substeps):
    with pytest.raises(InvalidParameterError, match="substeps"):
        simulate(paper_arm, _zero, q0=Q0, v0=V0, duration=0.01, dt=1e-3, substeps=substeps)


def test_integral_float_substeps_is_accepted_and_a_bool_is_not(paper_arm):
    args = {"q0": Q0, "v0": V0, "duration": 0.01, "dt": 1e-3}
    run = simulate(paper_arm, _zero, substeps=2.0, **args)
    np.testing.assert_array_equal(run.q, simulate(paper_arm, _zero, substeps=2, **args).q)
    for bad in (True, 2.5, "2"):
        with pytest.raises(InvalidParameterError, match="substeps"):
            simulate(paper_arm, _zero, substeps=bad, **args)


def test_torques_beyond_the_effort_limits_are_reported_once(paper_arm, recwarn) -> None:
    from ismo.sim.simulation import EffortLimitWarning

    limit = paper_arm.effort_limits  # 60 N m per joint

    def push_hard(t, q, v):
        return np.array([1.5 * limit[0] if t < 0.05 else 0.0, 0.0, 0.0])

    warnings.simplefilter("always")
    simulate(paper_arm, push_hard, q0=np.zeros(3), v0=np.zeros(3), duration=0.2, dt=1e-3)
    (w,) = [w for w in recwarn if issubclass(w.category, EffortLimitWarning)]
    msg = str(w.message)
    # Samples 0..49 of 201 exceed the limit, joint1 at 1.5× its 60 N m.
    assert f"{100 * 50 / 201:.3g} % of the samples" in msg
    assert "joint1, 1.5× its limit of 60" in msg and "SATURATION" in msg
    recwarn.clear()
    simulate(
        paper_arm,
        lambda t, q, v: np.zeros(3),
        q0=np.zeros(3),
        v0=np.zeros(3),
        duration=0.05,
        dt=1e-3,
    )
    assert not [w for w in recwarn if issubclass(w.category, EffortLimitWarning)]


def test_velocity_is_the_name_and_v_a_deprecated_alias(paper_arm) -> None:
    run = simulate(paper_arm, _zero, q0=Q0, v0=V0, duration=0.01, dt=1e-3)
    assert run.velocity.shape == run.q.shape  # the name ObserverResult uses
    with pytest.warns(DeprecationWarning, match=r"SimulationResult\.v .*\.velocity"):
        assert run.v is run.velocity


def test_a_pinocchio_q0_names_from_pinocchio() -> None:
    from ismo import ShapeError

    cont = Robot.from_example_robot_data("double_pendulum_continuous")  # nq 4, nv 2
    with pytest.raises(ShapeError, match="from_pinocchio"):
        simulate(
            cont,
            lambda t, q, v: np.zeros(2),
            q0=cont.to_pinocchio([0.1, 0.2]),
            v0=np.zeros(2),
            duration=0.01,
            dt=1e-3,
        )
