r"""The generalized momentum observer (De Luca and Mattone; Haddadin et al. 2017).

A baseline for the ISMO: the observer behind most industrial collision detection and
KDL's ``ChainExternalWrenchEstimator``. Unlike the ISMO it needs the joint velocity.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Hashable
from typing import TYPE_CHECKING, Any

import numpy as np

from ismo._types import FloatArray
from ismo._validation import as_vector, positive_diagonal
from ismo.errors import InvalidParameterError, ObserverDivergedError
from ismo.observers.base import FaultSettings, Observer
from ismo.observers.differentiation import BackwardDifference, DifferentiatorSettings
from ismo.observers.step import first_order_gain

if TYPE_CHECKING:
    from ismo.model.robot import Robot

__all__ = ["DEFAULT_MOMENTUM_GAIN", "MomentumObserver"]

#: Default K_O [1/s]: a 10 ms time constant, a common choice for collision detection.
DEFAULT_MOMENTUM_GAIN = 100.0


class MomentumObserver(Observer):
    r"""Generalized momentum observer of the external joint torque.

    Source: A. De Luca, R. Mattone, "Sensorless robot collision detection and hybrid
    force/motion control", ICRA 2005; S. Haddadin, A. De Luca, A. Albu-Schäffer, "Robot
    collisions: a survey on detection, isolation, and identification", IEEE T-RO 33(6),
    2017, Sec. V-B.

    With the generalized momentum p = M(q) q̇, the equation of motion (6) gives
    ṗ = τ + d_ext + Cᵀ(q, q̇) q̇ − G(q) − F(q̇) (it uses Ṁ = C + Cᵀ). The residual

    .. math::

        r(t) = K_O\Big(p(t) - p(0) - \int_0^t \big(\tau + C^T(q,\dot q)\dot q - G(q)
               - F(\dot q) + r\big)\,ds\Big)

    obeys ṙ = K_O (d_ext − r): a first-order low-pass of d_ext with time constant 1/K_O,
    and r(0) = 0 by construction.

    Discrete-time form (exact for a zero-order-hold input). Write
    h(q, q̇) = Cᵀ(q, q̇) q̇ − G(q) − F(q̇) and ṙ = K_O (w − r) with
    w = ṗ − τ − h. Over [t_{k−1}, t_k] the torque τ_{k−1} is held (ZOH), ṗ is integrated
    exactly by the momentum difference and h by the trapezoidal rule, so

    .. math::

        w_k &= \frac{p_k - p_{k-1}}{\Delta t} - \tau_{k-1} - \tfrac12 (h_{k-1} + h_k), \\
        r_k &= a\,r_{k-1} + (1 - a)\,w_k, \qquad a = e^{-K_O \Delta t}, \qquad r_0 = 0,

    the exact solution of ṙ = K_O (w − r) for w constant over the interval. With the true
    velocity, w_k is the interval mean of d_ext up to the O(Δt²) trapezoidal error, so r
    is the exact discrete low-pass of d_ext.

    Velocity. ``update(q, tau, v=...)``/``estimate(q, tau, v=...)`` use a measured
    velocity. Without one, q̇ is the causal backward difference with a first-order
    low-pass of :mod:`ismo.observers.differentiation` (lag ≈ τ_v + Δt²/(12 τ_v), or Δt/2 for
    τ_v = 0). The ``velocity`` output is the velocity the observer used; ``sliding`` is
    zero.

    Args:
        robot: the observer's model (M, C, G and F come from it).
        dt: sample period [s].
        gains: K_O, observer gain, scalar or per-joint diagonal [1/s]; the estimate
            follows d_ext with time constant 1/K_O [s]. This is its bandwidth parameter;
            default ``DEFAULT_MOMENTUM_GAIN`` (100 1/s), or the one ``delay`` sets.
        differentiator: settings of the velocity differentiator used when no ``v`` is
            given; default ``DifferentiatorSettings()`` (τ_v = 2 ms).
        faults: fault handling (gaps, spikes, saturation, units); default ``FaultSettings()``.
        delay: the delay [s] the estimate may have to reach ½ of a step of d_ext: sets a
            scalar K_O (:mod:`ismo.observers.bandwidth`), with the velocity differentiated
            by ``differentiator`` (a measured ``v`` makes the estimate faster than this).
            Give ``gains`` or ``delay``, not both.
        gain: deprecated name of ``gains`` (a DeprecationWarning; removed next release).
    """

    name = "momentum"
    accepts_velocity = True

    def __init__(
        self,
        robot: Robot,
        dt: float,
        *,
        gains: Any = None,
        differentiator: DifferentiatorSettings | None = None,
        faults: FaultSettings | None = None,
        delay: float | None = None,
        gain: Any = None,
    ) -> None:
        """Build the observer; see the class docstring for the arguments."""
        super().__init__(robot, dt, faults=faults)
        if gain is not None:
            warnings.warn(
                "MomentumObserver(gain=) is deprecated and will be removed in the next "
                "release; pass gains= (the same K_O [1/s]), the keyword every observer takes.",
                DeprecationWarning,
                stacklevel=2,
            )
            if gains is not None:
                raise InvalidParameterError(
                    "Give gains= only (gain= is its deprecated name).", name="gain", value=gain
                )
            gains = gain
        gain = gains
        n = self.nv
        if differentiator is not None and not isinstance(differentiator, DifferentiatorSettings):
            raise InvalidParameterError(
                "differentiator must be an ismo.observers.differentiation.DifferentiatorSettings, "
                f"but got {type(differentiator).__name__}.",
                name="differentiator",
                value=differentiator,
            )
        self.differentiator = (
            differentiator if differentiator is not None else DifferentiatorSettings()
        )
        if delay is not None:
            if gain is not None:
                raise InvalidParameterError(
                    "Give the momentum observer either gains= [1/s] or delay= [s], not both.",
                    name="delay",
                    value=delay,
                )
            gain = self._gain_for_delay(delay)
        #: K_O per joint [1/s].
        self.gains = positive_diagonal("gains", DEFAULT_MOMENTUM_GAIN if gain is None else gain, n)
        self._diff = BackwardDifference(self.dt, n, self.differentiator)
        self._a = np.zeros(n)
        self._b = np.zeros(n)
        self._inv_dt = 0.0
        self._set_interval(self.dt)
        # State.
        self._r = np.zeros(n)
        self._p_prev = np.zeros(n)
        self._h_prev = np.zeros(n)
        self._tau_prev = np.zeros(n)
        self._w = np.zeros(n)
        self._time_constant = 1.0 / self.gains

    @property
    def gain(self) -> FloatArray:
        """Deprecated name of :attr:`gains` (K_O per joint [1/s]); removed next release."""
        warnings.warn(
            "MomentumObserver.gain is deprecated and will be removed in the next release; "
            "use .gains.",
            DeprecationWarning,
            stacklevel=2,
        )
        return self.gains

    def _gain_for_delay(self, delay: float) -> float:
        """K_O [1/s] whose estimate reaches ½ of a step after ``delay`` [s]."""
        from ismo.observers.bandwidth import solve_for_delay

        return solve_for_delay(
            delay,
            lambda joint, k: MomentumObserver(
                joint, self.dt, gains=k, differentiator=self.differentiator
            ),
            lower=0.1,
            upper=20.0 / self.dt,
            increasing=False,
            what="K_O [1/s]",
        )

    @property
    def time_constant(self) -> FloatArray:
        """1/K_O, the time constant of the low-pass r follows [s] (per joint)."""
        return self._time_constant.copy()

    def _reset(self, q0: FloatArray, *, v0_hat: Any = None, **extra: Any) -> None:
        """Reset r to 0; ``v0_hat`` [rad/s] seeds the differentiator (default 0)."""
        if extra:
            raise TypeError(f"reset() got unexpected keyword(s) {sorted(extra)}")
        v0 = None if v0_hat is None else as_vector("v0_hat", v0_hat, self.nv)
        self._diff.reset(q0, v0)
        self._r[:] = 0.0

    def _momentum_terms(self, q: FloatArray, v: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Return p = M(q) v and h = Cᵀ(q, v) v − G(q) − F(v)."""
        dyn = self._dyn
        p = dyn.mass_times(q, v)
        h = dyn.coriolis_matrix(q, v).T @ v
        h -= dyn.gravity(q)
        if dyn.friction is not None:
            h -= dyn.friction(v)
        return p, h

    def _set_interval(self, interval: float) -> None:
        """Integrate the next sample over ``interval`` [s]: r's pole and the difference."""
        self._b[:] = [first_order_gain(interval, 1.0 / k) for k in self.gains]
        self._a[:] = 1.0 - self._b
        self._inv_dt = 1.0 / interval
        self._diff.set_interval(interval)

    def _observe(
        self,
        index: int,
        first: bool,
        q: FloatArray,
        v: FloatArray | None,
        out_velocity: FloatArray,
        out_tau_ext: FloatArray,
        out_sliding: FloatArray,
    ) -> int:
        if first:
            vel = self._diff._v if v is None else v
        else:
            vd = self._diff.update(q)
            vel = vd if v is None else v
        p, h = self._momentum_terms(q, vel)
        if not first:
            w = self._w
            np.subtract(p, self._p_prev, out=w)
            w *= self._inv_dt
            w -= self._tau_prev
            w -= 0.5 * (self._h_prev + h)
            r = self._r
            r *= self._a
            r += self._b * w
        self._p_prev[:] = p
        self._h_prev[:] = h
        out_velocity[:] = vel
        out_tau_ext[:] = self._r
        out_sliding[:] = 0.0
        if not math.isfinite(float(self._r.sum())):
            raise ObserverDivergedError(
                f"Momentum observer diverged at sample {index}: the residual is "
                "non-finite. Check that q is in radians and the gain K_O suits dt.",
                step=index,
            )
        return 0

    def _startup_key(self) -> Hashable:
        """Gains and resolved settings decide the start-up envelope."""
        return (tuple(sorted({float(k) for k in self.gains})), self.differentiator)

    def _joint_copies(self, joint: Robot, faults: FaultSettings) -> list[Observer]:
        """One-joint versions for the start-up envelope (:meth:`Observer._joint_copies`)."""
        return [
            MomentumObserver(
                joint, self.dt, gains=k, differentiator=self.differentiator, faults=faults
            )
            for k in sorted({float(k) for k in self.gains})
        ]

    def _command(self, tau: FloatArray) -> None:
        # τ_k, held over the next interval, enters w_{k+1}.
        self._tau_prev[:] = tau
