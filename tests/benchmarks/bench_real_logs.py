"""Benchmark of issue 13: real Franka Panda logs end to end through ``ismo estimate``.

Targets (each printed beside its figure, per file and per joint):

1. ``ismo estimate --robot panda --locked-joint panda_finger_joint1 panda_finger_joint2
   --remove-subtree panda_hand --preset franka --log F`` on three beam_handling logs:
   bias of the estimate against Franka's own (sign flipped), every joint, ≤ 0.3 N m.
2. The same log with the time column in ms, the columns named but no preset or unit:
   refused, exit 1, nothing written.
3. The free-motion log of Gaz et al. as logged, with ``--repair-timestamps``: residual RMS
   (the estimate; the true external torque is zero) on joints 1–4 within 10 % of the run
   on the rebuilt 1 kHz tick (repeated samples and stale positions dropped,
   t_k = k · 1 ms). The run with ``--time-from-velocity`` is printed for information.
4. Invalid samples caused by the beam logs' 2–4 ms gaps: ≤ 5 per gap (the samples after the
   start-up, whose RECOVERING samples are the start-up rule's, not the gaps').
5. Read, estimate and write a synthetic 10-minute 1 kHz Panda CSV in Franka's layout:
   ≤ 30 s and ≤ 1 GB peak memory (the CLI in a subprocess; its peak RSS is its VmHWM
   from /proc, because getrusage's ru_maxrss of a child also counts the memory of the
   benchmark process that spawned it, which holds the generated log).
   The split per stage (load the robot, read, estimate, write, compare with the
   reference) is measured in a second subprocess running the CLI's own functions, with
   the peak RSS after each stage. Needs no data: ``--only-long`` runs this part alone.

Data (not in the repository, their licences forbid it): ``--data DIR`` is either the
beam_handling folder ``data/param_estimation_ICRA`` or a folder holding it and/or the Gaz
``rbt_log`` folder; by default both are looked up under /work/data. To fetch them::

    git clone https://github.com/shamilmamedov/beam_handling
    git clone https://github.com/marcocognetti/FrankaEmikaPandaDynModel
    python tests/benchmarks/bench_real_logs.py \\
        --data beam_handling/data/param_estimation_ICRA \\
        --gaz FrankaEmikaPandaDynModel/matlab/data/Exciting_Traj/Trajectory_1/rbt_log

Run: ``/work/venv/bin/python tests/benchmarks/bench_real_logs.py [--data DIR] [--gaz DIR]
[--skip-long | --only-long]``
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import ismo
import ismo.io.formats
import ismo.io.logs
import ismo.io.readers
from ismo.cli import comparison
from ismo.io.logs import read_log

BEAM_FILES = ("ocp_Xdown_15cm_0.35s_1.csv", "ocp_Z_15cm_0.42s_1.csv", "ocp_Xup_25cm_0.44s_1.csv")
DEFAULT_BEAM = Path("/work/data/beam_handling/data/param_estimation_ICRA")
DEFAULT_GAZ = Path("/work/data/gaz/matlab/data/Exciting_Traj/Trajectory_1/rbt_log")
PANDA = [
    "--robot",
    "panda",
    "--locked-joint",
    "panda_finger_joint1",
    "panda_finger_joint2",
    "--remove-subtree",
    "panda_hand",
]
BIAS_TARGET = 0.3  # [N m]
GAP_TARGET = 5  # invalid samples per gap
RMS_TARGET = 0.10  # relative difference
TIME_TARGET = 30.0  # [s]
MEMORY_TARGET = 1024.0  # [MB]


def cli(*args: str | Path) -> subprocess.CompletedProcess[str]:
    """Run ``python -m ismo ARGS`` and return the completed process."""
    return subprocess.run(
        [sys.executable, "-m", "ismo", *map(str, args)], capture_output=True, text=True
    )


def peak_mb() -> float:
    """Peak resident memory of this process [MB].

    VmHWM of /proc/self/status, which starts afresh at exec; ru_maxrss (the fallback
    where /proc is missing) keeps the high-water mark of the process that spawned it.
    """
    status = Path("/proc/self/status")
    if status.exists():
        for line in status.read_text().splitlines():
            if line.startswith("VmHWM:"):
                return float(line.split()[1]) / 1024.0  # kB -> MB
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


#: ``python -m ismo ARGS`` that prints its own peak RSS [MB] as the last line of stderr.
_MEASURED_CLI = (
    "import sys\n"
    "from ismo.cli import main\n"
    "rc = main(sys.argv[1:])\n"
    "sys.path.insert(0, {here!r})\n"
    "from bench_real_logs import peak_mb\n"
    "print(f'peak-rss-mb {{peak_mb():.1f}}', file=sys.stderr)\n"
    "sys.exit(rc)\n"
)


def mark(ok: bool) -> str:
    """'yes' or '**NO**'."""
    return "yes" if ok else "**NO**"


def bare_panda() -> ismo.Robot:
    """The robot of the issue's command: the Panda arm without its hand."""
    robot = ismo.Robot.from_example_robot_data(
        "panda", locked_joints=("panda_finger_joint1", "panda_finger_joint2")
    )
    return robot.without_subtree("panda_hand")


def beam(folder: Path, out: Path) -> bool:
    """Targets 1, 2 and 4 on the beam_handling logs."""
    robot = bare_panda()
    all_ok = True
    print("## 1. bias against Franka's tau_ext_hat_filtered (sign flipped) [N m]\n")
    print("| file | " + " | ".join(f"j{i + 1}" for i in range(7)) + " | max abs | target | met |")
    print("|---|" + "---|" * 10)
    gap_rows = []
    for name in BEAM_FILES:
        log_path = folder / name
        est = out / f"{log_path.stem}_estimates.npz"
        r = cli("estimate", *PANDA, "--preset", "franka", "--log", log_path, "--out", est)
        if r.returncode != 0:
            print(f"| {name} | failed: {r.stderr.strip()} |")
            all_ok = False
            continue
        log = read_log(log_path, robot, format="franka", resample=False)
        res = ismo.read_estimates(est, observer="ismo")  # checks valid == (faults == 0)
        c = comparison(res, log.tau_ext)
        worst = float(np.max(np.abs(c["bias"])))
        ok = worst <= BIAS_TARGET
        all_ok &= ok
        cells = " | ".join(f"{b:+.3f}" for b in c["bias"])
        print(f"| {name} | {cells} | {worst:.3f} | ≤ {BIAS_TARGET} | {mark(ok)} |")
        gaps = int(np.count_nonzero(res.faults & int(ismo.Fault.GAP)))
        resets = int(np.count_nonzero(res.faults & int(ismo.Fault.RESET)))
        # The samples before the first valid one are the start-up rule's (RECOVERING after
        # the reset at sample 0), not the gaps'; a gap inside them would show as GAP there.
        startup = int(np.argmax(res.valid)) if res.valid.any() else len(res)
        early_gaps = int(np.count_nonzero(res.faults[:startup] & int(ismo.Fault.GAP)))
        invalid = int(np.count_nonzero(~res.valid[startup:]))
        d = np.diff(log.t)
        missing = int(np.sum(np.rint(d / log.dt) - 1))
        gap_rows.append((name, gaps, missing, resets, (startup, early_gaps, invalid), c))
    print("\nbias-free RMS [N m] and correlation [-] per joint (information):\n")
    print("| file | " + " | ".join(f"j{i + 1} RMS / corr" for i in range(7)) + " |")
    print("|---|" + "---|" * 7)
    for name, *_, c in gap_rows:
        print(
            f"| {name} | "
            + " | ".join(f"{r:.3f} / {k:.2f}" for r, k in zip(c["rms"], c["corr"], strict=True))
            + " |"
        )

    print("\n## 4. invalid samples caused by the gaps\n")
    print(
        "| file | gaps | dropped samples | resets | start-up invalid (gaps in it) | invalid "
        "after the start-up | per gap | target | met |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for name, gaps, missing, resets, (startup, early_gaps, invalid), _ in gap_rows:
        per = invalid / (gaps - early_gaps) if gaps > early_gaps else 0.0
        ok = per <= GAP_TARGET and resets == 0
        all_ok &= ok
        print(
            f"| {name} | {gaps} | {missing} | {resets} | {startup} ({early_gaps}) | {invalid} | "
            f"{per:.2f} | ≤ {GAP_TARGET} | {mark(ok)} |"
        )

    print("\n## 2. time column in ms, columns named, no preset or unit\n")
    log_path = folder / BEAM_FILES[0]
    est = out / "refused.csv"
    r = cli(
        "estimate",
        *PANDA,
        "--log",
        log_path,
        "--out",
        est,
        "--time-column",
        "duration",
        "--q-column",
        "q[{i}]",
        "--tau-column",
        "tau_J[{i}]",
        "--reference-column",
        "tau_ext_hat_filtered[{i}]",
        "--reference-scale",
        "-1",
    )
    written = sorted(p.name for p in out.iterdir() if p.name.startswith("refused"))
    ok = r.returncode == 1 and not written and "--time-unit ms" in r.stderr
    all_ok &= ok
    print(f"exit code {r.returncode}, files written {written or 'none'}: {mark(ok)}")
    print(f"message: {r.stderr.strip()}")
    return all_ok


def gaz(folder: Path, out: Path) -> bool:
    """Target 3 on the free-motion log of Gaz et al."""
    robot = bare_panda()
    print("\n## 3. free-motion log: as logged with --repair-timestamps vs the rebuilt tick\n")
    repaired = out / "gaz_repaired.npz"
    r = cli("estimate", *PANDA, "--preset", "gaz", "--log", folder, "--out", repaired,
            "--repair-timestamps")  # fmt: skip
    if r.returncode != 0:
        print(f"failed: {r.stderr.strip()}")
        return False
    print("\n".join("    " + line for line in r.stdout.splitlines()[:3]))
    raw = ismo.io.readers.read_files(folder, robot.joint_names, ismo.io.formats.preset("gaz"))
    from ismo.io.timestamps import repeated_samples, stale_positions

    # the reference: duplicates (repeated rows, and rows repeating the previous
    # positions while the arm moves) dropped, t_k = k·1 ms
    keep = np.flatnonzero(~repeated_samples(raw.q, raw.tau, raw.v))
    keep = keep[~stale_positions(raw.q[keep])]
    n = keep.size
    rebuilt = out / "gaz_rebuilt.csv"
    ismo.io.logs.write_log(
        rebuilt, 1e-3 * np.arange(n), raw.q[keep], raw.tau[keep], robot.joint_names, v=raw.v[keep]
    )
    ref = out / "gaz_rebuilt_estimates.npz"
    r2 = cli("estimate", *PANDA, "--log", rebuilt, "--out", ref)
    if r2.returncode != 0:
        print(f"failed: {r2.stderr.strip()}")
        return False
    as_logged = out / "gaz_as_logged.npz"
    r3 = cli("estimate", *PANDA, "--preset", "gaz", "--log", folder, "--out", as_logged)
    timed = out / "gaz_time_from_velocity.npz"
    r4 = cli("estimate", *PANDA, "--preset", "gaz", "--log", folder, "--out", timed,
             "--time-from-velocity")  # fmt: skip
    for r in (r3, r4):
        if r.returncode != 0:
            print(f"failed: {r.stderr.strip()}")
    rows = []
    runs = (
        ("repaired", repaired),
        ("rebuilt tick", ref),
        ("as logged", as_logged),
        ("--time-from-velocity (info)", timed),
    )
    for label, path in runs:
        if not path.exists():
            rows.append((label, None, None, "failed"))
            continue
        est_run = ismo.read_estimates(path)
        tau, valid = est_run.tau_ext, est_run.valid
        rows.append(
            (
                label,
                np.sqrt(np.mean(tau**2, axis=0)),
                np.sqrt(np.mean(tau[valid] ** 2, axis=0)),
                f"{int((~valid).sum())} invalid of {len(valid)}",
            )
        )
    print("\nresidual RMS [N m] (all samples | valid samples only):\n")
    print("| run | " + " | ".join(f"j{i + 1}" for i in range(7)) + " | note |")
    print("|---|" + "---|" * 8)
    for label, rms_all, rms_valid, note in rows:
        if rms_all is None:
            print(f"| {label} | {note} |")
            continue
        cells = " | ".join(f"{a:.2f} ({b:.2f})" for a, b in zip(rms_all, rms_valid, strict=True))
        print(f"| {label} | {cells} | {note} |")
    rep, reb = rows[0], rows[1]
    ok_all = True
    print("\n| joint | repaired / rebuilt - 1 (all) | (valid) | target | met |")
    print("|---|---|---|---|---|")
    for j in range(4):
        ra = rep[1][j] / reb[1][j] - 1.0
        rv = rep[2][j] / reb[2][j] - 1.0
        ok = abs(ra) <= RMS_TARGET and abs(rv) <= RMS_TARGET
        ok_all &= ok
        print(f"| j{j + 1} | {ra:+.3f} | {rv:+.3f} | within ±{RMS_TARGET:.0%} | {mark(ok)} |")
    return ok_all


def long_log(out: Path) -> bool:
    """Target 5: a synthetic 10-minute 1 kHz Panda log in Franka's layout."""
    n = 600_000
    rng = np.random.default_rng(0)
    t = np.arange(n) * 1e-3
    q0 = np.array([0.0, -0.4, 0.0, -2.0, 0.0, 1.6, 0.8])
    q = q0 + 0.3 * np.sin(2 * np.pi * 0.2 * t[:, None] + np.arange(7))
    dq = 0.3 * 2 * np.pi * 0.2 * np.cos(2 * np.pi * 0.2 * t[:, None] + np.arange(7))
    robot = bare_panda()
    tau = np.array([robot.gravity(q[k]) for k in range(0, n, 1000)])
    tau = np.repeat(tau, 1000, axis=0)[:n] + rng.normal(0.0, 0.05, (n, 7))
    ms = 2069250 + np.arange(n)
    path = out / "long.csv"
    cols = ["duration", "success rate"]
    for name in ("q", "q_d", "dq", "dq_d", "tau_J", "tau_ext_hat_filtered"):
        cols += [f"{name}[{i}]" for i in range(7)]
    table = np.column_stack([ms, np.ones(n), q, q, dq, dq, tau, rng.normal(0.0, 0.1, (n, 7))])
    with path.open("w") as fh:
        fh.write(", ".join(cols) + "\n")
        for s in range(0, n, 20000):
            fh.write(
                "".join(",".join(f"{x:.9g}" for x in row) + "\n" for row in table[s : s + 20000])
            )
    del table, q, dq, tau
    size = path.stat().st_size / 1e6
    est = out / "long_estimates.csv"
    code = _MEASURED_CLI.format(here=str(Path(__file__).resolve().parent))
    print("\n## 5. 10-minute 1 kHz Panda CSV (Franka layout, 44 columns)\n")
    print(f"log {size:.0f} MB, {n} rows")
    ok = True
    # A first run designs the default gains (an empty cache), a second reads them back.
    cache = out / "gain_cache"
    for label in ("first run (default gains designed)", "second run (gains from the cache)"):
        t0 = time.perf_counter()
        r = subprocess.run(
            [sys.executable, "-c", code, "estimate", *PANDA, "--preset", "franka", "--log",
             str(path), "--out", str(est)],
            capture_output=True,
            text=True,
            env={**os.environ, "ISMO_CACHE_DIR": str(cache)},
        )  # fmt: skip
        wall = time.perf_counter() - t0
        if r.returncode != 0:
            print(f"failed: {r.stderr.strip()}")
            return False
        peak = float(r.stderr.strip().splitlines()[-1].split()[-1])
        ok_t, ok_m = wall <= TIME_TARGET, peak <= MEMORY_TARGET
        ok &= ok_t and ok_m
        print(f"{label}: read + estimate + write wall time {wall:.1f} s (target ≤ "
              f"{TIME_TARGET:.0f} s): {mark(ok_t)}; peak memory (VmHWM of the CLI process) "
              f"{peak:.0f} MB (target ≤ {MEMORY_TARGET:.0f} MB): {mark(ok_m)}")  # fmt: skip
    print(f"output {est.stat().st_size / 1e6:.0f} MB")
    split = subprocess.run(
        [sys.executable, __file__, "--stages", str(path), str(out / "stages_estimates.csv")],
        capture_output=True,
        text=True,
        env={**os.environ, "ISMO_CACHE_DIR": str(cache)},
    )
    print("\nper stage, in a second process (the CLI's functions, same arguments):\n")
    if split.returncode != 0:
        print(f"failed: {split.stderr.strip()}")
        return False
    print("| stage | wall time [s] | peak RSS after it [MB] |")
    print("|---|---|---|")
    print(split.stdout.strip())
    return ok


def stages(log_path: Path, out: Path) -> None:
    """Time the stages of ``ismo estimate`` on one log with the CLI's own functions.

    Prints one Markdown row per stage: wall time [s] and the process's peak RSS [MB].
    """
    from ismo.cli import (
        _make_observer,
        _print_comparison,
        build_parser,
        log_format_from_args,
        read_log_from_args,
        robot_from_args,
        run_observer,
    )
    from ismo.io.logs import write_estimates

    args = build_parser().parse_args(
        ["estimate", *PANDA, "--preset", "franka", "--log", str(log_path), "--out", str(out)]
    )
    rows = []
    total = 0.0

    def stage(name: str, t0: float) -> float:
        nonlocal total
        t1 = time.perf_counter()
        total += t1 - t0
        peak = peak_mb()
        rows.append(f"| {name} | {t1 - t0:.2f} | {peak:.0f} |")
        return t1

    t0 = time.perf_counter()
    robot = robot_from_args(args)
    t0 = stage("load the robot (import, URDF)", t0)
    log = read_log_from_args(args, robot, log_format_from_args(args))
    t0 = stage(f"read ({len(log)} rows, checks included)", t0)
    with contextlib.redirect_stdout(io.StringIO()):
        observer = _make_observer(args, robot, log.dt)
    t0 = time.perf_counter()
    result = run_observer(observer, log)
    t0 = stage(f"estimate ({(time.perf_counter() - t0) / len(log) * 1e6:.1f} µs/sample)", t0)
    write_estimates(out, result)
    t0 = stage("write", t0)
    with contextlib.redirect_stdout(io.StringIO()):
        _print_comparison(result, log)
    stage("compare with the reference (summary)", t0)
    rows.append(f"| total (without the interpreter start) | {total:.2f} | |")
    print("\n".join(rows))


def main() -> None:
    """Measure and print each figure beside its target."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=DEFAULT_BEAM, help="beam_handling folder")
    ap.add_argument("--gaz", type=Path, default=DEFAULT_GAZ, help="Gaz rbt_log folder")
    ap.add_argument("--skip-long", action="store_true", help="skip the 10-minute log")
    ap.add_argument(
        "--only-long", action="store_true", help="run only the 10-minute log (needs no data)"
    )
    ap.add_argument("--stages", nargs=2, type=Path, metavar=("LOG", "OUT"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.stages:
        stages(*args.stages)
        return
    if args.only_long and args.skip_long:
        ap.error("--only-long and --skip-long exclude each other")
    beam_dir = args.data
    if beam_dir.is_dir() and not (beam_dir / BEAM_FILES[0]).exists():
        found = sorted(beam_dir.rglob(BEAM_FILES[0]))
        beam_dir = found[0].parent if found else beam_dir
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    print(f"machine: {os.cpu_count()} cores shared with other jobs (load average {load}); "
          f"Python {sys.version.split()[0]}")  # fmt: skip
    ok = True
    with tempfile.TemporaryDirectory() as d:
        out = Path(d)
        if not args.only_long:
            if (beam_dir / BEAM_FILES[0]).exists():
                ok &= beam(beam_dir, out)
            else:
                print(f"beam_handling logs not found in {beam_dir}; see the module docstring.")
                ok = False
            if (args.gaz / "exciting_traj_time.txt").exists():
                ok &= gaz(args.gaz, out)
            else:
                print(f"Gaz rbt_log not found in {args.gaz}; see the module docstring.")
                ok = False
        if not args.skip_long:
            ok &= long_log(out)
    print(f"\n{'target 5' if args.only_long else 'all targets'} met: {mark(ok)}")


if __name__ == "__main__":
    main()
