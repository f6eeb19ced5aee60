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
from ismo.metrics import delay, noise_rms, peak_error, rms_error, settling_time
from ismo.observers.differentiation import DifferentiatorSettings
from ismo.observers.filters import filter_samples
from ismo.observers.ismo import _extraction_filter
from ismo.observers.registry import make_observer
from ismo.sim.scenarios import Scenario, panda_scenario, paper_scenario, scaled_inertia
from ismo.sim.sensors import EncoderQuantization, GaussianNoise, SampleDelay, SensorModel, measure
from ismo.sim.simulation import SimulationResult

RESULTS = Path(__file__).resolve().parent / "results"
OBSERVERS = ("ismo", "momentum", "smo", "super_twisting")
#: Bandwidth sweeps: (option name, values). Momentum sweeps K_O for several τ_v.
ISMO_TF = (5e-4, 1e-3, 2e-3, 3e-3, 5e-3, 1e-2, 2e-2)
ISMO_FILTERS = ("first_order", "butterworth")
MOMENTUM_K = (25.0, 50.0, 100.0, 200.0, 400.0, 800.0)
MOMENTUM_TV = (0.0, 5e-4, 1e-3, 2e-3, 5e-3)
#: Delays at which the smooth pulses are compared, besides the ISMO's default [s].
SMOOTH_DELAYS = (2.5e-3, 3.5e-3, 5e-3, 7.5e-3, 1e-2)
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


def rms_window(case: Case) -> tuple[float, float]:
    """The window of the RMS, peak and delay figures: the first pulse, −0.1 s/+0.3 s [s]."""
    a, b = case.disturbance_windows[0]
    return max(a - 0.1, 0.2), min(b + 0.3, float(case.truth.t[-1]))


def torque_figures(case: Case, tau_ext: np.ndarray) -> dict[str, float]:
    """RMS, peak error, delay and noise of a d̂_ext history on a case [N m], [s]."""
    t, d = case.truth.t, case.truth.tau_ext
    a0, b0 = rms_window(case)
    e_rms = float(
        np.sqrt(np.mean(rms_error(t, tau_ext, d, start=a0, stop=b0, relative=False) ** 2))
    )
    return {
        "rms": e_rms,
        "peak": float(peak_error(t, tau_ext, d, start=a0, stop=b0).max()),
        "delay": delay(t, tau_ext, d, start=a0, stop=b0, max_lag=0.08),
        "noise": float(np.sqrt(np.mean(noise_rms(t, tau_ext, case.quiet_windows) ** 2))),
    }


def figures(case: Case, res: Any) -> dict[str, float]:
    """Accuracy figures of one result on a case (absolute, pooled over joints)."""
    t, v = case.truth.t, case.truth.velocity
    v_rms = float(np.sqrt(np.mean(rms_error(t, res.velocity, v, start=0.2, relative=False) ** 2)))
    v_pk = float(peak_error(t, res.velocity, v, start=0.2).max())
    return torque_figures(case, res.tau_ext) | {"v_rms": v_rms, "v_peak": v_pk}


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
            {"gains": k, "differentiator": DifferentiatorSettings(tv)}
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
            res, _ = run_observer(case, name, opts, initial={"v0_hat": case.truth.velocity[0]})
        except ObserverDivergedError:
            continue
        f = figures(case, res)
        f["param"] = float(opts.get("gains", opts.get("filter_time_constant", np.nan)))
        f["setting"] = repr(sorted(opts.items()))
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
    ismo_rows: list[dict[str, float]],
    other_rows: list[dict[str, float]],
    delays: Sequence[float],
    key: str = "rms",
) -> list[tuple[float, float, float, float]]:
    """(delay, ISMO ``key``, other ``key``, ratio) at each delay both curves reach."""
    fi = lower_envelope(ismo_rows, key)
    fo = lower_envelope(other_rows, key)
    out = []
    for dly in delays:
        a, b = fi(dly), fo(dly)
        if np.isfinite(a) and np.isfinite(b):
            out.append((dly, a, b, a / b))
    return out


def ideal_filter_sweep(case: Case) -> list[dict[str, float]]:
    """The true d_ext through each extraction filter alone, one row per setting.

    An "observer" that knew d_ext exactly and only low-passed it: no noise, no observer
    dynamics. Its RMS error at a given delay is the lag floor of that filter family: the
    error that remains however little noise the observer passes.
    """
    d = case.truth.tau_ext
    rows = []
    for kind in ISMO_FILTERS:
        for tf in ISMO_TF:
            y = filter_samples(_extraction_filter(kind, tf, case.truth.dt, d.shape[1]), d)
            rows.append(torque_figures(case, y) | {"param": tf, "curve": kind})
    return rows


def jump_lag_constant(rows: list[dict[str, float]], case: Case) -> dict[str, float]:
    """κ = ISE / (n_jumps · mean(A²) · delay) per filter family, from the ideal sweep.

    For a step of height A through a low-pass whose step response crosses ½ at the delay
    D, the integral of the squared error is κ A² D: κ = 1/(2 ln 2) ≈ 0.72 for a first-order
    filter. The RMS over a window T_w with n jumps is then √(n κ mean(A²) D / T_w).
    """
    d = case.truth.tau_ext
    a0, b0 = rms_window(case)
    inside = (case.truth.t[1:] >= a0) & (case.truth.t[1:] <= b0)
    jumps = np.abs(np.diff(d, axis=0)).max(axis=1) > 0.5 * np.abs(d).max()
    n_jumps = int(np.count_nonzero(jumps & inside))
    a2 = float(np.mean(np.abs(d).max(axis=0) ** 2))
    out: dict[str, float] = {"n_jumps": n_jumps, "mean_A2": a2, "window": b0 - a0}
    for kind in ISMO_FILTERS:
        ks = [
            r["rms"] ** 2 * (b0 - a0) / (n_jumps * a2 * r["delay"])
            for r in rows
            if r["curve"] == kind and 2e-3 <= r["param"] <= 1e-2 and r["delay"] > 0
        ]
        out[kind] = float(np.median(ks))
    return out


def lag_floor(
    target: Case,
    exact: Case,
    sweeps: dict[str, list[dict[str, float]]],
    ideal: list[dict[str, float]],
    delays: Sequence[float],
) -> list[dict[str, float]]:
    """At each delay: the noise-free RMS floor against the momentum observer's RMS.

    ``ideal`` (the rows of :func:`ideal_filter_sweep` on ``exact``) is the true d_ext
    through the ISMO's best extraction filter at that delay,
    ``ismo_exact`` the ISMO on exact q, ``ismo`` and ``momentum`` both on quantised q.
    ``bound`` = min(ideal, ismo_exact) / momentum is the smallest ISMO/momentum ratio any
    filter setting of these families could reach if the ISMO passed no noise at all.
    """
    f_ideal = lower_envelope(ideal, "rms")
    f_exact = lower_envelope(sweep(exact, "ismo"), "rms")
    f_mom_exact = lower_envelope(sweep(exact, "momentum"), "rms")
    f_ismo = lower_envelope(sweeps["ismo"], "rms")
    f_mom = lower_envelope(sweeps["momentum"], "rms")
    rows = []
    for dly in delays:
        row = {
            "delay": dly,
            "ideal": f_ideal(dly),
            "ismo_exact": f_exact(dly),
            "momentum_exact": f_mom_exact(dly),
            "ismo": f_ismo(dly),
            "momentum": f_mom(dly),
        }
        if not all(np.isfinite(v) for v in row.values()):
            continue
        row["bound"] = min(row["ideal"], row["ismo_exact"]) / row["momentum"]
        rows.append(row)
    return rows


def smooth_equal_delay(
    calibration: dict[str, list[dict[str, float]]], case: Case, delays: Sequence[float]
) -> list[tuple[float, float, float, float]]:
    """ISMO/momentum RMS ratio on ``case`` at equal delay, delays taken from ``calibration``.

    On a pulse without jumps the cross-correlation peak is flat and the measured delay
    depends on the waveform, so each setting keeps the delay measured on the square-pulse
    sweeps (``calibration``); the RMS is that setting's on ``case``.
    """
    env = {}
    for name in ("ismo", "momentum"):
        cal = {r["setting"]: r["delay"] for r in calibration[name]}
        env[name] = [
            r | {"delay": cal[r["setting"]]} for r in sweep(case, name) if r["setting"] in cal
        ]
    return equal_delay_ratio(env["ismo"], env["momentum"], delays)


def per_differentiator(
    sweeps: dict[str, list[dict[str, float]]], dly: float
) -> list[tuple[float, float, float, float, float]]:
    """At one delay, the ISMO against each momentum curve τ_v on its own.

    Returns (τ_v [s], momentum RMS, RMS ratio, momentum noise, noise ratio) per τ_v that
    reaches the delay; ratios are ISMO / momentum.
    """
    rms_i = lower_envelope(sweeps["ismo"], "rms")(dly)
    noise_i = lower_envelope(sweeps["ismo"], "noise")(dly)
    out = []
    for tv in MOMENTUM_TV:
        rows = [r for r in sweeps["momentum"] if r["tv"] == tv]
        rms_m = lower_envelope(rows, "rms")(dly)
        noise_m = lower_envelope(rows, "noise")(dly)
        if np.isfinite(rms_m):
            out.append((tv, rms_m, rms_i / rms_m, noise_m, noise_i / noise_m))
    return out


def lag_floor_section(
    rows: list[dict[str, float]],
    kappa: dict[str, float],
    noise_ratio: list[tuple[float, float, float, float]],
    smooth: dict[str, list[tuple[float, float, float, float]]],
    by_tv: list[tuple[float, float, float, float, float]],
) -> list[str]:
    """Markdown: why the RMS target is out of reach on the square pulse, and where it isn't."""
    n, a2, tw = kappa["n_jumps"], kappa["mean_A2"], kappa["window"]
    lines = [
        "",
        "## Lag floor: the RMS a noise-free observer would have at the same delay",
        "",
        f"The square pulse has {n:.0f} jumps (mean A² = {a2:.0f} N² m²) in the "
        f"{tw:.1f} s RMS window. A step through a low-pass whose response crosses ½ at the "
        "delay D leaves a squared-error integral κ A² D, so the lag alone gives an RMS of "
        "√(n κ mean(A²) D / T_w), whatever the observer. κ measured on the ideal filters: "
        + ", ".join(f"{k} {kappa[k]:.3f}" for k in ISMO_FILTERS)
        + " (first order in theory 1/(2 ln 2) = 0.721).",
        "",
        "| delay [ms] | ideal filter of the truth | ISMO, exact q | momentum, exact q "
        "| ISMO, quantised | momentum, quantised | ratio | smallest ratio with zero ISMO "
        "noise | √(n κ A² D/T_w), Butterworth κ |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        pred = np.sqrt(n * kappa["butterworth"] * a2 * r["delay"] / tw)
        lines.append(
            f"| {1e3 * r['delay']:.2f} | {r['ideal']:.3f} | {r['ismo_exact']:.3f} "
            f"| {r['momentum_exact']:.3f} | {r['ismo']:.3f} | {r['momentum']:.3f} "
            f"| {r['ismo'] / r['momentum']:.2f} | {r['bound']:.2f} | {pred:.3f} |"
        )
    lines += [
        "",
        "The first row is the ISMO's default delay. Where the last-but-one column exceeds 0.8 "
        "the target cannot be met by any extraction filter of these families, because the "
        "remaining error is the lag, which is the same for every observer at equal delay.",
        "",
        "### Against each differentiator constant on its own, at the ISMO's default delay",
        "",
        "τ_v = 0 is the plain backward difference; the tables above take the best τ_v at "
        "each delay.",
        "",
        "| τ_v [ms] | momentum RMS [N m] | ISMO / momentum RMS | momentum noise [N m] "
        "| ISMO / momentum noise |",
        "|---|---|---|---|---|",
        *(
            f"| {1e3 * tv:g} | {rm:.3f} | {rr:.2f} | {nm:.3f} | {nr:.2f} |"
            for tv, rm, rr, nm, nr in by_tv
        ),
        "",
        "### Noise at equal delay (quiet windows, N m)",
        "",
        "| delay [ms] | ISMO | momentum (best τ_v) | ratio |",
        "|---|---|---|---|",
    ]
    for d0, a, b, r in noise_ratio:
        lines.append(f"| {1e3 * d0:.2f} | {a:.3f} | {b:.3f} | {r:.2f} |")
    if smooth:
        lines += [
            "",
            "### RMS at equal delay on the pulses without jumps (N m)",
            "",
            "Each setting at the delay it has on the square pulse (first row: the ISMO's "
            "default); the RMS is on the smooth pulse, quantised q.",
            "",
            "| scenario | delay [ms] | ISMO | momentum (best τ_v) | ratio |",
            "|---|---|---|---|---|",
        ]
        for name, rs in smooth.items():
            for d0, a, b, r in rs:
                lines.append(f"| {name} | {1e3 * d0:.2f} | {a:.3f} | {b:.3f} | {r:.2f} |")
    return lines


def cases(quick: bool) -> list[Case]:
    """The scenarios of the comparison (the same run for every observer)."""
    enc = EncoderQuantization.paper()
    dur = 3.0
    cache: dict[int, SimulationResult] = {}
    sq = paper_scenario("square", duration=dur, onsets=(0.5,))
    out = [
        build_case("paper square, quantised 8000x100", sq, [enc], cache=cache),
        build_case("paper square, exact q", sq, [], cache=cache),
    ]
    if quick:
        return out
    arm = Robot.paper_arm()
    out += [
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
        res, _ = run_observer(
            c, name, default_options(name), initial={"v0_hat": c.truth.velocity[0]}
        )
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


def plot_lag_floor(rows: list[dict[str, float]], kappa: dict[str, float], out: Path) -> Path:
    """RMS against delay on the square pulse: both observers, the noise-free floor, 0.8×."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = sorted(rows, key=lambda r: r["delay"])
    x = np.array([r["delay"] for r in rows])
    fig, ax = plt.subplots(figsize=(7, 4.2))
    ax.plot(1e3 * x, [r["ismo"] for r in rows], "o-", label="ISMO, quantised q")
    ax.plot(1e3 * x, [r["momentum"] for r in rows], "s-", label="momentum (best τ_v), quantised q")
    ax.plot(1e3 * x, [r["ismo_exact"] for r in rows], "--", label="ISMO, exact q (no noise)")
    ax.plot(1e3 * x, [r["ideal"] for r in rows], ":", label="true d_ext through the filter only")
    dd = np.linspace(x[0], x[-1], 200)
    lag = np.sqrt(kappa["n_jumps"] * kappa["butterworth"] * kappa["mean_A2"] * dd / kappa["window"])
    ax.plot(1e3 * dd, lag, "k-", lw=0.8, label="√(n κ A² D / T_w)")
    ax.plot(
        1e3 * x, [0.8 * r["momentum"] for r in rows], "r-.", lw=0.8, label="target: 0.8 × momentum"
    )
    ax.set(xlabel="delay D [ms]", ylabel="RMS error of d̂_ext [N m]", xscale="log", yscale="log")
    ax.set_title("Square pulse (55): the RMS error at equal delay is the lag")
    from matplotlib.ticker import FormatStrFormatter, NullFormatter

    for axis in (ax.xaxis, ax.yaxis):
        axis.set_major_formatter(FormatStrFormatter("%g"))
        axis.set_minor_formatter(NullFormatter())
    ax.set_xticks([1, 2, 3, 4, 5, 7, 10, 15])
    ax.set_yticks([0.4, 0.6, 0.8, 1.0, 1.5])
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    path = out / "lagfloor.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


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
                    c, name, default_options(name), initial={"v0_hat": c.truth.velocity[0]}
                )
                c.runs[name] = (
                    figures(c, res) | {"cost": cost} | reaching(c, name, default_options(name))
                )
            except ObserverDivergedError as exc:
                c.runs[name] = {"error": float(exc.step)}
        print(f"done: {c.name}", flush=True)
    target = all_cases[0]
    sweeps = {name: sweep(target, name) for name in OBSERVERS}
    delays = sorted(r["delay"] for r in sweeps["ismo"])
    ratio_mom = equal_delay_ratio(sweeps["ismo"], sweeps["momentum"], delays)
    ismo_default = target.runs["ismo"]
    at_default = equal_delay_ratio(sweeps["ismo"], sweeps["momentum"], [ismo_default["delay"]])
    exact = all_cases[1]
    ideal = ideal_filter_sweep(exact)
    floor_rows = lag_floor(target, exact, sweeps, ideal, [ismo_default["delay"], *delays])
    kappa = jump_lag_constant(ideal, exact)
    noise_ratio = equal_delay_ratio(
        sweeps["ismo"], sweeps["momentum"], [ismo_default["delay"], *delays], key="noise"
    )
    smooth = {
        c.name: smooth_equal_delay(sweeps, c, [ismo_default["delay"], *SMOOTH_DELAYS])
        for c in all_cases
        if c.name.startswith(("paper sin", "paper triangle"))
    }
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
    by_tv = per_differentiator(sweeps, ismo_default["delay"])
    lines += lag_floor_section(floor_rows, kappa, noise_ratio, smooth, by_tv)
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
    paths = [*plot(all_cases, sweeps, args.out), plot_lag_floor(floor_rows, kappa, args.out)]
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
