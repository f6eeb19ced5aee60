"""Log layouts: which column holds what, in which unit and with which sign.

A :class:`LogFormat` tells :func:`ismo.read_log` where to find each signal of a log:

    * ``time`` [the unit of ``time_unit``]: the time column (or file);
    * ``q`` [rad], ``tau`` [N m]: required, one column per joint;
    * ``v`` [rad/s] (measured velocity) and ``reference`` [N m] (an external-torque
      estimate or truth to compare against): optional unless listed in ``required``. The
      default velocity columns ``v_<joint>`` may also be named ``velocity_<joint>``, the
      name :func:`ismo.write_estimates` gives the estimated velocity.

Joint column patterns use ``{i}`` for the 0-based joint index in the model's joint order
(``q[{i}]`` → ``q[0]`` … ``q[6]``) or ``{joint}`` for the joint name
(``q_{joint}`` → ``q_panda_joint1``). Every signal is multiplied by its scale after
reading, so a reference logged with the opposite sign has ``reference_scale = -1`` and
positions logged in degrees have ``q_scale = π/180``. A scale is one number or one number
per joint (model joint order): a current-driven arm logs motor currents [A], and its
per-joint drive gains K [N m/A] as ``tau_scale`` make them joint torques τ = K·i.

A table without a header row names its columns in ``names``, in file order; an entry
with ``{i}`` (or ``{joint}``) stands for one column per joint.

Two layouts exist: ``"table"`` (one CSV or text table with a header row; patterns are
column names) and ``"files"`` (a folder with one whitespace-separated text file per
signal, N values for time and N·n values, one sample after the other, per joint signal;
patterns are file-name globs).

Presets (:data:`PRESETS`, ``--preset NAME`` on the command line):

``franka``
    libfranka's ``franka::RobotState`` as logged by the usual tools (one CSV row per 1 kHz
    control tick, column names ``field[i]`` for joint i = 0 … 6):

    ===========================  ===========================================================
    ``duration``                 time since the start of the motion [ms] (``RobotState::time``
                                 is also logged in ms by most tools)
    ``q[i]``                     measured joint position [rad]
    ``dq[i]``                    measured joint velocity [rad/s] (→ ``v``)
    ``tau_J[i]``                 measured link-side joint torque [N m] (→ ``tau``); this is
                                 the torque to feed the observer, not ``tau_J_d`` (the
                                 commanded torque, which excludes gravity)
    ``tau_ext_hat_filtered[i]``  Franka's own external-torque estimate [N m], the torque
                                 the robot exerts on its environment, i.e. the opposite of
                                 the external torque acting on the robot (→ ``reference``
                                 with scale −1)
    ===========================  ===========================================================

``ur10e``
    Universal Robots e-Series logs in the layout of ``parseURData.m`` of
    ``shamilmamedov/dynamic_calibration`` (RTDE fields, one CSV row per controller tick,
    **no header row**; the columns are named after the RTDE fields):

    ===========================  ===========================================================
    ``timestamp``                controller time [s]
    ``actual_q_{i}``             measured joint position [rad] (6 columns)
    ``actual_qd_{i}``            measured joint velocity [rad/s] (→ ``v``)
    ``actual_current_{i}``       measured motor current [A] (→ ``tau``, times ``tau_scale``)
    ``target_current_{i}``       the controller's target current [A] (not read)
    ``target_moment_{i}``        the controller's target torque [N m] (not read)
    ===========================  ===========================================================

    ``tau_scale`` holds the UR10e drive gains K = (10.0, 10.6956, 8.4566, 9.0029, 9.4800,
    10.1232) N m/A that its authors estimated (``UR10E_parameters.txt``, ``drvGains``),
    so τ = K·i. For another robot of the series give its own gains
    (``--tau-scale K1 … K6``, or ``ismo identify --drive-gains``).

``gaz``
    The free-motion identification logs of Gaz et al. (``FrankaEmikaPandaDynModel``,
    ``rbt_log/``): a folder with ``*_time.txt`` [s], ``*_positions.txt`` [rad],
    ``*_velocity.txt`` [rad/s] and ``*_torques.txt`` [N m] (measured joint torque), one
    value per line, 7 values per sample. No reference (the motion is free, so the external
    torque is zero).

A format is also read from TOML (:func:`load_log_format`): the keys are the field names
below, optionally ``preset = "NAME"`` to start from a preset, e.g.::

    preset = "franka"
    time = "time"
    time_unit = "ms"
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Collection, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from ismo.errors import ConfigError, InvalidParameterError, LogFormatError

__all__ = [
    "DEFAULT_FORMAT",
    "PRESETS",
    "SIGNALS",
    "TIME_UNITS",
    "UR10E_DRIVE_GAINS",
    "VELOCITY_ALIAS",
    "LogFormat",
    "load_log_format",
    "preset",
]

#: A signal's scale [-]: one number, or one per joint (the model's joint order).
Scale = float | tuple[float, ...]

#: Seconds per unit of a time column [s].
TIME_UNITS: Mapping[str, float] = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
#: The signals a format maps, in reading order.
SIGNALS = ("q", "tau", "v", "reference")
_OPTIONAL = ("v", "reference")
#: The default velocity columns ``v_<joint>`` [rad/s], and the name they may also have:
#: ``velocity_<joint>``, as :class:`ismo.ObserverResult` and the estimates files name the
#: velocity (:meth:`LogFormat.columns_in`).
_DEFAULT_V = "v_{joint}"
VELOCITY_ALIAS = "velocity_{joint}"


#: Longest column pattern accepted [characters].
MAX_PATTERN_LENGTH = 256
#: Widest format field of a pattern (``{i:>3}``) [characters].
MAX_FIELD_WIDTH = 32


def _check_pattern(key: str, pattern: str) -> None:
    """Refuse a pattern that names other fields than {i}/{joint} or asks for a huge width.

    Formatting ``{i:>2000000000}`` would build a 2 GB string per column, and
    ``{joint.__class__}`` reaches attributes: the pattern is parsed first, each field must
    be ``i`` or ``joint`` and any number in its format spec at most
    :data:`MAX_FIELD_WIDTH`.

    Raises:
        InvalidParameterError: the pattern is too long, or a field is not allowed.
    """
    import string

    if len(pattern) > MAX_PATTERN_LENGTH:
        raise InvalidParameterError(
            f"LogFormat.{key} pattern is {len(pattern)} characters long, more than the "
            f"{MAX_PATTERN_LENGTH} a column name may have.",
            name=key,
            value=pattern[:40] + "...",
        )
    try:
        fields = list(string.Formatter().parse(pattern))
    except ValueError as exc:
        raise InvalidParameterError(
            f"LogFormat.{key} pattern {pattern!r} is not valid: {exc}; use {{i}} for the "
            "0-based joint index or {joint} for the joint name.",
            name=key,
            value=pattern,
        ) from None
    for _, name, spec, _ in fields:
        if name is None:
            continue
        if name not in ("i", "joint"):
            raise InvalidParameterError(
                f"LogFormat.{key} pattern {pattern!r} is not valid: it has the field "
                f"{{{name}}}; only {{i}} (the 0-based joint index) and {{joint}} (the joint "
                "name) are allowed.",
                name=key,
                value=pattern,
            )
        widths = [int(w) for w in re.findall(r"\d+", spec or "")]
        if any(w > MAX_FIELD_WIDTH for w in widths) or "{" in (spec or ""):
            raise InvalidParameterError(
                f"LogFormat.{key} pattern {pattern!r} asks for a field width beyond "
                f"{MAX_FIELD_WIDTH} characters (or a nested field); use e.g. {{i}} or "
                "{i:02d}.",
                name=key,
                value=pattern,
            )


@dataclass(frozen=True)
class LogFormat:
    """Where each signal of a log is and how to convert it (settings; validated).

    Attributes:
        name: a label used in messages (the preset's name, ``"custom"``, ...).
        time: the time column (``"table"``) or file glob (``"files"``).
        time_unit: unit of the time column: ``"s"``, ``"ms"``, ``"us"`` or ``"ns"``.
        q: pattern of the joint position columns [rad after ``q_scale``].
        tau: pattern of the joint torque columns [N m after ``tau_scale``]: the measured
            joint torque where the robot has torque sensors.
        v: pattern of measured joint velocity columns [rad/s after ``v_scale``], or None.
            The default ``v_{joint}`` also reads ``velocity_{joint}`` columns
            (:meth:`columns_in`).
        reference: pattern of a reference external torque [N m after
            ``reference_scale``] (an estimate to compare against), or None.
        q_scale: factor applied to q [-] (π/180 for degrees): one number, or a tuple of
            one per joint in the model's joint order (as every scale).
        tau_scale: factor applied to τ [-], or per joint: the drive gains K [N m/A] of a
            log of motor currents.
        v_scale: factor applied to v [-].
        reference_scale: factor applied to the reference [-] (−1 for a reference logged
            as the torque the robot exerts instead of the torque acting on it).
        required: optional signals (``"v"``, ``"reference"``) that must be in the log;
            a required pattern that matches no column is an error, any other optional
            signal is read only when all its columns exist.
        layout: ``"table"`` (one CSV/text table with a header) or ``"files"`` (a folder
            with one text file per signal).
        delimiter: column separator of a table: ``","``, ``";"``, a tab or ``" "``
            (any run of whitespace).
        names: the column names of a table **without a header row**, in file order (an
            entry with ``{i}`` or ``{joint}`` stands for one column per joint, in the
            model's joint order), or None: the first row is the header.
    """

    name: str = "ismo"
    time: str = "t"
    time_unit: str = "s"
    q: str = "q_{joint}"
    tau: str = "tau_{joint}"
    v: str | None = _DEFAULT_V
    reference: str | None = "tau_ext_{joint}"
    q_scale: Scale = 1.0
    tau_scale: Scale = 1.0
    v_scale: Scale = 1.0
    reference_scale: Scale = 1.0
    required: tuple[str, ...] = ()
    layout: Literal["table", "files"] = "table"
    delimiter: str = ","
    names: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        """Validate every field."""
        for key in ("name", "time", "q", "tau"):
            value = getattr(self, key)
            if not isinstance(value, str) or not value.strip():
                raise InvalidParameterError(
                    f"LogFormat.{key} must be a non-empty string, but got {value!r}.",
                    name=key,
                    value=value,
                )
        for key in _OPTIONAL:
            value = getattr(self, key)
            if value is not None and (not isinstance(value, str) or not value.strip()):
                raise InvalidParameterError(
                    f"LogFormat.{key} must be a column pattern or None, but got {value!r}.",
                    name=key,
                    value=value,
                )
        if self.time_unit not in TIME_UNITS:
            raise InvalidParameterError(
                f"LogFormat.time_unit {self.time_unit!r} is not a time unit; use one of "
                f"{', '.join(TIME_UNITS)}.",
                name="time_unit",
                value=self.time_unit,
            )
        for key in ("q_scale", "tau_scale", "v_scale", "reference_scale"):
            value = getattr(self, key)
            many = isinstance(value, (tuple, list))
            entries = tuple(value) if many else (value,)
            if not entries or any(
                isinstance(x, bool)
                or not isinstance(x, (int, float))
                or not math.isfinite(x)
                or x == 0
                for x in entries
            ):
                raise InvalidParameterError(
                    f"LogFormat.{key} must be a finite non-zero number or a list of one per "
                    f"joint, but got {value!r}.",
                    name=key,
                    value=value,
                )
            converted = tuple(float(x) for x in entries)
            object.__setattr__(self, key, converted if many else converted[0])
        if not isinstance(self.required, (str, list, tuple)):
            raise InvalidParameterError(
                f"LogFormat.required must be a list of signal names ({', '.join(_OPTIONAL)}), "
                f"but got {self.required!r}.",
                name="required",
                value=self.required,
            )
        req = (self.required,) if isinstance(self.required, str) else tuple(self.required)
        for r in req:
            if r not in _OPTIONAL:
                raise InvalidParameterError(
                    f"LogFormat.required lists {r!r}; only {', '.join(_OPTIONAL)} can be "
                    "required (q, tau and the time always are).",
                    name="required",
                    value=self.required,
                )
            if getattr(self, r) is None:
                raise InvalidParameterError(
                    f"LogFormat.required lists {r!r} but its pattern is None; give a pattern "
                    f"or drop it from required.",
                    name="required",
                    value=self.required,
                )
        object.__setattr__(self, "required", req)
        if self.layout not in ("table", "files"):
            raise InvalidParameterError(
                f"LogFormat.layout {self.layout!r} is unknown; use 'table' or 'files'.",
                name="layout",
                value=self.layout,
            )
        if self.delimiter not in (",", ";", "\t", " "):
            raise InvalidParameterError(
                f"LogFormat.delimiter {self.delimiter!r} is not supported; use ',', ';', "
                "'\\t' or ' '.",
                name="delimiter",
                value=self.delimiter,
            )
        if self.names is not None:
            names = (self.names,) if isinstance(self.names, str) else tuple(self.names)
            if (
                self.layout != "table"
                or not names
                or not all(isinstance(n, str) and n.strip() for n in names)
            ):
                raise InvalidParameterError(
                    "LogFormat.names must be a non-empty list of column names (a table "
                    f"without a header row), but got {self.names!r}"
                    + ("" if self.layout == "table" else f" with layout {self.layout!r}")
                    + ".",
                    name="names",
                    value=self.names,
                )
            for n in names:
                try:
                    n.format(i=0, joint="j")
                except (KeyError, IndexError, ValueError) as exc:
                    raise InvalidParameterError(
                        f"LogFormat.names entry {n!r} is not valid: {exc!r}; use {{i}} or "
                        "{joint} for one column per joint.",
                        name="names",
                        value=self.names,
                    ) from None
            object.__setattr__(self, "names", names)
        for key in SIGNALS:
            pattern = getattr(self, key)
            if pattern is not None and self.layout == "table":
                _check_pattern(key, pattern)
                try:
                    pattern.format(i=0, joint="j")
                except (KeyError, IndexError, ValueError) as exc:
                    raise InvalidParameterError(
                        f"LogFormat.{key} pattern {pattern!r} is not valid: {exc!r}; use "
                        "{i} for the 0-based joint index or {joint} for the joint name.",
                        name=key,
                        value=pattern,
                    ) from None

    @property
    def seconds_per_unit(self) -> float:
        """Seconds per unit of the time column [s]."""
        return TIME_UNITS[self.time_unit]

    def scale(self, signal: str) -> float | tuple[float, ...]:
        """Return the scale of ``signal`` (``"q"``, ``"tau"``, ``"v"`` or ``"reference"``).

        One number, or one per joint (a tuple, the model's joint order).
        """
        value: float | tuple[float, ...] = getattr(self, f"{signal}_scale")
        return value

    def joint_scale(self, signal: str, joint_count: int) -> float | tuple[float, ...]:
        """The scale of ``signal`` for a model of ``joint_count`` joints [-].

        Raises:
            LogFormatError: a per-joint scale whose length is not ``joint_count``.
        """
        value = self.scale(signal)
        if isinstance(value, tuple) and len(value) != joint_count:
            raise LogFormatError(
                f"The log format {self.name!r} has {len(value)} {signal}_scale values but "
                f"the model has {joint_count} joints; give one value, or one per joint in "
                "the model's joint order."
            )
        return value

    def header(self, joint_names: tuple[str, ...] | list[str]) -> list[str] | None:
        """The column names of a table without a header row (:attr:`names` expanded).

        Every entry with ``{i}`` or ``{joint}`` becomes one name per joint. None when
        the table has its own header row.
        """
        if self.names is None:
            return None
        out: list[str] = []
        for n in self.names:
            if "{" in n:
                out += [n.format(i=i, joint=j) for i, j in enumerate(joint_names)]
            else:
                out.append(n)
        return out

    def columns(self, signal: str, joint_names: tuple[str, ...] | list[str]) -> list[str]:
        """Return the column names of ``signal`` for the given joints (``"table"`` layout)."""
        pattern = getattr(self, signal)
        if pattern is None:
            return []
        return [pattern.format(i=i, joint=j) for i, j in enumerate(joint_names)]

    def columns_in(
        self, signal: str, joint_names: tuple[str, ...] | list[str], header: Collection[str]
    ) -> list[str]:
        """Return the columns of ``signal`` to read from a table with the given header.

        :meth:`columns`, except for the default velocity pattern ``v_{joint}``: a header
        without those columns but with ``velocity_{joint}`` (:data:`VELOCITY_ALIAS`,
        ismo's own name of the quantity) gives these.
        """
        wanted = self.columns(signal, joint_names)
        if signal == "v" and self.v == _DEFAULT_V and not all(c in header for c in wanted):
            alias = [VELOCITY_ALIAS.format(i=i, joint=j) for i, j in enumerate(joint_names)]
            if all(c in header for c in alias):
                return alias
        return wanted

    def replace(self, **changes: Any) -> LogFormat:
        """Return a copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Return the fields as a dict, TOML-ready.

        :func:`load_log_format` reads it back to an equal format (a None pattern is
        written ``""``, None names are left out).
        """
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if value is None:
                if f.name in _OPTIONAL:
                    out[f.name] = ""
                continue
            out[f.name] = list(value) if isinstance(value, tuple) else value
        return out


#: The UR10e drive gains K [N m/A] (motor current to joint torque) that the authors of
#: ``shamilmamedov/dynamic_calibration`` estimated (``UR10E_parameters.txt``, drvGains).
UR10E_DRIVE_GAINS = (10.0, 10.6956, 8.4566, 9.0029, 9.4800, 10.1232)

#: The layout :func:`ismo.read_log` expects when none is given (see ``ismo.io.logs``).
DEFAULT_FORMAT = LogFormat()

PRESETS: Mapping[str, LogFormat] = {
    "franka": LogFormat(
        name="franka",
        time="duration",
        time_unit="ms",
        q="q[{i}]",
        tau="tau_J[{i}]",
        v="dq[{i}]",
        reference="tau_ext_hat_filtered[{i}]",
        reference_scale=-1.0,
        required=("v", "reference"),
    ),
    "ur10e": LogFormat(
        name="ur10e",
        names=(
            "timestamp",
            "actual_q_{i}",
            "actual_qd_{i}",
            "actual_current_{i}",
            "target_current_{i}",
            "target_moment_{i}",
        ),
        time="timestamp",
        q="actual_q_{i}",
        v="actual_qd_{i}",
        tau="actual_current_{i}",
        tau_scale=UR10E_DRIVE_GAINS,
        reference=None,
        required=("v",),
    ),
    "gaz": LogFormat(
        name="gaz",
        layout="files",
        time="*_time.txt",
        time_unit="s",
        q="*_positions.txt",
        tau="*_torques.txt",
        v="*_velocity.txt",
        reference=None,
        required=("v",),
    ),
}


def preset(name: str) -> LogFormat:
    """Return the preset ``name`` (see the module docstring).

    Raises:
        InvalidParameterError: no preset has that name (the message lists them).
    """
    try:
        return PRESETS[name]
    except KeyError:
        raise InvalidParameterError(
            f"Unknown log preset {name!r}; the presets are: {', '.join(PRESETS)}.",
            name="preset",
            value=name,
        ) from None


def load_log_format(path: str | Path) -> LogFormat:
    """Read a :class:`LogFormat` from a TOML file (keys: the field names, or ``preset``).

    A ``[format]`` table is used if the file has one, else the top level. Pattern keys
    set to ``""`` mean None (no such signal).

    Raises:
        ConfigError: unreadable TOML, an unknown key or an invalid value.
    """
    from ismo.io.config import read_toml

    p = Path(path)
    data = read_toml(
        p,
        "Log format file",
        "a log format is a few lines of TOML.",
        "a log format is a flat table of keys.",
    )
    table = data.get("format", data)
    if not isinstance(table, dict):
        raise ConfigError(f"Log format file {str(p)!r}: [format] must be a table.")
    table = dict(table)
    base = preset(str(table.pop("preset"))) if "preset" in table else DEFAULT_FORMAT
    known = {f.name for f in dataclasses.fields(LogFormat)}
    unknown = sorted(set(table) - known)
    if unknown:
        raise ConfigError(
            f"Log format file {str(p)!r} has unknown key(s) {unknown}; the keys are: "
            f"preset, {', '.join(sorted(known))}."
        )
    for key in _OPTIONAL:
        if table.get(key) == "":
            table[key] = None
    for key in ("required", "names", "q_scale", "tau_scale", "v_scale", "reference_scale"):
        if key in table and isinstance(table[key], list):
            table[key] = tuple(table[key])
    try:
        return base.replace(**table)
    except InvalidParameterError as exc:
        raise ConfigError(f"Log format file {str(p)!r}: {exc}") from exc
