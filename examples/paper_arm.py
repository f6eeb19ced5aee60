"""Reproduce Section IV of the paper: the ISMO on the 3-DOF planar arm.

Runs the Section IV simulation (trajectory, PD (51), disturbance (52) with its typos
corrected, q(0), q̇(0), Table V gains, 1 kHz, 6 s), estimates with both discretisations,
prints the metrics and writes a figure like Fig. 2 (a, b, c) for each.

Usage:
    python examples/paper_arm.py [--out DIR] [--duration S]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import ismo
from ismo.metrics import rms_error, settling_time
from ismo.plotting import plot_estimates
from ismo.scenarios import paper_scenario


def main(argv: list[str] | None = None) -> dict[str, dict[str, float]]:
    """Run the reproduction; return the metrics per discretisation."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/paper_arm"), help="output dir")
    parser.add_argument("--duration", type=float, default=6.0, help="run length [s]")
    parser.add_argument("--no-plot", action="store_true", help="skip the figures")
    args = parser.parse_args(argv)

    scenario = paper_scenario("sin", duration=args.duration)
    run = scenario.run()
    robot = scenario.plant
    summary: dict[str, dict[str, float]] = {}
    for disc in ("implicit", "euler"):
        obs = ismo.IntegralSlidingModeObserver(
            robot, ismo.ISMOGains.paper(), dt=run.dt, discretization=disc
        )
        # The paper's initial observer state: x̂1(0) = 0, x̂2(0) = 0.
        res = obs.estimate(run.q, run.tau, q0_hat=np.zeros(robot.nv), v0_hat=np.zeros(robot.nv))
        t = res.t
        rms = rms_error(t, res.tau_ext, run.tau_ext, start=0.1)
        late = t >= 0.1
        m = {
            "settling_time_s": settling_time(t, res.tau_ext, run.tau_ext),
            "rms_error_pct_max": 100.0 * float(rms.max()),
            "max_s_norm_after_0.1s": float(np.linalg.norm(res.sliding[late], axis=1).max()),
            "velocity_rms_rad_s": float(np.sqrt(np.mean((res.velocity[late] - run.v[late]) ** 2))),
        }
        summary[disc] = m
        print(f"[{disc}]")
        for key, val in m.items():
            print(f"  {key:28s} {val:.6g}")
        if not args.no_plot:
            path = plot_estimates(
                res,
                args.out / f"fig2_{disc}.png",
                tau_ext_true=run.tau_ext,
                velocity_true=run.v,
                title=f"Section IV reproduction, {disc} discretisation, Table V gains, 1 kHz",
            )
            print(f"  figure: {path}")
    return summary


if __name__ == "__main__":
    main()
