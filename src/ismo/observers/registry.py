"""Build any observer by name: ``make_observer("momentum", robot, dt=1e-3, gains=200.0)``.

Registered names:

* ``"ismo"``: :class:`~ismo.observers.ismo.IntegralSlidingModeObserver`;
* ``"momentum"``: :class:`~ismo.observers.momentum.MomentumObserver`;
* ``"smo"``: :class:`~ismo.observers.smo.SlidingModeObserver`;
* ``"super_twisting"``: :class:`~ismo.observers.super_twisting.SuperTwistingObserver`;
* ``"kalman"``: :class:`~ismo.observers.kalman.KalmanObserver`.

Every observer takes ``delay=`` [s], the delay of its estimate to ½ of a step of d_ext,
in place of its own bandwidth parameter (:mod:`ismo.observers.bandwidth`).
"""

from __future__ import annotations

import difflib
import inspect
from typing import TYPE_CHECKING, Any

from ismo.errors import InvalidParameterError, UnknownObserverError
from ismo.observers.base import Observer
from ismo.observers.gains import ISMOGains
from ismo.observers.ismo import IntegralSlidingModeObserver
from ismo.observers.kalman import KalmanObserver
from ismo.observers.momentum import MomentumObserver
from ismo.observers.smo import SlidingModeObserver
from ismo.observers.super_twisting import SuperTwistingObserver

if TYPE_CHECKING:
    from ismo.model.robot import Robot

__all__ = ["DEFAULT_DT", "available_observers", "make_observer"]

#: The paper's sample period, 1 kHz [s]. It is no longer a default: :func:`make_observer`
#: needs ``dt``, the period of the user's own samples.
DEFAULT_DT = 1e-3

_REGISTRY: dict[str, type[Observer]] = {
    cls.name: cls
    for cls in (
        IntegralSlidingModeObserver,
        MomentumObserver,
        SlidingModeObserver,
        SuperTwistingObserver,
        KalmanObserver,
    )
}


def available_observers() -> tuple[str, ...]:
    """Return the registered observer names, sorted."""
    return tuple(sorted(_REGISTRY))


def make_observer(name: str, robot: Robot, /, **options: Any) -> Observer:
    """Build the observer registered under ``name`` for ``robot``.

    Args:
        name: one of :func:`available_observers`.
        robot: the observer's model of the robot.
        **options: keyword arguments of the observer's constructor. ``dt``, the sample
            period [s], is required (a silent 1 ms would be wrong for any other
            rate). For ``"ismo"``, ``gains``
            defaults to ``ISMOGains.paper()`` (Table V, designed for the paper arm) when
            not given; for another robot pass ``gains=ismo.default_gains(robot, dt).gains``
            (what ``ismo estimate`` uses without ``--gains``: designed for the robot and
            cached on disk) or your own ``ismo.design_gains(...)``. This layer does not
            design gains itself: a design takes seconds and writes the cache.

    Returns:
        A new observer, not yet reset.

    Raises:
        UnknownObserverError: ``name`` is not registered; the message lists valid names.
        InvalidParameterError: ``dt`` is missing.
        InvalidParameterError: an option is not accepted by that observer; the message
            suggests the close match and lists the valid options.
    """
    if not isinstance(name, str) or name not in _REGISTRY:
        raise UnknownObserverError(str(name), available_observers())
    cls = _REGISTRY[name]
    opts = dict(options)
    if "dt" not in opts:
        raise InvalidParameterError(
            f"make_observer({name!r}, robot) needs dt, the sample period [s] of the samples "
            "the observer will see, e.g. dt=1e-3 for 1 kHz (dt=log.dt for a log read with "
            "ismo.read_log); it no longer assumes 1 ms.",
            name="dt",
            value=opts.get("dt"),
        )
    dt = opts.pop("dt")
    args: tuple[Any, ...] = (robot, dt)
    if cls is IntegralSlidingModeObserver:
        gains = opts.pop("gains", None)
        args = (robot, gains if gains is not None else ISMOGains.paper(), dt)
    try:
        # Check the options against the constructor before calling it, so that a TypeError
        # raised inside the constructor is never mistaken for a wrong option.
        inspect.signature(cls).bind(*args, **opts)
    except TypeError as exc:
        valid = [p for p in inspect.signature(cls).parameters if p not in ("robot", "dt")]
        close = [
            f"{k!r} (did you mean {m[0]!r}?)"
            for k in opts
            if k not in valid and (m := difflib.get_close_matches(k, valid, n=1, cutoff=0.6))
        ]
        unknown = [k for k in opts if k not in valid]
        raise InvalidParameterError(
            f"make_observer({name!r}, ...): {exc}.{' ' + '; '.join(close) + '.' if close else ''}"
            f" Valid options: dt, {', '.join(valid)}. See help({cls.__name__}) for them.",
            name=unknown[0] if unknown else "options",
            value=opts[unknown[0]] if unknown else opts,
        ) from exc
    return cls(*args, **opts)
