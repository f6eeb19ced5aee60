"""The ``ismo`` command line: reproduce the paper, estimate from a log, design gains, bounds.

Commands::

    ismo reproduce paper [--out DIR]
    ismo estimate --urdf FILE --log FILE [--out FILE] [--plot FIGURE] [--gains FILE.toml]
                  [--observer NAME] [--locked-joint NAME ...] [--topic TOPIC] [--allow-gaps]
                  [--no-unit-check]
    ismo design-gains --urdf FILE --disturbance-bound NM --dt S [--out FILE.toml]
    ismo bounds --urdf FILE

Exit codes: 0 on success, 2 on bad usage (argparse), 1 on a failure, with a one-line reason
on stderr and no traceback for an error of the user's (any :class:`ismo.IsmoError` or
``OSError``). Output paths are checked before any work is done, so a bad ``--out`` or
``--plot`` suffix writes nothing. Run it as ``ismo ...`` or ``python -m ismo ...``.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ismo.errors import ConfigError, InvalidParameterError, IsmoError, MissingDependencyError
from ismo.observers.ismo import DEFAULT_EXTRACTION_FILTER, DEFAULT_FILTER_TIME_CONSTANT

if TYPE_CHECKING:
    from ismo.io.logs import Log
    from ismo.model.robot import Robot
    from ismo.observers.base import Observer, ObserverResult

__all__ = ["build_parser", "main", "run_observer"]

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


def _add_locked_joint(p: argparse.ArgumentParser) -> None:
    """The --locked-joint option shared by every command that loads a URDF."""
    p.add_argument(
        "--locked-joint",
        action="extend",
        nargs="+",
        default=[],
        metavar="NAME",
        help="joint of the URDF to lock at its neutral position (repeatable)",
    )


def _add_sampling(p: argparse.ArgumentParser) -> None:
    """The sampling options of the dynamics bounds (design-gains, bounds)."""
    bounds = _optional_module("ismo.design.bounds")
    default_samples = getattr(bounds, "DEFAULT_SAMPLES", None)
    p.add_argument(
        "--samples",
        type=int,
        default=None,
        metavar="N",
        help="number of configurations sampled for the bounds"
        + (f" (default: {default_samples})" if default_samples is not None else ""),
    )
    p.add_argument("--seed", type=int, default=0, help="random seed of the sampling")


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
    p.set_defaults(func=_cmd_reproduce)

    # -- estimate -------------------------------------------------------------------------
    p = sub.add_parser(
        "estimate",
        help="estimate velocity and external torque from a recorded log",
        description=(
            "Estimate joint velocity [rad/s], external joint torque [N m] and the switching "
            "function s [rad] from a recorded log of joint positions q [rad] and commanded "
            "torques tau [N m].\n\n"
            "Log formats: CSV with header t [s], q_<joint> [rad], tau_<joint> [N m] (optional "
            "truth tau_ext_<joint> [N m], v_<joint> [rad/s]; other columns are ignored and "
            "reported); NPZ with arrays t (N,), q (N, n), tau (N, n) and optional "
            "joint_names; a ROS 2 bag folder (sqlite3 or MCAP, needs ismo[ros]) with "
            "sensor_msgs/msg/JointState on /joint_states. Non-uniform timestamps are "
            "resampled to the median interval (q linearly, tau by zero-order hold).\n\n"
            "Output: CSV/NPZ with t [s], v_<joint> [rad/s], tau_ext_<joint> [N m], "
            "s_<joint> [rad]."
        ),
        formatter_class=_Formatter,
    )
    p.add_argument("--urdf", required=True, type=Path, metavar="FILE", help="robot URDF file")
    p.add_argument(
        "--log", required=True, type=Path, metavar="FILE", help="recorded log (.csv, .npz, bag)"
    )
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
        "--gains",
        type=Path,
        default=None,
        metavar="FILE.toml",
        help="observer gains in TOML (default: Table V of the paper)",
    )
    p.add_argument(
        "--observer", default="ismo", metavar="NAME", help="observer to run (see ismo.observers)"
    )
    _add_locked_joint(p)
    p.add_argument(
        "--topic",
        default=None,
        metavar="TOPIC",
        help="ROS 2 bag topic with sensor_msgs/msg/JointState (default: /joint_states)",
    )
    p.add_argument(
        "--allow-gaps",
        action="store_true",
        help="accept logs with gaps longer than --gap-threshold (bridged by interpolation)",
    )
    from ismo.io.logs import DEFAULT_GAP_THRESHOLD

    p.add_argument(
        "--gap-threshold",
        type=float,
        default=DEFAULT_GAP_THRESHOLD,
        metavar="X",
        help="largest accepted interval between samples, in multiples of the median dt [-]",
    )
    p.add_argument(
        "--no-unit-check",
        action="store_true",
        help="skip the check that positions lie near the joint limits (it catches degrees)",
    )
    p.add_argument(
        "--discretization",
        choices=["implicit", "euler"],
        default="implicit",
        help="ISMO discretisation (only for --observer ismo)",
    )
    p.add_argument(
        "--filter-time-constant",
        type=float,
        default=DEFAULT_FILTER_TIME_CONSTANT,
        metavar="S",
        help="time constant τ of the disturbance extraction filter [s] (only for --observer ismo)",
    )
    p.add_argument(
        "--extraction-filter",
        choices=["first_order", "butterworth", "critically_damped"],
        default=DEFAULT_EXTRACTION_FILTER,
        help="extraction filter of the disturbance; first_order is the paper's (25) "
        "(only for --observer ismo)",
    )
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
    p.add_argument("--urdf", required=True, type=Path, metavar="FILE", help="robot URDF file")
    p.add_argument(
        "--disturbance-bound",
        required=True,
        type=float,
        metavar="NM",
        help="bound on the external joint torque ||d_ext|| [N m]",
    )
    p.add_argument("--dt", required=True, type=float, metavar="S", help="sample period [s]")
    p.add_argument(
        "--out", type=Path, default=None, metavar="FILE.toml", help="save gains and report (TOML)"
    )
    _add_sampling(p)
    _add_locked_joint(p)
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
            "  velocity_max      sqrt(K_O/m_o) of (14) [rad/s]\n"
            "  speed_limit       largest ||v|| in the velocity set [rad/s]\n"
            "  velocity_limits   per-joint limits, or the radius of the ball [rad/s]\n"
            "  c_rel_max         bound of condition (47) per unit ||v|| [1/rad]\n"
            "  q_*, lower, upper configurations and the sampled box [rad]\n"
            "  *_sampled         the sampled-only value, same unit as without the suffix"
        ),
        formatter_class=_Formatter,
    )
    p.add_argument("--urdf", required=True, type=Path, metavar="FILE", help="robot URDF file")
    _add_sampling(p)
    _add_locked_joint(p)
    p.set_defaults(func=_cmd_bounds)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``ismo`` command line and return its exit code.

    Args:
        argv: the arguments without the program name (default ``sys.argv[1:]``).

    Returns:
        0 on success, 1 on a failure (reason on stderr), 2 on bad usage.
    """
    parser = build_parser()
    try:
        args = parser.parse_args(None if argv is None else list(argv))
    except SystemExit as exc:  # argparse: 0 for --help/--version, 2 for bad usage
        return int(exc.code) if isinstance(exc.code, int) else 2
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            code = int(args.func(args))
        for w in caught:
            _warn(str(w.message))
        return code
    except (IsmoError, OSError) as exc:
        _error(str(exc) or type(exc).__name__)
        return 1
    except KeyboardInterrupt:
        _error("interrupted.")
        return 130


def _one_line(msg: str) -> str:
    return " ".join(msg.split())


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


def _require_module(name: str, what: str) -> Any:
    mod = _optional_module(name)
    if mod is None:
        raise MissingDependencyError(
            f"{what} needs the module {name!r}, which this installation of ismo lacks; update ismo."
        )
    return mod


def _load_robot(urdf: Path, locked: Sequence[str]) -> Robot:
    from ismo.model.robot import Robot

    return Robot.from_urdf(urdf, locked_joints=tuple(locked))


# -- reproduce --------------------------------------------------------------------------------
def _cmd_reproduce(args: argparse.Namespace) -> int:
    from ismo.reproduce import reproduce_paper

    def progress(msg: str) -> None:
        print(f"  {msg} ...", flush=True)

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
def _load_gains(path: Path) -> Any:
    """Load ISMOGains from TOML: ``ismo.io.config`` if present, else a [gains] table."""
    config = _optional_module("ismo.io.config")
    loader = getattr(config, "load_gains", None)
    if loader is not None:
        return loader(path)
    tomllib = _optional_module("tomllib") or _optional_module("tomli")
    if tomllib is None:
        raise MissingDependencyError(
            "Reading TOML on Python 3.10 needs 'tomli'; install it with: pip install tomli."
        )
    from ismo.observers.gains import ISMOGains

    try:
        data = tomllib.loads(Path(path).read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"Gains file {str(path)!r} is not valid TOML: {exc}.") from exc
    table = data.get("gains", data)
    try:
        return ISMOGains(**table)
    except TypeError as exc:
        raise ConfigError(
            f"Gains file {str(path)!r}: {exc}; expected the keys alpha_s, rho_s, eps_s, gamma1, "
            "gamma2, delta_e, delta_s, delta_u (optionally in a [gains] table)."
        ) from exc


def _make_observer(args: argparse.Namespace, robot: Robot, dt: float) -> Observer:
    from ismo.observers.base import FaultSettings
    from ismo.observers.gains import ISMOGains
    from ismo.observers.ismo import IntegralSlidingModeObserver

    gains = _load_gains(args.gains) if args.gains is not None else None
    name = args.observer
    # The log was checked above (or the user turned the check off): the observer need not.
    faults = FaultSettings(check_units=False)
    if name == "ismo":
        return IntegralSlidingModeObserver(
            robot,
            gains if gains is not None else ISMOGains.paper(),
            dt,
            discretization=args.discretization,
            filter_time_constant=args.filter_time_constant,
            extraction_filter=args.extraction_filter,
            faults=faults,
        )
    registry = _optional_module("ismo.observers.registry")
    if registry is None:
        raise InvalidParameterError(
            f"Unknown observer {name!r}; this installation provides only 'ismo'."
        )
    make_observer = registry.make_observer
    if gains is not None:
        raise InvalidParameterError(
            f"--gains holds ISMO gains and applies only to --observer ismo, not {name!r}."
        )
    obs: Observer = make_observer(name, robot, dt=dt, faults=faults)
    return obs


def run_observer(
    observer: Observer, log: Log, *, progress: bool = False, **initial: Any
) -> ObserverResult:
    """Run ``observer`` over ``log``, optionally with a tqdm progress bar on stderr.

    Without a progress bar this is :meth:`Observer.estimate`; with it, the samples are fed
    one at a time through :meth:`Observer.reset` and :meth:`Observer.update`, which run
    the same per-sample code, so the numbers are the same.

    Args:
        observer: the observer, built for ``log.dt``.
        log: the recorded log.
        progress: show a progress bar (needs ``tqdm``).
        **initial: the observer's initial state, as for :meth:`Observer.reset`.

    Returns:
        The estimates, arrays of shape (N, nv).
    """
    from ismo.observers.base import ObserverResult

    t0 = float(log.t[0])
    if not progress:
        return observer.estimate(log.q, log.tau, t0=t0, **initial)
    tqdm_mod = _optional_module("tqdm")
    if tqdm_mod is None:
        raise MissingDependencyError("The progress bar needs tqdm; pip install tqdm.")
    tqdm = tqdm_mod.tqdm

    n, nv = log.q.shape
    vel = np.empty((n, nv))
    text = np.empty((n, nv))
    sl = np.empty((n, nv))
    valid = np.ones(n, dtype=bool)
    observer.reset(log.q[0], t0=t0, **initial)
    for k in tqdm(range(n), desc="estimating", unit="sample", file=sys.stderr, leave=False):
        st = observer.update(log.q[k], log.tau[k])
        vel[k], text[k], sl[k], valid[k] = st.velocity, st.tau_ext, st.sliding, st.valid
    return ObserverResult(
        t=t0 + observer.dt * np.arange(n, dtype=np.float64),
        velocity=vel,
        tau_ext=text,
        sliding=sl,
        valid=valid,
        joint_names=tuple(observer.robot.joint_names),
        observer=observer.name or type(observer).__name__,
    )


def _default_out(log_path: Path) -> Path:
    base = log_path.name if log_path.is_dir() else log_path.stem
    return log_path.parent / f"{base}_estimates.csv"


def _cmd_estimate(args: argparse.Namespace) -> int:
    from ismo.io.logs import read_log, write_estimates

    out = args.out if args.out is not None else _default_out(args.log)
    if out.suffix.lower() not in (".csv", ".npz"):
        raise InvalidParameterError(
            f"--out {str(out)!r} must end in .csv or .npz; pick one of the two formats."
        )
    if args.plot is not None:
        # Before any work: a figure format matplotlib cannot write (or no matplotlib) must
        # not surface only after the estimates were written. Imports matplotlib only here.
        from ismo.plotting import check_figure_path

        check_figure_path(args.plot, what="--plot")
    robot = _load_robot(args.urdf, args.locked_joint)
    log = read_log(
        args.log,
        robot,
        topic=args.topic,
        allow_gaps=args.allow_gaps,
        gap_threshold=args.gap_threshold,
    )
    if not args.no_unit_check:
        from ismo.model.plausibility import check_positions_plausible

        # Degrees in the log would give confident, wrong estimates: refuse them up front.
        check_positions_plausible(robot, log.q, name=f"log {log.source!r} q")
    print(
        f"log: {log.source}: {len(log)} samples, dt = {log.dt:.6g} s, "
        f"{log.duration:.3f} s, joints {', '.join(log.joint_names)}"
    )
    if log.ignored_columns:
        print(f"ignored: {', '.join(log.ignored_columns)}")
    observer = _make_observer(args, robot, log.dt)
    show = sys.stderr.isatty() and log.duration > PROGRESS_MIN_DURATION
    result = run_observer(observer, log, progress=show)
    path = write_estimates(out, result)
    print(f"estimates: {path}")
    if log.tau_ext is not None:
        err = np.sqrt(np.mean((result.tau_ext - log.tau_ext) ** 2, axis=0))
        print(
            "RMS error of tau_ext vs the log's tau_ext [N m]: "
            + ", ".join(f"{j} {e:.4g}" for j, e in zip(log.joint_names, err, strict=True))
        )
    if args.plot is not None:
        from ismo.plotting import plot_estimates

        fig = plot_estimates(
            result,
            args.plot,
            tau_ext_true=log.tau_ext,
            velocity_true=log.v,
            title=f"{observer.name or type(observer).__name__} estimates from {args.log.name}",
        )
        print(f"figure: {fig}")
    return 0


# -- design-gains and bounds ------------------------------------------------------------------
def _bounds_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    kw: dict[str, Any] = {"seed": args.seed}
    if args.samples is not None:
        if args.samples < 1:
            raise InvalidParameterError(f"--samples must be >= 1, but got {args.samples}.")
        kw["samples"] = args.samples
    return kw


def _cmd_bounds(args: argparse.Namespace) -> int:
    compute_bounds = _require_module("ismo.design.bounds", "ismo bounds").compute_bounds
    robot = _load_robot(args.urdf, args.locked_joint)
    bounds = compute_bounds(robot, **_bounds_kwargs(args))
    print(_describe(bounds))
    return 0


def _cmd_design_gains(args: argparse.Namespace) -> int:
    design = _require_module("ismo.design.rule", "ismo design-gains")
    if not args.disturbance_bound > 0:
        raise InvalidParameterError(
            f"--disturbance-bound must be > 0 [N m], but got {args.disturbance_bound}."
        )
    if not args.dt > 0:
        raise InvalidParameterError(f"--dt must be > 0 [s], but got {args.dt}.")
    robot = _load_robot(args.urdf, args.locked_joint)
    report = design.design_report(
        robot, dt=args.dt, disturbance_bound=args.disturbance_bound, **_bounds_kwargs(args)
    )
    gains = report.gains
    print(_describe(report))
    if args.out is not None:
        _save_design(args.out, gains, report)
        print(f"gains: {args.out}")
    return 0


def _save_design(path: Path, gains: Any, report: Any) -> None:
    """Write the gains (and the report) as TOML: ``ismo.io.config`` if present, else [gains]."""
    config = _optional_module("ismo.io.config")
    for name, fargs in (
        ("save_design_report", (report, path)),
        ("save_report", (report, path)),
        ("save_gains", (gains, path)),
    ):
        fn = getattr(config, name, None)
        if callable(fn):
            fn(*fargs)
            return
    lines = ['format = "ismo"', "version = 1", "", "[gains]"]
    for key, value in gains.to_dict().items():
        text = (
            "[" + ", ".join(repr(float(x)) for x in value) + "]"
            if isinstance(value, list)
            else repr(float(value))
        )
        lines.append(f"{key} = {text}")
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text("\n".join(lines) + "\n")


def _describe(obj: Any) -> str:
    """Text of a bounds/report/gains object: its own summary if it has one.

    Without one, ``to_dict()`` is printed one ``key  value  [unit]`` line per field, with
    the units of the object's ``UNITS`` mapping where it has one.
    """
    for meth in ("summary", "to_text", "format", "describe"):
        fn = getattr(obj, meth, None)
        if callable(fn):
            text = fn()
            if isinstance(text, str):
                return text
    to_dict = getattr(obj, "to_dict", None)
    if callable(to_dict):
        d = to_dict()
        units = getattr(obj, "UNITS", None) or {}
        width = max((len(str(k)) for k in d), default=0)
        return "\n".join(f"{k:<{width}}  {v}{_unit_suffix(units, k)}" for k, v in d.items())
    return str(obj)


def _unit_suffix(units: Any, key: Any) -> str:
    """``"  [unit]"`` for a key of a units mapping, ``""`` if it has none."""
    unit = units.get(key) if hasattr(units, "get") else None
    return f"  [{unit}]" if unit else ""
