"""The ISMO on real sensors (issue 15): every target figure, printed beside its target.

1. Panda at rest (fingers locked, q = [0, −0.5, 0, −2, 0, 1.5, 0.5]), 5 N m on every joint
   balanced by τ = G − d_ext, gains designed for 30 N at panda_hand and Table V: every
   |v̂| after 0.5 s.
2. Section IV clean (Table V, default settings, x̂1(0) = x̂2(0) = 0): velocity RMS over
   [0.1, 6] s, d̂_ext RMS per joint, and the issue-3 targets (settling, ‖s‖, square pulse
   recovery).
3. UR5 and Panda with 17-bit joint encoders: ``simulate`` with ``computed_torque_pd``
   (K_P 100, K_D 20) holding the start pose, 10 s at 1 kHz from rest, sine (1–3 s),
   square (4.5–6.5 s) and triangle (7.5–9.5 s) pulses of 10 % of each joint's effort limit
   with alternating sign per joint; gains ``design_gains(..., disturbance_bound=pulse
   amplitudes, quantization=2π/2¹⁷)``, otherwise default settings: worst-joint RMS over
   [0.5, 10] s as a share of the pulse amplitude.
4. Fault.OUT_OF_BOUNDS on the paper arm with gains designed for the box k_dst: a
   disturbance of 3 d_O (the design bound of (15), in its norm ‖M⁻¹d_ext‖) flagged within
   20 ms; 60 s of pulses of ½ d_O never flagged.
5. The real Panda free-motion log of Gaz et al. (``--data``), hand-less model, every
   observer at ``delay=0.01``: ISMO residual RMS ÷ momentum observer's.

Usage:
    python tests/benchmarks/bench_sensors.py [--data DIR] [--skip-17bit]

``DIR`` holds ``exciting_traj_{time,positions,velocity,torques}.txt``; fetch them with
``git -C <FrankaEmikaPandaDynModel mirror> archive HEAD matlab/data/Exciting_Traj/
Trajectory_1/rbt_log | tar -x -C <dir>``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import platform
import time
import warnings
from pathlib import Path

import numpy as np

import ismo
from ismo.design.bounds import compute_bounds
from ismo.metrics import recovery_times, rms_error, settling_time
from ismo.observers.registry import make_observer
from ismo.sim.scenarios import PANDA_Q_HOME, computed_torque_pd, paper_scenario, pulse_disturbance
from ismo.sim.sensors import EncoderQuantization, measure
from ismo.sim.simulation import simulate

FINGERS = ("panda_finger_joint1", "panda_finger_joint2")
GAZ = Path("/work/data/gaz/matlab/data/Exciting_Traj/Trajectory_1/rbt_log")
Q17 = 2.0 * math.pi / 2**17
ROWS: list[str] = []


def row(metric: str, value: str, target: str, ok: bool | None) -> None:
    """Print and keep one table row; ``ok=None`` marks an information row."""
    met = "info" if ok is None else ("yes" if ok else "**NO**")
    line = f"| {metric} | {value} | {target} | {met} |"
    ROWS.append(line)
    print(line, flush=True)


def panda() -> ismo.Robot:
    """The Panda with its fingers locked."""
    return ismo.Robot.from_example_robot_data("panda", locked_joints=FINGERS)


def static_case() -> None:
    """Target 1: the Panda at rest under 5 N m per joint."""
    robot = panda()
    q0 = np.array([0.0, -0.5, 0.0, -2.0, 0.0, 1.5, 0.5])
    n = 2000
    q = np.tile(q0, (n, 1))
    tau = np.tile(robot.gravity(q0) - 5.0, (n, 1))
    designed = ismo.design_gains(
        robot, dt=1e-3, contact_force_bound=30.0, contact_frame="panda_hand"
    )
    for label, gains in (("designed (30 N at panda_hand)", designed), ("Table V", None)):
        g = gains if gains is not None else ismo.ISMOGains.paper()
        for fb in (True, False):
            obs = ismo.IntegralSlidingModeObserver(robot, g, 1e-3, disturbance_feedback=fb)
            res = obs.estimate(q, tau)
            late = res.t >= 0.5
            v = float(np.abs(res.velocity[late]).max())
            err = float(np.abs(res.tau_ext[-1] - 5.0).max())
            tag = "" if fb else ", without feedback (before)"
            row(
                f"Panda static, {label}{tag}: max abs(v̂) after 0.5 s; max d̂_ext error",
                f"{v:.2e} rad/s; {err:.2e} N m",
                "≤ 1e-3 rad/s",
                (v <= 1e-3) if fb else None,
            )


def section4() -> None:
    """Target 2: Section IV, clean, default settings."""
    robot = ismo.Robot.paper_arm()
    x0 = {"q0_hat": np.zeros(3), "v0_hat": np.zeros(3)}
    run = paper_scenario("sin", dt=1e-3).run(substeps=10)
    sq = paper_scenario("square", dt=1e-3).run(substeps=10)
    for label, opts in (
        ("default", {}),
        (
            "before (no feedback, Butterworth 2.5 ms)",
            {
                "disturbance_feedback": False,
                "extraction_filter": "butterworth",
                "filter_time_constant": 2.5e-3,
            },
        ),
    ):
        info = label != "default"
        obs = ismo.IntegralSlidingModeObserver(robot, ismo.ISMOGains.paper(), 1e-3, **opts)
        res = obs.estimate(run.q, run.tau, **x0)
        m = res.t >= 0.1
        v_rms = float(np.sqrt(np.mean((res.velocity[m] - run.velocity[m]) ** 2)))
        rms = rms_error(res.t, res.tau_ext, run.tau_ext, start=0.1)
        ts = settling_time(res.t, res.tau_ext, run.tau_ext)
        smax = float(np.linalg.norm(res.sliding[m], axis=1).max())
        obs = ismo.IntegralSlidingModeObserver(robot, ismo.ISMOGains.paper(), 1e-3, **opts)
        r2 = obs.estimate(sq.q, sq.tau, **x0)
        rec = recovery_times(r2.t, r2.tau_ext, sq.tau_ext, (0.5, 2.5, 4.0))
        row(
            f"Section IV {label}: velocity RMS [0.1, 6] s",
            f"{v_rms:.2e} rad/s",
            "≤ 1e-3 rad/s",
            None if info else v_rms <= 1e-3,
        )
        row(
            f"Section IV {label}: d̂_ext RMS per joint",
            ", ".join(f"{100 * r:.3f} %" for r in rms),
            "≤ 0.3 % of peak",
            None if info else bool(np.all(rms <= 3e-3)),
        )
        row(
            f"Section IV {label}: settling (issue 3)",
            f"{ts:.4f} s",
            "≤ 0.0625 s",
            None if info else ts <= 0.0625,
        )
        row(
            f"Section IV {label}: max ‖s‖, t ≥ 0.1 s (issue 3)",
            f"{smax:.2e}",
            "≤ 4e-4",
            None if info else smax <= 4e-4,
        )
        row(
            f"Section IV {label}: square (55) recovery to 5 % (issue 3)",
            ", ".join(f"{1e3 * r:.0f} ms" for r in rec),
            "≤ 30 ms",
            None if info else bool(np.all(rec <= 0.03)),
        )


def encoder_run(name: str) -> None:
    """Target 3: the UR5 or the Panda with 17-bit encoders."""
    if name == "ur5":
        robot = ismo.Robot.from_example_robot_data("ur5")
        q0 = np.array([0.0, -1.2, 1.5, -1.8, -1.57, 0.0])
    else:
        robot = panda()
        q0 = PANDA_Q_HOME.copy()
    nv = robot.nv
    amp = 0.1 * robot.effort_limits * np.array([(-1.0) ** j for j in range(nv)])
    zero = np.zeros(nv)
    ctrl = computed_torque_pd(robot, lambda t: (q0, zero, zero), 100.0, 20.0)
    pulses = [
        pulse_disturbance(k, amp, (t0,))
        for k, t0 in (("sin", 1.0), ("square", 4.5), ("triangle", 7.5))
    ]

    def d_ext(t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return pulses[0](t, q, v) + pulses[1](t, q, v) + pulses[2](t, q, v)

    t0 = time.perf_counter()
    run = simulate(
        robot, ctrl, q0=q0, v0=zero, duration=10.0, dt=1e-3, disturbance=d_ext, substeps=2
    )
    q = measure(run.q, EncoderQuantization(counts_per_revolution=2.0**17, gear_ratio=1.0))
    report = ismo.design_report(
        robot,
        dt=1e-3,
        disturbance_bound=np.abs(amp),
        quantization=Q17,
        bounds=compute_bounds(robot),
    )
    gains = report.gains
    m = run.t >= 0.5

    def worst(tau_ext: np.ndarray) -> float:
        e = np.sqrt(np.mean((tau_ext[m] - run.tau_ext[m]) ** 2, axis=0)) / np.abs(amp)
        return float(e.max())

    res = ismo.IntegralSlidingModeObserver(robot, gains, 1e-3).estimate(q, run.tau)
    w = worst(res.tau_ext)
    row(
        f"{name} 17-bit, design_gains(quantization=2π/2¹⁷) (delay "
        f"{1e3 * (gains.delay or 0):.1f} ms), default settings: worst-joint RMS",
        f"{100 * w:.1f} %",
        "≤ 8 % of the pulse amplitude",
        w <= 0.08,
    )
    old = ismo.IntegralSlidingModeObserver(robot, gains, 1e-3, filter_time_constant=1.5e-3)
    row(
        f"{name} 17-bit, same gains at τ = 1.5 ms (the default without a designed delay)",
        f"{100 * worst(old.estimate(q, run.tau).tau_ext):.1f} %",
        "—",
        None,
    )
    for k in (30.0, 100.0):
        mom = make_observer("momentum", robot, dt=1e-3, gains=k).estimate(q, run.tau)
        row(f"{name} 17-bit, momentum K_O = {k:g}", f"{100 * worst(mom.tau_ext):.1f} %", "—", None)
    print(f"  ({name}: {time.perf_counter() - t0:.0f} s)", flush=True)


def out_of_bounds() -> None:
    """Target 4: Fault.OUT_OF_BOUNDS on the paper arm."""
    arm = ismo.Robot.paper_arm()
    k_dst = np.array([15.0, 18.0, 12.0])
    rep = ismo.design_report(arm, dt=1e-3, disturbance_bound=ismo.Box(k_dst))
    unit = np.array([1.0, -1.0, 1.0]) / math.sqrt(3.0)

    def run_with(d_norm: float, duration: float, windows: list[tuple[float, float]]):
        def d_ext(t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
            on = any(a < t <= b for a, b in windows)
            return arm.mass_matrix(q) @ (d_norm * unit) if on else np.zeros(3)

        sc = paper_scenario("square", duration=duration, onsets=())
        run = dataclasses.replace(sc, disturbance=d_ext).run(substeps=2)
        obs = ismo.IntegralSlidingModeObserver(arm, rep.gains, 1e-3)
        res = obs.estimate(run.q, run.tau, v0_hat=run.velocity[0])
        return res, (res.faults & ismo.Fault.OUT_OF_BOUNDS) != 0

    res, flagged = run_with(3.0 * rep.d_max, 0.8, [(0.3, 0.6)])
    first = float(res.t[flagged][0]) - 0.3 if flagged.any() else math.inf
    row(
        "OUT_OF_BOUNDS, 3 d_O from 0.3 s: first flag after",
        f"{1e3 * first:.0f} ms",
        "≤ 20 ms",
        first <= 0.02,
    )
    # 60 s: a ½ d_O pulse of 0.2–2 s in every 3 s (switching on and off), in Section IV.
    rng = np.random.default_rng(0)
    windows = [(s, s + float(rng.uniform(0.2, 2.0))) for s in np.arange(0.3, 60.0, 3.0)]
    res, flagged = run_with(0.5 * rep.d_max, 60.0, windows)
    row(
        "OUT_OF_BOUNDS, 60 s of ½ d_O pulses: flagged samples",
        f"{int(flagged.sum())}",
        "0",
        not flagged.any(),
    )


def real_log(data: Path) -> None:
    """Target 5: the Gaz free-motion log, hand-less model, delay = 10 ms."""
    from ismo.io.logs import read_log

    if not (data / "exciting_traj_positions.txt").exists():
        print(f"(skipped: no Gaz log in {data}; see the module docstring to fetch it)")
        return
    robot = panda().without_subtree("panda_hand")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        log = read_log(data, robot, format="gaz", repair_timestamps=True, allow_gaps=True)
    out = {}
    for name, opts in (
        ("ismo", {}),
        ("ismo", {"delay": 0.01}),
        ("momentum", {"delay": 0.01}),
        ("kalman", {"delay": 0.01}),
        ("momentum", {"gain": 100.0}),
    ):
        res = make_observer(name, robot, dt=log.dt, **opts).estimate(log.q, log.tau)
        late = res.t >= 1.0
        rms = np.sqrt(np.mean(res.tau_ext[late] ** 2, axis=0))
        out[(name, tuple(opts.items()))] = float(rms.mean())
        row(
            f"Gaz log, hand-less model, {name} {opts or 'default'}: residual RMS, mean over joints",
            f"{rms.mean():.3f} N m",
            "—",
            None,
        )
    r = out[("ismo", (("delay", 0.01),))] / out[("momentum", (("delay", 0.01),))]
    row("Gaz log, delay = 10 ms: ISMO residual RMS ÷ momentum", f"{r:.2f}", "≤ 1.0", r <= 1.0)


def main() -> int:
    """Run every part and print the table."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--data", type=Path, default=GAZ)
    ap.add_argument("--skip-17bit", action="store_true")
    args = ap.parse_args()
    print(f"machine: {platform.machine()}, Python {platform.python_version()}")
    print("| metric | measured | target | met |\n|---|---|---|---|")
    t0 = time.perf_counter()
    section4()
    static_case()
    out_of_bounds()
    real_log(args.data)
    if not args.skip_17bit:
        encoder_run("ur5")
        encoder_run("panda")
    print(f"run time {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
