"""Tests of ``ismo identify``, ``ismo excite`` and ``--friction`` on the command line."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

import ismo
from ismo.cli import main
from ismo.io.config import load_friction
from ismo.io.logs import write_log
from ismo.model.urdf import robots_dir

URDF = str(robots_dir() / "paper_arm.urdf")


@pytest.fixture(scope="module")
def arm_log(tmp_path_factory) -> Path:
    """A 12 s free-motion CSV log of the paper arm with friction (velocity included)."""
    truth = ismo.Robot.paper_arm(
        friction=ismo.Friction([0.3, 0.2, 0.1], [0.4, 0.3, 0.2], offset=[0.1, 0, -0.1],
                               sign_velocity=0.02)
    )  # fmt: skip
    dt = 1e-3
    t = np.arange(12001) * dt
    q = np.column_stack([np.sin(0.7 * t + k) + 0.5 * np.sin(1.9 * t + 2 * k) for k in range(3)])
    v = np.column_stack(
        [0.7 * np.cos(0.7 * t + k) + 0.95 * np.cos(1.9 * t + 2 * k) for k in range(3)]
    )
    a = np.column_stack(
        [-0.49 * np.sin(0.7 * t + k) - 1.805 * np.sin(1.9 * t + 2 * k) for k in range(3)]
    )
    tau = np.array([truth.inverse_dynamics(q[k], v[k], a[k]) for k in range(t.size)])
    path = tmp_path_factory.mktemp("identify") / "free.csv"
    return write_log(path, t, q, tau, truth.joint_names, v=v)


def test_identify_writes_model_friction_report_and_plot(arm_log, tmp_path, capsys):
    out, fric, rep, fig = (tmp_path / n for n in ("m.urdf", "f.toml", "r.md", "fit.png"))
    code = main(["identify", "--urdf", URDF, "--log", str(arm_log), "--out", str(out),
                 "--friction-out", str(fric), "--report", str(rep), "--plot", str(fig),
                 "--prior-weight", "1"])  # fmt: skip
    assert code == 0
    text = capsys.readouterr().out
    assert "condition number" in text and "validation RMS" in text
    assert "extrapolation of the held-out samples" in text
    robot = ismo.Robot.from_urdf(out)  # passes the inertia checks
    friction = load_friction(fric, robot.joint_names)
    assert np.allclose(friction.viscous, [0.3, 0.2, 0.1], atol=0.02)
    assert np.allclose(friction.offset, [0.1, 0.0, -0.1], atol=0.02)
    assert "| parameter |" in rep.read_text() and fig.stat().st_size > 0
    # Every command that takes a robot takes --friction.
    assert main(["bounds", "--urdf", str(out), "--friction", str(fric), "--samples", "20"]) == 0
    est = tmp_path / "est.csv"
    assert main(["estimate", "--urdf", str(out), "--friction", str(fric), "--log",
                 str(arm_log), "--out", str(est)]) == 0  # fmt: skip
    assert est.is_file()


def test_identify_bad_input_exits_1_with_one_line(arm_log, tmp_path, capsys):
    # A log without the torque columns.
    with arm_log.open() as fh:
        rows = list(csv.reader(fh))
    keep = [i for i, name in enumerate(rows[0]) if not name.startswith("tau_")]
    no_tau = tmp_path / "no_tau.csv"
    with no_tau.open("w", newline="") as fh:
        csv.writer(fh).writerows([[r[i] for i in keep] for r in rows])
    out = str(tmp_path / "m.urdf")
    assert main(["identify", "--urdf", URDF, "--log", str(no_tau), "--out", out]) == 1
    err = capsys.readouterr().err
    assert "tau" in err and len(err.strip().splitlines()) == 1
    # A payload frame that does not exist.
    code = main(["identify", "--urdf", URDF, "--log", str(arm_log), "--out", out,
                 "--payload-identify", "no_such_link"])  # fmt: skip
    assert code == 1 and "no_such_link" in capsys.readouterr().err
    # A robot whose joints the log does not have.
    code = main(["identify", "--robot", "panda", "--remove-subtree", "panda_hand", "--log",
                 str(arm_log), "--out", out])  # fmt: skip
    assert code == 1 and "panda_joint1" in capsys.readouterr().err
    # A velocity column required but missing.
    code = main(["identify", "--urdf", URDF, "--log", str(no_tau), "--v-column", "vel_{joint}",
                 "--out", out])  # fmt: skip
    assert code == 1
    assert not Path(out).exists()


def test_excite_writes_a_playable_csv(tmp_path, capsys):
    out = tmp_path / "traj.csv"
    code = main(["excite", "--urdf", URDF, "--out", str(out), "--duration", "4", "--period",
                 "2", "--harmonics", "3", "--iterations", "20"])  # fmt: skip
    assert code == 0 and "condition number" in capsys.readouterr().out
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert data.shape == (4001, 1 + 3 * 3)
    assert np.allclose(data[0, 4:], 0.0) and np.allclose(data[-1, 1:4], data[0, 1:4])


def test_identify_several_segments_model_file_and_validate(arm_log, tmp_path, capsys):
    out, model, rep, fig = (tmp_path / n for n in ("m.urdf", "m.toml", "v.md", "v.png"))
    code = main(["identify", "--urdf", URDF, "--log", f"{arm_log}:1:6000",
                 "--log", f"{arm_log}:6001:12001", "--out", str(out), "--model-out",
                 str(model), "--prior-weight", "1", "--sign-velocity", "0.02",
                 "--armature", "robot", "--cutoff", "5", "--trim", "0.5"])  # fmt: skip
    assert code == 0
    text = capsys.readouterr().out
    assert "prior weight: 1 [-] (given)" in text
    from ismo.io.model_file import load_model_file

    content = load_model_file(model)
    assert content.friction is not None and content.urdf == "m.urdf"
    np.testing.assert_allclose(content.friction.viscous, [0.3, 0.2, 0.1], atol=0.02)
    # validate: the identified model on the log, both protocols, a table and a figure.
    for protocol in ("band", "raw"):
        code = main(["validate", "--urdf", str(out), "--model-file", str(model), "--log",
                     str(arm_log), "--protocol", protocol, "--report", str(rep), "--plot",
                     str(fig)])  # fmt: skip
        assert code == 0
        table = capsys.readouterr().out
        assert "| joint | RMS [N m] | relative error [%] |" in table
        rms = [float(line.split("|")[2]) for line in table.splitlines()
               if line.startswith("| joint") and "RMS" not in line]  # fmt: skip
        # raw: the unfiltered torque and the filter's end transients (no trim), as theirs
        assert rms and max(rms) < (0.05 if protocol == "band" else 0.1), table
        assert fig.stat().st_size > 0
    # An output that is an input is refused before any work.
    assert main(["identify", "--urdf", URDF, "--log", str(arm_log), "--out", str(out),
                 "--model-out", str(arm_log)]) == 1  # fmt: skip
    assert "is the input --" in capsys.readouterr().err
    assert main(["identify", "--urdf", URDF, "--log", f"{arm_log}:0:5", "--out", str(out)]) == 1
    assert "FIRST < LAST" in capsys.readouterr().err


def test_drive_gains_from_a_loaded_and_an_unloaded_current_log(tmp_path, capsys):
    # The paper arm driven by currents i = τ/K, once bare and once with 1.5 kg at link3.
    k = np.array([8.0, 5.0, 3.0])
    bare = ismo.Robot.paper_arm()
    loaded = bare.with_payload("link3", 1.5, com=[0.05, 0.01, 0.0])
    dt = 2e-3
    t = np.arange(10001) * dt
    w = (0.7, 1.3, 2.1)
    q = np.column_stack([np.sin(w[j] * t + j) + 0.4 * np.sin(2.3 * w[j] * t) for j in range(3)])
    v = np.column_stack([w[j] * np.cos(w[j] * t + j) + 0.92 * w[j] * np.cos(2.3 * w[j] * t)
                         for j in range(3)])  # fmt: skip
    a = np.column_stack([-(w[j] ** 2) * (np.sin(w[j] * t + j) + 2.116 * np.sin(2.3 * w[j] * t))
                         for j in range(3)])  # fmt: skip
    paths = []
    for name, robot in (("bare", bare), ("loaded", loaded)):
        tau = np.array([robot.inverse_dynamics(q[i], v[i], a[i]) for i in range(t.size)])
        paths.append(write_log(tmp_path / f"{name}.csv", t, q, tau / k, bare.joint_names, v=v))
    model = tmp_path / "gains.toml"
    code = main(["identify", "--urdf", URDF, "--log", str(paths[0]), "--drive-gains",
                 "--loaded-log", str(paths[1]), "--payload-mass", "1.5",
                 "--gains-payload-frame", "link3", "--model-out", str(model)])  # fmt: skip
    assert code == 0, capsys.readouterr().err
    from ismo.io.model_file import load_model_file

    gains = load_model_file(model).drive_gains
    assert gains is not None
    # Joint 1's gain: only the payload's inertia about a fixed axis tells it; all within 2 %.
    np.testing.assert_allclose(gains, k, rtol=0.02)
    assert main(["identify", "--urdf", URDF, "--log", str(paths[0]), "--drive-gains"]) == 1
    assert "--loaded-log" in capsys.readouterr().err
