"""The ``ismo`` command line: reproduce the paper, estimate from a log, design gains, bounds.

Commands::

    ismo reproduce paper [--out DIR]
    ismo estimate ROBOT --log FILE [LOG LAYOUT] [--out FILE] [--plot FIGURE]
                  [--observer NAME] [--gains FILE.toml|paper] [--repair-timestamps]
                  [--allow-gaps] [--time-from-velocity] [--no-unit-check]
    ismo design-gains ROBOT (--disturbance-bound NM | --box NM ... | --polytope FILE)
                  [--contact-force-bound N --contact-frame FRAME] --dt S [--out FILE.toml]
    ismo bounds ROBOT
    ismo identify --robot NAME | --urdf FILE [--remove-subtree LINK] --log FILE
                  [log-format options] --out model.urdf [--friction-out friction.toml]
                  [--report report.md] [--plot fig.png] [--validation time|T0,T1|none]
    ismo excite --robot NAME | --urdf FILE --out trajectory.csv [--duration S]

    ROBOT:      (--urdf FILE | --robot NAME) [--locked-joint NAME ...]
                [--remove-subtree LINK ...] [--payload MASS --payload-frame FRAME
                [--payload-com X Y Z] [--payload-inertia I ...]]
    LOG LAYOUT: [--preset franka|gaz | --log-format FILE.toml] [--time-column NAME]
                [--time-unit s|ms|us|ns] [--q-column P] [--tau-column P] [--v-column P]
                [--reference-column P] [--q-scale X] ... [--delimiter D]

The option groups ROBOT and LOG LAYOUT are built by :func:`add_robot_options` and
:func:`add_log_options` and read back by :func:`robot_from_args`,
:func:`log_format_from_args` and :func:`read_log_from_args`, for other commands to reuse.

Every command that takes a robot takes ``--friction friction.toml`` (written by
``ismo identify --friction-out``) to give the model that friction.

Exit codes: 0 on success, 2 on bad usage (argparse), 1 on a failure, with a one-line reason
on stderr and no traceback for an error of the user's (any :class:`ismo.IsmoError` or
``OSError``). Cheap arguments (output paths, the observer and its options, the gains
file, the robot options, the log layout) are checked before the log is read, so a typo
writes nothing and costs nothing; an output equal to the log is refused. Run it as
``ismo ...`` or ``python -m ismo ...``.

``ismo estimate`` without ``--gains`` runs the ISMO with the robot's default gains
(:func:`ismo.io.gain_cache.default_gains`, after the log is read, since they depend on
its dt): Table V on the paper arm, otherwise gains designed for the robot and dt for a
20 N contact force at its tool frame, designed once and cached on disk; one line says
which. ``--gains paper`` asks for Table V on any robot. Other observers never design.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import math
import os
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ismo.errors import (
    InvalidParameterError,
    IsmoError,
    LogFormatError,
    MissingDependencyError,
)
from ismo.io.output import OutputPlan, add_force_option, atomic_path
from ismo.observers.ismo import (
    DEFAULT_EXTRACTION_FILTER,
    DEFAULT_FILTER_TIME_CONSTANT,
    ISMOSettings,
)

if TYPE_CHECKING:
    from ismo.io.formats import LogFormat
    from ismo.io.logs import Log
    from ismo.model.robot import Robot
    from ismo.observers.base import Observer, ObserverResult

__all__ = [
    "add_log_options",
    "add_robot_options",
    "build_parser",
    "check_robot_args",
    "comparison",
    "log_format_from_args",
    "main",
    "read_log_from_args",
    "robot_from_args",
    "run_observer",
]

PROG = "ismo"
#: Logs longer than this get a progress bar on a terminal [s of recorded time].
PROGRESS_MIN_DURATION = 5.0


class _Formatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Show defaults and keep the layout of the description and epilog.

    A default is not appended when it says nothing (``None``, ``False`` or an empty list:
    a required option, a flag, a repeatable option) or when the help text already states
    it, so no option shows two contradicting defaults.
    """

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        default = action.default
        if (
            action.required
            or default is None
            or default is False
            or (isinstance(default, list) and not default)
            or "default" in text
        ):
            return text
        return super()._get_help_string(action)


# -- reusable option groups (robot selection, log layout) ------------------------------------
def add_robot_options(p: argparse.ArgumentParser) -> None:
    """Add the robot selection options: ``--urdf``/``--robot``, locks, tools and payloads.

    ``--urdf FILE`` or ``--robot NAME`` (an example-robot-data model, fixed at its root),
    ``--locked-joint NAME ...``, ``--remove-subtree LINK`` (repeatable), ``--payload MASS``
    with ``--payload-frame FRAME``, ``--payload-com X Y Z`` and ``--payload-inertia``.
    Read them back with :func:`robot_from_args` (check them first, without loading
    anything, with :func:`check_robot_args`).
    """
    g = p.add_argument_group("robot")
    which = g.add_mutually_exclusive_group(required=True)
    which.add_argument("--urdf", type=Path, default=None, metavar="FILE", help="robot URDF file")
    which.add_argument(
        "--robot",
        default=None,
        metavar="NAME",
        help="an example-robot-data robot by name (panda, ur5, so101, ...), fixed at its root",
    )
    g.add_argument(
        "--locked-joint",
        action="extend",
        nargs="+",
        default=[],
        metavar="NAME",
        help="joint of the URDF to lock at its neutral position (repeatable)",
    )
    g.add_argument(
        "--remove-subtree",
        action="extend",
        nargs="+",
        default=[],
        metavar="LINK",
        help="remove this link and everything below it from the model, e.g. a tool the "
        "robot does not carry (panda_hand); repeatable",
    )
    g.add_argument(
        "--friction",
        type=Path,
        default=None,
        metavar="FILE.toml",
        help="joint friction of the model (viscous, Coulomb, offset), e.g. from ismo "
        "identify --friction-out",
    )
    g.add_argument(
        "--model-file",
        type=Path,
        default=None,
        metavar="FILE.toml",
        help="what the URDF cannot carry: joint friction, rotor inertia (armature) and "
        "drive gains (tau = K i, applied to the log's torque unless --tau-scale is given); "
        "written by ismo identify --model-out (docs/identify.md)",
    )
    g.add_argument(
        "--payload",
        type=float,
        default=None,
        metavar="MASS",
        help="add a rigid payload of this mass [kg] at --payload-frame",
    )
    g.add_argument(
        "--payload-frame",
        default=None,
        metavar="FRAME",
        help="URDF link the payload is fixed to (e.g. panda_link8, the flange)",
    )
    g.add_argument(
        "--payload-com",
        type=float,
        nargs=3,
        default=None,
        metavar=("X", "Y", "Z"),
        help="payload centre of mass in the frame [m] (default: the frame's origin)",
    )
    g.add_argument(
        "--payload-inertia",
        type=float,
        nargs="+",
        default=None,
        metavar="I",
        help="payload inertia about its centre of mass in the frame's axes [kg m^2]: "
        "ixx ixy ixz iyy iyz izz, or the 9 entries of the 3x3 matrix (default: point mass)",
    )


def check_robot_args(args: argparse.Namespace) -> None:
    """Check the robot options of :func:`add_robot_options` without loading anything.

    Raises:
        InvalidParameterError: payload options without ``--payload``, a payload without
            a frame, a mass ≤ 0, or an inertia with neither 6 nor 9 values.
    """
    if args.payload is None:
        given = [
            flag
            for flag, value in (
                ("--payload-frame", args.payload_frame),
                ("--payload-com", args.payload_com),
                ("--payload-inertia", args.payload_inertia),
            )
            if value is not None
        ]
        if given:
            raise InvalidParameterError(
                f"{', '.join(given)} describe a payload, but --payload MASS is missing; give "
                "the payload's mass [kg] too.",
                name="--payload",
                value=args.payload,
            )
        return
    if args.payload_frame is None:
        raise InvalidParameterError(
            "--payload needs --payload-frame FRAME, the URDF link the payload is fixed to "
            "(e.g. panda_link8).",
            name="--payload-frame",
            value=args.payload_frame,
        )
    if args.payload_inertia is not None and len(args.payload_inertia) not in (6, 9):
        raise InvalidParameterError(
            f"--payload-inertia takes 6 values (ixx ixy ixz iyy iyz izz) or 9 (the 3x3 "
            f"matrix) [kg m^2], but got {len(args.payload_inertia)}.",
            name="--payload-inertia",
            value=args.payload_inertia,
        )
    from ismo.model.editing import check_payload

    check_payload(
        args.payload,
        args.payload_com,
        _payload_inertia(args),
        names=("--payload", "--payload-com", "--payload-inertia"),
    )


def _payload_inertia(args: argparse.Namespace) -> Any:
    values = args.payload_inertia
    if values is None:
        return None
    return np.asarray(values, dtype=float).reshape(3, 3) if len(values) == 9 else values


def robot_from_args(args: argparse.Namespace) -> Robot:
    """Build the robot of the options of :func:`add_robot_options`.

    The URDF (or example-robot-data model) is loaded with its locked joints, then each
    ``--remove-subtree`` is removed and the payload is added, each giving a new robot.
    """
    from ismo.model.robot import Robot

    check_robot_args(args)
    locked = tuple(args.locked_joint)
    if args.robot is not None:
        robot = Robot.from_example_robot_data(args.robot, locked_joints=locked)
    else:
        robot = Robot.from_urdf(args.urdf, locked_joints=locked)
    for link in args.remove_subtree:
        robot = robot.without_subtree(link)
    if args.payload is not None:
        robot = robot.with_payload(
            args.payload_frame, args.payload, com=args.payload_com, inertia=_payload_inertia(args)
        )
    if getattr(args, "friction", None) is not None:
        from ismo.io.config import load_friction

        robot = robot.with_friction(load_friction(args.friction, robot.joint_names))
    if getattr(args, "model_file", None) is not None:
        from ismo.io.model_file import load_model_file

        content = load_model_file(args.model_file)
        if content.friction is not None and getattr(args, "friction", None) is not None:
            raise InvalidParameterError(
                "--friction and --model-file both give the joint friction; give one of them "
                "(a model file's [friction] table is a friction file).",
                name="--friction",
                value=args.friction,
            )
        robot = content.apply(robot)
    return robot


def model_file_gains(args: argparse.Namespace, robot: Robot) -> tuple[float, ...] | None:
    """The drive gains of ``--model-file`` in ``robot``'s joint order [N m/A], or None."""
    if getattr(args, "model_file", None) is None:
        return None
    from ismo.io.model_file import load_model_file

    return load_model_file(args.model_file).gains_for(robot.joint_names)


def add_log_options(p: argparse.ArgumentParser, *, several: bool = False) -> None:
    """Add the log options: ``--log``, its layout (preset, columns, units) and timestamps.

    Read them back with :func:`log_format_from_args` and :func:`read_log_from_args`.
    With ``several``, ``--log`` may be repeated and takes ``FILE[:FIRST:LAST]`` (a
    list of strings in ``args.log``; ``ismo.identification.cli``).
    """
    from ismo.io.formats import PRESETS, TIME_UNITS
    from ismo.io.logs import DEFAULT_GAP_THRESHOLD

    if several:
        p.add_argument(
            "--log",
            required=True,
            action="append",
            metavar="FILE[:FIRST:LAST]",
            help="recorded log (.csv, .npz, bag); repeat for several logs in one fit; "
            ":FIRST:LAST keeps its samples FIRST to LAST (counted from 1, both included, "
            "as MATLAB's traj(FIRST:LAST, :))",
        )
    else:
        p.add_argument(
            "--log", required=True, type=Path, metavar="FILE", help="recorded log (.csv, .npz, bag)"
        )
    g = p.add_argument_group(
        "log layout",
        "Which column holds what (default: t [s], q_<joint>, tau_<joint>, optional "
        "tau_ext_<joint> and v_<joint> or velocity_<joint>). Column patterns take {i} "
        "(0-based joint index) or {joint} (joint name); '' drops an optional signal.",
    )
    g.add_argument(
        "--preset",
        choices=sorted(PRESETS),
        default=None,
        help="a known layout: franka (libfranka RobotState names, time in ms, "
        "tau_ext_hat_filtered as the reference with its sign flipped), gaz (a folder "
        "of *_time/_positions/_velocity/_torques.txt) or ur10e (UR e-Series RTDE CSV "
        "without header: t, q, qd, current, target current, target torque; tau = "
        "current x the UR10e drive gains, --tau-scale K1..K6 for another arm)",
    )
    g.add_argument(
        "--log-format",
        type=Path,
        default=None,
        metavar="FILE.toml",
        help="a log layout in TOML (keys of ismo.io.formats.LogFormat)",
    )
    g.add_argument("--time-column", default=None, metavar="NAME", help="the time column")
    g.add_argument(
        "--time-unit",
        choices=list(TIME_UNITS),
        default=None,
        help="unit of the time column (default: s, or the preset's)",
    )
    for sig, unit, what in (
        ("q", "rad", "joint position"),
        ("tau", "N m", "joint torque (measured joint torque where the robot has sensors)"),
        ("v", "rad/s", "measured joint velocity"),
        ("reference", "N m", "reference external torque to compare with"),
    ):
        g.add_argument(
            f"--{sig}-column",
            default=None,
            metavar="PATTERN",
            help=f"pattern of the {what} columns [{unit}], e.g. '{sig}[{{i}}]'",
        )
        g.add_argument(
            f"--{sig}-scale",
            type=float,
            nargs="+",
            default=None,
            metavar="X",
            help=f"factor applied to the {sig} columns [-]: one, or one per joint in the "
            "model's joint order"
            + (" (the drive gains K [N m/A] of a log of motor currents)" if sig == "tau" else "")
            + " (default: 1, or the preset's)",
        )
    g.add_argument(
        "--delimiter",
        choices=[",", ";", "tab", "space"],
        default=None,
        help="column separator of a CSV (default: ',')",
    )
    t = p.add_argument_group("timestamps")
    t.add_argument(
        "--repair-timestamps",
        nargs="?",
        const="auto",
        default=None,
        choices=("auto", "velocity", "snap"),
        metavar="HOW",
        help="drop exactly repeated samples and samples with stale positions (q unchanged "
        "while the arm moves) and repair jittered timestamps: 'velocity' rebuilds them from "
        "the positions and the log's measured velocity, 'snap' snaps them to the log's tick; "
        "without HOW, 'velocity' when the log has a velocity, else 'snap' (the repair done "
        "is reported)",
    )
    t.add_argument(
        "--time-from-velocity",
        action="store_true",
        help="drop exactly repeated and stale samples and rebuild the timestamps from the "
        "positions and the log's measured velocity (for a logger whose clock jitters; needs a "
        "velocity column)",
    )
    t.add_argument(
        "--allow-gaps",
        action="store_true",
        help="accept logs with gaps longer than --gap-threshold (the observer resets there)",
    )
    t.add_argument(
        "--gap-threshold",
        type=float,
        default=None,
        metavar="X",
        help="largest accepted interval between samples, in multiples of the tick [-] "
        "(default: the observer's max_gap, 50 ms: a gap it integrates across is accepted "
        "and flagged, a longer one would reset it and is refused; with resampling "
        f"{DEFAULT_GAP_THRESHOLD:g})",
    )
    t.add_argument(
        "--topic",
        default=None,
        metavar="TOPIC",
        help="ROS 2 bag topic with sensor_msgs/msg/JointState (default: /joint_states)",
    )


_DELIMITERS = {",": ",", ";": ";", "tab": "\t", "space": " "}


def log_format_from_args(args: argparse.Namespace) -> LogFormat | None:
    """The log layout of the options of :func:`add_log_options` (None: the default).

    A column given on the command line is required in the log; ``''`` drops an optional
    signal.

    Raises:
        InvalidParameterError: ``--preset`` with ``--log-format``, or an invalid value.
        ConfigError: an unreadable ``--log-format`` file.
    """
    from ismo.io.formats import DEFAULT_FORMAT, load_log_format, preset

    if args.preset is not None and args.log_format is not None:
        raise InvalidParameterError(
            "--preset and --log-format both describe the log layout; give one of them.",
            name="--log-format",
            value=args.log_format,
        )
    changes: dict[str, Any] = {}
    required: list[str] = []
    if args.time_column is not None:
        changes["time"] = args.time_column
    if args.time_unit is not None:
        changes["time_unit"] = args.time_unit
    for sig in ("q", "tau", "v", "reference"):
        pattern = getattr(args, f"{sig}_column")
        if pattern is not None:
            if pattern == "" and sig in ("v", "reference"):
                changes[sig] = None
            else:
                changes[sig] = pattern
                if sig in ("v", "reference"):
                    required.append(sig)
        scale = getattr(args, f"{sig}_scale")
        if scale is not None:
            changes[f"{sig}_scale"] = scale[0] if len(scale) == 1 else tuple(scale)
    if args.delimiter is not None:
        changes["delimiter"] = _DELIMITERS[args.delimiter]
    if args.preset is not None:
        base = preset(args.preset)
    elif args.log_format is not None:
        base = load_log_format(args.log_format)
    elif changes:
        base = DEFAULT_FORMAT.replace(name="custom")
    else:
        return None
    if not changes:
        return base
    keep = [r for r in base.required if changes.get(r, "") is not None]
    changes["required"] = tuple(dict.fromkeys([*keep, *required]))
    return base.replace(**changes)


def read_log_from_args(
    args: argparse.Namespace, robot: Robot, fmt: LogFormat | None, *, resample: bool = False
) -> Log:
    """Read ``--log`` for ``robot`` with the options of :func:`add_log_options`.

    By default the log keeps its own timestamps (``resample=False``), so the observer's
    gap rules decide; repairs are made with ``--repair-timestamps``.
    """
    from ismo.io.logs import DEFAULT_GAP_THRESHOLD, read_log
    from ismo.observers.base import FaultSettings

    gains = model_file_gains(args, robot)
    tabular = fmt is not None or Path(args.log).suffix.lower() in (".csv", ".txt")
    if gains is not None and getattr(args, "tau_scale", None) is None and tabular:
        from ismo.io.formats import DEFAULT_FORMAT

        fmt = (fmt or DEFAULT_FORMAT).replace(tau_scale=gains)
    threshold = args.gap_threshold
    if threshold is None and resample:
        threshold = DEFAULT_GAP_THRESHOLD
    log = read_log(
        args.log,
        robot,
        format=fmt,
        topic=args.topic,
        allow_gaps=args.allow_gaps or threshold is None,
        gap_threshold=math.inf if threshold is None else threshold,
        resample=resample,
        repair_timestamps="velocity"
        if args.time_from_velocity
        else (args.repair_timestamps or False),
    )
    max_gap = FaultSettings().max_gap
    if threshold is None and not args.allow_gaps and log.max_interval > max_gap:
        k = int(np.argmax(np.diff(log.t)))
        raise LogFormatError(
            f"Log {log.source!r} has a gap of {log.max_interval:.6g} s after "
            f"t = {float(log.t[k]):.6g} s, longer than the {max_gap:g} s the observer "
            "integrates across; pass --allow-gaps to let the observer reset there, or split "
            "the log."
        )
    return log


def _add_sampling(p: argparse.ArgumentParser) -> None:
    """The sampling options of the dynamics bounds (design-gains, bounds)."""
    from ismo.design.sampling import DEFAULT_SAMPLES

    p.add_argument(
        "--samples",
        type=int,
        default=None,
        metavar="N",
        help=f"number of configurations sampled for the bounds (default: {DEFAULT_SAMPLES})",
    )
    p.add_argument("--seed", type=int, default=0, help="random seed of the sampling")


def _add_design_options(p: argparse.ArgumentParser) -> None:
    """Every option of ``design_report`` besides the disturbance set (design-gains)."""
    g = p.add_argument_group("design (the keywords of ismo.design_report)")
    g.add_argument("--quantization", type=float, default=0.0, metavar="RAD",
                   help="encoder step [rad]: the delta_s floor and, with --position-noise, the "
                   "extraction delay (e.g. 2*pi/2**17 = 4.79e-5 for a 17-bit encoder)")  # fmt: skip
    g.add_argument("--position-noise", type=float, default=0.0, metavar="RAD",
                   help="standard deviation of white position noise besides the "
                   "quantisation [rad]")  # fmt: skip
    g.add_argument("--velocity-bound", type=float, nargs="+", default=None, metavar="RAD_S",
                   help="the joint velocity set [rad/s]: one value for the ball ||v|| <= r, "
                   "one per joint for a box (default: the URDF velocity limits; needed for a "
                   "URDF without them)")  # fmt: skip
    g.add_argument("--uncertainty-bound", type=float, default=0.0, metavar="RAD_S2",
                   help="h_O of (21), bound of the model uncertainty [rad/s^2]")  # fmt: skip
    g.add_argument("--margin", type=float, default=0.25, metavar="X",
                   help="relative margin (> 0) of every gain over its condition [-]")  # fmt: skip
    g.add_argument("--discretization", choices=("implicit", "euler"), default="implicit",
                   help="the observer's discretisation")  # fmt: skip
    g.add_argument("--step-gain", type=float, default=None, metavar="X",
                   help="target dt*(Gamma2 + eps_s/delta_u) of the e2 loop [-] "
                   "(default 0.8)")  # fmt: skip
    g.add_argument("--initial-error", type=float, nargs="+", default=None, metavar="E",
                   help="||e1(0)|| [rad] and optionally ||e2(t1)|| [rad/s] for the convergence "
                   "times t1, t2")  # fmt: skip


def _design_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    """The design_report keywords of :func:`_add_design_options`, checked."""
    kw: dict[str, Any] = {
        "quantization": args.quantization,
        "position_noise": args.position_noise,
        "uncertainty_bound": args.uncertainty_bound,
        "margin": args.margin,
        "discretization": args.discretization,
    }
    if args.velocity_bound is not None:
        v = args.velocity_bound
        kw["velocity_bound"] = v[0] if len(v) == 1 else np.asarray(v, dtype=float)
    if args.step_gain is not None:
        kw["step_gain"] = args.step_gain
    if args.initial_error is not None:
        e = args.initial_error
        if len(e) > 2:
            raise InvalidParameterError(
                f"--initial-error takes ||e1(0)|| [rad] and optionally ||e2(t1)|| [rad/s], "
                f"but got {len(e)} values.",
                name="--initial-error",
                value=e,
            )
        kw["initial_error"] = (e[0], e[1] if len(e) == 2 else None)
    return kw


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser of the ``ismo`` command."""
    parser = argparse.ArgumentParser(
        prog=PROG,
        description=(
            "Joint-velocity and external-torque estimation for fixed-base URDF robots with "
            "the integral sliding mode observer (ISMO) of Zhang, Leibold and Wollherr."
        ),
        epilog="Start with: ismo reproduce paper --out out/paper",
        formatter_class=_Formatter,
    )
    from ismo import __version__

    parser.add_argument("--version", action="version", version=f"ismo {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    # -- reproduce ------------------------------------------------------------------------
    p = sub.add_parser(
        "reproduce",
        help="reproduce the paper's Section IV and the disturbances (54)-(56)",
        description=(
            "Reproduce the paper on the shipped 3-DOF paper arm: the Section IV run with "
            "disturbance (52) (both discretisations, like Fig. 2) and the sinusoidal (54), "
            "square (55) and triangular (56) pulses (like Figs. 5-7). Table V gains, "
            "dt = 1 ms, x̂1(0) = 0, x̂2(0) = 0. Writes one PNG per run and metrics.md "
            "(settling time [s], RMS error [% of peak], max ||s|| [rad], velocity RMS "
            "[rad/s]) and prints where they went."
        ),
        formatter_class=_Formatter,
    )
    p.add_argument("target", choices=["paper"], help="what to reproduce")
    p.add_argument(
        "--out", type=Path, default=Path("out/paper"), metavar="DIR", help="output folder"
    )
    p.add_argument(
        "--duration", type=float, default=6.0, metavar="S", help="simulated time per run [s]"
    )
    p.add_argument("--no-plot", action="store_true", help="write the metrics table only")
    add_force_option(p)
    p.set_defaults(func=_cmd_reproduce)

    # -- estimate -------------------------------------------------------------------------
    p = sub.add_parser(
        "estimate",
        help="estimate velocity and external torque from a recorded log",
        description=(
            "Estimate joint velocity [rad/s], external joint torque [N m] and the switching "
            "function s [rad] from a recorded log of joint positions q [rad] and joint "
            "torques tau [N m]: the measured joint torque where the robot has torque "
            "sensors (a Franka's tau_J, not tau_J_d), otherwise motor current times torque "
            "constant (docs/logs.md).\n\n"
            "Log formats: CSV with header t [s], q_<joint> [rad], tau_<joint> [N m] (optional "
            "reference tau_ext_<joint> [N m], v_<joint> or velocity_<joint> [rad/s]; other "
            "columns are ignored and reported), or any other layout with --preset / "
            "--q-column ...; NPZ with arrays t (N,), q (N, n), tau (N, n) and optional "
            "joint_names; a ROS 2 bag folder "
            "(sqlite3 or MCAP, needs ismo[ros]) with sensor_msgs/msg/JointState on "
            "/joint_states. The observer runs on the log's own timestamps: its gap rules "
            "mark the samples after a gap invalid.\n\n"
            "Output: CSV/NPZ with t [s], velocity_<joint> [rad/s], tau_ext_<joint> [N m], "
            "sliding_<joint> [rad] (the switching function s), valid (0/1) and faults "
            "(ismo.Fault bits); ismo.read_estimates reads it back. Files of earlier "
            "releases named the velocity v_<joint> and s_<joint>."
        ),
        formatter_class=_Formatter,
    )
    add_robot_options(p)
    add_log_options(p)
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="FILE",
        help="output .csv or .npz (default: <log name>_estimates.csv beside the log)",
    )
    p.add_argument(
        "--plot",
        type=Path,
        default=None,
        metavar="FIGURE",
        help="also write a figure of tau_ext [N m], velocity [rad/s] and s [rad] over t [s]; "
        "the format follows the suffix (.png, .pdf, .svg, ... as matplotlib supports; "
        "needs ismo[plot])",
    )
    p.add_argument(
        "--observer", default="ismo", metavar="NAME", help="observer to run (see ismo.observers)"
    )
    p.add_argument(
        "--no-unit-check",
        action="store_true",
        help="skip the check that positions lie near the joint limits (it catches degrees)",
    )
    p.add_argument(
        "--delay",
        type=float,
        default=None,
        metavar="S",
        help="delay of the torque estimate to half of a step [s]: sets the bandwidth of any "
        "--observer (the ISMO's filter and τ, the momentum observer's K_O, the others' τ); "
        "longer means less noise (README, 'Bandwidth by delay') (default: the delay the "
        "--gains file was designed for, else each observer's own setting)",
    )
    g = p.add_argument_group("ISMO options (only for --observer ismo)")
    g.add_argument(
        "--gains",
        type=Path,
        default=None,
        metavar="FILE.toml",
        help="observer gains in TOML, e.g. from ismo design-gains, or 'paper' for Table V "
        "of the paper (default: Table V on the paper arm; on any other robot gains designed "
        "for it and the log's dt for a 20 N contact force at its tool frame, cached in "
        "$ISMO_CACHE_DIR or the user cache dir; the output names them)",
    )
    g.add_argument(
        "--discretization",
        choices=ISMOSettings.DISCRETIZATIONS,
        default=None,
        help=f"ISMO discretisation (default: {ISMOSettings.discretization})",
    )
    g.add_argument(
        "--filter-time-constant",
        type=float,
        default=None,
        metavar="S",
        help="time constant τ of the disturbance extraction filter [s] "
        f"(default: {DEFAULT_FILTER_TIME_CONSTANT:g})",
    )
    g.add_argument(
        "--extraction-filter",
        choices=ISMOSettings.EXTRACTION_FILTERS,
        default=None,
        help="extraction filter of the disturbance; first_order is the paper's (25) "
        f"(default: {DEFAULT_EXTRACTION_FILTER})",
    )
    g = p.add_argument_group("momentum observer options (only for --observer momentum)")
    g.add_argument(
        "--momentum-gain",
        type=float,
        nargs="+",
        default=None,
        metavar="K_O",
        help="observer gain K_O [1/s], one value or one per joint (default: 100)",
    )
    g.add_argument(
        "--use-log-velocity",
        action="store_true",
        help="use the log's measured velocity (v_<joint>, --v-column, dq with --preset "
        "franka): the momentum observer instead of differentiating q, the ISMO in its "
        "model's velocity terms C(q, v) v and F(v) (docs/theory.md)",
    )
    add_force_option(p)
    p.set_defaults(func=_cmd_estimate)

    # -- design-gains ---------------------------------------------------------------------
    p = sub.add_parser(
        "design-gains",
        help="design observer gains from conditions (26), (35) and (47)",
        description=(
            "Design ISMO gains for a robot from the dynamics bounds (as printed by ismo "
            "bounds) and a bound on the external joint torque [N m], check conditions (26), "
            "(35) and (47) and print the design report.\n\n"
            "Gains: alpha_s, rho_s [rad/s]; eps_s [rad/s^2]; gamma1, gamma2 [1/s]; "
            "delta_e, delta_s [rad]; delta_u [rad/s]. Disturbance bounds d_O, h_O [rad/s^2]; "
            "convergence times t1, t2 [s]; loop rates [1/s]."
        ),
        formatter_class=_Formatter,
    )
    add_robot_options(p)
    g = p.add_argument_group(
        "disturbance set (at least one; several are combined as the library does)"
    )
    g.add_argument(
        "--disturbance-bound",
        type=float,
        default=None,
        metavar="NM",
        help="ball bound on the external joint torque ||d_ext|| [N m]",
    )
    g.add_argument(
        "--box",
        type=float,
        nargs="+",
        default=None,
        metavar="NM",
        help="per-joint bound |d_ext,i| <= NM_i [N m], one value per joint",
    )
    g.add_argument(
        "--polytope",
        type=Path,
        default=None,
        metavar="FILE",
        help="vertices of a polytope of external joint torques [N m]: a text/CSV file with "
        "one vertex of nv values per line",
    )
    g.add_argument(
        "--contact-force-bound",
        type=float,
        default=None,
        metavar="N",
        help="ball bound on a contact force [N] at --contact-frame",
    )
    g.add_argument(
        "--contact-frame",
        default=None,
        metavar="FRAME",
        help="frame of the contact force (a link or frame of the model)",
    )
    p.add_argument("--dt", required=True, type=float, metavar="S", help="sample period [s]")
    p.add_argument(
        "--out", type=Path, default=None, metavar="FILE.toml", help="save gains and report (TOML)"
    )
    _add_design_options(p)
    _add_sampling(p)
    add_force_option(p)
    p.set_defaults(func=_cmd_design_gains)

    # -- bounds ---------------------------------------------------------------------------
    p = sub.add_parser(
        "bounds",
        help="print the dynamics bounds of a robot",
        description=(
            "Compute and print the bounds of the robot dynamics used by the gain design, over "
            "sampled configurations inside the joint limits:\n\n"
            "  m_min, m_max      m_o, m_O of (10): extreme eigenvalues of M(q) [kg m^2]\n"
            "  c_max             c_O of (11): ||C(q, v)|| <= c_O ||v|| [kg m^2/rad]\n"
            "  c_max_unit_v      sampled max of ||C(q, v)|| over unit v [kg m^2/rad]\n"
            "  g_max             g_O of Property 3: ||G(q)|| <= g_O [N m]\n"
            "  kinetic_max       K_O of (12): sup of v^T M(q) v [J] (twice the kinetic energy)\n"
            "  kinetic_speed_bound  sqrt(K_O/m_o) of (14), ||v|| bound from K_O [rad/s]\n"
            "  speed_limit       largest ||v|| in the velocity set [rad/s]\n"
            "  velocity_limits   per-joint limits, or the radius of the ball [rad/s]\n"
            "  c_rel_max         bound of condition (47) per unit ||v|| [1/rad]\n"
            "  q_*, lower, upper configurations and the sampled box [rad]\n"
            "  *_sampled         the sampled-only value, same unit as without the suffix"
        ),
        formatter_class=_Formatter,
    )
    add_robot_options(p)
    _add_sampling(p)
    p.set_defaults(func=_cmd_bounds)
    for name in SUBCOMMAND_MODULES:  # subcommands in their own modules (add_parsers)
        importlib.import_module(name).add_parsers(sub)
    _add_excite(sub)
    from ismo.batch.cli import add_parser as add_batch_parser

    add_batch_parser(sub)
    from ismo.localization import cli as localization_cli  # issue 25: its own module

    localization_cli.add_parser(sub, sys.modules[__name__])
    return parser


#: Modules that define subcommands next to the code they drive, each with
#: ``add_parsers(subparsers)``; imported by name, since they build on this module's options.
SUBCOMMAND_MODULES = ("ismo.identification.cli",)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``ismo`` command line and return its exit code.

    Args:
        argv: the arguments without the program name (default ``sys.argv[1:]``).

    Returns:
        0 on success, 1 on a failure (reason on stderr), 2 on bad usage.
    """
    parser = build_parser()
    try:
        args, extra = parser.parse_known_args(None if argv is None else list(argv))
        if hasattr(args, "forwarded"):  # ismo batch hands the single-log options on
            args.forwarded = extra
        elif extra:
            parser.error(f"unrecognized arguments: {' '.join(extra)}")
    except SystemExit as exc:  # argparse: 0 for --help/--version, 2 for bad usage
        return int(exc.code) if isinstance(exc.code, int) else 2
    try:
        check_ranges(args)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            code = int(args.func(args))
        for w in caught:
            _warn(str(w.message))
        return code
    except (IsmoError, OSError) as exc:
        _error(_os_message(exc) if isinstance(exc, OSError) else str(exc) or type(exc).__name__)
        return 1
    except KeyboardInterrupt:
        _error("interrupted; no output was replaced by a partial file.")
        return 130
    except MemoryError:
        _error(
            f"ran out of memory running `ismo {args.command}`; reduce the size arguments "
            "(--samples, --duration, --harmonics, ...) or split the log. Nothing was replaced."
        )
        return 1
    except RecursionError:
        _error(
            f"`ismo {args.command}`: an input is nested too deeply to read (a TOML or XML "
            "file with thousands of nested tables or elements); check the input files."
        )
        return 1
    except Exception as exc:  # the last resort: one line, never a traceback
        if os.environ.get("ISMO_TRACEBACK"):
            raise
        _error(
            f"internal error in `ismo {args.command}` ({type(exc).__name__}: {exc}); this is "
            "a bug in ismo: please report it with the command line (ISMO_TRACEBACK=1 shows "
            "the traceback). No output was replaced by a partial file."
        )
        return 1


def _one_line(msg: str) -> str:
    return " ".join(msg.split())


def _os_message(exc: OSError) -> str:
    """An OSError as one sentence naming the file and what to do."""
    text = str(exc)
    if exc.filename is not None and exc.strerror:
        text = f"{exc.filename!s}: {exc.strerror}"
        if exc.errno == errno.ELOOP:
            text += " (a symbolic link loop); point the link at a real file"
        elif exc.errno in (errno.ENOENT, errno.ENOTDIR):
            text += "; check the path"
        elif exc.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
            text += "; check the permissions or choose another file"
        elif exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG):
            text += "; free space or raise the file size limit"
        else:
            text += "; check the file"
    return text or type(exc).__name__


#: Sane ranges of the numeric options, checked before any work: dest -> (flag, lowest,
#: highest, unit, whether the lowest is allowed). A value outside is refused naming the
#: limit; the limits bound the time and memory a typo can cost (a sample period of 1e-8 s,
#: 1e9 configurations).
RANGES: dict[str, tuple[str, float, float, str, bool]] = {
    "dt": ("--dt", 1e-5, 0.1, "s", True),
    "samples": ("--samples", 1, 1_000_000, "", True),
    "delay": ("--delay", 0.0, 1.0, "s", False),
    "duration": ("--duration", 0.0, 3600.0, "s", False),
    "period": ("--period", 0.0, 3600.0, "s", False),
    "harmonics": ("--harmonics", 1, 100, "", True),
    "iterations": ("--iterations", 1, 1_000_000, "", True),
    "filter_time_constant": ("--filter-time-constant", 0.0, 10.0, "s", False),
    "gap_threshold": ("--gap-threshold", 1.0, 1e6, "-", False),
}


def check_ranges(args: argparse.Namespace) -> None:
    """Refuse numeric options outside :data:`RANGES`, naming the limit (before any work).

    Raises:
        InvalidParameterError: a value outside its range, or not finite.
    """
    for dest, (flag, lo, hi, unit, closed) in RANGES.items():
        value = getattr(args, dest, None)
        values = value if isinstance(value, list) else [value]
        for x in values:
            if x is None or isinstance(x, bool) or not isinstance(x, (int, float)):
                continue
            low_ok = x >= lo if closed else x > lo
            if not (low_ok and x <= hi and math.isfinite(x)):
                sign = ">=" if closed else ">"
                raise InvalidParameterError(
                    f"{flag} must be {sign} {lo:g} and <= {hi:g}{f' [{unit}]' if unit else ''}, "
                    f"but got {x!r}; the limits keep a typo from costing hours or gigabytes.",
                    name=flag,
                    value=x,
                )


def _error(msg: str) -> None:
    print(f"{PROG}: error: {_one_line(msg)}", file=sys.stderr)


def _warn(msg: str) -> None:
    print(f"{PROG}: warning: {_one_line(msg)}", file=sys.stderr)


def _optional_module(name: str) -> Any:
    """Import ``name`` if it is available (optional extras and sibling modules), else None."""
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        if exc.name is not None and name.startswith(exc.name):
            return None
        raise


# -- reproduce --------------------------------------------------------------------------------
def _cmd_reproduce(args: argparse.Namespace) -> int:
    from ismo.reproduce import reproduce_paper

    def progress(msg: str) -> None:
        print(f"  {msg} ...", flush=True)

    OutputPlan.for_inputs([], force=args.force).add_folder(args.out, "--out")
    print(f"Reproducing the paper into {args.out}/", flush=True)
    report = reproduce_paper(
        args.out, duration=args.duration, plot=not args.no_plot, progress=progress
    )
    print()
    print(report.table.read_text().split("\n", 4)[-1].rstrip())
    print()
    for f in report.figures:
        print(f"figure:  {f}")
    print(f"metrics: {report.table}")
    print(f"done in {report.elapsed:.1f} s")
    return 0


# -- estimate ---------------------------------------------------------------------------------
#: ``--gains paper``: Table V of the paper, on any robot.
GAINS_PAPER = "paper"


def _load_gains(path: Path) -> Any:
    """Load ISMOGains from a TOML file (:func:`ismo.io.config.load_gains`), or Table V."""
    if str(path) == GAINS_PAPER:
        from ismo.observers.gains import ISMOGains

        return ISMOGains.paper()
    from ismo.io.config import load_gains

    return load_gains(path)


#: Options of ``ismo estimate`` that only one observer uses: (dest, flag, observer).
_OBSERVER_OPTIONS = (
    ("gains", "--gains", ("ismo",)),
    ("discretization", "--discretization", ("ismo",)),
    ("filter_time_constant", "--filter-time-constant", ("ismo",)),
    ("extraction_filter", "--extraction-filter", ("ismo",)),
    ("momentum_gain", "--momentum-gain", ("momentum",)),
    ("use_log_velocity", "--use-log-velocity", ("momentum", "ismo")),
)


def _check_observer_options(args: argparse.Namespace) -> None:
    """Refuse an unknown observer and options that do not apply to the chosen one."""
    from ismo.observers.registry import available_observers

    names = available_observers()
    if args.observer not in names:
        raise InvalidParameterError(
            f"Unknown observer {args.observer!r}; --observer takes one of {', '.join(names)}.",
            name="--observer",
            value=args.observer,
        )
    for dest, flag, owners in _OBSERVER_OPTIONS:
        value = getattr(args, dest)
        if value is not None and value is not False and args.observer not in owners:
            owner = " or ".join(owners)
            raise InvalidParameterError(
                f"{flag} applies only to --observer {owner}, not {args.observer!r}; drop it "
                f"or choose --observer {owners[0]}.",
                name=flag,
                value=value,
            )


def _check_output_paths(args: argparse.Namespace, out: Path) -> None:
    """Refuse an output that would overwrite the log, a folder, or an unknown format."""
    if out.suffix.lower() not in (".csv", ".npz"):
        raise InvalidParameterError(
            f"--out {str(out)!r} must end in .csv or .npz; pick one of the two formats.",
            name="--out",
            value=out,
        )
    if args.plot is not None:
        # Before any work: a figure format matplotlib cannot write (or no matplotlib) must
        # not surface only after the estimates were written. Imports matplotlib only here.
        from ismo.plotting import check_figure_path

        check_figure_path(args.plot, what="--plot")


#: The output options of each command: (dest, flag, kind of :data:`ismo.io.output.OUTPUT_KINDS`).
OUTPUTS: dict[str, tuple[tuple[str, str, str], ...]] = {
    "estimate": (("out", "--out", "estimates"), ("plot", "--plot", "figure")),
    "design-gains": (("out", "--out", "toml"),),
    "identify": (
        ("out", "--out", "urdf"),
        ("friction_out", "--friction-out", "toml"),
        ("model_out", "--model-out", "toml"),
        ("report", "--report", "report"),
        ("plot", "--plot", "figure"),
    ),
    "excite": (("out", "--out", "trajectory"),),
}


def plan_outputs(args: argparse.Namespace) -> OutputPlan:
    """Check every output of the command before any work (:class:`ismo.io.output.OutputPlan`).

    The inputs are every other path option of the command (``--log``, ``--urdf``,
    ``--gains``, ``--friction``, ``--polytope``, ``--log-format``, ...), so an output that
    is any of them, by device and inode, is refused; so are two outputs naming one file.
    """
    outs = OUTPUTS.get(args.command, ())
    dests = {d for d, _, _ in outs}
    inputs: list[tuple[str, Any]] = []
    for dest, value in vars(args).items():
        if dest in dests:
            continue
        for v in value if isinstance(value, list) else [value]:
            if isinstance(v, Path):
                inputs.append((f"--{dest.replace('_', '-')}", v))
    plan = OutputPlan.for_inputs(inputs, force=getattr(args, "force", False))
    for dest, flag, kind in outs:
        value = getattr(args, dest, None)
        if value is not None:
            plan.add(value, flag, kind)
    return plan


def _ismo_gains(args: argparse.Namespace, robot: Robot, dt: float, log: Log | None = None) -> Any:
    """The ISMO gains of ``estimate`` (``--gains``, or the robot's default), printed.

    The default comes from the robot and the sensor: with ``log``, its position resolution
    and noise and the residual a first pass measures on it (``default_gains(log=)``).
    """
    if args.gains is None:
        from ismo.io.gain_cache import default_gains

        def designing(design: Any) -> None:
            if sys.stderr.isatty():
                print(
                    f"designing gains for {design.robot} ({design.describe()}, dt = "
                    f"{1e3 * design.dt:.6g} ms); once, then cached ...",
                    file=sys.stderr,
                    flush=True,
                )

        try:
            chosen = default_gains(robot, dt, log=log, on_design=designing)
        except IsmoError as exc:
            raise InvalidParameterError(
                f"Cannot design default gains for {robot.source}: {_one_line(str(exc))} "
                "Design gains with `ismo design-gains ... --out gains.toml` and pass --gains "
                "gains.toml, or pass --gains paper for Table V of the paper.",
                name="--gains",
                value=None,
            ) from exc
        more = "" if chosen.design.table_v else "; pass --gains FILE to use others"
        print(f"gains: {chosen.describe()}{more}")
        if chosen.gains.delay is not None and getattr(args, "delay", None) is None:
            print(
                f"bandwidth: delay {1e3 * chosen.gains.delay:.3g} ms to half of a step, chosen "
                "from the robot's inertia, the log's rate and its position resolution and noise "
                "(--delay S to choose another)"
            )
        return chosen.gains
    gains = _load_gains(args.gains)
    if str(args.gains) != GAINS_PAPER:
        print(f"gains: {args.gains}")
        return gains
    from ismo.design.defaults import is_paper_arm

    if is_paper_arm(robot):
        print("gains: Table V of the paper (designed for this arm)")
    else:
        print(
            f"gains: Table V of the paper (--gains paper), designed for the 3-DOF paper arm, "
            f"not for {robot.source}"
        )
    return gains


def _make_observer(
    args: argparse.Namespace, robot: Robot, dt: float, log: Log | None = None
) -> Observer:
    from ismo.observers.base import FaultSettings
    from ismo.observers.ismo import IntegralSlidingModeObserver
    from ismo.observers.registry import make_observer

    name = args.observer
    # The log was checked above (or the user turned the check off): the observer need not.
    faults = FaultSettings(check_units=False)
    delay = getattr(args, "delay", None)
    if name == "ismo":
        gains = _ismo_gains(args, robot, dt, log)
        return IntegralSlidingModeObserver(
            robot,
            gains,
            dt,
            discretization=args.discretization or "implicit",
            filter_time_constant=args.filter_time_constant,
            extraction_filter=args.extraction_filter,
            delay=delay,
            faults=faults,
        )
    options: dict[str, Any] = {} if delay is None else {"delay": delay}
    if name == "momentum" and args.momentum_gain is not None:
        k = args.momentum_gain
        options["gains"] = k[0] if len(k) == 1 else np.asarray(k, dtype=float)
    obs: Observer = make_observer(name, robot, dt=dt, faults=faults, **options)
    return obs


def run_observer(
    observer: Observer,
    log: Log,
    *,
    progress: bool = False,
    use_velocity: bool = False,
    **initial: Any,
) -> ObserverResult:
    """Run ``observer`` over ``log`` on the log's timestamps, optionally with a progress bar.

    This is :meth:`Observer.estimate` with ``t=log.t``, in one call either way: the
    progress bar is advanced by its ``progress`` callback, so the numbers, validity flags
    and fault bits are those of the call without it.

    Args:
        observer: the observer, built for ``log.dt``.
        log: the recorded log.
        progress: show a progress bar (needs ``tqdm``).
        use_velocity: feed the log's measured velocity ``log.velocity`` to the observer.
        **initial: the observer's initial state, as for :meth:`Observer.reset`.

    Returns:
        The estimates, arrays of shape (N, nv).
    """
    v = log.velocity if use_velocity else None
    if use_velocity and v is None:
        raise InvalidParameterError(
            f"--use-log-velocity: log {log.source!r} has no velocity columns; name them with "
            "--v-column (e.g. 'dq[{i}]') or drop the option.",
            name="--use-log-velocity",
            value=use_velocity,
        )
    if not progress:
        return observer.estimate(log.q, log.tau, t=log.t, v=v, **initial)
    tqdm_mod = _optional_module("tqdm")
    if tqdm_mod is None:
        raise MissingDependencyError("The progress bar needs tqdm; pip install tqdm.")
    n = len(log)
    bar = tqdm_mod.tqdm(total=n, desc="estimating", unit="sample", file=sys.stderr, leave=False)
    try:
        return observer.estimate(
            log.q, log.tau, t=log.t, v=v, progress=lambda k: bar.update(k - bar.n), **initial
        )
    finally:
        bar.close()


def _default_out(log_path: Path) -> Path:
    base = log_path.name if log_path.is_dir() else log_path.stem
    return log_path.parent / f"{base}_estimates.csv"


def _cmd_estimate(args: argparse.Namespace) -> int:
    estimate_from_args(args)
    return 0


def estimate_from_args(args: argparse.Namespace) -> tuple[ObserverResult, Log, Path]:
    """Do what ``ismo estimate`` does with its parsed options; ``ismo batch`` runs this.

    Returns:
        The estimates, the log they were made from and the output file written.
    """
    from ismo.io.logs import write_estimates

    # Cheap checks first: a typo must not cost reading a large log.
    out = args.out if args.out is not None else _default_out(args.log)
    args.out = out
    _check_output_paths(args, out)
    plan_outputs(args)
    _check_observer_options(args)
    if args.gains is not None:
        _load_gains(args.gains)
    check_robot_args(args)
    fmt = log_format_from_args(args)
    if not args.log.exists():
        why = (
            "is a symbolic link that leads nowhere (a symbolic link loop or a missing "
            "target); point it at the log"
            if args.log.is_symlink()
            else "does not exist; check the path"
        )
        raise InvalidParameterError(f"--log {str(args.log)!r} {why}.", name="--log", value=args.log)
    from ismo.io.logs import check_log_file

    check_log_file(args.log, fmt.layout if fmt is not None else "table")  # before the model

    robot = robot_from_args(args)
    log = read_log_from_args(args, robot, fmt)
    if not args.no_unit_check:
        from ismo.model.plausibility import check_positions_plausible

        # Degrees in the log would give confident, wrong estimates: refuse them up front.
        check_positions_plausible(robot, log.q, name=f"log {log.source!r} q")
    print(
        f"log: {log.source}: {len(log)} samples, dt = {log.dt:.6g} s, "
        f"{log.duration:.3f} s, joints {', '.join(log.joint_names)}"
        + (f" (format {log.format})" if log.format != "ismo" else "")
    )
    if log.repairs is not None:
        print(f"timestamps: {log.repairs.summary()}")
    if log.ignored_columns:
        print(f"ignored: {', '.join(log.ignored_columns)}")
    observer = _make_observer(args, robot, log.dt, log)
    show = sys.stderr.isatty() and log.duration > PROGRESS_MIN_DURATION
    result = run_observer(observer, log, progress=show, use_velocity=bool(args.use_log_velocity))
    path = write_estimates(out, result)
    print(f"estimates: {path}")
    _print_validity(result)
    _print_bounds_hint(observer, result, log)
    if log.tau_ext is not None:
        _print_comparison(result, log)
    if args.plot is not None:
        from ismo.plotting import plot_estimates

        with atomic_path(args.plot) as tmp:
            plot_estimates(
                result,
                tmp,
                tau_ext_true=log.tau_ext,
                velocity_true=log.velocity,
                title=f"{observer.name or type(observer).__name__} estimates from {args.log.name}",
            )
        print(f"figure: {args.plot}")
    return result, log, path


def _print_validity(result: ObserverResult) -> None:
    from ismo.observers.base import Fault

    n = len(result)
    bad = int(np.count_nonzero(~np.asarray(result.valid)))
    counts = []
    for bit in Fault:
        if bit:
            c = int(np.count_nonzero(np.asarray(result.faults) & int(bit)))
            if c:
                counts.append(f"{bit.name} {c}")
    print(
        f"valid: {n - bad} of {n} samples ({100.0 * (n - bad) / n:.2f} %)"
        + (f"; faults: {', '.join(counts)}" if counts else "")
    )


#: Share of OUT_OF_BOUNDS samples from which the summary says why [-].
OUT_OF_BOUNDS_HINT_SHARE = 0.5


def _print_bounds_hint(observer: Observer, result: ObserverResult, log: Log) -> None:
    """One line on why a run is mostly OUT_OF_BOUNDS, and what to try."""
    from ismo.observers.base import Fault

    oob = (np.asarray(result.faults) & int(Fault.OUT_OF_BOUNDS)) != 0
    if not oob.mean() >= OUT_OF_BOUNDS_HINT_SHARE:
        return
    gains = getattr(observer, "gains", None)
    names = result.joint_names
    why = (
        f"the observer's injection saturates (gains designed for too small a disturbance "
        f"set, or for another rate than the log's {1e3 * log.dt:.3g} ms, or q not in rad); "
        "run without --gains for gains designed for this log, or design-gains with a larger "
        "set"
    )
    for field, arr, unit in (
        ("velocity_bound", result.velocity, "rad/s"),
        ("torque_bound", result.tau_ext, "N m"),
    ):
        bound = getattr(gains, field, None)
        if bound is None:
            continue
        share = (np.abs(arr) > np.asarray(bound)).mean(axis=0)
        j = int(np.argmax(share))
        if share[j] < 0.25:
            continue
        m_jj = float(observer.robot.mass_matrix(log.q[0])[j, j])
        if field == "velocity_bound":
            why = (
                f"the velocity estimate of {names[j]} exceeds the design's velocity bound "
                f"{bound[j]:.3g} {unit} on {100 * share[j]:.0f} % of the samples; its model "
                f"inertia M_jj = {m_jj:.3g} kg m² cannot carry the torque it is given (a URDF "
                "without rotor inertia or friction): add the joint's rotor inertia and friction "
                "(ismo identify), or check that q is in rad"
            )
        else:
            why = (
                f"the torque estimate of {names[j]} exceeds the design set's {bound[j]:.3g} "
                f"{unit} on {100 * share[j]:.0f} % of the samples: design gains for a larger "
                "set (run without --gains, or design-gains --box ...), or check tau's unit "
                "and scale (--tau-scale)"
            )
        break
    print(f"out of bounds: {100 * oob.mean():.0f} % of the samples; {why}")


def comparison(result: ObserverResult, reference: Any, *, max_lag: float = 0.1) -> dict[str, Any]:
    """Per-joint agreement of the estimate with a reference torque, over valid samples.

    Samples that are invalid, or where the reference is NaN, are left out.

    Args:
        result: the estimates.
        reference: reference external torque, shape (N, nv) [N m].
        max_lag: largest delay searched [s].

    Returns:
        ``bias`` mean of estimate − reference [N m], ``rms`` RMS of the difference after
        removing the bias [N m], ``corr`` correlation coefficient [-], ``delay`` lag of
        best correlation of the estimate behind the reference [s], negative where the
        reference lags the estimate (a reference that is itself filtered, such as
        Franka's ``tau_ext_hat_filtered``), NaN where the reference does not vary, each
        (nv,), and ``samples`` the number of samples compared.
    """
    from ismo.metrics import delay

    ref = np.asarray(reference, dtype=float)
    est = np.asarray(result.tau_ext, dtype=float)
    use = np.asarray(result.valid, dtype=bool) & np.all(np.isfinite(ref), axis=1)
    e, r = est[use], ref[use]
    diff = e - r
    bias = diff.mean(axis=0) if use.any() else np.full(est.shape[1], np.nan)
    rms = np.sqrt(np.mean((diff - bias) ** 2, axis=0)) if use.any() else bias
    corr = np.full(est.shape[1], np.nan)
    lag = np.full(est.shape[1], np.nan)
    dt = float(np.median(np.diff(result.t))) if len(result) > 1 else 1.0
    grid = np.arange(len(result), dtype=np.float64) * dt
    for j in range(est.shape[1]):
        if e.shape[0] > 2 and np.std(e[:, j]) > 0 and np.std(r[:, j]) > 0:
            corr[j] = float(np.corrcoef(e[:, j], r[:, j])[0, 1])
            ej = np.where(use, est[:, j] - e[:, j].mean(), 0.0).astype(np.float64)
            rj = np.where(use, np.nan_to_num(ref[:, j]) - r[:, j].mean(), 0.0).astype(np.float64)
            try:
                lag[j] = delay(grid, ej[:, None], rj[:, None], max_lag=max_lag)
                if lag[j] == 0.0:  # the best lag is at the search's edge: try the other way
                    lead = delay(grid, rj[:, None], ej[:, None], max_lag=max_lag)
                    lag[j] = -lead if lead > 0.0 else 0.0
            except InvalidParameterError:
                pass
    return {"bias": bias, "rms": rms, "corr": corr, "delay": lag, "samples": int(use.sum())}


def _print_comparison(result: ObserverResult, log: Log) -> None:
    c = comparison(result, log.tau_ext)
    print(
        f"against the log's reference ({c['samples']} valid samples; bias = mean of "
        "estimate - reference, RMS without the bias):"
    )
    width = max(len(j) for j in log.joint_names)
    print(
        f"  {'joint':<{width}}  {'bias [N m]':>10}  {'RMS [N m]':>9}  {'corr [-]':>8}  "
        f"{'delay [ms]':>10}"
    )
    for k, j in enumerate(log.joint_names):
        d = c["delay"][k]
        print(
            f"  {j:<{width}}  {c['bias'][k]:>10.4g}  {c['rms'][k]:>9.4g}  "
            f"{c['corr'][k]:>8.3f}  {(f'{1e3 * d:.3g}' if np.isfinite(d) else 'n/a'):>10}"
        )


# -- design-gains and bounds ------------------------------------------------------------------
def _bounds_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    kw: dict[str, Any] = {"seed": args.seed}
    if args.samples is not None:
        if args.samples < 1:
            raise InvalidParameterError(
                f"--samples must be >= 1, but got {args.samples}.",
                name="--samples",
                value=args.samples,
            )
        kw["samples"] = args.samples
    return kw


def _cmd_bounds(args: argparse.Namespace) -> int:
    from ismo.design.bounds import compute_bounds

    robot = robot_from_args(args)
    bounds = compute_bounds(robot, **_bounds_kwargs(args))
    print(bounds.summary())
    return 0


def _disturbance_args(args: argparse.Namespace) -> dict[str, Any]:
    """The disturbance set of design-gains, checked before the robot is loaded."""
    from ismo.design.sets import Box, NormBall, Polytope

    given = [
        args.disturbance_bound is not None,
        args.box is not None,
        args.polytope is not None,
    ]
    if sum(given) > 1:
        raise InvalidParameterError(
            "--disturbance-bound, --box and --polytope each describe the joint-torque set; "
            "give one of them (a contact force may be added).",
            name="--polytope" if args.polytope is not None else "--box",
            value=args.polytope if args.polytope is not None else args.box,
        )
    if (args.contact_force_bound is None) != (args.contact_frame is None):
        raise InvalidParameterError(
            "--contact-force-bound N and --contact-frame FRAME go together; give both.",
            name="--contact-frame" if args.contact_frame is None else "--contact-force-bound",
            value=None,
        )
    if not any(given) and args.contact_force_bound is None:
        raise InvalidParameterError(
            "design-gains needs a disturbance set: --disturbance-bound NM, --box NM ..., "
            "--polytope FILE, or --contact-force-bound N with --contact-frame FRAME.",
            name="--disturbance-bound",
            value=None,
        )
    kw: dict[str, Any] = {}
    if args.disturbance_bound is not None:
        if not args.disturbance_bound > 0:
            raise InvalidParameterError(
                f"--disturbance-bound must be > 0 [N m], but got {args.disturbance_bound}.",
                name="--disturbance-bound",
                value=args.disturbance_bound,
            )
        kw["disturbance_bound"] = NormBall(args.disturbance_bound)
    if args.box is not None:
        kw["disturbance_bound"] = Box(tuple(float(b) for b in args.box))
    if args.polytope is not None:
        try:
            vertices = np.loadtxt(args.polytope, delimiter=None, ndmin=2, comments="#")
        except ValueError:
            try:
                vertices = np.loadtxt(args.polytope, delimiter=",", ndmin=2, comments="#")
            except ValueError as exc:
                raise InvalidParameterError(
                    f"--polytope {str(args.polytope)!r} is not a table of numbers ({exc}); "
                    "write one vertex [N m] per line, nv values separated by spaces or commas.",
                    name="--polytope",
                    value=args.polytope,
                ) from None
        kw["disturbance_bound"] = Polytope(tuple(tuple(float(x) for x in r) for r in vertices))
    if args.contact_force_bound is not None:
        if not args.contact_force_bound > 0:
            raise InvalidParameterError(
                f"--contact-force-bound must be > 0 [N], but got {args.contact_force_bound}.",
                name="--contact-force-bound",
                value=args.contact_force_bound,
            )
        kw["contact_force_bound"] = args.contact_force_bound
        kw["contact_frame"] = args.contact_frame
    return kw


def _cmd_design_gains(args: argparse.Namespace) -> int:
    from ismo.design.rule import design_report
    from ismo.io.config import save_report

    if not args.dt > 0:
        raise InvalidParameterError(
            f"--dt must be > 0 [s], but got {args.dt}.", name="--dt", value=args.dt
        )
    kw = _disturbance_args(args)
    check_robot_args(args)
    plan_outputs(args)
    robot = robot_from_args(args)
    if args.box is not None and len(args.box) != robot.nv:
        raise InvalidParameterError(
            f"--box needs one bound per joint ({robot.nv}: {', '.join(robot.joint_names)}), "
            f"but got {len(args.box)}.",
            name="--box",
            value=args.box,
        )
    width = len(kw["disturbance_bound"].vertices[0]) if args.polytope is not None else 0
    if args.polytope is not None and width != robot.nv:
        raise InvalidParameterError(
            f"--polytope {str(args.polytope)!r} has {width} values "
            f"per vertex; the robot has {robot.nv} joints ({', '.join(robot.joint_names)}).",
            name="--polytope",
            value=args.polytope,
        )
    report = design_report(robot, dt=args.dt, **kw, **_design_kwargs(args), **_bounds_kwargs(args))
    print(report.summary())
    if args.out is not None:
        save_report(report, args.out)
        print(f"gains: {args.out}")
    return 0


# -- identify and excite (issue 14) ---------------------------------------------------------
def _add_excite(sub: Any) -> None:
    p = sub.add_parser(
        "excite",
        help="design an exciting trajectory for identification (CSV)",
        description=(
            "Optimise a finite Fourier series per joint for the condition number of the "
            "identification regressor, within the URDF's position and velocity limits and "
            "an acceleration limit; the trajectory starts and ends at rest. Writes t, q_*, "
            "v_*, a_* [s, rad, rad/s, rad/s^2] as CSV."
        ),
        formatter_class=_Formatter,
    )
    add_robot_options(p)
    p.add_argument("--out", required=True, type=Path, metavar="FILE.csv",
                   help="the trajectory (CSV)")  # fmt: skip
    p.add_argument("--duration", type=float, default=20.0, metavar="S", help="length [s]")
    p.add_argument("--period", type=float, default=10.0, metavar="S", help="period [s]")
    p.add_argument("--harmonics", type=int, default=5, metavar="N", help="harmonics per joint")
    p.add_argument("--max-acceleration", type=float, nargs="+", default=None, metavar="A",
                   help="acceleration limit [rad/s^2], one or one per joint "
                   "(default 3 x the velocity limit)")  # fmt: skip
    p.add_argument("--iterations", type=int, default=1000, metavar="N",
                   help="optimiser steps (cost evaluations)")  # fmt: skip
    add_force_option(p)
    p.set_defaults(func=_cmd_excite)


def _cmd_excite(args: argparse.Namespace) -> int:
    from ismo.identification.excite import ExcitationSettings, excite, write_trajectory

    if args.out.suffix.lower() != ".csv":
        raise InvalidParameterError(
            f"--out {str(args.out)!r} must be a .csv file.", name="--out", value=args.out
        )
    settings = ExcitationSettings(
        duration=args.duration, period=args.period, harmonics=args.harmonics,
        acceleration_limits=args.max_acceleration, iterations=args.iterations,
    )  # fmt: skip
    plan_outputs(args)
    robot = robot_from_args(args)
    traj = excite(robot, settings=settings)
    write_trajectory(traj, args.out)
    print(f"condition number: {traj.condition_number:.4g} [-]")
    print("start (and end) at rest at q0 [rad]: " + ", ".join(f"{x:.4f}" for x in traj.q0))
    print(f"wrote {args.out}")
    return 0
