"""The reliability battery of issue 26, replayed: every case with its expected outcome.

Each case runs ``ismo.cli.main`` in process on a 2 s, 1 kHz simulated paper-arm log
(``base.csv``) and a copy of the paper arm's URDF (``arm.urdf``), as the issue's cases
do on its 6 s log. The outcomes checked are the issue's targets: no input is destroyed
and no output replaced by a partial file (data loss), no valid sample is wrong (silently
wrong: error > 5 × the clean RMS, or > 2 × it for jitter), nothing hangs or grows without
bound (each refusal comes within seconds), and every failure is one ``ismo: error:``
line with exit status 1 (2 for bad usage), never a traceback. The long and memory-bound
cases (a 2 GB file, /dev/zero, an 8 GB compression bomb, the 1 h soak) are in
``tests/benchmarks/bench_reliability.py``.
"""

from __future__ import annotations

import contextlib
import io
import os
import resource
import shutil
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from ismo.cli import main
from ismo.io.config import save_friction
from ismo.io.logs import read_estimates, read_log, write_log
from ismo.model.friction import Friction
from ismo.model.robot import Robot, robots_dir
from ismo.sim.scenarios import paper_scenario

DURATION = 2.0  # [s] of the simulated log (the is 6 s)
#: Samples of the log where the faults are injected (after the start-up transient).
K = 1200


@pytest.fixture(scope="module")
def work(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    """base.csv, arm.urdf, a friction file, and the clean run's estimates and RMS."""
    d = tmp_path_factory.mktemp("battery")
    sim = paper_scenario("sin", duration=DURATION, onsets=(0.3, 1.4)).run(substeps=2)
    robot = Robot.paper_arm()
    names = robot.joint_names
    write_log(d / "base.csv", sim.t, sim.q, sim.tau, names, tau_ext=sim.tau_ext, v=sim.velocity)
    shutil.copy(robots_dir() / "paper_arm.urdf", d / "arm.urdf")
    save_friction(Friction.none(len(names)), names, d / "friction.toml")
    (d / "poly.txt").write_text("30 0 0\n-30 0 0\n0 30 0\n0 -30 0\n0 0 30\n0 0 -30\n")
    code, _, err = cli(["estimate", *ARM(d), "--log", d / "base.csv", "--out", d / "clean.csv"])
    assert code == 0, err
    clean = read_estimates(d / "clean.csv")
    truth = read_log(d / "base.csv", robot).tau_ext
    rms = float(np.sqrt(np.mean((clean.tau_ext - truth)[clean.valid] ** 2)))
    return {"dir": d, "sim": sim, "robot": robot, "truth": truth, "rms": rms}


def ARM(d: Path) -> list[object]:  # noqa: N802 - reads like the issue's command lines
    return ["--urdf", d / "arm.urdf"]


def cli(argv: list[object]) -> tuple[int, str, str]:
    """``ismo.cli.main`` in process: (exit status, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


def one_error(err: str, *fragments: str) -> None:
    """stderr is one ``ismo: error:`` line (warnings aside) holding every fragment."""
    lines = [x for x in err.splitlines() if x.strip() and not x.startswith("ismo: warning")]
    assert len(lines) == 1 and lines[0].startswith("ismo: error: "), err
    assert "Traceback" not in err
    for f in fragments:
        assert f in lines[0], (f, lines[0])


def snapshot(d: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in d.iterdir() if p.is_file() and not p.is_symlink()}


# -- data loss -----------------------------------------------------------------------------
IDENTIFY = ["identify", "--log", "{d}/base.csv", "--validation", "none"]
DESIGN = ["design-gains", "--disturbance-bound", "30", "--dt", "0.001", "--samples", "64"]

DATA_LOSS = {
    "identify --report the log": ([*IDENTIFY, "--out", "{d}/m.urdf", "--report", "{d}/base.csv"],
                                  "the input --log"),
    "identify --friction-out the log": (
        [*IDENTIFY, "--out", "{d}/m.urdf", "--friction-out", "{d}/base.csv"], "the input --log"),
    "identify --out the input URDF": ([*IDENTIFY, "--out", "{d}/arm.urdf"], "the input --urdf"),
    "identify --report the other output": (
        [*IDENTIFY, "--out", "{d}/m.urdf", "--report", "{d}/m.urdf"], "are the same file"),
    "identify --friction-out equal to --friction": (
        [*IDENTIFY, "--friction", "{d}/friction.toml", "--out", "{d}/m.urdf",
         "--friction-out", "{d}/friction.toml"], "the input --friction"),
    "design-gains --out the URDF": ([*DESIGN, "--out", "{d}/arm.urdf"], "the input --urdf"),
    "design-gains --out the log (no input: --force needed)": (
        [*DESIGN, "--out", "{d}/base.csv"], "pass --force"),
    "design-gains --out equal to --friction": (
        [*DESIGN, "--friction", "{d}/friction.toml", "--out", "{d}/friction.toml"],
        "the input --friction"),
    "design-gains --out equal to --polytope": (
        ["design-gains", "--polytope", "{d}/poly.txt", "--dt", "0.001", "--samples", "64",
         "--out", "{d}/poly.txt"], "the input --polytope"),
    "estimate --plot a hard link of the log": (
        ["estimate", "--log", "{d}/base.csv", "--out", "{d}/e.csv", "--plot", "{d}/fig.png"],
        "the input --log"),
    "estimate --out a symbolic link to the log": (
        ["estimate", "--log", "{d}/base.csv", "--out", "{d}/link.csv"], "the input --log"),
    "estimate --out the log through ..": (
        ["estimate", "--log", "{d}/base.csv", "--out", "{d}/sub/../base.csv"], "the input --log"),
}  # fmt: skip


@pytest.mark.parametrize("case", list(DATA_LOSS))
def test_data_loss_is_refused_before_any_work(work, case):
    d: Path = work["dir"]  # type: ignore[assignment]
    argv, fragment = DATA_LOSS[case]
    (d / "sub").mkdir(exist_ok=True)
    links = []
    if "hard link" in case:
        os.link(d / "base.csv", d / "fig.png")
        links.append(d / "fig.png")
    if "symbolic link" in case:
        os.symlink(d / "base.csv", d / "link.csv")
        links.append(d / "link.csv")
    before = snapshot(d)
    try:
        code, _, err = cli([argv[0], *ARM(d), *(a.format(d=d) for a in argv[1:])])
    finally:
        for link in links:
            link.unlink()
    assert code == 1
    one_error(err, fragment)
    after = snapshot(d)
    assert {k: after[k] for k in before if k in after} == {
        k: before[k] for k in before if k in after
    }
    assert set(after) <= set(before) | {"fig.png"}, set(after) - set(before)


def test_force_replaces_a_foreign_file_but_never_an_input(work, tmp_path):
    d: Path = work["dir"]  # type: ignore[assignment]
    other = tmp_path / "notes.toml"
    other.write_text("my notes\n")
    code, _, err = cli([*DESIGN[:1], *ARM(d), *DESIGN[1:], "--out", other])
    assert code == 1 and other.read_text() == "my notes\n"
    one_error(err, "--force")
    code, _, _ = cli([*DESIGN[:1], *ARM(d), *DESIGN[1:], "--out", other, "--force"])
    assert code == 0 and 'format = "ismo"' in other.read_text()
    # its own earlier output is replaced without --force
    code, _, _ = cli([*DESIGN[:1], *ARM(d), *DESIGN[1:], "--out", other])
    assert code == 0
    # an input never, even with --force
    code, _, err = cli([*DESIGN[:1], *ARM(d), *DESIGN[1:], "--out", d / "arm.urdf", "--force"])
    assert code == 1
    one_error(err, "the input --urdf")


def test_read_only_and_symlinked_outputs_need_force(work, tmp_path):
    d: Path = work["dir"]  # type: ignore[assignment]
    base = ["estimate", *ARM(d), "--log", d / "base.csv"]
    ro = tmp_path / "ro.csv"
    shutil.copy(d / "clean.csv", ro)
    ro.chmod(0o444)
    code, _, err = cli([*base, "--out", ro])
    assert code == 1
    one_error(err, "is read-only", "--force")
    target = tmp_path / "target.csv"
    shutil.copy(d / "clean.csv", target)
    (tmp_path / "via.csv").symlink_to(target)
    code, _, err = cli([*base, "--out", tmp_path / "via.csv"])
    assert code == 1
    one_error(err, "symbolic link", "--force")
    code, _, _ = cli([*base, "--out", tmp_path / "via.csv", "--force"])
    assert code == 0 and not (tmp_path / "via.csv").is_symlink()
    assert target.read_bytes() == (d / "clean.csv").read_bytes()  # the target is untouched


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_read_only_folder_fails_before_the_run_naming_the_output(work, tmp_path):
    d: Path = work["dir"]  # type: ignore[assignment]
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    code, out, err = cli(["estimate", *ARM(d), "--log", d / "base.csv", "--out", folder / "e.csv"])
    assert code == 1 and "estimates:" not in out
    one_error(err, "e.csv", "cannot be written")
    assert ".partial" not in err


def _limited(limit: int, argv: list[object]) -> tuple[int, str, str]:
    """Run ``argv`` with the file size limited to ``limit`` bytes (``ulimit -f``)."""
    old = resource.getrlimit(resource.RLIMIT_FSIZE)
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, old[1]))
    try:
        return cli(argv)
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, old)


@pytest.mark.parametrize("command", ["design-gains", "excite", "estimate"])
def test_a_failing_write_keeps_the_old_file_and_leaves_no_partial(work, tmp_path, command):
    d: Path = work["dir"]  # type: ignore[assignment]
    argv: list[object] = {
        "design-gains": [*DESIGN[:1], *ARM(d), *DESIGN[1:], "--out", tmp_path / "g.toml"],
        "excite": ["excite", *ARM(d), "--iterations", "3", "--out", tmp_path / "g.csv"],
        "estimate": ["estimate", *ARM(d), "--log", d / "base.csv", "--out", tmp_path / "g.csv"],
    }[command]
    code, _, err = cli(argv)
    assert code == 0, err
    out = next(tmp_path.iterdir())
    old = out.read_bytes()
    code, _, err = _limited(2048, argv)  # the (ulimit -f 2; ...)
    assert code == 1
    one_error(err, str(out), "unchanged")
    assert out.read_bytes() == old
    assert [p.name for p in tmp_path.iterdir()] == [out.name]


def test_a_killed_runs_partial_file_is_cleaned_up(work, tmp_path):
    d: Path = work["dir"]  # type: ignore[assignment]
    stale = tmp_path / ".e.csv.999999999.partial.csv"  # a pid that does not exist
    stale.write_bytes(b"x" * 1000)
    code, _, _ = cli(["estimate", *ARM(d), "--log", d / "base.csv", "--out", tmp_path / "e.csv"])
    assert code == 0 and not stale.exists()


# -- silently wrong ------------------------------------------------------------------------
def _estimate_errors(work, log: Path, *extra: object) -> tuple[np.ndarray, np.ndarray, int]:
    d: Path = work["dir"]  # type: ignore[assignment]
    out = log.with_name(log.stem + "_e.csv")
    code, _, err = cli(["estimate", *ARM(d), "--log", log, "--out", out, "--force", *extra])
    assert code == 0, err
    est = read_estimates(out)
    return est.tau_ext - work["truth"], est.valid, est.faults


def _write(work, name: str, *, t=None, q=None, tau=None) -> Path:
    sim = work["sim"]
    path = work["dir"] / name  # type: ignore[operator]
    write_log(path, sim.t if t is None else t, sim.q if q is None else q,
              sim.tau if tau is None else tau, work["robot"].joint_names, tau_ext=sim.tau_ext,
              v=sim.velocity)  # fmt: skip
    return path


@pytest.fixture(scope="module")
def long(work, tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    """The issue's own 6 s log (the grid of a jittered clock needs a few thousand stamps)."""
    d = tmp_path_factory.mktemp("long")
    sim = paper_scenario("sin", duration=6.0).run(substeps=2)
    out = {"dir": d, "sim": sim, "robot": work["robot"]}
    shutil.copy(robots_dir() / "paper_arm.urdf", d / "arm.urdf")
    out["truth"] = sim.tau_ext
    err, valid, _ = _estimate_errors(out, _write(out, "base.csv"))
    out["rms"] = float(np.sqrt(np.mean(err[valid] ** 2)))
    return out


@pytest.mark.parametrize("jitter", [0.25e-3, 0.3e-3, 0.45e-3])
@pytest.mark.parametrize("repair", [False, True])
def test_jitter_up_to_half_a_tick_is_jitter_not_gaps(long, jitter, repair):
    rng = np.random.default_rng(int(jitter * 1e6))
    sim = long["sim"]
    t = sim.t + rng.uniform(-jitter, jitter, sim.t.shape[0])  # positions exact on the grid
    log = _write(long, f"jitter{jitter:g}{repair}.csv", t=t)
    err, valid, faults = _estimate_errors(long, log, *(["--repair-timestamps"] * repair))
    assert not (faults & 1).any(), "false gaps"
    rms = float(np.sqrt(np.mean(err[valid] ** 2)))
    assert rms <= 2.0 * long["rms"], (rms, long["rms"])
    assert valid.mean() > 0.9


@pytest.mark.parametrize("value", [61.0, 1e3, 1e4, -1e4])
def test_saturation_invalidates_what_its_effect_lasts_for(work, value):
    tau = work["sim"].tau.copy()
    tau[K, 0] = value  # effort limit 60 N m
    err, valid, faults = _estimate_errors(work, _write(work, f"sat{value:g}.csv", tau=tau))
    assert faults[K] & 8
    worst = float(np.abs(err[valid]).max())
    assert worst <= 5.0 * work["rms"], (worst, work["rms"])


@pytest.mark.parametrize("size", [1e-5, 1e-4, 1e-3, 5e-3, 9.9e-3, 0.2])
@pytest.mark.parametrize("joint", [0, 2])
def test_a_position_spike_of_any_size_leaves_no_wrong_valid_sample(work, size, joint):
    q = work["sim"].q.copy()
    q[K, joint] += size
    err, valid, _ = _estimate_errors(work, _write(work, f"spike{size:g}_{joint}.csv", q=q))
    worst = float(np.abs(err[valid]).max())
    assert worst <= 5.0 * work["rms"], (worst, work["rms"])
    assert valid[K + 200 :].mean() > 0.95  # the window is measured, not the rest of the log


def test_spike_test_scales_with_the_sensor_noise(work):
    sim = work["sim"]
    noise = np.random.default_rng(3).normal(0.0, 2e-5, sim.q.shape)
    noisy = _write(work, "noisy.csv", q=sim.q + noise)
    err0, valid0, _ = _estimate_errors(work, noisy)
    rms = float(np.sqrt(np.mean(err0[valid0] ** 2)))
    q = sim.q + noise
    q[K, 1] += 1e-3  # 50 σ: far below the glitch threshold, far above the noise
    err, valid, _ = _estimate_errors(work, _write(work, "noisy_spike.csv", q=q))
    # the spike's own effect on the samples still valid (the noise is common to both runs)
    assert float(np.abs(err - err0)[valid].max()) <= 5.0 * rms
    # noise alone does not trip it: as many valid samples as without the test's windows
    assert valid0[500:].mean() >= 0.99, valid0[500:].mean()  # after the start-up window


def _npz(work, name: str, **change) -> Path:
    sim = work["sim"]
    arrays = {"t": sim.t, "q": sim.q, "tau": sim.tau, **change}
    path = work["dir"] / name  # type: ignore[operator]
    np.savez(path, **arrays)
    return path


@pytest.mark.parametrize(
    "dtype, fragment",
    [("float16", "float32 or wider"), ("bool", "dtype bool"), ("datetime64[ns]", "datetime64")],
)
def test_positions_must_be_float32_or_wider(work, dtype, fragment):
    d: Path = work["dir"]  # type: ignore[assignment]
    q = work["sim"].q
    bad = q.astype(dtype) if dtype != "datetime64[ns]" else (q * 1e9).astype("datetime64[ns]")
    code, _, err = cli(["estimate", *ARM(d), "--log", _npz(work, f"q_{dtype[:5]}.npz", q=bad),
                        "--out", d / "x.csv"])  # fmt: skip
    assert code == 1
    one_error(err, "'q'", fragment)
    assert not (d / "x.csv").exists()


def test_float32_positions_are_accepted(work):
    d: Path = work["dir"]  # type: ignore[assignment]
    log = _npz(work, "q32.npz", q=work["sim"].q.astype(np.float32))
    code, _, err = cli(["estimate", *ARM(d), "--log", log, "--out", d / "q32_e.csv", "--force"])
    assert code == 0, err


def test_joint_names_that_need_quoting_are_refused_in_csv(work, tmp_path):
    sim = work["sim"]
    urdf = (robots_dir() / "paper_arm.urdf").read_text().replace('"joint1"', '"j,1"')
    (tmp_path / "arm.urdf").write_text(urdf)
    names = ["j,1", "joint2", "joint3"]
    log = tmp_path / "log.npz"
    np.savez(log, t=sim.t, q=sim.q, tau=sim.tau, joint_names=np.array(names))
    code, _, err = cli(["estimate", "--urdf", tmp_path / "arm.urdf", "--log", log,
                        "--out", tmp_path / "e.csv"])  # fmt: skip
    assert code == 1 and not (tmp_path / "e.csv").exists()
    one_error(err, "'velocity_j,1'", ".npz")
    code, _, err = cli(["estimate", "--urdf", tmp_path / "arm.urdf", "--log", log,
                        "--out", tmp_path / "e.npz"])  # fmt: skip
    assert code == 0, err
    assert read_estimates(tmp_path / "e.npz").joint_names[0] == "j,1"


# -- hangs and unbounded memory (small versions; bench_reliability.py has the large ones) --
def _refused_fast(argv: list[object], *fragments: str, limit: float = 5.0, code: int = 1) -> None:
    start = time.perf_counter()
    got, _, err = cli(argv)
    assert time.perf_counter() - start < limit
    assert got == code, err
    one_error(err, *fragments)


def test_a_fifo_log_is_refused_not_waited_for(work, tmp_path):
    fifo = tmp_path / "log.csv"
    os.mkfifo(fifo)
    _refused_fast(["estimate", *ARM(work["dir"]), "--log", fifo, "--out", tmp_path / "e.csv"],
                  "FIFO")  # fmt: skip


def test_dev_zero_is_refused(work, tmp_path):
    _refused_fast(["estimate", *ARM(work["dir"]), "--log", "/dev/zero", "--out",
                   tmp_path / "e.csv"], "device")  # fmt: skip


def test_a_file_without_line_breaks_is_refused_from_its_first_mebibyte(work, tmp_path):
    big = tmp_path / "big.csv"
    big.write_bytes(b"t" * (3 << 20))
    _refused_fast(["estimate", *ARM(work["dir"]), "--log", big, "--out", tmp_path / "e.csv"],
                  "longer than")  # fmt: skip


def test_an_ignored_compressed_array_is_never_decompressed(work, tmp_path):
    import tracemalloc

    sim = work["sim"]
    log = tmp_path / "bomb.npz"
    with zipfile.ZipFile(log, "w", zipfile.ZIP_DEFLATED) as z:
        for key, a in {"t": sim.t, "q": sim.q, "tau": sim.tau}.items():
            with z.open(f"{key}.npy", "w") as f:
                np.lib.format.write_array(f, np.asarray(a))
        with z.open("junk.npy", "w", force_zip64=True) as f:  # 400 MB of zeros, ~400 kB
            np.lib.format.write_array_header_1_0(f, {"descr": "<f8", "fortran_order": False,
                                                     "shape": (50_000_000,)})  # fmt: skip
            block = bytes(1 << 20)
            for _ in range(400):
                f.write(block)
    tracemalloc.start()
    code, out, err = cli(["estimate", *ARM(work["dir"]), "--log", log, "--out", tmp_path / "e.csv"])
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert code == 0, err
    assert "junk" in out
    assert peak < 100e6, peak


def test_an_npz_header_claiming_1e12_elements_is_refused(work, tmp_path):
    sim = work["sim"]
    log = tmp_path / "claim.npz"
    with zipfile.ZipFile(log, "w") as z:
        for key, a in {"t": sim.t, "tau": sim.tau}.items():
            with z.open(f"{key}.npy", "w") as f:
                np.lib.format.write_array(f, np.asarray(a))
        with z.open("q.npy", "w") as f:
            np.lib.format.write_array_header_1_0(f, {"descr": "<f8", "fortran_order": False,
                                                     "shape": (10**12,)})  # fmt: skip
    _refused_fast(["estimate", *ARM(work["dir"]), "--log", log, "--out", tmp_path / "e.csv"],
                  "claims shape")  # fmt: skip


@pytest.mark.parametrize("pattern", ["{i:>2000000000}", "q{joint.__class__}", "q{0}", "{i" * 300])
def test_column_patterns_are_bounded(work, tmp_path, pattern):
    d: Path = work["dir"]  # type: ignore[assignment]
    _refused_fast(["estimate", *ARM(d), "--log", d / "base.csv", "--q-column", pattern,
                   "--out", tmp_path / "e.csv"], "LogFormat.q")  # fmt: skip


SIZES = {
    "design-gains --dt 1e-7": (["design-gains", "--disturbance-bound", "30", "--dt", "1e-7"],
                               "--dt must be"),
    "design-gains --dt 1e-8": (["design-gains", "--disturbance-bound", "30", "--dt", "1e-8"],
                               "--dt must be"),
    "design-gains --samples 1000000000": (
        ["design-gains", "--disturbance-bound", "30", "--dt", "0.001", "--samples",
         "1000000000"], "--samples must be"),
    "bounds --samples 100000000": (["bounds", "--samples", "100000000"], "--samples must be"),
    "estimate --delay 1e300": (["estimate", "--log", "{d}/base.csv", "--delay", "1e300"],
                               "--delay must be"),
    "estimate --delay 1e4": (["estimate", "--log", "{d}/base.csv", "--delay", "1e4"],
                             "--delay must be"),
    "excite --duration 1e9": (["excite", "--out", "{d}/x.csv", "--duration", "1e9"],
                              "--duration must be"),
    "excite --harmonics 1000000": (["excite", "--out", "{d}/x.csv", "--harmonics", "1000000"],
                                   "--harmonics must be"),
}  # fmt: skip


@pytest.mark.parametrize("case", list(SIZES))
def test_sizes_and_dt_are_range_checked_before_work(work, case):
    d = work["dir"]
    argv, fragment = SIZES[case]
    _refused_fast([argv[0], *ARM(d), *(a.format(d=d) for a in argv[1:])], fragment, limit=3.0)  # type: ignore[arg-type]


def test_reproduce_duration_is_range_checked(tmp_path):
    _refused_fast(["reproduce", "paper", "--out", tmp_path / "p", "--duration", "1e9"],
                  "--duration must be")  # fmt: skip
    assert not (tmp_path / "p").exists()


def test_a_log_with_a_sample_period_of_1e7_s_is_refused(work, tmp_path):
    sim = work["sim"]
    n = 100
    log = tmp_path / "fast.csv"
    write_log(log, np.arange(n) * 1e-7, sim.q[:n], sim.tau[:n], work["robot"].joint_names)
    _refused_fast(["estimate", *ARM(work["dir"]), "--log", log, "--out", tmp_path / "e.csv"],
                  "sample period")  # fmt: skip


# -- raw tracebacks: each is one line now -----------------------------------------------------
def _loop(tmp_path: Path, name: str) -> Path:
    a, b = tmp_path / f"{name}_a", tmp_path / name
    a.symlink_to(b)
    b.symlink_to(a)
    return b


def _nested(tmp_path: Path, name: str) -> Path:
    p = tmp_path / name
    p.write_text("x = " + "[" * 1000 + "]" * 1000 + "\n")
    return p


TRACEBACKS = {
    "symlink loop as --log": (lambda d, tp: ["estimate", *ARM(d), "--log",
                                             _loop(tp, "loop.csv"), "--out", tp / "e.csv"],
                              "symbolic link"),
    "symlink loop as --out": (lambda d, tp: ["estimate", *ARM(d), "--log", d / "base.csv",
                                             "--out", _loop(tp, "loop.csv")], "--out"),
    "symlink loop as --urdf": (lambda d, tp: ["estimate", "--urdf", _loop(tp, "loop.urdf"),
                                              "--log", d / "base.csv", "--out", tp / "e.csv"],
                               "loop.urdf"),
    ".npy renamed .npz": (lambda d, tp: ["estimate", *ARM(d), "--log", _npy(tp), "--out",
                                         tp / "e.csv"], "single .npy array"),
    "TOML nested 1000 deep as --gains": (lambda d, tp: ["estimate", *ARM(d), "--log",
                                                        d / "base.csv", "--gains",
                                                        _nested(tp, "g.toml"), "--out",
                                                        tp / "e.csv"], "too deeply"),
    "TOML nested 1000 deep as --log-format": (lambda d, tp: ["estimate", *ARM(d), "--log",
                                                             d / "base.csv", "--log-format",
                                                             _nested(tp, "f.toml"), "--out",
                                                             tp / "e.csv"], "too deeply"),
    "non-UTF-8 --log-format": (lambda d, tp: ["estimate", *ARM(d), "--log", d / "base.csv",
                                              "--log-format", _bytes(tp, b"q = '\xff'\n"),
                                              "--out", tp / "e.csv"], "UTF-8"),
    "required = 5 in a log format": (lambda d, tp: ["estimate", *ARM(d), "--log",
                                                    d / "base.csv", "--log-format",
                                                    _bytes(tp, b"required = 5\n"), "--out",
                                                    tp / "e.csv"], "required"),
}  # fmt: skip


def _npy(tmp_path: Path) -> Path:
    p = tmp_path / "log.npz"
    with p.open("wb") as fh:
        np.save(fh, np.zeros(10))
    return p


def _bytes(tmp_path: Path, data: bytes) -> Path:
    p = tmp_path / "fmt.toml"
    p.write_bytes(data)
    return p


@pytest.mark.parametrize("case", list(TRACEBACKS))
def test_no_raw_traceback(work, tmp_path, case):
    make, fragment = TRACEBACKS[case]
    code, _, err = cli(make(work["dir"], tmp_path))
    assert code == 1, err
    one_error(err, fragment)


# -- unclear messages --------------------------------------------------------------------------
def test_a_folder_as_log_is_not_called_a_ros_bag_error(work, tmp_path):
    (tmp_path / "logs").mkdir()
    code, _, err = cli(["estimate", *ARM(work["dir"]), "--log", tmp_path / "logs",
                        "--out", tmp_path / "e.csv"])  # fmt: skip
    assert code == 1
    one_error(err, "not a ROS 2 bag", "--preset gaz")
    assert "Expected metadata" not in err


def test_a_1e308_torque_cell_is_named_not_called_divergence(work):
    tau = work["sim"].tau.copy()
    tau[K, 1] = 1e308
    log = _write(work, "huge.csv", tau=tau)
    code, _, err = cli(["estimate", *ARM(work["dir"]), "--log", log, "--out",
                        work["dir"] / "huge_e.csv"])  # fmt: skip
    assert code == 1
    one_error(err, f"sample {K}", "tau_joint2", "broken cell")
    assert "diverged" not in err


def test_usage_errors_exit_2():
    assert cli(["estimate", "--bogus"])[0] == 2
    assert cli(["design-gains", "--samples", "1e9"])[0] == 2  # argparse: not an int


NOT_FIXED = "not fixed in issue 26 (model loading and the unit check): see the issue-26 report"


@pytest.mark.xfail(strict=True, reason=NOT_FIXED)
def test_a_two_pi_jump_on_a_limited_joint_is_not_called_degrees(work):
    q = work["sim"].q.copy()
    q[K:, 0] += 2.0 * np.pi
    log = _write(work, "wrap.csv", q=q)
    code, _, err = cli(["estimate", *ARM(work["dir"]), "--log", log, "--out",
                        work["dir"] / "wrap_e.csv"])  # fmt: skip
    assert code == 1
    assert "degrees" not in err


if sys.platform != "linux":  # pragma: no cover - FIFOs, /dev/zero and rlimits as on Linux
    pytestmark = pytest.mark.skip(reason="the battery's file-system cases assume Linux")
