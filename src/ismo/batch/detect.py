"""Contacts in a batch's estimates: thresholds calibrated per robot, then detection per log.

Both steps run on Dask workers on the estimate files the batch wrote, with
:class:`ismo.detection.ContactDetector`: ``from_contact_free_run`` for the thresholds,
``detect`` for the contacts.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import PurePosixPath
from typing import Any

import numpy as np

__all__ = ["calibrate", "contacts_path", "detect_contacts"]


def _read(url: str) -> Any:
    from ismo.batch.files import fs_of, is_local
    from ismo.io.logs import read_estimates

    fs, path = fs_of(url)
    if is_local(fs):
        return read_estimates(path)
    import tempfile

    with tempfile.TemporaryDirectory(prefix="ismo-batch-") as tmp:
        local = f"{tmp}/{PurePosixPath(path).name}"
        fs.get(path, local)
        return read_estimates(local)


def calibrate(outputs: Sequence[str], k: float, skip: float, floor: float) -> dict[str, Any]:
    """Thresholds of one robot: k × the RMS of its contact-free estimates.

    Args:
        outputs: the robot's estimate files of contact-free logs.
        k: threshold in multiples of the RMS [-].
        skip: start-up time of each log left out [s].
        floor: smallest threshold [N m].

    Returns:
        ``joint_names`` and the detector's ``settings`` (thresholds [N m], timing).
    """
    from ismo.detection import ContactDetector

    parts, dt, names = [], None, None
    for url in outputs:
        res = _read(url)
        use = np.asarray(res.valid, dtype=bool) & (res.t >= res.t[0] + skip)
        parts.append(np.asarray(res.tau_ext)[use])
        if dt is None:
            dt, names = float(np.median(np.diff(res.t))), list(res.joint_names)
    assert dt is not None and names is not None
    det = ContactDetector.from_contact_free_run(np.concatenate(parts), dt, k=k, floor=floor)
    return {"joint_names": names, "settings": det.settings}


def contacts_path(output: str) -> str:
    """The contacts file beside an estimates file: ``<stem>_contacts.csv``."""
    stem = output.rsplit(".", 1)[0]
    stem = stem[: -len("_estimates")] if stem.endswith("_estimates") else stem
    return f"{stem}_contacts.csv"


def detect_contacts(output: str, calibration: dict[str, Any]) -> tuple[int, dict[str, float]]:
    """Detect the contacts of one estimates file and write them beside it.

    The file ``<stem>_contacts.csv`` has one line per contact: ``start``, ``end``,
    ``onset`` [s] and ``joints`` (the joints over their threshold, ``;``-separated).

    Returns:
        The number of contacts and each joint's threshold [N m].
    """
    from ismo.batch.files import write_atomic
    from ismo.detection import ContactDetector

    res = _read(output)
    settings = calibration["settings"]
    thr = np.asarray(settings.thresholds, dtype=float)
    names = list(calibration["joint_names"])
    det = ContactDetector(settings, float(np.median(np.diff(res.t))))
    report = det.detect(res.t, res.tau_ext, valid=res.valid)
    lines = ["start,end,onset,joints"]
    for (start, end), onset, joints in zip(
        report.intervals, report.onsets, report.joints, strict=True
    ):
        lines.append(f"{start!r},{end!r},{onset!r},{';'.join(names[j] for j in joints)}")
    write_atomic(contacts_path(output), ("\n".join(lines) + "\n").encode())
    return len(report.intervals), {n: float(x) for n, x in zip(names, thr, strict=True)}
