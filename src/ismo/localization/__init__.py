"""Contact localization on the robot's collision geometry (issue 25).

:class:`ContactLocalizer` tells which link was touched, where on its collision surface
and with what force, from the external joint torque an observer estimates; see
``docs/localization.md``.
"""

from ismo.localization.geometry import ContactSurface, LinkMesh, urdf_path
from ismo.localization.localizer import (
    MAX_CONTACTS,
    ContactEstimate,
    ContactLocalizer,
    LocalizationResult,
    LocalizerSettings,
)

__all__ = [
    "MAX_CONTACTS",
    "ContactEstimate",
    "ContactLocalizer",
    "ContactSurface",
    "LinkMesh",
    "LocalizationResult",
    "LocalizerSettings",
    "urdf_path",
]
