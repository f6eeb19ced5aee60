"""Files of a batch through fsspec: URLs, atomic writes and the hash of a log's bytes.

Every path of a batch (logs, outputs, records, the summary) is a local path or an fsspec
URL (``memory://``, ``s3://`` with s3fs installed, ...).
"""

from __future__ import annotations

import hashlib
import os
import threading
from pathlib import PurePosixPath
from typing import Any

from ismo.errors import MissingDependencyError

__all__ = ["SUMMARY_FILE", "fs_of", "input_hash", "is_local", "join_url", "url_of", "write_atomic"]

#: The summary's file name inside the output folder.
SUMMARY_FILE = "summary.parquet"
_CHUNK = 1 << 22


def _fsspec() -> Any:
    try:
        import fsspec
    except ModuleNotFoundError:
        raise MissingDependencyError(
            "ismo batch needs fsspec and dask[distributed]; pip install 'ismo[batch]'."
        ) from None
    return fsspec


def fs_of(url: str) -> tuple[Any, str]:
    """The fsspec file system of ``url`` and the path on it."""
    fs, path = _fsspec().core.url_to_fs(url)
    return fs, path


def is_local(fs: Any) -> bool:
    """True for the local file system (paths are handed to the command as they are)."""
    return "file" in (fs.protocol if isinstance(fs.protocol, tuple) else (fs.protocol,))


def url_of(fs: Any, path: str) -> str:
    """A path of ``fs`` as the user writes it: a local path, else a URL with protocol."""
    return path if is_local(fs) else str(fs.unstrip_protocol(path))


def join_url(url: str, *parts: str) -> str:
    """``url/part/...`` (fsspec paths use ``/`` on every file system)."""
    return "/".join([url.rstrip("/"), *parts])


def input_hash(url: str) -> str:
    """SHA-256 [hex] of a log's bytes (of every file, and its name, in a log folder)."""
    fs, path = fs_of(url)
    h = hashlib.sha256()
    if fs.isdir(path):
        files = sorted(p for p in fs.find(path) if not fs.isdir(p))
        for p in files:
            h.update(PurePosixPath(p).relative_to(PurePosixPath(path)).as_posix().encode())
            h.update(b"\0")
            _hash_file(fs, p, h)
    else:
        _hash_file(fs, path, h)
    return h.hexdigest()


def _hash_file(fs: Any, path: str, h: Any) -> None:
    with fs.open(path, "rb") as f:
        while chunk := f.read(_CHUNK):
            h.update(chunk)


def write_atomic(url: str, data: bytes) -> None:
    """Write ``data`` under a temporary name beside ``url``, then move it into place."""
    fs, path = fs_of(url)
    parent = path.rsplit("/", 1)[0]
    fs.makedirs(parent, exist_ok=True)
    tmp = f"{path}.{os.getpid()}.{threading.get_ident()}.tmp"
    with fs.open(tmp, "wb") as f:
        f.write(data)
    fs.mv(tmp, path)
