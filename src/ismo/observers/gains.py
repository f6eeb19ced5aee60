"""Gains of the integral sliding mode observer (settings, not state).

The gains are those of the observer (16)–(17) with the boundary layers of (50). They are a
frozen dataclass validated on construction; the observer never changes them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any

import numpy as np

from ismo._types import FloatArray
from ismo._validation import positive_diagonal
from ismo.errors import InvalidParameterError

if TYPE_CHECKING:
    from ismo.design.bounds import DynamicsBounds
    from ismo.design.conditions import Inequality

__all__ = ["ISMOGains"]

Diagonal = float | tuple[float, ...]


def _is_bool(value: Any) -> bool:
    """True for a bool or numpy bool, or a sequence holding one: not a gain value."""
    if isinstance(value, (bool, np.bool_)):
        return True
    if isinstance(value, np.ndarray):
        return value.dtype == np.bool_
    if isinstance(value, (list, tuple)):
        return any(isinstance(v, (bool, np.bool_)) for v in value)
    return False


def _diag_field(name: str, value: Any) -> Diagonal:
    """Normalise a scalar or per-joint diagonal gain to a float or a tuple of floats."""
    if _is_bool(value):
        raise InvalidParameterError(
            f"Gain {name!r} must be a number or per-joint numbers, but got the boolean "
            f"{value!r}; True/False are not gains.",
            name=name,
            value=value,
        )
    try:
        arr = np.asarray(value, dtype=np.float64) if not isinstance(value, (str, bytes)) else None
    except (TypeError, ValueError, OverflowError):  # ragged, non-numeric or > float max
        arr = None
    if arr is None or arr.ndim > 1:
        raise InvalidParameterError(
            f"Gain {name!r} must be a positive scalar or a 1-D sequence of per-joint "
            f"values, but got {value!r}.",
            name=name,
            value=value,
        )
    if arr.ndim == 0:
        return _scalar_field(name, float(arr), strictly_positive=True)
    if arr.size == 0:
        raise InvalidParameterError(
            f"Gain {name!r} must not be an empty sequence.", name=name, value=value
        )
    for i, v in enumerate(arr):
        if not math.isfinite(v) or v <= 0.0:
            raise InvalidParameterError(
                f"Gain {name!r} must be finite and > 0 on every joint, but entry {i} is "
                f"{float(v)!r}.",
                name=name,
                value=value,
            )
    return tuple(float(v) for v in arr)


def _scalar_field(name: str, value: Any, *, strictly_positive: bool) -> float:
    """Validate a scalar gain: finite and > 0 (or >= 0 for boundary layers)."""
    if _is_bool(value):
        raise InvalidParameterError(
            f"Gain {name!r} must be a real number, but got the boolean {value!r}; "
            "True/False are not gains.",
            name=name,
            value=value,
        )
    try:
        v = float(value)
    except (TypeError, ValueError, OverflowError) as exc:
        raise InvalidParameterError(
            f"Gain {name!r} must be a real number, but got {value!r}.",
            name=name,
            value=value,
        ) from exc
    bad = v <= 0.0 if strictly_positive else v < 0.0
    if not math.isfinite(v) or bad:
        bound = "> 0" if strictly_positive else ">= 0"
        raise InvalidParameterError(
            f"Gain {name!r} must be finite and {bound}, but got {v!r}.", name=name, value=value
        )
    return v


@dataclass(frozen=True)
class ISMOGains:
    """Gains of the integral sliding mode observer, eqs. (16), (17) and (50).

    Attributes:
        alpha_s: α_s of (17), gain of the unit-vector term in e1 [rad/s].
        rho_s: ϱ_s of (17), switching gain on s; Theorem 1 (26) asks
            ϱ_s ≥ √(K_O/m_o) + ϱ_0 [rad/s].
        eps_s: ε_s of (17), amplitude of the injection u2; Theorem 2 (35) asks
            ε_s > ε_0 + h_O + d_O [rad/s²].
        gamma1: Γ1 of (16), scalar or per-joint diagonal [1/s].
        gamma2: Γ2 of (16), scalar or per-joint diagonal; (35) asks
            Γ2 > (c_O/m_o)‖x̂2‖ [1/s].
        delta_e: δ_e of (50), boundary layer of the e1 unit vector [rad].
        delta_s: δ_s of (50), boundary layer of the s unit vector [rad].
        delta_u: δ_u of (50), boundary layer of the u1 unit vector [rad/s].
        delay: the extraction delay these gains were designed for [s], the time d̂_ext
            takes to reach ½ of a step; :func:`ismo.design_gains` picks it from the
            sensor's quantisation and noise. The observer uses it when it is given
            neither ``delay`` nor ``filter_time_constant``; ``None`` (default): the
            observer's own default.
        torque_bound: per joint, the largest |d_ext,j| of the disturbance set these gains
            were designed for [N m]; an estimate beyond it on any joint is flagged
            ``Fault.OUT_OF_BOUNDS`` (never valid). ``None``: no such test.
        velocity_bound: per joint, the largest |q̇_j| of the design's velocity set
            [rad/s] (``inf`` where it has none); a velocity estimate beyond it is
            flagged ``Fault.OUT_OF_BOUNDS``. ``None``: no such test.

    A boundary layer of 0 gives the discontinuous unit-vector control of (17).
    """

    alpha_s: float
    rho_s: float
    eps_s: float
    gamma1: Diagonal
    gamma2: Diagonal
    delta_e: float
    delta_s: float
    delta_u: float
    delay: float | None = None
    torque_bound: tuple[float, ...] | None = None
    velocity_bound: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        """Validate every gain; boundary layers may be zero, all other gains must be > 0."""
        for name in ("alpha_s", "rho_s", "eps_s"):
            object.__setattr__(
                self, name, _scalar_field(name, getattr(self, name), strictly_positive=True)
            )
        for name in ("delta_e", "delta_s", "delta_u"):
            object.__setattr__(
                self, name, _scalar_field(name, getattr(self, name), strictly_positive=False)
            )
        for name in ("gamma1", "gamma2"):
            object.__setattr__(self, name, _diag_field(name, getattr(self, name)))
        if self.delay is not None:
            object.__setattr__(
                self, "delay", _scalar_field("delay", self.delay, strictly_positive=True)
            )
        for name in ("torque_bound", "velocity_bound"):
            value = getattr(self, name)
            if value is None:
                continue
            arr = np.asarray(value, dtype=float) if not _is_bool(value) else np.array([])
            if arr.ndim != 1 or arr.size == 0 or np.isnan(arr).any() or (arr <= 0.0).any():
                raise InvalidParameterError(
                    f"{name} must be one positive number per joint (inf for none), but got "
                    f"{value!r}.",
                    name=name,
                    value=value,
                )
            object.__setattr__(self, name, tuple(float(x) for x in arr))

    @classmethod
    def paper(cls) -> ISMOGains:
        """Return Table V of the paper.

        Table V prints the e1 boundary layer as δ_a; it is the δ_e of (50).
        """
        return cls(
            alpha_s=10.0,
            rho_s=240.0,
            eps_s=190.0,
            gamma1=112.0,
            gamma2=175.0,
            delta_e=0.2,
            delta_s=0.1,
            delta_u=0.3,
        )

    def gamma1_vector(self, nv: int) -> FloatArray:
        """Return Γ1 as its diagonal, shape (nv,) [1/s]."""
        return positive_diagonal("gamma1", self.gamma1, nv)

    def gamma2_vector(self, nv: int) -> FloatArray:
        """Return Γ2 as its diagonal, shape (nv,) [1/s]."""
        return positive_diagonal("gamma2", self.gamma2, nv)

    def replace(self, **changes: Any) -> ISMOGains:
        """Return a copy with some fields changed (validated again)."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        unknown = sorted(set(changes) - set(values))
        if unknown:
            raise InvalidParameterError(
                f"Unknown gain field(s) {unknown}; valid fields are {sorted(values)}.",
                name=unknown[0],
                value=changes[unknown[0]],
            )
        values.update(changes)
        return ISMOGains(**values)

    def to_dict(self) -> dict[str, Any]:
        """Return the gains as a plain mapping (tuples become lists; None fields left out)."""
        out: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if v is None:
                continue
            out[f.name] = list(v) if isinstance(v, tuple) else v
        return out

    def check(self, bounds: DynamicsBounds, **options: Any) -> list[Inequality]:
        """Check Theorem 1 (26) and Theorem 2 (35)/(47) (and, with ``dt``, the discretisation).

        The conditions and every keyword are those of
        :func:`ismo.design.conditions.gains_check` (disturbance_bound, contact_force_bound,
        contact_frame, uncertainty_bound, robot, strict, dt, discretization,
        velocity_hat_bound, samples, seed); the bounds object evaluates them
        (:meth:`DynamicsBounds.check_gains <ismo.design.bounds.DynamicsBounds.check_gains>`),
        so the observers never import the design family.

        Args:
            bounds: dynamics bounds from :func:`ismo.compute_bounds`.
            **options: keywords of :func:`ismo.design.conditions.gains_check`.

        Returns:
            The violated inequalities (empty if all hold), each naming its equation.

        Raises:
            InvalidParameterError: ``bounds`` is not a ``DynamicsBounds``.
            GainConditionError: ``strict=True`` and a condition fails.
        """
        check_gains = getattr(bounds, "check_gains", None)
        if check_gains is None:
            raise InvalidParameterError(
                f"ISMOGains.check needs DynamicsBounds (from ismo.compute_bounds or "
                f"ismo.load_bounds), but got {type(bounds).__name__}.",
                name="bounds",
                value=bounds,
            )
        result: list[Inequality] = check_gains(self, **options)
        return result
