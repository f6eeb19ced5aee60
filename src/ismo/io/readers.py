"""Readers of text logs described by a :class:`~ismo.io.formats.LogFormat`.

* :func:`read_table`: one CSV or text table with a header row (``"table"`` layout). The
  numbers are parsed by NumPy's compiled reader (``numpy.loadtxt``), reading only the
  columns the format uses, so a 280 MB CSV costs its used columns in memory, not Python
  objects per field.
* :func:`read_files`: a folder with one text file per signal (``"files"`` layout).

Both return the signals as read and scaled (time still in the format's unit converted to
seconds), in the model's joint order, as a :class:`RawLog`; :func:`ismo.read_log` checks
the timestamps afterwards.
"""

from __future__ import annotations

import re
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ismo._types import FloatArray
from ismo.errors import LogFormatError
from ismo.io.formats import PRESETS, SIGNALS, LogFormat

__all__ = ["RawLog", "read_files", "read_table"]


@dataclass
class RawLog:
    """Signals as read, before the timestamp checks.

    Attributes:
        t: sample times, shape (N,) [s].
        q: joint positions, shape (N, n) [rad].
        tau: joint torques, shape (N, n) [N m].
        tau_ext: reference external torque, shape (N, n) [N m], or None.
        v: measured joint velocity, shape (N, n) [rad/s], or None.
        ignored: columns (or keys, joints) not used.
    """

    t: FloatArray
    q: FloatArray
    tau: FloatArray
    tau_ext: FloatArray | None
    v: FloatArray | None
    ignored: tuple[str, ...]


def _split(line: str, delimiter: str) -> list[str]:
    parts = line.split() if delimiter == " " else line.split(delimiter)
    return [p.strip() for p in parts]


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _looks_like(header: Sequence[str], joint_count: int) -> str:
    """A hint naming a preset whose columns are in the header, or ''."""
    cols = set(header)
    for name, fmt in PRESETS.items():
        if fmt.layout != "table":
            continue
        wanted = fmt.columns("q", [str(i) for i in range(joint_count)]) + fmt.columns(
            "tau", [str(i) for i in range(joint_count)]
        )
        if all(c in cols for c in wanted):
            return f" The columns look like the {name!r} preset: pass --preset {name}."
    return ""


def read_table(path: Path, joint_names: Sequence[str], fmt: LogFormat) -> RawLog:
    """Read a CSV/text table with a header row, as described by ``fmt``.

    Args:
        path: the table.
        joint_names: the model's joints, the order of every returned column.
        fmt: the layout (``fmt.layout == "table"``).

    Returns:
        The signals, scaled, time in seconds.

    Raises:
        LogFormatError: no header (the first line is numbers), the wrong delimiter, a
            missing column (the message lists the log's columns and a fitting preset),
            a repeated column name, a value that is not a number, or no data rows.
    """
    names = list(joint_names)
    src = str(path)
    try:
        fh = path.open("r", encoding="utf-8-sig", newline="")
    except UnicodeDecodeError as exc:  # pragma: no cover - open does not decode
        raise LogFormatError(f"Log {src!r} is not a text file ({exc}).") from exc
    with fh:
        try:
            first = fh.readline()
        except UnicodeDecodeError as exc:
            raise LogFormatError(f"Log {src!r} is not a text CSV file ({exc}).") from exc
        if "\x00" in first:
            raise LogFormatError(
                f"Log {src!r} is not a readable CSV file (it holds NUL bytes); write it as "
                "plain text with one header row."
            )
        if not first.strip():
            raise LogFormatError(f"Log {src!r} is empty; it needs a header row.")
        header = _split(first.rstrip("\r\n"), fmt.delimiter)
        if fmt.delimiter == "," and len(header) == 1:
            for other, flag in ((";", "';'"), ("\t", "'\\t'")):
                if other in first:
                    raise LogFormatError(
                        f"Log {src!r} is {'semicolon' if other == ';' else 'tab'}-delimited "
                        f"(its header has no ','); pass --delimiter {flag} "
                        f"(LogFormat(delimiter={other!r}))."
                    )
        if all(_is_number(h) for h in header if h):
            raise LogFormatError(
                f"Log {src!r} has no header row: its first line is numbers. Add a header "
                f"naming the columns ({fmt.time}, "
                f"{', '.join(fmt.columns('q', names[:1]) + fmt.columns('tau', names[:1]))}, "
                "...) or describe the layout with --preset / --q-column."
            )
        dup = sorted({h for h in header if header.count(h) > 1 and h})
        if dup:
            raise LogFormatError(
                f"Log {src!r} repeats the column(s) {dup}; column names must be unique."
            )
        col = {h: i for i, h in enumerate(header)}
        wanted: dict[str, list[str]] = {"time": [fmt.time]}
        for sig in SIGNALS:
            wanted[sig] = fmt.columns(sig, names)
        missing_required: list[str] = []
        for sig in ("time", "q", "tau", *fmt.required):
            missing_required += [c for c in wanted[sig] if c not in col]
        if missing_required:
            expected = [c for sig in ("time", "q", "tau", *fmt.required) for c in wanted[sig]]
            shown = ", ".join(h for h in header[:12] if h) + (" ..." if len(header) > 12 else "")
            what = "" if fmt.name == "ismo" else f" (format {fmt.name!r})"
            raise LogFormatError(
                f"Log {src!r} lacks the column(s) "
                f"{', '.join(repr(m) for m in missing_required[:6])}"
                f"{' ...' if len(missing_required) > 6 else ''}{what}; the model expects: "
                f"{', '.join(expected)}; the log's columns are: {shown}."
                f"{_looks_like(header, len(names))} Describe the layout with --preset, "
                "--time-column/--q-column/--tau-column (LogFormat), or pass --locked-joint "
                "for joints the log does not record."
            )
        use = [s for s in ("time", "q", "tau") if wanted[s]]
        use += [s for s in ("v", "reference") if wanted[s] and all(c in col for c in wanted[s])]
        usecols: list[int] = []
        for s in use:
            usecols += [col[c] for c in wanted[s]]
        order = sorted(set(usecols))
        pos = {c: i for i, c in enumerate(order)}
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)  # "input contained no data"
                data = np.loadtxt(
                    fh,
                    delimiter=None if fmt.delimiter == " " else fmt.delimiter,
                    usecols=order,
                    ndmin=2,
                    dtype=np.float64,
                    comments=None,
                    encoding=None,
                )
        except ValueError as exc:
            raise LogFormatError(_loadtxt_message(src, str(exc), header, order)) from None
        except UnicodeDecodeError as exc:
            raise LogFormatError(f"Log {src!r} is not a text CSV file ({exc}).") from exc
    if data.shape[0] == 0:
        raise LogFormatError(f"Log {src!r} has a header but no data rows.")

    def block(sig: str) -> FloatArray | None:
        if sig not in use:
            return None
        a = data[:, [pos[col[c]] for c in wanted[sig]]]
        return a if sig == "time" else a * fmt.scale(sig) if fmt.scale(sig) != 1.0 else a

    t = block("time")
    assert t is not None
    used = {c for s in use for c in wanted[s]}
    q = block("q")
    tau = block("tau")
    assert q is not None and tau is not None
    return RawLog(
        t=t[:, 0] * fmt.seconds_per_unit,
        q=np.ascontiguousarray(q),
        tau=np.ascontiguousarray(tau),
        tau_ext=block("reference"),
        v=block("v"),
        ignored=tuple(h for h in header if h and h not in used),
    )


_ROW_COL = re.compile(r"at row (\d+), column (\d+)")
_RAGGED = re.compile(r"at row (\d+) with (\d+) columns")
_CHANGED = re.compile(r"changed from (\d+) to (\d+) at row (\d+)")


def _loadtxt_message(src: str, text: str, header: Sequence[str], order: Sequence[int]) -> str:
    """Turn numpy.loadtxt's ValueError into a message naming the line and column."""
    m = _ROW_COL.search(text)
    if m:
        row, c = int(m.group(1)), int(m.group(2)) - 1
        name = header[order[c]] if 0 <= c < len(order) else f"#{c + 1}"
        found = re.search(r"string '([^']*)'", text)
        value = f"{found.group(1)!r} " if found else ""
        return (
            f"Log {src!r}, data row {row + 1} (line {row + 2}), column {name!r}: {value}is not "
            "a number; every used column must hold numbers (nan for a missing reference)."
        )
    m = _RAGGED.search(text) or _CHANGED.search(text)
    if m:
        fields, row = (
            (int(m.group(2)), int(m.group(1)))
            if m.re is _RAGGED
            else (
                int(m.group(2)),
                int(m.group(3)),
            )
        )
        return (
            f"Log {src!r}, data row {row} (line {row + 1}) has {fields} fields but the header "
            f"has {len(header)}; every row needs the same columns as the header."
        )
    return (
        f"Log {src!r} could not be parsed as a table ({text}); every row needs the same "
        "columns as the header."
    )


def _one_file(folder: Path, pattern: str, what: str) -> Path:
    found = sorted(folder.glob(pattern))
    if len(found) != 1:
        listing = ", ".join(p.name for p in sorted(folder.iterdir())[:10]) or "(nothing)"
        raise LogFormatError(
            f"Log folder {str(folder)!r}: the {what} pattern {pattern!r} matches "
            f"{len(found)} files (expected exactly 1); the folder holds: {listing}. Fix the "
            "pattern (--q-column etc. name file globs for a 'files' layout)."
        )
    return found[0]


def _numbers(path: Path) -> FloatArray:
    try:
        return np.loadtxt(path, dtype=np.float64, ndmin=1, comments=None).reshape(-1)
    except ValueError as exc:
        raise LogFormatError(
            f"Log file {str(path)!r} could not be read as numbers ({exc})."
        ) from None


def read_files(folder: Path, joint_names: Sequence[str], fmt: LogFormat) -> RawLog:
    """Read a folder with one text file per signal (``"files"`` layout of ``fmt``).

    The time file holds N numbers; every joint signal file holds N·n numbers, sample
    after sample (n values per sample in the model's joint order), in any line layout.

    Raises:
        LogFormatError: a pattern matches no file or several, or a file has the wrong
            number of values.
    """
    n = len(joint_names)
    t = _numbers(_one_file(folder, fmt.time, "time")) * fmt.seconds_per_unit
    count = t.shape[0]
    used = set()

    def signal(sig: str, required: bool) -> FloatArray | None:
        pattern = getattr(fmt, sig)
        if pattern is None:
            return None
        if not required and not list(folder.glob(pattern)):
            return None
        path = _one_file(folder, pattern, sig)
        used.add(path.name)
        a = _numbers(path)
        if a.shape[0] != count * n:
            raise LogFormatError(
                f"Log file {str(path)!r} holds {a.shape[0]} values, but {count} samples of "
                f"{n} joints need {count * n}; check that the model has the log's joints "
                "(--locked-joint) and that the files belong together."
            )
        out = a.reshape(count, n)
        return out * fmt.scale(sig) if fmt.scale(sig) != 1.0 else out

    q = signal("q", True)
    tau = signal("tau", True)
    assert q is not None and tau is not None
    ref = signal("reference", "reference" in fmt.required)
    v = signal("v", "v" in fmt.required)
    used.add(_one_file(folder, fmt.time, "time").name)
    return RawLog(
        t=t,
        q=q,
        tau=tau,
        tau_ext=ref,
        v=v,
        ignored=tuple(sorted(p.name for p in folder.iterdir() if p.name not in used)),
    )
