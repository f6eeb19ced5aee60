"""Joint friction model.

The friction torque enters the equation of motion (6) of the paper on the left-hand side,
together with the Coriolis and gravity terms::

    M(q) q̈ + C(q, q̇) q̇ + G(q) + F(q̇) = τ + d_ext

with the viscous + Coulomb + offset model used here::

    F(q̇) = viscous ⊙ q̇ + coulomb ⊙ sgn_ε(q̇) + offset

where ``⊙`` is the element-wise product and ``sgn_ε`` is the sign function, either exact
(``sign_velocity = 0``, with ``sign(0) = 0``) or smooth,
``sgn_ε(v) = tanh(v / sign_velocity)``. A dead band δ (``dead_band`` [rad/s]) makes the
sign zero while the joint stands still, ``sgn_ε,δ(v) = sgn_ε(sign(v)·max(|v| − δ, 0))``:
with ε = 0 a hard sign that is 0 for |v| ≤ δ (no Coulomb torque at rest, where a
sensor's noise would otherwise flip it), with ε > 0 the smooth sign shifted by δ. The
constant ``offset`` [N m] absorbs what a torque sensor or a motor-current model adds at
rest (a calibration bias); fitted by :func:`ismo.identify`. With the defaults (no offset,
exact sign, no dead band) this is the plain viscous + Coulomb model
``F(q̇) = viscous ⊙ q̇ + coulomb ⊙ sign(q̇)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ismo._types import FloatArray
from ismo._validation import as_vector, whole_number
from ismo.errors import InvalidParameterError, ShapeError

__all__ = ["Friction", "signum"]


def _read_only(name: str, x: Any, *, nonnegative: bool) -> FloatArray:
    arr = np.array(x, dtype=np.float64)
    if arr.ndim != 1:
        raise ShapeError(name, "(nv,)", arr.shape, hint="Pass one value per joint.")
    arr = as_vector(name, arr, arr.shape[0])
    neg = arr < 0.0
    if nonnegative and neg.any():
        i = int(np.flatnonzero(neg)[0])
        raise InvalidParameterError(
            f"Friction coefficient {name!r} must be >= 0 for every joint, "
            f"but entry {i} is {float(arr[i])!r}.",
            name=name,
            value=x,
        )
    arr.setflags(write=False)
    return arr


def _per_joint(name: str, x: Any, n: int, *, nonnegative: bool) -> FloatArray:
    """A scalar (broadcast to every joint) or an (n,) vector, validated and read-only."""
    arr = np.array(x, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    arr = _read_only(name, arr, nonnegative=nonnegative)
    if arr.shape != (n,):
        raise ShapeError(
            name,
            (n,),
            arr.shape,
            hint=f"{name!r} needs one value per joint, like 'viscous', or a scalar.",
        )
    return arr


@dataclass(frozen=True)
class Friction:
    """Joint friction ``F(q̇) = viscous ⊙ q̇ + coulomb ⊙ sgn_ε(q̇) + offset``.

    Every coefficient vector is validated (finite, same length; ``viscous``, ``coulomb``
    and ``sign_velocity`` non-negative) and stored as a read-only float64 array.

    Attributes:
        viscous: viscous coefficients [N m s/rad or N s/m], shape (nv,).
        coulomb: Coulomb friction torques [N m or N], shape (nv,).
        offset: constant torque offset [N m or N], shape (nv,); any sign. ``None`` (the
            default) means zero for every joint.
        sign_velocity: velocity scale ε of the smooth sign ``tanh(v / ε)`` [rad/s or m/s],
            shape (nv,) or a scalar for every joint; 0 (the default) is the exact sign.
        dead_band: velocity δ below which the sign is 0 [rad/s or m/s], shape (nv,) or a
            scalar, ≥ 0; 0 (the default) is no dead band.
    """

    viscous: FloatArray
    coulomb: FloatArray
    offset: Any = None
    sign_velocity: Any = 0.0
    dead_band: Any = 0.0

    def __post_init__(self) -> None:
        """Validate and freeze the coefficient arrays."""
        viscous = _read_only("viscous", self.viscous, nonnegative=True)
        coulomb = _read_only("coulomb", self.coulomb, nonnegative=True)
        if viscous.shape != coulomb.shape:
            raise ShapeError(
                "coulomb",
                viscous.shape,
                coulomb.shape,
                hint="'viscous' and 'coulomb' need one value per joint each.",
            )
        n = viscous.shape[0]
        offset = _per_joint(
            "offset", 0.0 if self.offset is None else self.offset, n, nonnegative=False
        )
        eps = _per_joint("sign_velocity", self.sign_velocity, n, nonnegative=True)
        band = _per_joint("dead_band", self.dead_band, n, nonnegative=True)
        object.__setattr__(self, "dead_band", band)
        object.__setattr__(self, "viscous", viscous)
        object.__setattr__(self, "coulomb", coulomb)
        object.__setattr__(self, "offset", offset)
        object.__setattr__(self, "sign_velocity", eps)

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
        """True if the viscous, Coulomb and offset vectors are all identically zero."""
        return not (self.viscous.any() or self.coulomb.any() or self.offset.any())

    def smooth_sign(self, v: Any) -> FloatArray:
        """The sign function of the Coulomb term, ``sgn_ε(v)`` [-].

        Args:
            v: joint velocities [rad/s or m/s], shape (nv,) or (N, nv).

        Returns:
            ``tanh(v / ε)`` where ``ε = sign_velocity > 0``, ``sign(v)`` where ``ε = 0``,
            of the velocity shifted by the dead band (:func:`signum`); the shape of ``v``.
        """
        return signum(v, self.sign_velocity, self.dead_band)

    def derivative(self, v: Any) -> FloatArray:
        """The slope ``∂F/∂q̇`` per joint (F is per joint, so its Jacobian is diagonal).

        Args:
            v: joint velocities [rad/s or m/s], shape (nv,).

        Returns:
            ``viscous + coulomb (1 − tanh²(v/ε)) / ε`` [N m s/rad], shape (nv,); the exact
            sign (ε = 0) contributes nothing away from v = 0.
        """
        v = as_vector("v", v, self.nv)
        eps = self.sign_velocity
        safe = np.where(eps > 0.0, eps, 1.0)
        u = np.maximum(np.abs(v) - self.dead_band, 0.0)
        slope = np.where(
            (eps > 0.0) & (np.abs(v) > self.dead_band), (1.0 - np.tanh(u / safe) ** 2) / safe, 0.0
        )
        return self.viscous + self.coulomb * slope

    def __call__(self, v: Any) -> FloatArray:
        """Evaluate the friction torque.

        Args:
            v: joint velocities [rad/s or m/s], shape (nv,).

        Returns:
            Friction torque ``F(v)`` [N m or N], shape (nv,), a new array.
        """
        v = as_vector("v", v, self.nv)
        return self.viscous * v + self.coulomb * self.smooth_sign(v) + self.offset

    def __eq__(self, other: object) -> bool:
        """Compare coefficients element-wise."""
        if not isinstance(other, Friction):
            return NotImplemented
        return bool(
            np.array_equal(self.viscous, other.viscous)
            and np.array_equal(self.coulomb, other.coulomb)
            and np.array_equal(self.offset, other.offset)
            and np.array_equal(self.sign_velocity, other.sign_velocity)
            and np.array_equal(self.dead_band, other.dead_band)
        )

    def __hash__(self) -> int:
        """Hash the coefficient bytes (arrays are read-only)."""
        return hash(
            (
                self.viscous.tobytes(),
                self.coulomb.tobytes(),
                self.offset.tobytes(),
                self.sign_velocity.tobytes(),
                self.dead_band.tobytes(),
            )
        )

    def __repr__(self) -> str:
        """Short representation with the coefficient lists (offset/ε only when set)."""
        text = f"Friction(viscous={self.viscous.tolist()}, coulomb={self.coulomb.tolist()}"
        if self.offset.any():
            text += f", offset={self.offset.tolist()}"
        if self.sign_velocity.any():
            text += f", sign_velocity={self.sign_velocity.tolist()}"
        if self.dead_band.any():
            text += f", dead_band={self.dead_band.tolist()}"
        return text + ")"

    def subset(self, index: Any) -> Friction:
        """The friction of the joints ``index`` (in that order), every coefficient kept."""
        idx = np.asarray(index, dtype=np.intp)
        return Friction(
            self.viscous[idx],
            self.coulomb[idx],
            offset=self.offset[idx],
            sign_velocity=self.sign_velocity[idx],
            dead_band=self.dead_band[idx],
        )


def signum(v: Any, sign_velocity: Any = 0.0, dead_band: Any = 0.0) -> FloatArray:
    """The sign function of the Coulomb term, ``sgn_ε,δ(v)`` [-] (module docstring).

    The one definition of the Coulomb sign in ismo: ``tanh(u / ε)`` for ε > 0 and
    ``sign(u)`` for ε = 0 (``sign(0) = 0``), of the velocity shifted by the dead band,
    ``u = sign(v)·max(|v| − δ, 0)``.

    Args:
        v: joint velocities [rad/s or m/s], shape (..., nv).
        sign_velocity: ε per joint [rad/s], shape (nv,) or a scalar, ≥ 0.
        dead_band: δ per joint [rad/s], shape (nv,) or a scalar, ≥ 0.

    Returns:
        The sign, values in [−1, 1], the shape of ``v``.
    """
    v = np.asarray(v, dtype=np.float64)
    eps = np.asarray(sign_velocity, dtype=np.float64)
    band = np.asarray(dead_band, dtype=np.float64)
    if band.any():
        v = np.sign(v) * np.maximum(np.abs(v) - band, 0.0)
    if not eps.any():
        return np.sign(v)
    safe = np.where(eps > 0.0, eps, 1.0)
    return np.where(eps > 0.0, np.tanh(v / safe), np.sign(v))
