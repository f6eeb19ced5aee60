"""A simulated fleet's logs for the batch's tests and benchmark (tests/benchmarks/bench_batch.py).

Each robot gets one smooth trajectory inside its joint limits; its joint torque is the
model's inverse dynamics minus a few external torque pulses (the reference column
``tau_ext_<joint>``), which differ per log with the seed, plus a little torque noise. The
corrupted logs are damaged in the ways of the reliability battery (docs/reliability.md).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ismo import Robot
from ismo.io.logs import write_log

#: Corruptions of the reliability battery, each failing `ismo estimate` with its error.
CORRUPTIONS = (
    "nan_in_q",
    "backwards_time",
    "header_only",
    "degrees",
    "missing_joint",
    "nul_bytes",
    "long_gap",
    "one_sample",
    "repeated_time",
    "non_utf8",
)


def trajectory(robot: Robot, duration: float, dt: float) -> dict[str, np.ndarray]:
    """q [rad], v [rad/s] and the inverse-dynamics torque [N m] of one smooth motion."""
    t = np.arange(int(round(duration / dt))) * dt
    lo, hi = robot.position_limits
    lo = np.where(np.isfinite(lo), lo, -np.pi)
    hi = np.where(np.isfinite(hi), hi, np.pi)
    mid, amp = 0.5 * (lo + hi), 0.15 * (hi - lo)
    w = 2.0 * np.pi * (0.2 + 0.07 * np.arange(robot.nv))
    q = mid + amp * np.sin(w * t[:, None])
    v = amp * w * np.cos(w * t[:, None])
    a = -amp * w**2 * np.sin(w * t[:, None])
    tau = np.array([robot.inverse_dynamics(q[k], v[k], a[k]) for k in range(len(t))])
    return {"t": t, "q": q, "v": v, "tau": tau}


def pulses(t: np.ndarray, nv: int, rng: np.random.Generator, count: int = 2) -> np.ndarray:
    """External torque [N m]: ``count`` pulses of 0.3 s and 3-8 N m on random joints."""
    out = np.zeros((len(t), nv))
    for _ in range(count):
        t0 = rng.uniform(0.2, 0.8) * t[-1]
        j = int(rng.integers(nv))
        out[(t >= t0) & (t < t0 + 0.3), j] = rng.uniform(3.0, 8.0) * rng.choice([-1, 1])
    return out


def write_fleet_log(
    path: Path, robot: Robot, traj: dict[str, np.ndarray], seed: int, contacts: int = 2
) -> Path:
    """One clean log of the fleet: the trajectory with its own pulses and noise."""
    rng = np.random.default_rng(seed)
    ext = pulses(traj["t"], robot.nv, rng, contacts)
    tau = traj["tau"] - ext + 0.01 * rng.standard_normal(traj["tau"].shape)
    return write_log(path, traj["t"], traj["q"], tau, robot.joint_names, tau_ext=ext)


def corrupt(path: Path, kind: str, robot: Robot, traj: dict[str, np.ndarray]) -> Path:
    """Write a log damaged in one way of :data:`CORRUPTIONS`."""
    t, q, tau, names = traj["t"].copy(), traj["q"].copy(), traj["tau"].copy(), robot.joint_names
    if kind == "nan_in_q":
        q[len(t) // 2, 0] = np.nan
    elif kind == "backwards_time":
        t[len(t) // 2] = t[len(t) // 2 - 2]
    elif kind == "degrees":
        q = np.rad2deg(q) + 200.0
    elif kind == "missing_joint":
        return write_log(path, t, q[:, 1:], tau[:, 1:], names[1:])
    elif kind == "long_gap":
        t[len(t) // 2 :] += 1.0
    elif kind == "one_sample":
        return write_log(path, t[:1], q[:1], tau[:1], names)
    elif kind == "repeated_time":
        t[len(t) // 2 + 1] = t[len(t) // 2]
    write_log(path, t, q, tau, names)
    if kind == "header_only":
        head = path.read_text().splitlines()[0]
        path.write_text(head + "\n")
    elif kind == "nul_bytes":
        data = bytearray(path.read_bytes())
        data[len(data) // 2 : len(data) // 2 + 64] = b"\0" * 64
        path.write_bytes(bytes(data))
    elif kind == "non_utf8":
        data = bytearray(path.read_bytes())
        data[len(data) // 3] = 0xFF
        path.write_bytes(bytes(data))
    return path
