"""Write examples/gains_paper.toml (Table V) and examples/gains_panda.toml (a design).

Run: python examples/make_gain_files.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ismo import ISMOGains, Robot
from ismo.design.rule import design_report
from ismo.io.config import save_gains, save_report

HERE = Path(__file__).resolve().parent

if __name__ == "__main__":
    save_gains(ISMOGains.paper(), HERE / "gains_paper.toml")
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
    save_report(report, HERE / "gains_panda.toml")
    print(report.summary())
