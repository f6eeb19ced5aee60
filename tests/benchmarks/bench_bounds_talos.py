"""Benchmark of ismo.compute_bounds on a 32-joint robot: Talos fixed at its base (issue 12).

Talos from example-robot-data (``talos_reduced.urdf``, loaded with ``Robot.from_urdf``, so
the base is fixed and all 32 joints move), default settings (4096 samples, refinement on).
Prints, beside the targets of issue 12:

* wall time of ``compute_bounds`` (target ≤ 30 s), with the process CPU time beside it
  (the machine is shared: wall time above CPU time is time spent waiting for a core);
* peak resident memory of the whole process, imports included (target ≤ 1 GB);
* that the progress bar is drawn (on stderr, forced on here since a pipe is no terminal).

BLAS threads are pinned to 1 before NumPy loads, so the figures are those of one core.

Usage:
    python tests/benchmarks/bench_bounds_talos.py [--runs N]
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import contextlib  # noqa: E402
import io  # noqa: E402
import platform  # noqa: E402
import resource  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import ismo  # noqa: E402

TARGET_S = 30.0
TARGET_MB = 1024.0


def talos_urdf() -> Path:
    """Path of example-robot-data's ``talos_reduced.urdf`` (the model of ``load("talos")``)."""
    import example_robot_data

    return Path(example_robot_data.load("talos").urdf).resolve()


def row(metric: str, value: str, target: str, ok: bool | None) -> None:
    """Print one line of the table; ``ok=None`` marks an information row."""
    met = "info" if ok is None else ("yes" if ok else "NO")
    print(f"| {metric} | {value} | {target} | {met} |", flush=True)


def main() -> None:
    """Time compute_bounds on Talos and print the figures beside the targets."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=1, help="timed runs (median is reported)")
    args = parser.parse_args()
    robot = ismo.Robot.from_urdf(talos_urdf())
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}; robot {robot.source} with nv = {robot.nv}"
    )
    walls, cpus = [], []
    bar_text = ""
    for k in range(args.runs):
        err = io.StringIO()
        t0, c0 = time.perf_counter(), time.process_time()
        with contextlib.redirect_stderr(err):
            bounds = ismo.compute_bounds(robot, progress=True)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
        if k == 0:
            bar_text = err.getvalue()
    rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    if sys.platform == "darwin":  # ru_maxrss is in bytes there
        rss_mb /= 1024.0
    wall = statistics.median(walls)
    print("| metric | measured | target | met |\n|---|---|---|---|")
    row(
        f"Talos (nv = {robot.nv}) compute_bounds wall time, median of {args.runs}",
        f"{wall:.1f} s (runs {', '.join(f'{w:.1f}' for w in walls)})",
        f"≤ {TARGET_S:.0f} s",
        wall <= TARGET_S,
    )
    row("same, process CPU time", f"{statistics.median(cpus):.1f} s", "—", None)
    row("peak RSS of the process", f"{rss_mb:.0f} MB", f"≤ {TARGET_MB:.0f} MB", rss_mb <= TARGET_MB)
    row(
        "progress bar drawn",
        "yes" if "compute_bounds" in bar_text and "100%" in bar_text else "no",
        "yes",
        "compute_bounds" in bar_text and "100%" in bar_text,
    )
    row(
        "bounds found",
        f"m_o={bounds.m_min:.4g} [kg m^2], c_O={bounds.c_max:.4g} [kg m^2/rad], "
        f"c_rel={bounds.c_rel_max:.4g} [1/rad], K_O={bounds.kinetic_max:.4g} [J]",
        "—",
        None,
    )


if __name__ == "__main__":
    main()
