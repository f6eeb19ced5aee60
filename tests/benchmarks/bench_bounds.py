"""Benchmark of ismo.compute_bounds and the design figures of issue 4.

Prints every measured figure beside its target:

* ``compute_bounds`` on the Panda (fingers locked) with 10,000 samples, on one core
  (BLAS threads pinned to 1 before NumPy loads): target ≤ 10 s. The time is also given as
  a ratio to the bare Pinocchio work of the same run (CRBA + gravity + nv Coriolis calls per
  sample), measured in the same process.
* accuracy on the paper arm: refined m_o, m_O against a dense (q2, q3) grid (≤ 0.5 %), the
  tight d_O of (52) (≈ 62, issue), box (≈ 415) and ball (≈ 460) values.

Usage:
    python tests/benchmarks/bench_bounds.py
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import math  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402

import ismo  # noqa: E402
from ismo.design.bounds import compute_bounds, sample_configurations  # noqa: E402
from ismo.design.rule import compute_disturbance_bound  # noqa: E402
from ismo.sim.scenarios import PAPER_K_DST  # noqa: E402


def row(metric: str, value: str, target: str, ok: bool | None) -> None:
    """Print one line of the table; ``ok=None`` marks an information row."""
    met = "info" if ok is None else ("yes" if ok else "NO")
    print(f"| {metric} | {value} | {target} | {met} |", flush=True)


def timing() -> None:
    """Panda, 10,000 samples, best of 3."""
    panda = ismo.Robot.from_example_robot_data(
        "panda", locked_joints=("panda_finger_joint1", "panda_finger_joint2")
    )
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        b = compute_bounds(panda, samples=10_000)
        times.append(time.perf_counter() - t0)
    t_best = min(times)
    # Bare pinocchio work of the sampling pass, same process.
    model, data = panda.model, panda.model.createData()
    qs = sample_configurations(panda, 10_000)
    basis = np.eye(panda.nv)
    t0 = time.perf_counter()
    for q in qs:
        pin.crba(model, data, q)
        pin.computeGeneralizedGravity(model, data, q)
        for e in basis:
            pin.computeCoriolisMatrix(model, data, q, e)
    t_pin = time.perf_counter() - t0
    t0 = time.perf_counter()
    compute_bounds(panda, samples=10_000, refine=False)
    t_sampled = time.perf_counter() - t0
    row(
        "Panda compute_bounds, 10k samples, 1 core (best of 3)",
        f"{t_best:.2f} s (runs {', '.join(f'{t:.2f}' for t in times)})",
        "≤ 10 s",
        t_best <= 10,
    )
    row("  of which sampling only (refine=False)", f"{t_sampled:.2f} s", "—", None)
    row(
        "  ratio to bare pinocchio calls of the sampling pass",
        f"{t_best / t_pin:.2f}× ({t_pin:.2f} s)",
        "—",
        None,
    )
    row(
        "Panda m_o (refined / sampled)",
        f"{b.m_min:.5f} / {b.m_min_sampled:.5f}",
        "≈ 0.004 (issue)",
        0.003 < b.m_min < 0.005,
    )
    row(
        "Panda c_O guaranteed / sampled unit v",
        f"{b.c_max:.4f} / {b.c_max_unit_v:.4f}",
        "sampled ≤ guaranteed",
        b.c_max_unit_v <= b.c_max,
    )
    row("Panda naive d_O of a 30 N m ball = 30/m_o", f"{30 / b.m_min:.0f}", "≈ 7000 (issue)", None)
    row(
        "Panda Γ2 per rad/s: (47) c_rel_max vs (35) c_O/m_o",
        f"{b.c_rel_max:.3f} vs {b.c_max / b.m_min:.1f}",
        "c_rel ≤ c_O/m_o",
        b.c_rel_max <= b.c_max / b.m_min,
    )


def accuracy() -> None:
    """Paper arm: refined bounds vs a dense grid, and d_O of (52)."""
    arm = ismo.Robot.paper_arm()
    grid = np.linspace(-math.pi, math.pi, 721)
    lo, hi = math.inf, -math.inf
    for a in grid:
        for c in grid:
            w = np.linalg.eigvalsh(arm.mass_matrix([0.0, a, c]))
            lo, hi = min(lo, w[0]), max(hi, w[-1])
    for refine in (True, False):
        b = compute_bounds(arm, samples=4096, refine=refine)
        tag = "refined" if refine else "sampled only"
        e_lo = abs(b.m_min - lo) / lo
        e_hi = abs(b.m_max - hi) / hi
        row(
            f"paper arm m_o, {tag} vs 721² grid",
            f"{b.m_min:.6f} vs {lo:.6f} ({e_lo:.3%})",
            "≤ 0.5 %" if refine else "info",
            (e_lo <= 0.005) if refine else None,
        )
        row(
            f"paper arm m_O, {tag} vs 721² grid",
            f"{b.m_max:.6f} vs {hi:.6f} ({e_hi:.3%})",
            "≤ 0.5 %" if refine else "info",
            (e_hi <= 0.005) if refine else None,
        )
    poly = np.vstack([PAPER_K_DST, -PAPER_K_DST])
    d_poly = compute_disturbance_bound(arm, disturbance_bound=poly).d_max
    d_box = compute_disturbance_bound(arm, disturbance_bound=PAPER_K_DST).d_max
    d_ball = compute_disturbance_bound(
        arm, disturbance_bound=float(np.linalg.norm(PAPER_K_DST))
    ).d_max
    row(
        "paper arm tight d_O of (52), polytope ±k_dst",
        f"{d_poly:.2f}",
        "≈ 62, < ε_s = 190",
        abs(d_poly - 62) < 2 and d_poly < 190,
    )
    row("paper arm d_O, box abs(d_i) ≤ k_dst,i", f"{d_box:.1f}", "≈ 415", abs(d_box - 415) < 10)
    row("paper arm d_O, ball ‖d‖ ≤ ‖k_dst‖", f"{d_ball:.1f}", "≈ 460", abs(d_ball - 460) < 10)


if __name__ == "__main__":
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores (shared), "
        f"Python {platform.python_version()}, pinocchio {pin.__version__}"
    )
    print("| metric | measured | target | met |\n|---|---|---|---|")
    timing()
    accuracy()
