r"""Causal joint velocity from sampled joint positions, for observers that need q̇.

The generalized momentum observer needs q̇; without a velocity sensor it is obtained
from the encoder positions by a backward difference followed by a first-order low-pass,

.. math::

    w_k = \frac{q_k - q_{k-1}}{\Delta t}, \qquad
    \hat v_k = \hat v_{k-1} + \beta\,(w_k - \hat v_{k-1}), \qquad
    \beta = 1 - e^{-\Delta t/\tau_v},

i.e. the filter 1/(τ_v s + 1) discretised exactly for a zero-order-hold input. The
backward difference is the mean velocity over the last interval, so it lags by Δt/2.
With the low-pass, the steady-state lag on a velocity ramp is
Δt/2 + Δt/(e^{Δt/τ_v} − 1) ≈ τ_v + Δt²/(12 τ_v). The low-pass takes in w_k in the same
sample, so it takes back about Δt/2 of the difference's lag (2.04 ms at τ_v = 2 ms, 1 kHz).
With ``time_constant = 0`` the output is the plain backward difference (β = 1). Both steps
use samples 0..k only (causal).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ismo._types import FloatArray
from ismo._validation import as_samples, as_vector, nonnegative_scalar, positive_scalar
from ismo.errors import InvalidParameterError
from ismo.observers.step import first_order_gain

__all__ = ["BackwardDifference", "DifferentiatorSettings", "differentiate"]


@dataclass(frozen=True)
class DifferentiatorSettings:
    """Settings of the backward-difference differentiator.

    Attributes:
        time_constant: τ_v of the low-pass after the backward difference [s]; 0 gives the
            raw backward difference.
    """

    time_constant: float = 2e-3

    def __post_init__(self) -> None:
        """Validate ``time_constant``: a real number (not a bool), finite and >= 0."""
        tc = nonnegative_scalar("time_constant", self.time_constant, unit="[s]")
        object.__setattr__(self, "time_constant", tc)

    def beta(self, dt: float) -> float:
        """Return the low-pass weight β = 1 − exp(−dt/τ_v) (1 for τ_v = 0)."""
        return first_order_gain(dt, self.time_constant)


class BackwardDifference:
    """Streaming backward difference + first-order low-pass (see the module docstring).

    Args:
        dt: sample period [s].
        nv: number of joints.
        settings: the differentiator settings; default ``DifferentiatorSettings()``.
    """

    def __init__(self, dt: float, nv: int, settings: DifferentiatorSettings | None = None):
        """Preallocate the state; call :meth:`reset` before :meth:`update`."""
        self.dt = positive_scalar("dt", dt)
        self.nv = int(nv)
        self.settings = settings if settings is not None else DifferentiatorSettings()
        if not isinstance(self.settings, DifferentiatorSettings):
            raise InvalidParameterError(
                "settings must be an ismo.observers.differentiation.DifferentiatorSettings, "
                "but got "
                f"{type(self.settings).__name__}.",
                name="settings",
                value=self.settings,
            )
        self._beta = self.settings.beta(self.dt)
        self._inv_dt = 1.0 / self.dt
        self._q_prev = np.zeros(self.nv)
        self._v = np.zeros(self.nv)
        self._w = np.zeros(self.nv)

    def reset(self, q0: Any, v0: Any = None) -> None:
        """Start at position ``q0`` [rad] with velocity estimate ``v0`` [rad/s] (default 0)."""
        self._q_prev[:] = as_vector("q0", q0, self.nv)
        self._v[:] = 0.0 if v0 is None else as_vector("v0", v0, self.nv)

    def set_interval(self, interval: float) -> None:
        """Differentiate the next sample over ``interval`` [s] (its own t_k − t_{k−1})."""
        self._beta = self.settings.beta(interval)
        self._inv_dt = 1.0 / interval

    def update(self, q: FloatArray) -> FloatArray:
        """Feed q_k [rad] and return v̂_k [rad/s] (a view of the state, updated in place).

        The interval is the one of the last :meth:`set_interval` (dt when built).
        """
        w = self._w
        np.subtract(q, self._q_prev, out=w)
        w *= self._inv_dt
        self._q_prev[:] = q
        v = self._v
        w -= v
        w *= self._beta
        v += w
        return v


def differentiate(
    q: Any, dt: float, settings: DifferentiatorSettings | None = None, *, v0: Any = None
) -> FloatArray:
    """Differentiate a whole log of positions causally.

    Args:
        q: joint positions, shape (N, nv) [rad].
        dt: sample period [s].
        settings: differentiator settings; default ``DifferentiatorSettings()``.
        v0: velocity estimate at sample 0 [rad/s]; default 0.

    Returns:
        v̂, shape (N, nv) [rad/s]; row k uses rows 0..k of ``q`` only.
    """
    arr = np.asarray(q)
    nv = arr.shape[1] if arr.ndim == 2 else 1
    qs = as_samples("q", q, nv)
    d = BackwardDifference(dt, nv, settings)
    d.reset(qs[0], v0)
    out = np.empty_like(qs)
    out[0] = d._v
    for k in range(1, qs.shape[0]):
        out[k] = d.update(qs[k])
    return out
