"""Benchmark of the cost of ``import ismo`` (issue 12).

Runs ``python -c "import ismo"`` and ``python -c "import pinocchio"`` alternately in fresh
interpreters (the first run of each is a warm-up that fills the file and bytecode caches)
and prints the median wall time of each and their ratio beside the target ≤ 1.5×. It also
lists which of the heavy optional modules (scipy.optimize, scipy.stats, numba,
matplotlib, mujoco) the import loaded: none should be, they are imported where first
needed.

The target is measured as an installed package runs: with bytecode caches (a private
``PYTHONPYCACHEPREFIX``, ``PYTHONDONTWRITEBYTECODE`` unset for the children). Pinocchio
ships compiled bytecode, ismo's source tree may not have any; with
``PYTHONDONTWRITEBYTECODE=1`` every ismo module is compiled on every import, which the
second table row reports for information.

Usage:
    python tests/benchmarks/bench_import.py [--runs N]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time

TARGET = 1.5
HEAVY = ("scipy.optimize", "scipy.stats", "numba", "matplotlib", "mujoco")


def _env(cached: bool, prefix: str) -> dict[str, str]:
    env = os.environ.copy()
    if cached:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env["PYTHONPYCACHEPREFIX"] = prefix
    else:
        env["PYTHONDONTWRITEBYTECODE"] = "1"
        env.pop("PYTHONPYCACHEPREFIX", None)
    return env


def wall(code: str, env: dict[str, str]) -> float:
    """Wall time [s] of a fresh interpreter running ``code``."""
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], check=True, env=env)
    return time.perf_counter() - t0


def measure(runs: int, env: dict[str, str]) -> tuple[list[float], list[float]]:
    """Alternating timed runs of both imports after one warm-up of each."""
    wall("import ismo", env)
    wall("import pinocchio", env)
    t_ismo, t_pin = [], []
    for _ in range(runs):
        t_ismo.append(wall("import ismo", env))
        t_pin.append(wall("import pinocchio", env))
    return t_ismo, t_pin


def main() -> None:
    """Time both imports and print the figures beside the target."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=15, help="timed runs of each import")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="ismo-pycache-") as prefix:
        results = {cached: measure(args.runs, _env(cached, prefix)) for cached in (True, False)}
    loaded = subprocess.run(
        [
            sys.executable,
            "-c",
            "import sys, ismo; print(' '.join(m for m in "
            f"{HEAVY!r} if m in sys.modules) or 'none')",
        ],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}; {args.runs} runs of each, alternating"
    )
    print("| metric | measured | target | met |\n|---|---|---|---|")
    for cached, (t_ismo, t_pin) in results.items():
        how = "with bytecode caches" if cached else "PYTHONDONTWRITEBYTECODE=1"
        m_ismo, m_pin = statistics.median(t_ismo), statistics.median(t_pin)
        ratios = sorted(a / b for a, b in zip(t_ismo, t_pin, strict=True))
        ratio = m_ismo / m_pin
        met = ("yes" if ratio <= TARGET else "NO") if cached else "info"
        print(
            f"| `import ismo` / `import pinocchio`, {how}: median wall | "
            f"{m_ismo:.3f} s / {m_pin:.3f} s | — | info |"
        )
        print(
            f"| ratio of the medians, {how} | {ratio:.2f}× (pairwise "
            f"{ratios[0]:.2f}–{ratios[-1]:.2f}×) | ≤ {TARGET}× | {met} |"
        )
    print(
        f"| heavy modules loaded by `import ismo` | {loaded} | none | "
        f"{'yes' if loaded == 'none' else 'NO'} |"
    )


if __name__ == "__main__":
    main()
