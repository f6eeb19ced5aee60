"""Every observer at equal delay: noise, smooth-pulse RMS and the square pulse's lag floor.

Issue 15 (settling issue 5): each observer is built with ``delay=D``, the time its d̂_ext
needs to reach ½ of a step (``ismo.observers.bandwidth``), for D from 3 to 15 ms, on the
paper arm (Section IV trajectory, 1 kHz, one pulse at 0.5 s, RK4 plant at 4 kHz), with two
encoders: the paper's (2000×4 counts per motor revolution through 1:100, Δ = 7.85 µrad)
and a 17-bit encoder on the joint (Δ = 2π/2¹⁷ = 47.9 µrad). Every observer sees the same
measured q and commanded τ.

Per delay and encoder it reports:

* the noise of d̂_ext [N m] (RMS, mean removed, in the disturbance-free windows of the
  square-pulse run) of the ISMO, the momentum observer with its best differentiator
  constant τ_v (the lowest noise over τ_v ∈ {0, 0.5, 1, 2, 5} ms), the Kalman observer
  (position noise Δ/√12 of that encoder), the SMO and the super-twisting observer; the
  ratios ISMO/momentum (target ≤ 0.8) and ISMO/Kalman (target ≤ 1.25);
* the RMS error [N m] on the smooth pulses (54) and (56), the momentum observer again with
  its best τ_v for that figure;
* the RMS error on the square pulse (55) beside the lag floor: the true d_ext through a
  low-pass with the same half-step delay, no observer and no noise. On a square pulse the
  RMS at equal delay is that floor for every observer (docs/comparison.md).

Writes ``tests/benchmarks/results/compare.md`` and ``results/tradeoff.png`` (noise against
delay, one curve per observer and encoder).

Usage:
    python tests/benchmarks/compare.py [--quick]
"""

from __future__ import annotations

import argparse
import math
import platform
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ismo import ObserverDivergedError, Robot
from ismo.errors import InvalidParameterError
from ismo.metrics import noise_rms, rms_error
from ismo.observers.differentiation import DifferentiatorSettings
from ismo.observers.filters import SecondOrderLowPass, filter_samples
from ismo.observers.kalman import KalmanSettings
from ismo.observers.registry import make_observer
from ismo.sim.scenarios import paper_scenario
from ismo.sim.sensors import EncoderQuantization, measure
from ismo.sim.simulation import SimulationResult

RESULTS = Path(__file__).resolve().parent / "results"
#: Delays of the comparison [s].
DELAYS = (3e-3, 4e-3, 5e-3, 7.5e-3, 10e-3, 15e-3)
#: Differentiator constants τ_v of the momentum observer [s]; the best is taken.
MOMENTUM_TV = (0.0, 5e-4, 1e-3, 2e-3, 5e-3)
OTHERS = ("smo", "super_twisting")
ENCODERS = {
    "paper encoder (7.85 µrad)": EncoderQuantization.paper(),
    "17-bit encoder (47.9 µrad)": EncoderQuantization(
        counts_per_revolution=2.0**17, gear_ratio=1.0
    ),
}
PULSES = ("square", "sin", "triangle")
ONSET = 0.5
#: Targets of issue 15.
NOISE_VS_MOMENTUM = 0.8
NOISE_VS_KALMAN = 1.25
#: Offset of x̂1(0) for the reaching-phase run [rad]; x̂2(0) = 0 there.
Q0_OFFSET = 0.05


@dataclass
class Case:
    """One pulse, measured by one encoder, as every observer sees it."""

    pulse: str
    truth: SimulationResult
    q_meas: np.ndarray
    resolution: float
    quiet: tuple[tuple[float, float], ...]
    window: tuple[float, float]


def simulate_pulses(duration: float) -> dict[str, SimulationResult]:
    """The paper arm's run with one pulse of each waveform at ``ONSET`` (RK4, 4 substeps)."""
    return {
        p: paper_scenario(p, duration=duration, onsets=(ONSET,)).run(substeps=4) for p in PULSES
    }


def make_case(pulse: str, truth: SimulationResult, enc: EncoderQuantization | None) -> Case:
    """Measure one run with one encoder (``None``: exact positions)."""
    t_end = float(truth.t[-1])
    quiet = ((0.2, ONSET),) + (((ONSET + 2.2, t_end),) if t_end > ONSET + 2.3 else ())
    return Case(
        pulse=pulse,
        truth=truth,
        q_meas=truth.q.copy() if enc is None else measure(truth.q, enc),
        resolution=0.0 if enc is None else enc.resolution,
        quiet=quiet,
        window=(ONSET - 0.1, min(ONSET + 2.3, t_end)),
    )


def options(name: str, case: Case, delay: float, tv: float | None = None) -> dict[str, Any]:
    """Constructor options of ``name`` at ``delay`` [s] for the case's encoder."""
    opts: dict[str, Any] = {"delay": delay}
    if name == "momentum":
        opts["differentiator"] = DifferentiatorSettings(tv if tv is not None else 2e-3)
    if name == "kalman" and case.resolution > 0.0:
        opts["settings"] = KalmanSettings(position_noise=case.resolution / math.sqrt(12.0))
    return opts


def run(case: Case, name: str, opts: dict[str, Any]) -> Any:
    """Run one observer on a case from x̂2(0) = q̇(0); ``None`` if it cannot be built/run."""
    try:
        obs = make_observer(name, Robot.paper_arm(), dt=case.truth.dt, **opts)
        return obs.estimate(case.q_meas, case.truth.tau, v0_hat=case.truth.velocity[0])
    except (InvalidParameterError, ObserverDivergedError):
        return None


def figures(case: Case, tau_ext: np.ndarray) -> dict[str, float]:
    """Noise [N m] in the quiet windows and RMS error [N m] in the pulse window, pooled."""
    t, d = case.truth.t, case.truth.tau_ext
    a, b = case.window
    rms = rms_error(t, tau_ext, d, start=a, stop=b, relative=False)
    return {
        "noise": float(np.sqrt(np.mean(noise_rms(t, tau_ext, case.quiet) ** 2))),
        "rms": float(np.sqrt(np.mean(rms**2))),
    }


def lag_floor(case: Case, delay: float) -> float:
    """RMS [N m] of the true d_ext through a Butterworth low-pass of half-step delay ``delay``."""
    dt = case.truth.dt

    def half(tc: float) -> float:
        y = filter_samples(
            SecondOrderLowPass(1.0 / tc, dt, 1, damping_ratio=math.sqrt(0.5)), np.ones((400, 1))
        )[:, 0]
        k = int(np.flatnonzero(y >= 0.5)[0])
        prev = y[k - 1] if k > 0 else 0.0
        return dt * (k + (0.5 - prev) / (y[k] - prev))

    lo, hi = 1e-5, 0.1
    for _ in range(60):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if half(mid) < delay else (lo, mid)
    f = SecondOrderLowPass(1.0 / lo, dt, case.truth.tau_ext.shape[1], damping_ratio=math.sqrt(0.5))
    return figures(case, filter_samples(f, case.truth.tau_ext))["rms"]


def at_delay(cases: dict[str, Case], delay: float) -> dict[str, dict[str, float]]:
    """Every observer at one delay on the square, sine and triangle cases of one encoder."""
    out: dict[str, dict[str, float]] = {}
    for name in ("ismo", "kalman", *OTHERS):
        row: dict[str, float] = {}
        for pulse, case in cases.items():
            res = run(case, name, options(name, case, delay))
            if res is None:
                continue
            f = figures(case, res.tau_ext)
            row[f"rms_{pulse}"] = f["rms"]
            if pulse == "square":
                row["noise"] = f["noise"]
        out[name] = row
    best: dict[str, float] = {}
    for tv in MOMENTUM_TV:
        for pulse, case in cases.items():
            res = run(case, "momentum", options("momentum", case, delay, tv))
            if res is None:
                continue
            f = figures(case, res.tau_ext)
            key = f"rms_{pulse}"
            if f["rms"] < best.get(key, math.inf):
                best[key] = f["rms"]
            if pulse == "square" and f["noise"] < best.get("noise", math.inf):
                best["noise"] = f["noise"]
                best["tv"] = tv
    out["momentum"] = best
    out["floor"] = {"rms_square": lag_floor(cases["square"], delay)}
    return out


def reaching(case: Case, name: str) -> float:
    """Largest d̂_ext error [N m] before the pulse from x̂1(0) = q0 + offset, x̂2(0) = 0."""
    obs = make_observer(name, Robot.paper_arm(), dt=case.truth.dt)
    res = obs.estimate(case.q_meas, case.truth.tau, q0_hat=case.q_meas[0] + Q0_OFFSET)
    m = case.truth.t < ONSET
    return float(np.abs(res.tau_ext[m] - case.truth.tau_ext[m]).max())


def ratio(a: float | None, b: float | None) -> float:
    """a/b, NaN when either is missing."""
    if a is None or b is None or not b > 0:
        return math.nan
    return a / b


def tables(results: dict[str, dict[float, dict[str, dict[str, float]]]]) -> list[str]:
    """Markdown: per encoder, noise and RMS at every delay, with the targets."""
    lines: list[str] = []
    for enc, by_delay in results.items():
        lines += [
            "",
            f"### {enc}: noise of d̂_ext at equal delay [N m] (quiet windows, square run)",
            "",
            "| delay [ms] | ISMO | momentum (best τ_v) | ISMO/momentum (≤ 0.8) | Kalman "
            "| ISMO/Kalman (≤ 1.25) | SMO | super-twisting |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for dly, r in by_delay.items():
            ni, nm, nk = (r[k].get("noise") for k in ("ismo", "momentum", "kalman"))
            rm, rk = ratio(ni, nm), ratio(ni, nk)
            mark_m = "" if math.isnan(rm) else (" ✓" if rm <= NOISE_VS_MOMENTUM else " **✗**")
            mark_k = "" if math.isnan(rk) else (" ✓" if rk <= NOISE_VS_KALMAN else " **✗**")
            tv = r["momentum"].get("tv")
            tv_s = "" if tv is None else f" (τ_v {1e3 * tv:g} ms)"
            lines.append(
                f"| {1e3 * dly:g} | {_f(ni)} | {_f(nm)}{tv_s} | {rm:.2f}{mark_m} | {_f(nk)} "
                f"| {rk:.2f}{mark_k} | {_f(r['smo'].get('noise'))} "
                f"| {_f(r['super_twisting'].get('noise'))} |"
            )
        lines += [
            "",
            f"### {enc}: RMS error of d̂_ext at equal delay [N m]",
            "",
            "Smooth pulses (54), (56): the momentum observer with its best τ_v for each. "
            "Square pulse (55): beside the lag floor, the true d_ext through a Butterworth "
            "low-pass of the same half-step delay (no observer, no noise).",
            "",
            "| delay [ms] | sine: ISMO | momentum | ratio | Kalman | triangle: ISMO | momentum "
            "| ratio | Kalman | square: ISMO | momentum | Kalman | lag floor |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for dly, r in by_delay.items():
            cells = []
            for pulse in ("sin", "triangle"):
                key = f"rms_{pulse}"
                a, b = r["ismo"].get(key), r["momentum"].get(key)
                cells += [_f(a), _f(b), f"{ratio(a, b):.2f}", _f(r["kalman"].get(key))]
            key = "rms_square"
            cells += [
                _f(r["ismo"].get(key)),
                _f(r["momentum"].get(key)),
                _f(r["kalman"].get(key)),
                _f(r["floor"].get(key)),
            ]
            lines.append(f"| {1e3 * dly:g} | " + " | ".join(cells) + " |")
    return lines


def _f(x: float | None) -> str:
    return "—" if x is None else f"{x:.3f}"


def plot(results: dict[str, dict[float, dict[str, dict[str, float]]]], out: Path) -> Path:
    """Noise against delay, one curve per observer and encoder (log scales)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(results), figsize=(11, 4.2), sharey=False)
    for ax, (enc, by_delay) in zip(np.atleast_1d(axes), results.items(), strict=True):
        x = np.array(list(by_delay)) * 1e3
        for name in ("ismo", "momentum", "kalman", *OTHERS):
            y = [by_delay[d][name].get("noise", np.nan) for d in by_delay]
            ax.plot(x, y, "o-", label=name if name != "momentum" else "momentum (best τ_v)")
        ax.set(xlabel="delay to ½ of a step [ms]", ylabel="noise of d̂_ext [N m]")
        ax.set(xscale="log", yscale="log", title=enc)
        ax.grid(True, which="both", alpha=0.3)
    np.atleast_1d(axes)[0].legend(fontsize=7)
    fig.suptitle("Paper arm, 1 kHz: noise at equal delay (every observer built with delay=D)")
    fig.tight_layout()
    path = out / "tradeoff.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def compare(
    delays: Sequence[float], duration: float, encoders: dict[str, EncoderQuantization]
) -> dict[str, dict[float, dict[str, dict[str, float]]]]:
    """All figures: encoder → delay → observer → figure."""
    truths = simulate_pulses(duration)
    results: dict[str, dict[float, dict[str, dict[str, float]]]] = {}
    for enc_name, enc in encoders.items():
        cases = {p: make_case(p, truths[p], enc) for p in PULSES}
        results[enc_name] = {}
        for dly in delays:
            results[enc_name][dly] = at_delay(cases, dly)
            print(f"done: {enc_name}, {1e3 * dly:g} ms", flush=True)
    return results


def main(argv: Sequence[str] | None = None) -> int:
    """Run the comparison, print the figures beside the targets, write table and plot."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="two delays, paper encoder only")
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    delays = (4e-3, 10e-3) if args.quick else DELAYS
    encoders = dict(list(ENCODERS.items())[:1]) if args.quick else ENCODERS
    results = compare(delays, 1.5 if args.quick else 3.0, encoders)
    case = make_case("square", simulate_pulses(1.0)["square"], EncoderQuantization.paper())
    tr_ismo, tr_smo = reaching(case, "ismo"), reaching(case, "smo")
    worst_m = max(
        ratio(r["ismo"].get("noise"), r["momentum"].get("noise"))
        for by in results.values()
        for r in by.values()
    )
    worst_k = max(
        ratio(r["ismo"].get("noise"), r["kalman"].get("noise"))
        for by in results.values()
        for r in by.values()
    )
    lo, hi = 1e3 * min(delays), 1e3 * max(delays)
    lines = [
        f"# Observers at equal delay (issue 15) — {platform.machine()}, "
        f"Python {platform.python_version()}",
        "",
        "Every observer is built with `delay=D` (time to ½ of a step of d_ext) and runs on "
        "the same measured q and τ; x̂2(0) = q̇(0). Noise: RMS (mean removed) of d̂_ext in "
        "the disturbance-free windows of the square-pulse run, joints pooled. RMS: error of "
        "d̂_ext from 0.1 s before the pulse to 0.3 s after it, joints pooled.",
        "",
        "## Targets",
        "",
        "| target | measured | met |",
        "|---|---|---|",
        f"| noise ISMO / momentum (best τ_v) ≤ {NOISE_VS_MOMENTUM} at every delay "
        f"{lo:g}–{hi:g} ms, both encoders | worst {worst_m:.2f} "
        f"| {'yes' if worst_m <= NOISE_VS_MOMENTUM else 'NO'} |",
        f"| noise ISMO / Kalman ≤ {NOISE_VS_KALMAN}, same delays | worst {worst_k:.2f} "
        f"| {'yes' if worst_k <= NOISE_VS_KALMAN else 'NO'} |",
        f"| ISMO reaching transient ≤ SMO's (x̂1(0) off by {Q0_OFFSET} rad), default "
        f"settings | {tr_ismo:.1f} N m vs {tr_smo:.1f} N m "
        f"| {'yes' if tr_ismo <= tr_smo else 'NO'} |",
        *tables(results),
    ]
    path = plot(results, args.out)
    lines += ["", f"Plot: {path.name}", "", f"Run time: {time.perf_counter() - t_start:.0f} s"]
    text = "\n".join(lines) + "\n"
    (args.out / "compare.md").write_text(text, encoding="utf-8")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
