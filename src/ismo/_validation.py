"""Shared argument validation helpers (internal).

All helpers return new ``float64`` arrays (or floats), and raise ismo errors instead of
asserting, so validation survives ``python -O``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from ismo._types import FloatArray
from ismo.errors import InvalidParameterError, NonFiniteError, ShapeError, UnknownKeywordError

__all__ = [
    "as_samples",
    "as_vector",
    "positive_diagonal",
    "positive_scalar",
]


def _to_float_array(name: str, x: Any) -> FloatArray:
    """Convert ``x`` to a float64 array, turning conversion failures into ShapeError."""
    try:
        return np.array(x, dtype=np.float64)  # always a copy
    except (TypeError, ValueError) as exc:
        raise ShapeError(name, "a numeric array", type(x).__name__, hint=str(exc)) from exc


def _nq_hint(name: str, n: int, nq: int | None, got: int) -> str:
    """The hint for a Pinocchio configuration (nq entries) passed where nv angles go."""
    if nq is None or nq == n or got != nq:
        return ""
    return (
        f"{got} is the robot's Pinocchio nq, not its nv = {n}: {name!r} takes one angle per "
        "joint (continuous joints as plain angles). Convert a Pinocchio configuration "
        "with robot.from_pinocchio(q_pin) (and back with robot.to_pinocchio(q))."
    )


def as_vector(name: str, x: Any, n: int, *, nq: int | None = None) -> FloatArray:
    """Return ``x`` as a new float64 vector of length ``n``.

    Args:
        name: argument name used in error messages.
        x: array-like with ``n`` elements (shape ``(n,)``).
        n: required length.
        nq: the robot's Pinocchio configuration size, if ``x`` is a joint configuration:
            an ``(nq,)`` vector with nq ≠ n gets a message naming ``from_pinocchio``.

    Returns:
        A new float64 array of shape ``(n,)``.

    Raises:
        ShapeError: ``x`` is not of shape ``(n,)``.
        NonFiniteError: ``x`` contains NaN or infinity (names the first bad element).
    """
    arr = _to_float_array(name, x)
    if arr.shape != (n,):
        got = arr.shape[0] if arr.ndim == 1 else -1
        raise ShapeError(name, (n,), arr.shape, hint=_nq_hint(name, n, nq, got))
    bad = ~np.isfinite(arr)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise NonFiniteError(name, i, float(arr[i]))
    return arr


def as_samples(name: str, x: Any, n: int, *, nq: int | None = None) -> FloatArray:
    """Return ``x`` as a new float64 array of ``N >= 1`` samples of length ``n``.

    Args:
        name: argument name used in error messages.
        x: array-like of shape ``(N, n)``; shape ``(N,)`` is accepted when ``n == 1``.
        n: required number of columns (joints).
        nq: as in :func:`as_vector`, for (N, nq) Pinocchio configurations.

    Returns:
        A new float64 array of shape ``(N, n)``.

    Raises:
        ShapeError: wrong shape or no samples.
        NonFiniteError: NaN or infinity; names the first bad sample index and column.
    """
    arr = _to_float_array(name, x)
    if arr.ndim == 1 and n == 1:
        arr = arr.reshape(-1, 1)
    if arr.ndim != 2 or arr.shape[1] != n:
        got = arr.shape[1] if arr.ndim == 2 else -1
        raise ShapeError(name, f"(N, {n})", arr.shape, hint=_nq_hint(name, n, nq, got))
    if arr.shape[0] < 1:
        raise ShapeError(name, f"(N, {n}) with N >= 1", arr.shape, hint="Pass at least one sample.")
    bad = ~np.isfinite(arr)
    if bad.any():
        flat = int(np.flatnonzero(bad)[0])
        row, col = divmod(flat, n)
        raise NonFiniteError(
            name,
            (row, col),
            float(arr[row, col]),
            detail=f"sample {row} (joint column {col})",
        )
    return arr


def whole_number(name: str, x: Any, *, minimum: int = 1, maximum: int | None = None) -> int:
    """Return ``x`` as an int in [minimum, maximum]: an integer, or a float with no fraction.

    Raises:
        InvalidParameterError: ``x`` is a bool, a string, not finite, not a whole number,
            or out of range.
    """
    bounds = f"[{minimum}, {maximum}]" if maximum is not None else f">= {minimum}"
    ok = not isinstance(x, (bool, np.bool_, str, bytes))
    if ok:
        try:
            value = float(x)
        except (TypeError, ValueError, OverflowError):
            ok = False
        else:
            ok = math.isfinite(value) and value == math.floor(value)
    if not ok or not (minimum <= value and (maximum is None or value <= maximum)):
        raise InvalidParameterError(
            f"{name} must be a whole number {bounds}, but got {x!r}.", name=name, value=x
        )
    return int(value)


def nonnegative_scalar(name: str, x: Any, *, unit: str = "") -> float:
    """Return ``x`` as a float that is finite and >= 0 (bools and strings are refused).

    Args:
        name: the parameter's name, as the user gives it (keyword or CLI flag).
        x: the value.
        unit: the unit named in the message, e.g. ``"[s]"`` (none if empty).

    Raises:
        InvalidParameterError: ``x`` is a bool or a string, not a real number, not finite,
            or negative.
    """
    u = f" {unit}" if unit else ""
    if isinstance(x, (bool, np.bool_)):
        raise InvalidParameterError(
            f"Parameter {name!r} must be a real number >= 0{u}, but got the boolean {x!r}.",
            name=name,
            value=x,
        )
    if isinstance(x, (str, bytes)):
        raise InvalidParameterError(
            f"Parameter {name!r} must be a real number >= 0{u}, but got the string {x!r}.",
            name=name,
            value=x,
        )
    try:
        v = float(x)
    except (TypeError, ValueError, OverflowError) as exc:
        raise InvalidParameterError(
            f"Parameter {name!r} must be a real number >= 0{u}, but got {x!r}.",
            name=name,
            value=x,
        ) from exc
    if not math.isfinite(v) or v < 0.0:
        raise InvalidParameterError(
            f"Parameter {name!r} must be finite and >= 0{u}, but got {v!r}.", name=name, value=x
        )
    return v


def positive_scalar(name: str, x: Any) -> float:
    """Return ``x`` as a float that is finite and strictly positive.

    Raises:
        InvalidParameterError: ``x`` is not a real scalar (strings are refused, though numpy
            would parse them), not finite, or not > 0.
    """
    if isinstance(x, (str, bytes)):
        raise InvalidParameterError(
            f"Parameter {name!r} must be a positive real number, but got the string {x!r}; "
            "convert it with float() where it is read.",
            name=name,
            value=x,
        )
    if isinstance(x, (bool, np.bool_)):
        raise InvalidParameterError(
            f"Parameter {name!r} must be a positive real number, but got the boolean {x!r}.",
            name=name,
            value=x,
        )
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(
            f"Parameter {name!r} must be a positive real number, but got {x!r}.",
            name=name,
            value=x,
        ) from exc
    if arr.shape != ():
        raise InvalidParameterError(
            f"Parameter {name!r} must be a scalar, but got an array of shape {arr.shape}.",
            name=name,
            value=x,
        )
    value = float(arr)
    if not np.isfinite(value) or value <= 0.0:
        raise InvalidParameterError(
            f"Parameter {name!r} must be finite and > 0, but got {value!r}.",
            name=name,
            value=x,
        )
    return value


def positive_diagonal(name: str, x: Any, n: int) -> FloatArray:
    """Return a scalar or length-``n`` vector as a new ``(n,)`` array of positive values.

    A scalar is broadcast to all ``n`` entries, so ``positive_diagonal("G", 112.0, 3)``
    describes the diagonal of ``112 I_3``.

    Raises:
        ShapeError: ``x`` is neither a scalar nor of shape ``(n,)``.
        InvalidParameterError: an entry is non-finite or not > 0.
    """
    arr = _to_float_array(name, x)
    if arr.shape == ():
        arr = np.full(n, float(arr))
    elif arr.shape != (n,):
        raise ShapeError(name, (n,), arr.shape, hint="Pass a scalar or one value per joint.")
    bad = ~(np.isfinite(arr) & (arr > 0.0))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InvalidParameterError(
            f"Parameter {name!r} must be finite and > 0 in every entry, "
            f"but entry {i} is {float(arr[i])!r}.",
            name=name,
            value=x,
        )
    return arr


def check_keywords(function: str, given: Iterable[str], valid: Iterable[str]) -> None:
    """Refuse keywords ``function`` does not take, naming it and listing the valid ones.

    Args:
        function: the name of the function the user called (not an internal helper).
        given: the keywords passed; a mapping of keyword to value also gives the error the
            value of the first unknown keyword.
        valid: the keywords ``function`` accepts.

    Raises:
        UnknownKeywordError: a keyword is not valid (its close match is suggested); its
            ``name`` is the first unknown keyword.
    """
    ok = tuple(valid)
    unknown = [k for k in given if k not in ok]
    if unknown:
        value = given[unknown[0]] if isinstance(given, Mapping) else None
        raise UnknownKeywordError(function, unknown, ok, value=value)


#: Largest ratio between the median interval of sample times and the sample period
#: (either way) that the observers and the detector accept [-]: every sample is integrated
#: over its own interval, so a log that drops every other tick is normal input; beyond
#: this it is a unit mistake (a time column in ms read as s) or the wrong dt.
INTERVAL_RATIO = 4.0


def check_increasing(times: FloatArray, fix: str, *, who: str = "") -> None:
    """Raise for sample times that do not increase strictly, naming the first bad pair."""
    back = np.flatnonzero(~(np.diff(times) > 0.0))
    if back.size:
        i = int(back[0]) + 1
        raise InvalidParameterError(
            f"{who}Sample times must increase strictly, but t[{i}] = {times[i]!r} s comes "
            f"after t[{i - 1}] = {times[i - 1]!r} s; {fix}",
            name="t",
            value=times[i],
        )


def check_median_interval(times: FloatArray, dt: float, built: str) -> None:
    """Raise when the median interval of ``times`` is not within INTERVAL_RATIO of ``dt``.

    Args:
        times: sample times [s], increasing.
        dt: the sample period the caller was built for [s].
        built: what was built for dt, and what to do, for the message.
    """
    if times.shape[0] < 2:
        return
    med = float(np.median(np.diff(times)))
    if not dt / INTERVAL_RATIO <= med <= INTERVAL_RATIO * dt:
        raise InvalidParameterError(
            f"The sample times t have a median interval of {med:.6g} s, but {built} was "
            f"built for dt = {dt:.6g} s; build it with the log's sample period, or give t in "
            "seconds.",
            name="t",
            value=med,
        )
