"""Reproduction of the paper's Section IV and of the disturbance waveforms (54)–(56).

:func:`reproduce_paper` runs, on the shipped 3-DOF paper arm (``Robot.paper_arm()``):

* the Section IV simulation: trajectory q_d(t) = (1 + sin(π/3 t − π/6)) k_pos, PD (51),
  disturbance (52) with its typos corrected (``ismo.sim.scenarios``), 1 kHz, 6 s, observer
  (16)/(50) with the Table V gains and x̂1(0) = 0, x̂2(0) = 0, once with each
  discretisation (``"implicit"`` and ``"euler"``), like Fig. 2;
* the same run with the sinusoidal (54), square (55) and triangular (56) pulses of the
  experiments (Figs. 5–7), with the default ``"implicit"`` discretisation. The paper applies
  them to its hardware at t = 12.5 s; here they are 2 s pulses at 0.5 s and 4 s on the
  simulated arm, so (52) and the (54) run are the same disturbance.

The plant is integrated with 4 RK4 steps per 1 ms sample (``Scenario.run(substeps=4)``),
which keeps the whole reproduction under a minute on two cores.

It writes one PNG per run (``fig2_<discretisation>.png``, ``fig5_sin.png``,
``fig6_square.png``, ``fig7_triangle.png``) and ``metrics.md``, a Markdown table with, per
run: the settling time of d̂_ext's initial transient (5 % of the peak, every joint,
before the disturbance's first jump) [s], the RMS error of d̂_ext after 0.1 s relative to
each joint's peak [%], max ‖s‖ after 0.1 s [rad], the velocity RMS error after 0.1 s
[rad/s], and for the square pulses the recovery after each jump, separately [ms].
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from ismo._validation import positive_scalar
from ismo.metrics import recovery_times, rms_error, settling_time
from ismo.observers.gains import ISMOGains
from ismo.observers.ismo import IntegralSlidingModeObserver
from ismo.sim.scenarios import paper_scenario

__all__ = ["ReproductionReport", "RunMetrics", "reproduce_paper"]

#: Metrics skip the first 0.1 s, where x̂1(0) = 0 ≠ q(0) makes the initial transient.
SKIP = 0.1
#: RK4 steps per sample for the plant.
PLANT_SUBSTEPS = 4
FIGURES = {
    ("sin", "implicit", "52"): "fig2_implicit.png",
    ("sin", "euler", "52"): "fig2_euler.png",
    ("sin", "implicit", "54"): "fig5_sin.png",
    ("square", "implicit", "55"): "fig6_square.png",
    ("triangle", "implicit", "56"): "fig7_triangle.png",
}


@dataclass(frozen=True)
class RunMetrics:
    """Accuracy of one reproduction run.

    Attributes:
        name: run label, e.g. ``"(52) implicit"``.
        equation: the paper's disturbance equation, ``"52"``, ``"54"``, ``"55"`` or ``"56"``.
        waveform: ``"sin"``, ``"square"`` or ``"triangle"``.
        discretization: ``"implicit"`` or ``"euler"``.
        settling_time: settling time of the initial transient (from x̂(0) ≠ x(0)): the
            time after which the error of d̂_ext stays within 5 % of each joint's peak on
            every joint, examined up to the disturbance's first jump (the whole run for
            the continuous waveforms) [s]; inf if it never settles there.
        rms_error_pct: per-joint RMS error of d̂_ext after 0.1 s, % of the joint's peak [%].
        max_s_norm: max ‖s‖ after 0.1 s [rad].
        velocity_rms: RMS error of x̂2 after 0.1 s over all joints [rad/s].
        jumps: times of the square pulse's jumps inside the run [s]; empty for the
            continuous waveforms.
        recovery_times: time after each jump until the error stays within the same band
            [s], one per entry of ``jumps`` (inf if it does not within 0.5 s).
        figure: the PNG written, or None.
    """

    name: str
    equation: str
    waveform: str
    discretization: str
    settling_time: float
    rms_error_pct: tuple[float, ...]
    max_s_norm: float
    velocity_rms: float
    jumps: tuple[float, ...]
    recovery_times: tuple[float, ...]
    figure: Path | None

    @property
    def recovery_time_max(self) -> float:
        """Longest recovery after a jump [s]; NaN without jumps (continuous waveforms)."""
        return max(self.recovery_times) if self.recovery_times else float("nan")

    @property
    def rms_error_pct_max(self) -> float:
        """Largest per-joint RMS error [% of peak]."""
        return max(self.rms_error_pct)


@dataclass(frozen=True)
class ReproductionReport:
    """What :func:`reproduce_paper` computed and wrote.

    Attributes:
        out_dir: the output folder.
        runs: the metrics of every run, in the order of the table.
        table: the Markdown metrics table written (``metrics.md``).
        figures: the PNG figures written (empty with ``plot=False``).
        elapsed: wall-clock time of the reproduction [s].
    """

    out_dir: Path
    runs: tuple[RunMetrics, ...]
    table: Path
    figures: tuple[Path, ...]
    elapsed: float

    def run(self, name: str) -> RunMetrics:
        """Return the run called ``name`` (e.g. ``"(52) euler"``)."""
        for r in self.runs:
            if r.name == name:
                return r
        raise KeyError(f"No run {name!r}; runs are {[r.name for r in self.runs]}.")


def reproduce_paper(
    out_dir: str | Path,
    *,
    duration: float = 6.0,
    plot: bool = True,
    progress: Callable[[str], None] | None = None,
) -> ReproductionReport:
    """Run the Section IV reproduction and the (54)–(56) runs; write figures and metrics.

    Args:
        out_dir: folder for the PNG figures and ``metrics.md`` (created if needed).
        duration: simulated time per run [s]; the paper uses 6 s.
        plot: write the figures (needs matplotlib, extra ``ismo[plot]``).
        progress: optional callback given a one-line message before each run.

    Returns:
        The metrics of every run and the paths written.
    """
    duration = positive_scalar("duration", duration)
    start = time.perf_counter()
    from ismo.io.output import atomic_path

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    gains = ISMOGains.paper()
    runs: list[RunMetrics] = []
    sims = {}
    plan: list[tuple[str, str, tuple[Literal["implicit", "euler"], ...]]] = [
        ("sin", "52", ("implicit", "euler")),
        ("sin", "54", ("implicit",)),
        ("square", "55", ("implicit",)),
        ("triangle", "56", ("implicit",)),
    ]
    for waveform, eq, discs in plan:
        if waveform not in sims:
            if progress is not None:
                progress(f"simulating the paper arm with the {waveform} disturbance")
            scenario = paper_scenario(waveform, duration=duration)
            sims[waveform] = (scenario, scenario.run(substeps=PLANT_SUBSTEPS))
        scenario, sim = sims[waveform]
        robot = scenario.plant
        zeros = np.zeros(robot.nv)
        for disc in discs:
            if progress is not None:
                progress(f"estimating ({eq}) with the {disc} discretisation")
            # "euler" is the paper's scheme: explicit Euler and its first-order filter (25),
            # without disturbance feedback.
            paper: dict[str, Any] = {
                "extraction_filter": "first_order",
                "filter_time_constant": 2e-3,
                "disturbance_feedback": False,
            }
            obs = IntegralSlidingModeObserver(
                robot, gains, dt=sim.dt, discretization=disc, **(paper if disc == "euler" else {})
            )
            # The paper's initial observer state x̂1(0) = 0, x̂2(0) = 0.
            res = obs.estimate(sim.q, sim.tau, q0_hat=zeros, v0_hat=zeros)
            t = res.t
            late = t >= SKIP
            rms = rms_error(t, res.tau_ext, sim.tau_ext, start=SKIP)
            jumps: list[float] = []
            if waveform == "square":
                jumps = [
                    x for t0, t1 in scenario.disturbance_windows for x in (t0, t1) if x < t[-1]
                ]
            recovery = recovery_times(t, res.tau_ext, sim.tau_ext, jumps) if jumps else ()
            # Settling is of the initial transient alone: a jump is a recovery, not settling.
            settle_stop = jumps[0] if jumps else np.inf
            figure = None
            if plot:
                from ismo.plotting import plot_estimates

                figure = out / FIGURES[(waveform, disc, eq)]
                with atomic_path(figure) as tmp:
                    plot_estimates(
                        res,
                        tmp,
                        tau_ext_true=sim.tau_ext,
                        velocity_true=sim.velocity,
                        transient=SKIP,
                        title=(
                            f"Paper arm, disturbance ({eq}) ({waveform}), {disc} discretisation, "
                            f"Table V gains, dt = {sim.dt * 1e3:g} ms"
                        ),
                    )
            runs.append(
                RunMetrics(
                    name=f"({eq}) {disc}",
                    equation=eq,
                    waveform=waveform,
                    discretization=disc,
                    settling_time=settling_time(t, res.tau_ext, sim.tau_ext, stop=settle_stop),
                    rms_error_pct=tuple(float(x) for x in 100.0 * rms),
                    max_s_norm=float(np.linalg.norm(res.sliding[late], axis=1).max()),
                    velocity_rms=float(
                        np.sqrt(np.mean((res.velocity[late] - sim.velocity[late]) ** 2))
                    ),
                    jumps=tuple(jumps),
                    recovery_times=tuple(float(x) for x in recovery),
                    figure=figure,
                )
            )
    table = out / "metrics.md"
    elapsed = time.perf_counter() - start
    text = metrics_table(runs, duration=duration, elapsed=elapsed)
    with atomic_path(table) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return ReproductionReport(
        out_dir=out,
        runs=tuple(runs),
        table=table,
        figures=tuple(r.figure for r in runs if r.figure is not None),
        elapsed=elapsed,
    )


def _fmt(x: float, spec: str) -> str:
    if np.isnan(x):
        return "–"
    return "never" if np.isinf(x) else format(x, spec)


def metrics_table(runs: list[RunMetrics], *, duration: float, elapsed: float) -> str:
    """Format the runs as the Markdown table written to ``metrics.md``."""
    lines = [
        "# Paper reproduction: metrics",
        "",
        f"Paper arm, Table V gains, dt = 1 ms, {duration:g} s per run, x̂1(0) = 0, x̂2(0) = 0; "
        f"metrics after t = {SKIP:g} s. Computed in {elapsed:.1f} s.",
        "",
        "Initial settling: when the error of d̂_ext enters 5 % of each joint's peak for good, "
        "examined up to the disturbance's first jump. Recovery: the same band, after each "
        "jump of the square pulse, per jump.",
        "",
        "| run | waveform | initial settling [s] | RMS error d̂_ext [% of peak] per joint "
        "| max ‖s‖ [rad] | velocity RMS [rad/s] | recovery per jump [ms] | figure |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in runs:
        rms = ", ".join(f"{x:.2f}" for x in r.rms_error_pct)
        fig = f"[{r.figure.name}]({r.figure.name})" if r.figure is not None else "–"
        rec = (
            ", ".join(
                f"{_fmt(1e3 * x, '.0f')} at {tj:g} s"
                for tj, x in zip(r.jumps, r.recovery_times, strict=True)
            )
            or "–"
        )
        lines.append(
            f"| {r.name} | {r.waveform} | {_fmt(r.settling_time, '.3f')} | {rms} "
            f"| {r.max_s_norm:.3g} | {r.velocity_rms:.3g} "
            f"| {rec} | {fig} |"
        )
    return "\n".join(lines) + "\n"
