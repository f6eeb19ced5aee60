"""Model identification: regressor, log-Cholesky consistency, the fit, exciting trajectories."""

from ismo.identification.excite import (
    ExcitationSettings,
    ExcitingTrajectory,
    excite,
    write_trajectory,
)
from ismo.identification.identify import (
    DEFAULT_CONDITION_WARNING,
    DEFAULT_PRIOR_WEIGHT,
    IdentificationResult,
    IdentificationSettings,
    ParameterEstimate,
    Payload,
    PreparedData,
    Split,
    condition_number,
    identify,
    model_torque,
    prepare_data,
)
from ismo.identification.urdf import urdf_text, write_urdf

__all__ = [
    "DEFAULT_CONDITION_WARNING",
    "DEFAULT_PRIOR_WEIGHT",
    "ExcitationSettings",
    "ExcitingTrajectory",
    "IdentificationResult",
    "IdentificationSettings",
    "ParameterEstimate",
    "Payload",
    "PreparedData",
    "Split",
    "condition_number",
    "excite",
    "identify",
    "model_torque",
    "prepare_data",
    "urdf_text",
    "write_trajectory",
    "write_urdf",
]
