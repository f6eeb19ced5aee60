"""``ismo batch``: a task over many logs on Dask, and ``ismo batch report DIR``.

::

    ismo batch TASK --logs PATTERN|LISTFILE --out DIR [--scheduler ADDRESS] [--workers N]
               [--robots TABLE.toml] [--strict] [--format csv|npz]
               [--observers NAME ... --delays S ...] [--free-motion PATTERN]
               [--contact-free PATTERN --k X --skip S --floor NM]
               [any option of the single-log command: --robot panda --preset franka ...]
    ismo batch report DIR [--plot FIGURE]

Registered by ``ismo.cli``; every option this parser does not know is handed to the
single-log command (``ismo estimate`` for estimate, detect and sweep; ``ismo identify``
for identify), which checks them once before any log is read.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from ismo.batch.engine import TASKS

__all__ = ["add_parser", "run"]


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``batch`` to the ``ismo`` command's subparsers."""
    p = subparsers.add_parser(
        "batch",
        help="run estimate, detect, identify or sweep over many logs on Dask",
        description=(
            "Run a task over a fleet's logs on Dask: a LocalCluster on this machine by "
            "default, a running cluster with --scheduler. Each log's output is the file the "
            "single-log command writes (same bytes); DIR/summary.parquet has a row per log "
            "and joint: samples, valid share [-], faults by kind [samples], bias and RMS "
            "against the reference column [N m], contacts, run time [s], ismo version, "
            "settings hash. A log done before with the same input and settings hash is "
            "skipped, so a killed batch rerun redoes only what was unfinished; a bad log is a "
            "summary row with its one-line error.\n\n"
            "Tasks: estimate (ismo estimate per log), detect (estimate, then contacts with "
            "thresholds calibrated per robot on its contact-free logs), identify (ismo "
            "identify, one model per robot from its first free-motion log), sweep "
            "(--observers x --delays on the same logs).\n\n"
            "Options this command does not list are the single-log command's (ismo estimate "
            "--help, ismo identify --help), e.g. --robot panda --preset franka. "
            "`ismo batch report DIR` prints the fleet's table and plots it. See "
            "docs/fleet.md."
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
        allow_abbrev=False,
    )
    p.add_argument("task", choices=[*TASKS, "report"], help="the task, or report")
    p.add_argument(
        "folder", nargs="?", default=None, metavar="DIR", help="report: the batch's output folder"
    )
    p.add_argument(
        "--logs",
        default=None,
        metavar="PATTERN|LISTFILE",
        help="the logs: a glob pattern (quoted) or fsspec URL pattern "
        "(memory://, s3://...), or a list file (.lst, .list, .txt; one per "
        "line)",
    )
    p.add_argument("--out", default=None, metavar="DIR", help="output folder (path or fsspec URL)")
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="address of a running Dask scheduler, e.g. tcp://10.0.0.5:8786 "
        "(default: a LocalCluster on this machine)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="local worker processes, one thread each (default: the CPU count)",
    )
    p.add_argument(
        "--robots",
        default=None,
        metavar="TABLE.toml",
        help="robot per log: [robot.NAME] tables with logs = 'PATTERN' and "
        "options = '--robot panda ...' (first match wins)",
    )
    p.add_argument(
        "--strict",
        action="store_true",
        help="exit 1 if any log failed (default: 0; the errors are in the summary)",
    )
    p.add_argument(
        "--format",
        default="csv",
        choices=["csv", "npz"],
        dest="output_format",
        help="format of the estimates (default: csv)",
    )
    p.add_argument(
        "--observers",
        nargs="+",
        default=None,
        metavar="NAME",
        help="sweep: the observers (ismo, momentum, ...)",
    )
    p.add_argument(
        "--delays",
        nargs="+",
        type=float,
        default=None,
        metavar="S",
        help="sweep: the delays [s] (default: each observer's own)",
    )
    p.add_argument(
        "--free-motion",
        default=None,
        metavar="PATTERN",
        help="identify: each robot's free-motion logs (default: all its logs)",
    )
    p.add_argument(
        "--contact-free",
        default=None,
        metavar="PATTERN",
        help="detect: the contact-free logs the thresholds are calibrated on "
        "(default: all the robot's logs)",
    )
    p.add_argument(
        "--k",
        type=float,
        default=5.0,
        metavar="X",
        help="detect: threshold in multiples of the contact-free RMS [-] (default: 5)",
    )
    p.add_argument(
        "--skip",
        type=float,
        default=0.5,
        metavar="S",
        help="detect: start-up time of each log left out of the calibration [s] (default: 0.5)",
    )
    p.add_argument(
        "--floor",
        type=float,
        default=0.1,
        metavar="NM",
        help="detect: smallest threshold [N m] (default: 0.1)",
    )
    p.add_argument(
        "--plot",
        default=None,
        metavar="FIGURE",
        help="report: the fleet figure (default DIR/fleet.png); a task: each "
        "log's figure, named DIR/<log>_estimates with this suffix",
    )
    p.set_defaults(func=run, forwarded=[])
    return p


def _print_progress(state: Any) -> None:
    end = "\r" if sys.stdout.isatty() and state.done < state.total else "\n"
    if end == "\n" and state.done < state.total and state.done % max(1, state.total // 20):
        return
    print(state.line(), end=end, flush=True)


def run(args: argparse.Namespace) -> int:
    """Run ``ismo batch`` and return its exit code (1 with ``--strict`` after a failure)."""
    from ismo.errors import InvalidParameterError

    if args.task == "report":
        from ismo.batch.summary import report

        if args.folder is None:
            raise InvalidParameterError(
                "ismo batch report needs the batch's folder: ismo batch report DIR.",
                name="DIR",
                value=None,
            )
        report(args.folder, plot=args.plot)
        return 0
    if args.folder is not None:
        raise InvalidParameterError(
            f"unexpected argument {args.folder!r}; a task takes its logs with --logs.",
            name="DIR",
            value=args.folder,
        )
    for flag, value in (("--logs", args.logs), ("--out", args.out)):
        if value is None:
            raise InvalidParameterError(
                f"ismo batch {args.task} needs {flag}.", name=flag, value=None
            )
    if args.workers is not None and args.workers < 1:
        raise InvalidParameterError(
            f"--workers must be >= 1, but got {args.workers}.",
            name="--workers",
            value=args.workers,
        )
    from ismo.batch.engine import SUMMARY_FILE, join_url
    from ismo.batch.engine import run as run_batch

    forwarded = list(args.forwarded)
    if args.plot is not None:
        forwarded += ["--plot", args.plot]
    df = run_batch(
        args.logs,
        args.task,
        out=args.out,
        argv=forwarded,
        robots=args.robots,
        observers=args.observers,
        delays=args.delays,
        output_format=args.output_format,
        free_motion=args.free_motion,
        contact_free=args.contact_free,
        k=args.k,
        skip=args.skip,
        floor=args.floor,
        scheduler=args.scheduler,
        workers=args.workers,
        progress=_print_progress,
    )
    logs = df.drop_duplicates(["key", "observer", "delay"])
    failed = logs[logs["status"] != "ok"]
    for _, row in failed.iterrows():
        print(f"failed: {row['log']}: {row['error']}")
    print(
        f"summary: {join_url(args.out, SUMMARY_FILE)} ({len(logs) - len(failed)} ok, "
        f"{len(failed)} failed)"
    )
    return 1 if args.strict and len(failed) else 0
