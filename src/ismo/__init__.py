"""ismo: sensorless joint-velocity and external-torque estimation for fixed-base robots.

Implements the integral sliding mode observer (ISMO) of Zhang, Leibold and Wollherr on top
of Pinocchio rigid-body dynamics for any fixed-base URDF robot.
"""

from ismo.contact import WrenchEstimate, contact_wrench, joint_torque_from_wrench
from ismo.design.bounds import DynamicsBounds, compute_bounds
from ismo.design.lyapunov import (
    LyapunovTrace,
    check_convergence_times,
    check_sliding_from_start,
    check_v1_rate,
    lyapunov_trace,
)
from ismo.design.rule import (
    DesignReport,
    Inequality,
    compute_disturbance_bound,
    design_gains,
    design_report,
)
from ismo.detection import ContactDetector, ContactReport, DetectorSettings, detection_metrics
from ismo.errors import (
    ConfigError,
    GainConditionError,
    ImplausibleInputError,
    InertiaError,
    InvalidParameterError,
    IsmoError,
    LogFormatError,
    MissingDependencyError,
    NonFiniteError,
    ObserverDivergedError,
    ObserverStateError,
    ShapeError,
    UnknownFrameError,
    UnknownJointError,
    UnknownNameError,
    UnknownObserverError,
    UnknownRobotError,
    UnsupportedModelError,
    URDFError,
    URDFNotFoundError,
)
from ismo.io.config import (
    load_bounds,
    load_gains,
    load_report,
    save_bounds,
    save_gains,
    save_report,
)
from ismo.io.logs import Log, read_log, write_estimates
from ismo.model.friction import Friction
from ismo.model.plausibility import check_positions_plausible
from ismo.model.robot import JointLimits, Robot
from ismo.observers import (
    Fault,
    FaultSettings,
    IntegralSlidingModeObserver,
    ISMOSettings,
    KalmanObserver,
    KalmanSettings,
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
from ismo.observers.gains import ISMOGains
from ismo.sim.control import AdmittanceController, AdmittanceSettings, simulate_admittance
from ismo.sim.mujoco_plant import MujocoPlant, MujocoRun, Obstacle, Push
from ismo.sim.simulation import SimulationResult, simulate

__version__ = "0.1.0"

__all__ = [
    "AdmittanceController",
    "AdmittanceSettings",
    "ConfigError",
    "ContactDetector",
    "ContactReport",
    "DesignReport",
    "DetectorSettings",
    "DynamicsBounds",
    "Fault",
    "FaultSettings",
    "Friction",
    "GainConditionError",
    "ISMOGains",
    "ISMOSettings",
    "ImplausibleInputError",
    "Inequality",
    "InertiaError",
    "IntegralSlidingModeObserver",
    "InvalidParameterError",
    "IsmoError",
    "JointLimits",
    "KalmanObserver",
    "KalmanSettings",
    "Log",
    "LogFormatError",
    "LyapunovTrace",
    "MissingDependencyError",
    "MomentumObserver",
    "MujocoPlant",
    "MujocoRun",
    "NonFiniteError",
    "Observer",
    "ObserverDivergedError",
    "ObserverResult",
    "ObserverStateError",
    "ObserverStep",
    "Obstacle",
    "Push",
    "Robot",
    "SMOGains",
    "ShapeError",
    "SimulationResult",
    "SlidingModeObserver",
    "SuperTwistingGains",
    "SuperTwistingObserver",
    "URDFError",
    "URDFNotFoundError",
    "UnknownFrameError",
    "UnknownJointError",
    "UnknownNameError",
    "UnknownObserverError",
    "UnknownRobotError",
    "UnsupportedModelError",
    "WrenchEstimate",
    "available_observers",
    "check_convergence_times",
    "check_positions_plausible",
    "check_sliding_from_start",
    "check_v1_rate",
    "compute_bounds",
    "compute_disturbance_bound",
    "contact_wrench",
    "design_gains",
    "design_report",
    "detection_metrics",
    "joint_torque_from_wrench",
    "load_bounds",
    "load_gains",
    "load_report",
    "lyapunov_trace",
    "make_observer",
    "read_log",
    "save_bounds",
    "save_gains",
    "save_report",
    "simulate",
    "simulate_admittance",
    "write_estimates",
    "__version__",
]
