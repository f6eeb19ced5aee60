"""Exception hierarchy of ismo.

Every exception raised deliberately by ismo derives from :class:`IsmoError`. Each subclass
also derives from the builtin exception that fits it best (``ValueError``,
``FileNotFoundError``, ``RuntimeError``, ``ImportError``), so callers that only know the
builtins still catch them.

Messages are full sentences that name the offending value and say how to fix it.
"""

from __future__ import annotations

import difflib
from collections.abc import Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ismo.design.conditions import Inequality

__all__ = [
    "ConfigError",
    "GainConditionError",
    "IdentificationError",
    "ImplausibleInputError",
    "InertiaError",
    "InvalidParameterError",
    "IsmoError",
    "LogFormatError",
    "MissingDependencyError",
    "NonFiniteError",
    "ObserverDivergedError",
    "ObserverStateError",
    "PoorExcitationWarning",
    "ShapeError",
    "URDFError",
    "URDFNotFoundError",
    "UnknownFrameError",
    "UnknownKeywordError",
    "UnknownJointError",
    "UnknownNameError",
    "UnknownObserverError",
    "UnknownRobotError",
    "UnsupportedModelError",
]


def _fmt_shape(shape: object) -> str:
    """Format a shape tuple like numpy does, e.g. ``(3,)``."""
    if isinstance(shape, tuple):
        return "(" + ", ".join(str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
    return str(shape)


class IsmoError(Exception):
    """Base class of every error raised by ismo."""


class URDFError(IsmoError, ValueError):
    """A URDF file is malformed or describes an invalid model; the message names the file."""


class URDFNotFoundError(URDFError, FileNotFoundError):
    """A URDF file does not exist; the message names the path that was tried."""


class UnsupportedModelError(IsmoError, ValueError):
    """The model has a floating base or a joint with more than one degree of freedom."""


class UnknownRobotError(IsmoError, ValueError):
    """A robot name is not known to example-robot-data; the message lists valid names."""


class UnknownNameError(IsmoError, ValueError):
    """A name (of a joint, a frame, ...) is not in the model; the message lists the valid ones.

    :class:`UnknownJointError` and :class:`UnknownFrameError` are its two kinds; catch this
    class for either.

    Attributes:
        kind: what was looked up, e.g. ``"joint"`` or ``"frame"``.
        name: the name that was not found.
        valid: the names that do exist.
        source: the model or file looked in (``None`` if not given).
        close: the valid names closest to ``name`` (``difflib``), best first; may be empty.
    """

    kind = "name"

    def __init__(self, name: str, valid: Sequence[str], *, source: object = None) -> None:
        """Build the message from the unknown name and the valid names."""
        self.name = name
        self.valid = tuple(valid)
        self.source = source
        self.close = tuple(difflib.get_close_matches(str(name), self.valid, n=3, cutoff=0.6))
        where = f" of {source}" if source is not None else ""
        hint = (
            f" did you mean {' or '.join(repr(c) for c in self.close)}?"
            f" Valid {self.kind} names are: "
            if self.close
            else f" valid {self.kind} names are: "
        )
        super().__init__(
            f"Unknown {self.kind} {name!r}{where};{hint}"
            f"{', '.join(repr(v) for v in self.valid) or '(none)'}."
        )


class UnknownJointError(UnknownNameError):
    """A joint name is not in the model; the message lists the valid joint names.

    Attributes:
        joint: the joint name that was not found (also :attr:`name`).
        valid: the joint names that do exist.
    """

    kind = "joint"

    @property
    def joint(self) -> str:
        """The joint name that was not found."""
        return self.name


class ShapeError(IsmoError, ValueError):
    """An array argument has the wrong shape.

    Attributes:
        name: the argument name.
        expected: the expected shape (a tuple, or a description string).
        got: the shape that was passed.
    """

    def __init__(self, name: str, expected: object, got: object, hint: str = "") -> None:
        """Build the message from argument name, expected and actual shape."""
        self.name = name
        self.expected = expected
        self.got = got
        msg = (
            f"Argument {name!r} must have shape {_fmt_shape(expected)}, "
            f"but got shape {_fmt_shape(got)}."
        )
        if hint:
            msg += " " + hint
        super().__init__(msg)


class NonFiniteError(IsmoError, ValueError):
    """An array argument contains NaN or infinity.

    Attributes:
        name: the argument name.
        index: index of the first offending element (sample index for sample arrays,
            or a ``(sample, column)`` tuple).
        value: the offending value.
    """

    def __init__(self, name: str, index: object, value: float, detail: str = "") -> None:
        """Build the message from argument name, first bad index and its value."""
        self.name = name
        self.index = index
        self.value = value
        where = detail or f"element {index}"
        super().__init__(
            f"Argument {name!r} must be finite, but {where} is {value!r}; "
            "remove or interpolate non-finite values before passing them."
        )


class InvalidParameterError(IsmoError, ValueError):
    """A scalar or vector parameter is out of range (e.g. ``dt <= 0``, a non-positive gain).

    Attributes:
        name: the parameter's name as the user gives it: a keyword (``"dt"``), a settings
            field (``"hold_time"``) or a command-line flag (``"--time-unit"``). Every raise
            in ismo gives it (``tests/test_errors.py`` checks the source); ``None`` only for
            an error built without it.
        value: the value that was refused, as passed (``None`` if the parameter is missing).
    """

    def __init__(self, message: str, *, name: str | None = None, value: object = None) -> None:
        """Store the parameter's name and the refused value beside the message."""
        self.name = name
        self.value = value
        super().__init__(message)


class GainConditionError(IsmoError, ValueError):
    """Observer gains violate a sufficient condition of the paper (e.g. Theorem 1).

    Attributes:
        violated: the violated inequalities (:class:`~ismo.design.conditions.Inequality`),
            each with its equation, both sides and its margin.
    """

    def __init__(self, message: str, violated: Sequence[Inequality] = ()) -> None:
        """Store the violated inequalities beside the message."""
        self.violated = tuple(violated)
        super().__init__(message)


class ObserverDivergedError(IsmoError, RuntimeError):
    """The observer state became non-finite or exceeded a bound.

    Attributes:
        step: index of the sample at which divergence was detected.
    """

    def __init__(self, message: str, step: int) -> None:
        """Store the sample index at which the observer diverged."""
        self.step = step
        super().__init__(message)


class ConfigError(IsmoError, ValueError):
    """A configuration file or mapping is invalid."""


class LogFormatError(IsmoError, ValueError):
    """A recorded log file does not have the expected format."""


class MissingDependencyError(IsmoError, ImportError):
    """An optional dependency (e.g. matplotlib) is needed but not installed."""


class ObserverStateError(IsmoError, RuntimeError):
    """An observer method was called in the wrong state (e.g. ``update`` before ``reset``)."""


class UnknownObserverError(IsmoError, ValueError):
    """An observer name is not registered; the message lists the valid names.

    Attributes:
        observer: the name that was not found.
        valid: the registered observer names.
    """

    def __init__(self, observer: str, valid: Sequence[str]) -> None:
        """Build the message from the unknown name and the registered names."""
        self.observer = observer
        self.valid = tuple(valid)
        super().__init__(
            f"Unknown observer {observer!r}; valid observer names are: "
            f"{', '.join(repr(v) for v in self.valid)}. Use ismo.available_observers()."
        )


class UnknownKeywordError(InvalidParameterError, TypeError):
    """A function got a keyword argument it does not take; the message lists the valid ones.

    It is a ``TypeError``, as Python raises for a wrong keyword, and an
    :class:`InvalidParameterError` (so a ``ValueError``), as ismo raises for a bad option.

    Attributes:
        function: the name of the function the user called, e.g. ``"design_gains"``.
        unknown: the keywords it does not take.
        valid: the keywords it does take.
        name: the first unknown keyword (as for every :class:`InvalidParameterError`).
        value: the value passed for it (``None`` where not given).
    """

    def __init__(
        self,
        function: str,
        unknown: Sequence[str],
        valid: Sequence[str],
        *,
        value: object = None,
    ) -> None:
        """Build the message: the function, each unknown keyword's close match, the valid ones."""
        self.function = function
        self.unknown = tuple(unknown)
        self.valid = tuple(valid)
        parts = []
        for k in self.unknown:
            close = difflib.get_close_matches(k, self.valid, n=1, cutoff=0.6)
            parts.append(f"{k!r}" + (f" (did you mean {close[0]!r}?)" if close else ""))
        word = "keyword" if len(parts) == 1 else "keywords"
        call = function if function.endswith(")") else f"{function}()"
        super().__init__(
            f"{call} got an unexpected {word} {', '.join(parts)}. Valid keywords: "
            f"{', '.join(self.valid) or '(none)'}.",
            name=self.unknown[0] if self.unknown else None,
            value=value,
        )


class UnknownFrameError(UnknownNameError):
    """A frame name is not in the model; the message lists the valid frame names.

    Attributes:
        frame: the frame name that was not found (also :attr:`name`).
        valid: the frame names that do exist.
        close: the valid names closest to ``frame`` (``difflib``), best first; may be empty.
    """

    kind = "frame"

    @property
    def frame(self) -> str:
        """The frame name that was not found."""
        return self.name


class InertiaError(URDFError):
    """A link's mass or inertia is physically impossible, or it makes M(q) singular.

    The message names the file (or model), the link or joint, and the fix.
    """


class ImplausibleInputError(IsmoError, ValueError):
    """Input values no robot state explains, such as positions in degrees instead of radians.

    Attributes:
        name: the argument or log column.
        joint: the joint name.
        sample: index of the first offending sample.
        value: the offending value.
    """

    def __init__(self, message: str, *, name: str, joint: str, sample: int, value: float) -> None:
        """Store where the implausible value is."""
        self.name = name
        self.joint = joint
        self.sample = sample
        self.value = value
        super().__init__(message)


class IdentificationError(IsmoError, ValueError):
    """A log cannot identify a model: too short, no motion, or missing columns."""


class PoorExcitationWarning(UserWarning):
    """The log excites the parameters poorly (a large regressor condition number)."""
