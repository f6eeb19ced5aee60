r"""An extended Kalman filter on q, q̇ and the disturbance (a random walk): the reference.

The standard model-based estimator of velocity and external torque from positions and
commanded torques. It is the comparison's yardstick: on a linear plant with Gaussian
noise it is the best linear estimator, so at equal delay it shows how far each observer
is from the best one can do with a model (docs/comparison.md).
"""

from __future__ import annotations

import math
from collections.abc import Hashable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from ismo._types import FloatArray
from ismo._validation import nonnegative_scalar, positive_scalar
from ismo.errors import InvalidParameterError, ShapeError
from ismo.observers.base import FaultSettings, Observer

if TYPE_CHECKING:
    from ismo.model.robot import Robot

__all__ = ["DEFAULT_KALMAN_DELAY", "KalmanObserver", "KalmanSettings", "steady_state_gain"]

#: Paper encoder, 2000×4 counts per motor revolution through 1:100: Δ = 2π/800000 [rad].
_PAPER_RESOLUTION = 2.0 * math.pi / 800_000.0
#: Delay [s] the default ``disturbance_noise`` gives (:mod:`ismo.observers.bandwidth`).
DEFAULT_KALMAN_DELAY = 4.5e-3


@dataclass(frozen=True)
class KalmanSettings:
    """Noise model of :class:`KalmanObserver`, the same on every joint.

    Attributes:
        position_noise: σ_q, standard deviation of the position measurement [rad]; the
            default is the paper encoder's quantisation, Δ/√12 with Δ = 2π/800000.
        disturbance_noise: σ_d, intensity of the white noise driving the disturbance
            random walk ḋ = w_d, d = M⁻¹ d_ext in acceleration units [rad/s²/√s]. The
            larger it is, the faster (and noisier) the estimate; the default gives a
            delay of about 4.5 ms to ½ of a step at 1 kHz with the default σ_q.
            ``KalmanObserver(delay=...)`` sets it from a delay instead.
        acceleration_noise: σ_a, intensity of a white acceleration noise on q̈ (model
            error not captured by d) [rad/s²/√s]; 0 by default: d absorbs it.
    """

    position_noise: float = _PAPER_RESOLUTION / math.sqrt(12.0)
    disturbance_noise: float = 5.8
    acceleration_noise: float = 0.0

    def __post_init__(self) -> None:
        """Validate: σ_q and σ_d finite and > 0, σ_a finite and >= 0."""
        for name in ("position_noise", "disturbance_noise"):
            object.__setattr__(self, name, positive_scalar(name, getattr(self, name)))
        object.__setattr__(
            self,
            "acceleration_noise",
            nonnegative_scalar("acceleration_noise", self.acceleration_noise),
        )

    def replace(self, **changes: float) -> KalmanSettings:
        """Return a copy with some fields changed (validated again)."""
        values = {
            "position_noise": self.position_noise,
            "disturbance_noise": self.disturbance_noise,
            "acceleration_noise": self.acceleration_noise,
        }
        values.update(changes)
        return KalmanSettings(**values)

    def process_noise(self, dt: float) -> FloatArray:
        r"""Q of one joint over one sample, state (q, q̇, d) [rad², rad²/s², rad²/s⁴ ...].

        The exact (Van Loan) discretisation of the chain q̈ = d + w_a, ḋ = w_d over dt:

        .. math::

            Q = \sigma_d^2 \begin{bmatrix} dt^5/20 & dt^4/8 & dt^3/6 \\ dt^4/8 & dt^3/3
                & dt^2/2 \\ dt^3/6 & dt^2/2 & dt \end{bmatrix}
              + \sigma_a^2 \begin{bmatrix} dt^3/3 & dt^2/2 & 0 \\ dt^2/2 & dt & 0 \\
                0 & 0 & 0 \end{bmatrix}.
        """
        sd2 = self.disturbance_noise**2
        sa2 = self.acceleration_noise**2
        h = dt
        return sd2 * np.array(
            [
                [h**5 / 20.0, h**4 / 8.0, h**3 / 6.0],
                [h**4 / 8.0, h**3 / 3.0, h**2 / 2.0],
                [h**3 / 6.0, h**2 / 2.0, h],
            ]
        ) + sa2 * np.array([[h**3 / 3.0, h**2 / 2.0, 0.0], [h**2 / 2.0, h, 0.0], [0.0, 0.0, 0.0]])


def joint_transition(dt: float) -> FloatArray:
    """Φ of one joint with M = 1 and no model acceleration: q̈ = d held over dt [-, s, s²]."""
    return np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])


def steady_state_gain(settings: KalmanSettings, dt: float) -> tuple[FloatArray, FloatArray]:
    """Steady-state Kalman gain and a-priori covariance of one joint (discrete Riccati).

    For the linear chain of :func:`joint_transition` with the position measured,
    ``scipy.linalg.solve_discrete_are`` gives the a-priori covariance P⁻, and
    K = P⁻Hᵀ(HP⁻Hᵀ + σ_q²)⁻¹ with H = [1, 0, 0].

    Returns:
        (K, P⁻): K of shape (3,) [-, 1/s, 1/s²], P⁻ of shape (3, 3).
    """
    import scipy.linalg  # here, not at module level: `import ismo` stays light (issue 12)

    phi = joint_transition(dt)
    h = np.array([[1.0, 0.0, 0.0]])
    r = np.array([[settings.position_noise**2]])
    p = scipy.linalg.solve_discrete_are(phi.T, h.T, settings.process_noise(dt), r)
    k = (p @ h.T) / float((h @ p @ h.T + r)[0, 0])
    return k[:, 0], p


class KalmanObserver(Observer):
    r"""Extended Kalman filter of joint velocity and external joint torque.

    State x = (q, q̇, d) with d = M⁻¹ d_ext, the disturbance in acceleration units as in (9),
    modelled as a random walk:

    .. math::

        \dot q = \dot q, \qquad
        \ddot q = \hat M^{-1}(q)\,(\tau - \hat C(q, \dot q)\dot q - \hat G(q)
                  - \hat F(\dot q)) + d + w_a, \qquad \dot d = w_d,

    with the position measured, z_k = q_k + n_k, n_k ~ N(0, σ_q²). Prediction over one
    sample with τ_{k−1} held and a = ABA(q, q̇, τ − F̂) + d evaluated at the last estimate
    (exact for a constant acceleration):

    .. math::

        q^- = q + \Delta t\,\dot q + \tfrac12 \Delta t^2 a, \qquad
        \dot q^- = \dot q + \Delta t\, a, \qquad d^- = d,

    and P⁻ = Φ P Φᵀ + Q with the Jacobian Φ of this map (∂a/∂q, ∂a/∂q̇ from
    ``pinocchio.computeABADerivatives``, the viscous friction included) and Q of
    :meth:`KalmanSettings.process_noise` per joint. The update with q_k is the usual
    K = P⁻Hᵀ(HP⁻Hᵀ + R)⁻¹ in Joseph form. The outputs are x̂2 = q̇̂ and
    d̂_ext = M̂(q) d̂ (RNEA at zero velocity and gravity); ``sliding`` is zero.

    The initial covariance is, per joint, the steady-state a-posteriori covariance of the
    linear chain (:func:`steady_state_gain`), so there is no start-up transient; on a
    linear one-joint plant the gain stays at the steady-state Kalman gain and converges to
    it from any other initial covariance (``reset(..., covariance0=...)``).

    Args:
        robot: the observer's model (M̂, Ĉ, Ĝ, F̂ come from it).
        dt: sample period [s].
        gains: the noise model, the filter's tuning; default ``KalmanSettings()``. The
            keyword every observer takes for its tuning (``gains=``).
        settings: the same as ``gains`` (its first name); give one of the two.
        faults: fault handling (gaps, spikes, saturation, units); default ``FaultSettings()``.
        delay: the delay [s] the estimate may have to reach ½ of a step of d_ext: sets
            ``disturbance_noise`` (:mod:`ismo.observers.bandwidth`), keeping the other
            noise settings.
        divergence_threshold: ‖q̇̂‖ above this [rad/s] raises ObserverDivergedError.
    """

    name = "kalman"
    _label = "Kalman observer"
    _divergence_hint = "Check the noise settings and that q is in radians."

    def __init__(
        self,
        robot: Robot,
        dt: float,
        *,
        gains: KalmanSettings | None = None,
        settings: KalmanSettings | None = None,
        faults: FaultSettings | None = None,
        delay: float | None = None,
        divergence_threshold: float = 1e4,
    ) -> None:
        """Build the filter; see the class docstring for the arguments."""
        super().__init__(robot, dt, faults=faults)
        if gains is not None:
            if settings is not None:
                raise InvalidParameterError(
                    "Give the noise model once: gains= (the keyword every observer takes) "
                    "or settings=, not both.",
                    name="gains",
                    value=gains,
                )
            settings = gains
        if settings is None:
            settings = KalmanSettings()
        if not isinstance(settings, KalmanSettings):
            which = "gains" if gains is not None else "settings"
            raise InvalidParameterError(
                f"{which} must be an ismo.observers.kalman.KalmanSettings, but got "
                f"{type(settings).__name__}.",
                name=which,
                value=settings,
            )
        if delay is not None:
            settings = settings.replace(disturbance_noise=self._noise_for_delay(settings, delay))
        #: The noise model in use (also :attr:`gains`).
        self.settings = settings
        self.divergence_threshold = positive_scalar("divergence_threshold", divergence_threshold)
        n = self.nv
        h = self.dt
        eye = np.eye(n)
        self._h = h
        self._q_noise = np.kron(settings.process_noise(h), eye)
        self._r = settings.position_noise**2
        k1, p1 = steady_state_gain(settings, h)
        hrow = np.array([1.0, 0.0, 0.0])
        post = (np.eye(3) - np.outer(k1, hrow)) @ p1
        self._p_steady = np.kron(post, eye)
        #: Kalman gain of the last update, shape (3 nv, nv) [-, 1/s, 1/s²].
        self.gain = np.zeros((3 * n, n))
        self._x = np.zeros(3 * n)
        self._p = self._p_steady.copy()
        self._phi = np.eye(3 * n)
        self._phi[:n, n : 2 * n] = h * eye
        self._phi[:n, 2 * n :] = 0.5 * h * h * eye
        self._phi[n : 2 * n, 2 * n :] = h * eye
        self._acc = np.zeros(n)
        self._q = np.zeros(n)
        self._da_dq = np.zeros((n, n))
        self._da_dv = np.zeros((n, n))

    def _set_interval(self, interval: float) -> None:
        """Propagate the next sample over ``interval`` [s]: Φ and the process noise for it."""
        self._h = interval
        self._q_noise = np.kron(self.settings.process_noise(interval), np.eye(self.nv))

    def _noise_for_delay(self, settings: KalmanSettings, delay: float) -> float:
        """σ_d [rad/s²/√s] whose estimate reaches ½ of a step after ``delay`` [s]."""
        from ismo.observers.bandwidth import solve_for_delay

        return solve_for_delay(
            delay,
            lambda joint, sd: KalmanObserver(
                joint, self.dt, settings=settings.replace(disturbance_noise=sd)
            ),
            lower=1e-3,
            upper=1e12,
            increasing=False,
            what="disturbance_noise [rad/s²/√s]",
        )

    @property
    def covariance(self) -> FloatArray:
        """P after the last update, state order (q, q̇, d) (a copy)."""
        return self._p.copy()

    def _reset(
        self,
        q0: FloatArray,
        *,
        q0_hat: Any = None,
        v0_hat: Any = None,
        covariance0: Any = None,
        **extra: Any,
    ) -> None:
        """Start at x̂ = (``q0_hat`` or q0, ``v0_hat`` or 0, 0) with P = ``covariance0``.

        ``covariance0`` [mixed units], shape (3 nv, 3 nv), defaults to the steady state.
        """
        n = self.nv
        x1, x2 = self._initial_state(q0, q0_hat, v0_hat, extra)
        self._x[:n] = x1
        self._x[n : 2 * n] = x2
        self._x[2 * n :] = 0.0
        if covariance0 is None:
            self._p[:] = self._p_steady
        else:
            p0 = np.array(covariance0, dtype=float)
            if p0.shape != (3 * n, 3 * n):
                raise ShapeError("covariance0", (3 * n, 3 * n), p0.shape)
            if not np.all(np.isfinite(p0)) or not np.allclose(p0, p0.T):
                raise InvalidParameterError(
                    "covariance0 must be a finite symmetric matrix; give P0 in the state "
                    "order (q, q̇, d).",
                    name="covariance0",
                    value=covariance0,
                )
            self._p[:] = p0
        self.gain[:] = 0.0

    def _predict_terms(self, qp: FloatArray, tau: FloatArray) -> None:
        """Model acceleration a and its derivatives at the current estimate, τ held."""
        n = self.nv
        v = self._x[n : 2 * n]
        dyn = self._dyn
        torque = tau if dyn.friction is None else tau - dyn.friction(v)
        da_dq, da_dv, minv = pin.computeABADerivatives(dyn.model, dyn.data, qp, v, torque)
        a0 = np.array(dyn.data.ddq)
        if dyn.friction is not None:  # ∂F/∂q̇ is diagonal: viscous + smooth Coulomb slope
            da_dv = da_dv - minv * dyn.friction.derivative(v)
        self._acc[:] = a0 + self._x[2 * n :]
        self._da_dq[:] = da_dq
        self._da_dv[:] = da_dv

    def _transition(self, h: float) -> FloatArray:
        """The Jacobian Φ of the prediction over a step h [s] (derivatives of the last τ)."""
        n = self.nv
        da_dq, da_dv = self._da_dq, self._da_dv
        phi = self._phi
        phi[:n, :n] = np.eye(n) + 0.5 * h * h * da_dq
        phi[:n, n : 2 * n] = h * np.eye(n) + 0.5 * h * h * da_dv
        phi[:n, 2 * n :] = 0.5 * h * h * np.eye(n)
        phi[n : 2 * n, :n] = h * da_dq
        phi[n : 2 * n, n : 2 * n] = np.eye(n) + h * da_dv
        phi[n : 2 * n, 2 * n :] = h * np.eye(n)
        return phi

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
        n = self.nv
        x = self._x
        if not first:
            h = self._h
            a = self._acc
            x[:n] += h * x[n : 2 * n] + 0.5 * h * h * a
            x[n : 2 * n] += h * a
            phi = self._transition(h)
            p = phi @ self._p @ phi.T + self._q_noise
            # Update with H = [I 0 0]: HPHᵀ + R is the position block.
            s = p[:n, :n] + self._r * np.eye(n)
            gain = np.linalg.solve(s, p[:n, :]).T
            x += gain @ (q - x[:n])
            ikh = np.eye(3 * n)
            ikh[:, :n] -= gain
            p = ikh @ p @ ikh.T + self._r * (gain @ gain.T)
            self._p[:] = 0.5 * (p + p.T)
            self.gain[:] = gain
        vel = x[n : 2 * n]
        out_sliding[:] = 0.0
        # The model is linearised at the measured q (the estimate is within σ_q of it).
        self._q[:] = q
        self._finish(index, q, vel, x[2 * n :], out_velocity, out_tau_ext)
        return 0

    @property
    def gains(self) -> KalmanSettings:
        """The noise model in use, the filter's tuning (the same object as :attr:`settings`)."""
        return self.settings

    def _startup_key(self) -> Hashable:
        """Gains and resolved settings decide the start-up envelope."""
        return self.settings

    def _joint_copies(self, joint: Robot, faults: FaultSettings) -> list[Observer]:
        """One-joint versions for the start-up envelope (:meth:`Observer._joint_copies`)."""
        return [
            KalmanObserver(
                joint,
                self.dt,
                settings=self.settings,
                faults=faults,
            )
        ]

    def _command(self, tau: FloatArray) -> None:
        self._predict_terms(self._dyn.configuration(self._q), tau)
