"""Joint friction model.

The friction torque enters the equation of motion (6) of the paper on the left-hand side,
together with the Coriolis and gravity terms::

    M(q) q̈ + C(q, q̇) q̇ + G(q) + F(q̇) = τ + d_ext

with the viscous + Coulomb model used here::

    F(q̇) = viscous ⊙ q̇ + coulomb ⊙ sign(q̇)

where ``⊙`` is the element-wise product and ``sign(0) = 0``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ismo._validation import as_vector, whole_number
from ismo.errors import InvalidParameterError, ShapeError

__all__ = ["Friction"]


def _read_only_nonnegative(name: str, x: Any) -> NDArray[np.float64]:
    arr = np.array(x, dtype=np.float64)
    if arr.ndim != 1:
        raise ShapeError(name, "(nv,)", arr.shape, hint="Pass one value per joint.")
    arr = as_vector(name, arr, arr.shape[0])
    neg = arr < 0.0
    if neg.any():
        i = int(np.flatnonzero(neg)[0])
        raise InvalidParameterError(
            f"Friction coefficient {name!r} must be >= 0 for every joint, "
            f"but entry {i} is {float(arr[i])!r}.",
            name=name,
            value=x,
        )
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class Friction:
    """Viscous + Coulomb joint friction ``F(q̇) = viscous ⊙ q̇ + coulomb ⊙ sign(q̇)``.

    Both coefficient vectors are validated (finite, non-negative, same length) and stored
    as read-only float64 arrays.

    Attributes:
        viscous: viscous coefficients [N m s/rad or N s/m], shape (nv,).
        coulomb: Coulomb friction torques [N m or N], shape (nv,).
    """

    viscous: NDArray[np.float64]
    coulomb: NDArray[np.float64]

    def __post_init__(self) -> None:
        """Validate and freeze the coefficient arrays."""
        viscous = _read_only_nonnegative("viscous", self.viscous)
        coulomb = _read_only_nonnegative("coulomb", self.coulomb)
        if viscous.shape != coulomb.shape:
            raise ShapeError(
                "coulomb",
                viscous.shape,
                coulomb.shape,
                hint="'viscous' and 'coulomb' need one value per joint each.",
            )
        object.__setattr__(self, "viscous", viscous)
        object.__setattr__(self, "coulomb", coulomb)

    @classmethod
    def none(cls, nv: int) -> Friction:
        """Return a zero friction model for ``nv`` joints (the paper's simulation)."""
        n = whole_number("nv", nv, minimum=0)
        return cls(np.zeros(n), np.zeros(n))

    @property
    def nv(self) -> int:
        """Number of joints the model is defined for."""
        return int(self.viscous.shape[0])

    @property
    def is_zero(self) -> bool:
        """True if both coefficient vectors are identically zero."""
        return not (self.viscous.any() or self.coulomb.any())

    def __call__(self, v: Any) -> NDArray[np.float64]:
        """Evaluate the friction torque.

        Args:
            v: joint velocities [rad/s or m/s], shape (nv,).

        Returns:
            Friction torque ``F(v)`` [N m or N], shape (nv,), a new array.
        """
        v = as_vector("v", v, self.nv)
        return self.viscous * v + self.coulomb * np.sign(v)

    def __eq__(self, other: object) -> bool:
        """Compare coefficients element-wise."""
        if not isinstance(other, Friction):
            return NotImplemented
        return bool(
            np.array_equal(self.viscous, other.viscous)
            and np.array_equal(self.coulomb, other.coulomb)
        )

    def __hash__(self) -> int:
        """Hash the coefficient bytes (arrays are read-only)."""
        return hash((self.viscous.tobytes(), self.coulomb.tobytes()))

    def __repr__(self) -> str:
        """Short representation with the coefficient lists."""
        return f"Friction(viscous={self.viscous.tolist()}, coulomb={self.coulomb.tolist()})"
