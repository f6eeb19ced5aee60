"""Generate the measured tables of the docs from the runs they describe.

Ten tables are this script's output, each below an HTML comment naming it. Seven are in
docs/theory.md:

* ``section-iv-filters`` ("Extraction filter"): Section IV at 1 kHz (RK4 plant, 10
  substeps), Table V gains, x̂(0) = 0, no noise, per filter as extraction alone
  (``disturbance_feedback=False``): the settling time of d̂_ext, its worst-joint RMS error
  after 0.1 s [% of peak], the same at 500 Hz (after 0.2 s), and the longest recovery
  after a jump of the square pulse (55);
* ``panda-filters``: the Panda of ``examples/panda.py`` (Pinocchio plant, the paper's
  encoder, the gains of ``design_gains(contact_force_bound=30, contact_frame="panda_hand",
  dt=1e-3)``, designed once), per filter as extraction alone: the RMS error of |F̂| of
  the worst push from 50 ms after its onset [% of push] and the longest delay to half the
  push [ms];
* ``feedback-defaults`` ("The default, from the measurements"): the same Section IV runs,
  per setting with and without disturbance feedback: the delay to ½ of a step on the unit
  joint of ``ismo.observers.bandwidth`` [ms], the velocity RMS error over [0.1, 6] s
  [rad/s], the d̂_ext columns as above;
* ``windup``: Section IV's settling with disturbance feedback, with and without the limit
  on the extraction's input (an ablation);
* ``extraction-noise``, ``output-stage`` and ``default-noise``: the noise of d̂_ext [N m]
  (``compare.py``'s quiet windows of its square pulse, paper arm) of the filters as
  extraction alone at the Butterworth default's delay (paper encoder); of the ISMO built
  with ``delay=`` 10 and 15 ms with and without its output stage beside the Kalman
  observer (both encoders); and of the default beside the Butterworth filter without
  feedback and the momentum observer at its delay, and the previous default.

Two are in docs/reliability.md, from ``tests/benchmarks/bench_startup.py``:

* ``startup-paper``: per observer on the paper's run (0.88 rad/s at the start), the samples
  flagged ``RECOVERING``, the peak error in that window, the error left after it and the
  steady error [N m];
* ``startup-excess``: the worst (left − steady)/tolerance over its 35 runs with the
  rule's margin, without it, and without it calibrated at 0.1 rad/s.

One is in docs/comparison.md:

* ``lag-floor`` ("The lag floor on a square pulse"): the square pulse (55) of
  ``tests/benchmarks/compare.py`` (paper arm, 3 s, one pulse at 0.5 s), every observer
  built with ``delay=`` 4.23 ms: the RMS error of d̂_ext [N m] of the lag floor (the true
  d_ext through a Butterworth low-pass of that half-step delay), of the ISMO, the
  momentum observer (best τ_v) and the Kalman observer on exact and on quantised q (paper
  encoder), and the ratio an ISMO without any noise could reach.

Usage:
    python tests/benchmarks/bench_docs.py            # print; exit 1 if the docs differ
    python tests/benchmarks/bench_docs.py --write    # rewrite the tables in the docs
    python tests/benchmarks/bench_docs.py --only comparison   # one page (or theory,
                                                              # reliability)

The default's rows are also checked in the suite by tests/test_docs.py against
``ismo reproduce paper``; the formula figures beside the lag-floor table by
``test_comparison_lag_floor_formula_figures_are_computed``.
"""

from __future__ import annotations

import argparse
import functools
import importlib.util
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

import ismo
from ismo.io.config import save_gains
from ismo.metrics import recovery_times, rms_error, settling_time
from ismo.sim.scenarios import paper_scenario

sys.path.insert(0, str(Path(__file__).resolve().parent))  # docblocks, beside this script
from docblocks import replace_table  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
THEORY = ROOT / "docs" / "theory.md"
COMPARISON = ROOT / "docs" / "comparison.md"
RELIABILITY = ROOT / "docs" / "reliability.md"
#: The half-step delay of the lag-floor table [s] (the ISMO's default delay in issue 5).
LAG_FLOOR_DELAY = 4.23e-3
#: (label, extraction_filter, filter_time_constant [s]) of the Section IV table.
SECTION_IV = (
    ("first order, 2 ms", "first_order", 2e-3),
    ("Butterworth, 1.5 ms", "butterworth", 1.5e-3),
    ("Butterworth, 2 ms", "butterworth", 2e-3),
    ("**Butterworth, 2.5 ms (default without feedback)**", "butterworth", 2.5e-3),
    ("critically damped, 1.2 ms", "critically_damped", 1.2e-3),
)
#: The same for the Panda table, with ``disturbance_feedback``: the filters as extraction
#: alone, and last the library's default (feedback, critically damped 1.5 ms).
PANDA = (
    ("first order, 2 ms", "first_order", 2e-3, False),
    ("first order, 5 ms", "first_order", 5e-3, False),
    ("Butterworth, 2 ms", "butterworth", 2e-3, False),
    ("**Butterworth, 2.5 ms (default without feedback)**", "butterworth", 2.5e-3, False),
    ("Butterworth, 3 ms", "butterworth", 3e-3, False),
    ("**feedback, critically damped 1.5 ms (the default)**", "critically_damped", 1.5e-3, True),
)
#: (label, ISMO options) of the disturbance-feedback table ("The default, from the
#: measurements"); the last is the default.
FEEDBACK: tuple[tuple[str, dict[str, Any]], ...] = (
    (
        "no feedback, Butterworth 2.5 ms (the previous default)",
        {
            "disturbance_feedback": False,
            "extraction_filter": "butterworth",
            "filter_time_constant": 2.5e-3,
        },
    ),
    (
        "feedback, first order 3 ms",
        {"extraction_filter": "first_order", "filter_time_constant": 3e-3},
    ),
    (
        "feedback, Butterworth 2 ms",
        {"extraction_filter": "butterworth", "filter_time_constant": 2e-3},
    ),
    ("**feedback, critically damped 1.5 ms (default)**", {}),
)
#: This script, as its markers in the docs name it (tests/benchmarks/docblocks.py).
SCRIPT = "tests/benchmarks/bench_docs.py"


@functools.lru_cache(maxsize=1)
def section_iv_runs() -> tuple[ismo.SimulationResult, ismo.SimulationResult, list[float]]:
    """The Section IV runs at 1 kHz (RK4, 10 substeps): (52), the square pulse (55), and
    the times of the square pulse's jumps [s]."""
    sin = paper_scenario("sin", dt=1e-3).run(substeps=10)
    sq_scenario = paper_scenario("square", dt=1e-3)
    square = sq_scenario.run(substeps=10)
    jumps = [x for a, b in sq_scenario.disturbance_windows for x in (a, b) if x < square.t[-1]]
    return sin, square, jumps


def _short(x: float) -> str:
    """2 significant digits; below 1e-3 as 2.5e-4 (no padded exponent)."""
    if x >= 1e-3:
        return f"{x:.2g}"
    mantissa, exponent = f"{x:.1e}".split("e")
    return f"{mantissa}e{int(exponent)}"


def feedback_rows() -> list[str]:
    """One Markdown row per setting of docs/theory.md's "The default, from the measurements"."""
    from ismo.observers.bandwidth import calibration_joint, half_step_delay

    robot = ismo.Robot.paper_arm()
    z = {"q0_hat": np.zeros(3), "v0_hat": np.zeros(3)}
    sin, square, jumps = section_iv_runs()
    rows = []
    for label, opts in FEEDBACK:
        gains = ismo.ISMOGains.paper()
        unit = ismo.IntegralSlidingModeObserver(calibration_joint(), gains, dt=1e-3, **opts)
        delay = half_step_delay(unit, duration=0.1)
        obs = ismo.IntegralSlidingModeObserver(robot, gains, dt=1e-3, **opts)
        r = obs.estimate(sin.q, sin.tau, **z)
        m = r.t >= 0.1
        v_rms = float(np.sqrt(np.mean((r.velocity[m] - sin.velocity[m]) ** 2)))
        rms = rms_error(r.t, r.tau_ext, sin.tau_ext, start=0.1).max()
        ts = settling_time(r.t, r.tau_ext, sin.tau_ext)
        rq = obs.estimate(square.q, square.tau, **z)
        rec = recovery_times(rq.t, rq.tau_ext, square.tau_ext, jumps).max()
        rows.append(
            f"| {label} | {1e3 * delay:.1f} ms | {_short(v_rms)} rad/s | {100 * rms:.2f} % "
            f"| {ts:.3f} s | {1e3 * rec:.0f} ms |"
        )
        print(rows[-1], flush=True)
    return rows


#: (label, ISMO options) of the wind-up table ("Feeding the extracted disturbance back").
WINDUP: tuple[tuple[str, dict[str, Any]], ...] = (
    ("**critically damped, 1.5 ms (default)**", {}),
    ("Butterworth, 2 ms", {"extraction_filter": "butterworth", "filter_time_constant": 2e-3}),
)


def windup_rows() -> list[str]:
    """docs/theory.md: Section IV's settling with disturbance feedback, with the limit
    ‖y‖ ≤ y_max on the extraction's input and without it (the step's ``y_max`` parameter
    set to infinity on a built observer: an ablation, not an option of the library)."""
    from ismo.observers.step import PARAMS

    robot = ismo.Robot.paper_arm()
    z = {"q0_hat": np.zeros(3), "v0_hat": np.zeros(3)}
    sin, _, _ = section_iv_runs()
    rows = []
    for label, opts in WINDUP:
        ts = []
        for limited in (True, False):
            obs = ismo.IntegralSlidingModeObserver(robot, ismo.ISMOGains.paper(), dt=1e-3, **opts)
            if not limited:
                obs._params[PARAMS.index("y_max")] = np.inf
            r = obs.estimate(sin.q, sin.tau, **z)
            ts.append(settling_time(r.t, r.tau_ext, sin.tau_ext))
        rows.append(f"| {label} | {ts[0]:.3f} s | {ts[1]:.3f} s |")
        print(rows[-1], flush=True)
    return rows


def section_iv_rows() -> list[str]:
    """One Markdown row per filter of the Section IV table."""
    robot = ismo.Robot.paper_arm()
    z = {"q0_hat": np.zeros(3), "v0_hat": np.zeros(3)}
    sin, square, jumps = section_iv_runs()
    sin5 = paper_scenario("sin", dt=2e-3).run(substeps=20)
    rows = []
    for label, kind, tau in SECTION_IV:

        def est(run: ismo.SimulationResult, kind: str = kind, tau: float = tau) -> object:
            obs = ismo.IntegralSlidingModeObserver(
                robot,
                ismo.ISMOGains.paper(),
                dt=run.dt,
                extraction_filter=kind,
                filter_time_constant=tau,
                # The filters as extraction alone (docs/theory.md, "Extraction filter").
                disturbance_feedback=False,
            )
            return obs.estimate(run.q, run.tau, **z)

        r = est(sin)
        ts = settling_time(r.t, r.tau_ext, sin.tau_ext)
        rms = rms_error(r.t, r.tau_ext, sin.tau_ext, start=0.1).max()
        r5 = est(sin5)
        rms5 = rms_error(r5.t, r5.tau_ext, sin5.tau_ext, start=0.2).max()
        rq = est(square)
        rec = recovery_times(rq.t, rq.tau_ext, square.tau_ext, jumps).max()
        rows.append(
            f"| {label} | {ts:.3f} s | {100 * rms:.2f} % | {100 * rms5:.2f} % "
            f"| {1e3 * rec:.0f} ms |"
        )
        print(rows[-1], flush=True)
    return rows


def panda_rows() -> list[str]:
    """One Markdown row per filter of the Panda force table."""
    panda = _load(ROOT / "examples/panda.py", "_panda_example")
    gains, _ = panda.panda_gains(panda.load_panda(), panda.DT)
    folder = Path(tempfile.mkdtemp())
    saved = save_gains(gains, folder / "gains.toml")
    rows = []
    for label, kind, tau, feedback in PANDA:
        # The filters as extraction alone, as in the Section IV table; then the default.
        data = panda.run(7.0, 5, tau, "paper", saved, kind, disturbance_feedback=feedback)
        mags = [float(np.linalg.norm(f)) for _, _, f in panda.PUSHES]
        m = panda.push_metrics(
            data["sim"].t, data["wrench_hat"].force_norm, data["intervals"], mags
        )
        rms = max(p["rms_pct"] for p in m)
        delay = max(p["delay_ms"] for p in m)
        rows.append(f"| {label} | {rms:.1f} % | {delay:.0f} ms |")
        print(rows[-1], flush=True)
    return rows


def _load(path: Path, name: str) -> Any:
    """Import a script that is not a package module (an example, a benchmark)."""
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


@functools.lru_cache(maxsize=1)
def _compare() -> Any:
    """tests/benchmarks/compare.py, loaded once."""
    return _load(ROOT / "tests/benchmarks/compare.py", "_compare_bench")


@functools.lru_cache(maxsize=1)
def square_cases() -> dict[str | None, Any]:
    """compare.py's square pulse (55) (3 s, one pulse at 0.5 s) as each observer sees it:
    exact q (key ``None``) and q measured by each encoder of ``compare.ENCODERS``."""
    compare = _compare()
    truth = compare.simulate_pulses(3.0)["square"]
    cases: dict[str | None, Any] = {None: compare.make_case("square", truth, None)}
    for name, enc in compare.ENCODERS.items():
        cases[name] = compare.make_case("square", truth, enc)
    return cases


def _paper_encoder() -> Any:
    """The square pulse measured by the paper's encoder (the first of compare.ENCODERS)."""
    return square_cases()[next(iter(_compare().ENCODERS))]


def _noise(case: Any, name: str, **opts: Any) -> float:
    """Noise of d̂_ext [N m] of observer ``name`` on ``case`` (compare.py's quiet windows);
    the momentum observer's lowest over compare.MOMENTUM_TV at ``opts["delay"]``."""
    compare = _compare()
    if name == "momentum":
        runs = [
            compare.run(case, name, compare.options(name, case, opts["delay"], tv))
            for tv in compare.MOMENTUM_TV
        ]
    else:
        runs = [compare.run(case, name, opts)]
    return min(compare.figures(case, r.tau_ext)["noise"] for r in runs if r is not None)


def _ismo_delay(**opts: Any) -> tuple[float, Any]:
    """(half-step delay [s] on the unit joint of ismo.observers.bandwidth, the observer)
    of the ISMO with Table V gains at 1 kHz and ``opts``."""
    from ismo.observers.bandwidth import calibration_joint, half_step_delay

    obs = ismo.IntegralSlidingModeObserver(
        calibration_joint(), ismo.ISMOGains.paper(), dt=1e-3, **opts
    )
    return half_step_delay(obs, duration=0.1), obs


#: Extraction alone (no disturbance feedback), the previous default: Butterworth 2.5 ms.
_PREVIOUS = {
    "disturbance_feedback": False,
    "extraction_filter": "butterworth",
    "filter_time_constant": 2.5e-3,
}


def extraction_noise_rows() -> list[str]:
    """docs/theory.md, "Extraction filter": the filters as extraction alone on the
    quantised square pulse, the first-order filter at the Butterworth default's delay."""
    case = _paper_encoder()
    d_bw, _ = _ismo_delay(**_PREVIOUS)
    same = {"disturbance_feedback": False, "extraction_filter": "first_order"}
    d_fo, fo = _ismo_delay(delay=d_bw, output_filter_time_constant=0.0, **same)
    paper = {**same, "filter_time_constant": 2e-3}
    d_p, _ = _ismo_delay(**paper)
    tau = fo.filter_time_constant
    rows = [
        f"| Butterworth, 2.5 ms (the default without feedback) | {1e3 * d_bw:.1f} ms "
        f"| {_noise(case, 'ismo', **_PREVIOUS):.3f} |",
        f"| first order, {1e3 * tau:.1f} ms (the same delay) | {1e3 * d_fo:.1f} ms "
        f"| {_noise(case, 'ismo', filter_time_constant=tau, **same):.3f} |",
        f"| first order, 2 ms (the paper's (25), our first default) | {1e3 * d_p:.1f} ms "
        f"| {_noise(case, 'ismo', **paper):.3f} |",
    ]
    for r in rows:
        print(r, flush=True)
    return rows


def default_noise_rows() -> list[str]:
    """docs/theory.md, "The default, from the measurements": noise on the paper encoder
    of the default, of the filter without feedback at its delay, of the previous default
    and of the momentum observer at the default's delay."""
    case = _paper_encoder()
    d, _ = _ismo_delay()
    d_prev, _ = _ismo_delay(**_PREVIOUS)
    bw = {"disturbance_feedback": False, "extraction_filter": "butterworth"}
    d_bw, _ = _ismo_delay(delay=d, output_filter_time_constant=0.0, **bw)
    rows = [
        f"| **the default** (feedback, critically damped 1.5 ms) | {1e3 * d:.1f} ms "
        f"| {_noise(case, 'ismo'):.3f} |",
        f"| no feedback, Butterworth at the same delay (`delay=`) | {1e3 * d_bw:.1f} ms "
        f"| {_noise(case, 'ismo', delay=d, output_filter_time_constant=0.0, **bw):.3f} |",
        f"| no feedback, Butterworth 2.5 ms (the previous default) | {1e3 * d_prev:.1f} ms "
        f"| {_noise(case, 'ismo', **_PREVIOUS):.3f} |",
        f"| momentum observer at the same delay (best τ_v) | {1e3 * d:.1f} ms "
        f"| {_noise(case, 'momentum', delay=d):.3f} |",
    ]
    for r in rows:
        print(r, flush=True)
    return rows


#: Delays [s] of the output-stage table ("Delay, filter and output stage").
OUTPUT_STAGE_DELAYS = (10e-3, 15e-3)


def output_stage_rows() -> list[str]:
    """docs/theory.md, "Delay, filter and output stage": noise of d̂_ext [N m] at equal
    delay of the ISMO built with ``delay=`` (with its output stage), the same without it
    (``output_filter_time_constant=0``) and the Kalman observer, on both encoders."""
    compare = _compare()
    rows = []
    for enc in compare.ENCODERS:
        case = square_cases()[enc]
        for d in OUTPUT_STAGE_DELAYS:
            with_ = _noise(case, "ismo", delay=d)
            without = _noise(case, "ismo", delay=d, output_filter_time_constant=0.0)
            kalman = _noise(case, "kalman", **compare.options("kalman", case, d))
            rows.append(
                f"| {enc}, {1e3 * d:g} ms | {with_:.4f} | {without:.4f} | {with_ / without:.2f} "
                f"| {kalman:.4f} | {with_ / kalman:.2f} | {without / kalman:.2f} |"
            )
            print(rows[-1], flush=True)
    return rows


def lag_floor_rows() -> list[str]:
    """One Markdown row per line of the lag-floor table of docs/comparison.md."""
    compare = _compare()
    exact, quantised = square_cases()[None], _paper_encoder()
    d = LAG_FLOOR_DELAY

    def rms(case: Any, name: str) -> float:
        """The RMS error [N m]; the momentum observer's lowest over its τ_v."""
        best = np.inf
        for tv in compare.MOMENTUM_TV if name == "momentum" else (None,):
            res = compare.run(case, name, compare.options(name, case, d, tv))
            if res is not None:
                best = min(best, compare.figures(case, res.tau_ext)["rms"])
        return float(best)

    floor = compare.lag_floor(exact, d)
    rows = [f"| true d_ext through a Butterworth low-pass of delay D, no observer | {floor:.3f} |"]
    measured = {}
    for case, q in ((exact, "exact (unquantised) q"), (quantised, "quantised q (paper encoder)")):
        for name, label in (
            ("ismo", "ISMO"),
            ("momentum", "momentum observer (best τ_v)"),
            ("kalman", "Kalman observer"),
        ):
            measured[name, case is exact] = rms(case, name)
            rows.append(f"| {label} on {q} | {measured[name, case is exact]:.3f} |")
    bound = min(floor, measured["ismo", True]) / measured["momentum", False]
    rows.append(
        f"| an ISMO without noise: min(floor, ISMO on exact q) / momentum on quantised q | "
        f"{bound:.2f} |"
    )
    for r in rows:
        print(r, flush=True)
    return rows


@functools.lru_cache(maxsize=1)
def _startup() -> Any:
    """tests/benchmarks/bench_startup.py, loaded once."""
    return _load(ROOT / "tests/benchmarks/bench_startup.py", "_startup_bench")


#: (label, STARTUP_MARGIN, STARTUP_SPEED [rad/s]) of the start-up excess table.
STARTUP_SETTINGS = (
    ("margin 2, calibrated at 1 rad/s (the defaults)", 2.0, 1.0),
    ("margin 1 (`--margin 1`)", 1.0, 1.0),
    ("margin 1, calibrated at 0.1 rad/s (`--speed 0.1 --margin 1`)", 1.0, 0.1),
)


@functools.cache
def startup_runs(margin: float, speed: float) -> list[Any]:
    """bench_startup.py's 5 observers × 7 starts with this margin and speed."""
    return _startup().all_runs(1e-2, margin, speed)


def startup_paper_rows() -> list[str]:
    """docs/reliability.md: each observer's start-up window on the paper's run."""
    _, margin, speed = STARTUP_SETTINGS[0]
    rows = [
        f"| {r.observer} | {r.flagged} | {r.peak:.1f} | {r.left:.4f} | {r.steady:.4f} |"
        for r in startup_runs(margin, speed)
        if r.label.startswith("paper")
    ]
    for r in rows:
        print(r, flush=True)
    return rows


def startup_excess_rows() -> list[str]:
    """docs/reliability.md: the largest excess over the steady error per setting."""
    rows = []
    for label, margin, speed in STARTUP_SETTINGS:
        runs = startup_runs(margin, speed)
        worst = max(runs, key=lambda r: r.excess)
        where = worst.label.split(" (envelope")[0].split(", ")[0].replace("paper", "paper arm")
        rows.append(f"| {label} | {worst.excess:.2f} | {worst.observer}, {where} |")
        print(rows[-1], flush=True)
    return rows


#: Per page, its generated tables: (marker name, the function computing the rows).
TABLES: dict[Path, tuple[tuple[str, Callable[[], list[str]]], ...]] = {
    THEORY: (
        ("section-iv-filters", section_iv_rows),
        ("panda-filters", panda_rows),
        ("windup", windup_rows),
        ("feedback-defaults", feedback_rows),
        ("extraction-noise", extraction_noise_rows),
        ("output-stage", output_stage_rows),
        ("default-noise", default_noise_rows),
    ),
    COMPARISON: (("lag-floor", lag_floor_rows),),
    RELIABILITY: (
        ("startup-paper", startup_paper_rows),
        ("startup-excess", startup_excess_rows),
    ),
}


def main(argv: list[str] | None = None) -> int:
    """Compute every table; print them; compare with (or ``--write`` them into) the docs."""
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument(
        "--write", "--write-docs", action="store_true", help="rewrite the tables in the docs"
    )
    parser.add_argument(
        "--only", choices=sorted(p.stem for p in TABLES), default=None, help="one page only"
    )
    args = parser.parse_args(argv)
    differ = []
    for page, tables in TABLES.items():
        if args.only is not None and page.stem != args.only:
            continue
        start = time.perf_counter()
        text = page.read_text(encoding="utf-8")
        new = text
        for name, rows in tables:
            new = replace_table(new, SCRIPT, name, rows())
        rel = page.relative_to(ROOT)
        print(f"{rel}: computed in {time.perf_counter() - start:.0f} s")
        if args.write:
            if new != text:
                page.write_text(new, encoding="utf-8")
                print(f"wrote {rel}")
        elif new != text:
            print(f"{rel} differs from these tables; rerun with --write")
            differ.append(rel)
        else:
            print(f"{rel} matches")
    return 1 if differ else 0


if __name__ == "__main__":
    raise SystemExit(main())
