"""Synthetic logs in libfranka's layout, shared by test_io_formats and test_cli."""

from __future__ import annotations

from pathlib import Path

import numpy as np

import ismo
from ismo.io.logs import write_log
from ismo.sim.simulation import simulate

T0_MS = 2069250  # a libfranka-like start of the `duration` counter [ms]


def bare_panda_run(bare: ismo.Robot) -> ismo.SimulationResult:
    """0.6 s of the bare Panda arm under PD + gravity control with a pulse on joints 2, 4."""
    q_ref = np.array([0.0, -0.4, 0.0, -2.0, 0.0, 1.6, 0.8])

    def control(t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        target = q_ref + 0.2 * np.sin(2 * np.pi * 1.5 * t)
        return bare.gravity(q) + 80.0 * (target - q) - 8.0 * v

    def push(t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        d = np.zeros(7)
        if 0.2 <= t < 0.45:
            d[1], d[3] = 4.0, -3.0
        return d

    return simulate(
        bare,
        control,
        q0=q_ref,
        v0=np.zeros(7),
        duration=0.6,
        dt=1e-3,
        disturbance=push,
        substeps=2,
    )


def franka_csv(
    path: Path,
    ms: np.ndarray,
    q: np.ndarray,
    dq: np.ndarray,
    tau: np.ndarray,
    tau_ext: np.ndarray | None,
) -> Path:
    """Write a CSV with libfranka's RobotState names, a ms counter and Franka's sign."""
    cols = ["duration", "success rate"]
    blocks = [ms.reshape(-1, 1), np.ones((len(ms), 1))]
    for name, a in (("q", q), ("dq", dq), ("tau_J", tau)):
        cols += [f"{name}[{i}]" for i in range(7)]
        blocks.append(a)
    if tau_ext is not None:
        cols += [f"tau_ext_hat_filtered[{i}]" for i in range(7)]
        blocks.append(-tau_ext)  # the torque the robot exerts
    table = np.column_stack(blocks)
    with path.open("w") as fh:
        fh.write(", ".join(cols) + "\n")  # libfranka tools write ', ' between names
        for row in table:
            fh.write(",".join(repr(float(x)) for x in row) + "\n")
    return path


def clean_csv(path: Path, run: ismo.SimulationResult, names, keep=None) -> Path:
    keep = np.ones(len(run.t), dtype=bool) if keep is None else keep
    t = (T0_MS + np.arange(len(run.t))) * 1e-3
    return write_log(
        path,
        t[keep],
        run.q[keep],
        run.tau[keep],
        names,
        tau_ext=run.tau_ext[keep],
        v=run.velocity[keep],
    )
