"""Readers of text logs described by a :class:`~ismo.io.formats.LogFormat`.

* :func:`read_table`: one CSV or text table with a header row, or without one when the
  format names the columns (``LogFormat.names``) (``"table"`` layout). The
  header is checked in Python; the numbers are parsed by Apache Arrow's columnar C++ CSV
  reader (``pyarrow.csv``), converting only the columns the format uses, so a 320 MB CSV
  costs its used columns in memory, not Python objects per field. Arrow's float parser
  rounds correctly, so a value written with round-trip precision (``repr``, or
  :func:`ismo.write_estimates`) reads back bit for bit.
* :func:`read_files`: a folder with one text file per signal (``"files"`` layout).

Both return the signals as read and scaled (time still in the format's unit converted to
seconds), in the model's joint order, as a :class:`RawLog`; :func:`ismo.read_log` checks
the timestamps afterwards.
"""

from __future__ import annotations

import io
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from ismo._types import FloatArray
from ismo.errors import LogFormatError
from ismo.io.files import open_regular
from ismo.io.formats import PRESETS, SIGNALS, LogFormat

__all__ = ["MAX_HEADER_BYTES", "RawLog", "open_regular", "read_files", "read_table"]

#: Longest header row accepted [bytes]; 1 MiB holds 10⁴ columns of 100 characters.
MAX_HEADER_BYTES = 1 << 20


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
    raw = open_regular(path, "Log")
    with raw:
        line = raw.readline(MAX_HEADER_BYTES + 1)
        if len(line) > MAX_HEADER_BYTES:
            raise LogFormatError(
                f"Log {src!r}: its first line is longer than {MAX_HEADER_BYTES} bytes "
                "(the limit of a header row), so it is no CSV header; give a CSV file "
                "with one header row naming the columns."
            )
        try:
            first = line.decode("utf-8-sig")
        except UnicodeDecodeError as exc:
            raise LogFormatError(f"Log {src!r} is not a text CSV file ({exc}).") from exc
        if "\x00" in first:
            raise LogFormatError(
                f"Log {src!r} is not a readable CSV file (it holds NUL bytes); write it as "
                "plain text with one header row."
            )
        if not first.strip():
            raise LogFormatError(
                f"Log {src!r} is empty; it needs "
                + ("data rows." if fmt.names is not None else "a header row.")
            )
        given = fmt.header(names)
        header = given if given is not None else _split(first.rstrip("\r\n"), fmt.delimiter)
        if given is not None:
            fields = len(_split(first.rstrip("\r\n"), fmt.delimiter))
            if fields != len(given):
                raise LogFormatError(
                    f"Log {src!r} has {fields} columns in its first row, but the format "
                    f"{fmt.name!r} names {len(given)} for {len(names)} joints "
                    f"({', '.join(given[:8])}{' ...' if len(given) > 8 else ''}); check the "
                    "model's joints (--locked-joint), the delimiter and LogFormat.names."
                )
            if not all(_is_number(h) for h in _split(first.rstrip("\r\n"), fmt.delimiter)):
                raise LogFormatError(
                    f"Log {src!r} has a header row, but the format {fmt.name!r} describes a "
                    "table without one (LogFormat.names); drop names (the header names the "
                    "columns) or the header row."
                )
        if given is None and fmt.delimiter == "," and len(header) == 1:
            for other, flag in ((";", "';'"), ("\t", "'\\t'")):
                if other in first:
                    raise LogFormatError(
                        f"Log {src!r} is {'semicolon' if other == ';' else 'tab'}-delimited "
                        f"(its header has no ','); pass --delimiter {flag} "
                        f"(LogFormat(delimiter={other!r}))."
                    )
        if given is None and all(_is_number(h) for h in header if h):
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
            wanted[sig] = fmt.columns_in(sig, names, col)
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
        has_rows = given is not None  # a table without a header: the first line is data
        while not has_rows:  # stops at the first data row; each line read bounded
            row = raw.readline(_BLOCK)
            if not row:
                break
            if row.strip():
                has_rows = True
                break
        if not has_rows:
            raise LogFormatError(f"Log {src!r} has a header but no data rows.")
        raw.seek(0)
        blocks = _read_columns(
            raw,
            src,
            header,
            [[col[c] for c in wanted[sig]] for sig in use],
            fmt.delimiter,
            skip_rows=0 if given is not None else 1,
        )
    if blocks[0].shape[0] == 0:
        raise LogFormatError(f"Log {src!r} has a header but no data rows.")
    signal = dict(zip(use, blocks, strict=True))
    for sig, a in signal.items():
        if sig != "time":
            _apply_scale(a, fmt.joint_scale(sig, len(names)))
    used = {c for s in use for c in wanted[s]}
    return RawLog(
        t=signal["time"][:, 0] * fmt.seconds_per_unit,
        q=signal["q"],
        tau=signal["tau"],
        tau_ext=signal.get("reference"),
        v=signal.get("v"),
        ignored=tuple(h for h in header if h and h not in used),
    )


def _apply_scale(a: FloatArray, scale: float | tuple[float, ...]) -> None:
    """Multiply the (N, n) signal ``a`` in place by its scale (one, or one per joint)."""
    if isinstance(scale, tuple):
        a *= np.asarray(scale, dtype=np.float64)
    elif scale != 1.0:
        a *= scale


#: Bytes read per block by the whitespace normalisation.
_BLOCK = 1 << 20  # [bytes]


def _read_columns(
    path: Path | BinaryIO,
    src: str,
    header: Sequence[str],
    groups: Sequence[Sequence[int]],
    delimiter: str,
    *,
    skip_rows: int = 1,
) -> list[FloatArray]:
    """Parse columns of a table below its header row into one array per group.

    The used columns are converted to float64 by ``pyarrow.csv.read_csv``; all other
    columns are split but never converted, so they may hold text. As ``numpy.loadtxt``
    did before: no quoting, no null markers (an empty field or ``NA`` is not a number;
    ``nan`` is), whitespace around a number ignored, empty lines skipped. The ``" "``
    delimiter means any run of spaces or tabs.

    Args:
        path: the table, or the open file (binary, any position: it is read from the
            start), so that the file is opened once.
        src: the log's name for messages.
        header: the header row's column names.
        groups: per signal, the 0-based indices of its columns.
        delimiter: the column separator (``fmt.delimiter``).
        skip_rows: rows above the data: 1 (the header row), 0 for a table without one.

    Returns:
        Per group, a C-contiguous array of shape (rows, len(group)).

    Raises:
        LogFormatError: a field is not a number, or a row has a different number of
            fields than the header (the message names the data row, line and column).
    """
    import pyarrow as pa
    import pyarrow.csv as pacsv

    names = [f"c{i}" for i in range(len(header))]
    used = [names[i] for i in sorted({c for g in groups for c in g})]
    convert = pacsv.ConvertOptions(
        column_types=dict.fromkeys(used, pa.float64()),
        include_columns=used,
        null_values=[],
        true_values=[],
        false_values=[],
        strings_can_be_null=False,
        quoted_strings_can_be_null=False,
    )
    parse = pacsv.ParseOptions(delimiter=delimiter, quote_char=False)

    own = isinstance(path, Path)
    fh: BinaryIO = open_regular(path, "Log") if isinstance(path, Path) else path

    def read(threads: bool) -> Any:
        fh.seek(0)
        source: Any = _Whitespace(fh) if delimiter == " " else _Unclosed(fh)
        options = pacsv.ReadOptions(column_names=names, skip_rows=skip_rows, use_threads=threads)
        return pacsv.read_csv(
            source, read_options=options, parse_options=parse, convert_options=convert
        )

    try:
        try:
            table = read(True)
        except pa.ArrowInvalid as first:
            # Arrow's parallel reader does not know row numbers; the serial one names it.
            detail = str(first)
            try:
                read(False)
            except pa.ArrowInvalid as exc:
                detail = str(exc)
            raise LogFormatError(_arrow_message(fh, src, detail, header, delimiter)) from None
    finally:
        if own:
            fh.close()
    out = []
    for group in groups:
        a = np.empty((table.num_rows, len(group)), dtype=np.float64)
        for j, c in enumerate(group):
            start = 0
            for chunk in table.column(names[c]).chunks:
                a[start : start + len(chunk), j] = chunk.to_numpy(zero_copy_only=False)
                start += len(chunk)
        out.append(a)
    del table
    pa.default_memory_pool().release_unused()  # the pool would keep the table's memory
    return out


class _Whitespace(io.RawIOBase):
    """A table file with every run of spaces/tabs made one space, lines stripped.

    What Arrow's single-character delimiter needs for the ``" "`` layout (any run of
    whitespace, as ``str.split()``). Whitespace-only lines become empty (skipped). Read
    in blocks of whole lines, so memory stays at a few blocks.
    """

    def __init__(self, fh: BinaryIO) -> None:
        super().__init__()
        self._fh: BinaryIO | None = fh
        self._out = b""
        self._rest = b""

    def readable(self) -> bool:
        """Return True (a stream to read)."""
        return True

    def readinto(self, buffer: Any) -> int:
        """Fill ``buffer`` with normalised bytes; return how many (0 at the end)."""
        while len(self._out) < len(buffer) and self._fh is not None:
            chunk = self._fh.read(_BLOCK)
            if chunk:
                text = self._rest + chunk
                cut = text.rfind(b"\n") + 1
                text, self._rest = text[:cut], text[cut:]
            else:
                text, self._rest = self._rest, b""
                self._fh = None
            self._out += b"\n".join(b" ".join(line.split()) for line in text.split(b"\n"))
        n = min(len(buffer), len(self._out))
        buffer[:n] = self._out[:n]
        self._out = self._out[n:]
        return n

    def close(self) -> None:
        """Stop reading (the file itself stays open: its opener closes it)."""
        self._fh = None
        super().close()


class _Unclosed(io.RawIOBase):
    """A view of an open binary file that Arrow may close without closing the file."""

    def __init__(self, fh: BinaryIO) -> None:
        super().__init__()
        self._fh = fh

    def readable(self) -> bool:
        """Return True (a stream to read)."""
        return True

    def readinto(self, buffer: Any) -> int:
        """Read into ``buffer``; return how many bytes (0 at the end)."""
        data = self._fh.read(len(buffer))
        buffer[: len(data)] = data
        return len(data)


_CONVERSION = re.compile(r"column #(\d+): Row #(\d+): .*invalid value '(.*)'", re.DOTALL)
_RAGGED = re.compile(r"Row #(\d+): Expected (\d+) columns, got (\d+)")


def _line_number(fh: BinaryIO, row: int, delimiter: str) -> int:
    """The 1-based line of the ``row``-th non-empty line (Arrow's row count) of ``fh``.

    Lines are read in bounded pieces, so a file without line breaks costs no memory.
    """
    fh.seek(0)
    seen = number = 0
    start, content = True, False
    while True:
        piece = fh.readline(_BLOCK)
        if not piece:
            break
        number += start
        if delimiter == " ":
            content = content or bool(piece.split())
        else:
            content = content or piece.strip(b"\r\n") != b""
        start = piece.endswith(b"\n")
        if start:
            seen += content
            content = False
            if seen == row:
                return number
    return row if seen + content != row else number


def _arrow_message(
    path: BinaryIO, src: str, text: str, header: Sequence[str], delimiter: str
) -> str:
    """Turn pyarrow's parse error into a message naming the data row, line and column."""
    m = _CONVERSION.search(text)
    if m:
        c, row = int(m.group(1)), int(m.group(2))
        name = header[c] if 0 <= c < len(header) else f"#{c + 1}"
        return (
            f"Log {src!r}, data row {row - 1} (line {_line_number(path, row, delimiter)}), "
            f"column {name!r}: {m.group(3)!r} is not a number; every used column must hold "
            "numbers (nan for a missing reference)."
        )
    m = _RAGGED.search(text)
    if m:
        row, fields = int(m.group(1)), int(m.group(3))
        return (
            f"Log {src!r}, data row {row - 1} (line {_line_number(path, row, delimiter)}) has "
            f"{fields} fields but the header has {len(header)}; every row needs the same "
            "columns as the header."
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
        with open_regular(path, "Log file") as fh:
            return np.loadtxt(fh, dtype=np.float64, ndmin=1, comments=None).reshape(-1)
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
        _apply_scale(out, fmt.joint_scale(sig, n))
        return out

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
