"""Benchmark of the ISMO against the targets of issue 3 (Section IV, 1 kHz, Table V).

Prints every measured figure beside its target. Timings are ratios measured in the same
process: one `update` of the ISMO on the Panda (7 DOF, fingers locked) against one
`pinocchio.aba` plus one `pinocchio.rnea` call on the same model.

Usage:
    python tests/benchmarks/bench_observer.py
"""

from __future__ import annotations

import platform
import time

import numpy as np
import pinocchio as pin

import ismo
from ismo.metrics import recovery_times, rms_error, settling_time
from ismo.sim.scenarios import paper_scenario

X0 = {"q0_hat": np.zeros(3), "v0_hat": np.zeros(3)}
ROWS: list[tuple[str, str, str, bool | None]] = []


def row(metric: str, value: str, target: str, ok: bool | None) -> None:
    """Record and print one line of the table; ``ok=None`` marks an information row."""
    ROWS.append((metric, value, target, ok))
    met = "info" if ok is None else ("yes" if ok else "NO")
    print(f"| {metric} | {value} | {target} | {met} |", flush=True)


def accuracy() -> None:
    """The Section IV rows of the target table, both discretisations."""
    robot = ismo.Robot.paper_arm()
    run = paper_scenario("sin", dt=1e-3).run(substeps=10)
    for disc in ("implicit", "euler"):
        # "euler" is the paper's scheme: explicit Euler and its first-order filter (25).
        paper = {"extraction_filter": "first_order", "filter_time_constant": 2e-3}
        obs = ismo.IntegralSlidingModeObserver(
            robot,
            ismo.ISMOGains.paper(),
            1e-3,
            discretization=disc,
            **(paper if disc == "euler" else {}),
        )
        res = obs.estimate(run.q, run.tau, **X0)
        ts = settling_time(res.t, res.tau_ext, run.tau_ext)
        rms = rms_error(res.t, res.tau_ext, run.tau_ext, start=0.1)
        smax = float(np.linalg.norm(res.sliding[res.t >= 0.1], axis=1).max())
        # The targets are for the default scheme; the paper's explicit one is reported.
        info = disc != "implicit"
        tag = f"{disc} (the paper's scheme)" if info else disc
        row(f"settling time, {tag}", f"{ts:.4f} s", "≤ 0.0625 s", None if info else ts <= 0.0625)
        row(
            f"RMS error t∈[0.1,6] per joint, {tag}",
            ", ".join(f"{100 * r:.3f}%" for r in rms),
            "≤ 0.5%",
            None if info else bool(np.all(rms <= 0.005)),
        )
        row(
            f"max ‖s‖ t ≥ 0.1 s, {tag}",
            f"{smax:.3g}",
            "≤ 4e-4",
            None if info else smax <= 4e-4,
        )
    # The paper's scheme (23): u2 alone, without disturbance feedback (with it, u2 alone is
    # unbiased too); docs/theory.md, "Extraction".
    u2 = ismo.IntegralSlidingModeObserver(
        robot, ismo.ISMOGains.paper(), 1e-3, extraction="u2", disturbance_feedback=False
    )
    res = u2.estimate(run.q, run.tau, **X0)
    on = (res.t > 0.5) & (res.t <= 2.5) | (res.t > 4.0)
    d = run.tau_ext[on]
    gain = float(np.sum(res.tau_ext[on] * d) / np.sum(d * d))
    row("u2-only extraction, fitted gain d̂/d (info)", f"{gain:.3f}", "1 = unbiased", None)

    run5 = paper_scenario("sin", dt=2e-3).run(substeps=20)
    obs = ismo.IntegralSlidingModeObserver(robot, ismo.ISMOGains.paper(), 2e-3)
    res = obs.estimate(run5.q, run5.tau, **X0)
    rms = rms_error(res.t, res.tau_ext, run5.tau_ext, start=0.2)
    row(
        f"500 Hz RMS t∈[0.2,6] per joint (substeps={obs.substeps})",
        ", ".join(f"{100 * r:.3f}%" for r in rms),
        "≤ 2%",
        bool(np.all(rms <= 0.02)),
    )
    runsq = paper_scenario("square", dt=1e-3).run(substeps=10)
    obs = ismo.IntegralSlidingModeObserver(robot, ismo.ISMOGains.paper(), 1e-3)
    res = obs.estimate(runsq.q, runsq.tau, **X0)
    rec = recovery_times(res.t, res.tau_ext, runsq.tau_ext, [0.5, 2.5, 4.0])
    row(
        "square (55): back within 5% after jumps at 0.5, 2.5, 4 s",
        ", ".join(f"{r * 1e3:.0f} ms" for r in rec),
        "≤ 30 ms",
        bool(np.all(rec <= 0.03)),
    )


def cost(n: int = 20000, repeats: int = 5) -> None:
    """Cost of one `update` on the Panda against aba + rnea in the same process."""
    robot = ismo.Robot.from_example_robot_data(
        "panda", locked_joints=("panda_finger_joint1", "panda_finger_joint2")
    )
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(0)
    q0 = pin.neutral(model)
    qs = q0 + 1e-3 * np.cumsum(rng.normal(size=(n, 7)), axis=0) * 0.01
    tau = robot.gravity(q0)
    v = rng.normal(size=7) * 0.1
    backends = ["numpy"] + (["numba"] if ismo.observers.step.have_numba() else [])
    observers = {
        b: ismo.IntegralSlidingModeObserver(robot, ismo.ISMOGains.paper(), 1e-3, backend=b)
        for b in backends
    }

    def bare() -> float:
        t0 = time.perf_counter()
        for k in range(n):
            pin.aba(model, data, qs[k], v, tau)
            pin.rnea(model, data, qs[k], v, v)
        return (time.perf_counter() - t0) / n

    def update(obs: ismo.IntegralSlidingModeObserver) -> float:
        obs.reset(qs[0])
        t0 = time.perf_counter()
        for k in range(n):
            obs.update(qs[k], tau)
        return (time.perf_counter() - t0) / n

    def batch(obs: ismo.IntegralSlidingModeObserver) -> float:
        t0 = time.perf_counter()
        obs.estimate(qs, np.tile(tau, (n, 1)))
        return (time.perf_counter() - t0) / n

    # Interleave and keep the best of each: the machine is shared and noisy.
    tb: list[float] = []
    tu: dict[str, list[float]] = {b: [] for b in backends}
    te: dict[str, list[float]] = {b: [] for b in backends}
    for _ in range(repeats):
        tb.append(bare())
        for b, obs in observers.items():
            tu[b].append(update(obs))
            te[b].append(batch(obs))
    base = min(tb)
    print(f"# Panda: aba+rnea {base * 1e6:.2f} us per sample")
    for b in backends:
        u, e = min(tu[b]), min(te[b])
        print(f"# backend {b}: update {u * 1e6:.2f} us, estimate per sample {e * 1e6:.2f} us")
        default = b == observers[backends[-1]].backend
        row(
            f"Panda `update` cost / (aba + rnea), backend {b}",
            f"{u / base:.2f}×",
            "≤ 3×",
            (u / base <= 3.0) if default else None,
        )
        row(
            f"Panda `estimate` cost per sample / (aba + rnea), backend {b}",
            f"{e / base:.2f}×",
            "—",
            None,
        )


def main() -> None:
    """Run the benchmark and print the table."""
    print(
        f"# machine: {platform.machine()}, {platform.python_implementation()} "
        f"{platform.python_version()}, pinocchio {pin.__version__}"
    )
    print("| metric | measured | target | met |")
    print("|---|---|---|---|")
    accuracy()
    cost()
    missed = [r[0] for r in ROWS if r[3] is False]
    print(f"# targets missed: {missed if missed else 'none'}")


if __name__ == "__main__":
    main()
