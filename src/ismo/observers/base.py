"""The abstract observer and the result types shared by every observer.

An observer is built once for a robot and a sample period, then either run on a whole
log with :meth:`Observer.estimate` or fed one sample at a time with :meth:`Observer.reset`
and :meth:`Observer.update`. Both paths run the same per-sample code, so they give the
same numbers.

Sampling convention: sample k pairs the position q_k, measured at t_k = t_0 + k·dt, with
the torque τ_k, commanded at t_k and held until t_{k+1}. Estimate k uses samples 0..k only.
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from ismo._validation import as_samples, as_vector, positive_scalar
from ismo.errors import NonFiniteError, ObserverStateError, ShapeError

if TYPE_CHECKING:
    from ismo.robot import Robot

__all__ = ["Observer", "ObserverResult", "ObserverStep"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ObserverResult:
    """Estimates over a whole log. Every per-joint array has shape (N, nv).

    Attributes:
        t: sample times, shape (N,) [s].
        velocity: estimated joint velocity x̂2, shape (N, nv) [rad/s or m/s].
        tau_ext: estimated external joint torque d̂_ext, shape (N, nv) [N m or N].
        sliding: switching function s of (18)/(50), shape (N, nv) [rad]; zeros for an
            observer without one.
        valid: per-sample validity mask, shape (N,); False where an estimate is known to
            be affected by a fault.
        joint_names: the joint order of every column.
        observer: the name of the observer that produced the result.
    """

    t: FloatArray
    velocity: FloatArray
    tau_ext: FloatArray
    sliding: FloatArray
    valid: NDArray[np.bool_]
    joint_names: tuple[str, ...]
    observer: str

    def __len__(self) -> int:
        """Return the number of samples N."""
        return int(self.t.shape[0])


@dataclass(frozen=True, slots=True)
class ObserverStep:
    """Estimates at one sample. Per-joint arrays have shape (nv,) and are copies.

    Attributes:
        k: sample index since the last reset.
        t: sample time [s].
        velocity: estimated joint velocity x̂2 [rad/s].
        tau_ext: estimated external joint torque d̂_ext [N m].
        sliding: switching function s [rad].
        valid: False when the estimate is known to be affected by a fault.
    """

    k: int
    t: float
    velocity: FloatArray
    tau_ext: FloatArray
    sliding: FloatArray
    valid: bool


class Observer(abc.ABC):
    """Abstract base of every velocity and external-torque observer.

    Subclasses implement :meth:`_reset` and :meth:`_step`; this class validates input,
    keeps the sample counter and allocates results.

    Args:
        robot: the observer's model of the robot (it is not modified).
        dt: sample period [s].
    """

    #: Name under which :func:`ismo.make_observer` finds the observer.
    name: ClassVar[str] = ""

    def __init__(self, robot: Robot, dt: float) -> None:
        """Store the robot and the sample period."""
        self.robot = robot
        self.nv = int(robot.nv)
        self.dt = positive_scalar("dt", dt)
        self._k = -1
        self._shape = (self.nv,)
        self._t0 = 0.0
        self._v = np.zeros(self.nv)
        self._tau = np.zeros(self.nv)
        self._s = np.zeros(self.nv)

    # -- streaming -----------------------------------------------------------------------
    def reset(self, q0: Any, *, t0: float = 0.0, **initial: Any) -> None:
        """Reset the observer state before sample 0.

        Args:
            q0: first measured joint positions, shape (nv,) [rad].
            t0: time of sample 0 [s].
            **initial: observer-specific initial state (e.g. ``v0_hat``).
        """
        q0 = as_vector("q0", q0, self.nv)
        self._t0 = float(t0)
        self._k = 0
        self._reset(q0, **initial)

    def update(self, q: Any, tau: Any, **measurements: Any) -> ObserverStep:
        """Process one sample and return the estimates at its time.

        Args:
            q: measured joint positions q_k, shape (nv,) [rad].
            tau: commanded joint torque τ_k, shape (nv,) [N m], held until t_{k+1}.
            **measurements: optional extra measurements an observer can use
                (``v``: measured joint velocity [rad/s]).

        Returns:
            The estimates at t_k.
        """
        k = self._k
        if k < 0:
            raise_not_reset(type(self).__name__)
        # Fast path for the 1 kHz loop: float64 vectors of the right shape pass as they are.
        if type(q) is not np.ndarray or q.dtype != np.float64 or q.shape != self._shape:
            q = as_vector("q", q, self.nv)
        if type(tau) is not np.ndarray or tau.dtype != np.float64 or tau.shape != self._shape:
            tau = as_vector("tau", tau, self.nv)
        # One dot product checks both: a NaN or inf in q or τ makes q·τ non-finite.
        if not math.isfinite(float(q @ tau)):
            self._check_finite(k, q=q, tau=tau)
        v = None
        if measurements:
            v = measurements.pop("v", None)
            if measurements:
                raise TypeError(f"update() got unexpected keyword(s) {sorted(measurements)}")
            if v is not None:
                v = as_vector("v", v, self.nv)
                self._check_finite(k, v=v)
        valid = self._step(k, q, tau, v, self._v, self._tau, self._s)
        self._k = k + 1
        return ObserverStep(
            k,
            self._t0 + k * self.dt,
            self._v.copy(),
            self._tau.copy(),
            self._s.copy(),
            bool(valid),
        )

    @staticmethod
    def _check_finite(k: int, **arrays: FloatArray) -> None:
        """Raise NonFiniteError naming the argument, sample k and joint of a bad value."""
        for name, arr in arrays.items():
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                i = int(bad[0])
                raise NonFiniteError(
                    name, (k, i), float(arr[i]), detail=f"sample {k} (joint column {i})"
                )

    # -- batch ---------------------------------------------------------------------------
    def estimate(
        self,
        q: Any,
        tau: Any,
        *,
        v: Any = None,
        t0: float = 0.0,
        **initial: Any,
    ) -> ObserverResult:
        """Run the observer over a whole log.

        Args:
            q: measured joint positions, shape (N, nv) [rad].
            tau: commanded joint torques, shape (N, nv) [N m].
            v: optional measured joint velocities, shape (N, nv) [rad/s], for observers
                that use them.
            t0: time of the first sample [s].
            **initial: observer-specific initial state, as for :meth:`reset`.

        Returns:
            The estimates at every sample, arrays of shape (N, nv).
        """
        q = as_samples("q", q, self.nv)
        tau = as_samples("tau", tau, self.nv)
        if tau.shape[0] != q.shape[0]:
            raise ShapeError("tau", q.shape, tau.shape, hint="q and tau need one row per sample.")
        vm = None
        if v is not None:
            vm = as_samples("v", v, self.nv)
            if vm.shape[0] != q.shape[0]:
                raise ShapeError("v", q.shape, vm.shape, hint="v needs one row per sample.")
        n = q.shape[0]
        vel = np.empty((n, self.nv))
        text = np.empty((n, self.nv))
        sl = np.empty((n, self.nv))
        valid = np.ones(n, dtype=bool)
        self.reset(q[0], t0=t0, **initial)
        step = self._step
        for k in range(n):
            valid[k] = step(k, q[k], tau[k], None if vm is None else vm[k], vel[k], text[k], sl[k])
        self._k = n
        self._v[:] = vel[-1]
        self._tau[:] = text[-1]
        self._s[:] = sl[-1]
        return ObserverResult(
            t=t0 + self.dt * np.arange(n),
            velocity=vel,
            tau_ext=text,
            sliding=sl,
            valid=valid,
            joint_names=tuple(self.robot.joint_names),
            observer=self.name or type(self).__name__,
        )

    # -- to implement --------------------------------------------------------------------
    @abc.abstractmethod
    def _reset(self, q0: FloatArray, **initial: Any) -> None:
        """Reset internal state for a run whose first measurement is ``q0``."""

    @abc.abstractmethod
    def _step(
        self,
        k: int,
        q: FloatArray,
        tau: FloatArray,
        v: FloatArray | None,
        out_velocity: FloatArray,
        out_tau_ext: FloatArray,
        out_sliding: FloatArray,
    ) -> bool:
        """Process sample k, write the estimates into the ``out_*`` rows, return validity."""


def raise_not_reset(cls_name: str) -> None:
    """Raise the error for :meth:`Observer.update` called before :meth:`Observer.reset`."""
    raise ObserverStateError(
        f"{cls_name}.update() was called before reset(q0); call reset(q0) first."
    )
