"""Benchmark of issue 6: ``ismo reproduce paper`` time, and CLI estimate overhead.

Target (issue 6): ``ismo reproduce paper`` (all 5 runs with figures) finishes in under 60 s.

Information (no target): ``ismo estimate`` on a 6 s, 1 kHz CSV log against the bare
library call ``read_log`` + ``estimate`` in this process; the difference is mostly the
interpreter and Pinocchio start-up of the subprocess.

Run: ``/work/venv/bin/python tests/benchmarks/bench_cli.py``
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import ismo
from ismo.io.logs import read_log, write_log
from ismo.model.robot import robots_dir
from ismo.sim.scenarios import paper_scenario


def main() -> None:
    """Measure and print each figure beside its target."""
    urdf = robots_dir() / "paper_arm.urdf"
    with tempfile.TemporaryDirectory() as d:
        out = Path(d)
        t0 = time.perf_counter()
        r = subprocess.run(
            [sys.executable, "-m", "ismo", "reproduce", "paper", "--out", str(out / "paper")],
            capture_output=True,
            text=True,
            check=True,
        )
        t_rep = time.perf_counter() - t0
        assert "metrics.md" in r.stdout

        sim = paper_scenario("sin").run(substeps=4)
        robot = ismo.Robot.paper_arm()
        log_path = write_log(
            out / "run.csv", sim.t, sim.q, sim.tau, robot.joint_names, tau_ext=sim.tau_ext
        )
        t0 = time.perf_counter()
        log = read_log(log_path, robot)
        obs = ismo.IntegralSlidingModeObserver(robot, ismo.ISMOGains.paper(), dt=log.dt)
        obs.estimate(log.q, log.tau)
        t_lib = time.perf_counter() - t0
        t0 = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "ismo", "estimate", "--urdf", str(urdf), "--log",
             str(log_path), "--out", str(out / "est.csv")],
            capture_output=True,
            check=True,
        )  # fmt: skip
        t_cli = time.perf_counter() - t0
    print("machine: 2 cores, shared with other jobs")
    print(f"ismo reproduce paper wall time: {t_rep:.1f} s   (target < 60 s: "
          f"{'met' if t_rep < 60 else 'NOT met'})")  # fmt: skip
    ratio = t_cli / t_lib
    print(f"estimate, 6001 samples: CLI {t_cli:.2f} s, library {t_lib:.2f} s, ratio {ratio:.2f}"
          "   (information, no target)")  # fmt: skip


if __name__ == "__main__":
    main()
