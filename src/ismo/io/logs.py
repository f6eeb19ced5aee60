"""Recorded logs in and estimates out: CSV, NPZ and ROS 2 bags (sqlite3 or MCAP).

Input logs (:func:`read_log`):

    * **CSV** with a header row: ``t`` [s], ``q_<joint>`` [rad] and ``tau_<joint>`` [N m]
      for every joint of the model, matched by joint name. Optional truth columns
      ``tau_ext_<joint>`` [N m] and ``v_<joint>`` [rad/s] (or ``velocity_<joint>``, the
      name of :attr:`Log.velocity`) are kept for comparison; every other column is ignored
      and its name is reported in :attr:`Log.ignored_columns`.
    * **NPZ** with arrays ``t`` (N,), ``q`` (N, n), ``tau`` (N, n), an optional
      ``joint_names`` (n,) that maps the columns to the model by name (without it the columns
      must be in model order), and optional truth arrays ``tau_ext`` and ``v`` (or
      ``velocity``).
    * **ROS 2 bag** (a folder with ``metadata.yaml``, sqlite3 or MCAP storage, or a single
      ``.db3``/``.mcap`` file), read with the pure-Python ``rosbags`` library (extra
      ``ismo[ros]``, no ROS install): ``sensor_msgs/msg/JointState`` messages on
      ``/joint_states`` (or ``topic``), ``position`` -> q and ``effort`` -> τ, mapped by
      ``name``. Messages that name none of the model's joints (e.g. a gripper's own
      publisher) are skipped. The time is the header stamp, or the bag time when the stamp
      is zero. A full ``velocity`` field is kept as ``v``.

Other layouts (Franka's ``q[0]``, a time column in ms, a reference of opposite sign,
one text file per signal) are described by a :class:`~ismo.io.formats.LogFormat` or a
preset (``format="franka"``); see :mod:`ismo.io.formats`.

Timestamps (:mod:`ismo.io.timestamps`). The sample period dt is the robust tick of the
timestamps (each interval counted as a whole number of ticks of the median interval), and
a period no robot log has (≥ 0.1 s or < 10 µs: a time column in ms, µs or ns read as
seconds) is refused with a hint naming the unit. Exactly repeated samples are refused,
or dropped and counted with ``repair_timestamps=True``; samples with stale positions (q
the previous sample's while the arm moves) are warned about, or dropped and counted with
it. The repair also snaps jittered
timestamps to the tick (``repair_timestamps="velocity"``: rebuilds them from Δq and the
measured velocity instead). A log whose intervals all lie within 0.1 % of dt is uniform and is
used with t_k = t_0 + k·dt. Otherwise, with ``resample=True`` (the default), it is
resampled on the grid t_0 + k·dt, k = 0 … ⌊(t_end − t_0)/dt⌋, and a
:class:`ResampledLogWarning` names the largest interval and where it is:

    * q (and the ``v``/``tau_ext`` truth) by linear interpolation between the neighbouring
      samples; continuous joints are unwrapped first, so a ±π wrap is not smeared;
    * τ by zero-order hold: the grid point takes the last command at or before it, because
      a commanded torque is held until the next command.

With ``resample=False`` the log keeps its own timestamps, and the observer's gap rules
decide (``Observer.estimate(..., t=log.t)``); the command line does this.

An interval longer than ``gap_threshold``·dt is refused with :class:`LogFormatError` unless
``allow_gaps=True``.

Output (:func:`write_estimates`), named as :class:`ismo.ObserverResult`'s fields: CSV with
the columns ``t``, ``velocity_<joint>``, ``tau_ext_<joint>``, ``sliding_<joint>``,
``valid`` and ``faults``; NPZ with the same keys (one 1-D array per column), plus the
stacked arrays ``velocity``, ``tau_ext``, ``sliding`` (N, nv) and ``joint_names``. Both are
written to a temporary file and renamed. :func:`read_estimates` reads either back into an
:class:`~ismo.ObserverResult`; it still reads the names of earlier releases (``v_<joint>``,
``s_<joint>``; NPZ ``v``, ``s``) with a :class:`DeprecationWarning`.
"""

from __future__ import annotations

import dataclasses
import errno
import math
import os
import stat
import warnings
import zipfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import NDArray

from ismo._types import FloatArray
from ismo.errors import InvalidParameterError, LogFormatError, MissingDependencyError
from ismo.io.files import open_regular
from ismo.io.formats import DEFAULT_FORMAT, LogFormat, preset
from ismo.io.output import atomic_path
from ismo.io.readers import RawLog, _read_columns, read_table
from ismo.io.readers import read_files as read_files
from ismo.io.timestamps import (
    TimestampRepairs,
    check_sample_period,
    repeated_samples,
    snap_to_tick,
    stale_positions,
    tick,
    ticks_from_velocity,
    velocity_disagreements,
)

if TYPE_CHECKING:
    from ismo.model.robot import Robot
    from ismo.observers.base import ObserverResult

__all__ = [
    "DEFAULT_GAP_THRESHOLD",
    "DEFAULT_TOPIC",
    "ESTIMATE_FIELDS",
    "Log",
    "RepeatedSamplesWarning",
    "ResampledLogWarning",
    "TimestampRepairWarning",
    "check_log_file",
    "estimates_columns",
    "log_format",
    "read_estimates",
    "read_log",
    "resample_uniform",
    "write_estimates",
    "write_log",
]

#: Largest accepted interval between samples, in units of the median interval.
DEFAULT_GAP_THRESHOLD = 10.0
#: Topic read from a ROS 2 bag when none is given.
DEFAULT_TOPIC = "/joint_states"
#: A resampled log may have at most this many times the samples of the recording.
MAX_RESAMPLED_GROWTH = 100.0
#: Intervals within this fraction of the median count as uniform (CSV round-off, jitter).
UNIFORM_RTOL = 1e-3
JOINT_STATE = "sensor_msgs/msg/JointState"


#: The named timestamp repairs besides True (snap) and False: "velocity" rebuilds the
#: times from Δq and the measured velocity, "snap" snaps them to the tick, "auto" takes
#: "velocity" when the log has a velocity and "snap" otherwise.
_REPAIRS = ("velocity", "snap", "auto")


class ResampledLogWarning(UserWarning):
    """A log with non-uniform timestamps was resampled to its sample period."""


class RepeatedSamplesWarning(UserWarning):
    """A log repeats samples exactly; ``repair_timestamps=True`` drops them."""


class TimestampRepairWarning(UserWarning):
    """A timestamp repair that the log's own data contradict.

    Snapping a clock that jitters by more than half a tick, where the log's velocity times
    the intervals differently (``repair_timestamps="velocity"`` fits).
    """


@dataclass(frozen=True)
class Log:
    """A recorded log on a uniform time grid, columns in the model's joint order.

    Attributes:
        t: sample times, shape (N,) [s]: t_k = t_0 + k·dt when the log is uniform or was
            resampled; the log's own timestamps (repaired if asked) with
            ``resample=False``.
        q: measured joint positions, shape (N, nv) [rad].
        tau: joint torques, shape (N, nv) [N m] (measured joint torque, or the command
            where the robot has no torque sensors), each held until the next sample.
        joint_names: the model's joint names, the order of every column.
        source: the file or folder the log was read from.
        dt: sample period [s], the robust tick of the recording
            (:func:`ismo.io.timestamps.tick`).
        tau_ext: reference (true, or separately estimated) external torque, shape
            (N, nv) [N m], if the log has it; NaN where the log had none.
        velocity: true (or measured) joint velocity, shape (N, nv) [rad/s], if the log has
            it (``v`` is its deprecated alias).
        ignored_columns: CSV columns / NPZ keys / bag joints that were not used.
        resampled: True if the timestamps were not uniform and the log was resampled.
        max_interval: the largest interval between samples after repairs [s].
        repairs: what was done to the timestamps (repeated samples dropped, jitter
            snapped), or None when nothing was asked.
        format: the name of the log format it was read with.
    """

    t: FloatArray
    q: FloatArray
    tau: FloatArray
    joint_names: tuple[str, ...]
    source: str
    dt: float
    tau_ext: FloatArray | None = None
    velocity: FloatArray | None = None
    ignored_columns: tuple[str, ...] = field(default=())
    resampled: bool = False
    max_interval: float = 0.0
    repairs: TimestampRepairs | None = None
    format: str = "ismo"

    def __len__(self) -> int:
        """Return the number of samples N."""
        return int(self.t.shape[0])

    @property
    def v(self) -> FloatArray | None:
        """Deprecated name of :attr:`velocity` [rad/s]; removed in the next release."""
        warnings.warn(
            "Log.v is deprecated and will be removed in the next release; use "
            ".velocity "
            "(the name ObserverResult uses for the joint velocity).",
            DeprecationWarning,
            stacklevel=2,
        )
        return self.velocity

    @property
    def duration(self) -> float:
        """Time covered by the log, t_{N-1} − t_0 [s]."""
        return float(self.t[-1] - self.t[0])

    def rows(self, first: int, last: int) -> Log:
        """The samples ``first`` to ``last`` of the log, **counted from 1, both included**.

        Rows as a person and MATLAB count them (``traj(635:3510, :)`` is
        ``log.rows(635, 3510)``, the Python slice ``[634:3510]``); ``ismo identify --log
        FILE:635:3510`` uses this. Every per-sample array is sliced; the rest is kept.

        Raises:
            InvalidParameterError: ``first < 1``, ``last > len(log)`` or fewer than two rows.
        """
        from ismo.errors import InvalidParameterError

        n = len(self)
        if not (isinstance(first, int) and isinstance(last, int) and 1 <= first < last <= n):
            raise InvalidParameterError(
                f"rows {first!r}:{last!r} of {self.source!r} are not a segment of its {n} "
                f"samples; give 1 <= first < last <= {n} (rows counted from 1, both included).",
                name="rows",
                value=(first, last),
            )
        sl = slice(first - 1, last)
        return dataclasses.replace(
            self,
            t=self.t[sl],
            q=self.q[sl],
            tau=self.tau[sl],
            tau_ext=None if self.tau_ext is None else self.tau_ext[sl],
            velocity=None if self.velocity is None else self.velocity[sl],
        )


# -- format detection -----------------------------------------------------------------------
def log_format(path: str | Path, layout: str = "table") -> str:
    """Return ``"csv"``, ``"npz"``, ``"rosbag"`` or ``"files"`` for a log path.

    A ``.csv`` file is a table. A folder is a ROS 2 bag, unless
    ``layout`` is ``"files"`` (one text file per signal); a ``.db3``/``.mcap`` file is a bag.

    Raises:
        LogFormatError: the suffix is none of the supported ones.
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if p.is_dir():
        if layout == "files":
            return "files"
        if not (p / "metadata.yaml").is_file():
            raise LogFormatError(
                f"Log {str(p)!r} is a folder but not a ROS 2 bag (it has no metadata.yaml); "
                "give a .csv or .npz file, a bag folder, or for a folder of one text file per "
                "signal --preset gaz or a --log-format with layout = 'files'."
            )
        return "rosbag"
    if suffix in (".db3", ".mcap"):
        return "rosbag"
    if suffix == ".csv":
        return "csv"
    if suffix == ".npz":
        return "npz"
    raise LogFormatError(
        f"Log {str(p)!r} has an unsupported format {suffix or '(no suffix)'!r}; use a .csv "
        "file, a .npz file, a folder of text files (--preset gaz), or a ROS 2 bag folder "
        "(sqlite3 or MCAP)."
    )


# -- reading --------------------------------------------------------------------------------
def read_log(
    path: str | Path,
    robot: Robot,
    *,
    format: LogFormat | str | None = None,
    topic: str | None = None,
    allow_gaps: bool = False,
    gap_threshold: float = DEFAULT_GAP_THRESHOLD,
    resample: bool = True,
    repair_timestamps: bool | Literal["velocity", "snap", "auto"] = False,
) -> Log:
    """Read a recorded log and map its columns to ``robot``'s joints.

    Args:
        path: a ``.csv``/``.txt`` table or ``.npz`` file, a folder of text files (a
            ``"files"`` format), or a ROS 2 bag (folder, ``.db3`` or ``.mcap``).
        robot: the model whose joints the log must contain.
        format: the layout of a table or folder: a :class:`~ismo.io.formats.LogFormat`,
            a preset name (``"franka"``, ``"gaz"``), or None for the layout of the module
            docstring. NPZ files and bags have a fixed layout and take no format.
        topic: ROS 2 bag topic of the ``sensor_msgs/msg/JointState`` messages; default
            ``/joint_states``. Only for bags.
        allow_gaps: accept intervals longer than ``gap_threshold``·dt.
        gap_threshold: largest accepted interval, in units of the tick dt [-].
        resample: put a non-uniform log on the uniform grid (module docstring); with False
            the log keeps its own timestamps, for an observer that handles gaps itself
            (``Observer.estimate(..., t=log.t)``).
        repair_timestamps: drop exactly repeated samples and samples with stale positions
            and snap jittered timestamps to the tick (:mod:`ismo.io.timestamps`); the
            repairs are in :attr:`Log.repairs`. Without it a log with repeated samples at
            one time is refused, and repeated or stale samples are warned about
            (:class:`RepeatedSamplesWarning`). ``"velocity"``: drop repeated and stale
            samples and rebuild the timestamps from Δq and the log's measured
            velocity instead (:func:`ismo.io.timestamps.ticks_from_velocity`; needs a
            velocity column), for a logger whose own clock jitters.

    Returns:
        The log, columns in ``robot.joint_names`` order.

    Raises:
        FileNotFoundError: the path does not exist (a :class:`LogFormatError`).
        LogFormatError: unknown format, a missing column (the message lists the log's
            columns and a fitting preset), unreadable numbers, non-finite values,
            repeated samples, timestamps that do not increase, a sample period no robot
            log has (a time column in ms, µs or ns read as seconds), or a gap longer than
            the threshold.
        MissingDependencyError: a ROS 2 bag was given but ``rosbags`` is not installed.
    """
    if not (isinstance(gap_threshold, (int, float)) and gap_threshold > 1.0):
        raise InvalidParameterError(
            f"gap_threshold must be a number > 1 (a multiple of the median interval), "
            f"but got {gap_threshold!r}.",
            name="gap_threshold",
            value=gap_threshold,
        )
    if not (isinstance(repair_timestamps, bool) or repair_timestamps in _REPAIRS):
        raise InvalidParameterError(
            "repair_timestamps must be True, False, 'velocity', 'snap' or 'auto', but got "
            f"{repair_timestamps!r}.",
            name="repair_timestamps",
            value=repair_timestamps,
        )
    fmt_given = format is not None
    if isinstance(format, str):
        fmt = preset(format)
    elif format is None:
        fmt = DEFAULT_FORMAT
    elif isinstance(format, LogFormat):
        fmt = format
    else:
        raise InvalidParameterError(
            f"format must be a LogFormat, a preset name or None, but got {format!r}.",
            name="format",
            value=format,
        )
    p = Path(path)
    _check_log_path(p)
    kind = log_format(p, fmt.layout)
    if topic is not None and kind != "rosbag":
        raise InvalidParameterError(
            f"topic={topic!r} only applies to ROS 2 bags, but {str(p)!r} is a {kind} file; "
            "drop the topic.",
            name="topic",
            value=topic,
        )
    if fmt_given and kind in ("npz", "rosbag"):
        raise InvalidParameterError(
            f"Log {str(p)!r} is a {kind} log, which has a fixed layout; a log format "
            f"({fmt.name!r}) applies only to CSV/text tables and folders of text files.",
            name="format",
            value=format,
        )
    if fmt.layout == "files" and kind != "files":
        raise LogFormatError(
            f"The log format {fmt.name!r} describes a folder of text files, but {str(p)!r} "
            "is a file; pass the folder."
        )
    if kind == "csv":
        raw = read_table(p, robot.joint_names, fmt)
    elif kind == "files":
        raw = read_files(p, robot.joint_names, fmt)
    elif kind == "npz":
        raw = _read_npz(p, robot)
    else:
        raw = _read_rosbag(p, robot, topic or DEFAULT_TOPIC)
    return _finish(
        raw,
        robot,
        str(p),
        allow_gaps=allow_gaps,
        gap_threshold=gap_threshold,
        fmt=fmt,
        resample=resample,
        repair=repair_timestamps,
    )


def check_log_file(path: str | Path, layout: str = "table") -> None:
    """Refuse a log that cannot be read, before any model is loaded (cheap, bounded).

    The checks of :func:`read_log` that need no robot: the path exists and is a regular
    file or a folder (not a FIFO, a device or a link loop), its format is known, a table's
    first line is at most :data:`ismo.io.readers.MAX_HEADER_BYTES`, and an NPZ's used
    arrays have readable headers within :data:`MAX_NPZ_ARRAY_BYTES` (read from the
    archive's directory and each array's header, nothing decompressed beyond them).

    Raises:
        LogFormatError: as :func:`read_log` would for these.
    """
    from ismo.io.readers import MAX_HEADER_BYTES

    p = Path(path)
    _check_log_path(p)
    kind = log_format(p, layout)
    if kind == "csv":
        with open_regular(p, "Log") as fh:
            if len(fh.readline(MAX_HEADER_BYTES + 1)) > MAX_HEADER_BYTES:
                raise LogFormatError(
                    f"Log {str(p)!r}: its first line is longer than {MAX_HEADER_BYTES} bytes "
                    "(the limit of a header row), so it is no CSV header; give a CSV file "
                    "with one header row naming the columns."
                )
    elif kind == "npz":
        _load_npz(p, "Log", "", (), headers=_NPZ_LOG_KEYS)


class _LogNotFoundError(LogFormatError, FileNotFoundError):
    """The log path does not exist."""


def _check_log_path(p: Path) -> None:
    """Refuse a missing path, a link loop, and anything but a regular file or a folder."""
    try:
        mode = os.stat(p).st_mode
    except OSError as exc:
        if exc.errno == errno.ENOENT:
            raise _LogNotFoundError(f"Log {str(p)!r} does not exist; check the path.") from None
        if exc.errno == errno.ELOOP:
            raise LogFormatError(
                f"Log {str(p)!r} is a symbolic link loop; point the link at a real file."
            ) from None
        raise LogFormatError(
            f"Log {str(p)!r} cannot be read ({exc.strerror or exc}); check the path."
        ) from None
    if not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)):
        kind = "a FIFO (named pipe)" if stat.S_ISFIFO(mode) else "a device or socket"
        raise LogFormatError(
            f"Log {str(p)!r} is {kind}; ismo reads regular files and folders only (a pipe "
            "or device could block or never end). Save the data to a file and pass that."
        )


_Raw = RawLog


def _missing(kind: str, source: Path, missing: Sequence[str], expected: Sequence[str]) -> None:
    raise LogFormatError(
        f"Log {str(source)!r} lacks {kind} {', '.join(repr(m) for m in missing)}; the model "
        f"expects: {', '.join(expected)}. Check the joint names or pass --locked-joint for "
        "joints the log does not record."
    )


#: The keys of an NPZ log that are read; every other array is listed, never decompressed.
_NPZ_LOG_KEYS = ("t", "q", "tau", "tau_ext", "v", "velocity", "joint_names")


def _read_npz(path: Path, robot: Robot) -> _Raw:
    names = robot.joint_names
    arrays, others = _load_npz(
        path, "Log", "; write it with numpy.savez(path, t=..., q=..., tau=...)", _NPZ_LOG_KEYS
    )
    missing = [k for k in ("t", "q", "tau") if k not in arrays]
    if missing:
        raise LogFormatError(
            f"Log {str(path)!r} lacks the array(s) {missing}; an NPZ log needs 't' (N,) [s], "
            "'q' (N, n) [rad], 'tau' (N, n) [N m] and optionally 'joint_names' (n,)."
        )
    t = _float_array(path, "t", arrays["t"]).reshape(-1)
    n = t.shape[0]
    # The velocity is "v", or "velocity" (ObserverResult's name) when there is no "v".
    vkey = "v" if "v" in arrays or "velocity" not in arrays else "velocity"
    ignored: list[str] = [
        k for k in arrays if k not in ("t", "q", "tau", "tau_ext", vkey, "joint_names")
    ] + list(others)
    if "joint_names" in arrays:
        file_names = [str(x) for x in np.asarray(arrays["joint_names"]).reshape(-1)]
        missing_j = [j for j in names if j not in file_names]
        if missing_j:
            _missing("the joint(s)", path, missing_j, names)
        order = [file_names.index(j) for j in names]
        ignored += [f"joint {j!r}" for j in file_names if j not in names]
    else:
        file_names = list(names)
        order = list(range(len(names)))

    def cols(key: str) -> FloatArray:
        a = _float_array(path, key, arrays[key])
        if a.ndim == 1 and len(file_names) == 1:
            a = a.reshape(-1, 1)
        if a.ndim != 2 or a.shape != (n, len(file_names)):
            raise LogFormatError(
                f"Log {str(path)!r}: array {key!r} has shape {a.shape}, expected "
                f"({n}, {len(file_names)}) (one row per time in 't', one column per joint"
                f"{' in joint_names' if 'joint_names' in arrays else ' of the model'})."
            )
        return a[:, order]

    return _Raw(
        t=t,
        q=cols("q"),
        tau=cols("tau"),
        tau_ext=cols("tau_ext") if "tau_ext" in arrays else None,
        v=cols(vkey) if vkey in arrays else None,
        ignored=tuple(ignored),
    )


#: Largest array read from an NPZ file, decompressed [bytes] (ten hours of a 7-joint
#: arm at 1 kHz in float64 is 2 GB); a larger header is refused before anything is read.
MAX_NPZ_ARRAY_BYTES = 1 << 31


def _load_npz(
    path: Path, what: str, hint: str, keys: Sequence[str], *, headers: Sequence[str] = ()
) -> tuple[dict[str, NDArray[Any]], tuple[str, ...]]:
    """The arrays ``keys`` of an NPZ file (those it has), and the names of the others.

    The file is opened once; each used array's ``.npy`` header is read first, and an array
    whose shape and dtype need more than :data:`MAX_NPZ_ARRAY_BYTES`, or whose dtype holds
    Python objects, is refused before it is decompressed; arrays not in ``keys`` are never
    decompressed (a compression bomb among them costs nothing). A damaged file is a
    LogFormatError naming ``what`` and ``hint``.
    """
    fh = open_regular(path, what)
    try:
        with fh:
            magic = fh.read(6)
            fh.seek(0)
            if magic == b"\x93NUMPY":
                raise LogFormatError(
                    f"{what} {str(path)!r} is a single .npy array, not an .npz archive of "
                    f"named arrays{hint}."
                )
            with zipfile.ZipFile(fh) as z:
                members = {i.filename[:-4]: i for i in z.infolist() if i.filename.endswith(".npy")}
                for k in headers:  # only checked: shape, dtype and size from the header
                    if k in members:
                        _npy_member(z, members[k], path, what, read=False)
                out = {k: _npy_member(z, members[k], path, what) for k in keys if k in members}
                return out, tuple(k for k in members if k not in keys)
    except LogFormatError:
        raise
    except (ValueError, OSError, EOFError, zipfile.BadZipFile, KeyError, RuntimeError) as exc:
        # zipfile and numpy raise all of these for truncated or corrupted archives
        raise LogFormatError(
            f"{what} {str(path)!r} is not a readable .npz file ({type(exc).__name__}: {exc}){hint}."
        ) from None


def _npy_member(
    z: zipfile.ZipFile, info: zipfile.ZipInfo, path: Path, what: str, *, read: bool = True
) -> NDArray[Any]:
    """One ``.npy`` member of an archive, its size checked from its header first."""
    fmt = np.lib.format
    key = info.filename[:-4]
    with z.open(info) as f:
        version = fmt.read_magic(f)
        if version == (1, 0):
            shape, fortran, dtype = fmt.read_array_header_1_0(f, max_header_size=10000)
        else:
            shape, fortran, dtype = fmt.read_array_header_2_0(f, max_header_size=10000)
        if dtype.hasobject:
            raise LogFormatError(
                f"{what} {str(path)!r}: array {key!r} holds Python objects (dtype {dtype}); "
                "save numbers (and joint names as a string array)."
            )
        count = math.prod(int(x) for x in shape)
        size = count * dtype.itemsize
        if size > MAX_NPZ_ARRAY_BYTES:
            raise LogFormatError(
                f"{what} {str(path)!r}: array {key!r} claims shape {shape} of {dtype} "
                f"({size:.3g} bytes), more than the {MAX_NPZ_ARRAY_BYTES:.3g} bytes ismo reads "
                "from one array; split the log."
            )
        if not read:
            return np.empty(0, dtype=dtype)
        data = f.read(size)
    if len(data) != size:
        raise LogFormatError(
            f"{what} {str(path)!r}: array {key!r} is truncated ({len(data)} of {size} bytes); "
            "write the file again."
        )
    a = np.frombuffer(data, dtype=dtype, count=count) if count else np.empty(0, dtype=dtype)
    return a.reshape(shape, order="F" if fortran else "C")


#: Largest magnitude accepted in a log's columns; beyond it a value is a broken cell,
#: not a joint position [rad], torque [N m], velocity [rad/s] or time [s].
MAX_LOG_VALUE = 1e9


def _float_array(path: Path, key: str, a: NDArray[Any]) -> FloatArray:
    if np.iscomplexobj(a):
        raise LogFormatError(
            f"Log {str(path)!r}: array {key!r} is complex (dtype {a.dtype}); positions, "
            "torques and times must be real numbers."
        )
    if key != "joint_names" and (
        a.dtype.kind not in "fiu" or (a.dtype.kind == "f" and a.dtype.itemsize < 4)
    ):
        raise LogFormatError(
            f"Log {str(path)!r}: array {key!r} has dtype {a.dtype}; times, positions and "
            "torques must be numbers stored as float32 or wider (float16 keeps 3 digits: a "
            "position error of milliradians), or integers for times and torques. Convert "
            "with a.astype(numpy.float64)."
        )
    if key in ("q", "v", "velocity") and a.dtype.kind != "f":
        raise LogFormatError(
            f"Log {str(path)!r}: array {key!r} has the integer dtype {a.dtype}; positions "
            "[rad] and velocities [rad/s] must be float32 or wider."
        )
    try:
        return np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise LogFormatError(
            f"Log {str(path)!r}: array {key!r} is not numeric (dtype {a.dtype})."
        ) from exc


def _rosbags() -> Any:
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError as exc:
        raise MissingDependencyError(
            "Reading ROS 2 bags needs the 'rosbags' package; install it with: "
            "pip install 'ismo[ros]'."
        ) from exc
    return AnyReader, Stores, get_typestore


def _read_rosbag(path: Path, robot: Robot, topic: str) -> _Raw:
    any_reader, stores, get_typestore = _rosbags()
    names = robot.joint_names
    ts: list[float] = []
    qs: list[list[float]] = []
    taus: list[list[float]] = []
    vs: list[list[float]] | None = []
    others: set[str] = set()
    try:
        reader_cm = any_reader([path], default_typestore=get_typestore(stores.ROS2_HUMBLE))
        with reader_cm as reader:
            conns = [c for c in reader.connections if c.topic == topic]
            if not conns:
                found = sorted(f"{c.topic} ({c.msgtype})" for c in reader.connections) or ["(none)"]
                raise LogFormatError(
                    f"Bag {str(path)!r} has no topic {topic!r}; its topics are: "
                    f"{', '.join(found)}. Pass the JointState topic with --topic."
                )
            bad = [c.msgtype for c in conns if c.msgtype != JOINT_STATE]
            if bad:
                raise LogFormatError(
                    f"Bag {str(path)!r}: topic {topic!r} carries {bad[0]}, not {JOINT_STATE}."
                )
            for k, (conn, stamp_ns, raw) in enumerate(reader.messages(connections=conns)):
                msg = reader.deserialize(raw, conn.msgtype)
                mnames = list(msg.name)
                idx = {j: i for i, j in enumerate(mnames)}
                if not any(j in idx for j in names):
                    others.update(mnames)
                    continue
                missing = [j for j in names if j not in idx]
                if missing:
                    _missing(f"(message {k}) the joint(s)", path, missing, names)
                pos = np.asarray(msg.position, dtype=float)
                eff = np.asarray(msg.effort, dtype=float)
                if pos.shape[0] != len(mnames) or eff.shape[0] != len(mnames):
                    raise LogFormatError(
                        f"Bag {str(path)!r}, message {k} on {topic!r}: 'position' has "
                        f"{pos.shape[0]} and 'effort' {eff.shape[0]} entries for "
                        f"{len(mnames)} names; the observer needs position [rad] and the "
                        "commanded effort [N m] of every joint."
                    )
                sel = [idx[j] for j in names]
                stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
                ts.append(stamp if stamp > 0 else 1e-9 * stamp_ns)
                qs.append(pos[sel].tolist())
                taus.append(eff[sel].tolist())
                vel = np.asarray(msg.velocity, dtype=float)
                if vs is not None and vel.shape[0] == len(mnames):
                    vs.append(vel[sel].tolist())
                else:
                    vs = None
                others.update(j for j in mnames if j not in names)
    except LogFormatError:
        raise
    except Exception as exc:  # rosbags raises several unrelated types for a bad bag
        raise LogFormatError(
            f"Bag {str(path)!r} could not be read by rosbags: {type(exc).__name__}: {exc}"
        ) from exc
    if not ts:
        raise LogFormatError(
            f"Bag {str(path)!r}: no JointState message on {topic!r} names the model's joints "
            f"({', '.join(names)})."
        )
    return _Raw(
        t=np.asarray(ts),
        q=np.asarray(qs),
        tau=np.asarray(taus),
        tau_ext=None,
        v=np.asarray(vs) if vs else None,
        ignored=tuple(f"joint {j!r}" for j in sorted(others)),
    )


def _rows(
    keep: NDArray[np.bool_],
    t: FloatArray,
    q: FloatArray,
    tau: FloatArray,
    text: FloatArray | None,
    v: FloatArray | None,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray | None, FloatArray | None]:
    """The rows ``keep`` of a log's signals (t, q, τ, reference, v; None stays None)."""
    return (
        t[keep],
        q[keep],
        tau[keep],
        None if text is None else text[keep],
        None if v is None else v[keep],
    )


def _finish(
    raw: _Raw,
    robot: Robot,
    source: str,
    *,
    allow_gaps: bool,
    gap_threshold: float,
    fmt: LogFormat = DEFAULT_FORMAT,
    resample: bool = True,
    repair: bool | str = False,
) -> Log:
    names = robot.joint_names
    arrays = {"t": raw.t.reshape(-1, 1), "q": raw.q, "tau": raw.tau}
    if raw.v is not None:
        arrays["v"] = raw.v
    if raw.tau_ext is not None:
        # A NaN reference voids the reference at that sample (nothing to compare with);
        # an infinite one is a broken log.
        arrays["tau_ext"] = np.where(np.isnan(raw.tau_ext), 0.0, raw.tau_ext)
    for key, a in arrays.items():
        bad = ~np.isfinite(a)
        if bad.any():
            row, c = divmod(int(np.flatnonzero(bad)[0]), a.shape[1])
            what = "t" if key == "t" else f"{key}_{names[c]}"
            raise LogFormatError(
                f"Log {source!r}: sample {row} of {what!r} is {float(a[row, c])!r}; remove "
                "or interpolate non-finite values first."
            )
        if key == "t":
            continue  # epoch times in ns are large; the sample-period check bounds t
        big = np.abs(a) > MAX_LOG_VALUE
        if big.any():
            row, c = divmod(int(np.flatnonzero(big)[0]), a.shape[1])
            raise LogFormatError(
                f"Log {source!r}: sample {row} of {key + '_' + names[c]!r} is "
                f"{float(a[row, c])!r}, beyond {MAX_LOG_VALUE:g} in magnitude, which no joint "
                "position, torque or velocity reaches: a broken cell. Fix or remove that row."
            )
    t, q, tau, text, v = raw.t, raw.q, raw.tau, raw.tau_ext, raw.v
    row = np.arange(t.shape[0])  # each kept sample's row in the log
    repairs: TimestampRepairs | None = None
    same = repeated_samples(q, tau, v, text)
    dup_rows = same & np.concatenate(([False], t[1:] == t[:-1]))
    n_same = int(np.count_nonzero(same))
    if n_same and not repair:
        if dup_rows.any():
            k = int(np.flatnonzero(dup_rows)[0])
            raise LogFormatError(
                f"Log {source!r}: timestamps must increase, but sample {k} repeats sample "
                f"{k - 1} (same time and values; {int(np.count_nonzero(dup_rows))} duplicated "
                "row(s) in all); pass --repair-timestamps (repair_timestamps=True) to drop "
                "repeated samples, or sort the log or drop duplicates."
            )
        k = int(np.flatnonzero(same)[0])
        warnings.warn(
            f"Log {source!r} has {n_same} exactly repeated sample(s) (every signal equal to "
            f"the previous sample's, first at sample {k}): a logger that wrote the same state "
            "twice makes the observer see a standstill and then a jump. Pass "
            "--repair-timestamps (repair_timestamps=True) to drop them.",
            RepeatedSamplesWarning,
            stacklevel=3,
        )
    elif n_same:
        t, q, tau, text, v = _rows(~same, t, q, tau, text, v)
        row = row[~same]
    # Stale positions among the samples that are not exact repeats (those are gone already
    # when repairing).
    rows = np.flatnonzero(~same) if n_same and not repair else np.arange(q.shape[0])
    stale = stale_positions(q[rows])
    n_stale = int(np.count_nonzero(stale))
    if n_stale and not repair:
        k = int(rows[np.flatnonzero(stale)[0]])
        warnings.warn(
            f"Log {source!r} has {n_stale} sample(s) with stale positions (q equal to the "
            f"previous sample's on every joint while the arm moves, first at sample {k}): "
            "the observer sees the arm stop for one sample and then jump. Pass "
            "--repair-timestamps (repair_timestamps=True) to drop them.",
            RepeatedSamplesWarning,
            stacklevel=3,
        )
    elif n_stale:
        t, q, tau, text, v = _rows(~stale, t, q, tau, text, v)
        row = row[~stale]
    if t.shape[0] < 2:
        raise LogFormatError(
            f"Log {source!r} has {t.shape[0]} sample(s); a log needs at least 2, because the "
            "sample period dt is inferred from its timestamps. To run an observer on single "
            "samples, call Observer.reset() and Observer.update() with a known dt."
        )
    with np.errstate(over="ignore"):  # t spanning > 1.8e308 s: refused below as non-finite
        d = np.diff(t)
    nonpos = np.flatnonzero(d <= 0.0)
    if nonpos.size:
        k = int(nonpos[0])
        raise LogFormatError(
            f"Log {source!r}: timestamps must increase, but sample {k + 1} "
            f"(t = {float(t[k + 1]):.9g} s) does not come after sample {k} "
            f"(t = {float(t[k]):.9g} s); sort the log or drop duplicates."
        )
    dt = tick(t)
    if not (math.isfinite(dt) and math.isfinite(float(d.max())) and dt > 0.0):
        raise LogFormatError(
            f"Log {source!r}: the timestamps (t_0 = {t[0]!r} s, t_end = {t[-1]!r} s) give no "
            f"finite sample period (median interval {float(np.median(d))!r} s); check the "
            "time column's unit."
        )
    check_sample_period(dt, source, fmt.time, fmt.time_unit)
    if repair == "auto":
        # A log with velocities is timed from them (the robot's own clock, docs/logs.md);
        # without, the stamps are snapped to the tick.
        repair = "velocity" if v is not None else True
    elif repair == "snap":
        repair = True
    if repair:
        if repair == "velocity":
            if v is None:
                raise LogFormatError(
                    f"Log {source!r} has no velocity column, so its timestamps cannot be "
                    "rebuilt from the velocity (repair_timestamps='velocity'); use "
                    "repair_timestamps=True to snap them to the tick instead."
                )
            t, snap = ticks_from_velocity(t, q, v)
        else:
            logged = t
            t, snap = snap_to_tick(t)
            if v is not None:
                snap = dataclasses.replace(
                    snap, velocity_disagreements=velocity_disagreements(logged, t, q, v)
                )
        repairs = dataclasses.replace(
            snap, repeated=n_same, stale=n_stale, intervals=max(t.shape[0] - 1, 0)
        )
        if repairs.snap_unreliable:
            warnings.warn(
                f"Log {source!r}: {repairs.snap_hint()}.",
                TimestampRepairWarning,
                stacklevel=3,
            )
        dt = snap.tick
        d = np.diff(t)
    kmax = int(np.argmax(d))
    max_interval = float(d[kmax])
    if max_interval > gap_threshold * dt and not allow_gaps:
        dropped = int(row[kmax + 1] - row[kmax] - 1)
        why = (
            f" ({dropped} repeated or stale sample(s) the repair dropped lie in it)"
            if dropped
            else ""
        )
        raise LogFormatError(
            f"Log {source!r} has a gap of {max_interval:.6g} s after t = {t[kmax]:.6g} s, "
            f"{max_interval / dt:.3g} times its sample period {dt:.6g} s (threshold "
            f"{gap_threshold:g}){why}; pass --allow-gaps (allow_gaps=True) to accept it, or "
            "split the log."
        )
    # Epoch timestamps (≈ 1.7e9 s) carry only ~2.4e-7 s of float resolution: allow for it
    # in the uniformity test, and take dt of a uniform log from its whole span, where the
    # rounding of single intervals averages out.
    resolution = 4.0 * float(np.spacing(max(abs(float(t[0])), abs(float(t[-1])))))
    uniform = bool(np.all(np.abs(d - dt) <= UNIFORM_RTOL * dt + resolution))
    if raw.tau_ext is not None and text is not None:
        text = np.asarray(text, dtype=float)
    if uniform:
        grid = t[0] + dt * np.arange(t.shape[0])
    elif not resample:
        grid = np.array(t, dtype=float)
    else:
        m = (t[-1] - t[0]) / dt + 1.0
        if m > MAX_RESAMPLED_GROWTH * t.shape[0] + 1000:
            # a huge gap bridged with allow_gaps: refuse instead of allocating for hours
            raise LogFormatError(
                f"Log {source!r}: resampling {t.shape[0]} samples spread over "
                f"{t[-1] - t[0]:.6g} s at the sample period {dt:.6g} s would create "
                f"{m:.3g} samples (more than {MAX_RESAMPLED_GROWTH:g}× the log); the gap "
                f"after t = {t[kmax]:.6g} s is too long to bridge. Split the log there."
            )
        grid, (q, tau, text, v) = resample_uniform(
            t, dt, q, tau, text, v, continuous=np.asarray(robot.continuous, dtype=bool)
        )
        warnings.warn(
            f"Log {source!r} has non-uniform timestamps (largest interval {max_interval:.6g} s "
            f"after t = {t[kmax]:.6g} s, tick {dt:.6g} s); resampled to the tick: "
            "q linearly, tau by zero-order hold.",
            ResampledLogWarning,
            stacklevel=3,
        )
    return Log(
        t=grid,
        q=np.ascontiguousarray(q, dtype=float),
        tau=np.ascontiguousarray(tau, dtype=float),
        joint_names=tuple(names),
        source=source,
        dt=dt,
        tau_ext=text,
        velocity=v,
        ignored_columns=raw.ignored,
        resampled=resample and not uniform,
        max_interval=max_interval,
        repairs=repairs,
        format=fmt.name,
    )


def resample_uniform(
    t: FloatArray,
    dt: float,
    q: FloatArray,
    tau: FloatArray,
    tau_ext: FloatArray | None = None,
    v: FloatArray | None = None,
    *,
    continuous: NDArray[np.bool_] | None = None,
    torque: Literal["hold", "linear"] = "hold",
) -> tuple[FloatArray, tuple[FloatArray, FloatArray, FloatArray | None, FloatArray | None]]:
    """Resample a log to the uniform grid t_0 + k·dt (see the module docstring).

    Args:
        t: increasing sample times, shape (N,) [s].
        dt: the new sample period [s].
        q: joint positions, shape (N, nv) [rad]; linear interpolation (continuous joints
            are unwrapped first).
        tau: joint torques, shape (N, nv) [N m]; zero-order hold (a command held over
            each period), or linear interpolation with ``torque="linear"`` (a
            measurement: sensor torque, motor current).
        tau_ext: optional external torque truth (N, nv) [N m]; linear interpolation.
        v: optional velocity truth (N, nv) [rad/s]; linear interpolation.
        continuous: per-joint mask of continuous (unbounded revolute) joints.
        torque: ``"hold"`` or ``"linear"``, how τ is resampled.

    Returns:
        The grid, shape (M,) [s], and the resampled (q, tau, tau_ext, v).
    """
    m = int(math.floor((t[-1] - t[0]) / dt * (1.0 + 1e-12))) + 1
    grid = t[0] + dt * np.arange(m)
    qq = np.array(q, dtype=float)
    if continuous is not None and np.any(continuous):
        qq[:, continuous] = np.unwrap(qq[:, continuous], axis=0)

    def lin(a: FloatArray) -> FloatArray:
        return np.column_stack([np.interp(grid, t, a[:, j]) for j in range(a.shape[1])])

    hold = np.clip(np.searchsorted(t, grid, side="right") - 1, 0, t.shape[0] - 1)
    tau_arr = np.asarray(tau, dtype=float)
    return grid, (
        lin(qq),
        lin(tau_arr) if torque == "linear" else tau_arr[hold],
        None if tau_ext is None else lin(tau_ext),
        None if v is None else lin(v),
    )


# -- estimates files -----------------------------------------------------------------------
#: The per-joint quantities of an estimates file, named as :class:`ismo.ObserverResult`'s
#: fields: joint velocity x̂2 [rad/s], external torque d̂_ext [N m], switching function s
#: [rad]. CSV columns ``<field>_<joint>``; NPZ keys ``<field>`` (N, nv) and
#: ``<field>_<joint>``.
ESTIMATE_FIELDS: tuple[str, ...] = ("velocity", "tau_ext", "sliding")
#: Names of these fields in the files of earlier releases: read with a DeprecationWarning
#: by :func:`read_estimates`, removed in the next release.
_OLD_ESTIMATE_NAMES: dict[str, str] = {"velocity": "v", "sliding": "s"}


def estimates_columns(joint_names: Sequence[str]) -> list[str]:
    """Return the output CSV header.

    ``t``, ``velocity_<joint>``, ``tau_ext_<joint>``, ``sliding_<joint>``, ``valid``,
    ``faults`` (:data:`ESTIMATE_FIELDS`).
    """
    return ["t"] + [f"{f}_{j}" for f in ESTIMATE_FIELDS for j in joint_names] + ["valid", "faults"]


def write_estimates(path: str | Path, result: ObserverResult) -> Path:
    """Write an observer result to ``.csv`` or ``.npz`` (format by suffix).

    CSV columns: ``t`` [s], ``velocity_<joint>`` [rad/s], ``tau_ext_<joint>`` [N m],
    ``sliding_<joint>`` [rad], ``valid`` (1 for a clean estimate, 0 where a fault affects
    it) and ``faults`` (the :class:`ismo.Fault` bits as an integer). NPZ: the same keys as
    1-D arrays, plus ``velocity``, ``tau_ext``, ``sliding`` (N, nv) and ``joint_names``.
    The names are :class:`ismo.ObserverResult`'s; :func:`read_estimates` reads the file
    back.

    The file is written under a temporary name beside ``path`` and renamed at the end, so
    an interrupted write leaves no truncated file under ``path``. Lines end in a line feed.

    Args:
        path: output file; its folder is created if needed.
        result: the estimates, e.g. from :meth:`ismo.Observer.estimate`.

    Returns:
        The path written.

    Raises:
        LogFormatError: the suffix is neither ``.csv`` nor ``.npz``.
    """
    out = Path(path)
    suffix = _estimates_suffix(out, "Output", "use .csv or .npz")
    names = list(result.joint_names)
    valid = np.asarray(result.valid, dtype=bool)
    faults = np.asarray(result.faults, dtype=np.uint8)
    fields = {f: np.asarray(getattr(result, f)) for f in ESTIMATE_FIELDS}
    out.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".csv":
        blocks = [result.t.reshape(-1, 1), *fields.values()]
        ints = np.column_stack([valid.astype(np.int64), faults.astype(np.int64)])
        _write_csv(out, estimates_columns(names), blocks, ints)
    else:
        arrays: dict[str, Any] = {"t": result.t, **fields, "valid": valid, "faults": faults}
        arrays["joint_names"] = np.array(names, dtype=str)
        for f, a in fields.items():
            for j, n in enumerate(names):
                arrays[f"{f}_{n}"] = a[:, j]
        _atomic_savez(out, arrays)
    return out


def read_estimates(path: str | Path, *, observer: str = "unknown") -> ObserverResult:
    """Read an estimates file of :func:`write_estimates` (``.csv`` or ``.npz``).

    The joints are those of the ``tau_ext_<joint>`` columns (CSV) or ``joint_names``
    (NPZ), in the file's order. Files of earlier releases, which named the velocity
    ``v``/``v_<joint>`` and the switching function ``s``/``s_<joint>``, are still read,
    with a :class:`DeprecationWarning` (removed in the next release).

    Args:
        path: the file.
        observer: the name to give :attr:`ObserverResult.observer` (files do not record
            it).

    Returns:
        The estimates: t [s], velocity [rad/s], tau_ext [N m], sliding [rad], faults.

    Raises:
        FileNotFoundError: the path does not exist (a :class:`LogFormatError`).
        LogFormatError: an unsupported suffix, a missing column or key, or a ``valid``
            column that is not ``faults == 0``.
    """
    from ismo.observers.results import ObserverResult

    p = Path(path)
    suffix = _estimates_suffix(p, "Estimates file", "write_estimates writes .csv or .npz")
    if not p.exists():
        raise _LogNotFoundError(f"Estimates file {str(p)!r} does not exist; check the path.")
    if suffix == ".csv":
        names, t, fields, valid, faults = _read_estimates_csv(p)
    else:
        names, t, fields, valid, faults = _read_estimates_npz(p)
    if not np.array_equal(valid.astype(bool), faults == 0):
        raise LogFormatError(
            f"Estimates file {str(p)!r}: its valid column is not faults == 0; the file was "
            "edited or not written by write_estimates."
        )
    return ObserverResult(
        t=t,
        velocity=fields["velocity"],
        tau_ext=fields["tau_ext"],
        sliding=fields["sliding"],
        joint_names=tuple(names),
        observer=observer,
        faults=faults,
    )


def _estimates_suffix(path: Path, what: str, fix: str) -> str:
    """The suffix of an estimates file, ``".csv"`` or ``".npz"``; else LogFormatError."""
    suffix = path.suffix.lower()
    if suffix not in (".csv", ".npz"):
        raise LogFormatError(
            f"{what} {str(path)!r} has an unsupported suffix {suffix or '(none)'!r}; {fix}."
        )
    return suffix


def _estimate_name(source: Path, f: str, has: Callable[[str], bool], shown: str) -> str:
    """The name under which a file holds the field ``f`` of :data:`ESTIMATE_FIELDS`.

    ``f`` itself, or its name of an earlier release (with a DeprecationWarning); ``has``
    tells whether the file holds a name, ``shown`` formats a name for messages (``"{}"`` for
    NPZ keys, ``"{}_<joint>"`` for CSV columns).
    """
    if has(f):
        return f
    old = _OLD_ESTIMATE_NAMES.get(f)
    if old is not None and has(old):
        warnings.warn(
            f"Estimates file {str(source)!r} names {shown.format(f)!r} {shown.format(old)!r}, "
            "as earlier releases did; it is read, but the old name will not be in the next "
            "release. Write the file again with ismo.write_estimates.",
            DeprecationWarning,
            stacklevel=4,
        )
        return old
    raise LogFormatError(
        f"Estimates file {str(source)!r} lacks {shown.format(f)!r}; an estimates file holds "
        f"t, {', '.join(shown.format(x) for x in ESTIMATE_FIELDS)}, valid and faults "
        "(ismo.write_estimates)."
    )


def _read_estimates_csv(
    path: Path,
) -> tuple[list[str], FloatArray, dict[str, FloatArray], FloatArray, NDArray[np.uint8]]:
    with path.open("r", encoding="utf-8-sig", newline="") as fh:
        header = [h.strip() for h in fh.readline().rstrip("\r\n").split(",")]
    prefix = "tau_ext_"
    names = [h[len(prefix) :] for h in header if h.startswith(prefix)]
    col = {h: i for i, h in enumerate(header)}
    missing = [h for h in ("t", "valid", "faults") if h not in col]
    if missing or not names:
        raise LogFormatError(
            f"Estimates file {str(path)!r} lacks the column(s) "
            f"{', '.join(repr(m) for m in missing) or repr(prefix + '<joint>')} (its header: "
            f"{', '.join(header[:8])}{' ...' if len(header) > 8 else ''}); an estimates "
            "file has the columns of ismo.io.logs.estimates_columns (ismo.write_estimates)."
        )
    groups: list[list[int]] = [[col["t"]]]
    for f in ESTIMATE_FIELDS:
        name = _estimate_name(
            path, f, lambda x: all(f"{x}_{j}" in col for j in names), "{}_<joint>"
        )
        groups.append([col[f"{name}_{j}"] for j in names])
    groups.append([col["valid"], col["faults"]])
    blocks = _read_columns(path, str(path), header, groups, ",")
    ints = blocks[-1]
    fields = dict(zip(ESTIMATE_FIELDS, blocks[1:-1], strict=True))
    return names, blocks[0][:, 0], fields, ints[:, 0], _fault_words(path, ints[:, 1])


def _read_estimates_npz(
    path: Path,
) -> tuple[list[str], FloatArray, dict[str, FloatArray], FloatArray, NDArray[np.uint8]]:
    arrays, _ = _load_npz(
        path,
        "Estimates file",
        "",
        ("t", "joint_names", "valid", "faults", *ESTIMATE_FIELDS, *_OLD_ESTIMATE_NAMES.values()),
    )
    for k in ("t", "joint_names", "valid", "faults"):
        if k not in arrays:
            raise LogFormatError(
                f"Estimates file {str(path)!r} lacks the array {k!r}; an estimates file holds "
                f"t, joint_names, {', '.join(ESTIMATE_FIELDS)}, valid and faults "
                "(ismo.write_estimates)."
            )
    names = [str(x) for x in arrays["joint_names"].reshape(-1)]
    t = np.asarray(arrays["t"], dtype=float).reshape(-1)
    fields: dict[str, FloatArray] = {}
    for f in ESTIMATE_FIELDS:
        a = np.asarray(arrays[_estimate_name(path, f, arrays.__contains__, "{}")], dtype=float)
        if a.shape != (t.shape[0], len(names)):
            raise LogFormatError(
                f"Estimates file {str(path)!r}: {f!r} has shape {a.shape}, expected "
                f"({t.shape[0]}, {len(names)}) (one row per time, one column per joint)."
            )
        fields[f] = a
    valid = np.asarray(arrays["valid"]).reshape(-1)
    return names, t, fields, valid, _fault_words(path, arrays["faults"].reshape(-1))


def _fault_words(path: Path, faults: NDArray[Any]) -> NDArray[np.uint8]:
    words = np.asarray(faults)
    as_int = np.rint(words.astype(float)) if words.dtype.kind == "f" else words
    if not (np.array_equal(as_int, words) and (as_int >= 0).all() and (as_int < 256).all()):
        raise LogFormatError(
            f"Estimates file {str(path)!r}: the faults column holds values that are not "
            "ismo.Fault words (whole numbers 0-255)."
        )
    return np.asarray(as_int, dtype=np.uint8)


# -- writing --------------------------------------------------------------------------------
def _atomic_savez(path: Path, arrays: dict[str, Any]) -> None:
    with atomic_path(path) as tmp, tmp.open("wb") as fh:
        np.savez(fh, **arrays)


def write_log(
    path: str | Path,
    t: Any,
    q: Any,
    tau: Any,
    joint_names: Sequence[str],
    *,
    tau_ext: Any = None,
    v: Any = None,
    extra: dict[str, Any] | None = None,
) -> Path:
    """Write an input log (``.csv`` or ``.npz``) that :func:`read_log` reads back.

    Useful to turn a simulation (:class:`ismo.SimulationResult`) into a test log.

    Args:
        path: output file, ``.csv`` or ``.npz``.
        t: sample times (N,) [s].
        q: joint positions (N, n) [rad].
        tau: commanded torques (N, n) [N m].
        joint_names: the n joint names.
        tau_ext: optional true external torque (N, n) [N m].
        v: optional true velocity (N, n) [rad/s].
        extra: optional extra 1-D columns/arrays (written, and ignored by :func:`read_log`).

    Returns:
        The path written.
    """
    out = Path(path)
    names = list(joint_names)
    blocks: list[tuple[str, FloatArray]] = [
        ("q", np.asarray(q, dtype=float)),
        ("tau", np.asarray(tau, dtype=float)),
    ]
    if tau_ext is not None:
        blocks.append(("tau_ext", np.asarray(tau_ext, dtype=float)))
    if v is not None:
        blocks.append(("v", np.asarray(v, dtype=float)))
    tt = np.asarray(t, dtype=float)
    out.parent.mkdir(parents=True, exist_ok=True)
    suffix = out.suffix.lower()
    if suffix == ".csv":
        header = ["t"] + [f"{k}_{n}" for k, _ in blocks for n in names]
        cols = [tt] + [a[:, j] for _, a in blocks for j in range(len(names))]
        for k, a in (extra or {}).items():
            header.append(k)
            cols.append(np.asarray(a, dtype=float))
        _write_csv(out, header, [np.column_stack(cols)])
    elif suffix == ".npz":
        arrays: dict[str, Any] = {"t": tt, "joint_names": np.array(names, dtype=str)}
        arrays.update({k: a for k, a in blocks})
        arrays.update(extra or {})
        _atomic_savez(out, arrays)
    else:
        raise LogFormatError(
            f"Log {str(out)!r} has an unsupported suffix {suffix or '(none)'!r}; use .csv or .npz."
        )
    return out


#: Rows converted to text per block when writing a CSV (bounds the memory of the text).
_WRITE_CHUNK = 65536


def _write_csv(
    path: Path,
    header: Sequence[str],
    blocks: Sequence[FloatArray],
    ints: NDArray[np.int64] | None = None,
) -> None:
    """Write float blocks and integer columns as a CSV, through Arrow's C++ CSV writer.

    Floats are written as the shortest decimal that reads back to the same float64
    (what ``repr`` gives, possibly in another notation: ``0.0001`` for ``1e-04``, ``0``
    for ``0.0``), so a CSV round trip is exact; ``nan``, ``inf`` and ``-inf`` as such.
    Written to a temporary file and renamed, with line-feed line endings and the header
    as given (unquoted).
    """
    import pyarrow as pa
    import pyarrow.csv as pacsv

    columns: list[NDArray[Any]] = []
    for b in blocks:
        a = np.asarray(b, dtype=np.float64).reshape(b.shape[0], -1)
        columns += [a[:, j] for j in range(a.shape[1])]
    if ints is not None:
        columns += [ints[:, j] for j in range(ints.shape[1])]
    names = [f"c{i}" for i in range(len(columns))]
    schema = pa.schema(
        [(n, pa.from_numpy_dtype(c.dtype)) for n, c in zip(names, columns, strict=True)]
    )
    options = pacsv.WriteOptions(include_header=False, quoting_style="none")
    rows = columns[0].shape[0] if columns else 0
    _check_csv_names(path, header)
    with atomic_path(path) as tmp, tmp.open("wb") as fh:
        fh.write((",".join(header) + "\n").encode("utf-8"))
        with pacsv.CSVWriter(fh, schema, write_options=options) as writer:
            for start in range(0, rows, _WRITE_CHUNK):
                part = [np.ascontiguousarray(c[start : start + _WRITE_CHUNK]) for c in columns]
                writer.write_batch(pa.record_batch(part, schema=schema))


#: Characters a CSV column name may not hold: the reader splits on them (no quoting).
_CSV_UNSAFE = frozenset(',"\r\n')


def _check_csv_names(path: Path, header: Sequence[str]) -> None:
    """Refuse column names the CSV cannot hold unquoted (ismo's CSVs use no quoting).

    A name with a delimiter, a quote, a line break or leading/trailing white space would
    shift every column after it on reading, so it is refused, naming the NPZ format
    (which stores names as data) as the way out.
    """
    for name in header:
        if not name or name != name.strip() or any(c in _CSV_UNSAFE for c in name):
            raise LogFormatError(
                f"Cannot write {str(path)!r} as CSV: the column name {name!r} (from a joint "
                "name) holds a delimiter, quote, line break or surrounding space, which an "
                "unquoted CSV header cannot hold. Write .npz instead, or rename the joint "
                "in the URDF."
            )
