"""The start-up rule (FaultSettings.startup_tolerance) measured on runs started on a moving arm.

Prints, for every registered observer with its defaults (the ISMO with Table V gains), on
the paper's Section IV run (RK4 plant, 4 substeps, no noise; it starts at |q̇| = 0.88
rad/s with x̂2(0) = 0) and on the Panda run of ``panda_scenario`` started at six points of
its motion (|q̇| = 0–1.5 rad/s):

* how many samples are flagged ``RECOVERING`` from the start, and the peak error of
  d̂_ext inside that window [N m];
* the error left after the window, up to 0.25 s, against the observer's own steady error
  (its largest value from 0.25 s to 0.495 s, before the first pulse) [N m];
* the excess, (left − steady)/tolerance, which the rule's margin keeps below 1;
* the cost of building the start-up envelope, once per configuration [ms].

The figures of docs/reliability.md, "The start-up transient", come from this script:
``tests/benchmarks/bench_docs.py --only reliability`` writes them (``paper_runs``,
``all_runs``), the envelope's cost aside (a time, recorded in tests/benchmarks/README.md).

``--margin 1`` runs the rule without its margin (``bandwidth.STARTUP_MARGIN``), ``--speed``
calibrates the envelope at another speed (``bandwidth.STARTUP_SPEED`` [rad/s]).

Usage:
    python tests/benchmarks/bench_startup.py [--tolerance 0.01] [--margin 2] [--speed 1]
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import numpy as np

import ismo
from ismo.observers import bandwidth
from ismo.observers.base import _ENVELOPES
from ismo.sim.scenarios import panda_scenario, paper_scenario

NAMES = ("ismo", "momentum", "smo", "super_twisting", "kalman")


def _observer(name: str, robot: ismo.Robot, tol: float) -> ismo.Observer:
    kw: dict[str, object] = {"gains": ismo.ISMOGains.paper()} if name == "ismo" else {}
    faults = ismo.FaultSettings(startup_tolerance=tol)
    return ismo.make_observer(name, robot, dt=1e-3, faults=faults, **kw)


@dataclass(frozen=True)
class Row:
    """One run of one observer: its start-up window and the errors around it."""

    label: str
    observer: str
    flagged: int  # samples flagged RECOVERING from the start [-]
    peak: float  # largest ‖d̂_ext − d_ext‖ inside the window [N m]
    left: float  # largest error after the window, up to 0.25 s [N m]
    steady: float  # largest error from 0.25 s to 0.495 s [N m]
    excess: float  # (left − steady)/startup_tolerance [-]

    def __str__(self) -> str:
        return (
            f"| {self.label} | {self.flagged} | {self.peak:.1f} | {self.left:.4f} "
            f"| {self.steady:.4f} | {self.excess:.2f} |"
        )


def _row(label: str, name: str, obs: ismo.Observer, q, tau, truth) -> Row:
    res = obs.estimate(q, tau)
    err = np.linalg.norm(res.tau_ext - truth, axis=1)
    n = int(np.argmax(res.faults == 0))
    tol = obs.fault_settings.startup_tolerance
    left = float(err[n:250].max()) if n < 250 else float("nan")
    steady = float(err[250:495].max())
    row = Row(label, name, n, float(err[:n].max()), left, steady, (left - steady) / tol)
    print(row, flush=True)
    return row


def paper_runs(tol: float = 1e-2) -> list[Row]:
    """Every observer on the paper's Section IV run (0.88 rad/s at the start)."""
    paper = paper_scenario("sin", duration=0.5).run(substeps=4)
    arm = ismo.Robot.paper_arm()
    rows = []
    for name in NAMES:
        _ENVELOPES.clear()
        obs = _observer(name, arm, tol)
        t0 = time.perf_counter()
        obs._startup_envelope()
        cost = time.perf_counter() - t0
        label = f"paper, {name} (envelope {cost * 1e3:.0f} ms)"
        rows.append(_row(label, name, obs, paper.q, paper.tau, paper.tau_ext))
    return rows


def panda_runs(tol: float = 1e-2) -> list[Row]:
    """Every observer on the Panda run of ``panda_scenario`` from six points of its motion."""
    panda = ismo.Robot.from_example_robot_data(
        "panda", locked_joints=("panda_finger_joint1", "panda_finger_joint2")
    )
    run = panda_scenario("sin", duration=2.0, onsets=(5.0,), friction=False).run(substeps=2)
    rows = []
    for start in (0, 100, 250, 400, 700, 1000):
        sl = slice(start, start + 500)
        speed = float(np.linalg.norm(run.velocity[start]))
        for name in NAMES:
            _ENVELOPES.clear()
            label = f"Panda from {start * 1e-3:.1f} s (‖q̇‖ {speed:.2f} rad/s), {name}"
            obs = _observer(name, panda, tol)
            rows.append(_row(label, name, obs, run.q[sl], run.tau[sl], run.tau_ext[sl]))
    return rows


def all_runs(
    tol: float = 1e-2,
    margin: float = bandwidth.STARTUP_MARGIN,
    speed: float = bandwidth.STARTUP_SPEED,
) -> list[Row]:
    """The 5 observers × 7 starts with the rule's margin and calibration speed [rad/s]
    set to ``margin`` and ``speed`` (restored afterwards)."""
    saved = bandwidth.STARTUP_MARGIN, bandwidth.STARTUP_SPEED
    bandwidth.STARTUP_MARGIN, bandwidth.STARTUP_SPEED = margin, speed
    try:
        return paper_runs(tol) + panda_runs(tol)
    finally:
        bandwidth.STARTUP_MARGIN, bandwidth.STARTUP_SPEED = saved
        _ENVELOPES.clear()


def main() -> None:
    """Run both scenarios and print the tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tolerance", type=float, default=1e-2, help="startup_tolerance [N m]")
    parser.add_argument("--margin", type=float, default=bandwidth.STARTUP_MARGIN, help="margin")
    parser.add_argument("--speed", type=float, default=bandwidth.STARTUP_SPEED, help="[rad/s]")
    args = parser.parse_args()
    tol = args.tolerance
    print(f"# startup_tolerance = {tol} N m, margin {args.margin}, speed {args.speed} rad/s")
    print(
        "| run, observer | flagged | peak in window [N m] | left after [N m] | steady [N m] |"
        " excess/tol |"
    )
    print("|---|---|---|---|---|---|")
    worst = max(r.excess for r in all_runs(tol, args.margin, args.speed))
    print(f"# worst excess over the steady error: {worst:.2f} × the tolerance")


if __name__ == "__main__":
    main()
