r"""A conventional first-order sliding mode observer, without the ISMO's integral term.

The baseline of the paper's Remark 3: the same observer structure as the ISMO (16), but
with the conventional switching function s = e1 instead of the integral one (18), so
s(0) = e1(0) ≠ 0 after a wrong initial state, and the observer has a reaching phase.
"""

from __future__ import annotations

import math
from collections.abc import Hashable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ismo._types import FloatArray
from ismo._validation import nonnegative_scalar, positive_diagonal, positive_scalar
from ismo.errors import InvalidParameterError
from ismo.observers.base import FaultSettings, Observer
from ismo.observers.gains import ISMOGains
from ismo.observers.step import DEFAULT_FILTER_TIME_CONSTANT, first_order_gain, shrink_factor

if TYPE_CHECKING:
    from ismo.model.robot import Robot

__all__ = ["SMOGains", "SlidingModeObserver"]


@dataclass(frozen=True)
class SMOGains:
    """Gains of :class:`SlidingModeObserver`.

    Attributes:
        rho: ϱ, switching gain on s = e1; the switching amplitude is ϱ + ‖x̂2‖ [rad/s].
        eps: ε, amplitude of the second injection u2 [rad/s²].
        gamma1: Γ1, linear gain on e1 in the position channel [1/s].
        gamma2: Γ2, gain of u1 in the velocity channel [1/s].
        delta_s: δ_s, boundary layer of the s unit vector [rad] (0: discontinuous).
        delta_u: δ_u, boundary layer of the u1 unit vector [rad/s] (0: discontinuous).
    """

    rho: float = 240.0
    eps: float = 190.0
    gamma1: float = 112.0
    gamma2: float = 175.0
    delta_s: float = 0.1
    delta_u: float = 0.3

    def __post_init__(self) -> None:
        """Validate: ϱ, ε, Γ1, Γ2 finite and > 0; boundary layers finite and >= 0."""
        for name in ("rho", "eps", "gamma1", "gamma2"):
            object.__setattr__(self, name, positive_scalar(name, getattr(self, name)))
        for name in ("delta_s", "delta_u"):
            object.__setattr__(self, name, nonnegative_scalar(name, getattr(self, name)))

    @classmethod
    def from_ismo(cls, gains: ISMOGains) -> SMOGains:
        """The ISMO gains with α_s and δ_e dropped (they belong to the integral term).

        Scalar Γ1/Γ2 only: per-joint diagonals are reduced to their first entry.
        """
        g1 = gains.gamma1 if isinstance(gains.gamma1, float) else gains.gamma1[0]
        g2 = gains.gamma2 if isinstance(gains.gamma2, float) else gains.gamma2[0]
        return cls(
            rho=gains.rho_s,
            eps=gains.eps_s,
            gamma1=g1,
            gamma2=g2,
            delta_s=gains.delta_s,
            delta_u=gains.delta_u,
        )


class SlidingModeObserver(Observer):
    r"""First-order sliding mode observer of joint velocity and external torque.

    Source: the sliding mode observer of V. Utkin, J. Guldner, J. Shi, "Sliding Mode
    Control in Electro-Mechanical Systems", CRC Press 1999, ch. 6, in the form of the
    paper's observer (16) with its injection (17)/(50), but with the conventional
    switching function s = e1 (Remark 3) in place of the integral one (18):

    .. math::

        \dot{\hat x}_1 &= \hat x_2 - \Gamma_1 e_1 + u_1, \qquad e_1 = \hat x_1 - x_1, \\
        \dot{\hat x}_2 &= \hat M^{-1}(x_1)(\tau - \hat C(x_1,\hat x_2)\hat x_2
                          - \hat G(x_1) - \hat F(\hat x_2)) + \Gamma_2 u_1 + u_2, \\
        u_1 &= -(\varrho + \|\hat x_2\|)\frac{e_1}{\|e_1\| + \delta_s}, \qquad
        u_2 = \frac{\varepsilon\,u_1}{\|u_1\| + \delta_u}.

    Once e1 slides (inside the boundary layer) the injection Γ2 u1 + u2 balances the
    unknown acceleration, so, as for the ISMO (24), (25),
    d̂ = F(s)[Γ2 u1 + u2], d̂_ext = M̂(q) d̂, F(s) = 1/(τ_f s + 1). With the default
    :meth:`SMOGains.from_ismo` gains the only difference from the ISMO is the missing
    integral term, which is the comparison of Remark 3: after a wrong initial state
    x̂1(0) ≠ x1(0) the SMO first has to reach e1 = 0 with the full switching gain.

    Discretisation, as the ISMO's ``"implicit"`` scheme: the unit-vector term of u1 is
    integrated by backward Euler in closed form (:func:`~ismo.observers.step.shrink_factor`),
    because its explicit loop gain dt·(ϱ + ‖x̂2‖)/δ_s exceeds 2 at 1 kHz; the dynamics
    and u2 terms are explicit, split into substeps when dt·(Γ2 + ε/δ_u) > 1.5.

    Args:
        robot: the observer's model (M̂, Ĉ, Ĝ, F̂ come from it).
        dt: sample period [s].
        gains: the observer gains; default ``SMOGains()`` (Table V of the paper without
            α_s, δ_e).
        filter_time_constant: τ_f of the injection low-pass [s]; the bandwidth parameter;
            default 2.5 ms, or the one ``delay`` sets.
        divergence_threshold: ‖x̂2‖ above this [rad/s] raises ObserverDivergedError.
        faults: fault handling (gaps, spikes, saturation, units); default ``FaultSettings()``.
        delay: the delay [s] the estimate may have to reach ½ of a step of d_ext: sets
            τ_f (:mod:`ismo.observers.bandwidth`). Give ``filter_time_constant`` or
            ``delay``, not both.
    """

    name = "smo"
    _label = "SMO"
    _divergence_hint = "Check the gains for this dt and that q is in radians."

    def __init__(
        self,
        robot: Robot,
        dt: float,
        *,
        gains: SMOGains | None = None,
        filter_time_constant: float | None = None,
        divergence_threshold: float = 1e4,
        faults: FaultSettings | None = None,
        delay: float | None = None,
    ) -> None:
        """Build the observer; see the class docstring for the arguments."""
        super().__init__(robot, dt, faults=faults)
        if gains is None:
            gains = SMOGains()
        if not isinstance(gains, SMOGains):
            raise InvalidParameterError(
                f"gains must be an ismo.observers.smo.SMOGains, but got {type(gains).__name__};"
                " use SMOGains() or SMOGains.from_ismo(ISMOGains.paper()).",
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
        self._loop = gains.gamma2 + (gains.eps / gains.delta_u if gains.delta_u > 0 else math.inf)
        self._set_interval(self.dt)
        self._g2 = positive_diagonal("gamma2", gains.gamma2, n)
        self._e1 = np.zeros(n)
        self._x1_0 = np.zeros(n)
        self._x2 = np.zeros(n)
        self._acc = np.zeros(n)
        self._dh = np.zeros(n)
        self._q_prev = np.zeros(n)

    def _time_constant_for_delay(self, gains: SMOGains, delay: float) -> float:
        """τ_f [s] whose estimate reaches ½ of a step after ``delay`` [s]."""
        from ismo.observers.bandwidth import solve_for_delay

        return solve_for_delay(
            delay,
            lambda joint, tf: SlidingModeObserver(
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
        self._x1_0[:], self._x2[:] = self._initial_state(q0, q0_hat, v0_hat, extra)
        self._dh[:] = 0.0
        self._acc[:] = 0.0

    def _set_interval(self, interval: float) -> None:
        """Integrate the next sample over ``interval`` [s] in substeps h·(Γ2 + ε/δ_u) ≤ 1.5."""
        loop = self._loop
        m = 1 if not math.isfinite(loop) else max(1, math.ceil(interval * loop / 1.5))
        if interval == self.dt:
            #: Internal substeps per sample of the nominal dt.
            self.substeps = m
        self._m = m
        self._h = interval / m
        self._beta = first_order_gain(self._h, self.filter_time_constant)
        self._c1 = 1.0 - self._h * self.gains.gamma1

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
            np.subtract(self._x1_0, q, out=self._e1)
        else:
            dq = q - self._q_prev
            if self._m > 1:
                dq /= self._m
            for _ in range(self._m):
                self._substep(dq)
        self._q_prev[:] = q
        out_sliding[:] = self._e1
        self._finish(index, q, self._x2, self._dh, out_velocity, out_tau_ext)
        return 0

    def _startup_key(self) -> Hashable:
        """Gains and resolved settings decide the start-up envelope."""
        return (self.gains, self.filter_time_constant)

    def _joint_copies(self, joint: Robot, faults: FaultSettings) -> list[Observer]:
        """One-joint versions for the start-up envelope (:meth:`Observer._joint_copies`)."""
        return [
            SlidingModeObserver(
                joint,
                self.dt,
                gains=self.gains,
                filter_time_constant=self.filter_time_constant,
                faults=faults,
            )
        ]

    def _command(self, tau: FloatArray) -> None:
        # The model acceleration for the next interval, τ_k held.
        self._dyn.forward_dynamics(self._q_prev, self._x2, tau, self._acc)

    def _substep(self, dq: FloatArray) -> None:
        """One (sub)step: explicit prediction, then the implicit unit-vector term."""
        g = self.gains
        h = self._h
        x2 = self._x2
        # e1⁻ = (1 − hΓ1) e1 + h x̂2 − Δq; then e1 = e1⁻ − h k_s e1/(‖e1‖+δ_s) exactly.
        w = self._c1 * self._e1
        w += h * x2
        w -= dq
        x2 += h * self._acc
        ks = g.rho + math.sqrt(float(x2 @ x2))
        f = shrink_factor(math.sqrt(float(w @ w)), h * ks, g.delta_s)
        u1 = ((f - 1.0) / h) * w
        self._e1[:] = f * w
        nu1 = math.sqrt(float(u1 @ u1))
        u2g = g.eps / (nu1 + g.delta_u) if nu1 > 0.0 or g.delta_u > 0.0 else 0.0
        y = self._g2 + u2g
        y *= u1
        x2 += h * y
        dh = self._dh
        y -= dh
        y *= self._beta
        dh += y
