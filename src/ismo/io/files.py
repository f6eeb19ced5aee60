"""Opening input files safely: once, regular files only (docs/reliability.md).

Every reader of ismo opens its input through :func:`open_regular`, so a FIFO, a device such
as ``/dev/zero``, a socket, a folder or a symbolic link loop is refused with one clear
message before anything is read, and the file that was checked is the file that is read.
"""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path
from typing import BinaryIO

from ismo.errors import LogFormatError

__all__ = ["MAX_CONFIG_BYTES", "open_regular"]

#: Largest TOML file read as a log format or configuration [bytes].
MAX_CONFIG_BYTES = 1 << 20


def open_regular(path: Path, what: str) -> BinaryIO:
    """Open ``path`` for reading in binary, once; refuse anything but a regular file.

    The file is opened without blocking and checked on the open descriptor, so a FIFO, a
    device (``/dev/zero``), a socket or a folder is refused before anything is read, and
    the file checked is the file read.

    Raises:
        LogFormatError: not a regular file, a symbolic link loop, or unreadable.
    """
    src = str(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as exc:
        raise LogFormatError(_os_reason(what, src, exc)) from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            kind = (
                "a folder"
                if stat.S_ISDIR(mode)
                else "a FIFO (named pipe)"
                if stat.S_ISFIFO(mode)
                else "a device"
                if stat.S_ISCHR(mode) or stat.S_ISBLK(mode)
                else "not a regular file"
            )
            raise LogFormatError(
                f"{what} {src!r} is {kind}; ismo reads regular files only (a pipe or device "
                "could block or never end). Save the data to a file and pass that."
            )
        if hasattr(os, "set_blocking"):
            os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def _os_reason(what: str, src: str, exc: OSError) -> str:
    if exc.errno == errno.ELOOP:
        return f"{what} {src!r} is a symbolic link loop; point the link at a real file."
    if exc.errno == errno.ENOENT:
        return f"{what} {src!r} does not exist; check the path."
    return f"{what} {src!r} cannot be read ({exc.strerror or exc}); check the file."
