"""ismo: sensorless joint-velocity and external-torque estimation for fixed-base robots.

Implements the integral sliding mode observer (ISMO) of Zhang, Leibold and Wollherr on top
of Pinocchio rigid-body dynamics for any fixed-base URDF robot.
"""

from ismo.errors import (
    ConfigError,
    GainConditionError,
    InvalidParameterError,
    IsmoError,
    LogFormatError,
    MissingDependencyError,
    NonFiniteError,
    ObserverDivergedError,
    ObserverStateError,
    ShapeError,
    UnknownJointError,
    UnknownObserverError,
    UnknownRobotError,
    UnsupportedModelError,
    URDFError,
    URDFNotFoundError,
)
from ismo.friction import Friction
from ismo.gains import ISMOGains
from ismo.io import Log, read_log, write_estimates
from ismo.observers import (
    IntegralSlidingModeObserver,
    MomentumObserver,
    Observer,
    ObserverResult,
    ObserverStep,
    SlidingModeObserver,
    SMOGains,
    SuperTwistingGains,
    SuperTwistingObserver,
    available_observers,
    make_observer,
)
from ismo.robot import JointLimits, Robot
from ismo.simulation import SimulationResult, simulate

__version__ = "0.1.0"

__all__ = [
    "ConfigError",
    "Friction",
    "GainConditionError",
    "ISMOGains",
    "IntegralSlidingModeObserver",
    "InvalidParameterError",
    "IsmoError",
    "JointLimits",
    "Log",
    "LogFormatError",
    "MissingDependencyError",
    "MomentumObserver",
    "NonFiniteError",
    "Observer",
    "ObserverDivergedError",
    "ObserverResult",
    "ObserverStateError",
    "ObserverStep",
    "Robot",
    "SMOGains",
    "ShapeError",
    "SimulationResult",
    "SlidingModeObserver",
    "SuperTwistingGains",
    "SuperTwistingObserver",
    "URDFError",
    "URDFNotFoundError",
    "UnknownJointError",
    "UnknownObserverError",
    "UnknownRobotError",
    "UnsupportedModelError",
    "available_observers",
    "make_observer",
    "read_log",
    "simulate",
    "write_estimates",
    "__version__",
]
