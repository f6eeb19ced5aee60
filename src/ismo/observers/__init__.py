"""Observers of joint velocity and external joint torque, one module per observer."""

from ismo.observers.base import Observer, ObserverResult, ObserverStep
from ismo.observers.ismo import IntegralSlidingModeObserver

__all__ = [
    "IntegralSlidingModeObserver",
    "Observer",
    "ObserverResult",
    "ObserverStep",
]
