"""Tests of the contact wrench map τ = Jᵀ F and its damped inverse."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import ismo
from ismo.contact import contact_wrench, frame_jacobians, joint_torque_from_wrench
from ismo.errors import InvalidParameterError, ShapeError, UnknownFrameError

HAND = "panda_hand"
Q_HOME = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])


@pytest.fixture(scope="module")
def panda() -> ismo.Robot:
    return ismo.Robot.from_example_robot_data(
        "panda", locked_joints=("panda_finger_joint1", "panda_finger_joint2")
    )


def _configs(n: int) -> np.ndarray:
    rng = np.random.default_rng(0)
    return Q_HOME + rng.uniform(-0.4, 0.4, size=(n, 7))


def test_wrench_exact_for_true_torque(panda: ismo.Robot) -> None:
    rng = np.random.default_rng(0)
    qs = _configs(20)
    wrench = np.hstack([rng.uniform(-20, 20, (20, 3)), rng.uniform(-2, 2, (20, 3))])
    for reference in ("world", "local"):
        tau = joint_torque_from_wrench(panda, qs, wrench, HAND, reference=reference)
        est = contact_wrench(panda, qs, tau, HAND, reference=reference)  # default damping
        assert est.observable.all()
        np.testing.assert_allclose(est.wrench, wrench, rtol=0, atol=1e-9)
        # The torque of the estimate reproduces the input torque.
        back = joint_torque_from_wrench(panda, qs, est.wrench, HAND, reference=reference)
        np.testing.assert_allclose(back, tau, atol=1e-6)


def test_torque_matches_pinocchio_external_force(panda: ismo.Robot) -> None:
    # τ = Jᵀ F must equal the generalized force of a world force on the hand's parent joint,
    # computed independently by RNEA with an external force.
    q = Q_HOME
    f_world = np.array([3.0, -12.0, 15.0])
    tau = joint_torque_from_wrench(panda, q, np.r_[f_world, 0, 0, 0], HAND)
    model = panda.model
    data = model.createData()
    fid = model.getFrameId(HAND)
    pin.framesForwardKinematics(model, data, q)
    oMf = data.oMf[fid]
    jid = model.frames[fid].parentJoint
    oMi = data.oMi[jid]
    # A pure force at the hand origin, expressed at the joint frame.
    force_world = pin.Force(f_world, np.cross(oMf.translation, f_world))
    fext = [pin.Force.Zero() for _ in range(model.njoints)]
    fext[jid] = oMi.actInv(force_world)
    zero = np.zeros(7)
    tau_rnea = pin.rnea(model, data, q, zero, zero, fext) - pin.rnea(model, data, q, zero, zero)
    np.testing.assert_allclose(tau, -tau_rnea, atol=1e-9)


def test_world_reference_is_orientation_independent(panda: ismo.Robot) -> None:
    f = np.array([0.0, 0.0, -15.0, 0.0, 0.0, 0.0])
    base = Q_HOME.copy()
    turned = Q_HOME.copy()
    turned[6] += 1.2  # rotate the hand about its own axis: hand orientation changes
    world, local = [], []
    for q in (base, turned):
        tau = joint_torque_from_wrench(panda, q, f, HAND)
        world.append(contact_wrench(panda, q, tau, HAND, damping=1e-6).wrench[0])
        local.append(contact_wrench(panda, q, tau, HAND, damping=1e-6, reference="local").wrench[0])
    np.testing.assert_allclose(world[0], f, atol=1e-6)
    np.testing.assert_allclose(world[1], f, atol=1e-6)
    # The local wrench is the world force rotated into the hand axes: R^T f.
    model = panda.model
    data = model.createData()
    fid = model.getFrameId(HAND)
    for q, loc in zip((base, turned), local, strict=True):
        pin.framesForwardKinematics(model, data, q)
        rot = data.oMf[fid].rotation
        np.testing.assert_allclose(loc[:3], rot.T @ f[:3], atol=1e-6)
        np.testing.assert_allclose(loc[3:], 0.0, atol=1e-6)
    assert not np.allclose(local[0][:3], local[1][:3], atol=1.0)


def test_single_sample_equals_batch(panda: ismo.Robot) -> None:
    rng = np.random.default_rng(0)
    qs = _configs(5)
    taus = rng.normal(0, 3, (5, 7))
    batch = contact_wrench(panda, qs, taus, HAND)
    assert batch.wrench.shape == (5, 6)
    assert batch.sigma_min.shape == (5,)
    for k in range(5):
        one = contact_wrench(panda, qs[k], taus[k], HAND)
        assert one.wrench.shape == (1, 6)
        np.testing.assert_allclose(one.wrench[0], batch.wrench[k], rtol=1e-12, atol=1e-12)
        assert one.sigma_min[0] == pytest.approx(batch.sigma_min[k], rel=1e-12)
    tau_one = joint_torque_from_wrench(panda, qs[0], np.ones(6), HAND)
    tau_all = joint_torque_from_wrench(panda, qs, np.ones(6), HAND)
    assert tau_one.shape == (7,)
    np.testing.assert_allclose(tau_all[0], tau_one)


def test_sigma_min_and_singular_configuration(panda: ismo.Robot) -> None:
    # Stretched arm (q4 ≈ 0 is at the elbow's singularity, the arm is straight up).
    q_sing = np.array([0.0, 0.0, 0.0, -1e-4, 0.0, 0.0, 0.0])
    jac = frame_jacobians(panda, q_sing, HAND)[0]
    s = np.linalg.svd(jac, compute_uv=False)
    est = contact_wrench(panda, np.vstack([Q_HOME, q_sing]), np.ones((2, 7)), HAND)
    assert est.sigma_min[1] == pytest.approx(s[-1], rel=1e-9)
    assert est.sigma_min[1] < est.threshold
    assert est.observable.tolist() == [True, False]
    assert est.rank[0] == 6 and est.rank[1] < 6
    # Damped inverse stays bounded: ‖F‖ ≤ ‖τ‖/(2λ).
    assert np.linalg.norm(est.wrench[1]) <= np.linalg.norm(np.ones(7)) / (2 * est.damping)


def test_fewer_joints_than_wrench_directions() -> None:
    arm = ismo.Robot.paper_arm()
    q = np.array([0.3, 0.5, 0.2])
    f = np.array([0.0, 0.0, 10.0, 0.0, 0.0, 0.0])
    tau = joint_torque_from_wrench(arm, q, f, "link3")
    est = contact_wrench(arm, q, tau, "link3", damping=1e-6)
    assert est.sigma_min[0] == 0.0
    assert not est.observable[0]
    assert est.rank[0] <= 3
    # The minimum-norm wrench still explains the torque exactly.
    back = joint_torque_from_wrench(arm, q, est.wrench[0], "link3")
    np.testing.assert_allclose(back, tau, atol=1e-6)


def test_unknown_frame_names_the_close_matches_first(panda: ismo.Robot) -> None:
    with pytest.raises(UnknownFrameError, match=r"did you mean .panda_hand.") as info:
        contact_wrench(panda, Q_HOME, np.zeros(7), "panda_hnd")
    assert info.value.close[0] == "panda_hand"
    assert "panda_link0" in str(info.value)  # the valid names follow
    # The design's contact frame says the same (it listed the last six frames).
    from ismo.design.sets import compute_disturbance_bound

    with pytest.raises(
        UnknownFrameError, match=r"Unknown frame 'panda_hnd'.*did you mean 'panda_hand'"
    ):
        compute_disturbance_bound(
            panda, contact_force_bound=1.0, contact_frame="panda_hnd", samples=8
        )


@pytest.mark.parametrize(
    ("pinocchio_name", "ours"),
    [
        ("LOCAL_WORLD_ALIGNED", "world"),
        (pin.ReferenceFrame.LOCAL_WORLD_ALIGNED, "world"),
        ("LOCAL", "local"),
        (pin.ReferenceFrame.LOCAL, "local"),
    ],
)
def test_pinocchio_reference_names_mean_ours(panda: ismo.Robot, pinocchio_name, ours) -> None:
    tau = np.linspace(-1.0, 1.0, 7)
    got = contact_wrench(panda, Q_HOME, tau, "panda_hand", reference=pinocchio_name)
    want = contact_wrench(panda, Q_HOME, tau, "panda_hand", reference=ours)
    np.testing.assert_array_equal(got.wrench, want.wrench)
    assert got.reference == ours
    f = joint_torque_from_wrench(panda, Q_HOME, np.ones(6), "panda_hand", reference=pinocchio_name)
    np.testing.assert_array_equal(
        f, joint_torque_from_wrench(panda, Q_HOME, np.ones(6), "panda_hand", reference=ours)
    )


@pytest.mark.parametrize("world", ["WORLD", pin.ReferenceFrame.WORLD])
def test_pinocchio_world_is_refused_with_the_difference(panda: ismo.Robot, world) -> None:
    with pytest.raises(InvalidParameterError, match="LOCAL_WORLD_ALIGNED.*WORLD.*world origin"):
        contact_wrench(panda, Q_HOME, np.zeros(7), "panda_hand", reference=world)


def test_errors(panda: ismo.Robot) -> None:
    with pytest.raises(UnknownFrameError, match="panda_hand"):
        contact_wrench(panda, Q_HOME, np.zeros(7), "hand")
    with pytest.raises(ValueError):
        contact_wrench(panda, Q_HOME, np.zeros(7), "hand")
    with pytest.raises(InvalidParameterError, match="damping"):
        contact_wrench(panda, Q_HOME, np.zeros(7), HAND, damping=0.0)
    with pytest.raises(InvalidParameterError, match="reference"):
        contact_wrench(panda, Q_HOME, np.zeros(7), HAND, reference="base")  # type: ignore[arg-type]
    with pytest.raises(ShapeError, match="tau_ext"):
        contact_wrench(panda, _configs(3), np.zeros((2, 7)), HAND)
    with pytest.raises(ShapeError):
        contact_wrench(panda, Q_HOME, np.zeros(6), HAND)


def test_wrench_exact_at_every_observable_configuration_with_default_damping(panda) -> None:
    # Issue 7: "exact for a known applied wrench with the true τ_ext" (with the fixed
    # damping of earlier versions the error reached 0.86 % on observable samples).
    rng = np.random.default_rng(0)
    lo, hi = panda.position_limits
    qs = rng.uniform(lo, hi, size=(500, 7))
    wrench = np.hstack([rng.uniform(-20, 20, (500, 3)), rng.uniform(-2, 2, (500, 3))])
    tau = joint_torque_from_wrench(panda, qs, wrench, HAND)
    est = contact_wrench(panda, qs, tau, HAND)
    ok = est.observable
    assert ok.mean() > 0.5
    err = np.abs(est.wrench[ok] - wrench[ok]).max(axis=1) / np.abs(wrench[ok]).max(axis=1)
    assert err.max() < 1e-8


def test_damping_bounds_the_wrench_near_a_singularity(panda) -> None:
    # Arm stretched straight up (q = 0, just past joint 4's limit; J does not mind):
    # σ_min of J is ≈ 0. The variable damping keeps ‖F‖ ≤ ‖τ‖ / (2λ √(1 − λ²/ε²)).
    rng = np.random.default_rng(0)
    q = np.zeros(7)
    lam, eps = 1e-3, 1e-2
    taus = rng.normal(size=(200, 7))
    est = contact_wrench(panda, np.tile(q, (200, 1)), taus, HAND, damping=lam, threshold=eps)
    assert est.sigma_min.max() < eps  # really near-singular
    bound = np.linalg.norm(taus, axis=1) / (2 * lam * np.sqrt(1 - (lam / eps) ** 2))
    assert np.all(np.linalg.norm(est.wrench, axis=1) <= bound * (1 + 1e-12))
    with pytest.raises(ismo.InvalidParameterError, match="below threshold"):
        contact_wrench(panda, q, taus[0], HAND, damping=0.02, threshold=eps)
