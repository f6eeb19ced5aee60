"""Rotor inertia (Robot.with_armature), the Coulomb dead band, the model file."""

from __future__ import annotations

import numpy as np
import pytest

import ismo
from ismo.errors import ConfigError, InvalidParameterError
from ismo.io.model_file import ModelFile, load_model_file, save_model_file
from ismo.model.friction import signum


def test_armature_is_in_m_rnea_aba_and_m_times_x(bare, rng):
    arm = np.linspace(0.1, 0.7, bare.nv)
    rob = bare.with_armature(arm)
    q = rng.uniform(-1, 1, bare.nv)
    v = rng.normal(size=bare.nv)
    a = rng.normal(size=bare.nv)
    np.testing.assert_allclose(rob.mass_matrix(q) - bare.mass_matrix(q), np.diag(arm), atol=1e-12)
    tau = rob.inverse_dynamics(q, v, a)
    np.testing.assert_allclose(tau - bare.inverse_dynamics(q, v, a), arm * a, atol=1e-10)
    np.testing.assert_allclose(rob.forward_dynamics(q, v, tau), a, atol=1e-9)
    np.testing.assert_allclose(rob.dynamics().mass_times(q, a), rob.mass_matrix(q) @ a, atol=1e-10)
    np.testing.assert_array_equal(bare.armature, np.zeros(bare.nv))  # the input is unchanged
    np.testing.assert_array_equal(rob.armature, arm)
    # Edits and other friction keep it (the URDF cannot carry it).
    np.testing.assert_array_equal(rob.with_friction(None).armature, arm)
    loaded = rob.with_payload("panda_link8", 1.0)
    np.testing.assert_array_equal(loaded.armature, arm)


def test_armature_refuses_negative_and_wrong_length(bare):
    with pytest.raises(InvalidParameterError, match="panda_joint2"):
        bare.with_armature([0.0, -0.1, 0, 0, 0, 0, 0])
    with pytest.raises(ismo.errors.ShapeError):
        bare.with_armature([0.1, 0.2])


def test_dead_band_sign_is_zero_at_rest_and_hard_beyond():
    v = np.array([[-0.2, -0.005, 0.0, 0.004, 0.2]])
    np.testing.assert_array_equal(signum(v, 0.0, 0.01), [[-1, 0, 0, 0, 1]])
    np.testing.assert_array_equal(signum(v, 0.0, 0.0), np.sign(v))
    smooth = signum(v, 0.05, 0.01)
    np.testing.assert_allclose(smooth, np.tanh(np.sign(v) * np.maximum(np.abs(v) - 0.01, 0) / 0.05))
    f = ismo.Friction([0.0] * 5, [2.0] * 5, dead_band=0.01)
    np.testing.assert_array_equal(f(v[0]), [-2, 0, 0, 0, 2])


def test_model_file_round_trips_exactly_and_reorders(bare, tmp_path, rng):
    names = bare.joint_names
    fric = ismo.Friction(
        rng.uniform(0, 1, 7),
        rng.uniform(0, 1, 7),
        offset=rng.normal(size=7),
        sign_velocity=0.02,
        dead_band=rng.uniform(0, 0.01, 7),
    )
    arm = rng.uniform(0, 0.5, 7)
    gains = rng.uniform(5, 15, 7)
    path = save_model_file(
        tmp_path / "m.toml", names, friction=fric, armature=arm, drive_gains=gains, urdf="p.urdf"
    )
    back = load_model_file(path)
    assert back.friction == fric and back.urdf == "p.urdf"
    np.testing.assert_array_equal(back.armature, arm)
    np.testing.assert_array_equal(back.drive_gains, gains)
    robot = back.apply(bare)
    assert robot.friction == fric
    np.testing.assert_array_equal(robot.armature, arm)
    # Written in another joint order, it applies to the same joints.
    order = list(range(7))[::-1]
    rev = save_model_file(
        tmp_path / "r.toml",
        [names[i] for i in order],
        friction=fric.subset(order),
        armature=arm[order],
        drive_gains=gains[order],
    )
    again = load_model_file(rev)
    assert again.apply(bare).friction == fric
    assert again.gains_for(names) == tuple(gains)
    # A friction file alone is a model file.
    from ismo.io.config import save_friction

    only = load_model_file(save_friction(fric, names, tmp_path / "f.toml"))
    assert only.friction == fric and only.armature is None and only.drive_gains is None


def test_model_file_errors_say_what_to_fix(bare, tmp_path):
    with pytest.raises(ConfigError, match="armature must be >= 0"):
        ModelFile(("a", "b"), armature=[0.1, -1.0])
    with pytest.raises(ConfigError, match="2 finite numbers"):
        ModelFile(("a", "b"), drive_gains=[1.0])
    path = save_model_file(tmp_path / "m.toml", ["a", "b"], armature=[0.1, 0.2])
    with pytest.raises(ConfigError, match="ismo identify --model-out"):
        load_model_file(path).apply(bare)
    (tmp_path / "x.toml").write_text(
        'format = "ismo"\nversion = 1\n[model]\njoints = ["a"]\nmass = [1]\n'
    )
    with pytest.raises(ConfigError, match="unknown key"):
        load_model_file(tmp_path / "x.toml")


def test_cli_model_file_sets_armature_friction_and_drive_gains(tmp_path):
    from ismo.cli import build_parser, model_file_gains, robot_from_args

    robot = ismo.Robot.paper_arm()
    path = save_model_file(
        tmp_path / "m.toml", robot.joint_names, armature=[0.1, 0.2, 0.3], drive_gains=[2, 3, 4]
    )
    args = build_parser().parse_args(
        ["estimate", "--robot", "panda", "--log", "x.csv", "--model-file", str(path)]
    )
    args.robot, args.urdf = None, ismo.model.urdf.robots_dir() / "paper_arm.urdf"
    built = robot_from_args(args)
    np.testing.assert_array_equal(built.armature, [0.1, 0.2, 0.3])
    assert model_file_gains(args, built) == (2.0, 3.0, 4.0)
