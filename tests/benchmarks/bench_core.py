"""Benchmark of the observer core against the targets of issue 12.

Prints every measured figure beside its target:

* copies of the ISMO sample update and of the spike/saturation screen in ``src/``, counted
  by a scan of every function's source (the functions found are listed);
* the ``numba`` and ``numpy`` backends on the Section IV run: bit-identical or not;
* the cost of one Panda ``update`` (7 DOF, fingers locked) ÷ one ``pinocchio.aba`` plus
  one ``pinocchio.rnea`` on the same model, in the same process, for both backends
  (``numpy`` is the pure-Python run of the kernel source).

Timings use the process's CPU time by default (``--clock cpu``): on a shared machine
the wall clock also counts the time the process waited for a core, which inflates the
interpreter-bound ``update`` more than the two C++ calls it is divided by. ``--clock wall``
uses ``time.perf_counter``.

Usage:
    python tests/benchmarks/bench_core.py [--src DIR] [--samples N] [--repeats R]
        [--clock cpu|wall]
"""

from __future__ import annotations

import argparse
import ast
import platform
import re
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

import ismo
from ismo.observers import step
from ismo.sim.scenarios import paper_scenario

ROWS: list[tuple[str, str, str, bool | None]] = []
SRC = Path(__file__).resolve().parents[2] / "src"

#: Step 4 of docs/theory.md, the backward-Euler α_s step: every implementation of the
#: ISMO's sample update calls the closed-form solver with the α_s gain.
UPDATE = re.compile(r"(shrink_factor|_shrink)\(.{0,80}alpha", re.IGNORECASE)
#: The spike test: the second difference against the glitch threshold.
SPIKE = re.compile(r"2\.0 \* [\w.\[\]]+ - [\w.\[\]]+\)?\)?\s*\)?\s*>\s*[\w.\[\]]*glitch", re.I)
SPIKE_NUMPY = re.compile(r"extrap = 2\.0 \*")
#: The saturation test: |τ| times the inverse effort limit against 1.
SATURATION = re.compile(r"inv_effort[^\n]*>= 1\.0")


def row(metric: str, value: str, target: str, ok: bool | None) -> None:
    """Record and print one line of the table; ``ok=None`` marks an information row."""
    ROWS.append((metric, value, target, ok))
    met = "info" if ok is None else ("yes" if ok else "NO")
    print(f"| {metric} | {value} | {target} | {met} |", flush=True)


def scan(src: Path) -> dict[str, list[str]]:
    """Functions in ``src`` whose source holds each pattern, as ``file:function``."""
    found: dict[str, list[str]] = {"update": [], "screen": [], "saturation": []}
    for path in sorted(src.rglob("*.py")):
        text = path.read_text(encoding="utf-8")
        for node in ast.walk(ast.parse(text)):
            if not isinstance(node, ast.FunctionDef):
                continue
            body = ast.get_source_segment(text, node) or ""
            where = f"{path.relative_to(src)}:{node.name}"
            if UPDATE.search(body):
                found["update"].append(where)
            if SPIKE.search(body) or SPIKE_NUMPY.search(body):
                found["screen"].append(where)
            if SATURATION.search(body):
                found["saturation"].append(where)
    return found


def copies(src: Path) -> None:
    """One definition each of the sample update and of the screen."""
    found = scan(src)
    for key, label in (
        ("update", "copies of the ISMO sample update (step 4 implemented)"),
        ("screen", "copies of the spike screen"),
        ("saturation", "copies of the saturation screen"),
    ):
        names = found[key]
        row(f"{label} in {src.name}/", f"{len(names)}: {', '.join(names)}", "1", len(names) == 1)


def backends() -> None:
    """numba and numpy backends on the Section IV run (6 s at 1 kHz, Table V)."""
    if not step.have_numba():
        row("numba vs numpy, Section IV run", "numba not installed", "bit-identical", None)
        return
    robot = ismo.Robot.paper_arm()
    run = paper_scenario("sin", dt=1e-3).run(substeps=10)
    x0 = {"q0_hat": np.zeros(3), "v0_hat": np.zeros(3)}
    out = {}
    for backend in ("numpy", "numba"):
        obs = ismo.IntegralSlidingModeObserver(robot, ismo.ISMOGains.paper(), 1e-3, backend=backend)
        out[backend] = obs.estimate(run.q, run.tau, **x0)
    same = all(
        np.array_equal(getattr(out["numba"], f), getattr(out["numpy"], f))
        for f in ("velocity", "tau_ext", "sliding", "faults")
    )
    diff = float(np.max(np.abs(out["numba"].tau_ext - out["numpy"].tau_ext)))
    row(
        "numba vs numpy, Section IV run (velocity, d̂_ext, s, faults)",
        f"{'bit-identical' if same else 'differ'} (max |Δd̂_ext| = {diff:.1e} N m)",
        "bit-identical",
        same,
    )


CLOCKS = {"cpu": time.process_time, "wall": time.perf_counter}


def cost(n: int, repeats: int = 5, clock: str = "cpu") -> None:
    """Panda `update` cost ÷ (aba + rnea), both backends, interleaved, best of each."""
    now = CLOCKS[clock]
    robot = ismo.Robot.from_example_robot_data(
        "panda", locked_joints=("panda_finger_joint1", "panda_finger_joint2")
    )
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(0)
    q0 = pin.neutral(model)
    qs = q0 + 1e-5 * np.cumsum(rng.normal(size=(n, 7)), axis=0)
    tau = robot.gravity(q0)
    v = rng.normal(size=7) * 0.1
    names = ["numpy"] + (["numba"] if step.have_numba() else [])
    observers = {
        b: ismo.IntegralSlidingModeObserver(robot, ismo.ISMOGains.paper(), 1e-3, backend=b)
        for b in names
    }

    def bare() -> float:
        t0 = now()
        for k in range(n):
            pin.aba(model, data, qs[k], v, tau)
            pin.rnea(model, data, qs[k], v, v)
        return (now() - t0) / n

    def update(obs: ismo.IntegralSlidingModeObserver) -> float:
        obs.reset(qs[0])
        t0 = now()
        for k in range(n):
            obs.update(qs[k], tau)
        return (now() - t0) / n

    def split(obs: ismo.IntegralSlidingModeObserver) -> float:
        obs.reset(qs[0])
        t0 = now()
        for k in range(n):
            obs.observe(qs[k])
            obs.command(tau)
        return (now() - t0) / n

    tb: list[float] = []
    tu: dict[str, list[float]] = {b: [] for b in names}
    ts: dict[str, list[float]] = {b: [] for b in names}
    for _ in range(repeats):
        tb.append(bare())
        for b, obs in observers.items():
            tu[b].append(update(obs))
            ts[b].append(split(obs))
    base = min(tb)
    print(f"# Panda: aba+rnea {base * 1e6:.2f} us per sample ({clock} clock, best of {repeats})")
    targets = {"numba": 2.5, "numpy": 6.0}
    for b in names:
        u, s = min(tu[b]), min(ts[b])
        print(f"# backend {b}: update {u * 1e6:.2f} us, observe+command {s * 1e6:.2f} us")
        row(
            f"Panda `update` cost / (aba + rnea), backend {b}",
            f"{u / base:.2f}×",
            f"≤ {targets[b]}×",
            u / base <= targets[b],
        )
        row(
            f"Panda `observe`+`command` cost / (aba + rnea), backend {b}",
            f"{s / base:.2f}×",
            "—",
            None,
        )


def main() -> None:
    """Run the benchmark and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--src", type=Path, default=SRC, help="source tree to scan")
    parser.add_argument("--samples", type=int, default=10000, help="samples per timing run")
    parser.add_argument("--repeats", type=int, default=15, help="timing runs; the best counts")
    parser.add_argument("--clock", choices=sorted(CLOCKS), default="cpu", help="timer")
    args = parser.parse_args()
    print(
        f"# machine: {platform.machine()}, {platform.python_implementation()} "
        f"{platform.python_version()}, pinocchio {pin.__version__}, "
        f"numba {'yes' if step.have_numba() else 'no'}"
    )
    print("| metric | measured | target | met |")
    print("|---|---|---|---|")
    copies(args.src)
    backends()
    cost(args.samples, args.repeats, args.clock)
    missed = [r[0] for r in ROWS if r[3] is False]
    print(f"# targets missed: {missed if missed else 'none'}")


if __name__ == "__main__":
    main()
