"""Model identification: regressor, log-Cholesky consistency, the fit, exciting trajectories."""

from ismo.identification.identify import (
    DEFAULT_CONDITION_WARNING,
    IdentificationResult,
    IdentificationSettings,
    ParameterEstimate,
    Payload,
    Split,
    condition_number,
    identify,
)

__all__ = [
    "DEFAULT_CONDITION_WARNING",
    "IdentificationResult",
    "IdentificationSettings",
    "ParameterEstimate",
    "Payload",
    "Split",
    "condition_number",
    "identify",
]
