"""Contact-force estimation on the Franka Panda with the ISMO (like Section V.B of the paper).

The Panda from example-robot-data (fingers locked) tracks a joint trajectory with the
computed-torque PD (51). Several pushes of 10–20 N, each 0.5–2 s long, act on the
``panda_hand`` frame; the plant sees them as the joint torque Jᵀ(q) F (the paper's
τ_m = Jᵀ T F_m). The ISMO sees only the quantised joint positions (the paper's encoders,
7.85 µrad) and the commanded torque. Its d̂_ext is mapped back to a wrench with
:func:`ismo.contact.contact_wrench`, and :class:`ismo.detection.ContactDetector`, with
thresholds from the contact-free start of the run, flags the contacts.

Gains come from ``ismo.design.rule.design_gains(robot, contact_force_bound=30.0,
contact_frame="panda_hand", dt=1e-3)``, not from Table V (which is for the 3-DOF arm).

Filter. The paper's encoder quantisation reaches d̂_ext differentiated twice; the
extraction filter trades it against delay. The force error per filter, and with the
library's default (disturbance feedback, critically damped, τ = 1.5 ms), is the Panda
table of docs/theory.md (``tests/benchmarks/bench_docs.py`` runs this script for it).
``--extraction-filter first_order`` shows the paper's filter (25) for comparison,
``--encoder none`` the noise-free case.

Usage:
    python examples/panda.py [--out DIR] [--duration S] [--no-plot] [--substeps N]
        [--filter-tau S] [--extraction-filter KIND] [--encoder paper|17bit|none]
        [--gains FILE.toml]
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

import numpy as np

import ismo
from ismo.contact import contact_wrench, joint_torque_from_wrench
from ismo.detection import ContactDetector, detection_metrics
from ismo.observers.ismo import DEFAULT_EXTRACTION_FILTER, DEFAULT_FILTER_TIME_CONSTANT
from ismo.sim.scenarios import PANDA_K_POS, PANDA_Q_HOME, computed_torque_pd
from ismo.sim.sensors import EncoderQuantization, measure

FRAME = "panda_hand"
DT = 1e-3
#: (onset [s], length [s], world force [N]) of each push on the hand.
PUSHES: tuple[tuple[float, float, tuple[float, float, float]], ...] = (
    (0.6, 0.5, (0.0, 0.0, -15.0)),
    (1.6, 1.0, (12.0, 0.0, 0.0)),
    (3.2, 2.0, (0.0, 10.0, -8.0)),
    (5.6, 0.8, (-10.0, -10.0, 10.0)),
)
#: Contact-free time at the start used to set the detector thresholds [s].
CALIBRATION = (0.1, 0.55)


def load_panda() -> ismo.Robot:
    """The Panda arm with both finger joints locked (7 DOF)."""
    return ismo.Robot.from_example_robot_data(
        "panda", locked_joints=("panda_finger_joint1", "panda_finger_joint2")
    )


def panda_gains(
    robot: ismo.Robot, dt: float, path: Path | None = None
) -> tuple[ismo.ISMOGains, str]:
    """Gains from design_gains for a 30 N contact at the hand, or Table V if unavailable.

    ``path`` loads saved gains instead (``ismo.io.config.load_gains``), e.g. to skip the
    design's bound computation in quick runs.
    """
    if path is not None:
        from ismo.io.config import load_gains

        return load_gains(path), f"loaded from {path}"
    try:
        from ismo.design.rule import design_gains
    except ImportError:
        print("ismo.design.rule is not available: falling back to the Table V gains (3-DOF arm).")
        return ismo.ISMOGains.paper(), "Table V (fallback)"
    gains = design_gains(robot, contact_force_bound=30.0, contact_frame=FRAME, dt=dt)
    return gains, "design_gains(contact_force_bound=30 N at panda_hand)"


def reference(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """q_d(t) = q_home + k_pos (1 − cos(π/4 t)) and its derivatives [rad, rad/s, rad/s²].

    It starts at rest, so the observer's x̂2(0) = 0 is exact and there is no start-up
    transient in d̂_ext.
    """
    w = 0.25 * math.pi
    return (
        PANDA_Q_HOME + (1.0 - math.cos(w * t)) * PANDA_K_POS,
        w * math.sin(w * t) * PANDA_K_POS,
        w * w * math.cos(w * t) * PANDA_K_POS,
    )


def applied_wrench(t: float) -> np.ndarray:
    """World wrench [N, N m] on the hand at time t (pushes are pure forces)."""
    w = np.zeros(6)
    for t_on, length, force in PUSHES:
        if t_on < t <= t_on + length:
            w[:3] += force
    return w


def push_intervals(duration: float) -> list[tuple[float, float]]:
    """Push intervals that start inside the run [s]."""
    return [(t0, min(t0 + n, duration)) for t0, n, _ in PUSHES if t0 < duration]


#: Encoder models: the paper's (8000 counts per motor revolution, 1:100 gear), a 17-bit
#: joint encoder, or exact positions.
ENCODERS = ("paper", "17bit", "none")


def encoder(kind: str) -> EncoderQuantization | None:
    """The position quantisation of ``kind`` (see ENCODERS)."""
    if kind == "paper":
        return EncoderQuantization.paper()
    if kind == "17bit":
        return EncoderQuantization(counts_per_revolution=2**17, gear_ratio=1.0)
    return None


def run(
    duration: float,
    substeps: int,
    filter_tau: float,
    encoder_kind: str,
    gains_file: Path | None = None,
    extraction_filter: str = DEFAULT_EXTRACTION_FILTER,
    delay: float | None = None,
    disturbance_feedback: bool = True,
) -> dict[str, Any]:
    """Simulate, estimate, map to a wrench and detect contacts; return all arrays.

    ``delay`` [s], when given, sets the extraction filter and τ instead (``delay=``).
    ``disturbance_feedback=False`` runs the filter as extraction alone (the ISMO's
    ``disturbance_feedback``; docs/theory.md, "Extraction filter").
    """
    robot = load_panda()
    gains, source = panda_gains(robot, DT, gains_file)

    def disturbance(t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        w = applied_wrench(t)
        if not w.any():
            return np.zeros(robot.nv)
        return joint_torque_from_wrench(robot, q, w, FRAME)

    qd0, vd0, _ = reference(0.0)
    sim = ismo.simulate(
        robot,
        computed_torque_pd(robot, reference, 100.0, 20.0),
        q0=qd0,
        v0=vd0,
        duration=duration,
        dt=DT,
        disturbance=disturbance,
        substeps=substeps,
    )
    quant = encoder(encoder_kind)
    q_meas = sim.q if quant is None else measure(sim.q, quant)
    if delay is None:
        observer = ismo.IntegralSlidingModeObserver(
            robot,
            gains,
            DT,
            filter_time_constant=filter_tau,
            extraction_filter=extraction_filter,
            disturbance_feedback=disturbance_feedback,
        )
    else:
        observer = ismo.IntegralSlidingModeObserver(
            robot, gains, DT, delay=delay, disturbance_feedback=disturbance_feedback
        )
    est = observer.estimate(q_meas, sim.tau)
    wrench_hat = contact_wrench(robot, sim.q, est.tau_ext, FRAME)
    wrench_true = np.array([applied_wrench(t) for t in sim.t])
    c0, c1 = CALIBRATION
    n_cal = int(round(min(c1, duration) / DT))
    detector = ContactDetector.from_contact_free_run(
        est.tau_ext[:n_cal], DT, k=5.0, skip=c0, floor=0.05
    )
    report = detector.detect(est.t, est.tau_ext, valid=est.valid)
    return {
        "robot": robot,
        "gains": gains,
        "gains_source": source,
        "sim": sim,
        "est": est,
        "wrench_hat": wrench_hat,
        "wrench_true": wrench_true,
        "detector": detector,
        "report": report,
        "intervals": push_intervals(duration),
    }


def push_metrics(
    t: np.ndarray, f_hat: np.ndarray, intervals: list[tuple[float, float]], magnitudes: list[float]
) -> list[dict[str, float]]:
    """Per push: RMS of the force-magnitude error from 50 ms in [% of push], delay to 50 %."""
    out = []
    for (a, b), mag in zip(intervals, magnitudes, strict=False):
        win = (t >= a + 0.05) & (t <= b)
        rms = float(np.sqrt(np.mean((f_hat[win] - mag) ** 2))) if win.any() else math.nan
        after = np.flatnonzero((t > a) & (f_hat >= 0.5 * mag))
        delay = float(t[after[0]] - a) if after.size else math.nan
        out.append(
            {"onset_s": a, "force_N": mag, "rms_pct": 100 * rms / mag, "delay_ms": 1e3 * delay}
        )
    return out


def plot(data: dict[str, Any], out: Path, joints: list[int] | None = None) -> list[Path]:
    """Joint torques against the truth, and the estimated wrench against the applied one."""
    from ismo.plotting import _pyplot, fit_y_limits, plot_estimates

    sim, est = data["sim"], data["est"]
    paths = [
        plot_estimates(
            est,
            out / "panda_joint_torques.png",
            tau_ext_true=sim.tau_ext,
            velocity_true=sim.velocity,
            title="Panda: ISMO d̂_ext vs true Jᵀ F",
            joints=joints,
        )
    ]
    plt = _pyplot()
    fig, axes = plt.subplots(4, 1, figsize=(9, 9.5), sharex=True, layout="constrained")
    w_hat, w_true = data["wrench_hat"].wrench, data["wrench_true"]
    for i, name in enumerate(("f_x", "f_y", "f_z")):
        axes[i].plot(sim.t, w_hat[:, i], "C0", lw=1, label="estimated")
        axes[i].plot(sim.t, w_true[:, i], "k", lw=1.5, label="applied", zorder=3)
        fit_y_limits(axes[i], sim.t, [(w_hat[:, i], "C0"), (w_true[:, i], "k")])
        axes[i].set_ylabel(f"{name} [N]")
    f_true = np.linalg.norm(w_true[:, :3], axis=1)
    f_hat = data["wrench_hat"].force_norm
    axes[3].plot(sim.t, f_hat, "C0", lw=1, label="estimated")
    axes[3].plot(sim.t, f_true, "k", lw=1.5, label="applied", zorder=3)
    fit_y_limits(axes[3], sim.t, [(f_hat, "C0"), (f_true, "k")])
    active = data["report"].active
    axes[3].fill_between(
        sim.t, 0, axes[3].get_ylim()[1] * active, color="C1", alpha=0.2, label="detected"
    )
    axes[3].set_ylabel("|f| [N]")
    axes[3].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    handles, labels = axes[3].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=3)
    fig.suptitle("Panda: wrench at panda_hand (world axes) from d̂_ext")
    path = out / "panda_wrench.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    paths.append(path)
    return paths


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the example; print and return the per-push and detection metrics."""
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/panda"), help="output dir")
    parser.add_argument("--duration", type=float, default=7.0, help="run length [s]")
    parser.add_argument("--substeps", type=int, default=5, help="RK4 steps per sample")
    parser.add_argument(
        "--filter-tau",
        type=float,
        default=DEFAULT_FILTER_TIME_CONSTANT,
        help="time constant of the extraction filter [s]",
    )
    parser.add_argument(
        "--extraction-filter",
        choices=("first_order", "butterworth", "critically_damped"),
        default=DEFAULT_EXTRACTION_FILTER,
        help="extraction filter (first_order is the paper's (25))",
    )
    parser.add_argument(
        "--delay",
        type=float,
        default=None,
        help="delay of the estimate to half of a step [s]; sets the filter and τ instead "
        "(longer: less noise, see the README)",
    )
    parser.add_argument("--encoder", choices=ENCODERS, default="paper", help="position sensor")
    parser.add_argument(
        "--gains", type=Path, default=None, help="TOML gains file instead of design_gains"
    )
    parser.add_argument(
        "--plot-joints", type=int, nargs="+", default=None, help="joints to draw (default all)"
    )
    parser.add_argument("--no-plot", action="store_true", help="skip the figures")
    args = parser.parse_args(argv)

    data = run(
        args.duration,
        args.substeps,
        args.filter_tau,
        args.encoder,
        args.gains,
        args.extraction_filter,
        args.delay,
    )
    setting = (
        f"extraction filter: {args.extraction_filter}, τ = {1e3 * args.filter_tau:g} ms"
        if args.delay is None
        else f"delay {1e3 * args.delay:g} ms"
    )
    print(f"encoder: {args.encoder}; {setting}")
    print(f"gains: {data['gains_source']}")
    print(f"  {data['gains']}")
    intervals = data["intervals"]
    mags = [float(np.linalg.norm(f)) for t0, _, f in PUSHES if t0 < args.duration]
    metrics = push_metrics(data["sim"].t, data["wrench_hat"].force_norm, intervals, mags)
    print("push  onset[s]  |F|[N]  RMS err from +50 ms [% of push]  delay to 50 % [ms]")
    for i, m in enumerate(metrics):
        print(
            f"{i:4d}  {m['onset_s']:8.2f}  {m['force_N']:6.1f}  {m['rms_pct']:32.2f}  "
            f"{m['delay_ms']:18.1f}"
        )
    report = data["report"]
    det = detection_metrics(intervals, report.intervals, tolerance=0.1)
    thr = data["detector"].settings.thresholds
    print(f"detector thresholds [N m]: {np.array2string(thr, precision=3)}")
    print(
        f"detected {len(report.intervals)} contact(s); delays [ms]: "
        f"{np.array2string(1e3 * det.delays, precision=1)}; false positives: "
        f"{det.false_positives}; missed: {det.missed}"
    )
    print(f"min sigma_min(J) over the run: {data['wrench_hat'].sigma_min.min():.3f}")
    summary = {"pushes": metrics, "detection": det, "figures": []}
    if not args.no_plot:
        args.out.mkdir(parents=True, exist_ok=True)
        summary["figures"] = plot(data, args.out, args.plot_joints)
        for p in summary["figures"]:
            print(f"figure: {p}")
    return summary


if __name__ == "__main__":
    main()
