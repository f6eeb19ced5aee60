"""Tests of the dynamics workspace returned by Robot.dynamics()."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from conftest import random_state
from ismo import Robot
from ismo.model.dynamics import Dynamics, symmetric_crba


@pytest.fixture(scope="module")
def continuous_robot() -> Robot:
    return Robot.from_example_robot_data("double_pendulum_continuous")


def test_workspace_owns_its_data_and_shares_the_model(panda: Robot) -> None:
    a, b = panda.dynamics(), panda.dynamics()
    assert isinstance(a, Dynamics)
    assert a.model is panda.model
    assert a.data is not b.data
    assert a.data is not panda.data


@pytest.mark.parametrize("name", ["paper_arm", "panda", "continuous_robot"])
def test_workspace_agrees_with_pinocchio_and_the_robot(
    name: str, request: pytest.FixtureRequest, rng: np.random.Generator
) -> None:
    robot: Robot = request.getfixturevalue(name)
    dyn = robot.dynamics()
    model, data = robot.model, robot.model.createData()
    for _ in range(3):
        q, v = random_state(robot, rng)
        a = rng.normal(size=robot.nv)
        tau = rng.normal(size=robot.nv)
        qp = robot.to_pinocchio(q)
        m = dyn.mass_matrix(q)
        assert np.array_equal(m, m.T)
        assert np.array_equal(np.triu(m), np.triu(pin.crba(model, data, qp)))
        bias = pin.computeGeneralizedGravity(model, data, qp)
        rnea_a = pin.rnea(model, data, qp, np.zeros(robot.nv), a) - bias
        np.testing.assert_allclose(m @ a, rnea_a, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(dyn.mass_times(q, a), m @ a, rtol=1e-10, atol=1e-10)
        assert np.array_equal(dyn.gravity(q), robot.gravity(q))
        assert np.array_equal(dyn.coriolis_matrix(q, v), robot.coriolis_matrix(q, v))
        assert np.array_equal(dyn.nonlinear_effects(q, v), robot.nonlinear_effects(q, v))
        assert np.array_equal(dyn.inverse_dynamics(q, v, a), robot.inverse_dynamics(q, v, a))
        acc = dyn.forward_dynamics(q, v, tau)
        assert np.array_equal(acc, robot.forward_dynamics(q, v, tau))
        np.testing.assert_allclose(dyn.inverse_dynamics(q, v, acc), tau, atol=1e-8)
        assert np.array_equal(dyn.configuration(q), qp)


def test_friction_enters_forward_and_inverse_dynamics(paper_arm: Robot) -> None:
    from ismo import Friction

    robot = paper_arm.with_friction(Friction([1.0, 2.0, 3.0], [0.5, 0.5, 0.5]))
    dyn = robot.dynamics()
    q, v = np.array([0.1, -0.2, 0.3]), np.array([1.0, -1.0, 0.5])
    a = np.array([0.3, 0.2, 0.1])
    bare = paper_arm.dynamics()
    np.testing.assert_allclose(
        dyn.inverse_dynamics(q, v, a), bare.inverse_dynamics(q, v, a) + robot.friction(v)
    )
    np.testing.assert_allclose(
        dyn.forward_dynamics(q, v, dyn.inverse_dynamics(q, v, a)), a, atol=1e-12
    )
    assert np.array_equal(dyn.friction_torque(v), robot.friction(v))
    assert np.array_equal(bare.friction_torque(v), np.zeros(3))


def test_symmetric_crba_mirrors_the_upper_triangle(panda: Robot, rng: np.random.Generator) -> None:
    q, _ = random_state(panda, rng)
    data = panda.model.createData()
    upper = np.triu(pin.crba(panda.model, data, q))
    m = symmetric_crba(panda.model, data, q)
    assert np.array_equal(np.triu(m), upper)
    assert np.array_equal(m, m.T)


def test_frame_jacobian_matches_pinocchio(panda: Robot, rng: np.random.Generator) -> None:
    q, _ = random_state(panda, rng)
    fid = panda.model.getFrameId("panda_hand")
    data = panda.model.createData()
    dyn = panda.dynamics()
    for ref, frame in (("world", pin.LOCAL_WORLD_ALIGNED), ("local", pin.LOCAL)):
        expected = pin.computeFrameJacobian(panda.model, data, q, fid, frame)
        assert np.array_equal(dyn.frame_jacobian(q, fid, ref), expected)


def test_nothing_mutates_the_model(panda: Robot, rng: np.random.Generator) -> None:
    gravity = np.array(panda.model.gravity.linear)
    dyn = panda.dynamics()
    q, _ = random_state(panda, rng)
    dyn.mass_times(q, np.ones(panda.nv))
    assert np.array_equal(np.array(panda.model.gravity.linear), gravity)
    assert np.linalg.norm(dyn.gravity(q)) > 1.0


def test_outputs_are_new_arrays(paper_arm: Robot) -> None:
    dyn = paper_arm.dynamics()
    q = np.array([0.1, 0.2, 0.3])
    m1 = dyn.mass_matrix(q)
    m1[:] = 0.0
    assert dyn.mass_matrix(q).any()
    acc = dyn.forward_dynamics(q, np.zeros(3), np.ones(3))
    acc2 = dyn.forward_dynamics(q, np.zeros(3), np.ones(3))
    assert acc is not acc2
