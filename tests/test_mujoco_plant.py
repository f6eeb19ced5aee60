"""MuJoCo as an independent plant: model agreement with Pinocchio and the external-torque truth."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

from _helpers import doc_bound
from ismo import InvalidParameterError, MissingDependencyError, Robot, simulate
from ismo.sim.sensors import EncoderQuantization

PANDA_LOCKED = ("panda_finger_joint1", "panda_finger_joint2")
Q_HOME = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])


def _mujoco():
    return pytest.importorskip("mujoco", reason="mujoco not installed: pip install 'ismo[mujoco]'")


@pytest.fixture(scope="module")
def panda() -> Robot:
    return Robot.from_example_robot_data("panda", locked_joints=PANDA_LOCKED)


def _hold(robot: Robot, q_ref: np.ndarray, kp: float = 100.0, kd: float = 20.0):
    def control(t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return robot.mass_matrix(q) @ (kp * (q_ref - q) - kd * v) + robot.nonlinear_effects(q, v)

    return control


def _point_jacobian(robot: Robot, q: np.ndarray, frame: str, point_world: np.ndarray):
    """3×nv Jacobian of a world point rigidly attached to ``frame``, from Pinocchio."""
    model, data = robot.model, robot.model.createData()
    fid = model.getFrameId(frame)
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    jac = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
    r = point_world - data.oMf[fid].translation
    skew = np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])
    return jac[:3] - skew @ jac[3:]


# ---------------------------------------------------------------------- without mujoco
def test_import_ismo_works_without_mujoco_and_only_the_plant_complains() -> None:
    code = (
        "import sys; sys.modules['mujoco'] = None\n"
        "import ismo, ismo.sim.mujoco_plant as mp\n"
        "try:\n"
        "    mp.MujocoPlant(ismo.Robot.paper_arm())\n"
        "except ismo.MissingDependencyError as e:\n"
        "    print('MISSING:', e)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "MISSING:" in out.stdout
    assert "pip install 'ismo[mujoco]'" in out.stdout


def test_missing_dependency_error_is_an_import_error(monkeypatch: pytest.MonkeyPatch) -> None:
    from ismo.sim import mujoco_plant

    monkeypatch.setitem(sys.modules, "mujoco", None)
    with pytest.raises(MissingDependencyError, match=r"ismo\[mujoco\]") as info:
        mujoco_plant.MujocoPlant(Robot.paper_arm())
    assert isinstance(info.value, ImportError)


# ---------------------------------------------------------------------- model agreement
@pytest.mark.parametrize("name", ["paper_arm", "panda"])
def test_mass_matrix_and_bias_forces_agree_with_pinocchio(name: str, panda: Robot) -> None:
    _mujoco()
    from ismo.sim.mujoco_plant import MujocoPlant, Obstacle

    robot = Robot.paper_arm() if name == "paper_arm" else panda
    rng = np.random.default_rng(0)
    obstacle = None if name == "paper_arm" else Obstacle()
    # Damping and friction loss are passive/constraint forces: M and bias must not move.
    plant = MujocoPlant(robot, obstacle=obstacle, joint_damping=0.5, friction_loss=0.2)
    lower, upper = robot.position_limits
    lo, hi = np.maximum(lower, -np.pi), np.minimum(upper, np.pi)
    worst_m = worst_b = 0.0
    for _ in range(25):
        q = rng.uniform(lo, hi)
        v = rng.uniform(-2.0, 2.0, robot.nv)
        m_mj = plant.mass_matrix(q)
        b_mj = plant.bias_forces(q, v)
        worst_m = max(worst_m, float(np.abs(m_mj - robot.mass_matrix(q)).max()))
        worst_b = max(worst_b, float(np.abs(b_mj - robot.nonlinear_effects(q, v)).max()))
        mismatch = plant.compare_dynamics(q, v)
        assert mismatch.mass_matrix <= 1e-9 and mismatch.bias <= 1e-9
    assert worst_m <= 1e-9, worst_m
    assert worst_b <= 1e-9, worst_b
    # docs/mujoco.md quotes the measured differences as rounding, below a bound.
    bound = doc_bound("mujoco.md", "differences are rounding: measured below")
    assert max(worst_m, worst_b) < bound, (worst_m, worst_b, bound)
    # The check is not vacuous: the bias forces are large on these states.
    assert np.abs(plant.bias_forces(q, v)).max() > 1e-2


def test_trajectory_matches_the_rk4_plant_without_extras() -> None:
    _mujoco()
    from ismo.sim.mujoco_plant import MujocoPlant

    robot = Robot.paper_arm()
    q0 = np.array([0.25, 0.4, 0.1])
    v0 = np.array([0.45, 0.73, 0.18])

    def ctrl(t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return np.array([3.0 * np.sin(5 * t), -2.0, 1.0]) - 0.5 * v

    plant = MujocoPlant(robot, timestep=1e-4, integrator="rk4")
    run = plant.simulate(ctrl, q0=q0, v0=v0, duration=0.2, dt=1e-3)
    ref = simulate(robot, ctrl, q0=q0, v0=v0, duration=0.2, dt=1e-3, substeps=10)
    assert run.q_true.shape == ref.q.shape == (201, 3)
    assert np.abs(run.q_true - ref.q).max() < 1e-9
    assert np.abs(run.velocity - ref.velocity).max() < 1e-8
    assert np.abs(run.q_true[-1] - q0).max() > 0.05  # it moved
    assert not run.contact_active.any()
    assert np.all(run.tau_ext_true == 0.0)


# ---------------------------------------------------------------------- external torque
def test_push_appears_as_jacobian_transpose_of_the_force(panda: Robot) -> None:
    _mujoco()
    from ismo.sim.mujoco_plant import MujocoPlant, Push

    plant = MujocoPlant(panda)
    point = np.array([0.01, -0.02, 0.05])
    push = Push(start=0.05, duration=0.1, force=(4.0, -3.0, -15.0), frame="panda_hand", point=point)
    run = plant.simulate(
        _hold(panda, Q_HOME), q0=Q_HOME, v0=np.zeros(7), duration=0.2, dt=1e-3, pushes=[push]
    )
    on = np.array([push.scale(t) > 0.0 for t in run.t])
    assert on.sum() in (100, 101)  # 0.1 s at 1 kHz, up to round-off at the end point
    assert np.array_equal(run.contact_active, on)
    assert np.allclose(run.push_force[on], push.force)
    assert np.all(run.push_force[~on] == 0.0)
    model, data = panda.model, panda.model.createData()
    fid = model.getFrameId("panda_hand")
    for k in np.flatnonzero(on)[::10]:
        pin.framesForwardKinematics(model, data, run.q_true[k])
        p_world = data.oMf[fid].act(point)
        expected = _point_jacobian(panda, run.q_true[k], "panda_hand", p_world).T @ push.force
        assert np.abs(run.tau_push[k] - expected).max() < 1e-9
    assert np.array_equal(run.tau_ext_true, run.tau_push)
    assert np.all(run.tau_ext_true[~on] == 0.0)
    assert np.abs(run.tau_ext_true[on]).max() > 1.0
    # The wrench map inverts it: the push force comes back to rounding (docs/mujoco.md).
    from ismo.contact import contact_wrench

    force = contact_wrench(panda, run.q_true[on], run.tau_ext_true[on], "panda_hand").force
    error = float(np.abs(force - run.push_force[on]).max())
    quoted = doc_bound("mujoco.md", "recovers the applied push force to rounding, measured below")
    assert error < quoted
    # The push really acted on the plant: the arm deflects while it is on.
    assert np.abs(run.q_true[on] - Q_HOME).max() > 1e-4


def test_ramped_push_profile() -> None:
    from ismo.sim.mujoco_plant import Push

    p = Push(start=1.0, duration=1.0, force=(0, 0, 10), ramp=0.2)
    assert p.scale(0.99) == 0.0
    assert p.scale(1.1) == pytest.approx(0.5)
    assert p.scale(1.5) == 1.0
    assert p.scale(1.9) == pytest.approx(0.5)
    assert p.scale(2.0) == 0.0
    with pytest.raises(InvalidParameterError, match="ramp"):
        Push(start=0.0, duration=0.1, force=(0, 0, 1), ramp=0.06)


def test_collision_with_the_obstacle_gives_constraint_torque(panda: Robot) -> None:
    mujoco = _mujoco()
    from ismo.sim.mujoco_plant import MujocoPlant, Obstacle

    model, data = panda.model, panda.model.createData()
    pin.framesForwardKinematics(model, data, Q_HOME)
    centre = data.oMf[model.getFrameId("panda_hand")].act(np.array([0.0, 0.0, 0.06]))
    # A slab 1 cm below the collision sphere (radius 4 cm); the arm is driven into it.
    obstacle = Obstacle(
        shape="box", size=(0.15, 0.15, 0.05), position=centre - np.array([0.0, 0.0, 0.10])
    )
    plant = MujocoPlant(panda, obstacle=obstacle, friction_loss=0.05)
    q_goal = Q_HOME + np.array([0.0, 0.25, 0.0, 0.0, 0.0, 0.0, 0.0])

    def ctrl(t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        qd = Q_HOME + min(t / 0.1, 1.0) * (q_goal - Q_HOME)
        return _hold(panda, qd)(t, q, v)

    run = plant.simulate(ctrl, q0=Q_HOME, v0=np.zeros(7), duration=0.2, dt=1e-3)
    assert run.contact_active[0] == False  # noqa: E712 -- starts free
    assert run.contact_active[-1]
    assert np.linalg.norm(run.tau_contact[-1]) > 1.0
    assert run.contact_force[-1, 2] > 1.0  # the slab pushes the hand up
    assert np.array_equal(run.tau_ext_true, run.tau_contact)  # no pushes in this run
    # Independent check at the last sample (MuJoCo's data still holds it): the contact
    # torque is Jᵀ f of the contact forces at the contact points, by Pinocchio.
    d = plant.data
    expected = np.zeros(7)
    frc = np.zeros(6)
    for i in range(d.ncon):
        con = d.contact[i]
        mujoco.mj_contactForce(plant.model, d, i, frc)
        f = con.frame.reshape(3, 3).T @ frc[:3]
        robot_is_geom2 = plant.model.geom(con.geom2).name == "ismo_collider"
        f_on_robot = f if robot_is_geom2 else -f
        jac = _point_jacobian(panda, run.q_true[-1], "panda_hand", np.array(con.pos))
        expected += jac.T @ f_on_robot
    assert np.abs(run.tau_contact[-1] - expected).max() < 1e-6 * max(1.0, np.abs(expected).max())
    # qfrc_constraint = contact rows + friction-loss rows (+ limit rows, none active here).
    assert np.allclose(
        d.qfrc_constraint,
        run.tau_contact[-1] + run.tau_friction[-1] + plant.joint_damping * run.velocity[-1],
        atol=1e-9,
    )


def test_damping_and_friction_loss_are_not_external(panda: Robot) -> None:
    _mujoco()
    from ismo.sim.mujoco_plant import MujocoPlant

    q1 = Q_HOME + 0.2

    def ctrl(t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return _hold(panda, q1, kp=200.0, kd=10.0)(t, q, v)

    plain = MujocoPlant(panda).simulate(ctrl, q0=Q_HOME, v0=np.zeros(7), duration=0.1, dt=1e-3)
    lossy = MujocoPlant(panda, joint_damping=2.0, friction_loss=0.5).simulate(
        ctrl, q0=Q_HOME, v0=np.zeros(7), duration=0.1, dt=1e-3
    )
    assert np.all(lossy.tau_ext_true == 0.0) and not lossy.contact_active.any()
    assert np.abs(lossy.tau_friction).max() > 0.5
    assert np.all(plain.tau_friction == 0.0)
    # The unknown friction changes the motion, which is what the observer will see.
    assert np.abs(lossy.q_true - plain.q_true).max() > 1e-3


def test_quantization_applies_to_the_sampled_positions_only(panda: Robot) -> None:
    _mujoco()
    from ismo.sim.mujoco_plant import MujocoPlant

    enc = EncoderQuantization.paper()
    run = MujocoPlant(panda).simulate(
        _hold(panda, Q_HOME + 0.1),
        q0=Q_HOME,
        v0=np.zeros(7),
        duration=0.05,
        dt=1e-3,
        quantization=enc,
    )
    assert np.array_equal(run.q, enc.apply(run.q_true))
    assert 0.0 < np.abs(run.q - run.q_true).max() <= enc.resolution / 2 + 1e-15


def test_invalid_arguments_name_the_fix(panda: Robot) -> None:
    _mujoco()
    from ismo.sim.mujoco_plant import MujocoPlant, Obstacle, Push

    plant = MujocoPlant(panda, timestep=3e-4)
    with pytest.raises(InvalidParameterError, match="integer multiple"):
        plant.simulate(_hold(panda, Q_HOME), q0=Q_HOME, v0=np.zeros(7), duration=0.01, dt=1e-3)
    plant = MujocoPlant(panda)
    with pytest.raises(InvalidParameterError, match="not a link.*panda_hand"):
        plant.simulate(
            _hold(panda, Q_HOME),
            q0=Q_HOME,
            v0=np.zeros(7),
            duration=0.01,
            dt=1e-3,
            pushes=[Push(0.0, 0.01, (1, 0, 0), frame="no_such_link")],
        )
    with pytest.raises(InvalidParameterError, match="collider_frame"):
        MujocoPlant(panda, obstacle=Obstacle(collider_frame="no_such_link"))
    with pytest.raises(InvalidParameterError, match="joint_damping entry 1"):
        MujocoPlant(panda, joint_damping=[0.1, -1.0, 0, 0, 0, 0, 0])
    with pytest.raises(InvalidParameterError, match="integrator"):
        MujocoPlant(panda, integrator="verlet")


def test_mujoco_run_velocity_with_v_as_deprecated_alias() -> None:
    import dataclasses

    from ismo.sim.mujoco_plant import MujocoRun

    names = [f.name for f in dataclasses.fields(MujocoRun)]
    assert "velocity" in names and "v" not in names
    run = MujocoRun(**{n: np.zeros(2) for n in names})
    with pytest.warns(DeprecationWarning, match=r"MujocoRun\.v "):
        assert run.v is run.velocity


def test_torques_beyond_the_effort_limits_are_reported_once_as_by_simulate() -> None:
    _mujoco()
    import warnings

    from ismo.sim.mujoco_plant import MujocoPlant
    from ismo.sim.simulation import EffortLimitWarning

    robot = Robot.paper_arm()  # 60 N m per joint
    plant = MujocoPlant(robot, timestep=1e-3)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        plant.simulate(
            lambda t, q, v: np.array([90.0 if t < 0.01 else 0.0, 0.0, 0.0]),
            q0=np.zeros(3),
            v0=np.zeros(3),
            duration=0.05,
            dt=1e-3,
        )
    (w,) = [w for w in caught if issubclass(w.category, EffortLimitWarning)]
    assert "joint1, 1.5× its limit of 60" in str(w.message)
