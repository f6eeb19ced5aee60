"""Long-run benchmark of issue 8: one hour of 1 kHz data through ``update``, 10 min in batch.

Plant data. The Section IV reference q_d(t) = (1 + sin(π/3 t − π/6)) k_pos has period
P = 6 s, and the sinusoidal pulses (52) at 0.5 s and 4 s of every period make a disturbance
pattern with the same period (the second pulse ends at 6 s with value 0, so d_ext is
continuous at the seams). The closed loop (PD (51), K_P = 200, K_D = 36, slowest pole
0.14 s) is simulated for WARMUP_PERIODS periods from the paper's initial state; the last
period then starts on the periodic orbit, and is tiled: sample k of the stream is sample
k mod 6000 of that period. The seam mismatch (state at the end of the period against its
start) is printed; it is at round-off level, so the stream is periodic to within it.

Streaming: 3.6 million ``update`` calls on the paper arm (Table V gains, x̂(0) = 0). The
estimate of every sample goes into a one-period buffer, so the benchmark itself keeps no
per-step data; its RMS error is taken per period and pooled per minute. Peak RSS
(``resource.getrusage``) and current RSS (VmRSS) are sampled every minute.

Batch: ``estimate`` on a 10-minute log (600 000 samples), with tracemalloc measuring the
peak of what ``estimate`` allocates against the size of its input arrays q and τ, and the
number of allocated blocks still alive afterwards (per-step Python objects would make it
grow with N).

Targets (issue 8):
    * RMS error in the last minute = RMS error in the first minute after settling, ±5 %;
    * peak RSS flat after the first minute (growth ≤ 1 MiB, the allocator's noise);
    * steps per second (reported);
    * batch ``estimate`` memory ≤ 3× the input arrays, no per-step Python objects kept.

Usage:
    python tests/benchmarks/bench_longrun.py [--minutes 60] [--backend both|numba|numpy]
"""

from __future__ import annotations

import argparse
import gc
import platform
import resource
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

import ismo
from ismo.observers import step
from ismo.sim.scenarios import paper_scenario

DT = 1e-3
PERIOD = 6.0
STEPS_PER_PERIOD = int(round(PERIOD / DT))
PERIODS_PER_MINUTE = int(round(60.0 / PERIOD))
WARMUP_PERIODS = 3
#: Settling of the observer from x̂(0) = 0 takes < 0.1 s; the reference minute starts
#: after the first period.
REFERENCE_START_PERIOD = 1
RSS_TOLERANCE_MIB = 1.0
X0 = {"q0_hat": np.zeros(3), "v0_hat": np.zeros(3)}


def row(metric: str, value: str, target: str, ok: bool | None) -> None:
    """Print one table row; ``ok=None`` marks an information row."""
    met = "info" if ok is None else ("yes" if ok else "**NO**")
    print(f"| {metric} | {value} | {target} | {met} |", flush=True)


def vm_rss_mib() -> float:
    """Current resident set size [MiB] from /proc/self/status (0 if unavailable)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    return 0.0


def peak_rss_mib() -> float:
    """Peak resident set size of this process so far [MiB] (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def periodic_data() -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """One period of (q, τ, d_ext) on the periodic orbit, and the seam mismatch."""
    onsets = [p * PERIOD + t for p in range(WARMUP_PERIODS + 1) for t in (0.5, 4.0)]
    sc = paper_scenario("sin", dt=DT, duration=(WARMUP_PERIODS + 1) * PERIOD, onsets=onsets)
    run = sc.run(substeps=10)
    a = WARMUP_PERIODS * STEPS_PER_PERIOD
    b = a + STEPS_PER_PERIOD
    # Sample b is the first sample of the next period: it should equal sample a.
    seam = max(
        float(np.abs(run.q[b] - run.q[a]).max()),
        float(np.abs(run.velocity[b] - run.velocity[a]).max()),
        float(np.abs(run.tau[b] - run.tau[a]).max()),
    )
    return run.q[a:b].copy(), run.tau[a:b].copy(), run.tau_ext[a:b].copy(), seam


def stream(
    robot: ismo.Robot,
    q: np.ndarray,
    tau: np.ndarray,
    d: np.ndarray,
    minutes: int,
    backend: str,
) -> None:
    """Stream ``minutes`` of tiled data through ``update`` and print the figures."""
    obs = ismo.IntegralSlidingModeObserver(robot, ismo.ISMOGains.paper(), DT, backend=backend)
    buf = np.empty_like(d)
    # Warm the compiled kernel and the allocator outside the timing.
    obs.reset(q[0], **X0)
    for k in range(200):
        obs.update(q[k], tau[k])
    obs.reset(q[0], **X0)
    gc.collect()
    periods = minutes * PERIODS_PER_MINUTE
    sq_per_period = np.empty((periods, d.shape[1]))
    rss: list[float] = [vm_rss_mib()]
    peak: list[float] = [peak_rss_mib()]
    update = obs.update
    rows_q = list(q)  # row views, so the loop indexes a list instead of slicing
    rows_tau = list(tau)
    invalid = 0
    t_start = time.perf_counter()
    for p in range(periods):
        for k in range(STEPS_PER_PERIOD):
            step = update(rows_q[k], rows_tau[k])
            buf[k] = step.tau_ext
            invalid += not step.valid
        err = buf - d
        sq_per_period[p] = np.einsum("ij,ij->j", err, err)
        if (p + 1) % PERIODS_PER_MINUTE == 0:
            rss.append(vm_rss_mib())
            peak.append(peak_rss_mib())
    elapsed = time.perf_counter() - t_start
    steps = periods * STEPS_PER_PERIOD
    per_minute = sq_per_period.reshape(minutes, PERIODS_PER_MINUTE, -1).sum(axis=1)
    rms_minute = np.sqrt(per_minute / (PERIODS_PER_MINUTE * STEPS_PER_PERIOD))
    # The reference: the first minute after the settling period.
    ref = sq_per_period[REFERENCE_START_PERIOD : REFERENCE_START_PERIOD + PERIODS_PER_MINUTE]
    rms_ref = np.sqrt(ref.sum(axis=0) / (PERIODS_PER_MINUTE * STEPS_PER_PERIOD))
    rms_last = rms_minute[-1]
    ratio = rms_last / rms_ref
    peak_d = np.abs(d).max(axis=0)
    tag = f"backend {obs.backend}"
    print(
        f"\nstreaming, {tag}, extraction {getattr(obs, 'extraction_filter', 'first_order')}: "
        f"{minutes} min = {steps} update calls",
        flush=True,
    )
    row(
        f"RMS error first minute after settling (t∈[{REFERENCE_START_PERIOD * PERIOD:g}, "
        f"{REFERENCE_START_PERIOD * PERIOD + 60:g}) s) per joint, {tag}",
        ", ".join(
            f"{r:.5g} N m ({100 * r / pk:.3f}%)" for r, pk in zip(rms_ref, peak_d, strict=True)
        ),
        "—",
        None,
    )
    row(
        f"RMS error last minute per joint, {tag}",
        ", ".join(f"{r:.5g} N m" for r in rms_last),
        "—",
        None,
    )
    dev = float(np.abs(ratio - 1.0).max())
    row(
        f"last / first minute RMS error per joint, {tag}",
        ", ".join(f"{r:.6f}" for r in ratio) + f" (max |Δ| = {dev:.3g})",
        "1 ± 5%",
        dev <= 0.05,
    )
    spread = rms_minute[1:].max(axis=0) / rms_minute[1:].min(axis=0) - 1.0
    row(
        f"spread of the per-minute RMS error over minutes 2..{minutes}, {tag}",
        f"{100 * float(spread.max()):.2g}%",
        "—",
        None,
    )
    growth_peak = peak[-1] - peak[1] if len(peak) > 2 else 0.0
    growth_rss = max(rss[1:]) - rss[1] if len(rss) > 2 else 0.0
    row(
        f"peak RSS after minute 1 → after minute {minutes}, {tag}",
        f"{peak[1]:.2f} → {peak[-1]:.2f} MiB (+{growth_peak:.3f} MiB); VmRSS max growth "
        f"+{growth_rss:.3f} MiB",
        f"flat (≤ +{RSS_TOLERANCE_MIB:g} MiB)",
        growth_peak <= RSS_TOLERANCE_MIB and growth_rss <= RSS_TOLERANCE_MIB,
    )
    row(
        f"steps per second, {tag}",
        f"{steps / elapsed:,.0f} ({1e6 * elapsed / steps:.2f} µs per update, {elapsed:.1f} s)",
        "report",
        None,
    )
    row(
        f"steps flagged invalid (the data has no faults), {tag}",
        f"{invalid} of {steps}",
        "0",
        invalid == 0,
    )
    print("VmRSS per minute [MiB]: " + " ".join(f"{x:.1f}" for x in rss), flush=True)


def batch(robot: ismo.Robot, q: np.ndarray, tau: np.ndarray, d: np.ndarray, backend: str) -> None:
    """Run ``estimate`` on a 10-minute log and measure its memory."""
    reps = 10 * PERIODS_PER_MINUTE
    qq = np.tile(q, (reps, 1))
    tt = np.tile(tau, (reps, 1))
    n = qq.shape[0]
    input_bytes = qq.nbytes + tt.nbytes
    obs = ismo.IntegralSlidingModeObserver(robot, ismo.ISMOGains.paper(), DT, backend=backend)
    obs.estimate(q[:100], tau[:100], **X0)  # compile/warm outside the measurement
    gc.collect()
    tag = f"backend {obs.backend}"
    print(f"\nbatch, {tag}: estimate on {n} samples ({n * DT / 60:g} min)", flush=True)
    # RSS delta without tracemalloc (which slows allocation-heavy code down).
    rss0 = vm_rss_mib()
    t0 = time.perf_counter()
    res = obs.estimate(qq, tt, **X0)
    elapsed = time.perf_counter() - t0
    rss1 = vm_rss_mib()
    out_bytes = sum(
        a.nbytes
        for a in (res.velocity, res.tau_ext, res.sliding, res.valid, getattr(res, "faults", None))
        if a is not None
    )
    err = res.tau_ext[-STEPS_PER_PERIOD:] - d
    del res
    gc.collect()
    tracemalloc.start()
    base_current, _ = tracemalloc.get_traced_memory()
    base_blocks = sum(s.count for s in tracemalloc.take_snapshot().statistics("filename"))
    res = obs.estimate(qq, tt, **X0)
    current, tm_peak = tracemalloc.get_traced_memory()
    blocks = sum(s.count for s in tracemalloc.take_snapshot().statistics("filename"))
    tracemalloc.stop()
    peak_ratio = (tm_peak - base_current) / input_bytes
    row(
        f"estimate peak allocation / input arrays (q, τ: {input_bytes / 2**20:.1f} MiB), {tag}",
        f"{peak_ratio:.2f}× ({(tm_peak - base_current) / 2**20:.1f} MiB; the result itself is "
        f"{out_bytes / 2**20:.1f} MiB = {out_bytes / input_bytes:.2f}×)",
        "≤ 3×",
        peak_ratio <= 3.0,
    )
    row(
        f"estimate VmRSS after − before / input arrays (no tracemalloc), {tag}",
        f"{(rss1 - rss0) * 2**20 / input_bytes:.2f}× ({rss1 - rss0:.1f} MiB)",
        "≤ 3×",
        (rss1 - rss0) * 2**20 <= 3.0 * input_bytes,
    )
    row(
        f"allocated blocks alive after estimate (result held), {tag}",
        f"{blocks - base_blocks:+d} (N = {n})",
        "≪ N: no per-step objects",
        blocks - base_blocks < n // 100,
    )
    row(
        f"estimate speed, {tag}",
        f"{n / elapsed:,.0f} samples/s ({1e6 * elapsed / n:.2f} µs per sample)",
        "report",
        None,
    )
    rms = np.sqrt(np.mean(err**2, axis=0))
    row(
        f"batch RMS error in the last period per joint, {tag}",
        ", ".join(f"{r:.5g} N m" for r in rms),
        "—",
        None,
    )
    del res


def main() -> int:
    """Run the benchmark; see the module docstring."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--minutes", type=int, default=60, help="streamed duration [min]")
    ap.add_argument("--backend", choices=["both", "numba", "numpy"], default="both")
    ap.add_argument("--no-batch", action="store_true", help="skip the 10-minute batch run")
    args = ap.parse_args()
    if args.minutes < 2:
        ap.error("--minutes must be >= 2 (a reference minute and a last minute)")
    backends = ["numba", "numpy"] if args.backend == "both" else [args.backend]
    if not step.have_numba():
        backends = [b for b in backends if b != "numba"] or ["numpy"]
    print(
        f"machine: {platform.machine()}, {platform.python_implementation()} "
        f"{platform.python_version()}, numpy {np.__version__}, numba "
        f"{'yes' if step.have_numba() else 'no'}; 2 shared cores",
        flush=True,
    )
    t0 = time.perf_counter()
    q, tau, d, seam = periodic_data()
    print(
        f"one period simulated after {WARMUP_PERIODS} warm-up periods in "
        f"{time.perf_counter() - t0:.1f} s; seam mismatch max |x(P) − x(0)| = {seam:.3g}",
        flush=True,
    )
    robot = ismo.Robot.paper_arm()
    print("| metric | measured | target | met |\n|---|---|---|---|")
    for backend in backends:
        stream(robot, q, tau, d, args.minutes, backend)
    if not args.no_batch:
        for backend in backends:
            batch(robot, q, tau, d, backend)
    return 0


if __name__ == "__main__":
    sys.exit(main())
