r"""The super-twisting observer of Davila, Fridman and Levant (2005).

Velocity and external torque from joint positions only, with a second-order sliding
mode on the position error, per joint.
"""

from __future__ import annotations

import math
from collections.abc import Hashable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ismo._types import FloatArray
from ismo._validation import positive_scalar
from ismo.errors import InvalidParameterError
from ismo.observers.base import FaultSettings, Observer
from ismo.observers.step import DEFAULT_FILTER_TIME_CONSTANT, first_order_gain

if TYPE_CHECKING:
    from ismo.model.robot import Robot

__all__ = ["SuperTwistingGains", "SuperTwistingObserver"]


@dataclass(frozen=True)
class SuperTwistingGains:
    """Gains of :class:`SuperTwistingObserver`, the same on every joint.

    Attributes:
        alpha: α, gain of the sign term in the velocity channel [rad/s²]; must exceed
            the bound f⁺ of the unknown acceleration (Davila et al., Theorem 1).
        lam: λ, gain of the |e|^{1/2} term in the position channel [rad^{1/2}/s].

    The default α = 2000 rad/s², λ = 1.5·√α follows Levant's rule α = 1.1 f⁺,
    λ = 1.5 √f⁺ for f⁺ ≈ 1800 rad/s², which covers the paper's Section IV disturbance
    M⁻¹ d_ext on the 3-DOF arm.
    """

    alpha: float = 2000.0
    lam: float = 1.5 * math.sqrt(2000.0)

    def __post_init__(self) -> None:
        """Validate: both gains finite and > 0."""
        object.__setattr__(self, "alpha", positive_scalar("alpha", self.alpha))
        object.__setattr__(self, "lam", positive_scalar("lam", self.lam))


class SuperTwistingObserver(Observer):
    r"""Super-twisting (second-order sliding mode) observer of velocity and d_ext.

    Source: J. Davila, L. Fridman, A. Levant, "Second-order sliding-mode observer for
    mechanical systems", IEEE Trans. Automatic Control 50(11), 2005, eq. (3), applied
    per joint with the model acceleration f̂ of the robot:

    .. math::

        \dot{\hat x}_1 &= \hat x_2 + \lambda |e|^{1/2}\,\mathrm{sign}(e),
            \qquad e = x_1 - \hat x_1, \\
        \dot{\hat x}_2 &= \hat f(x_1, \hat x_2, \tau) + \alpha\,\mathrm{sign}(e),
            \qquad \hat f = \hat M^{-1}(x_1)(\tau - \hat C(x_1, \hat x_2)\hat x_2
            - \hat G(x_1) - \hat F(\hat x_2)).

    In the second-order sliding mode e = ė = 0 the term α sign(e) equals, in the
    equivalent (averaged) sense, the acceleration the model misses, M̂⁻¹ d_ext, so
    d̂ = F(s)[α sign(e)], d̂_ext = M̂(q) d̂, with the low-pass F(s) = 1/(τ_f s + 1).

    Discretisation: implicit (backward) Euler of both sign terms, solved in closed form
    per joint (B. Brogliato, A. Polyakov, D. Efimov, "The implicit discretization of the
    super-twisting sliding-mode control algorithm", IEEE TAC 65(8), 2020). With the
    explicit prediction p = x_{1,k} − x̂_{1,k−1} − h x̂_2 − h² f̂, the new error e solves
    e = p − hλ|e|^{1/2}ξ − h²αξ, ξ ∈ Sign(e): if |p| ≤ h²α then e = 0, ξ = p/(h²α);
    otherwise sign(e) = sign(p) and √|e| = (−hλ + √(h²λ² + 4(|p| − h²α)))/2. This removes
    the sample-rate chattering of explicit Euler, whose sign term has unbounded loop gain.

    Args:
        robot: the observer's model (M̂, Ĉ, Ĝ, F̂ come from it).
        dt: sample period [s].
        gains: α and λ; default ``SuperTwistingGains()``.
        filter_time_constant: τ_f of the injection low-pass [s]; the bandwidth parameter;
            default 2.5 ms, or the one ``delay`` sets.
        divergence_threshold: ‖x̂2‖ above this [rad/s] raises ObserverDivergedError.
        faults: fault handling (gaps, spikes, saturation, units); default ``FaultSettings()``.
        delay: the delay [s] the estimate may have to reach ½ of a step of d_ext: sets
            τ_f (:mod:`ismo.observers.bandwidth`). Give ``filter_time_constant`` or
            ``delay``, not both.
    """

    name = "super_twisting"
    _label = "Super-twisting observer"
    _divergence_hint = "Check α, λ and that q is in radians."

    def __init__(
        self,
        robot: Robot,
        dt: float,
        *,
        gains: SuperTwistingGains | None = None,
        filter_time_constant: float | None = None,
        divergence_threshold: float = 1e4,
        faults: FaultSettings | None = None,
        delay: float | None = None,
    ) -> None:
        """Build the observer; see the class docstring for the arguments."""
        super().__init__(robot, dt, faults=faults)
        if gains is None:
            gains = SuperTwistingGains()
        if not isinstance(gains, SuperTwistingGains):
            raise InvalidParameterError(
                "gains must be an ismo.observers.super_twisting.SuperTwistingGains, but got "
                f"{type(gains).__name__}; use SuperTwistingGains(alpha=..., lam=...).",
                name="gains",
                value=gains,
            )
        self.gains = gains
        if delay is not None:
            if filter_time_constant is not None:
                raise InvalidParameterError(
                    "Give either filter_time_constant= [s] or delay= [s], not both.",
                    name="delay",
                    value=delay,
                )
            filter_time_constant = self._time_constant_for_delay(gains, delay)
        if filter_time_constant is None:
            filter_time_constant = DEFAULT_FILTER_TIME_CONSTANT
        self.filter_time_constant = positive_scalar("filter_time_constant", filter_time_constant)
        self.divergence_threshold = positive_scalar("divergence_threshold", divergence_threshold)
        n = self.nv
        self._set_interval(self.dt)
        self._x1 = np.zeros(n)
        self._x2 = np.zeros(n)
        self._acc = np.zeros(n)
        self._dh = np.zeros(n)
        self._e = np.zeros(n)
        self._xi = np.zeros(n)
        self._q = np.zeros(n)

    def _time_constant_for_delay(self, gains: SuperTwistingGains, delay: float) -> float:
        """τ_f [s] whose estimate reaches ½ of a step after ``delay`` [s]."""
        from ismo.observers.bandwidth import solve_for_delay

        return solve_for_delay(
            delay,
            lambda joint, tf: SuperTwistingObserver(
                joint, self.dt, gains=gains, filter_time_constant=tf
            ),
            lower=1e-2 * self.dt,
            upper=1.0,
            increasing=True,
            what="filter_time_constant [s]",
        )

    def _reset(
        self, q0: FloatArray, *, q0_hat: Any = None, v0_hat: Any = None, **extra: Any
    ) -> None:
        """Set x̂1(0) = ``q0_hat`` (default q0) and x̂2(0) = ``v0_hat`` (default 0)."""
        self._x1[:], self._x2[:] = self._initial_state(q0, q0_hat, v0_hat, extra)
        self._dh[:] = 0.0
        self._acc[:] = 0.0
        self._xi[:] = 0.0

    def _set_interval(self, interval: float) -> None:
        """Integrate the next sample over ``interval`` [s] (its own t_k − t_{k−1})."""
        h = interval
        self._h = h
        self._hl = h * self.gains.lam
        self._h2a = h * h * self.gains.alpha
        self._beta = first_order_gain(h, self.filter_time_constant)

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
        x1, x2 = self._x1, self._x2
        h = self._h
        if first:
            np.subtract(q, x1, out=self._e)
        else:
            # Explicit prediction of e, then the implicit sign terms in closed form.
            x2 += h * self._acc
            p = q - x1 - h * x2
            ap = np.abs(p)
            inside = ap <= self._h2a
            hl = self._hl
            root = 0.5 * (-hl + np.sqrt(hl * hl + 4.0 * np.maximum(ap - self._h2a, 0.0)))
            e = np.where(inside, 0.0, np.sign(p) * root * root)
            xi = np.where(inside, p / self._h2a, np.sign(p))
            # x̂1 = x̂1 + h x̂2⁺ + h λ √|e| ξ with x̂2⁺ = x̂2 + h f̂ + h α ξ, i.e. x̂1 = q − e.
            x2 += (h * self.gains.alpha) * xi
            np.subtract(q, e, out=x1)
            self._e[:] = e
            self._xi[:] = xi
            dh = self._dh
            dh += self._beta * (self.gains.alpha * xi - dh)
        out_sliding[:] = self._e
        self._q[:] = q
        self._finish(index, q, x2, self._dh, out_velocity, out_tau_ext)
        return 0

    def _startup_key(self) -> Hashable:
        """Gains and resolved settings decide the start-up envelope."""
        return (self.gains, self.filter_time_constant)

    def _joint_copies(self, joint: Robot, faults: FaultSettings) -> list[Observer]:
        """One-joint versions for the start-up envelope (:meth:`Observer._joint_copies`)."""
        return [
            SuperTwistingObserver(
                joint,
                self.dt,
                gains=self.gains,
                filter_time_constant=self.filter_time_constant,
                faults=faults,
            )
        ]

    def _command(self, tau: FloatArray) -> None:
        # The model acceleration for the next interval, τ_k held.
        self._dyn.forward_dynamics(self._q, self._x2, tau, self._acc)
