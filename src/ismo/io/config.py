"""TOML files of gains, dynamics bounds and design reports.

Files are read with the standard ``tomllib`` (``tomli`` on Python 3.10) and written by the
small writer :func:`dumps`, which prints floats with ``repr`` so a saved file round-trips
exactly. A file has a header and up to three tables::

    format = "ismo"
    version = 1
    [gains]            # the eight fields of ISMOGains
    [bounds]           # the fields of DynamicsBounds (optional)
    [report]           # the scalars of DesignReport (optional; needs [bounds])
    [[report.inequalities]]
    [friction]         # joints, viscous, coulomb, offset, sign_velocity, dead_band
    [model]            # joints, armature, drive_gains, urdf (ismo.io.model_file)

Unknown keys, missing keys and non-positive gains are refused with :class:`ConfigError`.
"""

from __future__ import annotations

import math
import sys
import warnings
from collections.abc import Mapping
from dataclasses import fields
from pathlib import Path
from typing import Any

from ismo.design.bounds import DynamicsBounds
from ismo.design.rule import DesignReport, Inequality
from ismo.errors import ConfigError, IsmoError, MissingDependencyError
from ismo.model.friction import Friction
from ismo.observers.gains import ISMOGains

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    try:
        import tomli as tomllib  # type: ignore[import-not-found,no-redef,unused-ignore]
    except ImportError as exc:
        raise MissingDependencyError(
            "Reading TOML on Python 3.10 needs 'tomli': pip install tomli."
        ) from exc

__all__ = [
    "FORMAT",
    "VERSION",
    "dumps",
    "load_bounds",
    "load_friction",
    "load_gains",
    "load_report",
    "save_bounds",
    "save_friction",
    "save_gains",
    "save_report",
]

FORMAT = "ismo"
VERSION = 1

_GAIN_KEYS = tuple(f.name for f in fields(ISMOGains))
_BOUND_KEYS = tuple(f.name for f in fields(DynamicsBounds))
_INEQ_KEYS = tuple(f.name for f in fields(Inequality))
_REPORT_KEYS = tuple(
    f.name for f in fields(DesignReport) if f.name not in ("gains", "bounds", "inequalities")
)


# ------------------------------------------------------------------ writer
def _value(v: Any, where: str) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        out = v.replace("\\", "\\\\").replace('"', '\\"')
        out = out.replace("\n", "\\n").replace("\t", "\\t").replace("\r", "\\r")
        return f'"{out}"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x, where) for x in v) + "]"
    raise ConfigError(f"Cannot write {where} = {v!r} ({type(v).__name__}) to TOML.")


def _key(k: str) -> str:
    if k and all(c.isalnum() or c in "_-" for c in k):
        return k
    return _value(k, "key")


def dumps(data: Mapping[str, Any]) -> str:
    """Write a mapping as TOML: scalars, arrays, tables and arrays of tables.

    Args:
        data: str keys; values are bool, int, float, str, lists/tuples of those, nested
            mappings (tables) or lists of mappings (arrays of tables).

    Returns:
        The TOML text; ``tomllib.loads(dumps(d)) == d`` for such data (tuples become lists).
    """
    lines: list[str] = []
    _table(data, (), lines)
    return "\n".join(lines).strip() + "\n"


def _table(data: Mapping[str, Any], path: tuple[str, ...], lines: list[str]) -> None:
    sub: list[tuple[str, Any]] = []
    for k, v in data.items():
        if isinstance(v, Mapping) or (
            isinstance(v, list) and v and all(isinstance(x, Mapping) for x in v)
        ):
            sub.append((k, v))
        else:
            lines.append(f"{_key(k)} = {_value(v, '.'.join((*path, k)))}")
    for k, v in sub:
        p = (*path, k)
        name = ".".join(_key(x) for x in p)
        if isinstance(v, Mapping):
            lines += ["", f"[{name}]"]
            _table(v, p, lines)
        else:
            for item in v:
                lines += ["", f"[[{name}]]"]
                _table(item, p, lines)


# ------------------------------------------------------------------ reading helpers
def read_toml(path: str | Path, what: str, size_hint: str, depth_hint: str) -> dict[str, Any]:
    """Read a small TOML file once, bounded, every failure a :class:`ConfigError`.

    Args:
        path: the file.
        what: its kind in messages (``"Config file"``, ``"Log format file"``).
        size_hint: what such a file holds, said when it is larger than
            :data:`ismo.io.files.MAX_CONFIG_BYTES`.
        depth_hint: how deep such a file nests, said when it nests too deeply.
    """
    from ismo.errors import LogFormatError
    from ismo.io.files import MAX_CONFIG_BYTES, open_regular

    p = Path(path)
    try:
        with open_regular(p, what) as fh:
            raw = fh.read(MAX_CONFIG_BYTES + 1)
        if len(raw) > MAX_CONFIG_BYTES:
            raise ConfigError(
                f"{what} {str(p)!r} is larger than {MAX_CONFIG_BYTES} bytes; {size_hint}"
            )
        data: dict[str, Any] = tomllib.loads(raw.decode("utf-8"))
    except LogFormatError as exc:  # missing, a FIFO, a device, a folder, a link loop
        raise ConfigError(str(exc)) from None
    except RecursionError:
        raise ConfigError(
            f"{what} {str(p)!r} nests tables or arrays too deeply to read; {depth_hint}"
        ) from None
    except FileNotFoundError as exc:
        raise ConfigError(f"{what} {str(p)!r} does not exist.") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{what} {str(p)!r} is not valid TOML: {exc}.") from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"{what} {str(p)!r} is not UTF-8 text ({exc}); save it as UTF-8."
        ) from exc
    except OSError as exc:  # a folder, no permission
        raise ConfigError(f"{what} {str(p)!r} cannot be read: {exc}.") from exc
    return data


def _read(path: str | Path) -> dict[str, Any]:
    p = Path(path)
    data = read_toml(
        p,
        "Config file",
        "an ismo TOML file (gains, bounds, friction) is a few kilobytes.",
        "an ismo TOML file has at most two levels.",
    )
    if data.get("format") != FORMAT or data.get("version") != VERSION:
        raise ConfigError(
            f'Config file {str(p)!r} must start with format = "{FORMAT}" and version = '
            f"{VERSION}; got format = {data.get('format')!r}, version = {data.get('version')!r}."
        )
    unknown = set(data) - {"format", "version", "gains", "bounds", "report", "friction", "model"}
    if unknown:
        raise ConfigError(
            f"Config file {str(p)!r} has unknown top-level key(s) {sorted(unknown)}; allowed "
            "are format, version, [gains], [bounds], [report], [friction], [model]."
        )
    return data


def _exact_keys(
    table: Any, keys: tuple[str, ...], where: str, optional: tuple[str, ...] = ()
) -> dict[str, Any]:
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where} must be a TOML table, got {type(table).__name__}.")
    unknown = sorted(set(table) - set(keys))
    missing = [k for k in keys if k not in table and k not in optional]
    if unknown:
        raise ConfigError(f"{where} has unknown key(s) {unknown}; valid keys are {list(keys)}.")
    if missing:
        raise ConfigError(f"{where} is missing key(s) {missing}; add them (see examples/).")
    return dict(table)


def _build(cls: Any, values: dict[str, Any], where: str) -> Any:
    try:
        return cls(**values)
    except IsmoError as exc:
        raise ConfigError(f"{where} is invalid: {exc}") from exc


def _gains_from(table: Any, where: str) -> ISMOGains:
    # ``delay`` (the designed extraction delay [s]) is written only when the design set it.
    values = _exact_keys(
        table, _GAIN_KEYS, where, optional=("delay", "torque_bound", "velocity_bound")
    )
    for k in ("gamma1", "gamma2", "torque_bound", "velocity_bound"):
        if isinstance(values.get(k), list):
            values[k] = tuple(values[k])
    for k, v in values.items():
        items = v if isinstance(v, tuple) else (v,)
        if not items or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in items):
            raise ConfigError(f"{where}.{k} must be a number (or a list for Γ), got {v!r}.")
    gains: ISMOGains = _build(ISMOGains, values, where)
    return gains


#: Keys of files written before a rename: old name -> new name (read for one release).
_RENAMED_BOUND_KEYS = {"velocity_max": "kinetic_speed_bound"}


def _bounds_from(table: Any, where: str) -> DynamicsBounds:
    if isinstance(table, Mapping) and any(k in table for k in _RENAMED_BOUND_KEYS):
        table = dict(table)
        for old, new in _RENAMED_BOUND_KEYS.items():
            if old in table and new not in table:
                warnings.warn(
                    f"{where}: the key {old!r} is deprecated; it is read as {new!r}. Save "
                    "the file again to write the new name.",
                    DeprecationWarning,
                    stacklevel=4,
                )
                table[new] = table.pop(old)
    values = _exact_keys(table, _BOUND_KEYS, where)
    b: DynamicsBounds = _build(DynamicsBounds, values, where)
    return b


# ------------------------------------------------------------------ public API
def _write(path: str | Path, data: Mapping[str, Any]) -> Path:
    from ismo.io.output import atomic_path

    p = Path(path)
    text = dumps(data)
    with atomic_path(p) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return p


def _header() -> dict[str, Any]:
    return {"format": FORMAT, "version": VERSION}


def save_gains(gains: ISMOGains, path: str | Path) -> Path:
    """Write ``gains`` to a TOML file (a ``[gains]`` table); return the path."""
    return _write(path, {**_header(), "gains": gains.to_dict()})


def load_gains(path: str | Path) -> ISMOGains:
    """Read the ``[gains]`` table of a TOML file written by this module.

    Raises:
        ConfigError: missing file or table, unknown or missing key, non-positive gain.
    """
    data = _read(path)
    if "gains" not in data:
        raise ConfigError(f"Config file {str(path)!r} has no [gains] table.")
    return _gains_from(data["gains"], "[gains]")


def save_bounds(bounds: DynamicsBounds, path: str | Path) -> Path:
    """Write ``bounds`` to a TOML file (a ``[bounds]`` table); return the path."""
    return _write(path, {**_header(), "bounds": bounds.to_dict()})


def load_bounds(path: str | Path) -> DynamicsBounds:
    """Read the ``[bounds]`` table of a TOML file written by this module.

    Raises:
        ConfigError: missing file or table, unknown or missing key, invalid value.
    """
    data = _read(path)
    if "bounds" not in data:
        raise ConfigError(f"Config file {str(path)!r} has no [bounds] table.")
    return _bounds_from(data["bounds"], "[bounds]")


def save_report(report: DesignReport, path: str | Path) -> Path:
    """Write a design report (gains, bounds and the report) to a TOML file."""
    rep: dict[str, Any] = {}
    for k in _REPORT_KEYS:
        v = getattr(report, k)
        rep[k] = list(v) if isinstance(v, tuple) else v
    rep["inequalities"] = [{k: getattr(i, k) for k in _INEQ_KEYS} for i in report.inequalities]
    data = {
        **_header(),
        "gains": report.gains.to_dict(),
        "bounds": report.bounds.to_dict(),
        "report": rep,
    }
    return _write(path, data)


def load_report(path: str | Path) -> DesignReport:
    """Read a design report written by :func:`save_report`.

    Raises:
        ConfigError: missing table, unknown or missing key, invalid value.
    """
    data = _read(path)
    for t in ("gains", "bounds", "report"):
        if t not in data:
            raise ConfigError(f"Config file {str(path)!r} has no [{t}] table; it is no report.")
    gains = _gains_from(data["gains"], "[gains]")
    bounds = _bounds_from(data["bounds"], "[bounds]")
    rep = _exact_keys(data["report"], (*_REPORT_KEYS, "inequalities"), "[report]")
    ineqs = []
    for j, item in enumerate(rep.pop("inequalities")):
        ineqs.append(
            _build(
                Inequality,
                _exact_keys(item, _INEQ_KEYS, f"[[report.inequalities]] {j}"),
                "inequality",
            )
        )
    for k in ("q_d_max", "notes"):
        rep[k] = tuple(rep[k])
    report: DesignReport = _build(
        DesignReport,
        {**rep, "gains": gains, "bounds": bounds, "inequalities": tuple(ineqs)},
        "[report]",
    )
    return report


_FRICTION_KEYS = ("joints", "viscous", "coulomb", "offset", "sign_velocity", "dead_band")


def save_friction(friction: Friction, joint_names: Any, path: str | Path) -> Path:
    """Write a friction model to a TOML file (a ``[friction]`` table); return the path.

    Args:
        friction: the model; its vectors are written in ``joint_names`` order
            (viscous [N m s/rad], coulomb [N m], offset [N m], sign_velocity [rad/s],
            dead_band [rad/s]).
        joint_names: the joint of each entry, so the file is checked against the robot.
        path: the output file.
    """
    names = [str(n) for n in joint_names]
    if len(names) != friction.nv:
        raise ConfigError(
            f"save_friction got {len(names)} joint names for a friction model of "
            f"{friction.nv} joints; pass robot.joint_names."
        )
    table = {
        "joints": names,
        "viscous": [float(x) for x in friction.viscous],
        "coulomb": [float(x) for x in friction.coulomb],
        "offset": [float(x) for x in friction.offset],
        "sign_velocity": [float(x) for x in friction.sign_velocity],
        "dead_band": [float(x) for x in friction.dead_band],
    }
    return _write(path, {**_header(), "friction": table})


def load_friction(path: str | Path, joint_names: Any = None) -> Friction:
    """Read the ``[friction]`` table of a TOML file written by :func:`save_friction`.

    Args:
        path: the file.
        joint_names: the robot's joints; the file's entries are reordered to them, and
            a file for other joints is refused. None keeps the file's order.

    Raises:
        ConfigError: missing file or table, unknown or missing key, a value that is no
            number, negative viscous/Coulomb coefficients, or joints that do not match.
    """
    data = _read(path)
    if "friction" not in data:
        raise ConfigError(f"Config file {str(path)!r} has no [friction] table.")
    table = _exact_keys(data["friction"], _FRICTION_KEYS, "[friction]", optional=("dead_band",))
    names = table.pop("joints")
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise ConfigError("[friction].joints must be a list of joint names.")
    for k, v in table.items():
        if (
            not isinstance(v, list)
            or len(v) != len(names)
            or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in v)
        ):
            raise ConfigError(
                f"[friction].{k} must be a list of {len(names)} numbers (one per joint of "
                f"'joints'), got {v!r}."
            )
    if joint_names is not None:
        wanted = [str(n) for n in joint_names]
        if sorted(wanted) != sorted(names):
            raise ConfigError(
                f"Friction file {str(path)!r} is for the joints {names}, but the robot has "
                f"{wanted}; identify the friction for this robot (ismo identify)."
            )
        order = [names.index(n) for n in wanted]
        table = {k: [v[i] for i in order] for k, v in table.items()}
    fric: Friction = _build(Friction, table, "[friction]")
    return fric
