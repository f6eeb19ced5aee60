"""The batch engine: jobs, their hashes, their Dask futures and the summary they make.

A *job* is one single-log command on one log (``estimate``, or one observer × delay of a
``sweep``), or one robot's model (``identify``). :func:`run_job` runs on a Dask worker:
it hashes the log's bytes, skips the job when its record (``<out>/.ismo-batch/<key>.json``)
says it was done with the same input and settings hash and its output exists, and
otherwise runs the command's own function and writes the record. :func:`run` builds the
jobs, checks their options once with the command's parser, hands them to Dask
(``Client.map``), reports progress and writes the summary.

The command's functions are looked up at run time by the module name of the ``ismo``
console script (:data:`COMMAND_MODULE`), as a shell loop would run the command: this
package sits below the command line in the layer table (docs/api.md) and the command line
registers ``ismo batch``, so it cannot import it.
"""

from __future__ import annotations

import contextlib
import fnmatch
import functools
import hashlib
import importlib
import io
import json
import math
import os
import shlex
import sys
import tempfile
import threading
import time
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any

from ismo.batch.files import (
    SUMMARY_FILE,
    fs_of,
    input_hash,
    is_local,
    join_url,
    url_of,
    write_atomic,
)
from ismo.errors import InvalidParameterError, IsmoError, MissingDependencyError

__all__ = ["COMMAND_MODULE", "SUMMARY_FILE", "TASKS", "Job", "Progress", "run", "run_job"]

#: The module of the ``ismo`` console script, whose functions the jobs run.
COMMAND_MODULE = "ismo.cli"
#: The module of ``ismo identify``'s own function (``identify_from_args``).
IDENTIFY_MODULE = "ismo.identification.cli"
#: The folder of the per-job records (input and settings hash, summary rows).
RECORDS = ".ismo-batch"
#: The batch's tasks and the single-log command whose options each takes.
TASKS: Mapping[str, str] = {
    "estimate": "estimate",
    "detect": "estimate",
    "identify": "identify",
    "sweep": "estimate",
}
#: Suffixes of a list file (one log per line) rather than a log.
LIST_SUFFIXES = (".lst", ".list", ".txt")


# -- jobs -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Job:
    """One single-log command on one log, as a Dask worker runs it.

    Attributes:
        task: the batch task (a key of :data:`TASKS`).
        log: the log's URL or local path.
        key: the log's name relative to the batch's root, without suffix; it names the
            outputs (``<out>/<key>_estimates.csv``) and the record.
        robot: the robot's name in the summary (the robot table's name, else ``--robot``'s
            value or the URDF's stem).
        argv: the single-log command's options except ``--log``, ``--out`` and ``--plot``.
        out: the batch's output folder (URL or local path).
        output: the output file this job writes (URL or local path).
        plot: the figure this job writes, or None.
        settings_hash: SHA-256 of the task, the command, ``argv`` and the ismo version.
        extra_outputs: ``(option, URL)`` of further files the command writes
            (``identify``'s ``--friction-out``).
    """

    task: str
    log: str
    key: str
    robot: str
    argv: tuple[str, ...]
    out: str
    output: str
    plot: str | None = None
    settings_hash: str = ""
    extra_outputs: tuple[tuple[str, str], ...] = ()

    @property
    def command(self) -> str:
        """The single-log command: ``estimate`` or ``identify``."""
        return TASKS[self.task]

    @property
    def record(self) -> str:
        """URL of this job's record: input and settings hash and its summary rows."""
        rel = self.output[len(self.out) :].lstrip("/")
        return join_url(self.out, RECORDS, f"{rel}.json")


def settings_hash(task: str, command: str, argv: Sequence[str], version: str) -> str:
    """SHA-256 [hex] of what decides a job's output besides its input bytes."""
    blob = json.dumps(
        {"task": task, "command": command, "argv": list(argv), "ismo": version}, sort_keys=True
    )
    return hashlib.sha256(blob.encode()).hexdigest()


# -- capture of the command's printing, per thread --------------------------------------------
class _PerThread(io.TextIOBase):
    """A stream that writes to the calling thread's buffer where one is set, else to base.

    A Dask worker may run several jobs in threads; ``contextlib.redirect_stdout`` swaps the
    process's stream and is not safe there.
    """

    def __init__(self, base: Any) -> None:
        self.base = base
        self.local = threading.local()

    def _target(self) -> Any:
        return getattr(self.local, "buffer", None) or self.base

    def write(self, s: str) -> int:  # noqa: D102
        return int(self._target().write(s))

    def flush(self) -> None:  # noqa: D102
        self._target().flush()

    def isatty(self) -> bool:  # noqa: D102
        return getattr(self.local, "buffer", None) is None and bool(self.base.isatty())


_INSTALL = threading.Lock()


@contextlib.contextmanager
def _captured() -> Iterator[io.StringIO]:
    """Collect what this thread prints to stdout and stderr."""
    with _INSTALL:
        for name in ("stdout", "stderr"):
            if not isinstance(getattr(sys, name), _PerThread):
                setattr(sys, name, _PerThread(getattr(sys, name)))
    buffer = io.StringIO()
    streams: list[Any] = [sys.stdout, sys.stderr]
    before = [getattr(s.local, "buffer", None) for s in streams]
    for s in streams:
        s.local.buffer = buffer
    try:
        yield buffer
    finally:
        for s, b in zip(streams, before, strict=True):
            s.local.buffer = b


@functools.lru_cache(maxsize=1)
def _command() -> Any:
    return importlib.import_module(COMMAND_MODULE)


def _parse(command: str, argv: Sequence[str]) -> Any:
    """The single-log command's parsed options; a usage error as InvalidParameterError."""
    cli = _command()
    parser = cli.build_parser()
    with _captured() as text:
        try:
            return parser.parse_args([command, *argv])
        except SystemExit:
            pass
    lines = [ln for ln in text.getvalue().splitlines() if ln.strip()]
    raise InvalidParameterError(
        f"the options of `ismo {command}` are not valid: "
        + (lines[-1] if lines else " ".join(argv)),
        name="options",
        value=list(argv),
    )


def one_line(exc: BaseException) -> str:
    """An error as one line: the message of a user's error, else its type and message."""
    msg = " ".join(str(exc).split()) or type(exc).__name__
    return msg if isinstance(exc, (IsmoError, OSError)) else f"{type(exc).__name__}: {msg}"


# -- running one job --------------------------------------------------------------------------
@dataclass
class Outcome:
    """What :func:`run_job` hands back: the job's summary rows and how they came about.

    Attributes:
        rows: the summary rows (dicts of :data:`ismo.batch.summary.COLUMNS`).
        skipped: True when the record showed the job done with the same hashes.
        failed: True when the job's row carries an error.
        started: wall-clock time the job started on its worker [s since the epoch].
        finished: wall-clock time it ended [s since the epoch].
        command_time: time in the single-log command's function [s] (0 if skipped).
        worker: the worker process and thread, ``pid:thread``.
    """

    rows: list[dict[str, Any]]
    skipped: bool = False
    failed: bool = False
    started: float = 0.0
    finished: float = 0.0
    command_time: float = 0.0
    worker: str = ""


def _read_record(job: Job, digest: str) -> list[dict[str, Any]] | None:
    fs, path = fs_of(job.record)
    out_fs, out_path = fs_of(job.output)
    try:
        if not (fs.exists(path) and out_fs.exists(out_path)):
            return None
        with fs.open(path, "r") as f:
            record = json.load(f)
    except (OSError, ValueError):
        return None
    if record.get("input_hash") != digest or record.get("settings_hash") != job.settings_hash:
        return None
    if any(row.get("error") for row in record.get("rows", [])):
        return None
    return list(record["rows"])


@contextlib.contextmanager
def _staged(job: Job) -> Iterator[tuple[Path, Path, Path | None, dict[str, Path]]]:
    """Local paths for the command: the log, the output, the figure and extra outputs.

    On a local file system they are the real paths; on any other the log is copied to a
    temporary folder and the outputs written there are put in place at the end (each
    under a temporary name, then moved: an interrupted upload leaves no partial file).
    """
    fs, path = fs_of(job.log)
    if is_local(fs):
        extra = {opt: Path(u) for opt, u in job.extra_outputs}
        Path(job.output).parent.mkdir(parents=True, exist_ok=True)
        yield Path(path), Path(job.output), (Path(job.plot) if job.plot else None), extra
        return
    with tempfile.TemporaryDirectory(prefix="ismo-batch-") as tmp:
        name = PurePosixPath(path).name
        local_log = Path(tmp, "in", name)
        local_log.parent.mkdir()
        fs.get(path, str(local_log), recursive=fs.isdir(path))
        targets = {
            "out": (job.output, Path(tmp, "out", PurePosixPath(job.output).name)),
            **{opt: (u, Path(tmp, "out", PurePosixPath(u).name)) for opt, u in job.extra_outputs},
        }
        if job.plot:
            targets["plot"] = (job.plot, Path(tmp, "out", PurePosixPath(job.plot).name))
        Path(tmp, "out").mkdir()
        extra = {opt: targets[opt][1] for opt, _ in job.extra_outputs}
        plot = targets["plot"][1] if job.plot else None
        yield local_log, targets["out"][1], plot, extra
        for url, local in targets.values():
            if local.exists():
                write_atomic(url, local.read_bytes())


def run_job(job: Job) -> Outcome:
    """Run one job (on a Dask worker): skip it if done, else run the command; never raise.

    Returns:
        The job's summary rows; a failure is one row with its one-line error.
    """
    from ismo.batch import summary
    from ismo.design.defaults import _version

    __version__ = _version()

    started = time.time()
    worker = f"{os.getpid()}:{threading.get_ident()}"
    start = time.perf_counter()
    command_time = 0.0
    base = {
        "log": job.log,
        "key": job.key,
        "robot": job.robot,
        "task": job.task,
        "output": job.output,
        "ismo_version": __version__,
        "settings_hash": job.settings_hash,
    }
    digest = ""
    try:
        digest = input_hash(job.log)
        done = _read_record(job, digest)
        if done is not None:
            return Outcome(done, skipped=True, started=started, finished=time.time(),
                           worker=worker)  # fmt: skip
        with _staged(job) as (log_path, out_path, plot_path, extra), _captured() as text:
            argv = [*job.argv, "--log", str(log_path), "--out", str(out_path)]
            if plot_path is not None:
                argv += ["--plot", str(plot_path)]
            for opt, local in extra.items():
                argv += [opt, str(local)]
            args = _parse(job.command, argv)
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                t0 = time.perf_counter()
                if job.command == "estimate":
                    result, log, _ = _command().estimate_from_args(args)
                    command_time = time.perf_counter() - t0
                    measured = summary.estimate_rows(result, log, args, _command().comparison)
                else:
                    ident = importlib.import_module(IDENTIFY_MODULE)
                    res = ident.identify_from_args(args)
                    command_time = time.perf_counter() - t0
                    measured = summary.identify_rows(res, args)
        notes = "; ".join(dict.fromkeys(" ".join(str(w.message).split()) for w in caught))
        del text
        elapsed = time.perf_counter() - start
        rows = [
            {**base, **row, "status": "ok", "error": None, "warnings": notes or None}
            for row in measured
        ]
        for row in rows:
            row["run_time"] = elapsed
            row["input_hash"] = digest
        record = {"input_hash": digest, "settings_hash": job.settings_hash, "rows": rows}
        write_atomic(job.record, json.dumps(record, allow_nan=True).encode())
        return Outcome(rows, started=started, finished=time.time(), command_time=command_time,
                       worker=worker)  # fmt: skip
    except Exception as exc:  # a bad log is a summary row, never the batch's end
        row = {
            **base,
            "status": "failed",
            "error": one_line(exc),
            "run_time": time.perf_counter() - start,
            "input_hash": digest or None,
        }
        return Outcome([row], failed=True, started=started, finished=time.time(),
                       command_time=command_time, worker=worker)  # fmt: skip


# -- building the jobs ------------------------------------------------------------------------
def expand_logs(logs: str | Sequence[str]) -> tuple[list[str], str]:
    """The logs of a pattern, a list file or a list, and the root their names are under.

    Args:
        logs: a glob pattern (``fleet/*/*.csv``, ``s3://bucket/day/*.csv``), a list file
            (``.lst``, ``.list`` or ``.txt``: one log per line, ``#`` comments), or a list.

    Returns:
        The logs (sorted, no duplicates) and the folder their keys are relative to.

    Raises:
        InvalidParameterError: nothing matched.
    """
    if isinstance(logs, (str, os.PathLike)):
        text = os.fspath(logs)
        fs, path = fs_of(text)
        if path.endswith(LIST_SUFFIXES) and fs.isfile(path):
            with fs.open(path, "r") as f:
                listed = [ln.strip() for ln in f.read().splitlines()]
            found = [ln for ln in listed if ln and not ln.startswith("#")]
            root = None
        else:
            found = [url_of(fs, p) for p in sorted(fs.glob(path))] if _has_magic(path) else [text]
            if not _has_magic(path) and not fs.exists(path):
                found = []
            root = url_of(fs, _static_root(path)) if _has_magic(path) else None
    else:
        found, root = [os.fspath(x) for x in logs], None
    found = sorted(dict.fromkeys(found))
    if not found:
        raise InvalidParameterError(
            f"--logs {logs!r} matches no log; check the pattern (quote it, so that the shell "
            "does not expand it) or the list file.",
            name="logs",
            value=logs,
        )
    if root is None:
        parents = [PurePosixPath(fs_of(u)[1]).parent.as_posix() for u in found]
        common = os.path.commonpath(parents) if len(set(parents)) > 1 else parents[0]
        root = url_of(fs_of(found[0])[0], common)
    return found, root


def _has_magic(path: str) -> bool:
    return any(c in path for c in "*?[")


def _static_root(pattern: str) -> str:
    parts = PurePosixPath(pattern).parts
    keep: list[str] = []
    for p in parts[:-1]:
        if _has_magic(p):
            break
        keep.append(p)
    return PurePosixPath(*keep).as_posix() if keep else "."


def _key(log: str, root: str) -> str:
    path = PurePosixPath(fs_of(log)[1])
    base = PurePosixPath(fs_of(root)[1])
    try:
        rel = path.relative_to(base)
    except ValueError:
        rel = PurePosixPath(path.name)
    suffix = rel.suffix if rel.suffix.lower() in (".csv", ".npz", ".txt", ".db3", ".mcap") else ""
    return rel.as_posix()[: len(rel.as_posix()) - len(suffix)] if suffix else rel.as_posix()


def robot_options(
    log: str, key: str, robots: Mapping[str, Any] | None
) -> tuple[str | None, list[str]]:
    """The robot of a log in the robot table: its name and its command options.

    The table maps a name to ``{"logs": PATTERN, "options": "--robot panda ..."}`` (or a
    pattern to an options string); the first entry whose pattern matches the log's key,
    its path or its file name wins.
    """
    if not robots:
        return None, []
    for name, entry in robots.items():
        if isinstance(entry, str):
            pattern, options = name, entry
        else:
            pattern, options = entry["logs"], entry["options"]
        opts = shlex.split(options) if isinstance(options, str) else [str(o) for o in options]
        targets = (key, log, PurePosixPath(fs_of(log)[1]).name)
        if any(fnmatch.fnmatch(t, pattern) for t in targets):
            return (name if not isinstance(entry, str) else _robot_name(opts)), opts
    return None, []


def _robot_name(argv: Sequence[str]) -> str:
    args = list(argv)
    for flag, conv in (("--robot", str), ("--urdf", lambda s: PurePosixPath(s).stem)):
        if flag in args and args.index(flag) + 1 < len(args):
            return str(conv(args[args.index(flag) + 1]))
    return "robot"


def load_robot_table(url: str) -> dict[str, Any]:
    """Read a robot table (TOML): ``[robot.NAME]`` with ``logs`` and ``options`` each.

    Raises:
        InvalidParameterError: a missing key or no ``[robot.*]`` table.
    """
    from ismo.errors import ConfigError
    from ismo.io.config import tomllib

    fs, path = fs_of(url)
    with fs.open(path, "rb") as f:
        raw = f.read()
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"--robots {url!r} is not valid UTF-8 TOML: {exc}.") from exc
    table = data.get("robot")
    if not isinstance(table, dict) or not table:
        raise InvalidParameterError(
            f"--robots {url!r} has no [robot.NAME] tables; write one per robot with "
            "logs = 'PATTERN' and options = '--robot panda ...'.",
            name="--robots",
            value=url,
        )
    for name, entry in table.items():
        if not isinstance(entry, dict) or {"logs", "options"} - set(entry):
            raise InvalidParameterError(
                f"--robots {url!r}: [robot.{name}] needs logs = 'PATTERN' and options = "
                "'--robot NAME ...'.",
                name="--robots",
                value=url,
            )
    return dict(table)


def _pop_option(argv: list[str], flag: str) -> str | None:
    """Remove ``flag VALUE`` (or ``flag=VALUE``) from argv and return VALUE."""
    for i, a in enumerate(argv):
        if a == flag and i + 1 < len(argv):
            value = argv[i + 1]
            del argv[i : i + 2]
            return value
        if a.startswith(flag + "="):
            del argv[i]
            return a.split("=", 1)[1]
    return None


def options_to_argv(options: Mapping[str, Any]) -> list[str]:
    """Keyword options of the Python API as the command's flags.

    ``robot="panda"`` is ``--robot panda``, ``remove_subtree=["panda_hand"]`` is
    ``--remove-subtree panda_hand``, ``allow_gaps=True`` is ``--allow-gaps``; None and
    False are left out.
    """
    argv: list[str] = []
    for name, value in options.items():
        flag = "--" + name.replace("_", "-")
        if value is None or value is False:
            continue
        if value is True:
            argv.append(flag)
        elif isinstance(value, (list, tuple)):
            argv += [flag, *(str(v) for v in value)]
        else:
            argv += [flag, str(value)]
    return argv


def _delay_tag(delay: float | None) -> str:
    return "default" if delay is None else f"{1e3 * delay:g}ms"


def plan(
    logs: str | Sequence[str],
    task: str,
    out: str,
    argv: Sequence[str],
    *,
    robots: Mapping[str, Any] | None = None,
    observers: Sequence[str] | None = None,
    delays: Sequence[float | None] | None = None,
    output_format: str = "csv",
    free_motion: str | None = None,
) -> list[Job]:
    """The jobs of a batch, each with its options checked by the command's own parser.

    One job per log; per log, observer and delay for ``sweep``; per robot for ``identify``.

    Raises:
        InvalidParameterError: an unknown task, no logs, or options the command refuses.
    """
    from ismo.design.defaults import _version

    __version__ = _version()
    if task not in TASKS:
        raise InvalidParameterError(
            f"Unknown batch task {task!r}; use one of {', '.join(TASKS)}.",
            name="task",
            value=task,
        )
    if output_format not in ("csv", "npz"):
        raise InvalidParameterError(
            f"--format {output_format!r}: use csv or npz.", name="--format", value=output_format
        )
    found, root = expand_logs(logs)
    command = TASKS[task]
    base = list(argv)
    for flag in ("--log", "--out"):
        if _pop_option(base, flag) is not None:
            raise InvalidParameterError(
                f"{flag} is set by ismo batch for each log (--logs, --out DIR); drop it.",
                name=flag,
                value=flag,
            )
    plot = _pop_option(base, "--plot")
    plot_suffix = PurePosixPath(plot).suffix if plot else None
    friction = _pop_option(base, "--friction-out")
    variants: list[tuple[str | None, float | None]] = [(None, None)]
    if task == "sweep":
        if not observers:
            raise InvalidParameterError(
                "sweep needs --observers NAME ... (and --delays S ...).",
                name="--observers",
                value=observers,
            )
        if "--observer" in base or "--delay" in base:
            raise InvalidParameterError(
                "sweep sets --observer and --delay from --observers and --delays; drop them.",
                name="--observer",
                value=None,
            )
        variants = [(o, d) for o in observers for d in (delays or [None])]
    checked: dict[tuple[str, ...], None] = {}
    jobs: list[Job] = []
    by_robot: dict[str, list[tuple[str, str, list[str]]]] = {}
    for log in found:
        key = _key(log, root)
        name, robot_argv = robot_options(log, key, robots)
        opts = [*robot_argv, *base]
        if name is None:
            name = _robot_name(opts)
        by_robot.setdefault(name, []).append((log, key, opts))
        if task == "identify":
            continue
        for observer, delay in variants:
            job_argv = list(opts)
            stem = key
            if observer is not None:
                job_argv += ["--observer", observer]
                stem = f"{key}_{observer}_{_delay_tag(delay)}"
            if delay is not None:
                job_argv += ["--delay", repr(float(delay))]
            jobs.append(
                _job(
                    task,
                    command,
                    log,
                    key,
                    name,
                    job_argv,
                    out,
                    stem,
                    output_format,
                    plot_suffix,
                    __version__,
                )  # fmt: skip
            )
    if task == "identify":
        for name, members in by_robot.items():
            chosen = [m for m in members if free_motion is None or _matches(m, free_motion)]
            if not chosen:
                continue
            log, key, opts = chosen[0]
            out_file = join_url(out, f"{name}.urdf")
            extra = ((("--friction-out", join_url(out, f"{name}_friction.toml")),)
                     if friction is not None else ())  # fmt: skip
            shash = settings_hash(task, command, [*opts, *(e[0] for e in extra)], __version__)
            jobs.append(
                Job(
                    task,
                    log,
                    key,
                    name,
                    tuple(opts),
                    out,
                    out_file,
                    join_url(out, f"{name}_fit{plot_suffix}") if plot_suffix else None,
                    shash,
                    extra,
                )  # fmt: skip
            )
    for job in jobs:
        probe = list(job.argv)
        if job.command == "estimate":
            probe += ["--log", "probe.csv", "--out", "probe_estimates.csv"]
        else:
            probe += ["--log", "probe.csv", "--out", "probe.urdf"]
        if tuple(probe) not in checked:
            _parse(job.command, probe)
            checked[tuple(probe)] = None
    return jobs


def _matches(member: tuple[str, str, list[str]], pattern: str) -> bool:
    log, key, _ = member
    return any(fnmatch.fnmatch(t, pattern) for t in (key, log, PurePosixPath(log).name))


def _job(
    task: str,
    command: str,
    log: str,
    key: str,
    robot: str,
    argv: list[str],
    out: str,
    stem: str,
    output_format: str,
    plot_suffix: str | None,
    version: str,
) -> Job:
    shash = settings_hash(task, command, [*argv, f"format={output_format}",
                                          f"plot={plot_suffix}"], version)  # fmt: skip
    return Job(
        task=task,
        log=log,
        key=key,
        robot=robot,
        argv=tuple(argv),
        out=out,
        output=join_url(out, f"{stem}_estimates.{output_format}"),
        plot=join_url(out, f"{stem}_estimates{plot_suffix}") if plot_suffix else None,
        settings_hash=shash,
    )


# -- the driver -------------------------------------------------------------------------------
@dataclass
class Progress:
    """The batch's progress, as handed to the ``progress`` callback after every job.

    Attributes:
        total: jobs in the batch.
        done: jobs finished (run, skipped or failed).
        skipped: jobs skipped because their record matched.
        failed: jobs that failed.
        elapsed: time since the jobs were submitted [s].
        rate: jobs run per second, skipped ones left out [1/s].
        eta: time left at that rate [s] (NaN before the first job ran).
    """

    total: int
    done: int = 0
    skipped: int = 0
    failed: int = 0
    elapsed: float = 0.0
    rate: float = math.nan
    eta: float = math.nan

    def line(self) -> str:
        """One line: counts, throughput and ETA."""
        eta = "?" if not math.isfinite(self.eta) else f"{self.eta:.0f} s"
        rate = "?" if not math.isfinite(self.rate) else f"{60.0 * self.rate:.3g} logs/min"
        return (
            f"batch: {self.done}/{self.total} done ({self.skipped} skipped, {self.failed} "
            f"failed), {rate}, ETA {eta}"
        )


def _client(client: Any, scheduler: str | None, workers: int | None) -> tuple[Any, bool]:
    try:
        from distributed import Client
    except ModuleNotFoundError:
        raise MissingDependencyError(
            "ismo batch needs dask[distributed]; pip install 'ismo[batch]'."
        ) from None
    if client is not None or scheduler is not None:
        if workers is not None:
            raise InvalidParameterError(
                "--workers sizes the local cluster; with --scheduler (or a client) the "
                "cluster's own workers run the batch: start them with `dask worker`.",
                name="--workers",
                value=workers,
            )
    if client is not None:
        return client, False
    if scheduler is not None:
        return Client(scheduler), True
    return Client(local_cluster(workers or os.cpu_count() or 1)), True


def local_cluster(workers: int, **kwargs: Any) -> Any:
    """The batch's ``LocalCluster``: ``workers`` single-threaded processes.

    The jobs are independent and each takes seconds, so the scheduler hands every worker
    its next jobs ahead (``distributed.scheduler.worker-saturation`` = inf) instead of one
    at a time: a worker starts its next job without waiting for a round trip. The
    workers' statistical profiler (a thread sampling every 10 ms, for the dashboard's
    profile page) is off: it takes CPU time from the jobs.
    """
    import dask
    from distributed import LocalCluster

    dashboard = ":0" if importlib.util.find_spec("bokeh") is not None else None
    settings = {
        "distributed.scheduler.worker-saturation": float("inf"),
        "distributed.worker.profile.enabled": False,
    }
    with dask.config.set(settings):
        return LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=kwargs.pop("dashboard_address", dashboard),
            **kwargs,
        )


def dashboard(client: Any) -> str | None:
    """The Dask dashboard's address of ``client``'s scheduler, if it serves one."""
    try:
        services = client.scheduler_info().get("services", {})
    except Exception:  # a scheduler that does not answer has no dashboard to show
        return None
    return str(client.dashboard_link) if "dashboard" in services else None


def run(
    logs: str | Sequence[str],
    task: str,
    client: Any = None,
    *,
    out: str | os.PathLike[str],
    argv: Sequence[str] = (),
    robots: Mapping[str, Any] | str | None = None,
    observers: Sequence[str] | None = None,
    delays: Sequence[float | None] | None = None,
    output_format: str = "csv",
    free_motion: str | None = None,
    contact_free: str | None = None,
    k: float = 5.0,
    skip: float = 0.5,
    floor: float = 0.1,
    scheduler: str | None = None,
    workers: int | None = None,
    strict: bool = False,
    as_arrow: bool = False,
    progress: Callable[[Progress], None] | None = None,
    outcomes: list[Outcome] | None = None,
    **options: Any,
) -> Any:
    """Run a task over many logs on Dask and return the summary (also written to ``out``).

    Args:
        logs: a glob pattern, a list file or a list of logs (paths or fsspec URLs).
        task: ``estimate``, ``detect``, ``identify`` or ``sweep``.
        client: a ``distributed.Client``; default: a ``LocalCluster`` of ``workers``
            single-threaded processes (or ``scheduler``'s cluster), closed at the end.
        out: the output folder (a path or fsspec URL).
        argv: the single-log command's options as on its command line.
        robots: the robot table: a TOML file or a mapping, name → ``{"logs": PATTERN,
            "options": "--robot panda ..."}``.
        observers: ``sweep``: the observers (``ismo``, ``momentum``, ...).
        delays: ``sweep``: the delays [s]; None keeps each observer's own bandwidth.
        output_format: ``csv`` or ``npz``, the estimates' format.
        free_motion: ``identify``: the pattern of each robot's free-motion logs (default
            all its logs); the first in order is fitted, as ``ismo identify`` fits one log.
        contact_free: ``detect``: the pattern of the contact-free logs the thresholds are
            calibrated on, per robot (default every log of the robot).
        k: ``detect``: threshold in multiples of the contact-free RMS [-].
        skip: ``detect``: start-up time of each log left out of the calibration [s].
        floor: ``detect``: smallest threshold [N m].
        scheduler: the address of a running Dask scheduler (``tcp://host:8786``).
        workers: local worker processes (default: the CPU count).
        strict: raise :class:`ismo.errors.IsmoError` after the summary is written when
            any job failed.
        as_arrow: return a ``pyarrow.Table`` instead of a pandas DataFrame.
        progress: called with a :class:`Progress` after each job.
        outcomes: if a list, the jobs' :class:`Outcome` (timing included) are appended.
        **options: more of the command's options by keyword (``robot="panda"``,
            ``observer="momentum"``, ``allow_gaps=True``), after ``argv``.

    Returns:
        The summary (:data:`ismo.batch.summary.COLUMNS`), one row per log and joint, and
        one row with the error per failed log.

    Raises:
        InvalidParameterError: an unknown task, no logs, options the command refuses.
        IsmoError: ``strict`` and a job failed.
    """
    from ismo.batch import summary

    out_url = os.fspath(out)
    table = load_robot_table(robots) if isinstance(robots, str) else robots
    jobs = plan(logs, task, out_url, [*argv, *options_to_argv(options)], robots=table,
                observers=observers, delays=delays, output_format=output_format,
                free_motion=free_motion)  # fmt: skip
    if not jobs:
        raise InvalidParameterError(
            f"no job to run: no log matched --free-motion {free_motion!r}.",
            name="--free-motion",
            value=free_motion,
        )
    client, own = _client(client, scheduler, workers)
    try:
        state = Progress(total=len(jobs))
        link = dashboard(client)
        if progress is not None and link:
            print(f"batch: Dask dashboard at {link}", flush=True)
        done = _gather(client, jobs, state, progress)
        if outcomes is not None:
            outcomes.extend(done)
        rows = [r for o in done for r in o.rows]
        if task == "detect":
            rows = _detect(client, jobs, done, rows, contact_free, k, skip, floor)
    finally:
        if own:
            cluster = getattr(client, "cluster", None)
            client.close()
            if cluster is not None:
                cluster.close()
    result = summary.write_summary(rows, join_url(out_url, SUMMARY_FILE))
    failed = sum(o.failed for o in done)
    if strict and failed:
        raise IsmoError(
            f"{failed} of {len(jobs)} jobs failed (--strict); their errors are in "
            f"{join_url(out_url, SUMMARY_FILE)}."
        )
    return result if as_arrow else result.to_pandas()


def _gather(
    client: Any, jobs: list[Job], state: Progress, progress: Callable[[Progress], None] | None
) -> list[Outcome]:
    from distributed import as_completed

    start = time.perf_counter()
    futures = client.map(run_job, jobs, pure=False)
    index = {f.key: i for i, f in enumerate(futures)}
    outcomes: list[Outcome | None] = [None] * len(jobs)
    ran = 0
    for fut in as_completed(futures):
        job = jobs[index[fut.key]]
        try:
            o = fut.result()
        except Exception as exc:  # the worker died (out of memory, killed): a failed row
            o = Outcome([_failed_row(job, f"the worker running it was lost: {one_line(exc)}")],
                        failed=True)  # fmt: skip
        outcomes[index[fut.key]] = o
        fut.release()
        state.done += 1
        state.skipped += o.skipped
        state.failed += o.failed
        ran += not o.skipped
        state.elapsed = time.perf_counter() - start
        if ran:
            state.rate = ran / state.elapsed
            state.eta = (state.total - state.done) / state.rate
        if progress is not None:
            progress(state)
    return [o for o in outcomes if o is not None]


def _failed_row(job: Job, error: str) -> dict[str, Any]:
    return {"log": job.log, "key": job.key, "robot": job.robot, "task": job.task,
            "output": job.output, "settings_hash": job.settings_hash, "status": "failed",
            "error": error}  # fmt: skip


def _detect(
    client: Any,
    jobs: list[Job],
    outcomes: list[Outcome],
    rows: list[dict[str, Any]],
    contact_free: str | None,
    k: float,
    skip: float,
    floor: float,
) -> list[dict[str, Any]]:
    """Calibrate thresholds per robot on its contact-free estimates, then count contacts."""
    from ismo.batch import detect

    ok = [j for j, o in zip(jobs, outcomes, strict=True) if not o.failed]
    thresholds: dict[str, Any] = {}
    for robot in sorted({j.robot for j in ok}):
        members = [j for j in ok if j.robot == robot]
        free = [j for j in members if contact_free is None or _matches((j.log, j.key, []),
                                                                        contact_free)]  # fmt: skip
        thresholds[robot] = client.submit(
            detect.calibrate, [j.output for j in free or members], k, skip, floor, pure=False
        )
    counted = client.gather(
        [
            client.submit(detect.detect_contacts, j.output, thresholds[j.robot], pure=False)
            for j in ok
        ]  # fmt: skip
    )
    found = {j.output: c for j, c in zip(ok, counted, strict=True)}
    for row in rows:
        if row.get("status") == "ok" and row["output"] in found:
            count, per_joint = found[row["output"]]
            row["contacts"] = count
            row["threshold"] = per_joint.get(row.get("joint"))
    return rows
