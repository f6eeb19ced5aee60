"""Benchmark of issue 7 part A on the Pinocchio plant: contact force, detection, admittance.

Complements ``bench_contact.py`` (MuJoCo plant, part B) with the model-exact RK4 plant of
``ismo.sim.simulation``, so the figures isolate the effect of encoder noise and filtering.

A. Panda (fingers locked), computed-torque tracking of q_home + k_pos(1 − cos(π/4 t)),
   1 kHz, gains ``design_gains(robot, contact_force_bound=30.0, contact_frame="panda_hand",
   dt=1e-3)``. Pushes of 10–20 N for 0.5–2 s at ``panda_hand`` (the ``examples/panda.py``
   set). Per encoder (the paper's 8000·100 counts/rev; 17-bit) and filter (25) time
   constant (the default 2 ms; 10 ms), it prints beside the issue's targets:
     * RMS of |F̂| − |F| from 50 ms after each push start [% of push], target ≤ 10 %;
     * delay until |F̂| reaches half the push [ms], target ≤ 10 ms;
     * false contacts in 30 s of free motion (``ContactDetector.from_contact_free_run``,
       k = 5, calibrated on a separate 10 s free run), target 0; plus detection delays.
B. Admittance (57) on the paper arm with K_p = 50 I: the smallest stable K_d (sweep, then
   3 geometric bisections, ``examples/admittance.py``) for several filter time constants.
C. Cost of ``contact_wrench`` per sample against one ISMO ``update`` (ratio in one run).

Run: python tests/benchmarks/bench_admittance.py  (about 2–4 min on 2 shared cores)
"""

from __future__ import annotations

import importlib.util
import sys
import time
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

import ismo
from ismo.contact import contact_wrench, joint_torque_from_wrench
from ismo.detection import ContactDetector, detection_metrics
from ismo.observers.ismo import DEFAULT_FILTER_TIME_CONSTANT
from ismo.sim.scenarios import computed_torque_pd
from ismo.sim.sensors import EncoderQuantization, measure

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
DT = 1e-3


def _load(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(f"_example_{name}", EXAMPLES / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def part_a() -> None:
    """Contact force and detection targets on the Panda."""
    ex = _load("panda")
    robot = ex.load_panda()
    t0 = time.perf_counter()
    gains, source = ex.panda_gains(robot, DT)
    print(f"gains: {source} ({time.perf_counter() - t0:.1f} s)\n  {gains}")

    def disturbance(t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        w = ex.applied_wrench(t)
        return (
            np.zeros(robot.nv) if not w.any() else joint_torque_from_wrench(robot, q, w, ex.FRAME)
        )

    ctrl = computed_torque_pd(robot, ex.reference, 100.0, 20.0)
    qd0, vd0, _ = ex.reference(0.0)
    push_len = 7.0
    t0 = time.perf_counter()
    pushed = ismo.simulate(
        robot,
        ctrl,
        q0=qd0,
        v0=vd0,
        duration=push_len,
        dt=DT,
        disturbance=disturbance,
        substeps=2,
    )
    free = ismo.simulate(robot, ctrl, q0=qd0, v0=vd0, duration=40.0, dt=DT, substeps=2)
    print(f"plant runs: {time.perf_counter() - t0:.1f} s")
    intervals = ex.push_intervals(push_len)
    mags = [float(np.linalg.norm(f)) for t0_, _, f in ex.PUSHES if t0_ < push_len]
    cal = free.t < 10.0
    test = free.t >= 10.0
    encoders = {
        "paper (7.85 µrad)": EncoderQuantization.paper(),
        "17-bit (47.9 µrad)": EncoderQuantization(counts_per_revolution=2**17, gear_ratio=1.0),
    }
    for enc_name, enc in encoders.items():
        qp = measure(pushed.q, enc)
        qf = measure(free.q, enc)
        # The library default (disturbance feedback, critically damped τ = 1.5 ms); the
        # default at a 5 ms delay (delay=, the docs' way to trade delay for noise); the
        # default before disturbance feedback (Butterworth 2.5 ms as extraction alone); the
        # paper's (25) at 2 ms; a slow Butterworth.
        # And gains designed for the encoder: design_gains(quantization=) picks the delay.
        sensed = ismo.design_gains(
            robot, contact_force_bound=30.0, contact_frame=ex.FRAME, dt=DT,
            quantization=enc.resolution,
        )  # fmt: skip
        variants: tuple[tuple[str, dict[str, Any]], ...] = (
            (f"default (feedback, critically damped {1e3 * DEFAULT_FILTER_TIME_CONSTANT:g} "
             "ms)", {}),
            ("default with delay = 5 ms", {"delay": 5e-3}),
            (f"gains designed for the encoder (delay {1e3 * (sensed.delay or 0.0):.1f} ms)",
             {"gains": sensed}),
            ("Butterworth 2.5 ms without feedback (the default before feedback)",
             {"extraction_filter": "butterworth", "filter_time_constant": 2.5e-3,
              "disturbance_feedback": False}),
            ("first order (25) 2 ms", {"extraction_filter": "first_order",
                                       "filter_time_constant": 2e-3}),
            ("Butterworth 10 ms", {"extraction_filter": "butterworth",
                                   "filter_time_constant": 10e-3}),
        )  # fmt: skip
        for label, options in variants:
            options = {"gains": gains, **options}
            obs = ismo.IntegralSlidingModeObserver(robot, dt=DT, **options)
            est = obs.estimate(qp, pushed.tau)
            f_hat = contact_wrench(robot, pushed.q, est.tau_ext, ex.FRAME).force_norm
            m = ex.push_metrics(pushed.t, f_hat, intervals, mags)
            est_free = obs.estimate(qf, free.tau)
            det = ContactDetector.from_contact_free_run(est_free.tau_ext[cal], DT, k=5.0)
            fp = len(det.detect(free.t[test], est_free.tau_ext[test]).intervals)
            rep = det.detect(pushed.t, est.tau_ext)
            dm = detection_metrics(intervals, rep.intervals, tolerance=0.1)
            rms = max(x["rms_pct"] for x in m)
            delay = max(x["delay_ms"] for x in m)
            print(f"\n[{enc_name}, {label}]")
            print(f"  force RMS from +50 ms, worst push   {rms:7.2f} %   target <= 10 %")
            print(f"  delay to half the push, worst       {delay:7.1f} ms  target <= 10 ms")
            print(f"  false contacts in 30 s free motion  {fp:7d}      target 0")
            print(
                f"  detection delays [ms] {np.array2string(1e3 * dm.delays, precision=0)}, "
                f"missed {dm.missed}, false positives during pushes {dm.false_positives}"
            )
            print("  per push RMS [%]: " + ", ".join(f"{x['rms_pct']:.1f}" for x in m))


def part_b() -> None:
    """Smallest stable K_d of (57) on the paper arm against the filter time constant."""
    ex = _load("admittance")
    case = ex.paper_arm_case()
    base = ismo.IntegralSlidingModeObserver
    print("\nAdmittance (57), paper arm, K_p = 50 I, 14 N push at link3")
    for tau_f in (1e-3, 2e-3, 5e-3, 10e-3):

        def make(robot: ismo.Robot, gains: ismo.ISMOGains, dt: float, _tf: float = tau_f) -> Any:
            return base(robot, gains, dt, filter_time_constant=_tf)

        ex.ismo.IntegralSlidingModeObserver = make  # the example builds its observer by name
        try:
            _, ok, bad = ex.sweep_kd(case, ex.DEFAULT_KD_SWEEP, 6.0, 2, 3)
        finally:
            ex.ismo.IntegralSlidingModeObserver = base
        print(
            f"  filter {1e3 * tau_f:4g} ms: stable at K_d = {ok:.3g}, unstable at K_d = "
            f"{bad if bad is None else f'{bad:.3g}'}   (paper: K_d = 50 stable)"
        )


def part_c() -> None:
    """Per-sample cost of contact_wrench against one ISMO update."""
    robot = ismo.Robot.from_example_robot_data(
        "panda", locked_joints=("panda_finger_joint1", "panda_finger_joint2")
    )
    rng = np.random.default_rng(0)
    n = 5000
    q = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8]) + rng.uniform(-0.3, 0.3, (n, 7))
    tau = rng.normal(0, 3, (n, 7))
    t0 = time.perf_counter()
    contact_wrench(robot, q, tau, "panda_hand")
    t_wrench = (time.perf_counter() - t0) / n
    obs = ismo.IntegralSlidingModeObserver(robot, ismo.ISMOGains.paper(), DT)
    obs.estimate(q[:10], tau[:10])  # compile / warm up
    t0 = time.perf_counter()
    obs.estimate(q, tau)
    t_obs = (time.perf_counter() - t0) / n
    print(
        f"\ncontact_wrench: {1e6 * t_wrench:.1f} µs/sample, ISMO: {1e6 * t_obs:.1f} µs/sample, "
        f"ratio {t_wrench / t_obs:.2f}   (target: none; must fit a 1 kHz loop: "
        f"{1e6 * t_wrench:.0f} µs << 1000 µs)"
    )


if __name__ == "__main__":
    start = time.perf_counter()
    part_a()
    part_b()
    part_c()
    print(f"\ntotal {time.perf_counter() - start:.0f} s; machine: 2 cores, shared")
