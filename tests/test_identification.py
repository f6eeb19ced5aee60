"""Tests of ismo.identification: consistency, base parameters, identify, payload, excite."""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import ismo
from ismo.errors import (
    IdentificationError,
    InertiaError,
    PoorExcitationWarning,
    UnknownFrameError,
)
from ismo.identification.consistency import (
    consistency_margin,
    log_cholesky_from_parameters,
    parameters_from_log_cholesky,
)
from ismo.identification.excite import ExcitationSettings, excite, write_trajectory
from ismo.identification.identify import (
    SIGN_CANDIDATES,
    IdentificationSettings,
    identify,
    model_torque,
    prepare_as_fitted,
)
from ismo.identification.regressor import (
    base_parameters,
    joint_torque_regressor,
    standard_parameters,
)
from ismo.identification.urdf import write_urdf
from ismo.io.logs import Log

DT = 1e-3
WEAK = IdentificationSettings(prior_weight=1.0)


def _true_arm() -> ismo.Robot:
    """The paper arm with every body changed (consistent) and friction with an offset."""
    nominal = ismo.Robot.paper_arm()
    model = pin.Model(nominal.model)
    rng = np.random.default_rng(3)
    for j in range(1, model.njoints):
        inertia = model.inertias[j]
        mass = float(inertia.mass) * (1.0 + 0.2 * rng.uniform(-1, 1))
        lever = np.asarray(inertia.lever) + 0.02 * rng.uniform(-1, 1, 3)
        rot = np.asarray(inertia.inertia) * (1.0 + 0.2 * rng.uniform(0, 1))
        model.inertias[j] = pin.Inertia(mass, lever, rot)
    friction = ismo.Friction(
        viscous=[0.3, 0.2, 0.1], coulomb=[0.5, 0.3, 0.2], offset=[0.1, -0.05, 0.02],
        sign_velocity=0.02,
    )  # fmt: skip
    return ismo.Robot(model, joint_limits=nominal.joint_limits, friction=friction)


def _trajectory(
    nv: int,
    duration: float,
    *,
    still: tuple[int, ...] = (),
    amp: float = 1.0,
    freqs: tuple[float, ...] = (0.15, 0.35, 0.6, 0.9),
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Sum-of-sines joint motion (band below 1 Hz) with exact velocity and acceleration."""
    t = np.arange(int(round(duration / DT)) + 1) * DT
    q = np.zeros((t.size, nv))
    v = np.zeros_like(q)
    a = np.zeros_like(q)
    rng = np.random.default_rng(7)
    for j in range(nv):
        if j in still:
            q[:, j] = 0.3
            continue
        for f in freqs:
            w = 2 * np.pi * f
            c, ph = amp * rng.uniform(0.3, 0.8) / (1 + f), rng.uniform(0, 2 * np.pi)
            q[:, j] += c * np.sin(w * t + ph)
            v[:, j] += c * w * np.cos(w * t + ph)
            a[:, j] -= c * w * w * np.sin(w * t + ph)
    return t, q, v, a


def _log(robot: ismo.Robot, t, q, v, a, *, noise: float = 0.0, velocity: bool = True) -> Log:
    tau = np.array([robot.inverse_dynamics(q[k], v[k], a[k]) for k in range(t.size)])
    tau += noise * np.random.default_rng(11).standard_normal(tau.shape)
    return Log(
        t=t, q=q, tau=tau, joint_names=robot.joint_names, source="synthetic", dt=DT,
        velocity=v if velocity else None,
    )  # fmt: skip


@pytest.fixture(scope="module")
def arm_case() -> tuple[ismo.Robot, Log, ismo.IdentificationResult]:
    truth = _true_arm()
    t, q, v, a = _trajectory(3, 20.0)
    log = _log(truth, t, q, v, a, noise=0.05)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = identify(
            ismo.Robot.paper_arm(), log, validation=None, settings=WEAK, armature="robot"
        )
    return truth, log, result


# ---------------------------------------------------------------------- consistency
def test_log_cholesky_matches_pinocchio_and_inverts() -> None:
    rng = np.random.default_rng(0)
    for _ in range(5):
        theta = 0.5 * rng.standard_normal(10)
        pi, jac = parameters_from_log_cholesky(theta, jacobian=True)
        assert np.allclose(pi, pin.LogCholeskyParameters(theta).toDynamicParameters())
        assert np.allclose(log_cholesky_from_parameters(pi), theta)
        assert consistency_margin(pi) > 0
        eps = 1e-6
        f = parameters_from_log_cholesky
        num = np.column_stack(
            [(f(theta + eps * e) - f(theta - eps * e)) / (2 * eps) for e in np.eye(10)]
        )
        assert np.abs(num - jac).max() < 1e-6 * max(1.0, np.abs(jac).max())


def test_inconsistent_parameters_are_refused() -> None:
    pi = np.asarray(pin.Inertia.FromSphere(1.0, 0.1).toDynamicParameters())
    pi[9] = 10.0  # Izz far beyond Ixx + Iyy: no body has it
    assert consistency_margin(pi) < 0
    with pytest.raises(InertiaError, match="not physically consistent"):
        log_cholesky_from_parameters(pi)


# ---------------------------------------------------------------------- base parameters
def _numeric_rank(robot: ismo.Robot) -> int:
    rng = np.random.default_rng(5)
    n = 30
    y = joint_torque_regressor(
        robot, rng.uniform(-2, 2, (n, robot.nv)), rng.standard_normal((n, robot.nv)),
        rng.standard_normal((n, robot.nv)),
    ).reshape(-1, 10 * robot.nv)  # fmt: skip
    norms = np.linalg.norm(y, axis=0)
    y = y[:, norms > 0] / norms[norms > 0]
    return int(np.linalg.matrix_rank(y, tol=1e-8 * np.linalg.norm(y, 2)))


@pytest.mark.parametrize("name", ["paper_arm", "panda"])
def test_base_parameter_count_is_regressor_rank(name: str) -> None:
    if name == "paper_arm":
        robot = ismo.Robot.paper_arm()
    else:
        robot = ismo.Robot.from_example_robot_data("panda").without_subtree("panda_hand")
    base = base_parameters(robot)
    assert base.count == _numeric_rank(robot)
    # docs/identify.md quotes the count: "(44 for the hand-less Panda, 7 for the paper arm)"
    doc = " ".join((Path(__file__).resolve().parents[1] / "docs/identify.md").read_text().split())
    label = "the paper arm" if name == "paper_arm" else "the hand-less Panda"
    assert re.search(rf"\b{base.count} for {label}\b", doc), (label, base.count)
    pi = standard_parameters(robot)
    rng = np.random.default_rng(2)
    q, v, a = (rng.standard_normal((4, robot.nv)) for _ in range(3))
    y = joint_torque_regressor(robot, q, v, a)
    # The base regressor reproduces the torques of the full one.
    assert np.allclose(y[:, :, base.independent] @ base.of(pi), y @ pi, atol=1e-9)
    assert np.allclose(base.matrix() @ pi, base.of(pi))


# ---------------------------------------------------------------------- identify
def test_recovers_parameters_from_noisy_synthetic_data(arm_case) -> None:
    truth, _, result = arm_case
    base = result.base
    assert base is not None
    beta_true = base.of(standard_parameters(truth))
    beta_hat = np.array([p.value for p in result.parameters[: base.count]])
    scale = np.abs(beta_true).max()
    # Stated tolerance: every base parameter within 1 % of the largest one, with 0.05 N m
    # white torque noise over 20 s at 1 kHz.
    assert np.abs(beta_hat - beta_true).max() < 0.01 * scale
    fric = result.friction
    assert np.allclose(fric.viscous, truth.friction.viscous, atol=0.02)
    assert np.allclose(fric.coulomb, truth.friction.coulomb, atol=0.02)
    assert np.allclose(fric.offset, truth.friction.offset, atol=0.02)
    # Base and friction parameters all identified; the rotor inertias were held.
    assert all(p.identified for p in result.parameters if not p.name.startswith("armature"))
    assert not any(p.identified for p in result.parameters if p.name.startswith("armature"))
    assert np.isfinite(result.condition_number)
    # Reported standard deviations are honest to within a factor of a few.
    stds = np.array([p.std for p in result.parameters[: base.count]])
    assert np.all(np.abs(beta_hat - beta_true) < 6 * stds + 1e-3 * scale)


def test_identified_model_is_consistent_and_survives_urdf_rounding(arm_case, tmp_path) -> None:
    _, _, result = arm_case
    robot = result.robot
    pi = standard_parameters(robot)
    # J(π) ⪰ 0 for every body (the paper arm's prior bodies are rods: on the boundary).
    assert min(consistency_margin(pi[10 * b : 10 * b + 10]) for b in range(robot.nv)) > -1e-12
    path = write_urdf(robot, tmp_path / "identified.urdf", digits=6)
    # What URDF cannot carry (rotor inertia, exact friction) goes to the model file.
    from ismo.io.model_file import load_model_file, save_model_file

    extra = save_model_file(
        tmp_path / "identified.toml", robot.joint_names, friction=robot.friction,
        armature=robot.armature,
    )  # fmt: skip
    back = load_model_file(extra).apply(ismo.Robot.from_urdf(path))  # inertia checks on
    assert back.friction == robot.friction
    assert back.joint_names == robot.joint_names
    rng = np.random.default_rng(4)
    for _ in range(3):
        q, v, a = rng.standard_normal((3, robot.nv))
        m0, m1 = robot.mass_matrix(q), back.mass_matrix(q)
        assert np.abs(m1 - m0).max() <= 1e-5 * np.abs(m0).max()
    assert np.allclose(back.friction.viscous, robot.friction.viscous, rtol=1e-5)


def test_rounding_keeps_a_body_on_the_consistency_boundary_consistent(tmp_path) -> None:
    # A thin rod about its axis: principal moments (I, I, ~0) sit on the triangle
    # inequality's edge, which naive rounding to 3 digits can cross.
    nominal = ismo.Robot.paper_arm()
    model = pin.Model(nominal.model)
    model.inertias[3] = pin.Inertia(1.0, np.array([0.1, 0.0, 0.0]), np.diag([1e-9, 1 / 3, 1 / 3]))
    robot = ismo.Robot(model, joint_limits=nominal.joint_limits)
    for digits in (3, 4, 6):
        path = write_urdf(robot, tmp_path / f"rod{digits}.urdf", digits=digits)
        ismo.Robot.from_urdf(path)  # the checks pass after rounding


def test_identify_then_estimate_reaches_the_noise_floor(arm_case) -> None:
    truth, log, result = arm_case
    gains = ismo.ISMOGains.paper()

    def residual(robot: ismo.Robot) -> float:
        obs = ismo.IntegralSlidingModeObserver(robot, gains, DT, filter_time_constant=0.03)
        est = obs.estimate(log.q[:6000], log.tau[:6000]).tau_ext
        return float(np.sqrt(np.mean(est[1000:] ** 2)))

    floor = residual(truth)
    nominal = residual(ismo.Robot.paper_arm())
    identified = residual(result.robot)
    assert identified < 1.2 * floor + 0.01
    assert nominal > 5 * identified


def test_missing_velocity_costs_a_note_but_works() -> None:
    truth = _true_arm()
    t, q, v, a = _trajectory(3, 12.0)
    log = _log(truth, t, q, v, a, velocity=False)
    with pytest.warns(UserWarning, match="no velocity column"):
        res = identify(ismo.Robot.paper_arm(), log, validation="time", settings=WEAK)
    assert res.rms_validation is not None and res.rms_validation.max() < 0.05


def test_time_and_phase_splits() -> None:
    truth = _true_arm()
    t, q, v, a = _trajectory(3, 12.0)
    log = _log(truth, t, q, v, a, noise=0.02)
    res = identify(ismo.Robot.paper_arm(), log, validation="time", settings=WEAK)
    assert res.split.kind == "time"
    assert res.split.validation is not None
    assert res.split.validation[0] == pytest.approx(0.5 + 0.7 * 11.0, abs=0.01)
    res2 = identify(ismo.Robot.paper_arm(), log, validation=(4.0, 6.0), settings=WEAK)
    assert res2.split.kind == "phase" and res2.split.validation == (4.0, 6.0)
    assert res2.split.validation_samples == pytest.approx(2.0 * 200, abs=2)
    assert res2.rms_validation is not None and res2.rms_validation.mean() < 0.05
    assert "validation" in res2.report() and "| mean |" in res2.report()


def test_model_torque_is_the_prediction_the_rms_measures(arm_case) -> None:
    _, log, result = arm_case
    data, _ = prepare_as_fitted(log, result)
    err = data.tau - model_torque(result.robot, data)
    np.testing.assert_allclose(np.sqrt(np.mean(err**2, axis=0)), result.rms_train, rtol=1e-9)
    # held-fixed friction with another ε than the data's sign: tanh of the filtered q̇
    other = ismo.Friction(viscous=[0.0] * 3, coulomb=[1.0] * 3, sign_velocity=0.1)
    robot = result.robot.with_friction(other)
    friction_part = model_torque(robot, data) - model_torque(robot.with_friction(None), data)
    np.testing.assert_allclose(friction_part, np.tanh(data.velocity / 0.1), atol=1e-12)


def test_extrapolation_tells_a_replay_from_unseen_motion() -> None:
    truth = _true_arm()
    # A trajectory with a 4 s period: the last 30 % replays what the fit saw.
    t, q, v, a = _trajectory(3, 12.0, freqs=(0.25, 0.5, 0.75))
    replay = identify(ismo.Robot.paper_arm(), _log(truth, t, q, v, a, noise=0.02),
                      validation="time", settings=WEAK)  # fmt: skip
    assert replay.extrapolation is not None
    assert np.all((replay.extrapolation > 0.8) & (replay.extrapolation < 1.25))
    # The same arm moving gently except for a wide swing inside the held-out window.
    envelope = 0.3 + 1.2 * np.exp(-(((t - 5.0) / 0.6) ** 2))
    q2 = envelope[:, None] * q
    v2 = np.gradient(q2, DT, axis=0)
    a2 = np.gradient(v2, DT, axis=0)
    swing = identify(ismo.Robot.paper_arm(), _log(truth, t, q2, v2, a2, noise=0.02),
                     validation=(4.0, 6.0), settings=WEAK)  # fmt: skip
    assert swing.extrapolation is not None and swing.extrapolation.max() > 1.5
    assert swing.prediction_std_validation is not None
    assert np.all(swing.prediction_std_train > 0.0)
    assert "extrapolation" in swing.report()
    full = identify(ismo.Robot.paper_arm(), _log(truth, t, q, v, a), validation=None,
                    settings=WEAK)  # fmt: skip
    assert full.extrapolation is None and full.prediction_std_validation is None


# ---------------------------------------------------------------------- bad input
def test_too_short_log_is_an_error() -> None:
    truth = _true_arm()
    t, q, v, a = _trajectory(3, 0.8)
    with pytest.raises(IdentificationError, match="too short"):
        identify(ismo.Robot.paper_arm(), _log(truth, t, q, v, a), validation=None)


def test_poorly_excited_log_warns_with_the_condition_number() -> None:
    truth = _true_arm()
    # Every joint on the same single slow sine: the columns are nearly collinear.
    t, q, v, a = _trajectory(3, 12.0, amp=0.3, freqs=(0.2,))
    log = _log(truth, t, q, v, a, noise=0.01)
    with pytest.warns(PoorExcitationWarning, match=r"condition number \d"):
        res = identify(
            ismo.Robot.paper_arm(), log, validation=None,
            settings=IdentificationSettings(condition_warning=20.0, min_motion=0.01),
        )  # fmt: skip
    assert res.condition_number > 20.0


def test_joint_without_motion_is_reported_not_invented() -> None:
    truth = _true_arm()
    t, q, v, a = _trajectory(3, 12.0, still=(2,))
    log = _log(truth, t, q, v, a, noise=0.01)
    with pytest.warns(UserWarning, match="joint3"):
        res = identify(ismo.Robot.paper_arm(), log, validation=None, settings=WEAK)
    assert res.unidentified_joints == ("joint3",)
    fric = {p.name: p for p in res.parameters}
    for term in ("viscous", "coulomb", "offset"):
        p = fric[f"{term}[joint3]"]
        assert not p.identified and p.value == p.prior == 0.0
    assert res.friction.viscous[2] == 0.0
    assert "joint3" in res.report()
    # Joint 3's reaction torque still reveals body 3, but with only joint 1 moving not
    # every combination of the seven base parameters is seen: the rest are the prior's.
    t, q, v, a = _trajectory(3, 12.0, still=(1, 2))
    with pytest.warns(UserWarning, match="joint2"):
        res = identify(ismo.Robot.paper_arm(), _log(truth, t, q, v, a, noise=0.01),
                       validation=None, settings=WEAK)  # fmt: skip
    flags = [p.identified for p in res.parameters[: res.base.count]]
    assert flags.count(False) >= 1


def test_joint_mismatch_and_unknown_payload_frame_are_errors() -> None:
    truth = _true_arm()
    t, q, v, a = _trajectory(3, 4.0)
    log = _log(truth, t, q, v, a)
    other = Log(
        t=log.t,
        q=log.q,
        tau=log.tau,
        joint_names=("a", "b", "c"),
        source="x",
        dt=DT,
        velocity=log.velocity,
    )
    with pytest.raises(IdentificationError, match="joints"):
        identify(ismo.Robot.paper_arm(), other)
    with pytest.raises(UnknownFrameError, match="no_such_frame"):
        identify(ismo.Robot.paper_arm(), log, payload_frame="no_such_frame")


def test_negative_viscous_fit_is_clamped_with_a_warning() -> None:
    robot = ismo.Robot.paper_arm()
    t, q, v, a = _trajectory(3, 12.0)
    log = _log(robot, t, q, v, a)
    tau = log.tau - 0.2 * v * np.array([1.0, 0.0, 0.0])  # a "negative viscous" on joint 1
    bad = Log(t=t, q=q, tau=tau, joint_names=robot.joint_names, source="neg", dt=DT, velocity=v)
    with pytest.warns(UserWarning, match="negative"):
        res = identify(robot, bad, validation=None, settings=WEAK)
    assert res.friction.viscous[0] == 0.0
    assert any("clamped" in w for w in res.warnings)


# ---------------------------------------------------------------------- payload
def test_payload_is_identified_with_the_base_model_fixed() -> None:
    robot = ismo.Robot.paper_arm()
    loaded = robot.with_payload("link3", 1.5, com=[0.05, 0.02, 0.0])
    t, q, v, a = _trajectory(3, 12.0)
    log = _log(loaded, t, q, v, a, noise=0.02)
    # The planar arm never turns the payload about x or y: those parameters are unseen.
    with pytest.warns(PoorExcitationWarning, match="payload"):
        res = identify(robot, log, payload_frame="link3", validation=None)
    assert not all(p.identified for p in res.parameters)
    assert res.payload is not None
    assert res.payload.mass == pytest.approx(1.5, rel=0.02)
    assert res.prediction_std_train.shape == (3,) and np.all(res.prediction_std_train > 0.0)
    assert np.allclose(res.payload.com[:2], [0.05, 0.02], atol=0.005)
    m_true = loaded.mass_matrix(q[100])
    assert np.abs(res.robot.mass_matrix(q[100]) - m_true).max() < 0.02 * np.abs(m_true).max()


# ---------------------------------------------------------------------- excite
def test_excite_stays_within_limits_and_starts_at_rest(tmp_path: Path) -> None:
    robot = ismo.Robot.paper_arm()
    s = ExcitationSettings(
        duration=8.0, period=4.0, harmonics=3, iterations=30, starts=5, samples=40
    )
    traj = excite(robot, settings=s)
    lower, upper = robot.position_limits
    assert np.all(traj.q >= lower) and np.all(traj.q <= upper)
    assert np.all(np.abs(traj.velocity) <= s.velocity_fraction * robot.velocity_limits * (1 + 1e-9))
    assert np.all(np.abs(traj.acceleration) <= 3.0 * robot.velocity_limits * (1 + 1e-9))
    assert np.allclose(traj.velocity[0], 0.0, atol=1e-12) and np.allclose(
        traj.velocity[-1], 0.0, atol=1e-9
    )
    assert np.allclose(traj.acceleration[0], 0.0, atol=1e-12) and np.allclose(traj.q[-1], traj.q[0])
    assert 1.0 < traj.condition_number < 1e3
    # Velocity and acceleration are the derivatives of the position.
    assert np.allclose(np.gradient(traj.q, s.dt, axis=0)[1:-1], traj.velocity[1:-1], atol=1e-4)
    path = write_trajectory(traj, tmp_path / "traj.csv")
    header = path.read_text().splitlines()[0].split(",")
    assert header[:2] == ["t", "q_joint1"] and len(header) == 1 + 3 * 3


# ---------------------------------------------------------------------- friction file
def test_friction_toml_round_trip(tmp_path: Path) -> None:
    from ismo.errors import ConfigError
    from ismo.io.config import load_friction, save_friction

    fric = ismo.Friction([0.1, 0.2], [0.3, 0.4], offset=[-0.1, 0.05], sign_velocity=0.02)
    path = save_friction(fric, ["a", "b"], tmp_path / "f.toml")
    assert load_friction(path, ["a", "b"]) == fric
    swapped = load_friction(path, ["b", "a"])
    assert swapped.viscous.tolist() == [0.2, 0.1]
    with pytest.raises(ConfigError, match="joints"):
        load_friction(path, ["a", "c"])


def test_torque_hold_aligns_a_held_command_with_the_motion() -> None:
    # A plant driven by a torque held over each 1 ms sample (RK4, ismo.simulate): the
    # command acts half a sample after the state it is logged with.
    truth = _true_arm()
    t_ref, q_ref, v_ref, a_ref = _trajectory(3, 5.0)

    def controller(t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        k = min(int(round(t / DT)), t_ref.size - 1)
        acc = a_ref[k] + 400.0 * (q_ref[k] - q) + 40.0 * (v_ref[k] - v)
        return truth.inverse_dynamics(q, v, acc)

    sim = ismo.simulate(truth, controller, q0=q_ref[0], v0=v_ref[0], duration=5.0, dt=DT,
                        substeps=1)  # fmt: skip
    log = Log(t=sim.t, q=sim.q, tau=sim.tau, joint_names=truth.joint_names, source="zoh",
              dt=DT, velocity=sim.velocity)  # fmt: skip

    def viscous_error(hold: bool) -> float:
        settings = IdentificationSettings(prior_weight=1.0, torque_hold=hold)
        res = identify(ismo.Robot.paper_arm(), log, validation=None, settings=settings)
        return float(np.abs(res.friction.viscous - truth.friction.viscous).max())

    held = viscous_error(True)
    assert held < 1e-3 and held < 0.1 * viscous_error(False)
    with pytest.raises(ismo.InvalidParameterError, match="torque_hold"):
        IdentificationSettings(torque_hold="yes")  # type: ignore[arg-type]


def test_a_log_on_its_own_timestamps_is_resampled_with_a_note() -> None:
    truth = _true_arm()
    t, q, v, a = _trajectory(3, 6.0)
    log = _log(truth, t, q, v, a)
    jittered = Log(
        t=t + 2e-4 * np.sin(37.0 * t), q=q, tau=log.tau, joint_names=truth.joint_names,
        source="jitter", dt=DT, velocity=v,
    )  # fmt: skip
    with pytest.warns(UserWarning, match="not on a uniform grid"):
        res = identify(ismo.Robot.paper_arm(), jittered, validation=None, settings=WEAK)
    assert res.rms_train.max() < 0.05


def test_rotor_inertia_is_recovered_where_the_links_do_not_span_it() -> None:
    # The planar arm's joint 1 armature adds to M11 exactly what link 1's Izz adds
    # (spanned: fitted, not identified); joints 2 and 3 are told apart by M12, M13.
    arm = np.array([0.0, 0.05, 0.02])
    truth = _true_arm().with_armature(arm)
    t, q, v, a = _trajectory(3, 20.0)
    log = _log(truth, t, q, v, a, noise=0.05)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = identify(ismo.Robot.paper_arm(), log, validation=None, settings=WEAK)
        held = identify(
            ismo.Robot.paper_arm(), log, validation=None, settings=WEAK, armature="robot"
        )
    got = {p.name: p for p in res.parameters if p.name.startswith("armature")}
    assert not got["armature[joint1]"].identified
    for j in (2, 3):
        p = got[f"armature[joint{j}]"]
        assert p.identified and abs(p.value - arm[j - 1]) < 0.003, p
    assert np.all(res.robot.armature >= 0.0)
    # The torque error with the armature fitted is at the noise floor; held at 0 it is not.
    assert res.rms_train.max() < 0.02
    assert held.rms_train.max() > 2 * res.rms_train.max()


def test_prior_weight_and_sign_are_chosen_by_cross_validation() -> None:
    truth = _true_arm()
    t, q, v, a = _trajectory(3, 12.0)
    log = _log(truth, t, q, v, a, noise=0.02)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = identify(ismo.Robot.paper_arm(), log, validation="time")
    sel = res.selection
    assert sel is not None and sel.rule == "cv"
    assert res.prior_weight == sel.prior_weight == sel.weights[int(np.argmin(sel.scores))]
    # The URDF is wrong here (the truth's links differ), so the data ask for a weak prior.
    assert res.prior_weight <= 1e3
    assert sel.sign_scores.shape == (len(SIGN_CANDIDATES), 3)
    pairs = zip(sel.sign_velocity, sel.dead_band, strict=True)
    picked = [SIGN_CANDIDATES.index((e, d)) for e, d in pairs]
    assert picked == list(np.argmin(sel.sign_scores, axis=0))
    assert "Prior weight chosen by the data" in " ".join(res.warnings)


def test_several_logs_fit_together_and_rows_cut_segments() -> None:
    truth = _true_arm()
    t, q, v, a = _trajectory(3, 12.0)
    log = _log(truth, t, q, v, a, noise=0.02)
    first, second = log.rows(1, 6000), log.rows(6001, len(log))
    assert len(first) == 6000 and first.t[0] == log.t[0] and second.t[0] == log.t[6000]
    with pytest.raises(ismo.errors.InvalidParameterError, match="counted from 1"):
        log.rows(0, 10)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        both = identify(ismo.Robot.paper_arm(), [first, second], validation="time", settings=WEAK)
    assert " + " in both.source
    assert both.rms_validation is not None and both.rms_validation.max() < 0.05
    with pytest.raises(ismo.errors.InvalidParameterError, match="one log"):
        identify(ismo.Robot.paper_arm(), [first, second], validation=(1.0, 2.0))
