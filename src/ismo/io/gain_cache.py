"""The default gains of a robot, designed once and kept in an on-disk cache.

:func:`default_gains` is what ``ismo estimate`` runs without ``--gains``: Table V for the
paper arm, otherwise the design of :mod:`ismo.design.defaults` (a 20 N contact force at
the robot's tool frame, at the log's dt). A design takes seconds (about 5 s on a Panda),
so its report is written, with :func:`ismo.io.config.save_report`, to

    <cache dir>/gains-<model name>-<first 16 hex digits of the design key>.toml

where the key (:func:`ismo.design.defaults.design_key`) hashes everything that
determines the design, so an edited robot or another dt never reads a stale design. The
file is an ordinary gains file: ``ismo estimate --gains FILE`` reads it.

The cache dir is ``$ISMO_CACHE_DIR`` if set, else the user cache dir of the platform:
``$XDG_CACHE_HOME/ismo`` (``~/.cache/ismo`` when unset) on Linux and other POSIX systems,
``~/Library/Caches/ismo`` on macOS, ``%LOCALAPPDATA%/ismo/Cache`` on Windows. Delete it
at any time; it is rebuilt on demand. An entry that cannot be read (corrupt, truncated,
another format) is ignored and written again; entries are written to a temporary file and
renamed, so an interrupted run leaves no partial entry. A cache dir that cannot be written
only costs the design next time (the result says why).
"""

from __future__ import annotations

import os
import re
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ismo.design.defaults import (
    DefaultDesign,
    bounds_key,
    default_design,
    is_paper_arm,
    run_default_design,
)
from ismo.design.sensor import estimate_sensor
from ismo.io.config import load_bounds, load_report, save_bounds, save_report
from ismo.observers.gains import ISMOGains

if TYPE_CHECKING:
    from ismo.design.bounds import DynamicsBounds
    from ismo.design.report import DesignReport
    from ismo.io.logs import Log
    from ismo.model.robot import Robot

__all__ = [
    "CACHE_ENV",
    "DefaultGains",
    "cache_dir",
    "cache_path",
    "default_gains",
    "log_residual",
]

#: Environment variable naming the cache dir (overrides the platform's user cache dir).
CACHE_ENV = "ISMO_CACHE_DIR"


def cache_dir() -> Path:
    """The cache dir: ``$ISMO_CACHE_DIR``, else the platform's user cache dir + ``ismo``."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env).expanduser()
    home = Path.home()
    if sys.platform == "win32":
        local = os.environ.get("LOCALAPPDATA")
        return (Path(local) if local else home / "AppData" / "Local") / "ismo" / "Cache"
    if sys.platform == "darwin":
        return home / "Library" / "Caches" / "ismo"
    xdg = os.environ.get("XDG_CACHE_HOME")
    # The XDG spec: a relative $XDG_CACHE_HOME is invalid and must be ignored.
    base = Path(xdg) if xdg and Path(xdg).is_absolute() else home / ".cache"
    return base / "ismo"


def cache_path(robot: Robot, design: DefaultDesign, directory: str | Path | None = None) -> Path:
    """The cache file of ``design`` (not Table V) for ``robot`` in ``directory``."""
    slug = re.sub(r"[^A-Za-z0-9_.-]+", "_", str(robot.model.name) or "robot").strip("._")[:40]
    where = Path(directory) if directory is not None else cache_dir()
    return where / f"gains-{slug or 'robot'}-{design.key[:16]}.toml"


@dataclass(frozen=True)
class DefaultGains:
    """The default gains of a robot at a dt, and where they come from.

    Attributes:
        gains: the gains.
        design: what they are (:class:`~ismo.design.defaults.DefaultDesign`).
        path: the cache file holding them (None for Table V, or if it could not be
            written).
        cached: True if they were read from the cache, False if designed now (or Table V).
        seconds: wall time of the design [s] (0 when read or Table V).
        note: why the design could not be cached, or None.
    """

    gains: ISMOGains
    design: DefaultDesign
    path: Path | None
    cached: bool
    seconds: float
    note: str | None = None

    def describe(self) -> str:
        """One line: which gains, designed for what, and where they are cached."""
        d = self.design
        if d.table_v:
            return "Table V of the paper (designed for this arm)"
        parts = [f"{d.describe()}, dt = {1e3 * d.dt:.6g} ms"]
        if self.cached:
            parts.append(f"cached in {self.path}")
        elif self.path is not None:
            parts.append(f"designed in {self.seconds:.1f} s, cached in {self.path}")
        else:
            parts.append(f"designed in {self.seconds:.1f} s, {self.note}")
        return f"designed for {d.robot} ({'; '.join(parts)})"


def _bounds(
    robot: Robot, design: DefaultDesign, directory: str | Path | None, cache: bool
) -> DynamicsBounds:
    """The design's dynamics bounds, from the cache (``bounds-<model>-<key>.toml``) or new.

    They depend on the model and the sampling only (:func:`~ismo.design.defaults.bounds_key`),
    so every log of a robot shares them; unreadable entries are computed and written again.
    """
    from ismo.design.bounds import compute_bounds

    slug = cache_path(robot, design, directory).name.split("-")[1]
    where = Path(directory) if directory is not None else cache_dir()
    path = where / f"bounds-{slug}-{bounds_key(robot, design)[:16]}.toml"
    if cache:
        try:
            return load_bounds(path)
        except Exception:  # noqa: BLE001 - as for the gains: compute and write again
            pass
    bounds = compute_bounds(robot, samples=design.samples, seed=design.seed)
    if cache:
        from ismo.io.output import atomic_path

        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            with atomic_path(path) as tmp:
                save_bounds(bounds, tmp)
        except OSError:
            pass  # the gains' own write reports an unwritable cache
    return bounds


def _atomic_save_report(report: DesignReport, path: Path) -> None:
    from ismo.io.output import atomic_path

    with atomic_path(path) as tmp:
        save_report(report, tmp)


#: The first pass's residual bound per joint: this quantile of |r_j| over its valid
#: samples [-] ...
RESIDUAL_QUANTILE = 0.999
#: ... times this margin [-] (the ISMO's estimate lags and rings unlike the first pass's).
RESIDUAL_MARGIN = 1.25


def log_residual(robot: Robot, log: Log) -> tuple[float, ...]:
    """The first pass of the default design: per joint, the residual torque a log shows.

    The momentum observer (it needs no design) runs on the log at the design's minimum
    delay (:func:`ismo.design.rule.minimum_delay`), on the log's own timestamps; the bound
    of joint j is ``RESIDUAL_MARGIN`` × the ``RESIDUAL_QUANTILE`` quantile of |r_j| over
    its valid samples [N m]: model error, friction and the log's own contacts, which the
    design set has to hold.
    """
    from ismo.design.rule import minimum_delay
    from ismo.observers.momentum import MomentumObserver

    obs = MomentumObserver(robot, log.dt, delay=minimum_delay(log.dt))
    res = obs.estimate(log.q, log.tau, t=log.t)
    r = np.abs(res.tau_ext[res.valid]) if res.valid.any() else np.abs(res.tau_ext)
    bound = RESIDUAL_MARGIN * np.quantile(r, RESIDUAL_QUANTILE, axis=0)
    # A joint the log never loads still gets a bound: a hundredth of the largest.
    bound = np.maximum(bound, 1e-2 * max(float(bound.max()), 1e-3))
    return tuple(float(x) for x in bound)


def default_gains(
    robot: Robot,
    dt: float,
    *,
    log: Log | None = None,
    directory: str | Path | None = None,
    cache: bool = True,
    on_design: Callable[[DefaultDesign], None] | None = None,
) -> DefaultGains:
    """The default ISMO gains of ``robot`` at sample period ``dt`` [s], cached on disk.

    Table V (:meth:`ISMOGains.paper`) for the paper arm; for any other robot the design
    of :mod:`ismo.design.defaults` (a contact force ‖f‖ ≤ 20 N at
    :func:`~ismo.design.defaults.tool_frames`), read from the cache if it holds it, else
    designed and written there (see the module docstring).

    With a ``log``, the defaults come from the robot and the sensor: the position
    resolution and noise are estimated from ``log.q``
    (:func:`ismo.design.sensor.estimate_sensor`) and set the extraction delay, and the
    residual a first pass measures on the log (:func:`log_residual`) is added to the
    disturbance set, so that a real log is neither out of bounds throughout nor estimated
    with gains too weak for it.

    Args:
        robot: the observer's model (only read).
        dt: sample period [s], e.g. ``log.dt``.
        log: the log the gains are for (:func:`ismo.io.logs.read_log`); None: a contact
            force alone, no sensor noise.
        directory: the cache dir (default :func:`cache_dir`).
        cache: False to design anew and write nothing.
        on_design: called with the design just before it runs (not on a cache hit), e.g.
            to tell a user why the next seconds pass (talos: about two minutes).

    Returns:
        The gains and where they come from.

    Raises:
        InvalidParameterError: ``dt`` is not a positive number.
    """
    if log is None or is_paper_arm(robot):
        design = default_design(robot, dt)
    else:
        sensor = estimate_sensor(log.q)
        design = default_design(
            robot,
            dt,
            quantization=sensor.quantization,
            position_noise=sensor.position_noise,
            residual=log_residual(robot, log),
        )
    if design.table_v:
        return DefaultGains(ISMOGains.paper(), design, None, False, 0.0)
    path = cache_path(robot, design, directory)
    if cache:
        try:
            return DefaultGains(load_report(path).gains, design, path, True, 0.0)
        except Exception:  # noqa: BLE001 - any unreadable entry (missing, corrupt,
            pass  # truncated, another format) is ignored: design anew and write it again
    if on_design is not None:
        on_design(design)
    start = time.perf_counter()
    report = run_default_design(robot, design, _bounds(robot, design, directory, cache))
    seconds = time.perf_counter() - start
    if not cache:
        return DefaultGains(report.gains, design, None, False, seconds, "not cached (cache=False)")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        _atomic_save_report(report, path)
    except OSError as exc:
        note = f"not cached: {path.parent} cannot be written ({exc.strerror or exc})"
        return DefaultGains(report.gains, design, None, False, seconds, note)
    return DefaultGains(report.gains, design, path, False, seconds)
