"""Reproduce Section IV of the paper: the ISMO on the 3-DOF planar arm.

A thin wrapper around :func:`ismo.reproduce.reproduce_paper` (the same as
``ismo reproduce paper``): the Section IV simulation (trajectory, PD (51), disturbance (52)
with its typos corrected, q(0), q̇(0), Table V gains, x̂1(0) = 0, x̂2(0) = 0, 1 kHz, 6 s),
estimated with both discretisations, plus the (54)–(56) runs. It prints, for both
discretisations of the (52) run, the settling time, the RMS error [% of peak], max ‖s‖
after 0.1 s and the velocity RMS, and writes the figures and ``metrics.md``.

Usage:
    python examples/paper_arm.py [--out DIR] [--duration S] [--no-plot]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ismo.reproduce import reproduce_paper


def main(argv: list[str] | None = None) -> dict[str, dict[str, float]]:
    """Run the reproduction; return the (52) metrics per discretisation."""
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/paper_arm"), help="output dir")
    parser.add_argument("--duration", type=float, default=6.0, help="run length [s]")
    parser.add_argument("--no-plot", action="store_true", help="skip the figures")
    args = parser.parse_args(argv)

    report = reproduce_paper(args.out, duration=args.duration, plot=not args.no_plot)
    summary: dict[str, dict[str, float]] = {}
    for disc in ("implicit", "euler"):
        run = report.run(f"(52) {disc}")
        m = {
            "settling_time_s": run.settling_time,
            "rms_error_pct_max": run.rms_error_pct_max,
            "max_s_norm_after_0.1s": run.max_s_norm,
            "velocity_rms_rad_s": run.velocity_rms,
        }
        summary[disc] = m
        print(f"[{disc}]")
        for key, val in m.items():
            print(f"  {key:28s} {val:.6g}")
        if run.figure is not None:
            print(f"  figure: {run.figure}")
    print(f"metrics table: {report.table}")
    return summary


if __name__ == "__main__":
    main()
