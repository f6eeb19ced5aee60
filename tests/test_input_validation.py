"""Bad arrays, logs, gains and units: each gets an IsmoError naming the argument, joint or sample.

Decisions tested here (docs/reliability.md, "Bad input"):
    * ``estimate`` refuses a single sample (issue 8); ``reset``/``update`` take one;
    * a LOG with one sample is refused by ``read_log`` (and so by the CLI): dt cannot be
      inferred from a single timestamp.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import ismo
from ismo import (
    ConfigError,
    InvalidParameterError,
    IsmoError,
    LogFormatError,
    NonFiniteError,
    ShapeError,
)
from ismo.cli import main
from ismo.errors import ImplausibleInputError
from ismo.io.config import load_gains, save_gains
from ismo.io.logs import ResampledLogWarning, read_log, write_log
from ismo.model.plausibility import check_positions_plausible
from ismo.model.robot import robots_dir
from ismo.sim.scenarios import paper_scenario

URDF = robots_dir() / "paper_arm.urdf"


@pytest.fixture(scope="module")
def sim() -> ismo.SimulationResult:
    """0.2 s (201 samples) of the Section IV run."""
    return paper_scenario("sin", duration=0.2, onsets=(0.05,)).run(substeps=2)


@pytest.fixture
def observer(paper_arm) -> ismo.IntegralSlidingModeObserver:
    return ismo.IntegralSlidingModeObserver(paper_arm, ismo.ISMOGains.paper(), 1e-3)


# ------------------------------------------------------------------ arrays
@pytest.mark.parametrize(
    ("q_shape", "tau_shape", "bad"),
    [
        ((10, 4), (10, 3), "q"),
        ((10, 3), (10, 2), "tau"),
        ((30,), (10, 3), "q"),
        ((10, 3, 1), (10, 3), "q"),
        ((0, 3), (0, 3), "q"),
        ((10, 3), (9, 3), "tau"),
        ((), (10, 3), "q"),
    ],
)
def test_estimate_wrong_shapes_name_the_argument(observer, q_shape, tau_shape, bad):
    q = np.zeros(q_shape)
    tau = np.zeros(tau_shape)
    with pytest.raises(ShapeError) as info:
        observer.estimate(q, tau)
    assert info.value.name == bad
    assert f"'{bad}'" in str(info.value)


def test_estimate_refuses_non_numeric(observer):
    with pytest.raises(ShapeError, match="'q'.*numeric"):
        observer.estimate([["a", "b", "c"]], np.zeros((1, 3)))


def test_update_wrong_shape_and_before_reset(observer, sim):
    with pytest.raises(ismo.ObserverStateError, match="reset"):
        observer.update(sim.q[0], sim.tau[0])
    observer.reset(sim.q[0])
    with pytest.raises(ShapeError, match="'tau'"):
        observer.update(sim.q[0], np.zeros(2))
    with pytest.raises(ShapeError, match="'q'"):
        observer.update(np.zeros((3, 1)), sim.tau[0])


def test_single_sample_is_refused_by_estimate(observer, sim):
    with pytest.raises(ShapeError, match=r"N >= 2.*reset\(q0\) and update"):
        observer.estimate(sim.q[:1], sim.tau[:1])
    # the streaming path takes one sample: the same numbers as the first of a longer log
    observer.reset(sim.q[0])
    step = observer.update(sim.q[0], sim.tau[0])
    res = observer.estimate(sim.q[:2], sim.tau[:2])
    np.testing.assert_array_equal(step.tau_ext, res.tau_ext[0])
    np.testing.assert_array_equal(step.velocity, res.velocity[0])


@pytest.mark.parametrize("which", ["q", "tau"])
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_sample_is_named(observer, sim, which, value):
    q, tau = sim.q.copy(), sim.tau.copy()
    (q if which == "q" else tau)[17, 2] = value
    with pytest.raises(NonFiniteError) as info:
        observer.estimate(q, tau)
    assert info.value.name == which
    assert info.value.index == (17, 2)
    assert "sample 17" in str(info.value)
    # and in streaming
    observer.reset(sim.q[0])
    for k in range(17):
        observer.update(sim.q[k], sim.tau[k])
    with pytest.raises(NonFiniteError) as info:
        observer.update(q[17], tau[17])
    assert info.value.name == which
    assert "sample 17" in str(info.value)


@pytest.mark.parametrize("dt", [0.0, -1e-3, math.nan, math.inf, "fast", [1e-3, 1e-3]])
def test_bad_dt_is_refused(paper_arm, dt):
    with pytest.raises(InvalidParameterError, match="'dt'"):
        ismo.IntegralSlidingModeObserver(paper_arm, ismo.ISMOGains.paper(), dt)


# ------------------------------------------------------------------ logs
def csv_log(path: Path, t, q, tau, names=("joint1", "joint2", "joint3")) -> Path:
    return write_log(path, np.asarray(t), np.asarray(q), np.asarray(tau), list(names))


def test_empty_and_single_sample_logs(paper_arm, sim, tmp_path):
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    with pytest.raises(LogFormatError, match="empty"):
        read_log(empty, paper_arm)
    header_only = tmp_path / "header.csv"
    header_only.write_text("t,q_joint1,q_joint2,q_joint3,tau_joint1,tau_joint2,tau_joint3\n")
    with pytest.raises(LogFormatError, match="no data rows"):
        read_log(header_only, paper_arm)
    for suffix in (".csv", ".npz"):
        one = write_log(
            tmp_path / f"one{suffix}", sim.t[:1], sim.q[:1], sim.tau[:1], paper_arm.joint_names
        )
        with pytest.raises(LogFormatError) as info:
            read_log(one, paper_arm)
        assert "1 sample" in str(info.value)
        assert "dt" in str(info.value)
    zero = write_log(
        tmp_path / "zero.npz", sim.t[:0], sim.q[:0], sim.tau[:0], paper_arm.joint_names
    )
    with pytest.raises(LogFormatError, match="0 sample"):
        read_log(zero, paper_arm)


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
@pytest.mark.parametrize(("col", "value"), [("q", math.nan), ("tau", math.inf), ("t", math.nan)])
def test_non_finite_log_value_names_column_and_sample(paper_arm, sim, tmp_path, suffix, col, value):
    t, q, tau = sim.t.copy(), sim.q.copy(), sim.tau.copy()
    if col == "t":
        t[33] = value
        expected = "'t'"
    else:
        (q if col == "q" else tau)[33, 1] = value
        expected = f"'{col}_joint2'"
    path = write_log(tmp_path / f"bad{suffix}", t, q, tau, paper_arm.joint_names)
    with pytest.raises(LogFormatError) as info:
        read_log(path, paper_arm)
    assert "sample 33" in str(info.value)
    assert expected in str(info.value)


@pytest.mark.parametrize("kind", ["backwards", "repeat"])
def test_timestamps_must_increase(paper_arm, sim, tmp_path, kind):
    t = sim.t.copy()
    if kind == "backwards":
        t[50] = t[48]
    else:
        t[50] = t[49]
    path = csv_log(tmp_path / "t.csv", t, sim.q, sim.tau)
    with pytest.raises(LogFormatError) as info:
        read_log(path, paper_arm)
    assert "sample 50" in str(info.value)
    assert "sample 49" in str(info.value)
    assert "sort the log or drop duplicates" in str(info.value)


def test_corrupt_files_are_log_format_errors(paper_arm, sim, tmp_path):
    good = write_log(tmp_path / "good.npz", sim.t, sim.q, sim.tau, paper_arm.joint_names)
    data = good.read_bytes()
    cases = {
        "truncated.npz": data[: len(data) // 2],
        "empty.npz": b"",
        "text.npz": b"t,q\n1,2\n",
        "zipheader.npz": b"PK\x03\x04" + b"\x00" * 40,
        "nul.csv": b"t,q_joint1\x00,x\n1,2,3\n",
        "binary.csv": bytes(range(256)) * 4,
    }
    for name, content in cases.items():
        path = tmp_path / name
        path.write_bytes(content)
        with pytest.raises(LogFormatError) as info:
            read_log(path, paper_arm)
        assert name in str(info.value), name


# ------------------------------------------------------------------ units
def test_positions_in_degrees_are_detected(paper_arm, sim):
    check_positions_plausible(paper_arm, sim.q)  # radians pass
    check_positions_plausible(paper_arm, sim.q[0])  # a single (nv,) sample too
    deg = np.rad2deg(sim.q)
    with pytest.raises(ImplausibleInputError) as info:
        check_positions_plausible(paper_arm, deg, name="log q")
    err = info.value
    assert isinstance(err, IsmoError) and isinstance(err, ValueError)
    # the first sample beyond π + 0.25·2π rad on the first such joint
    lo, hi = paper_arm.position_limits
    margin = 0.25 * (hi - lo)
    bad = np.abs(deg) > hi + margin
    j = int(np.flatnonzero(bad.any(axis=0))[0])
    k = int(np.flatnonzero(bad[:, j])[0])
    assert (err.joint, err.sample, err.value) == (paper_arm.joint_names[j], k, deg[k, j])
    assert "degrees" in str(err) and "deg2rad" in str(err)
    assert "log q" in str(err)


def test_far_out_of_limits_without_a_unit_explanation(paper_arm, sim):
    q = sim.q.copy()
    q[5, 0] = 1e5  # not degrees either: 1e5 rad = 1745 rad in "degrees"
    with pytest.raises(ImplausibleInputError) as info:
        check_positions_plausible(paper_arm, q)
    assert "Check the units" in str(info.value)
    assert info.value.sample == 5
    # small overshoot beyond a limit is tolerated (encoder offset, soft limits)
    q = sim.q.copy()
    q[5, 0] = math.pi + 0.1
    check_positions_plausible(paper_arm, q)


def test_prismatic_millimetres_and_continuous_joints(rng):
    panda = ismo.Robot.from_example_robot_data("panda")  # fingers are prismatic [0, 0.04] m
    lo, hi = panda.position_limits
    q = rng.uniform(lo, hi, size=(20, panda.nv))
    check_positions_plausible(panda, q)
    q_mm = q.copy()
    fingers = [panda.joint_names.index(n) for n in ("panda_finger_joint1", "panda_finger_joint2")]
    q_mm[:, fingers] = 1000.0 * q[:, fingers]
    q_mm[:, fingers[0]] = 30.0  # 30 mm
    with pytest.raises(ImplausibleInputError, match="millimetres") as info:
        check_positions_plausible(panda, q_mm)
    assert info.value.joint == "panda_finger_joint1"
    cont = ismo.Robot.from_example_robot_data("double_pendulum_continuous")
    check_positions_plausible(cont, np.full((3, cont.nv), 1e3))  # may wind up: not checked


def test_cli_refuses_a_log_in_degrees_and_a_single_sample(sim, tmp_path, capsys):
    deg = csv_log(tmp_path / "deg.csv", sim.t, np.rad2deg(sim.q), sim.tau)
    code = main(
        ["estimate", "--urdf", str(URDF), "--log", str(deg), "--out", str(tmp_path / "o.csv")]
    )
    err = capsys.readouterr().err
    assert code == 1
    assert "degrees" in err and "deg.csv" in err
    assert not (tmp_path / "o.csv").exists()
    code = main(
        [
            "estimate",
            "--urdf",
            str(URDF),
            "--log",
            str(deg),
            "--no-unit-check",
            "--out",
            str(tmp_path / "o.csv"),
        ]
    )
    capsys.readouterr()
    assert code == 0
    assert (tmp_path / "o.csv").exists()
    one = csv_log(tmp_path / "one.csv", sim.t[:1], sim.q[:1], sim.tau[:1])
    code = main(["estimate", "--urdf", str(URDF), "--log", str(one)])
    err = capsys.readouterr().err
    assert code == 1
    assert "1 sample" in err and "dt" in err


# ------------------------------------------------------------------ gains and config
@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("alpha_s", 0.0),
        ("rho_s", -1.0),
        ("eps_s", math.nan),
        ("gamma1", math.inf),
        ("gamma2", (1.0, -2.0, 3.0)),
        ("delta_e", -0.1),
        ("delta_u", math.inf),
        ("alpha_s", "x"),
    ],
)
def test_bad_gain_names_the_field(field, value):
    with pytest.raises(InvalidParameterError) as info:
        ismo.ISMOGains.paper().replace(**{field: value})
    assert repr(field) in str(info.value)


def test_wrong_length_per_joint_gain_is_named_when_used_with_a_robot(paper_arm):
    gains = ismo.ISMOGains.paper().replace(gamma1=(100.0, 110.0))
    with pytest.raises(ShapeError) as info:
        ismo.IntegralSlidingModeObserver(paper_arm, gains, 1e-3)
    assert "'gamma1'" in str(info.value)
    assert "(3,)" in str(info.value) and "(2,)" in str(info.value)


def test_toml_unknown_key_and_non_finite_value(tmp_path):
    path = save_gains(ismo.ISMOGains.paper(), tmp_path / "g.toml")
    text = path.read_text()
    path.write_text(text.replace("[gains]", "[gains]\nrho = 3.0"))
    with pytest.raises(ConfigError) as info:
        load_gains(path)
    assert "'rho'" in str(info.value) and "unknown" in str(info.value)
    path.write_text(text.replace("eps_s = 190.0", "eps_s = nan"))
    with pytest.raises(ConfigError, match="eps_s"):
        load_gains(path)
    path.write_text(text.replace("eps_s = 190.0", "eps_s = inf"))
    with pytest.raises(ConfigError, match="eps_s"):
        load_gains(path)
    path.write_text(text.replace('format = "ismo"', 'format = "ismo"\nextra = 1'))
    with pytest.raises(ConfigError, match="'extra'"):
        load_gains(path)


def test_huge_gap_is_refused_even_with_allow_gaps(paper_arm, sim, tmp_path):
    t = sim.t[:20].copy()
    t[10:] += 1e9  # bridging it would allocate 10^12 samples
    path = csv_log(tmp_path / "gap.csv", t, sim.q[:20], sim.tau[:20])
    with pytest.raises(LogFormatError, match="Split the log"):
        read_log(path, paper_arm, allow_gaps=True)
    t = sim.t[:20].copy()
    t[10:] += 0.5  # a 0.5 s dropout is bridged
    path = csv_log(tmp_path / "ok.csv", t, sim.q[:20], sim.tau[:20])
    with pytest.warns(ResampledLogWarning):
        log = read_log(path, paper_arm, allow_gaps=True)
    assert len(log) == int(round((t[-1] - t[0]) / 1e-3)) + 1


def test_timestamps_without_a_finite_period(paper_arm, sim, tmp_path):
    t = np.array([-1e308, 1e308, 1.5e308])
    path = csv_log(tmp_path / "wide.csv", t, sim.q[:3], sim.tau[:3])
    with pytest.raises(LogFormatError, match="no finite sample period"):
        read_log(path, paper_arm, allow_gaps=True)


def test_update_names_the_sample_of_a_non_finite_list(observer, sim):
    observer.reset(sim.q[0])
    observer.update(list(sim.q[0]), list(sim.tau[0]))
    with pytest.raises(ismo.NonFiniteError, match=r"sample 1 \(joint column 1\)"):
        observer.update([0.1, math.inf, 0.3], [0.0, 0.0, 0.0])


def test_degrees_hint_only_when_the_values_look_like_degrees(paper_arm, sim):
    # a joint a little past its limit, or columns in the wrong order: radians, not degrees
    q = sim.q.copy()
    lo, hi = paper_arm.position_limits
    q[7, 1] = hi[1] + 0.3 * (hi[1] - lo[1])  # beyond the margin but below 2π
    assert abs(q[7, 1]) < 2 * math.pi
    with pytest.raises(ImplausibleInputError) as info:
        check_positions_plausible(paper_arm, q)
    assert "degrees" not in str(info.value) and "joint order" in str(info.value)
