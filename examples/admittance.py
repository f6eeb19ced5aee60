"""Force-sensorless admittance control (57) with the ISMO in the loop (Section V.C).

The reference q_r obeys (57), q̇_r = q̇_d + K_d⁻¹(K_p(q_d − q_r) + d̂_ext), with
K_p = K_d = 50 I, and the computed-torque inner loop tracks q_r with the observer's
velocity estimate (``ismo.sim.control.AdmittanceController``). The robot holds a fixed
configuration; a force pushes its end effector for a while. The example shows, on the
paper's 3-DOF arm and on the Panda:

1. what (57) promises: the reference q_r yields to the estimated push, d̂_ext = K_p z +
   K_d ż with z = q_r − q_d (against the same law driven by the true push), and returns
   when the push ends; the contact torque against the displacement z. The robot's own q
   adds the inner loop's tracking error q − q_r, which the push drives as well
   (M⁻¹ d_ext / K_P in steady state; on the light paper arm it is larger than z, and of
   the opposite sign on joint 1), so it is reported separately;
2. where the loop goes unstable as K_d shrinks, as the paper warns: d̂_ext lags d_ext
   (filter (25), boundary layers (50)), and K_d⁻¹ is the gain from d̂_ext to the reference
   velocity. The sweep halves K_d from 50 and then bisects (geometrically) the last
   stable / first unstable pair.

A run counts as unstable if the plant or observer diverges, if d̂_ext departs from the true
push by more than half its size in the settled part of the push, or if the robot does
not come back to within half its peak deflection after the push.

Usage:
    python examples/admittance.py [--out DIR] [--duration S] [--no-plot]
        [--robot paper_arm|panda|both] [--kd-values 50 20 ...] [--bisect N] [--gains FILE]
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

import ismo
from ismo.contact import joint_torque_from_wrench
from ismo.sim.control import (
    AdmittanceController,
    AdmittanceResult,
    AdmittanceSettings,
    constant_reference,
)
from ismo.sim.control import simulate_admittance as _simulate
from ismo.sim.scenarios import PANDA_Q_HOME

DT = 1e-3
DEFAULT_KD_SWEEP = (50.0, 25.0, 12.0, 6.0, 3.0, 1.5, 0.75, 0.4, 0.2)


@dataclass(frozen=True)
class Case:
    """One robot of the demonstration.

    Attributes:
        name: label.
        robot: the model (plant, controller and observer share it).
        gains: ISMO gains.
        q0: the held configuration [rad].
        frame: the frame that is pushed.
        force: the world force of the push [N].
    """

    name: str
    robot: ismo.Robot
    gains: ismo.ISMOGains
    q0: np.ndarray
    frame: str
    force: np.ndarray


def paper_arm_case() -> Case:
    """The 3-DOF arm with Table V gains, pushed at the wrist in its plane by 14 N."""
    return Case(
        "paper_arm",
        ismo.Robot.paper_arm(),
        ismo.ISMOGains.paper(),
        np.array([0.5, 0.8, 0.2]),
        "link3",
        np.array([-10.0, -10.0, 0.0]),
    )


def panda_case(gains_file: Path | None = None) -> Case:
    """The Panda (fingers locked) with design_gains, pushed down at the hand by 15 N.

    ``gains_file`` loads saved gains (``ismo.io.config.load_gains``) instead of designing them.
    """
    robot = ismo.Robot.from_example_robot_data(
        "panda", locked_joints=("panda_finger_joint1", "panda_finger_joint2")
    )
    if gains_file is not None:
        from ismo.io.config import load_gains

        return Case(
            "panda",
            robot,
            load_gains(gains_file),
            PANDA_Q_HOME.copy(),
            "panda_hand",
            np.array([0, 0, -15.0]),
        )
    try:
        from ismo.design.rule import design_gains

        gains = design_gains(robot, contact_force_bound=30.0, contact_frame="panda_hand", dt=DT)
    except ImportError:
        print("ismo.design.rule is not available: falling back to the Table V gains.")
        gains = ismo.ISMOGains.paper()
    return Case("panda", robot, gains, PANDA_Q_HOME.copy(), "panda_hand", np.array([0, 0, -15.0]))


def push_window(duration: float) -> tuple[float, float]:
    """(onset, end) [s] of the push for a run of ``duration`` seconds."""
    onset = min(1.0, 0.2 * duration)
    return onset, onset + min(1.5, 0.35 * duration)


def run_case(
    case: Case, kd: float, duration: float, window: tuple[float, float], substeps: int
) -> AdmittanceResult:
    """One closed-loop run with K_p = 50 I and K_d = kd I."""
    t_on, t_off = window
    wrench = np.r_[case.force, 0.0, 0.0, 0.0]

    def push(t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        if t_on < t <= t_off:
            return joint_torque_from_wrench(case.robot, q, wrench, case.frame)
        return np.zeros(case.robot.nv)

    observer = ismo.IntegralSlidingModeObserver(case.robot, case.gains, DT)
    return _simulate(
        case.robot,
        observer,
        AdmittanceSettings(kp=50.0, kd=kd),
        constant_reference(case.q0),
        push=push,
        duration=duration,
        dt=DT,
        substeps=substeps,
    )


def frame_position(robot: ismo.Robot, q: np.ndarray, frame: str) -> np.ndarray:
    """World position of ``frame`` at each row of q [m], shape (N, 3)."""
    model = robot.model
    data = model.createData()
    fid = model.getFrameId(frame)
    out = np.empty((q.shape[0], 3))
    for k in range(q.shape[0]):
        pin.framesForwardKinematics(model, data, robot.to_pinocchio(q[k]))
        out[k] = data.oMf[fid].translation
    return out


def ideal_reference(case: Case, res: AdmittanceResult, kd: float = 50.0) -> np.ndarray:
    """q_r that (57) gives when driven by the true push d_ext instead of d̂_ext [rad].

    The same controller (``AdmittanceController``, K_p = 50 I, K_d = ``kd`` I) is stepped
    along the run with d_ext in place of the estimate, so its reference is what (57)
    promises with a perfect force sensor.
    """
    ctrl = AdmittanceController(case.robot, AdmittanceSettings(kp=50.0, kd=kd), res.dt)
    ref = constant_reference(case.q0)
    out = np.empty_like(res.q_r)
    for k in range(len(res.t)):
        ctrl.step(res.t[k], res.q[k], res.velocity_hat[k], res.tau_ext[k], ref(res.t[k]))
        out[k] = ctrl.q_r
    return out


def yield_figures(
    case: Case, res: AdmittanceResult, window: tuple[float, float]
) -> dict[str, float]:
    """How the reference (57) and the robot yield to the push and return.

    The reference's deflection z = q_r − q_d is what (57) shapes from d̂_ext; the robot's
    q − q_d adds the inner loop's tracking error q − q_r, which the push drives too
    (M⁻¹ d_ext / K_P in steady state), so both are reported.
    """
    k_end = min(int(round(window[1] / DT)), len(res.t) - 1)
    rows = np.array([0, k_end, len(res.t) - 1])
    pos = frame_position(case.robot, res.q[rows], case.frame)
    ref = frame_position(case.robot, res.q_r[rows], case.frame)
    direction = case.force / np.linalg.norm(case.force)
    along = (pos[1] - pos[0]) @ direction
    ref_along = (ref[1] - ref[0]) @ direction
    z = res.q_r - res.q_d
    z_ideal = ideal_reference(case, res) - res.q_d
    on = (res.t > window[0]) & (res.t <= window[1])
    loaded = np.abs(res.tau_ext_hat[k_end]) > 0.05 * np.abs(res.tau_ext_hat[k_end]).max()
    return {
        "reference_deflection_at_push_end_rad": float(np.abs(z[k_end]).max()),
        "reference_deflection_at_end_rad": float(np.abs(z[-1]).max()),
        "reference_hand_motion_along_push_mm": 1e3 * float(ref_along),
        "reference_vs_ideal_57_pct": 100.0
        * float(np.abs(z - z_ideal).max() / np.abs(z_ideal).max()),
        "reference_along_estimate_fraction": float(
            np.mean(np.sign(z[k_end][loaded]) == np.sign(res.tau_ext_hat[k_end][loaded]))
        ),
        "tracking_error_max_rad": float(np.abs(res.q - res.q_r)[on].max()),
        "joint_deflection_at_push_end_rad": float(np.abs(res.q[k_end] - case.q0).max()),
        "joint_deflection_at_end_rad": float(np.abs(res.q[-1] - case.q0).max()),
        "hand_motion_along_push_mm": 1e3 * float(along),
        "hand_offset_at_end_mm": 1e3 * float(np.linalg.norm(pos[2] - pos[0])),
        "compliance_mm_per_N": 1e3 * float(along) / float(np.linalg.norm(case.force)),
    }


def is_stable(
    case: Case, kd: float, duration: float, window: tuple[float, float], substeps: int
) -> tuple[bool, str]:
    """Classify one K_d (see the module docstring); return (stable, reason)."""
    try:
        res = run_case(case, kd, duration, window, substeps)
    except ismo.ObserverDivergedError as exc:
        return False, f"diverged at t = {exc.step * DT:.3f} s"
    t_on, t_off = window
    settled = (res.t > t_on + 0.5 * (t_off - t_on)) & (res.t <= t_off)
    push = np.abs(res.tau_ext[settled]).max()
    err = np.abs(res.tau_ext_hat[settled] - res.tau_ext[settled]).max()
    if not err < 0.5 * push:
        return False, f"estimate error {err:.3g} N m > half the push ({push:.3g} N m)"
    dev = np.abs(res.q - case.q0).max(axis=1)
    peak = dev[res.t <= t_off].max()
    if not dev[-1] < 0.5 * peak:
        return False, f"did not return: {dev[-1]:.3g} rad left of a {peak:.3g} rad peak"
    return True, f"estimate error {err:.3g} N m, returned to {dev[-1]:.2g} rad"


def sweep_kd(
    case: Case,
    kd_values: Sequence[float],
    duration: float,
    substeps: int,
    bisect: int,
) -> tuple[list[tuple[float, bool, str]], float | None, float | None]:
    """Sweep K_d downward; return the rows and the (last stable, first unstable) K_d."""
    window = (0.2, 0.2 + min(1.0, 0.5 * duration))
    length = window[1] + min(1.0, 0.5 * duration)
    rows: list[tuple[float, bool, str]] = []
    stable_kd: float | None = None
    unstable_kd: float | None = None
    for kd in sorted(kd_values, reverse=True):
        ok, why = is_stable(case, kd, length, window, substeps)
        rows.append((kd, ok, why))
        print(f"  [{case.name}] K_d = {kd:8.4g}: {'stable  ' if ok else 'UNSTABLE'}  {why}")
        if ok:
            stable_kd = kd
        else:
            unstable_kd = kd
            break
    if stable_kd is not None and unstable_kd is not None:
        for _ in range(bisect):
            kd = math.sqrt(stable_kd * unstable_kd)
            ok, why = is_stable(case, kd, length, window, substeps)
            rows.append((kd, ok, why))
            print(f"  [{case.name}] K_d = {kd:8.4g}: {'stable  ' if ok else 'UNSTABLE'}  {why}")
            if ok:
                stable_kd = kd
            else:
                unstable_kd = kd
    return rows, stable_kd, unstable_kd


def plot_case(case: Case, res: AdmittanceResult, window: tuple[float, float], out: Path) -> Path:
    """Per joint: the reference (57) yielding and returning, force against displacement.

    Column (a): q_d, q_r from (57) with d̂_ext, q_r that (57) gives with the true push,
    and the robot's q (which adds the inner loop's tracking error). Column (b): the
    external torque against the reference's deflection q_r − q_d, with the static
    stiffness line d = K_p (q_r − q_d) of (57); the loop around it is the damping K_d.
    Column (c): d_ext and d̂_ext against time.
    """
    from ismo.plotting import _pyplot, fit_y_limits

    plt = _pyplot()
    n = case.robot.nv
    fig, axes = plt.subplots(n, 3, figsize=(14, 2.0 * n + 1.2), squeeze=False, layout="constrained")
    ideal = ideal_reference(case, res)
    kp = 50.0
    for i in range(n):
        ax = axes[i, 0]
        curves = [
            (res.q_d[:, i], "k", ":", "q_d"),
            (ideal[:, i], "0.6", "-", "q_r of (57) with the true push"),
            (res.q_r[:, i], "C1", "--", "q_r of (57) with d̂_ext"),
            (res.q[:, i], "C0", "-", "q (robot: q_r + tracking error)"),
        ]
        for y, colour, style, label in curves:
            ax.plot(res.t, y, style, color=colour, lw=1.6 if colour == "0.6" else 1.0, label=label)
        fit_y_limits(ax, res.t, [(y, c) for y, c, _, _ in curves])
        ax.axvspan(*window, color="0.93", zorder=0)
        ax.set_ylabel(f"{case.robot.joint_names[i]}\nposition [rad]", fontsize=8)
        ax = axes[i, 1]
        z = res.q_r[:, i] - res.q_d[:, i]
        ax.plot(z, res.tau_ext_hat[:, i], "C3", lw=1.0, label="d̂_ext against q_r − q_d")
        z_ideal = ideal[:, i] - res.q_d[:, i]
        ax.plot(z_ideal, res.tau_ext[:, i], "k:", lw=1.0, label="d_ext, (57) with the true push")
        span = np.array([min(z.min(), z_ideal.min(), 0.0), max(z.max(), z_ideal.max(), 0.0)])
        ax.plot(span, kp * span, "0.5", lw=0.8, label="K_p (q_r − q_d): static (57)")
        ax.set_ylabel("torque [N m]", fontsize=8)
        ax = axes[i, 2]
        ax.plot(res.t, res.tau_ext_hat[:, i], "C3--", lw=1, label="d̂_ext (in the loop)")
        ax.plot(res.t, res.tau_ext[:, i], "k", lw=1.2, label="d_ext (push)", zorder=3)
        fit_y_limits(ax, res.t, [(res.tau_ext_hat[:, i], "C3"), (res.tau_ext[:, i], "k")])
        ax.set_ylabel("torque [N m]", fontsize=8)
        for ax in axes[i]:
            ax.grid(True, alpha=0.3)
    axes[0, 0].set_title("(a) reference (57) yields and returns")
    axes[0, 1].set_title("(b) torque against the reference's deflection")
    axes[0, 2].set_title("(c) push and its estimate")
    axes[-1, 0].set_xlabel("t [s]")
    axes[-1, 1].set_xlabel("q_r − q_d [rad]")
    axes[-1, 2].set_xlabel("t [s]")
    handles: dict[str, Any] = {}
    for ax in axes[0]:
        for line in ax.get_lines():
            if not line.get_label().startswith("_"):
                handles.setdefault(line.get_label(), line)
    fig.legend(
        list(handles.values()), list(handles), loc="outside lower center", ncols=4, fontsize=8
    )
    fig.suptitle(
        f"{case.name}: sensorless admittance (57), K_p = K_d = 50 I, push "
        f"{np.linalg.norm(case.force):.0f} N at {case.frame} on {window[0]:g}–{window[1]:g} s"
    )
    path = out / f"admittance_{case.name}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the demonstration and the K_d sweep; print and return the figures."""
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/admittance"), help="output dir")
    parser.add_argument("--duration", type=float, default=6.0, help="demo run length [s]")
    parser.add_argument("--substeps", type=int, default=2, help="RK4 steps per sample")
    parser.add_argument("--no-plot", action="store_true", help="skip the figures")
    parser.add_argument("--robot", choices=("paper_arm", "panda", "both"), default="both")
    parser.add_argument(
        "--kd-values", type=float, nargs="+", default=list(DEFAULT_KD_SWEEP), help="K_d sweep"
    )
    parser.add_argument("--bisect", type=int, default=3, help="bisection steps of the limit")
    parser.add_argument(
        "--gains", type=Path, default=None, help="Panda TOML gains file instead of design_gains"
    )
    args = parser.parse_args(argv)

    cases = []
    if args.robot in ("paper_arm", "both"):
        cases.append(paper_arm_case())
    if args.robot in ("panda", "both"):
        cases.append(panda_case(args.gains))
    window = push_window(args.duration)
    summary: dict[str, Any] = {}
    for case in cases:
        print(
            f"== {case.name}: push {np.linalg.norm(case.force):.1f} N at {case.frame} "
            f"from {window[0]:.2f} s to {window[1]:.2f} s, K_p = K_d = 50 I"
        )
        res = run_case(case, 50.0, args.duration, window, args.substeps)
        figs = yield_figures(case, res, window)
        for key, val in figs.items():
            print(f"  {key:36s} {val:10.4g}")
        print(f"== {case.name}: K_d sweep (K_p = 50 I)")
        rows, ok_kd, bad_kd = sweep_kd(
            case, args.kd_values, args.duration, args.substeps, args.bisect
        )
        if bad_kd is None:
            print(f"  [{case.name}] stable down to K_d = {ok_kd} (the smallest value tried)")
        else:
            print(
                f"  [{case.name}] stability limit: stable at K_d = {ok_kd}, unstable at "
                f"K_d = {bad_kd:.4g}"
            )
        entry: dict[str, Any] = {
            "yield": figs,
            "sweep": rows,
            "last_stable_kd": ok_kd,
            "first_unstable_kd": bad_kd,
            "result": res,
        }
        if not args.no_plot:
            args.out.mkdir(parents=True, exist_ok=True)
            entry["figure"] = plot_case(case, res, window, args.out)
            print(f"  figure: {entry['figure']}")
        summary[case.name] = entry
    return summary


if __name__ == "__main__":
    main()
