"""The ``ismo identify`` and ``ismo validate`` subcommands (registered by :mod:`ismo.cli`).

``ismo identify`` fits a physically consistent model (inertials, friction, rotor inertia)
to one or several free-motion logs (``--log A --log B:635:3510``), with every option of
:func:`ismo.identify` and :class:`~ismo.identification.identify.IdentificationSettings`
on the command line, and writes the URDF, the model file (friction, armature, drive
gains), a report and a figure. With ``--drive-gains`` it estimates the drive gains of a
current-driven arm from a run without and one with a payload of known mass instead
(:mod:`ismo.identification.drive_gains`).

``ismo validate`` scores a model (URDF + ``--model-file``) on a log: per-joint RMS, the
relative error 100‖τm − τp‖/‖τm‖ and a figure (:mod:`ismo.identification.validation`).
"""

from __future__ import annotations

import argparse
import copy
from pathlib import Path
from typing import Any

import numpy as np

from ismo.cli import (
    _Formatter,
    add_log_options,
    add_robot_options,
    log_format_from_args,
    read_log_from_args,
    robot_from_args,
)
from ismo.errors import InvalidParameterError

__all__ = [
    "add_identify_parser",
    "add_parsers",
    "add_validate_parser",
    "parse_log_spec",
    "run_identify",
    "run_validate",
]


def add_parsers(sub: Any) -> None:
    """Register ``ismo identify`` and ``ismo validate`` (:data:`ismo.cli.SUBCOMMAND_MODULES`)."""
    add_identify_parser(sub)
    add_validate_parser(sub)


def parse_log_spec(spec: str) -> tuple[Path, tuple[int, int] | None]:
    """``FILE[:FIRST:LAST]`` → (path, (first, last) or None); rows counted from 1.

    Raises:
        InvalidParameterError: ``FIRST``/``LAST`` that are not whole numbers with
            1 ≤ FIRST < LAST.
    """
    parts = spec.rsplit(":", 2)
    if len(parts) == 3 and parts[1].strip().lstrip("-").isdigit():
        try:
            first, last = int(parts[1]), int(parts[2])
        except ValueError:
            raise InvalidParameterError(
                f"--log {spec!r}: the segment {parts[1]}:{parts[2]} must be two whole "
                "numbers FIRST:LAST (samples counted from 1, both included).",
                name="--log",
                value=spec,
            ) from None
        if not 1 <= first < last:
            raise InvalidParameterError(
                f"--log {spec!r}: the segment needs 1 <= FIRST < LAST (samples counted from "
                "1, both included).",
                name="--log",
                value=spec,
            )
        return Path(parts[0]), (first, last)
    return Path(spec), None


def _read_logs(args: argparse.Namespace, robot: Any, fmt: Any, specs: list[str]) -> list[Any]:
    """Each ``--log`` read with the layout options, on its own timestamps, then cut."""
    logs = []
    for spec in specs:
        path, rows = parse_log_spec(spec)
        one = copy.copy(args)
        one.log = path
        log = read_log_from_args(one, robot, fmt, resample=False)
        logs.append(log if rows is None else log.rows(*rows))
    return logs


def _check_outputs(
    args: argparse.Namespace, logs: list[str], outputs: dict[str, Path | None]
) -> None:
    """Check every output before any work, through the one output layer (``ismo.io.output``).

    An output that is an input of the command (the logs, the URDF, model, friction or
    log-format file, by device and inode) or another output is refused; an existing file
    that is not an earlier output of ismo needs ``--force``.
    """
    from ismo.io.output import OutputPlan

    inputs: list[tuple[str, Any]] = [("--log", parse_log_spec(x)[0]) for x in logs]
    for flag in ("--urdf", "--model-file", "--friction", "--log-format"):
        inputs.append((flag, getattr(args, flag[2:].replace("-", "_"), None)))
    plan = OutputPlan.for_inputs(inputs, force=getattr(args, "force", False))
    kinds = {"--out": "urdf", "--model-out": "toml", "--friction-out": "toml"}
    kinds |= {"--report": "report", "--plot": "figure"}
    for flag, out in outputs.items():
        if out is not None:
            plan.add(out, flag, kinds[flag])


def _number_or(text: str, words: tuple[str, ...], flag: str) -> float | str:
    if text in words:
        return text
    try:
        return float(text)
    except ValueError:
        raise InvalidParameterError(
            f"{flag} {text!r} is not a number or one of {', '.join(words)}.",
            name=flag,
            value=text,
        ) from None


# ---------------------------------------------------------------------- identify
def add_identify_parser(sub: Any) -> None:
    """Register ``ismo identify`` (see the module docstring)."""
    from ismo.identification.identify import CV_WEIGHTS, IdentificationSettings

    d = IdentificationSettings()
    p = sub.add_parser(
        "identify",
        help="identify a physically consistent model (inertials, friction, rotor inertia) "
        "from logs, or drive gains",
        description=(
            "Fit the robot's inertial base parameters (physically consistent, pulled toward "
            "the URDF by a prior whose weight the data choose), per-joint viscous + Coulomb "
            "+ offset friction (the Coulomb sign chosen per joint) and rotor inertias to "
            "free-motion logs, validate on held-out data and write the model: a URDF "
            "(--out) and a model file with what URDF cannot hold (--model-out: friction, "
            "armature, drive gains; read back with --model-file). With --drive-gains, "
            "estimate the drive gains K [N m/A] from an unloaded and a loaded run instead. "
            "See docs/identify.md."
        ),
        formatter_class=_Formatter,
    )
    add_robot_options(p)
    add_log_options(p, several=True)
    o = p.add_argument_group("outputs")
    o.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="FILE.urdf",
        help="the identified model (URDF, 6 significant digits); required unless --drive-gains",
    )
    o.add_argument(
        "--model-out",
        type=Path,
        default=None,
        metavar="FILE.toml",
        help="the model file: friction, rotor inertia, drive gains (exact; for --model-file)",
    )
    o.add_argument(
        "--friction-out",
        type=Path,
        default=None,
        metavar="FILE.toml",
        help="the identified friction only (TOML, for --friction)",
    )
    o.add_argument(
        "--report",
        type=Path,
        default=None,
        metavar="FILE.md",
        help="a Markdown report: condition number, RMS, parameters",
    )
    o.add_argument(
        "--plot",
        type=Path,
        default=None,
        metavar="FIGURE",
        help="measured and predicted torque per joint (needs ismo[plot])",
    )
    f = p.add_argument_group("what is fitted")
    f.add_argument(
        "--validation",
        default="time",
        metavar="time|T0,T1|none",
        help="held-out data: 'time' (the last --validation-fraction of each log), "
        "a window T0,T1 [s] (one log), or 'none'",
    )
    f.add_argument(
        "--friction-model",
        choices=["fit", "robot", "none"],
        default="fit",
        help="fit the friction, hold the robot's (--friction / --model-file), or use none",
    )
    f.add_argument(
        "--armature",
        choices=["fit", "robot"],
        default="fit",
        help="fit a rotor inertia >= 0 per joint, or hold the robot's (--model-file)",
    )
    f.add_argument(
        "--friction-only",
        action="store_true",
        help="hold the URDF's inertials (and the armature), fit friction only",
    )
    f.add_argument(
        "--payload-identify",
        default=None,
        metavar="FRAME",
        help="identify a payload at this frame instead, model held fixed",
    )
    s = p.add_argument_group("data handling and prior (IdentificationSettings)")
    s.add_argument(
        "--prior-weight",
        default=None,
        metavar="X|cv|evidence",
        help=f"weight of the pull toward the URDF [-], or chosen by the data: 'cv' "
        f"(block cross-validation over {CV_WEIGHTS[0]:g}..{CV_WEIGHTS[-1]:g}) or "
        f"'evidence' (default: {d.prior_weight})",
    )
    s.add_argument(
        "--sign-velocity",
        default=None,
        metavar="EPS|auto",
        help="ε of the Coulomb sign tanh(v/ε) [rad/s], 0 for sign(v), or 'auto' "
        f"(chosen per joint by the cross-validation; default {d.sign_velocity})",
    )
    s.add_argument(
        "--dead-band",
        type=float,
        default=None,
        metavar="RAD_S",
        help=f"Coulomb sign 0 while |v| <= this [rad/s] (default {d.dead_band:g})",
    )
    s.add_argument(
        "--cutoff",
        type=float,
        default=None,
        metavar="HZ",
        help=f"zero-phase low-pass of q̇ and τ [Hz] (default {d.cutoff:g})",
    )
    s.add_argument(
        "--filter-order",
        type=int,
        default=None,
        metavar="N",
        help=f"Butterworth order (default {d.filter_order})",
    )
    s.add_argument(
        "--condition-warning",
        type=float,
        default=None,
        metavar="X",
        help=f"warn above this condition number (default {d.condition_warning:g})",
    )
    s.add_argument(
        "--min-motion",
        type=float,
        default=None,
        metavar="RAD",
        help=f"a joint moving less (peak to peak) is not fitted [rad] (default {d.min_motion:g})",
    )
    s.add_argument(
        "--trim",
        type=float,
        default=None,
        metavar="S",
        help=f"time dropped at both ends of each log after filtering [s] (default {d.trim:g})",
    )
    s.add_argument(
        "--validation-fraction",
        type=float,
        default=None,
        metavar="X",
        help=f"share held out by the time split [-] (default {d.validation_fraction:g})",
    )
    s.add_argument(
        "--sample-rate",
        type=float,
        default=None,
        metavar="HZ",
        help=f"rate the fit decimates to [Hz] (default {d.sample_rate:g})",
    )
    s.add_argument(
        "--max-iterations",
        type=int,
        default=None,
        metavar="N",
        help=f"iterations of the consistent fit (default {d.max_iterations})",
    )
    s.add_argument(
        "--torque-hold",
        action="store_true",
        help="τ is a command held over each sample (zero-order hold) rather than a "
        "measurement (resampled linearly)",
    )
    g = p.add_argument_group("drive gains (--drive-gains)")
    g.add_argument(
        "--drive-gains",
        action="store_true",
        help="estimate the drive gains K [N m/A] instead: --log is the run without "
        "the payload, --loaded-log the same motion with it; both logs' torque "
        "columns are read as motor currents [A] (scale 1)",
    )
    g.add_argument(
        "--loaded-log", default=None, metavar="FILE[:FIRST:LAST]", help="the run with the payload"
    )
    g.add_argument(
        "--payload-mass",
        type=float,
        default=None,
        metavar="KG",
        help="the payload's known mass [kg]",
    )
    g.add_argument(
        "--gains-payload-frame",
        default=None,
        metavar="FRAME",
        help="the frame the payload is fixed to (e.g. tool0)",
    )
    from ismo.io.output import add_force_option

    add_force_option(p)
    p.set_defaults(func=run_identify)


def _settings(args: argparse.Namespace) -> Any:
    from ismo.identification.identify import IdentificationSettings

    kw: dict[str, Any] = {}
    if args.prior_weight is not None:
        kw["prior_weight"] = _number_or(args.prior_weight, ("cv", "evidence"), "--prior-weight")
    if args.sign_velocity is not None:
        kw["sign_velocity"] = _number_or(args.sign_velocity, ("auto",), "--sign-velocity")
    for name in (
        "dead_band",
        "cutoff",
        "filter_order",
        "condition_warning",
        "min_motion",
        "trim",
        "validation_fraction",
        "sample_rate",
        "max_iterations",
    ):
        value = getattr(args, name)
        if value is not None:
            kw[name] = value
    if args.torque_hold:
        kw["torque_hold"] = True
    return IdentificationSettings(**kw)


def _validation(text: str) -> Any:
    if text == "none":
        return None
    if text == "time":
        return "time"
    try:
        t0, t1 = (float(x) for x in text.split(","))
    except ValueError:
        raise InvalidParameterError(
            f"--validation {text!r} is not 'time', 'none' or a window T0,T1 [s].",
            name="--validation",
            value=text,
        ) from None
    return (t0, t1)


def run_identify(args: argparse.Namespace) -> int:
    """Run ``ismo identify``; return the exit code."""
    if args.drive_gains:
        return _run_drive_gains(args, _settings(args))
    identify_from_args(args)
    return 0


def identify_from_args(args: argparse.Namespace) -> Any:
    """Do what ``ismo identify`` does with its parsed options (``ismo batch`` runs this).

    Returns:
        The :class:`ismo.identification.identify.IdentificationResult` written.
    """
    from ismo.identification.identify import identify
    from ismo.identification.urdf import write_urdf
    from ismo.io.config import save_friction
    from ismo.io.model_file import save_model_file

    settings = _settings(args)  # option errors before any work
    if args.out is None:
        raise InvalidParameterError(
            "ismo identify needs --out FILE.urdf (the identified model), or --drive-gains.",
            name="--out",
            value=None,
        )
    if args.out.suffix.lower() != ".urdf":
        raise InvalidParameterError(
            f"--out {str(args.out)!r} must be a .urdf file.", name="--out", value=args.out
        )
    _check_outputs(
        args,
        args.log,
        {
            "--out": args.out,
            "--model-out": args.model_out,
            "--friction-out": args.friction_out,
            "--report": args.report,
            "--plot": args.plot,
        },
    )
    if args.plot is not None:  # before any work, like estimate's --plot
        from ismo.plotting import check_figure_path

        check_figure_path(args.plot, what="--plot")
    val = _validation(args.validation)
    robot = robot_from_args(args)
    fmt = log_format_from_args(args)
    logs = _read_logs(args, robot, fmt, args.log)
    res = identify(
        robot,
        logs if len(logs) > 1 else logs[0],
        friction=args.friction_model,
        payload_frame=args.payload_identify,
        validation=val,
        inertial=not args.friction_only,
        settings=settings,
        armature="robot" if args.friction_only else args.armature,
    )
    write_urdf(res.robot, args.out, digits=6)
    print(f"condition number: {res.condition_number:.4g} [-]")
    if res.selection is not None:
        print(res.selection.summary(res.robot.joint_names))
    else:
        print(f"prior weight: {res.prior_weight:g} [-] (given)")
    rms = res.rms_validation if res.rms_validation is not None else res.rms_train
    which = "validation" if res.rms_validation is not None else "train"
    print(
        f"{which} RMS per joint [N m]: "
        + ", ".join(f"{x:.4f}" for x in rms)
        + f" (mean {rms.mean():.4f})"
    )
    if res.extrapolation is not None:
        print(
            "extrapolation of the held-out samples per joint [-] (about 1: a replay of the "
            "fitted motion): " + ", ".join(f"{x:.2f}" for x in res.extrapolation)
        )
    if res.robot.armature.any():
        print(
            "rotor inertia (armature) per joint [kg m^2]: "
            + ", ".join(f"{x:.4g}" for x in res.robot.armature)
        )
    ident = [p for p in res.parameters if "[" in p.name]
    n_yes = sum(p.identified for p in ident)
    print(
        f"identified by the data: {n_yes} of {len(ident)} parameters (the others are the "
        "prior's; per parameter in --report)"
    )
    if res.payload is not None:
        pl = res.payload
        print(
            f"payload at {pl.frame!r}: mass {pl.mass:.4f} kg (std {pl.std[0]:.3g} kg), "
            f"centre of mass {np.round(pl.com, 4).tolist()} m"
        )
    if res.unidentified_joints:
        print("unidentified joints: " + ", ".join(res.unidentified_joints))
    print(f"wrote {args.out}")
    if args.model_out is not None:
        from ismo.cli import model_file_gains

        save_model_file(
            args.model_out,
            res.robot.joint_names,
            friction=res.friction,
            armature=res.robot.armature,
            drive_gains=model_file_gains(args, robot) or _format_gains(fmt, robot.nv),
            urdf=_relative(args.out, args.model_out),
        )
        print(f"wrote {args.model_out}")
    if args.friction_out is not None:
        save_friction(res.friction, res.robot.joint_names, args.friction_out)
        print(f"wrote {args.friction_out}")
    if args.report is not None:
        args.report.write_text(res.report(), encoding="utf-8")
        print(f"wrote {args.report}")
    if args.plot is not None:
        _plot_identification(res, logs, args.plot)
        print(f"wrote {args.plot}")
    return res


def _format_gains(fmt: Any, nv: int) -> tuple[float, ...] | None:
    """The log format's per-joint torque scale (drive gains) [N m/A], or None."""
    if fmt is None:
        return None
    scale = fmt.tau_scale
    return scale if isinstance(scale, tuple) and len(scale) == nv else None


def _relative(target: Path, beside: Path) -> str:
    """``target`` relative to ``beside``'s folder when it is inside it, else absolute."""
    try:
        return str(target.resolve().relative_to(beside.resolve().parent))
    except ValueError:
        return str(target.resolve())


def _plot_identification(res: Any, logs: list[Any], path: Path) -> None:
    """Measured and predicted torque per joint and their difference (:func:`_plot_torques`).

    The prediction is :func:`ismo.identification.model_torque` of the identified robot on
    the samples the fit used (the logs one after the other), so the right column is the
    error whose RMS the report gives; the held-out samples are shaded.
    """
    from ismo.identification.identify import _split_logs, model_torque, prepare_as_fitted

    data, pieces = prepare_as_fitted(logs, res)
    _, val, _, _ = _split_logs(
        data.t,
        pieces,
        res.split.validation if res.split.kind == "phase" else res.split.kind,
        res.settings,
    )
    titles = []
    for j in range(res.robot.nv):
        title = f"RMS train {res.rms_train[j]:.3f} N m"
        if res.rms_validation is not None:
            title += f", validation {res.rms_validation[j]:.3f} N m"
        titles.append(title)
    several = len(pieces) > 1
    _plot_torques(
        np.arange(len(data.t)) if several else data.t,
        data.tau,
        model_torque(res.robot, data),
        res.robot.joint_names,
        titles,
        path,
        shade=val,
        xlabel="sample (logs one after the other)" if several else "t [s]",
        labels=("measured (filtered)", "identified model"),
        heading="torque",
    )


def _plot_torques(
    x: Any,
    measured: Any,
    predicted: Any,
    names: tuple[str, ...],
    titles: list[str],
    path: Path,
    *,
    shade: Any = None,
    xlabel: str,
    labels: tuple[str, str],
    heading: str,
) -> None:
    """Per joint: measured and predicted torque [N m] (left), their difference (right)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    nv = len(names)
    fig, axes = plt.subplots(nv, 2, figsize=(11, 1.7 * nv), sharex=True, squeeze=False)
    for j in range(nv):
        left, right = axes[j]
        left.plot(x, measured[:, j], lw=0.7, label=labels[0])
        left.plot(x, predicted[:, j], lw=0.7, label=labels[1])
        left.set_ylabel(f"{names[j]}\n[N m]", fontsize=7)
        right.plot(x, measured[:, j] - predicted[:, j], lw=0.6, color="C3")
        right.axhline(0.0, color="0.5", lw=0.5)
        right.set_ylabel("error [N m]", fontsize=7)
        right.set_title(titles[j], fontsize=7, loc="right")
        for ax in (left, right):
            ax.tick_params(labelsize=7)
            if shade is not None and shade.any():
                ax.fill_between(
                    x, 0, 1, where=shade, color="0.9", zorder=0, transform=ax.get_xaxis_transform()
                )
    axes[0, 0].legend(fontsize=7, loc="upper right")
    axes[0, 0].set_title(heading, fontsize=8, loc="left")
    axes[0, 1].set_title("measured − model", fontsize=8, loc="left")
    shaded = shade is not None and shade.any()
    for ax in axes[-1]:
        ax.set_xlabel(xlabel + (" (shaded: validation)" if shaded else ""))
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# ---------------------------------------------------------------------- drive gains
def _run_drive_gains(args: argparse.Namespace, settings: Any) -> int:
    from ismo.identification.drive_gains import estimate_drive_gains
    from ismo.io.model_file import save_model_file

    missing = [
        flag
        for flag, value in (
            ("--loaded-log", args.loaded_log),
            ("--payload-mass", args.payload_mass),
            ("--gains-payload-frame", args.gains_payload_frame),
        )
        if value is None
    ]
    if missing:
        raise InvalidParameterError(
            f"--drive-gains needs {', '.join(missing)}: the run with the payload, its known "
            "mass [kg] and the frame it is fixed to.",
            name=missing[0],
            value=None,
        )
    if len(args.log) != 1:
        raise InvalidParameterError(
            "--drive-gains takes one --log (the run without the payload) and --loaded-log.",
            name="--log",
            value=args.log,
        )
    _check_outputs(
        args, [*args.log, args.loaded_log], {"--model-out": args.model_out, "--report": args.report}
    )
    robot = robot_from_args(args)
    fmt = log_format_from_args(args)
    from ismo.io.formats import DEFAULT_FORMAT

    currents = (fmt or DEFAULT_FORMAT).replace(tau_scale=1.0)
    plain = copy.copy(args)
    plain.tau_scale = [1.0]  # the model file's gains must not scale the currents either
    unloaded = _read_logs(plain, robot, currents, args.log)[0]
    loaded = _read_logs(plain, robot, currents, [args.loaded_log])[0]
    est = estimate_drive_gains(
        robot,
        unloaded,
        loaded,
        payload_mass=args.payload_mass,
        payload_frame=args.gains_payload_frame,
        settings=settings,
    )
    print("drive gains K per joint [N m/A]: " + ", ".join(f"{k:.4f}" for k in est.gains))
    print("  std [N m/A]: " + ", ".join(f"{s:.3g}" for s in est.std))
    print("fit RMS per joint [A]: " + ", ".join(f"{x:.4f}" for x in est.rms))
    if args.model_out is not None:
        save_model_file(args.model_out, robot.joint_names, drive_gains=est.gains, armature=None)
        print(f"wrote {args.model_out}")
    if args.report is not None:
        args.report.write_text(est.report(), encoding="utf-8")
        print(f"wrote {args.report}")
    return 0


# ---------------------------------------------------------------------- validate
def add_validate_parser(sub: Any) -> None:
    """Register ``ismo validate`` (see the module docstring)."""
    p = sub.add_parser(
        "validate",
        help="score a model on a free-motion log: per-joint RMS, relative error, a figure",
        description=(
            "Predict the joint torque of a free-motion log from its motion with the model "
            "(URDF, --model-file with friction, rotor inertia and drive gains) and compare "
            "it with the measured torque: per joint the RMS [N m] and the relative error "
            "100 ||tau_m - tau_p|| / ||tau_m|| [%]. Protocol 'band' (default) compares in "
            "ismo identify's filtered band; 'raw' compares with the unfiltered measured "
            "torque, q̇ and q̈ filtered (filterData.m of shamilmamedov/dynamic_calibration "
            "with --filter-order 5 --normalized-cutoff 0.15). See docs/identify.md."
        ),
        formatter_class=_Formatter,
    )
    add_robot_options(p)
    add_log_options(p, several=True)
    p.add_argument(
        "--protocol",
        choices=["band", "raw"],
        default="band",
        help="compare in the filtered band, or with the unfiltered torque",
    )
    p.add_argument(
        "--cutoff",
        type=float,
        default=None,
        metavar="HZ",
        help="the low-pass cut-off [Hz] (default 5)",
    )
    p.add_argument(
        "--normalized-cutoff",
        type=float,
        default=None,
        metavar="X",
        help="the cut-off as a share of the log's Nyquist frequency (raw protocol; "
        "0.15 in filterData.m), instead of --cutoff",
    )
    p.add_argument(
        "--filter-order",
        type=int,
        default=None,
        metavar="N",
        help="Butterworth order (default 4; 5 in filterData.m)",
    )
    p.add_argument(
        "--trim",
        type=float,
        default=None,
        metavar="S",
        help="time dropped at both ends in the band protocol [s] (default 0.5)",
    )
    p.add_argument(
        "--report",
        type=Path,
        default=None,
        metavar="FILE.md",
        help="the per-joint table as Markdown",
    )
    p.add_argument(
        "--plot",
        type=Path,
        default=None,
        metavar="FIGURE",
        help="measured and predicted torque and their difference per joint",
    )
    from ismo.io.output import add_force_option

    add_force_option(p)
    p.set_defaults(func=run_validate)


def run_validate(args: argparse.Namespace) -> int:
    """Run ``ismo validate``; return the exit code."""
    from ismo.identification.identify import IdentificationSettings
    from ismo.identification.validation import raw_cutoff, validate

    if args.cutoff is not None and args.normalized_cutoff is not None:
        raise InvalidParameterError(
            "--cutoff and --normalized-cutoff both set the cut-off; give one of them.",
            name="--normalized-cutoff",
            value=args.normalized_cutoff,
        )
    _check_outputs(args, args.log, {"--report": args.report, "--plot": args.plot})
    if args.plot is not None:
        from ismo.plotting import check_figure_path

        check_figure_path(args.plot, what="--plot")
    kw: dict[str, Any] = {}
    for name in ("cutoff", "filter_order", "trim"):
        if getattr(args, name) is not None:
            kw[name] = getattr(args, name)
    robot = robot_from_args(args)
    fmt = log_format_from_args(args)
    logs = _read_logs(args, robot, fmt, args.log)
    results = []
    for log in logs:
        cutoff = args.cutoff
        if args.normalized_cutoff is not None:
            cutoff = raw_cutoff(log, args.normalized_cutoff)
        settings = IdentificationSettings(**{**kw, **({"cutoff": cutoff} if cutoff else {})})
        res = validate(robot, log, protocol=args.protocol, settings=settings)
        results.append(res)
        print(res.report())
    if args.report is not None:
        args.report.write_text("\n".join(r.report() for r in results), encoding="utf-8")
        print(f"wrote {args.report}")
    if args.plot is not None:
        _plot_validation(results, args.plot)
        print(f"wrote {args.plot}")
    return 0


def _plot_validation(results: list[Any], path: Path) -> None:
    """Measured and predicted torque and their difference per joint, the logs in a row."""
    measured = np.concatenate([r.measured for r in results])
    predicted = np.concatenate([r.predicted for r in results])
    rms = np.sqrt(np.mean((measured - predicted) ** 2, axis=0))
    x = results[0].t - results[0].t[0] if len(results) == 1 else np.arange(measured.shape[0])
    _plot_torques(
        x,
        measured,
        predicted,
        results[0].joint_names,
        [f"RMS {v:.3f} N m" for v in rms],
        path,
        xlabel="sample (logs one after the other)" if len(results) > 1 else "t [s]",
        labels=("measured", "model"),
        heading=f"torque ({results[0].protocol} protocol)",
    )
