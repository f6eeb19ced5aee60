"""One output layer for every file ismo writes (docs/reliability.md, "Outputs").

Every command plans its outputs before any work starts (:class:`OutputPlan`), then writes
each of them atomically (:func:`atomic_path`):

* **No output is an input.** A planned output that is, by device and inode, any input of
  the same command (the log, the URDF, the gains, friction, polytope or log-format file)
  is refused, so a hard link, a symbolic link or a path through ``..`` to an input
  counts. ``--force`` does not change this.
* **No two outputs coincide.** Two outputs of one command that name the same file (by
  device and inode when they exist, by their resolved path when not) are refused.
* **The folder is writable before the work starts.** The output's folder is created if
  missing, and a probe file is created and removed there, so a read-only folder (or a
  full or read-only file system) is reported before a long run, naming the output.
* **Replacing needs ``--force`` unless the file is the command's own earlier output.** An
  existing file is replaced without ``--force`` only when its content shows it was written
  by the same kind of output (an estimates CSV/NPZ, an ismo TOML, an identification report,
  an identified URDF, an excitation trajectory, a figure saved by matplotlib) and it is a
  regular, writable file. A symbolic link, a read-only file or any other file is refused
  with a message that names ``--force``; with ``--force`` the path is replaced by the new
  file (a symbolic link itself is replaced, its target is left alone).
* **Atomic replace.** Each file is written under a hidden temporary name in its own folder
  (``.NAME.PID.partial`` plus the suffix, so writers that choose a format by suffix keep
  it), flushed to disk and renamed over the output: an interrupted, killed or failing
  write (a full disk, ``ulimit -f``) leaves the old file as it was and no partial file.
  Temporary files that a killed run left behind (their process no longer exists) are
  removed when an output of the same name is planned.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import stat
import zipfile
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ismo.errors import InvalidParameterError

__all__ = [
    "OUTPUT_KINDS",
    "OutputPlan",
    "atomic_path",
    "is_own_output",
    "partial_path",
    "remove_stale_partials",
    "same_file",
]

#: Bytes read from the start of an existing file to recognise it as an earlier output.
_SNIFF_BYTES = 65536
#: Help text of ``--force``.
FORCE_HELP = (
    "replace existing output files that are not this command's own earlier output (or are "
    "read-only or symbolic links); inputs are never overwritten"
)


def partial_path(path: Path, pid: int | None = None) -> Path:
    """The temporary name an output is written under: ``.NAME.PID.partial`` + suffix."""
    return path.with_name(
        f".{path.name}.{os.getpid() if pid is None else pid}.partial{path.suffix}"
    )


_PARTIAL = re.compile(r"^\.(?P<name>.+)\.(?P<pid>\d+)\.partial(?P<suffix>\.[^.]*)?$")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_partials(path: Path) -> list[Path]:
    """Remove temporary files of ``path`` left by runs whose process is gone; return them."""
    removed: list[Path] = []
    folder = path.parent
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for entry in entries:
        m = _PARTIAL.match(entry.name)
        if m is None or m.group("name") != path.name:
            continue
        pid = int(m.group("pid"))
        if pid != os.getpid() and _alive(pid):
            continue
        with contextlib.suppress(OSError):
            os.unlink(entry.path)
            removed.append(Path(entry.path))
    return removed


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success rename it over ``path``.

    The caller writes the whole file to the yielded path (same folder, same suffix). When
    the block ends normally the file is flushed to disk and renamed to ``path`` in one
    step; when it raises (or the process is interrupted) the temporary file is removed and
    ``path`` is left as it was. The folder is created if missing.

    Raises:
        OSError: the folder cannot be created or written, with the output's name (not the
            temporary file's) in the message.
    """
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = partial_path(out)
    try:
        yield tmp
        if not tmp.exists():
            raise OSError(errno.ENOENT, f"nothing was written for {str(out)!r}")
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, out)
        with contextlib.suppress(OSError):  # make the rename durable where supported
            fd = os.open(out.parent, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        reason = exc.strerror or str(exc)
        raise OSError(
            exc.errno,
            f"Cannot write {str(out)!r}: {reason}; the previous file (if any) is unchanged. "
            "Free space, check the folder's permissions and file size limits, or choose "
            "another output.",
        ) from None
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def _stat(path: Path, *, follow: bool = True) -> os.stat_result | None:
    try:
        return os.stat(path) if follow else os.lstat(path)
    except (OSError, ValueError):
        return None


def same_file(a: Path, b: Path) -> bool:
    """True when ``a`` and ``b`` name one file: same device and inode, or same real path."""
    sa, sb = _stat(a), _stat(b)
    if sa is not None and sb is not None:
        return (sa.st_dev, sa.st_ino) == (sb.st_dev, sb.st_ino)
    return os.path.realpath(a) == os.path.realpath(b)


# -- recognising a command's own earlier output ----------------------------------------------
def _head(path: Path) -> bytes:
    try:
        with open(path, "rb") as fh:
            return fh.read(_SNIFF_BYTES)
    except OSError:
        return b""


def _tail(path: Path) -> bytes:
    try:
        with open(path, "rb") as fh:
            fh.seek(0, os.SEEK_END)
            size = fh.tell()
            fh.seek(max(0, size - _SNIFF_BYTES))
            return fh.read(_SNIFF_BYTES)
    except OSError:
        return b""


def _first_line(path: Path) -> bytes:
    return _head(path).split(b"\n", 1)[0].strip(b"\r\xef\xbb\xbf")


def _is_estimates(path: Path) -> bool:
    if path.suffix.lower() == ".npz":
        try:
            with zipfile.ZipFile(path) as z:
                names = set(z.namelist())
        except (OSError, zipfile.BadZipFile, ValueError):
            return False
        return {"t.npy", "valid.npy", "faults.npy"} <= names
    line = _first_line(path)
    return line.startswith((b"t,velocity_", b"t,v_")) and line.endswith(b",valid,faults")


def _is_ismo_toml(path: Path) -> bool:
    return re.search(rb'(?m)^format\s*=\s*"ismo"\s*$', _head(path)) is not None


def _is_report(path: Path) -> bool:
    first = _first_line(path)
    return first.startswith(b"# Identification report") or first.startswith(b"# Validation: ")


def _is_urdf(path: Path) -> bool:
    return b"<!-- written by ismo" in _head(path)[:512]


def _is_trajectory(path: Path) -> bool:
    line = _first_line(path)
    return line.startswith(b"t,q_") and b",a_" in line


def _is_figure(path: Path) -> bool:
    head = _head(path)
    if b"matplotlib" in head.lower():
        return True
    return head.startswith(b"%PDF") and b"matplotlib" in _tail(path).lower()


def _is_markdown_table(path: Path) -> bool:
    return _first_line(path).startswith(b"# ")


#: What each kind of output looks like when ismo wrote it: kind -> test of an existing file.
OUTPUT_KINDS: dict[str, Callable[[Path], bool]] = {
    "estimates": _is_estimates,
    "toml": _is_ismo_toml,
    "report": _is_report,
    "urdf": _is_urdf,
    "trajectory": _is_trajectory,
    "figure": _is_figure,
    "markdown": _is_markdown_table,
}


def is_own_output(path: Path, kind: str) -> bool:
    """True when the existing ``path`` looks like an output of ``kind`` (:data:`OUTPUT_KINDS`)."""
    return OUTPUT_KINDS[kind](path)


@dataclass
class _Planned:
    path: Path
    flag: str
    kind: str


@dataclass
class OutputPlan:
    """The outputs of one command, checked together before the command does any work.

    Attributes:
        inputs: the command's input files and folders, as ``(flag, path)``.
        force: replace existing files that are not the command's own earlier output.
        outputs: the outputs planned so far.
    """

    inputs: list[tuple[str, Path]] = field(default_factory=list)
    force: bool = False
    outputs: list[_Planned] = field(default_factory=list)

    @classmethod
    def for_inputs(cls, inputs: Iterable[tuple[str, Any]], *, force: bool = False) -> OutputPlan:
        """A plan for a command with these inputs (None entries are skipped)."""
        return cls([(f, Path(p)) for f, p in inputs if p is not None], bool(force))

    def add(self, path: str | Path, flag: str, kind: str) -> Path:
        """Check one output (rules of the module docstring) and plan it; return its path.

        Args:
            path: the output file.
            flag: the option that named it (``--out``), for messages.
            kind: what it holds, a key of :data:`OUTPUT_KINDS`.

        Raises:
            InvalidParameterError: the output is an input, another output, a folder, a
                symbolic link, read-only or another file without ``--force``, or its folder
                cannot be written.
        """
        out = Path(path)
        shown = str(out)
        for in_flag, src in self.inputs:
            if same_file(out, src):
                what = "the recording" if in_flag == "--log" else "that input"
                raise InvalidParameterError(
                    f"{flag} {shown!r} is the input {in_flag} {str(src)!r} (the same file, "
                    f"through a link or another path); writing there would overwrite {what}. "
                    "Choose another output file.",
                    name=flag,
                    value=path,
                )
        for other in self.outputs:
            if same_file(out, other.path):
                raise InvalidParameterError(
                    f"{flag} {shown!r} and {other.flag} {str(other.path)!r} are the same file; "
                    "one would overwrite the other. Give each output its own file.",
                    name=flag,
                    value=path,
                )
        lst = _stat(out, follow=False)
        if lst is not None:
            if stat.S_ISDIR(lst.st_mode) or (stat.S_ISLNK(lst.st_mode) and out.is_dir()):
                raise InvalidParameterError(
                    f"{flag} {shown!r} is a folder; give a file name.", name=flag, value=path
                )
            why = ""
            if stat.S_ISLNK(lst.st_mode):
                why = f"is a symbolic link (to {os.readlink(out)!r})"
            elif not stat.S_ISREG(lst.st_mode):
                why = "is not a regular file (a device, FIFO or socket)"
            elif not os.access(out, os.W_OK) or not (lst.st_mode & 0o222):
                why = "is read-only"
            elif not is_own_output(out, kind):
                why = f"exists and is not an earlier {kind} output of ismo"
            if why and not (self.force and stat.S_ISREG(lst.st_mode) | stat.S_ISLNK(lst.st_mode)):
                raise InvalidParameterError(
                    f"{flag} {shown!r} {why}; pass --force to replace it, or choose another "
                    "output file.",
                    name=flag,
                    value=path,
                )
        self._probe(out, flag)
        self.outputs.append(_Planned(out, flag, kind))
        return out

    def add_folder(self, path: str | Path, flag: str) -> Path:
        """Check an output folder (not an input, writable) and create it; return it."""
        out = Path(path)
        for in_flag, src in self.inputs:
            if same_file(out, src):
                raise InvalidParameterError(
                    f"{flag} {str(out)!r} is the input {in_flag} {str(src)!r}; choose another "
                    "folder.",
                    name=flag,
                    value=path,
                )
        if out.exists() and not out.is_dir():
            raise InvalidParameterError(
                f"{flag} {str(out)!r} is a file, not a folder; give a folder.",
                name=flag,
                value=path,
            )
        self._probe(out / "probe", flag)
        return out

    def _probe(self, out: Path, flag: str) -> None:
        """Create the folder, clear stale temporaries, and create and remove a probe file."""
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            remove_stale_partials(out)
            probe = partial_path(out)
            fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
            os.close(fd)
            os.unlink(probe)
        except OSError as exc:
            raise InvalidParameterError(
                f"{flag} {str(out)!r}: its folder {str(out.parent)!r} cannot be written "
                f"({exc.strerror or exc}); choose a writable folder. Nothing was done.",
                name=flag,
                value=out,
            ) from None


def add_force_option(parser: Any) -> None:
    """Add ``--force`` (:data:`FORCE_HELP`) to an argparse parser of a writing command."""
    parser.add_argument("--force", action="store_true", help=FORCE_HELP)
