"""Run every observer on the same simulated runs and compare them (issue 5).

For each scenario the plant is simulated once; every observer sees the same measured
positions and commanded torques. Per observer and scenario it reports the RMS and peak
error of d̂_ext (and of the velocity), the settling time from a wrong initial state, the
delay (best cross-correlation lag), the noise RMS in disturbance-free windows and the
cost per step. On the target scenario (paper arm, 1 kHz, 2000×4 counts per motor
revolution through 1:100) it sweeps each observer's bandwidth parameter, plots delay
against noise (one curve per observer) and compares RMS errors at equal delay.

Writes ``tests/benchmarks/results/compare.md`` and PNG plots next to it. Timings are
wall-clock per step within this one run (2 shared cores: compare them as ratios).

Usage:
    python tests/benchmarks/compare.py [--quick]
"""

from __future__ import annotations

import argparse
import platform
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ismo import ObserverDivergedError, Robot
from ismo.differentiation import DifferentiatorSettings
from ismo.metrics import delay, noise_rms, peak_error, rms_error, settling_time
from ismo.observers.registry import make_observer
from ismo.scenarios import Scenario, panda_scenario, paper_scenario, scaled_inertia
from ismo.sensors import EncoderQuantization, GaussianNoise, SampleDelay, SensorModel, measure
from ismo.simulation import SimulationResult

RESULTS = Path(__file__).resolve().parent / "results"
OBSERVERS = ("ismo", "momentum", "smo", "super_twisting")
#: Bandwidth sweeps: (option name, values). Momentum sweeps K_O for several τ_v.
ISMO_TF = (5e-4, 1e-3, 2e-3, 3e-3, 5e-3, 1e-2, 2e-2)
ISMO_FILTERS = ("first_order", "butterworth")
MOMENTUM_K = (25.0, 50.0, 100.0, 200.0, 400.0, 800.0)
MOMENTUM_TV = (0.0, 5e-4, 1e-3, 2e-3, 5e-3)
#: Offset of x̂1(0) for the reaching-phase run [rad]; x̂2(0) = 0 there.
Q0_OFFSET = 0.05


@dataclass
class Case:
    """One scenario as every observer sees it."""

    name: str
    truth: SimulationResult
    q_meas: np.ndarray
    model: Robot
    disturbance_windows: tuple[tuple[float, float], ...]
    quiet_windows: tuple[tuple[float, float], ...]
    notes: str = ""
    runs: dict[str, dict[str, float]] = field(default_factory=dict)


def build_case(
    name: str,
    scenario: Scenario,
    sensors: Sequence[SensorModel],
    *,
    model: Robot | None = None,
    substeps: int = 4,
    notes: str = "",
    cache: dict[int, SimulationResult] | None = None,
) -> Case:
    """Simulate ``scenario`` (or reuse a cached run of the same object) and measure it."""
    key = id(scenario)
    if cache is not None and key in cache:
        truth = cache[key]
    else:
        truth = scenario.run(substeps=substeps)
        if cache is not None:
            cache[key] = truth
    wins = scenario.disturbance_windows
    t_end = float(truth.t[-1])
    # Quiet windows: after the initial transient and 0.2 s after each pulse, before the next.
    edges = [0.2] + [b + 0.2 for _, b in wins]
    ends = [a for a, _ in wins] + [t_end]
    quiet = tuple((a, b) for a, b in zip(edges, ends, strict=True) if b - a > 0.05)
    return Case(
        name=name,
        truth=truth,
        q_meas=measure(truth.q, *sensors),
        model=model if model is not None else scenario.plant,
        disturbance_windows=wins,
        quiet_windows=quiet,
        notes=notes,
    )


def default_options(name: str) -> dict[str, Any]:
    """The observers' default settings (the lead's defaults, not tuned per scenario)."""
    return {}


def run_observer(
    case: Case, name: str, options: dict[str, Any], *, initial: dict[str, Any] | None = None
) -> tuple[Any, float]:
    """Run one observer on a case; return (result, seconds per step)."""
    obs = make_observer(name, case.model, dt=case.truth.dt, **options)
    init = dict(initial or {})
    t0 = time.perf_counter()
    res = obs.estimate(case.q_meas, case.truth.tau, **init)
    return res, (time.perf_counter() - t0) / len(case.truth.t)


def figures(case: Case, res: Any) -> dict[str, float]:
    """Accuracy figures of one result on a case (absolute, pooled over joints)."""
    t, d, v = case.truth.t, case.truth.tau_ext, case.truth.v
    a, b = case.disturbance_windows[0]
    a0 = max(a - 0.1, 0.2)
    b0 = min(b + 0.3, float(t[-1]))
    e_rms = float(
        np.sqrt(np.mean(rms_error(t, res.tau_ext, d, start=a0, stop=b0, relative=False) ** 2))
    )
    e_pk = float(peak_error(t, res.tau_ext, d, start=a0, stop=b0).max())
    v_rms = float(np.sqrt(np.mean(rms_error(t, res.velocity, v, start=0.2, relative=False) ** 2)))
    v_pk = float(peak_error(t, res.velocity, v, start=0.2).max())
    lag = delay(t, res.tau_ext, d, start=a0, stop=b0, max_lag=0.08)
    noise = float(np.sqrt(np.mean(noise_rms(t, res.tau_ext, case.quiet_windows) ** 2)))
    return {
        "rms": e_rms,
        "peak": e_pk,
        "v_rms": v_rms,
        "v_peak": v_pk,
        "delay": lag,
        "noise": noise,
    }


def reaching(case: Case, name: str, options: dict[str, Any]) -> dict[str, float]:
    """Transient from a wrong initial state: x̂1(0) = q0 + offset (if used), x̂2(0) = 0."""
    t, d = case.truth.t, case.truth.tau_ext
    init: dict[str, Any] = {}
    if name != "momentum":
        init["q0_hat"] = case.q_meas[0] + Q0_OFFSET
    res, _ = run_observer(case, name, options, initial=init)
    onset = case.disturbance_windows[0][0]
    m = t < onset
    band = 0.05 * float(np.abs(d).max())
    err = np.abs(res.tau_ext[m] - d[m]).max(axis=1)
    bad = np.flatnonzero(err > band)
    settle = 0.0 if bad.size == 0 else (float(t[bad[-1] + 1]) if bad[-1] + 1 < m.sum() else np.inf)
    _ = settling_time  # the same rule as ismo.metrics.settling_time, on the pre-onset part
    return {"settle": settle, "transient": float(err.max())}


def sweep(case: Case, name: str) -> list[dict[str, float]]:
    """Sweep the bandwidth parameter of one observer; one row per setting."""
    rows = []
    if name == "momentum":
        grid: list[dict[str, Any]] = [
            {"gain": k, "differentiator": DifferentiatorSettings(tv)}
            for tv in MOMENTUM_TV
            for k in MOMENTUM_K
        ]
    elif name == "ismo":
        # The ISMO's filter family, like the momentum observer's τ_v family: each extraction
        # filter is one curve, and the envelope takes the best at each delay.
        grid = [
            {"filter_time_constant": tf, "extraction_filter": kind}
            for kind in ISMO_FILTERS
            for tf in ISMO_TF
        ]
    else:
        grid = [{"filter_time_constant": tf} for tf in ISMO_TF]
    for opts in grid:
        try:
            res, _ = run_observer(case, name, opts, initial={"v0_hat": case.truth.v[0]})
        except ObserverDivergedError:
            continue
        f = figures(case, res)
        f["param"] = float(opts.get("gain", opts.get("filter_time_constant", np.nan)))
        if "differentiator" in opts:
            f["tv"] = opts["differentiator"].time_constant
            f["curve"] = f"τ_v = {1e3 * f['tv']:g} ms"
        if "extraction_filter" in opts:
            f["curve"] = opts["extraction_filter"]
        rows.append(f)
    return rows


def lower_envelope(rows: list[dict[str, float]], key: str) -> Callable[[float], float]:
    """Best ``key`` reachable at a given delay: interpolate each curve, take the minimum.

    Rows with a ``tv`` entry form one curve per τ_v (the momentum observer's 2-D sweep);
    outside a curve's delay range it does not count.
    """
    curves: dict[Any, list[dict[str, Any]]] = {}
    for r in rows:
        curves.setdefault(r.get("curve", ""), []).append(r)

    def at(dly: float) -> float:
        best = np.inf
        for c in curves.values():
            c = sorted(c, key=lambda r: r["delay"])
            x = np.array([r["delay"] for r in c])
            y = np.array([r[key] for r in c])
            if x[0] <= dly <= x[-1]:
                best = min(best, float(np.interp(dly, x, y)))
        return best

    return at


def equal_delay_ratio(
    ismo_rows: list[dict[str, float]], other_rows: list[dict[str, float]], delays: Sequence[float]
) -> list[tuple[float, float, float, float]]:
    """(delay, ISMO rms, other rms, ratio) at each delay both curves reach."""
    fi = lower_envelope(ismo_rows, "rms")
    fo = lower_envelope(other_rows, "rms")
    out = []
    for dly in delays:
        a, b = fi(dly), fo(dly)
        if np.isfinite(a) and np.isfinite(b):
            out.append((dly, a, b, a / b))
    return out


def cases(quick: bool) -> list[Case]:
    """The scenarios of the comparison (the same run for every observer)."""
    enc = EncoderQuantization.paper()
    dur = 3.0
    cache: dict[int, SimulationResult] = {}
    sq = paper_scenario("square", duration=dur, onsets=(0.5,))
    out = [
        build_case("paper square, quantised 8000x100", sq, [enc], cache=cache),
    ]
    if quick:
        return out
    arm = Robot.paper_arm()
    out += [
        build_case("paper square, exact q", sq, [], cache=cache),
        build_case(
            "paper sin (54), quantised", paper_scenario("sin", duration=dur, onsets=(0.5,)), [enc]
        ),
        build_case(
            "paper triangle (56), quantised",
            paper_scenario("triangle", duration=dur, onsets=(0.5,)),
            [enc],
        ),
        build_case(
            "paper square, quantised + noise 20 µrad + 1-sample delay",
            sq,
            [SampleDelay(1), GaussianNoise(2e-5, seed=0), enc],
            cache=cache,
        ),
        build_case(
            "paper square, quantised, model +10 %",
            sq,
            [enc],
            model=scaled_inertia(arm, 1.1),
            cache=cache,
        ),
        build_case(
            "paper square, quantised, model −10 %",
            sq,
            [enc],
            model=scaled_inertia(arm, 0.9),
            cache=cache,
        ),
    ]
    pd = panda_scenario("square", duration=3.0, onsets=(0.5,))
    out += [
        build_case("panda square, friction modelled, quantised", pd, [enc], cache=cache),
        build_case(
            "panda square, friction unmodelled, quantised",
            pd,
            [enc],
            model=pd.plant.with_friction(None),
            cache=cache,
        ),
    ]
    return out


def table(all_cases: list[Case]) -> str:
    """Markdown table of every observer on every case; the best RMS per case in bold."""
    lines = [
        "| scenario | observer | d̂ RMS [N m] | d̂ peak err [N m] | v̂ RMS [rad/s] | delay [ms] "
        "| noise RMS [N m] | settle from wrong x̂(0) [ms] | reaching transient [N m] "
        "| cost [µs/step] | ISMO wins RMS? |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in all_cases:
        ok = {k: v for k, v in c.runs.items() if "rms" in v}
        best = min(ok, key=lambda k: ok[k]["rms"]) if ok else ""
        for name in OBSERVERS:
            r = c.runs.get(name, {})
            if "rms" not in r:
                lines.append(f"| {c.name} | {name} | diverged | | | | | | | | |")
                continue
            rms = f"{r['rms']:.3f}"
            if name == best:
                rms = f"**{rms}**"
            vel = "— (uses v̂ from q)" if name == "momentum" else f"{r['v_rms']:.4f}"
            wins = ""
            if name == "ismo":
                others = [v["rms"] for k, v in ok.items() if k != "ismo"]
                wins = "yes" if others and r["rms"] < min(others) else "**no**"
            lines.append(
                f"| {c.name} | {name} | {rms} | {r['peak']:.2f} | {vel} | {1e3 * r['delay']:.2f} "
                f"| {r['noise']:.3f} | {1e3 * r['settle']:.0f} | {r['transient']:.1f} "
                f"| {1e6 * r['cost']:.0f} | {wins} |"
            )
    return "\n".join(lines)


def plot(all_cases: list[Case], sweeps: dict[str, list[dict[str, float]]], out: Path) -> list[Path]:
    """Delay-vs-noise and delay-vs-RMS curves, and the estimates on the target case."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for name, rows in sweeps.items():
        curves: dict[str, list[dict[str, Any]]] = {}
        for r in rows:
            curves.setdefault(str(r.get("curve", "")), []).append(r)
        for curve, c in sorted(curves.items()):
            c = sorted(c, key=lambda r: r["delay"])
            label = f"{name} ({curve})" if curve else name
            x = [1e3 * r["delay"] for r in c]
            axes[0].plot(x, [r["noise"] for r in c], "o-", label=label)
            axes[1].plot(x, [r["rms"] for r in c], "o-", label=label)
    axes[0].set(xlabel="delay [ms]", ylabel="noise RMS of d̂_ext [N m]", yscale="log")
    axes[1].set(xlabel="delay [ms]", ylabel="RMS error of d̂_ext [N m]", yscale="log")
    axes[0].set_title("delay vs noise (bandwidth sweep)")
    axes[1].set_title("delay vs RMS error")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[1].legend(fontsize=7)
    fig.suptitle(all_cases[0].name)
    fig.tight_layout()
    p = out / "tradeoff.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    paths.append(p)

    c = all_cases[0]
    fig, axes = plt.subplots(c.model.nv, 1, figsize=(9, 2.2 * c.model.nv), sharex=True)
    for name in OBSERVERS:
        res, _ = run_observer(c, name, default_options(name), initial={"v0_hat": c.truth.v[0]})
        for j, ax in enumerate(axes):
            ax.plot(c.truth.t, res.tau_ext[:, j], lw=0.8, label=name)
    for j, ax in enumerate(axes):
        ax.plot(c.truth.t, c.truth.tau_ext[:, j], "k--", lw=1, label="true d_ext")
        ax.set_ylabel(f"joint {j + 1} [N m]")
    axes[0].legend(fontsize=7, ncol=5)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(f"d̂_ext, default settings — {c.name}")
    fig.tight_layout()
    p = out / "estimates.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    paths.append(p)
    return paths


def main(argv: Sequence[str] | None = None) -> int:
    """Run the comparison, print the figures beside the targets, write table and plots."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="only the target scenario")
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    all_cases = cases(args.quick)
    for c in all_cases:
        for name in OBSERVERS:
            try:
                res, cost = run_observer(
                    c, name, default_options(name), initial={"v0_hat": c.truth.v[0]}
                )
                c.runs[name] = (
                    figures(c, res) | {"cost": cost} | reaching(c, name, default_options(name))
                )
            except ObserverDivergedError as exc:
                c.runs[name] = {"error": float(exc.step)}
        print(f"done: {c.name}", flush=True)
    target = all_cases[0]
    sweeps = {name: sweep(target, name) for name in OBSERVERS}
    delays = [r["delay"] for r in sweeps["ismo"]]
    ratio_mom = equal_delay_ratio(sweeps["ismo"], sweeps["momentum"], delays)
    ismo_default = target.runs["ismo"]
    at_default = equal_delay_ratio(sweeps["ismo"], sweeps["momentum"], [ismo_default["delay"]])
    tr_ismo = target.runs["ismo"]["transient"]
    tr_smo = target.runs["smo"]["transient"]

    lines = [
        f"# Observer comparison (issue 5) — {platform.machine()}, "
        f"Python {platform.python_version()}",
        "",
        "Machine: 2 shared cores; costs are wall-clock per step in one run.",
        "",
        "Every observer runs with its default settings on the same measured q and τ. "
        "x̂2(0) = true q̇(0) except in the reaching-phase run (x̂1(0) = q0 + 0.05 rad, x̂2(0) = 0; "
        "the momentum observer has no x̂1 and starts its differentiator at 0). "
        "RMS/peak errors are over the disturbance window ±, pooled over joints; "
        "delay is the lag of best cross-correlation of d̂_ext with d_ext; noise is the RMS "
        "(mean removed) of d̂_ext in disturbance-free windows.",
        "",
        table(all_cases),
        "",
        "## Targets (paper arm, 1 kHz, 2000×4 counts/motor rev, 1:100, square pulse (55))",
        "",
        "| target | measured | met |",
        "|---|---|---|",
    ]
    if at_default:
        d0, a, b, r = at_default[0]
        lines.append(
            f"| ISMO RMS ≤ 0.8 × momentum (q differentiated) at equal delay, at the ISMO default "
            f"delay {1e3 * d0:.2f} ms | {a:.3f} / {b:.3f} = {r:.2f} "
            f"| {'yes' if r <= 0.8 else 'NO'} |"
        )
    if ratio_mom:
        rs = [x[3] for x in ratio_mom]
        lines.append(
            f"| same, over the whole common delay range {1e3 * ratio_mom[0][0]:.1f}–"
            f"{1e3 * ratio_mom[-1][0]:.1f} ms | ratio {min(rs):.2f} … {max(rs):.2f} "
            f"| {'yes' if max(rs) <= 0.8 else 'NO'} |"
        )
    lines.append(
        f"| ISMO reaching transient ≤ SMO's (x̂1(0) off by {Q0_OFFSET} rad) | "
        f"{tr_ismo:.1f} N m vs {tr_smo:.1f} N m | {'yes' if tr_ismo <= tr_smo else 'NO'} |"
    )
    lines += [
        "",
        "## Equal-delay comparison (RMS of d̂_ext [N m])",
        "",
        "| delay [ms] | ISMO | momentum (best τ_v) | ratio |",
        "|---|---|---|---|",
    ]
    for d0, a, b, r in ratio_mom:
        lines.append(f"| {1e3 * d0:.2f} | {a:.3f} | {b:.3f} | {r:.2f} |")
    lines += [
        "",
        "## Bandwidth sweeps on the target scenario",
        "",
        "| observer | parameter | curve | delay [ms] | noise [N m] | RMS [N m] |",
        "|---|---|---|---|---|---|",
    ]
    for name, rows in sweeps.items():
        for r in rows:
            tv = str(r.get("curve", ""))
            pname = "K_O [1/s]" if name == "momentum" else "τ_f [ms]"
            pv = f"{r['param']:g}" if name == "momentum" else f"{1e3 * r['param']:g}"
            lines.append(
                f"| {name} | {pname} = {pv} | {tv} | {1e3 * r['delay']:.2f} "
                f"| {r['noise']:.3f} | {r['rms']:.3f} |"
            )
    paths = plot(all_cases, sweeps, args.out)
    lines += [
        "",
        "Plots: " + ", ".join(p.name for p in paths),
        "",
        f"Run time: {time.perf_counter() - t_start:.0f} s",
    ]
    text = "\n".join(lines) + "\n"
    (args.out / "compare.md").write_text(text, encoding="utf-8")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
