"""Write examples/gains_paper.toml (Table V) and examples/gains_panda.toml (a design).

Both files are generated: rerun this script after a change to the design or to the file
format, and commit its output. ``tests/test_examples.py`` regenerates them into a
temporary folder and requires the committed files to be identical, byte for byte.

Run: python examples/make_gain_files.py [--out DIR]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ismo import ISMOGains, Robot
from ismo.design.rule import design_report
from ismo.io.config import save_gains, save_report

HERE = Path(__file__).resolve().parent
FILES = ("gains_paper.toml", "gains_panda.toml")


def main(argv: list[str] | None = None) -> list[Path]:
    """Write both files into ``--out`` (default: this folder); return their paths."""
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--out", type=Path, default=HERE, help="output folder")
    args = parser.parse_args(argv)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    paper = save_gains(ISMOGains.paper(), out / FILES[0])
    panda = Robot.from_example_robot_data(
        "panda", locked_joints=("panda_finger_joint1", "panda_finger_joint2")
    )
    # A 20 N contact force at the tool centre point, 1 kHz, 16-bit encoders.
    report = design_report(
        panda,
        dt=1e-3,
        contact_force_bound=20.0,
        contact_frame="panda_hand_tcp",
        quantization=2 * np.pi / 2**16,
        samples=4096,
    )
    designed = save_report(report, out / FILES[1])
    print(report.summary())
    return [paper, designed]


if __name__ == "__main__":
    main()
