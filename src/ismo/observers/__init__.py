"""Observers of joint velocity and external joint torque, one module per observer."""

from ismo.observers.base import Fault, FaultSettings, Observer, ObserverResult, ObserverStep
from ismo.observers.ismo import IntegralSlidingModeObserver, ISMOSettings
from ismo.observers.kalman import KalmanObserver, KalmanSettings
from ismo.observers.momentum import MomentumObserver
from ismo.observers.registry import available_observers, make_observer
from ismo.observers.smo import SlidingModeObserver, SMOGains
from ismo.observers.super_twisting import SuperTwistingGains, SuperTwistingObserver

__all__ = [
    "Fault",
    "FaultSettings",
    "ISMOSettings",
    "IntegralSlidingModeObserver",
    "KalmanObserver",
    "KalmanSettings",
    "MomentumObserver",
    "Observer",
    "ObserverResult",
    "ObserverStep",
    "SMOGains",
    "SlidingModeObserver",
    "SuperTwistingGains",
    "SuperTwistingObserver",
    "available_observers",
    "make_observer",
]
