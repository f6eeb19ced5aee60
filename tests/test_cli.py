"""The ``ismo`` command line, run end to end by subprocess on generated logs."""

from __future__ import annotations

import argparse
import ast
import csv
import dataclasses
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import ismo
from ismo.cli import build_parser, main, run_observer
from ismo.errors import InvalidParameterError, MissingDependencyError
from ismo.io.gain_cache import default_gains
from ismo.io.logs import estimates_columns, read_log, write_log
from ismo.model.robot import robots_dir
from ismo.sim.scenarios import paper_scenario

URDF = robots_dir() / "paper_arm.urdf"


def run_cli(*args: str | Path, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run(
        [sys.executable, "-m", "ismo", *map(str, args)],
        capture_output=True,
        text=True,
        env=env,
        cwd=cwd,
        timeout=120,
    )


@pytest.fixture(scope="module")
def sim() -> ismo.SimulationResult:
    """0.4 s (401 samples) of the Section IV run with a sinusoidal pulse at 0.05 s."""
    return paper_scenario("sin", duration=0.4, onsets=(0.05,)).run(substeps=2)


@pytest.fixture(scope="module")
def logs(tmp_path_factory, sim, paper_arm) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("logs")
    names = paper_arm.joint_names
    out = {
        "csv": write_log(
            d / "run.csv",
            sim.t,
            sim.q,
            sim.tau,
            names,
            tau_ext=sim.tau_ext,
            v=sim.velocity,
            extra={"motor_temp": np.zeros(len(sim.t))},
        ),
        "npz": write_log(d / "run.npz", sim.t, sim.q, sim.tau, names),
    }
    try:
        import rosbags  # noqa: F401
    except ImportError:
        return out
    from test_io import write_bag

    out["rosbag"] = write_bag(d / "bag", sim.t, sim.q, sim.tau, list(names), storage="mcap")
    return out


def library_estimate(robot: ismo.Robot, path: Path) -> ismo.ObserverResult:
    log = read_log(path, robot)
    obs = ismo.IntegralSlidingModeObserver(robot, ismo.ISMOGains.paper(), dt=log.dt)
    return obs.estimate(log.q, log.tau, t0=float(log.t[0]))


def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    with path.open() as fh:
        header = next(csv.reader(fh))
    return header, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


@pytest.mark.parametrize("fmt", ["csv", "npz", "rosbag"])
def test_estimate_matches_library(fmt, logs, paper_arm, tmp_path):
    if fmt not in logs:
        pytest.skip("rosbags (extra ismo[ros]) is not installed")
    out = tmp_path / "est.csv"
    r = run_cli("estimate", "--urdf", URDF, "--log", logs[fmt], "--out", out)
    assert r.returncode == 0, r.stderr
    assert f"estimates: {out}" in r.stdout
    header, data = read_csv(out)
    assert header == estimates_columns(paper_arm.joint_names)
    ref = library_estimate(paper_arm, logs[fmt])
    assert data.shape == (len(ref), 1 + 3 * paper_arm.nv + 2)
    np.testing.assert_array_equal(data[:, 10], ref.valid)
    np.testing.assert_array_equal(data[:, 11], ref.faults)
    np.testing.assert_allclose(data[:, 0], ref.t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(data[:, 1:4], ref.velocity, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(data[:, 4:7], ref.tau_ext, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(data[:, 7:10], ref.sliding, rtol=1e-12, atol=1e-12)
    if fmt == "csv":
        assert "ignored: motor_temp" in r.stdout
        assert "against the log's reference" in r.stdout and "bias [N m]" in r.stdout


def test_estimate_npz_output_plot_and_gains(logs, paper_arm, tmp_path):
    gains = tmp_path / "gains.toml"
    gains.write_text(
        'format = "ismo"\nversion = 1\n[gains]\nalpha_s = 10.0\nrho_s = 240.0\n'
        "eps_s = 190.0\ngamma1 = 112.0\ngamma2 = 150.0\ndelta_e = 0.2\ndelta_s = 0.1\n"
        "delta_u = 0.3\n"
    )
    out = tmp_path / "est.npz"
    png = tmp_path / "fig.png"
    r = run_cli(
        "estimate", "--urdf", URDF, "--log", logs["csv"], "--out", out,
        "--plot", png, "--gains", gains, "--discretization", "euler",
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"
    log = read_log(logs["csv"], paper_arm)
    g = ismo.ISMOGains.paper().replace(gamma2=150.0)
    ref = ismo.IntegralSlidingModeObserver(paper_arm, g, dt=log.dt, discretization="euler")
    res = ref.estimate(log.q, log.tau)
    with np.load(out) as z:
        np.testing.assert_allclose(z["tau_ext"], res.tau_ext, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(z["velocity_joint3"], res.velocity[:, 2], rtol=1e-12, atol=1e-12)
        assert list(z["joint_names"]) == list(paper_arm.joint_names)
    back = ismo.read_estimates(out)  # the CLI's output reads back under the API's names
    for field in ("velocity", "tau_ext", "sliding"):
        np.testing.assert_allclose(getattr(back, field), getattr(res, field), atol=1e-12)
    np.testing.assert_array_equal(back.faults, res.faults)


def test_default_output_is_beside_the_log(logs, tmp_path):
    log = tmp_path / "mylog.npz"
    log.write_bytes(logs["npz"].read_bytes())
    r = run_cli("estimate", "--urdf", URDF, "--log", log)
    assert r.returncode == 0, r.stderr
    header, data = read_csv(tmp_path / "mylog_estimates.csv")
    assert header[0] == "t" and data.shape[0] == 401


def test_usage_errors_exit_2():
    r = run_cli()
    assert r.returncode == 2 and "usage: ismo" in r.stderr
    r = run_cli("estimate", "--urdf", URDF)
    assert r.returncode == 2 and "--log" in r.stderr
    r = run_cli("reproduce", "nothing")
    assert r.returncode == 2 and "invalid choice" in r.stderr
    assert main(["estimate", "--bogus"]) == 2


@pytest.mark.parametrize("cmd", [[], ["reproduce"], ["estimate"], ["design-gains"], ["bounds"]])
def test_help_is_complete_with_units(cmd, capsys):
    assert main([*cmd, "--help"]) == 0
    text = capsys.readouterr().out
    assert "usage: ismo" in text
    if cmd == ["estimate"]:
        for flag in ("--urdf", "--log", "--out", "--plot", "--gains", "--observer"):
            assert flag in text
        assert "--locked-joint" in text and "[N m]" in text and "[rad]" in text
    if cmd == ["design-gains"]:
        assert "--disturbance-bound" in text and "[N m]" in text and "[s]" in text
    if cmd == ["reproduce"]:
        assert "--out" in text and "[s]" in text
    flat = " ".join(text.split())  # the wrapping depends on the terminal width
    if cmd == ["reproduce"]:
        assert "[% of peak]" in flat
    if cmd == ["bounds"]:
        for quantity in ("m_min, m_max", "c_max", "g_max", "kinetic_max", "kinetic_speed_bound"):
            assert quantity in flat
        assert "[kg m^2]" in flat and "[kg m^2/rad]" in flat and "[N m]" in flat
    if cmd == ["design-gains"]:
        assert "eps_s [rad/s^2]" in flat and "gamma2 [1/s]" in flat
    if cmd == ["estimate"]:
        assert "--filter-time-constant S" in text and "(default: 0.0015)" in flat
        assert "--delay S" in text and "half of a step [s]" in flat
    assert "(default: None)" not in flat


def subparsers() -> dict[str, argparse.ArgumentParser]:
    """Every subcommand the parser knows, so a new one is covered without editing the tests."""
    (sub,) = [a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(sorted(sub.choices.items()))


def subcommands() -> list[str]:
    return list(subparsers())


def test_no_option_states_its_default_twice():
    for name, parser in subparsers().items():
        formatter = parser._get_formatter()
        for action in parser._actions:
            text = formatter._expand_help(action) if action.help else ""
            assert text.count("default") <= 1, (name, action.dest, text)


def test_help_has_no_escaped_percent(capsys):
    # argparse unescapes %% only in help= strings; in a description it stays a literal %%.
    assert {"reproduce", "estimate", "design-gains", "bounds"} <= set(subcommands())
    for cmd in [[], *([c] for c in subcommands())]:
        assert main([*cmd, "--help"]) == 0
        text = capsys.readouterr().out
        assert text.startswith("usage: ismo"), cmd
        assert "%%" not in text, (cmd, text)
        assert "%(" not in text, (cmd, text)


def _assert_one_line_error(err: str, *fragments: str) -> None:
    assert err.startswith("ismo: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err, err
    for fragment in fragments:
        assert fragment in err, (fragment, err)


@pytest.mark.parametrize(
    ("plot", "fragments"),
    [
        ("fig.xyz", ("'.xyz'", "matplotlib cannot write", ".png", ".pdf", ".svg")),
        ("fig.png.bak", ("'.bak'", ".png")),
        ("fig", ("no file suffix", ".png")),
        (".", ("is a directory",)),
    ],
)
def test_bad_plot_path_fails_before_any_output(plot, fragments, logs, tmp_path, capsys):
    log = tmp_path / "run.npz"
    log.write_bytes(logs["npz"].read_bytes())
    default_out = tmp_path / "run_estimates.csv"
    plot_path = tmp_path / plot
    capsys.readouterr()
    rc = main(["estimate", "--urdf", str(URDF), "--log", str(log), "--plot", str(plot_path)])
    cap = capsys.readouterr()
    assert rc == 1
    _assert_one_line_error(cap.err, f"--plot {str(plot_path)!r}", *fragments)
    assert cap.out == ""  # refused before the log was even read
    assert not default_out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.npz"]


def test_bad_plot_suffix_end_to_end_has_no_traceback(logs, tmp_path):
    out = tmp_path / "est.csv"
    plot = tmp_path / "out.xyz"
    r = run_cli("estimate", "--urdf", URDF, "--log", logs["csv"], "--out", out, "--plot", plot)
    assert r.returncode == 1
    _assert_one_line_error(r.stderr, "'.xyz'", ".png")
    assert not out.exists() and not plot.exists()
    assert "estimates:" not in r.stdout


def test_plot_suffix_check_is_case_insensitive_and_knows_pgf(tmp_path, monkeypatch):
    pytest.importorskip("matplotlib")
    import shutil

    from ismo.plotting import check_figure_path, figure_formats

    assert {"png", "pdf", "svg"} <= set(figure_formats())
    assert check_figure_path(tmp_path / "Fig.PNG") == tmp_path / "Fig.PNG"
    with pytest.raises(InvalidParameterError, match=r"'\.xyz'.*\.png"):
        check_figure_path(tmp_path / "fig.xyz")
    # Without TeX on PATH matplotlib cannot write .pgf: refused up front, not after the run.
    monkeypatch.setattr(shutil, "which", lambda _name: None)
    assert "pgf" not in figure_formats()
    with pytest.raises(MissingDependencyError, match="TeX program"):
        check_figure_path(tmp_path / "fig.pgf", what="--plot")


def test_estimate_without_plot_does_not_import_matplotlib(logs, tmp_path):
    # matplotlib is the optional extra ismo[plot]: only --plot may import it.
    out = tmp_path / "est.csv"
    code = (
        "import sys; from ismo.cli import main; "
        f"rc = main(['estimate', '--urdf', {str(URDF)!r}, '--log', {str(logs['npz'])!r}, "
        f"'--out', {str(out)!r}]); "
        "print('rc', rc, 'matplotlib' in sys.modules)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == "rc 0 False", r.stdout
    assert out.is_file()


def test_urdf_directory_is_reported_as_a_directory(tmp_path, capsys):
    rc = main(["bounds", "--urdf", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 1
    _assert_one_line_error(err, "is a directory", ".urdf file")
    assert "does not exist" not in err


def test_bad_logs_give_one_line_errors_exit_1(logs, paper_arm, tmp_path, sim, capsys):
    bad = tmp_path / "two_joints.csv"
    write_log(bad, sim.t, sim.q[:, :2], sim.tau[:, :2], paper_arm.joint_names[:2])
    r = run_cli("estimate", "--urdf", URDF, "--log", bad)
    assert r.returncode == 1
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ismo: error: ")
    assert "'q_joint3'" in lines[0] and "q_joint1, q_joint2, q_joint3" in lines[0]
    assert "Traceback" not in r.stderr
    # Several user errors through main() in-process (same handler, no subprocess cost).
    gap = tmp_path / "gap.csv"
    t = sim.t.copy()
    t[200:] += 0.1
    write_log(gap, t, sim.q, sim.tau, paper_arm.joint_names)
    cases = [
        (["--log", tmp_path / "missing.csv"], "does not exist"),
        (["--log", gap], "--allow-gaps"),
        (["--log", logs["csv"], "--observer", "nosuch"], "nosuch"),
        (["--log", logs["csv"], "--out", tmp_path / "x.txt"], "must end in .csv or .npz"),
        (["--log", logs["csv"], "--locked-joint", "nope"], "nope"),
    ]
    capsys.readouterr()
    for extra, fragment in cases:
        rc = main(["estimate", "--urdf", str(URDF), *map(str, extra)])
        err = capsys.readouterr().err
        assert rc == 1, extra
        assert err.startswith("ismo: error: ") and err.count("\n") == 1, err
        assert fragment in err, (fragment, err)
    r = run_cli("estimate", "--urdf", URDF, "--log", gap)
    assert r.returncode == 1 and "gap of" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_in_process_error_messages(logs, tmp_path, capsys):
    rc = main(["estimate", "--urdf", str(tmp_path / "no.urdf"), "--log", str(logs["csv"])])
    err = capsys.readouterr().err
    assert rc == 1 and err.count("\n") == 1 and "no.urdf" in err
    rc = main(["estimate", "--urdf", str(URDF), "--log", str(logs["csv"]), "--observer", "zz"])
    err = capsys.readouterr().err
    assert rc == 1 and "'zz'" in err and "Traceback" not in err


def test_gap_allowed_is_left_to_the_observer_gap_rules(paper_arm, sim, tmp_path, capsys):
    gap = tmp_path / "gap.csv"
    t = sim.t.copy()
    t[200:] += 0.1
    write_log(gap, t, sim.q, sim.tau, paper_arm.joint_names)
    out = tmp_path / "g.csv"
    rc = main(
        ["estimate", "--urdf", str(URDF), "--log", str(gap), "--allow-gaps", "--out", str(out)]
    )
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert "resampled" not in cap.err
    header, data = read_csv(out)
    # the log's own timestamps: one output row per input row, the gap in t kept
    np.testing.assert_allclose(data[:, 0], t, rtol=0, atol=1e-12)
    faults = data[:, header.index("faults")].astype(int)
    valid = data[:, header.index("valid")]
    assert faults[200] & int(ismo.Fault.RESET)
    np.testing.assert_array_equal(valid, faults == 0)
    # before the gap only the start-up window is flagged (RECOVERING from sample 0)
    start = int(np.argmax(valid[:200]))
    assert (faults[:start] == int(ismo.Fault.RECOVERING)).all() and 0 < start < 150
    assert valid[start:200].all() and not valid[200]
    assert "RESET 1" in cap.out


def test_progress_path_gives_the_same_numbers(paper_arm, logs):
    log = read_log(logs["csv"], paper_arm)
    obs = ismo.IntegralSlidingModeObserver(paper_arm, ismo.ISMOGains.paper(), dt=log.dt)
    batch = run_observer(obs, log, progress=False)
    streamed = run_observer(obs, log, progress=True)
    np.testing.assert_array_equal(streamed.tau_ext, batch.tau_ext)
    np.testing.assert_array_equal(streamed.velocity, batch.velocity)
    np.testing.assert_array_equal(streamed.sliding, batch.sliding)
    np.testing.assert_array_equal(streamed.t, batch.t)
    np.testing.assert_array_equal(streamed.faults, batch.faults)
    np.testing.assert_array_equal(streamed.valid, batch.valid)


def test_progress_path_keeps_the_faults(paper_arm, logs):
    log = read_log(logs["csv"], paper_arm)
    q = log.q.copy()
    q[150, 1] += 0.05  # a position spike at sample 150
    log = dataclasses.replace(log, q=q)
    for progress in (False, True):
        obs = ismo.IntegralSlidingModeObserver(paper_arm, ismo.ISMOGains.paper(), dt=log.dt)
        res = run_observer(obs, log, progress=progress)
        assert res.faults[150] & int(ismo.Fault.GLITCH), progress
        assert not res.valid[150]
        np.testing.assert_array_equal(res.valid, res.faults == 0)


def test_progress_bar_advances_during_one_batch_estimate(paper_arm, monkeypatch):
    """The bar is drawn beside Observer.estimate, which runs once, not one update per sample."""
    import ismo.cli as cli_mod

    t = 1e-3 * np.arange(20_000)
    q = 0.1 * np.sin(np.outer(t, [1.0, 2.0, 3.0]))
    tau = np.array([paper_arm.gravity(x) for x in q[::100]]).repeat(100, axis=0)
    log = ismo.Log(t=t, q=q, tau=tau, joint_names=paper_arm.joint_names, source="x", dt=1e-3)
    shown: list[int] = []

    class Bar:
        def __init__(self, total, **kw):
            self.total, self.n, self.closed = total, 0, False

        def update(self, k):
            self.n += k
            shown.append(self.n)

        def close(self):
            self.closed = True

    class Tqdm:
        tqdm = Bar

    monkeypatch.setattr(cli_mod, "_optional_module", lambda name: Tqdm)
    obs = ismo.IntegralSlidingModeObserver(paper_arm, ismo.ISMOGains.paper(), dt=log.dt)
    calls = {"estimate": 0, "update": 0}
    for name in calls:
        real = getattr(obs, name)

        def counted(*a, _real=real, _name=name, **k):
            calls[_name] += 1
            return _real(*a, **k)

        monkeypatch.setattr(obs, name, counted)
    res = run_observer(obs, log, progress=True)
    assert calls == {"estimate": 1, "update": 0}
    assert shown[-1] == len(log) and shown == sorted(shown)
    # drawn while estimating, every PROGRESS_EVERY samples
    assert shown[:-1] == list(range(1000, len(log), 1000)), shown
    ref = ismo.IntegralSlidingModeObserver(paper_arm, ismo.ISMOGains.paper(), dt=log.dt)
    np.testing.assert_array_equal(res.tau_ext, ref.estimate(q, tau, t=t).tau_ext)


def test_no_progress_bar_when_not_a_terminal(logs, tmp_path):
    # Subprocess output is a pipe, so no tqdm bar may appear even on a long log.
    t = 1e-3 * np.arange(6001)  # 6 s, longer than PROGRESS_MIN_DURATION
    q = 0.1 * np.sin(np.outer(t, [1.0, 2.0, 3.0]))
    names = ("joint1", "joint2", "joint3")
    long_log = write_log(tmp_path / "long.npz", t, q, np.zeros_like(q), names)
    r = run_cli("estimate", "--urdf", URDF, "--log", long_log, "--out", tmp_path / "o.csv")
    assert r.returncode == 0, r.stderr
    assert "estimating" not in r.stderr and "sample/s" not in r.stderr


def test_reproduce_paper_writes_its_files(tmp_path):
    out = tmp_path / "paper"
    r = run_cli("reproduce", "paper", "--out", out, "--duration", "0.6")
    assert r.returncode == 0, r.stderr
    expected = [
        "fig2_implicit.png", "fig2_euler.png", "fig5_sin.png", "fig6_square.png",
        "fig7_triangle.png", "metrics.md",
    ]  # fmt: skip
    for name in expected:
        assert (out / name).is_file(), name
        assert str(out / name) in r.stdout
    assert "(52) implicit" in (out / "metrics.md").read_text()


#: ``key  value  [unit]``: one line of ``ismo bounds``.
BOUNDS_LINE = re.compile(r"^(\w+)\s+(.*\S)\s+\[([^\[\]]+)\]$")


def _known_units() -> set[str]:
    from ismo.design.bounds import DynamicsBounds
    from ismo.design.rule import GAIN_UNITS, INEQUALITY_UNITS, DesignReport

    return {
        *DynamicsBounds.UNITS.values(),
        *DesignReport.UNITS.values(),
        *GAIN_UNITS.values(),
        *INEQUALITY_UNITS.values(),
        "N m",
        "N",
    }


def test_bounds_command_prints_the_library_bounds(paper_arm, capsys):
    bounds_mod = pytest.importorskip(
        "ismo.design.bounds", reason="ismo.design.bounds (issue 4) missing"
    )
    assert main(["bounds", "--urdf", str(URDF), "--samples", "64", "--seed", "1"]) == 0
    out = capsys.readouterr().out
    ref = bounds_mod.compute_bounds(paper_arm, samples=64, seed=1)
    values, units = {}, {}
    for line in out.strip().splitlines():
        m = BOUNDS_LINE.match(line)
        assert m, f"not 'key  value  [unit]': {line!r}"
        values[m[1]], units[m[1]] = m[2], m[3]
    assert units == dict(bounds_mod.DynamicsBounds.UNITS)
    assert units["m_min"] == "kg m^2" and units["q_m_min"] == "rad" and units["samples"] == "-"
    assert float(values["m_min"]) == pytest.approx(ref.m_min, rel=1e-12)
    assert float(values["c_max"]) == pytest.approx(ref.c_max, rel=1e-12)
    # Every field, in full precision: lists, flags and the label parse back too.
    expected = ref.to_dict()
    assert list(values) == list(expected)
    for key, text in values.items():
        if isinstance(expected[key], (str, bool, int)):
            assert text == str(expected[key]), key
        else:
            assert ast.literal_eval(text) == pytest.approx(expected[key], rel=1e-12), key
    assert main(["bounds", "--urdf", str(URDF), "--samples", "0"]) == 1
    assert "--samples must be >= 1" in capsys.readouterr().err


def test_every_printed_line_of_bounds_and_design_gains_carries_a_unit(capsys):
    pytest.importorskip("ismo.design.rule", reason="ismo.design.rule (issue 4) missing")
    known = _known_units()
    common = ["--urdf", str(URDF), "--samples", "64"]
    design = ["design-gains", *common, "--disturbance-bound", "30", "--dt", "1e-3"]
    for argv in (["bounds", *common], design):
        assert main(argv) == 0
        lines = capsys.readouterr().out.strip().splitlines()
        assert len(lines) > 5, argv
        for line in lines:
            found = set(re.findall(r"\[([^\[\]]+)\]", line)) & known
            assert found, f"{argv[0]}: no bracketed unit in {line!r}"
    assert "gains: alpha_s=" in "\n".join(lines) and " [rad/s^2]" in "\n".join(lines)


def test_design_gains_writes_toml_usable_by_estimate(paper_arm, logs, tmp_path, capsys):
    design = pytest.importorskip("ismo.design.rule", reason="ismo.design.rule (issue 4) missing")
    toml = tmp_path / "g.toml"
    argv = ["design-gains", "--urdf", str(URDF), "--disturbance-bound", "30", "--dt", "1e-3"]
    rc = main([*argv, "--samples", "64", "--out", str(toml)])
    out = capsys.readouterr().out
    assert rc == 0 and f"gains: {toml}" in out and "(26)" in out and "(35)" in out
    ref = design.design_report(paper_arm, dt=1e-3, disturbance_bound=30.0, samples=64, seed=0)
    from ismo.cli import _load_gains

    assert _load_gains(toml) == ref.gains
    est = tmp_path / "e.csv"
    r = run_cli("estimate", "--urdf", URDF, "--log", logs["npz"], "--gains", toml, "--out", est)
    assert r.returncode == 0, r.stderr
    log = read_log(logs["npz"], paper_arm)
    res = ismo.IntegralSlidingModeObserver(paper_arm, ref.gains, dt=log.dt).estimate(log.q, log.tau)
    _, data = read_csv(est)
    np.testing.assert_allclose(data[:, 4:7], res.tau_ext, rtol=1e-12, atol=1e-12)
    assert (
        main(["design-gains", "--urdf", str(URDF), "--disturbance-bound", "-1", "--dt", "1e-3"])
        == 1
    )
    assert "--disturbance-bound must be > 0" in capsys.readouterr().err


def test_other_observer_by_name(paper_arm, logs, capsys, tmp_path):
    registry = pytest.importorskip("ismo.observers.registry", reason="registry (issue 5) missing")
    out = tmp_path / "m.csv"
    rc = main(["estimate", "--urdf", str(URDF), "--log", str(logs["npz"]), "--observer",
               "momentum", "--out", str(out)])  # fmt: skip
    assert rc == 0, capsys.readouterr().err
    log = read_log(logs["npz"], paper_arm)
    res = registry.make_observer("momentum", paper_arm, dt=log.dt).estimate(log.q, log.tau)
    _, data = read_csv(out)
    np.testing.assert_allclose(data[:, 4:7], res.tau_ext, rtol=1e-12, atol=1e-12)


# -- real robots' logs: robot by name, tools, Franka layout, timestamps, honest output ------
from _franka_logs import T0_MS, clean_csv, franka_csv  # noqa: E402

PANDA = [
    "--robot",
    "panda",
    "--locked-joint",
    "panda_finger_joint1",
    "panda_finger_joint2",
    "--remove-subtree",
    "panda_hand",
]


@pytest.fixture(scope="module")
def franka_log(panda_run, tmp_path_factory) -> Path:
    run = panda_run
    ms = (T0_MS + np.arange(len(run.t))).astype(float)
    d = tmp_path_factory.mktemp("franka")
    return franka_csv(d / "franka.csv", ms, run.q, run.velocity, run.tau, run.tau_ext)


def test_franka_log_end_to_end_matches_the_library(bare, panda_run, franka_log, tmp_path, capsys):
    out = tmp_path / "e.csv"
    rc = main(
        ["estimate", *PANDA, "--preset", "franka", "--log", str(franka_log), "--out", str(out)]
    )
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    clean = read_log(clean_csv(tmp_path / "clean.csv", panda_run, bare.joint_names), bare)
    # What estimate uses without --gains: the defaults for this robot and this log.
    gains = default_gains(bare, clean.dt, log=clean).gains
    assert gains != ismo.ISMOGains.paper()
    obs = ismo.IntegralSlidingModeObserver(bare, gains, dt=clean.dt)
    ref = obs.estimate(clean.q, clean.tau, t=clean.t)
    header, data = read_csv(out)
    assert header == estimates_columns(bare.joint_names)
    np.testing.assert_allclose(data[:, 8:15], ref.tau_ext, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(data[:, -2], ref.valid)
    np.testing.assert_array_equal(data[:, -1], ref.faults)
    assert "format franka" in cap.out
    assert "gains: designed for example-robot-data:panda without subtree 'panda_hand' " in cap.out
    from ismo.cli import comparison

    c = comparison(ref, panda_run.tau_ext)
    for j, name in enumerate(bare.joint_names):
        line = next(x for x in cap.out.splitlines() if x.strip().startswith(name + " "))
        assert f"{c['bias'][j]:.4g}" in line and f"{c['rms'][j]:.4g}" in line
        assert f"{c['corr'][j]:.3f}" in line


def _gains_line(out: str) -> str:
    (line,) = [x for x in out.splitlines() if x.startswith("gains: ")]
    return line


def test_estimate_without_gains_designs_them_for_the_robot_once_and_says_so(
    franka_log, tmp_path, capsys, monkeypatch
):
    import ismo.io.gain_cache as gc

    cache = tmp_path / "cache"
    monkeypatch.setenv("ISMO_CACHE_DIR", str(cache))
    designs: list[object] = []
    run_design = gc.run_default_design
    monkeypatch.setattr(
        gc, "run_default_design", lambda r, d, b=None: designs.append(d) or run_design(r, d, b)
    )
    argv = ["estimate", *PANDA, "--preset", "franka", "--log", str(franka_log)]
    outs = [tmp_path / f"{k}.csv" for k in ("first", "again", "file", "paper")]
    assert main([*argv, "--out", str(outs[0])]) == 0
    first = _gains_line(capsys.readouterr().out)
    (entry,) = cache.glob("gains-*")
    # The design set: the contact force, plus the residual a first pass measured on the
    # log, and the sensor read off it (ismo.io.gain_cache.default_gains(log=)).
    design = (
        "gains: designed for example-robot-data:panda without subtree 'panda_hand' (20 N "
        "contact force at 'panda_link8' plus the log's residual |d_j| ≤ ["
    )
    assert first.startswith(design)
    assert " N m; position resolution " in first and ", dt = 1 ms; designed in " in first
    assert first.endswith(f", cached in {entry}); pass --gains FILE to use others")
    assert main([*argv, "--out", str(outs[1])]) == 0
    again = _gains_line(capsys.readouterr().out)
    assert again == first.split(", dt = 1 ms; ")[0] + (
        f", dt = 1 ms; cached in {entry}); pass --gains FILE to use others"
    )
    assert len(designs) == 1
    # The cached file is an ordinary gains file: --gains with it gives the same output.
    assert main([*argv, "--gains", str(entry), "--out", str(outs[2])]) == 0
    assert _gains_line(capsys.readouterr().out) == f"gains: {entry}"
    assert outs[0].read_bytes() == outs[1].read_bytes() == outs[2].read_bytes()
    # --gains paper: Table V on any robot, said to be the paper arm's.
    assert main([*argv, "--gains", "paper", "--out", str(outs[3])]) == 0
    line = _gains_line(capsys.readouterr().out)
    assert line.startswith("gains: Table V of the paper (--gains paper), designed for the 3-DOF")
    assert outs[3].read_bytes() != outs[0].read_bytes() and len(designs) == 1


def test_paper_arm_without_gains_is_table_v_and_other_observers_never_design(
    logs, tmp_path, capsys, monkeypatch
):
    import ismo.io.gain_cache as gc

    def never(*a, **k):
        raise AssertionError("designed gains")

    monkeypatch.setenv("ISMO_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(gc, "run_default_design", never)
    base = ["estimate", "--urdf", str(URDF), "--log", str(logs["npz"])]
    assert main([*base, "--out", str(tmp_path / "a.csv")]) == 0
    assert _gains_line(capsys.readouterr().out) == (
        "gains: Table V of the paper (designed for this arm)"
    )
    assert main([*base, "--gains", "paper", "--out", str(tmp_path / "b.csv")]) == 0
    assert _gains_line(capsys.readouterr().out) == (
        "gains: Table V of the paper (designed for this arm)"
    )
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()
    heavy = ["estimate", "--urdf", str(URDF), "--payload", "0.2", "--payload-frame", "link3"]
    for name in ("momentum", "smo", "super_twisting", "kalman"):
        out = tmp_path / f"{name}.csv"
        rc = main([*heavy, "--log", str(logs["npz"]), "--observer", name, "--out", str(out)])
        assert rc == 0, capsys.readouterr().err
        assert "gains: " not in capsys.readouterr().out
    assert not (tmp_path / "cache").exists()
    _fails([*base, "--observer", "momentum", "--gains", "paper"], capsys, "only to --observer ismo")


def test_a_robot_whose_gains_cannot_be_designed_is_refused_with_the_way_out(
    tmp_path, capsys, monkeypatch
):
    monkeypatch.setenv("ISMO_CACHE_DIR", str(tmp_path / "cache"))
    robot = ismo.Robot.from_example_robot_data("double_pendulum")  # no velocity limits
    t = np.arange(200) * 1e-3
    zeros = np.zeros((len(t), robot.nv))
    log = write_log(tmp_path / "dp.csv", t, zeros, zeros, robot.joint_names)
    out = tmp_path / "never.csv"
    argv = ["estimate", "--robot", "double_pendulum", "--log", str(log), "--out", str(out)]
    _fails(argv, capsys, "Cannot design default gains", "velocity limit", "--gains paper")
    assert not out.exists() and not (tmp_path / "cache").exists()
    assert main([*argv, "--gains", "paper"]) == 0 and out.is_file()


def test_franka_csv_output_holds_the_npz_numbers_bit_for_bit(franka_log, tmp_path, capsys):
    """The CSV writer loses nothing: its numbers are the binary NPZ's, every bit."""
    outs = {}
    for suffix in ("csv", "npz"):
        outs[suffix] = tmp_path / f"e.{suffix}"
        argv = ["estimate", *PANDA, "--preset", "franka", "--log", str(franka_log)]
        assert main([*argv, "--out", str(outs[suffix])]) == 0, capsys.readouterr().err
    header, data = read_csv(outs["csv"])
    raw = outs["csv"].read_bytes()
    assert b"\r" not in raw and raw.splitlines()[0].decode() == ",".join(header)
    with np.load(outs["npz"]) as z:
        for j, name in enumerate(header):
            column = np.asarray(z[name], dtype=np.float64)
            np.testing.assert_array_equal(data[:, j].view(np.int64), column.view(np.int64), name)


def _fails(argv: list[str], capsys, *fragments: str) -> str:
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 1, err
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1 and lines[0].startswith("ismo: error: "), err
    for f in fragments:
        assert f in err, err
    return err


def test_bad_inputs_give_one_line_exit_1_and_write_nothing(
    bare, panda_run, franka_log, tmp_path, capsys
):
    run = panda_run
    out = tmp_path / "never.csv"
    base = ["estimate", *PANDA, "--out", str(out)]
    ms_log = write_log(
        tmp_path / "ms.csv", (T0_MS + np.arange(len(run.t))) * 1.0, run.q, run.tau, bare.joint_names
    )
    _fails([*base, "--log", str(ms_log)], capsys, "--time-unit ms")
    t = run.t.copy()
    q2, tau2 = run.q.copy(), run.tau.copy()
    t[11], q2[11], tau2[11] = t[10], q2[10], tau2[10]
    dup = write_log(tmp_path / "dup.csv", t, q2, tau2, bare.joint_names)
    _fails([*base, "--log", str(dup)], capsys, "--repair-timestamps")
    flog = ["--preset", "franka", "--log", str(franka_log)]
    _fails([*base, *flog, "--q-column", "pos[{i}]"], capsys, "'pos[0]'")
    no_ref = franka_csv(
        tmp_path / "noref.csv",
        (T0_MS + np.arange(len(run.t))) * 1.0,
        run.q,
        run.velocity,
        run.tau,
        None,
    )
    _fails([*base, "--preset", "franka", "--log", str(no_ref)], capsys, "tau_ext_hat_filtered[0]")
    _fails([*base, *flog, "--payload", "-1", "--payload-frame", "panda_link8"], capsys, "> 0 [kg]")
    _fails(
        [
            *base,
            *flog,
            "--payload",
            "1",
            "--payload-frame",
            "panda_link8",
            "--payload-inertia",
            "1",
            "0",
            "0",
            "-1",
            "0",
            "1",
        ],
        capsys,
        "not positive definite",
    )
    _fails([*base, *flog, "--payload-com", "0", "0", "0.1"], capsys, "--payload MASS")
    _fails(
        [*base, *flog, "--remove-subtree", "panda_gripper"],
        capsys,
        "'panda_gripper'",
        "panda_link8",
    )
    _fails([*base, *flog, "--payload", "1", "--payload-frame", "tool0"], capsys, "'tool0'")
    _fails(
        [*base, *flog, "--observer", "momentum", "--filter-time-constant", "0.01"],
        capsys,
        "only to --observer ismo",
    )
    _fails(
        [*base, *flog, "--observer", "ismo", "--momentum-gain", "50"],
        capsys,
        "only to --observer momentum",
    )
    assert not out.exists() and not list(tmp_path.glob(".never*"))
    # --out equal to --log: refused, the recording untouched
    before = franka_log.read_bytes()
    _fails(["estimate", *PANDA, *flog, "--out", str(franka_log)], capsys, "overwrite the recording")
    assert franka_log.read_bytes() == before


def test_cheap_arguments_are_checked_before_the_log(tmp_path, capsys, monkeypatch):
    import ismo.io.logs as logs

    def boom(*a, **k):
        raise AssertionError("the log was read before the arguments were checked")

    monkeypatch.setattr(logs, "read_log", boom)
    log = tmp_path / "big.csv"
    log.write_text("t,x\n0,1\n")
    base = ["estimate", "--urdf", str(URDF), "--log", str(log)]
    _fails([*base, "--observer", "ismoo"], capsys, "Unknown observer 'ismoo'")
    _fails([*base, "--gains", str(tmp_path / "none.toml")], capsys, "none.toml")
    _fails([*base, "--out", str(tmp_path / "x.json")], capsys, ".csv or .npz")
    _fails(
        [*base, "--preset", "franka", "--log-format", str(tmp_path / "f.toml")], capsys, "give one"
    )


def test_repaired_log_and_momentum_options(bare, panda_run, tmp_path, capsys):
    run = panda_run
    t = run.t.copy()
    q2, tau2, v2 = run.q.copy(), run.tau.copy(), run.velocity.copy()
    t[11], q2[11], tau2[11], v2[11] = t[10], q2[10], tau2[10], v2[10]
    dup = write_log(tmp_path / "dup.csv", t, q2, tau2, bare.joint_names, v=v2)
    out = tmp_path / "m.npz"
    argv = ["estimate", *PANDA, "--log", str(dup), "--out", str(out), "--repair-timestamps"]
    rc = main([*argv, "--observer", "momentum", "--momentum-gain", "50", "--use-log-velocity"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert "timestamps: dropped 1 repeated sample(s)" in cap.out
    # Without HOW the repair of a log with velocities times it from them (and says so).
    assert "rebuilt from the velocity" in cap.out
    log = read_log(dup, bare, resample=False, repair_timestamps="auto")
    obs = ismo.make_observer("momentum", bare, dt=log.dt, gains=50.0)
    ref = obs.estimate(log.q, log.tau, t=log.t, v=log.velocity)
    with np.load(out) as z:
        np.testing.assert_allclose(z["tau_ext"], ref.tau_ext, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(z["faults"], ref.faults)
        np.testing.assert_array_equal(z["valid"], ref.faults == 0)


def test_time_from_velocity_option(bare, panda_run, tmp_path, capsys):
    run = panda_run
    rng = np.random.default_rng(5)
    t = run.t + rng.uniform(-2e-4, 2e-4, run.t.shape)  # a logger's jittered clock
    path = write_log(tmp_path / "jit.csv", t, run.q, run.tau, bare.joint_names, v=run.velocity)
    out = tmp_path / "e.npz"
    argv = ["estimate", *PANDA, "--log", str(path), "--out", str(out), "--time-from-velocity"]
    rc = main(argv)
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert "rebuilt from the velocity" in cap.out
    log = read_log(path, bare, resample=False, repair_timestamps="velocity")
    with np.load(out) as z:
        np.testing.assert_allclose(z["t"], log.t, rtol=0, atol=1e-12)


def test_interrupted_write_leaves_no_file(paper_arm, logs, tmp_path, monkeypatch):
    import ismo.io.logs as logs_mod

    log = read_log(logs["csv"], paper_arm)
    res = ismo.IntegralSlidingModeObserver(paper_arm, ismo.ISMOGains.paper(), dt=log.dt).estimate(
        log.q, log.tau
    )

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(logs_mod.os, "replace", interrupted)
    for name in ("e.csv", "e.npz"):
        with pytest.raises(KeyboardInterrupt):
            logs_mod.write_estimates(tmp_path / name, res)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "extra",
    [
        ["--box", "20", "30", "10"],
        ["--contact-force-bound", "40", "--contact-frame", "link3"],
        ["--polytope", "POLY"],
        ["--disturbance-bound", "25", "--contact-force-bound", "40", "--contact-frame", "link3"],
    ],
)
def test_design_gains_disturbance_sets(paper_arm, extra, tmp_path, capsys):
    from ismo.design.rule import design_report

    poly = tmp_path / "p.txt"
    np.savetxt(poly, [[20, 0, 0], [-20, 0, 0], [0, 30, 5], [0, -30, -5]])
    extra = [str(poly) if x == "POLY" else x for x in extra]
    toml = tmp_path / "g.toml"
    argv = ["design-gains", "--urdf", str(URDF), "--dt", "1e-3", "--samples", "64"]
    rc = main([*argv, *extra, "--out", str(toml)])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    kw: dict = {}
    if "--box" in extra:
        kw["disturbance_bound"] = np.array([20.0, 30.0, 10.0])
    if "--polytope" in extra:
        kw["disturbance_bound"] = np.loadtxt(poly)
    if "--disturbance-bound" in extra:
        kw["disturbance_bound"] = 25.0
    if "--contact-force-bound" in extra:
        kw.update(contact_force_bound=40.0, contact_frame="link3")
    ref = design_report(paper_arm, dt=1e-3, samples=64, seed=0, **kw)
    from ismo.cli import _load_gains

    assert _load_gains(toml) == ref.gains


@pytest.mark.parametrize(
    ("flags", "kw"),
    [
        (["--quantization", "4.79e-5", "--position-noise", "1e-5"],
         {"quantization": 4.79e-5, "position_noise": 1e-5}),
        (["--velocity-bound", "2.5"], {"velocity_bound": 2.5}),
        (["--velocity-bound", "1", "2", "3"], {"velocity_bound": np.array([1.0, 2.0, 3.0])}),
        (["--margin", "0.5", "--uncertainty-bound", "3", "--step-gain", "0.5"],
         {"margin": 0.5, "uncertainty_bound": 3.0, "step_gain": 0.5}),
        (["--discretization", "euler", "--initial-error", "0.1", "2"],
         {"discretization": "euler", "initial_error": (0.1, 2.0)}),
    ],
)  # fmt: skip
def test_design_gains_has_a_flag_for_every_design_option(flags, kw, tmp_path, capsys, paper_arm):
    from ismo.cli import _load_gains
    from ismo.design.rule import design_report

    toml = tmp_path / "g.toml"
    argv = ["design-gains", "--urdf", str(URDF), "--dt", "1e-3", "--samples", "64"]
    rc = main([*argv, "--disturbance-bound", "25", *flags, "--out", str(toml)])
    assert rc == 0, capsys.readouterr().err
    ref = design_report(
        paper_arm, dt=1e-3, samples=64, seed=0, disturbance_bound=ismo.NormBall(25.0), **kw
    )
    assert _load_gains(toml) == ref.gains


def test_design_gains_refuses_mismatched_sets(capsys):
    argv = ["design-gains", "--urdf", str(URDF), "--dt", "1e-3", "--samples", "64"]
    _fails([*argv, "--box", "1", "2"], capsys, "one bound per joint")
    _fails([*argv, "--contact-force-bound", "40"], capsys, "go together")
    _fails(argv, capsys, "needs a disturbance set")
    _fails([*argv, "--box", "1", "2", "3", "--disturbance-bound", "3"], capsys, "give one")


@pytest.mark.parametrize("observer", ["ismo", "momentum"])
def test_estimate_delay_sets_the_bandwidth(observer, logs, tmp_path):
    from ismo.observers.registry import make_observer

    out = tmp_path / "est.npz"
    rc = main(
        ["estimate", "--urdf", str(URDF), "--log", str(logs["npz"]), "--out", str(out),
         "--observer", observer, "--delay", "0.01"]
    )  # fmt: skip
    assert rc == 0
    robot = ismo.Robot.from_urdf(URDF)
    log = read_log(logs["npz"], robot)
    obs = make_observer(observer, robot, dt=log.dt, delay=0.01)
    ref = obs.estimate(log.q, log.tau, t0=float(log.t[0]))
    with np.load(out) as data:
        np.testing.assert_allclose(data["tau_ext"], ref.tau_ext, rtol=1e-9, atol=1e-9)


def test_the_ismo_choices_of_estimate_are_read_from_ismosettings() -> None:
    """The CLI offers exactly the values ISMOSettings accepts, and its defaults."""
    from ismo.cli import build_parser
    from ismo.observers.ismo import ISMOSettings

    estimate = next(
        a
        for a in build_parser()._subparsers._group_actions[0].choices.items()
        if a[0] == "estimate"
    )[1]
    options = {a.dest: a for a in estimate._actions}
    assert tuple(options["discretization"].choices) == ISMOSettings.DISCRETIZATIONS
    assert tuple(options["extraction_filter"].choices) == ISMOSettings.EXTRACTION_FILTERS
    assert f"(default: {ISMOSettings.discretization})" in options["discretization"].help


def test_cli_errors_carry_the_flag_and_its_value():
    """The command line's InvalidParameterError names the flag as typed, and its value."""
    from ismo.cli import _bounds_kwargs, build_parser, check_robot_args, log_format_from_args

    def estimate_args(*extra: str) -> argparse.Namespace:
        return build_parser().parse_args(["estimate", "--urdf", str(URDF), "--log", "x", *extra])

    cases = [
        (lambda: _bounds_kwargs(argparse.Namespace(seed=0, samples=0)), "--samples", 0),
        (lambda: check_robot_args(estimate_args("--payload", "-1", "--payload-frame", "link3")),
         "--payload", -1.0),
        (lambda: check_robot_args(estimate_args("--payload", "1", "--payload-frame", "link3",
                                                "--payload-com", "0", "0", "nan")),
         "--payload-com", [0.0, 0.0, float("nan")]),
        (lambda: check_robot_args(estimate_args("--payload", "1")), "--payload-frame", None),
    ]  # fmt: skip
    for call, name, value in cases:
        with pytest.raises(InvalidParameterError) as info:
            call()
        assert info.value.name == name, str(info.value)
        if name == "--payload-com":
            np.testing.assert_array_equal(info.value.value, value)
        else:
            assert info.value.value == value
    with pytest.raises(InvalidParameterError) as info:
        log_format_from_args(estimate_args("--preset", "franka", "--log-format", "f.toml"))
    assert info.value.name == "--log-format"


def test_comparison_delay_is_signed_for_a_filtered_reference():
    from ismo.cli import comparison
    from ismo.observers.results import ObserverResult

    dt, n = 1e-3, 4000
    t = dt * np.arange(n)
    rng = np.random.default_rng(5)
    wave = np.cumsum(rng.standard_normal(n + 100))  # a slow random torque
    wave = np.convolve(wave, np.ones(50) / 50, mode="same")
    signal = np.column_stack([wave[50 : 50 + n], wave[40 : 40 + n]])
    late = np.column_stack([wave[30 : 30 + n], wave[20 : 20 + n]])  # 20 ms behind
    z = np.zeros((n, 2))

    def result(tau):
        return ObserverResult(t, z, tau, z, ("a", "b"), "ismo", np.zeros(n, dtype=np.uint8))

    behind = comparison(result(late), signal)["delay"]
    ahead = comparison(result(signal), late)["delay"]
    np.testing.assert_allclose(behind, 0.02, atol=1.5e-3)
    np.testing.assert_allclose(ahead, -0.02, atol=1.5e-3)
    assert np.all(comparison(result(signal), signal)["delay"] == 0.0)
