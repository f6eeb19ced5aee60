"""Friction model F(q̇) = viscous ⊙ q̇ + coulomb ⊙ sign(q̇)."""

from __future__ import annotations

import numpy as np
import pytest

from ismo import Friction, InvalidParameterError, NonFiniteError, Robot, ShapeError

URDF_WITH_DYNAMICS = """<?xml version="1.0"?>
<robot name="damped">
  <link name="base"/>
  <link name="l1">
    <inertial><origin xyz="0.1 0 0"/><mass value="1"/>
      <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="l2">
    <inertial><origin xyz="0.1 0 0"/><mass value="1"/>
      <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" velocity="2" effort="5"/>
    <dynamics damping="0.5" friction="0.2"/>
  </joint>
  <joint name="j2" type="prismatic">
    <parent link="l1"/><child link="l2"/><origin xyz="0.2 0 0"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="0.3" velocity="0.5" effort="100"/>
  </joint>
</robot>
"""


def test_values():
    f = Friction([0.5, 1.0], [0.2, 0.0])
    np.testing.assert_allclose(f([2.0, -3.0]), [0.5 * 2 + 0.2, -3.0])
    np.testing.assert_allclose(f([-1.0, 0.0]), [-0.5 - 0.2, 0.0])
    np.testing.assert_array_equal(f([0.0, 0.0]), [0.0, 0.0])  # sign(0) = 0
    assert f.nv == 2 and not f.is_zero


def test_none():
    f = Friction.none(3)
    assert f.is_zero
    np.testing.assert_array_equal(f([1.0, -2.0, 3.0]), np.zeros(3))


def test_read_only_and_frozen():
    f = Friction([0.5], [0.2])
    with pytest.raises(ValueError):
        f.viscous[0] = 1.0
    with pytest.raises(AttributeError):
        f.viscous = np.zeros(1)  # type: ignore[misc]
    assert f == Friction(np.array([0.5]), np.array([0.2]))
    assert hash(f) == hash(Friction([0.5], [0.2]))


def test_copy_on_construction():
    viscous = np.array([0.5, 0.5])
    f = Friction(viscous, np.zeros(2))
    viscous[0] = 9.0
    assert f.viscous[0] == 0.5


def test_validation():
    with pytest.raises(InvalidParameterError, match="viscous"):
        Friction([-0.1], [0.0])
    with pytest.raises(InvalidParameterError, match="coulomb"):
        Friction([0.1], [-1.0])
    with pytest.raises(NonFiniteError):
        Friction([np.nan], [0.0])
    with pytest.raises(ShapeError):
        Friction([0.1, 0.2], [0.0])
    with pytest.raises(ShapeError):
        Friction(np.zeros((2, 2)), np.zeros((2, 2)))
    with pytest.raises(ShapeError):
        Friction([0.1], [0.1])([1.0, 2.0])


def test_urdf_friction(tmp_path):
    path = tmp_path / "damped.urdf"
    path.write_text(URDF_WITH_DYNAMICS)
    robot = Robot.from_urdf(path, friction="urdf")
    assert robot.joint_names == ("j1", "j2")
    np.testing.assert_array_equal(robot.friction.viscous, [0.5, 0.0])
    np.testing.assert_array_equal(robot.friction.coulomb, [0.2, 0.0])
    np.testing.assert_allclose(robot.friction_torque([1.0, 1.0]), [0.7, 0.0])
    # Default: no friction, as in the paper's simulation.
    assert Robot.from_urdf(path).friction.is_zero
    # Limits of a prismatic + revolute robot.
    lower, upper = robot.position_limits
    np.testing.assert_array_equal(lower, [-1.0, 0.0])
    np.testing.assert_array_equal(upper, [1.0, 0.3])
    np.testing.assert_array_equal(robot.velocity_limits, [2.0, 0.5])
    np.testing.assert_array_equal(robot.effort_limits, [5.0, 100.0])


def test_friction_enters_dynamics(tmp_path):
    path = tmp_path / "damped.urdf"
    path.write_text(URDF_WITH_DYNAMICS)
    plain = Robot.from_urdf(path)
    damped = Robot.from_urdf(path, friction="urdf")
    q, v, a = np.array([0.2, 0.1]), np.array([1.5, -0.3]), np.array([0.3, 0.4])
    fv = damped.friction(v)
    np.testing.assert_allclose(
        damped.inverse_dynamics(q, v, a), plain.inverse_dynamics(q, v, a) + fv, atol=1e-12
    )
    tau = np.array([1.0, 2.0])
    np.testing.assert_allclose(
        damped.forward_dynamics(q, v, tau), plain.forward_dynamics(q, v, tau - fv), atol=1e-12
    )


def test_friction_size_mismatch(paper_arm):
    with pytest.raises(ShapeError, match="friction"):
        paper_arm.with_friction(Friction.none(2))
    with pytest.raises(ShapeError):
        Robot.from_urdf(paper_arm.source, friction=Friction.none(5))


def test_offset_smooth_sign_and_derivative():
    f = Friction([0.5, 0.0], [0.2, 0.3], offset=[0.1, -0.2], sign_velocity=0.02)
    v = np.array([0.01, -1.0])
    expected = np.array([0.5 * 0.01 + 0.2 * np.tanh(0.5) + 0.1, -0.3 * np.tanh(50.0) - 0.2])
    np.testing.assert_allclose(f(v), expected)
    assert not f.is_zero and not Friction([0.0], [0.0], offset=[0.1]).is_zero
    eps = 1e-7
    numeric = (f(v + eps) - f(v - eps)) / (2 * eps)
    np.testing.assert_allclose(f.derivative(v), numeric, rtol=1e-5)
    # The exact sign (default) keeps the old model, and its slope is the viscous one.
    plain = Friction([0.5], [0.2])
    assert plain(np.array([0.001]))[0] == pytest.approx(0.5 * 0.001 + 0.2)
    assert plain.derivative(np.array([0.3]))[0] == 0.5
    assert f != plain and "offset" in repr(f) and "offset" not in repr(plain)
    with pytest.raises(InvalidParameterError):
        Friction([0.1], [0.1], sign_velocity=-1.0)
    with pytest.raises(ShapeError):
        Friction([0.1], [0.1], offset=[0.0, 0.0])
