"""Contact estimation on the Panda in MuJoCo at 1 kHz (issue 7's Targets table).

Run: ``python tests/benchmarks/bench_contact.py`` (needs mujoco; about 2 minutes).

Plant: :class:`ismo.sim.mujoco_plant.MujocoPlant` of the Panda (fingers locked), 0.1 ms
implicitfast steps, joint damping 0.05 N m s/rad and friction loss 0.1 N m that the
observer's model does not have. A computed-torque PD on the Pinocchio model tracks a
slow multi-sine. Pushes of 10-20 N (random directions, 0.5-2 s) act on ``panda_hand``
through ``xfrc_applied``. The observers see only the sampled, quantised q and the
commanded τ. Force estimates come from ``ismo.contact.contact_wrench`` (world axes).

Figures:
    * force RMS: per push, RMS of ‖F̂‖ − ‖F‖ from 50 ms after the start to the end,
      over ‖F‖; the worst push is compared with the target.
    * delay: time from the push start until F̂·F/‖F‖ first reaches ‖F‖/2 (linear
      interpolation between samples); the worst push is compared with the target.
    * false contacts: ``ContactDetector.from_contact_free_run`` (k = 5) calibrated on
      t ∈ [0.5, 10] s of a free-motion run, then run on t ∈ [10, 40] s of it (30 s).
    * noise: RMS of F̂ − (its 0.2 s centred moving mean) over the 30 s of free motion,
      i.e. the random part; "bias" is the RMS of the moving mean (unmodelled friction).

The filter study re-filters the raw injection offline with candidate filters from
``ismo.observers.filters``. The raw injection is the per-sample MEAN of Γ2 u1 + u2 over the
observer's substeps, recovered exactly from its velocity output:
ȳ_k = (x̂2_k − x̂2_{k−1})/dt − M̂⁻¹(q_{k−1})(τ_{k−1} − ĥ(q_{k−1}, x̂2_{k−1})), mapped to
joint torque by M̂(q_k). (Running the observer with τ_f = 1e-9 s instead returns the LAST
substep's injection, which is biased low when substeps > 1; the benchmark prints both.)
"""

from __future__ import annotations

import math
import platform
import sys
import time

import numpy as np
import pinocchio as pin

import ismo
from ismo import IntegralSlidingModeObserver, MomentumObserver, Robot
from ismo.contact import contact_wrench
from ismo.detection import ContactDetector, detection_metrics
from ismo.observers.filters import FirstOrderLowPass, SecondOrderLowPass, filter_samples
from ismo.observers.ismo import DEFAULT_FILTER_TIME_CONSTANT
from ismo.sim.mujoco_plant import MujocoPlant, Push
from ismo.sim.sensors import EncoderQuantization

DT = 1e-3
FRAME = "panda_hand"
Q_HOME = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
FREE_DURATION = 40.0
CALIBRATION = (0.5, 10.0)
SENSORS = {
    "paper encoder 8000x100": EncoderQuantization.paper(),
    "17-bit encoder": EncoderQuantization(counts_per_revolution=2.0**17, gear_ratio=1.0),
    "exact q (info)": None,
}


def reference(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Slow multi-sine around Q_HOME: q_d, q̇_d, q̈_d."""
    amp = np.array([0.3, 0.15, 0.2, 0.2, 0.3, 0.2, 0.4])
    w = 2 * math.pi * np.array([0.11, 0.17, 0.13, 0.19, 0.23, 0.29, 0.31])
    return (
        Q_HOME + amp * np.sin(w * t),
        amp * w * np.cos(w * t),
        -amp * w * w * np.sin(w * t),
    )


def controller(robot: Robot):
    """Computed-torque PD (51) on the observer's (Pinocchio) model, K_P = 100, K_D = 20."""

    def control(t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        qd, vd, ad = reference(t)
        a = ad + 20.0 * (vd - v) + 100.0 * (qd - q)
        return robot.mass_matrix(q) @ a + robot.nonlinear_effects(q, v)

    return control


def make_pushes(rng: np.random.Generator, count: int) -> list[Push]:
    pushes, t = [], 1.0
    for _ in range(count):
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        magnitude = rng.uniform(10.0, 20.0)
        duration = rng.uniform(0.5, 2.0)
        pushes.append(Push(start=t, duration=duration, force=magnitude * direction, frame=FRAME))
        t += duration + rng.uniform(1.0, 1.5)
    return pushes


def moving_mean(x: np.ndarray, width: int) -> np.ndarray:
    kernel = np.ones(width) / width
    return np.stack([np.convolve(x[:, j], kernel, mode="same") for j in range(x.shape[1])], 1)


def force_of(robot: Robot, q: np.ndarray, tau_ext: np.ndarray) -> np.ndarray:
    return contact_wrench(robot, q, tau_ext, FRAME).force


def push_figures(t: np.ndarray, f_hat: np.ndarray, pushes: list[Push]) -> dict[str, np.ndarray]:
    rms, delay = [], []
    for p in pushes:
        mag = float(np.linalg.norm(p.force))
        win = (t >= p.start + 0.05) & (t < p.start + p.duration)
        err = np.linalg.norm(f_hat[win], axis=1) - mag
        rms.append(math.sqrt(float(np.mean(err**2))) / mag)
        seg = (t >= p.start) & (t < p.start + p.duration)
        proj = f_hat[seg] @ (p.force / mag)
        ts = t[seg]
        hit = np.flatnonzero(proj >= 0.5 * mag)
        if hit.size == 0:
            delay.append(math.inf)
            continue
        i = int(hit[0])
        if i == 0:
            delay.append(0.0)
            continue
        frac = (0.5 * mag - proj[i - 1]) / (proj[i] - proj[i - 1])
        delay.append(float(ts[i - 1] + frac * (ts[i] - ts[i - 1]) - p.start))
    return {"rms": np.array(rms), "delay": np.array(delay)}


def noise_figures(f_hat: np.ndarray, t: np.ndarray) -> tuple[float, float]:
    test = t >= CALIBRATION[1]
    mean = moving_mean(f_hat, 201)
    resid = (f_hat - mean)[test]
    return (
        math.sqrt(float(np.mean(np.sum(resid**2, axis=1)))),
        math.sqrt(float(np.mean(np.sum(mean[test] ** 2, axis=1)))),
    )


def false_contacts(t: np.ndarray, tau_hat: np.ndarray) -> tuple[int, ContactDetector]:
    cal = (t >= CALIBRATION[0]) & (t < CALIBRATION[1])
    det = ContactDetector.from_contact_free_run(tau_hat[cal], DT, k=5.0)
    test = t >= CALIBRATION[1]
    return len(det.detect(t[test], tau_hat[test]).intervals), det


def raw_injection(robot: Robot, q: np.ndarray, tau: np.ndarray, v_hat: np.ndarray) -> np.ndarray:
    """M̂(q_k)·ȳ_k, the sample mean of the ISMO's injection, from its velocity estimate."""
    model, data = robot.model, robot.model.createData()
    acc = np.array([pin.aba(model, data, q[k], v_hat[k], tau[k]) for k in range(len(q))])
    y = np.zeros_like(q)
    y[1:] = (v_hat[1:] - v_hat[:-1]) / DT - acc[:-1]
    return np.array([robot.mass_matrix(q[k]) @ y[k] for k in range(len(q))])


def interp_at(delays: np.ndarray, values: np.ndarray, at: float) -> float:
    order = np.argsort(delays)
    d, v = delays[order], values[order]
    if at < d[0] or at > d[-1]:
        return math.nan
    return float(np.interp(at, d, v))


def main() -> int:
    t_start = time.perf_counter()
    robot = Robot.from_example_robot_data(
        "panda", locked_joints=("panda_finger_joint1", "panda_finger_joint2")
    )
    print(
        f"# bench_contact: {platform.machine()}, CPython {platform.python_version()}, "
        f"ismo {ismo.__version__}; 2 cores shared"
    )
    gains = ismo.design_gains(robot, contact_force_bound=30.0, contact_frame=FRAME, dt=DT)
    print(f"gains (design_gains, 30 N at {FRAME}): {gains}")
    plant = MujocoPlant(robot, timestep=1e-4, joint_damping=0.05, friction_loss=0.1)
    rng = np.random.default_rng(0)
    pushes = make_pushes(rng, 8)
    ctrl = controller(robot)
    q0, v0 = reference(0.0)[:2]
    t0 = time.perf_counter()
    free = plant.simulate(ctrl, q0=q0, v0=v0, duration=FREE_DURATION, dt=DT)
    push_end = pushes[-1].start + pushes[-1].duration + 0.5
    pushed = plant.simulate(ctrl, q0=q0, v0=v0, duration=push_end, dt=DT, pushes=pushes)
    sim_time = time.perf_counter() - t0
    print(
        f"MuJoCo runs: {FREE_DURATION:.0f} s free + {push_end:.1f} s with pushes in "
        f"{sim_time:.1f} s wall"
    )
    # Sanity: the true external torque maps back to the applied force.
    f_true = force_of(robot, pushed.q_true, pushed.tau_ext_true)
    print(
        f"wrench map on the true tau_ext: max |F - F_push| = "
        f"{np.abs(f_true - pushed.push_force).max():.2e} N (sanity)"
    )
    intervals = [(p.start, p.start + p.duration) for p in pushes]
    print(
        "pushes: "
        + ", ".join(
            f"{np.linalg.norm(p.force):.1f} N for {p.duration:.2f} s at {p.start:.2f} s"
            for p in pushes
        )
    )

    rows = []  # (case, metric, measured, target, met)
    study: dict[str, dict[str, list[tuple[float, float, float]]]] = {}
    for case, sensor in SENSORS.items():
        q_free = free.q_true if sensor is None else sensor.apply(free.q_true)
        q_push = pushed.q_true if sensor is None else sensor.apply(pushed.q_true)
        info = sensor is None
        obs = IntegralSlidingModeObserver(robot, gains, DT)
        est_free = obs.estimate(q_free, free.tau)
        est_push = obs.estimate(q_push, pushed.tau)
        f_push = force_of(robot, q_push, est_push.tau_ext)
        f_free = force_of(robot, q_free, est_free.tau_ext)
        figs = push_figures(pushed.t, f_push, pushes)
        nfp, det = false_contacts(free.t, est_free.tau_ext)
        rep = det.detect(pushed.t, est_push.tau_ext)
        dm = detection_metrics(intervals, rep.intervals)
        noise, bias = noise_figures(f_free, free.t)
        tag = "info" if info else None
        worst_rms, worst_delay = float(figs["rms"].max()), float(figs["delay"].max())
        rows += [
            (
                case,
                "force-magnitude RMS from 50 ms, worst push",
                f"{100 * worst_rms:.1f}% (mean {100 * figs['rms'].mean():.1f}%)",
                "≤ 10%",
                tag or ("yes" if worst_rms <= 0.10 else "**NO**"),
            ),
            (
                case,
                "delay to half the push, worst push",
                f"{1e3 * worst_delay:.1f} ms (mean {1e3 * figs['delay'].mean():.1f})",
                "≤ 10 ms",
                tag or ("yes" if worst_delay <= 0.010 else "**NO**"),
            ),
            (
                case,
                "false contacts in 30 s free motion (k = 5)",
                f"{nfp}",
                "none",
                tag or ("yes" if nfp == 0 else "**NO**"),
            ),
            (
                case,
                "detector on the push run: worst delay / false positives / missed",
                f"{1e3 * np.nanmax(dm.delays) if dm.missed < len(pushes) else math.inf:.0f} ms"
                f" / {dm.false_positives} / {dm.missed} of {len(pushes)}",
                "—",
                "info",
            ),
            (
                case,
                "free-motion force noise RMS / bias RMS",
                f"{noise:.2f} N / {bias:.2f} N",
                "—",
                "info",
            ),
        ]
        # Delay-noise trade-off: momentum observer sweep and the ISMO filter study.
        raw_free = raw_injection(robot, q_free, free.tau, est_free.velocity)
        raw_push = raw_injection(robot, q_push, pushed.tau, est_push.velocity)
        tiny = IntegralSlidingModeObserver(
            robot, gains, DT, filter_time_constant=1e-9, extraction_filter="first_order"
        )
        last_sub = tiny.estimate(q_push, pushed.tau).tau_ext
        curves: dict[str, list[tuple[float, float, float]]] = {}

        def record(name: str, make, tf=raw_free, tp=raw_push, qf=q_free, qp=q_push, cv=curves):
            ff = force_of(robot, qf, filter_samples(make(), tf))
            fp = force_of(robot, qp, filter_samples(make(), tp))
            fig = push_figures(pushed.t, fp, pushes)
            cv.setdefault(name, []).append(
                (float(fig["delay"].mean()), noise_figures(ff, free.t)[0], float(fig["rms"].max()))
            )

        for tf in (0.5e-3, 1e-3, 2e-3, 3e-3, 5e-3, 10e-3, 20e-3):
            record("ISMO + first-order (25)", lambda tf=tf: FirstOrderLowPass(tf, DT, 7))
            record(
                "ISMO + critically damped 2nd order",
                lambda tf=tf: SecondOrderLowPass.critically_damped(tf / 1.678, DT, 7),
            )
            record(
                "ISMO + Butterworth 2nd order",
                lambda tf=tf: SecondOrderLowPass.butterworth(0.1 / tf * 0.9, DT, 7),
            )
        for gain in (25.0, 50.0, 100.0, 200.0, 400.0, 800.0):
            mo = MomentumObserver(robot, DT, gains=gain)
            ff = force_of(robot, q_free, mo.estimate(q_free, free.tau).tau_ext)
            fp = force_of(robot, q_push, mo.estimate(q_push, pushed.tau).tau_ext)
            fig = push_figures(pushed.t, fp, pushes)
            curves.setdefault("momentum observer", []).append(
                (float(fig["delay"].mean()), noise_figures(ff, free.t)[0], float(fig["rms"].max()))
            )

        # The observer's own default filter, offline: the study's signal is the right one
        # if this reproduces the observer's output.
        def default_filter() -> SecondOrderLowPass:
            return SecondOrderLowPass(
                1.0 / DEFAULT_FILTER_TIME_CONSTANT, DT, 7, damping_ratio=math.sqrt(0.5)
            )

        check = force_of(robot, q_push, filter_samples(default_filter(), raw_push))
        bad = force_of(robot, q_push, filter_samples(default_filter(), last_sub))
        rows.append(
            (
                case,
                "offline default filter (Butterworth, τ 2.5 ms) on the sample-mean injection "
                "vs the observer's",
                f"RMS ΔF {np.sqrt(np.mean(np.sum((check - f_push) ** 2, 1))):.3f} N",
                "—",
                "check",
            )
        )
        rows.append(
            (
                case,
                "same on the τ_f = 1e-9 output (last substep's injection)",
                f"RMS ΔF {np.sqrt(np.mean(np.sum((bad - f_push) ** 2, 1))):.3f} N",
                "—",
                "check",
            )
        )
        study[case] = curves

    print("\n| sensors | metric | measured | target | met |\n|---|---|---|---|---|")
    for r in rows:
        print("| " + " | ".join(r) + " |")
    for case, curves in study.items():
        print(
            f"\n### delay vs noise, {case}: (mean delay [ms], free-motion noise RMS [N], "
            "worst force RMS [%])"
        )
        for name, pts in curves.items():
            print(
                f"- {name}: "
                + "; ".join(f"({1e3 * d:.1f}, {n:.2f}, {100 * r:.0f}%)" for d, n, r in pts)
            )
        ref = np.array(curves["ISMO + first-order (25)"])
        print("  noise at equal delay, relative to the first-order filter (25):")
        for at in (2e-3, 4e-3, 8e-3):
            base = interp_at(ref[:, 0], ref[:, 1], at)
            parts = []
            for name, pts in curves.items():
                arr = np.array(pts)
                val = interp_at(arr[:, 0], arr[:, 1], at)
                parts.append(
                    f"{name} {val:.2f} N ({val / base:.2f}×)"
                    if math.isfinite(val)
                    else f"{name} out of range"
                )
            print(f"  - at {1e3 * at:.0f} ms: " + "; ".join(parts))
    print(f"\ntotal run time {time.perf_counter() - t_start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
