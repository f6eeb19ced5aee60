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
