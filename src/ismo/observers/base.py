"""The abstract observer, its fault handling, and the result types shared by every observer.

An observer is built once for a robot and a sample period, then either run on a whole
log with :meth:`Observer.estimate` or fed one sample at a time with :meth:`Observer.reset`
and :meth:`Observer.update`. Both paths run the same per-sample code, so they give the
same numbers, validity flags included.

Sampling convention: sample k pairs the position q_k, measured at t_k = t_0 + k·dt, with
the torque τ_k, commanded at t_k and held until t_{k+1}. Estimate k uses samples 0..k only.

Faults (docs/reliability.md): every estimate carries fault bits (:class:`Fault`) and a
validity flag, ``valid = (faults == 0)``. Gaps in explicit timestamps are integrated across
or reset, isolated position spikes are rejected, saturated torque commands are flagged.
"""

from __future__ import annotations

import abc
import enum
import inspect
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from ismo._validation import (
    as_samples,
    as_vector,
    check_keywords,
    positive_scalar,
    whole_number,
)
from ismo.errors import (
    InvalidParameterError,
    NonFiniteError,
    ObserverDivergedError,
    ObserverStateError,
    ShapeError,
)
from ismo.model.plausibility import check_positions_plausible, check_samples_plausible
from ismo.observers import step as _step_module

if TYPE_CHECKING:
    from ismo.model.robot import Robot

__all__ = ["Fault", "FaultSettings", "Observer", "ObserverResult", "ObserverStep"]

FloatArray = NDArray[np.float64]


class Fault(enum.IntFlag):
    """Why an estimate is not clean; bits of ``ObserverResult.faults``."""

    NONE = 0
    #: Samples were missing before this one; the observer integrated across the gap.
    GAP = 1
    #: The observer was re-initialised here (a gap longer than ``max_gap``, or a jump).
    RESET = 2
    #: This position sample was rejected as a spike and replaced by an extrapolation.
    GLITCH = 4
    #: A commanded torque was at or beyond the joint's effort limit.
    SATURATION = 8
    #: Within ``recovery_time`` after a RESET, or as many samples as were missing after
    #: a GAP: the estimate is still settling.
    RECOVERING = 16
    #: The disturbance left the observer's design set: its injection saturated for longer
    #: than a set time (ISMO: ``ismo.observers.ismo.OUT_OF_BOUNDS_TIME``).
    OUT_OF_BOUNDS = 32


_GLITCH = int(Fault.GLITCH)
_SATURATION = int(Fault.SATURATION)
_RECOVERING = int(Fault.RECOVERING)
_RESTARTED = int(Fault.GAP | Fault.RESET)
_RESET = int(Fault.RESET)
#: Largest relative difference between the median interval of explicit times ``t`` and
#: dt accepted by :meth:`Observer.estimate` [-].
T_DT_RTOL = 0.25
#: Speed assumed for the first-difference test of a joint without a velocity limit
#: [rad/s or m/s] (:class:`FaultSettings`).
UNLIMITED_SPEED = 20.0


@dataclass(frozen=True)
class FaultSettings:
    """How an observer treats faults in its input (settings; validated on construction).

    Attributes:
        max_gap: longest gap in the timestamps that is integrated across [s]; a longer
            one re-initialises the observer at the next sample.
        recovery_time: how long estimates stay flagged after a reset [s]; after a gap
            that is integrated across, as many samples as were missing, at most this.
        glitch_threshold: largest plausible |q_k − 2q_{k−1} + q_{k−2}| per joint
            [rad or m]; this second difference is dt²·q̈, so the default 1e-2 rad is an
            acceleration of 10⁴ rad/s² at 1 kHz. A sample beyond it is rejected and
            replaced by the linear extrapolation. ``None`` disables the check.
            The second sample after a (re)set has no second difference yet; there the
            first difference |q_1 − q_0| is bounded by ``glitch_threshold`` + 2·dt·v_max
            (v_max: the joint's velocity limit, or ``UNLIMITED_SPEED``), and beyond it
            the observer is re-initialised at q_1, because either sample may be the bad one.
        glitch_max_samples: more consecutive rejections than this are taken as a real
            jump of the position: the observer is re-initialised there.
        flag_saturation: flag samples whose |τ_i| reaches the effort limit of joint i.
        check_units: refuse positions far outside the joint limits, the mark of a log in
            degrees or millimetres (:func:`ismo.check_positions_plausible`), in
            :meth:`Observer.reset` and on every sample of :meth:`Observer.estimate`.
    """

    max_gap: float = 0.05
    recovery_time: float = 0.05
    glitch_threshold: float | None = 1e-2
    glitch_max_samples: int = 3
    flag_saturation: bool = True
    check_units: bool = True

    def __post_init__(self) -> None:
        """Validate every field."""
        positive_scalar("max_gap", self.max_gap)
        if not (math.isfinite(self.recovery_time) and self.recovery_time >= 0.0):
            raise InvalidParameterError(
                f"recovery_time must be finite and >= 0 [s], but got {self.recovery_time!r}."
            )
        if self.glitch_threshold is not None:
            positive_scalar("glitch_threshold", self.glitch_threshold)
        object.__setattr__(
            self,
            "glitch_max_samples",
            whole_number("glitch_max_samples", self.glitch_max_samples, minimum=0),
        )
        for name in ("flag_saturation", "check_units"):
            if not isinstance(getattr(self, name), bool):
                raise InvalidParameterError(
                    f"{name} must be True or False, but got {getattr(self, name)!r}."
                )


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
            be affected by a fault (``faults != 0``).
        joint_names: the joint order of every column.
        observer: the name of the observer that produced the result.
        faults: per-sample :class:`Fault` bits, shape (N,) uint8.
    """

    t: FloatArray
    velocity: FloatArray
    tau_ext: FloatArray
    sliding: FloatArray
    valid: NDArray[np.bool_]
    joint_names: tuple[str, ...]
    observer: str
    faults: NDArray[np.uint8] = field(default=None)  # type: ignore[arg-type]

    def __post_init__(self) -> None:
        """Fill ``faults`` from ``valid`` when a producer did not give them."""
        if self.faults is None:
            object.__setattr__(self, "faults", np.zeros(self.t.shape[0], dtype=np.uint8))

    def __len__(self) -> int:
        """Return the number of samples N."""
        return int(self.t.shape[0])

    def __repr__(self) -> str:
        """Shapes and a summary (span, peak |d̂_ext| per joint, faults), not the arrays."""
        n = len(self)
        span = f"t = {self.t[0]:.6g}..{self.t[-1]:.6g} s" if n else "no samples"
        peak = np.abs(self.tau_ext).max(axis=0) if n else np.zeros(0)
        joints = ", ".join(f"{j} {p:.3g}" for j, p in zip(self.joint_names, peak, strict=False))
        bad = int(np.count_nonzero(~self.valid))
        shape = "×".join(str(x) for x in self.velocity.shape)
        return (
            f"ObserverResult(observer={self.observer!r}, N={n}, nv={len(self.joint_names)}, "
            f"{span}; velocity, tau_ext, sliding: {shape}; max |tau_ext| [N m]: {joints}; "
            f"invalid samples: {bad})"
        )


@dataclass(frozen=True, slots=True)
class ObserverStep:
    """Estimates at one sample. Per-joint arrays have shape (nv,) and are copies.

    Attributes:
        k: sample index since the last :meth:`Observer.reset`.
        t: sample time [s].
        velocity: estimated joint velocity x̂2 [rad/s].
        tau_ext: estimated external joint torque d̂_ext [N m].
        sliding: switching function s [rad].
        valid: False when the estimate is known to be affected by a fault.
        faults: the :class:`Fault` bits of this sample.
    """

    k: int
    t: float
    velocity: FloatArray
    tau_ext: FloatArray
    sliding: FloatArray
    valid: bool
    faults: int = 0


class Observer(abc.ABC):
    """Abstract base of every velocity and external-torque observer.

    Subclasses implement :meth:`_reset` and :meth:`_step`; this class validates input,
    keeps the sample counter, handles timestamps, gaps, position spikes and torque
    saturation (:class:`FaultSettings`), and allocates results.

    Args:
        robot: the observer's model of the robot (it is not modified).
        dt: sample period [s].
        faults: fault handling; default :class:`FaultSettings()`.
    """

    #: Name under which :func:`ismo.make_observer` finds the observer.
    name: ClassVar[str] = ""
    #: Whether the observer uses a measured velocity ``v`` when one is given.
    accepts_velocity: ClassVar[bool] = False
    #: True when :meth:`_step` screens q and τ itself: for non-finite values (raising
    #: NonFiniteError through :meth:`_check_finite`), spikes and saturation.
    _screens_inside: bool = False
    #: Name of the observer in a divergence message, and what to check then.
    _label: ClassVar[str] = "The observer"
    _divergence_hint: ClassVar[str] = "Check that the gains suit dt and that q is in radians."
    #: ‖x̂2‖ beyond which :meth:`_finish` raises ObserverDivergedError [rad/s].
    divergence_threshold: float = math.inf

    def __init__(self, robot: Robot, dt: float, *, faults: FaultSettings | None = None) -> None:
        """Store the robot, the sample period and the fault settings."""
        self.robot = robot
        self.nv = int(robot.nv)
        self.dt = positive_scalar("dt", dt)
        if faults is None:
            faults = FaultSettings()
        elif not isinstance(faults, FaultSettings):
            raise InvalidParameterError(
                f"faults must be an ismo.FaultSettings, but got {type(faults).__name__}."
            )
        self.fault_settings = faults
        # The observer's own dynamics workspace (own pinocchio Data; the model is only read).
        self._dyn = robot.dynamics()
        # Continuous joints may be logged wrapped to (−π, π]: unwrap them against the last
        # sample, so that a wrap is not taken for a 2π jump of the position.
        self._continuous = np.flatnonzero(np.asarray(robot.continuous, dtype=bool))
        self._q_unwrapped = np.zeros(self.nv)
        lim = np.asarray(robot.effort_limits, dtype=float)
        usable = np.isfinite(lim) & (lim > 0.0)
        # 1/limit, 0 where a joint has no limit: |τ|·inv ≥ 1 means saturated.
        self._inv_effort = np.where(usable, 1.0 / np.where(usable, lim, 1.0), 0.0)
        self._check_saturation = bool(faults.flag_saturation and usable.any())
        self._glitch = (
            math.inf if faults.glitch_threshold is None else float(faults.glitch_threshold)
        )
        # Bound of |q_1 − q_0| for the second sample after a (re)set, which has no second
        # difference to test: the spike threshold plus twice the joint's speed limit.
        vlim = np.asarray(robot.velocity_limits, dtype=float)
        speed = np.where(np.isfinite(vlim) & (vlim > 0.0), vlim, UNLIMITED_SPEED)
        self._first_max = self._glitch + 2.0 * self.dt * speed
        self._check_first = faults.glitch_threshold is not None
        self._q_first = np.zeros(self.nv)
        self._q_screened = np.zeros(self.nv)
        # The screen, compiled when numba is installed (the same source either way).
        self._screen_fn = (
            _step_module.compiled()["screen"] if _step_module.have_numba() else _step_module.screen
        )
        self._early_restarts = 0
        self._k = -1
        self._kl = 0
        self._index = 0
        self._shape = (self.nv,)
        self._t0 = 0.0
        self._t_last = 0.0
        self._recover_until = -math.inf
        self._glitch_run = 0
        self._n_hist = 0
        self._q1 = np.zeros(self.nv)
        self._q2 = np.zeros(self.nv)
        self._q_last = np.zeros(self.nv)
        self._tau_last = np.zeros(self.nv)
        self._v = np.zeros(self.nv)
        self._tau = np.zeros(self.nv)
        self._s = np.zeros(self.nv)
        self._scratch = np.zeros((3, self.nv))
        self._initial: dict[str, Any] = {}

    # -- streaming -----------------------------------------------------------------------
    def reset(self, q0: Any, *, t0: float = 0.0, **initial: Any) -> None:
        """Reset the observer state before sample 0 (also in the middle of a stream).

        Args:
            q0: first measured joint positions, shape (nv,) [rad].
            t0: time of sample 0 [s].
            **initial: observer-specific initial state (e.g. ``v0_hat``).

        Raises:
            ImplausibleInputError: ``q0`` is far outside the joint limits (degrees?), unless
                ``FaultSettings.check_units`` is off.
        """
        self._check_initial("reset", initial, ("t0",))
        q0 = as_vector("q0", q0, self.nv, nq=self.robot.nq)
        if not math.isfinite(t0):
            raise InvalidParameterError(f"t0 must be finite [s], but got {t0!r}.")
        if self.fault_settings.check_units:
            check_positions_plausible(self.robot, q0, name="q0")
        self._q_unwrapped[:] = q0
        self._t0 = float(t0)
        self._t_last = self._t0 - self.dt
        self._k = 0
        self._kl = 0
        self._recover_until = -math.inf
        self._glitch_run = 0
        self._early_restarts = 0
        self._n_hist = 0
        self._initial = dict(initial)
        self._reset(q0, **initial)

    def update(
        self, q: Any, tau: Any, *, t: float | None = None, **measurements: Any
    ) -> ObserverStep:
        """Process one sample and return the estimates at its time.

        Args:
            q: measured joint positions q_k, shape (nv,) [rad].
            tau: commanded joint torque τ_k, shape (nv,) [N m], held until t_{k+1}.
            t: time of this sample [s]; ``None`` means t_0 + k·dt. With explicit times,
                gaps are integrated across or reset (:class:`FaultSettings`).
            **measurements: optional extra measurements an observer can use
                (``v``: measured joint velocity [rad/s]).

        Returns:
            The estimates at t_k.

        Raises:
            ObserverDivergedError: the state diverged; call :meth:`reset` to go on.
        """
        k = self._k
        if k < 0:
            raise_not_reset(type(self).__name__)
        # Fast path for the 1 kHz loop: float64 vectors of the right shape pass as they are.
        try:
            if type(q) is not np.ndarray or q.dtype != np.float64 or q.shape != self._shape:
                q = as_vector("q", q, self.nv)
            if type(tau) is not np.ndarray or tau.dtype != np.float64 or tau.shape != self._shape:
                tau = as_vector("tau", tau, self.nv)
        except NonFiniteError as exc:
            # Name the sample as well as the element.
            raise NonFiniteError(
                exc.name,
                (k, exc.index),
                exc.value,
                detail=f"sample {k} (joint column {exc.index})",
            ) from exc
        if self._continuous.size:
            c = self._continuous
            q = q.copy()
            last = self._q_unwrapped
            q[c] = last[c] + np.remainder(q[c] - last[c] + math.pi, 2.0 * math.pi) - math.pi
            if np.all(np.isfinite(q)):
                last[:] = q
        # A NaN or inf makes the sum of squares non-finite (with no floating-point warning);
        # an observer that screens inside its compiled step checks there instead.
        if not self._screens_inside and not math.isfinite(float(q @ q) + float(tau @ tau)):
            self._check_finite(k, q=q, tau=tau)
        v = None
        if measurements:
            v = measurements.pop("v", None)
            if measurements:
                check_keywords(f"{type(self).__name__}.update", measurements, ("t", "v"))
            if v is not None:
                self._refuse_velocity_if_unused()
                v = as_vector("v", v, self.nv)
                self._check_finite(k, v=v)
        if t is None:
            tk = self._t0 + k * self.dt
            gap = 1
        else:
            tk = float(t)
            if not math.isfinite(tk) or tk <= self._t_last:
                raise InvalidParameterError(
                    f"Sample {k}: time t = {t!r} s does not come after the previous sample's "
                    f"{self._t_last!r} s; timestamps must increase strictly."
                )
            gap = max(1, round((tk - self._t_last) / self.dt)) if k > 0 else 1
        faults = self._process(k, tk, gap, q, tau, v, self._v, self._tau, self._s)
        if t is not None:
            self._q_last[:] = q
            self._tau_last[:] = tau
        self._k = k + 1
        return ObserverStep(
            k, tk, self._v.copy(), self._tau.copy(), self._s.copy(), faults == 0, faults
        )

    def _process(
        self,
        k: int,
        tk: float,
        gap: int,
        q: FloatArray,
        tau: FloatArray,
        v: FloatArray | None,
        out_v: FloatArray,
        out_tau: FloatArray,
        out_s: FloatArray,
    ) -> int:
        """Run one sample through the fault rules and the observer; return its fault bits."""
        # Plain ints, not Fault members: IntFlag arithmetic costs microseconds per sample.
        self._index = k
        faults = 0
        try:
            if gap > 1:
                faults = self._bridge(tk, gap, q)
            kl = self._kl
            if (
                kl == 1
                and self._check_first
                and self._early_restarts < self.fault_settings.glitch_max_samples
                and float(np.max(np.abs(q - self._q_first) - self._first_max)) > 0.0
            ):
                # No second difference yet: q_0 or q_1 is a spike, or q jumped. Start again
                # from the newer sample, so that no estimate builds on the bad one; after
                # glitch_max_samples such restarts in a row the motion is taken as real.
                self._early_restarts += 1
                faults |= self._restart(q, tau, v, out_v, out_tau, out_s)
            else:
                if kl < 2:
                    if kl == 0:
                        self._q_first[:] = q
                    else:
                        self._early_restarts = 0
                if self._screens_inside:
                    faults |= self._step(k, kl == 0, q, tau, v, out_v, out_tau, out_s)
                else:
                    q_use, faults_in = self._screen(q, tau)
                    faults |= faults_in | self._step(
                        k, kl == 0, q_use, tau, v, out_v, out_tau, out_s
                    )
                self._kl = kl + 1
                if faults & _GLITCH:
                    self._glitch_run += 1
                    if self._glitch_run > self.fault_settings.glitch_max_samples:
                        # Too many in a row for a spike: the position really jumped.
                        faults = (faults & ~_GLITCH) | self._restart(
                            q, tau, v, out_v, out_tau, out_s
                        )
                elif self._glitch_run:
                    self._glitch_run = 0
        except ObserverDivergedError:
            self._k = -1  # the state is unusable until reset()
            raise
        if faults & _RESTARTED:
            self._recover_until = max(self._recover_until, tk + self._recovery(faults, gap))
        elif tk < self._recover_until:
            faults |= _RECOVERING
        self._t_last = tk
        return faults

    def _recovery(self, faults: int, gap: int) -> float:
        """How long estimates stay flagged RECOVERING after a RESET or a bridged GAP [s].

        After a reset, ``recovery_time``. After a gap of ``gap − 1`` missing samples that
        was integrated across, as many samples as were missing (at most
        ``recovery_time``): the bridge's error in q is second order in the gap and decays
        within a few samples, so one dropped sample costs two flagged samples (the GAP
        sample and one RECOVERING), not ``recovery_time``.
        """
        settings = self.fault_settings
        if faults & _RESET:
            return settings.recovery_time
        return min(settings.recovery_time, (gap - 1 + 0.5) * self.dt)

    def _bridge(self, tk: float, gap: int, q: FloatArray) -> int:
        """Integrate across ``gap − 1`` missing samples, or reset after a long gap."""
        if tk - self._t_last > self.fault_settings.max_gap:
            self._kl = 0
            self._n_hist = 0
            self._reset(q, **self._initial_for_restart())
            return int(Fault.RESET)
        # q linear between the samples, τ held: the best guess for what was not logged.
        buf = self._scratch
        q0 = self._q_last.copy()
        for j in range(1, gap):
            qj = q0 + (j / gap) * (q - q0)
            if not self._screens_inside:
                qj = self._screen(qj, self._tau_last)[0]
            self._step(self._index, self._kl == 0, qj, self._tau_last, None, buf[0], buf[1], buf[2])
            self._kl += 1
        return int(Fault.GAP)

    def _restart(
        self,
        q: FloatArray,
        tau: FloatArray,
        v: FloatArray | None,
        out_v: FloatArray,
        out_tau: FloatArray,
        out_s: FloatArray,
    ) -> int:
        """Re-initialise at the measured ``q`` and process it as a first sample."""
        self._kl = 0
        self._n_hist = 0
        self._glitch_run = 0
        self._reset(q, **self._initial_for_restart())
        if not self._screens_inside:
            self._screen(q, tau)
        self._q_first[:] = q
        faults = self._step(self._index, True, q, tau, v, out_v, out_tau, out_s)
        self._kl = 1
        return int(faults & ~Fault.GLITCH) | int(Fault.RESET)

    def _initial_state(
        self, q0: FloatArray, q0_hat: Any, v0_hat: Any, extra: dict[str, Any]
    ) -> tuple[FloatArray, FloatArray]:
        """Validate the usual initial state: x̂1(0) (default q0) and x̂2(0) (default 0)."""
        if extra:
            raise TypeError(f"reset() got unexpected keyword(s) {sorted(extra)}")
        x1 = q0 if q0_hat is None else as_vector("q0_hat", q0_hat, self.nv)
        x2 = np.zeros(self.nv) if v0_hat is None else as_vector("v0_hat", v0_hat, self.nv)
        return x1, x2

    def _check_initial(self, method: str, initial: dict[str, Any], own: tuple[str, ...]) -> None:
        """Refuse initial-state keywords ``_reset`` does not take, naming ``method``."""
        if not initial:
            return
        params = inspect.signature(self._reset).parameters.values()
        names = [p.name for p in params if p.kind is inspect.Parameter.KEYWORD_ONLY]
        check_keywords(f"{type(self).__name__}.{method}", initial, (*own, *names))

    def _initial_for_restart(self) -> dict[str, Any]:
        """Initial state for a fault-induced re-initialisation: the defaults."""
        return {}

    def _screen(self, q: FloatArray, tau: FloatArray) -> tuple[FloatArray, int]:
        """Flag saturation, reject a position spike; return (q to use, fault bits).

        The rules are :func:`ismo.observers.step.screen`, the ISMO's own screen.
        """
        q_use = self._q_screened
        faults = self._screen_fn(
            q,
            tau,
            self._q1,
            self._q2,
            self._inv_effort,
            float(self._n_hist),
            self._glitch,
            self._check_saturation,
            q_use,
        )
        self._q2[:] = self._q1
        self._q1[:] = q_use
        self._n_hist += 1
        return q_use, int(faults)

    def _finish(
        self,
        index: int,
        q: FloatArray,
        x2: Any,
        d_hat: Any,
        tau: FloatArray,
        out_velocity: FloatArray,
        out_tau_ext: FloatArray,
        out_acc: FloatArray,
        norm_x2: float | None = None,
    ) -> None:
        """The shared tail of a sliding-mode observer's step at sample ``index``.

        Checks ‖x̂2‖ [rad/s] against ``divergence_threshold``, writes x̂2 to
        ``out_velocity``, d̂_ext = M̂(q) d̂ (24) to ``out_tau_ext`` (one RNEA at zero
        velocity and gravity), and the model acceleration ABA(q, x̂2, τ − F̂(x̂2)) [rad/s²]
        for the next interval (τ_k held) to ``out_acc``.

        Raises:
            ObserverDivergedError: ‖x̂2‖ is not below the threshold; ``step`` is ``index``.
        """
        nx2 = math.sqrt(float(np.dot(x2, x2))) if norm_x2 is None else norm_x2
        if not nx2 < self.divergence_threshold:
            raise ObserverDivergedError(
                f"{self._label} diverged at sample {index}: ‖x̂2‖ = {nx2!r} rad/s exceeds "
                f"divergence_threshold = {self.divergence_threshold} rad/s. "
                f"{self._divergence_hint}",
                step=index,
            )
        out_velocity[:] = x2
        dyn = self._dyn
        dyn.mass_times(q, d_hat, out_tau_ext)
        dyn.forward_dynamics(q, out_velocity, tau, out_acc)

    def _refuse_velocity_if_unused(self) -> None:
        """Raise for a measured velocity given to an observer that works without one."""
        if not self.accepts_velocity:
            raise InvalidParameterError(
                f"The {self.name or type(self).__name__} observer does not use a measured "
                "velocity; call it without v."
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
        t: Any = None,
        t0: float = 0.0,
        **initial: Any,
    ) -> ObserverResult:
        """Run the observer over a whole log.

        Args:
            q: measured joint positions, shape (N, nv) [rad].
            tau: commanded joint torques, shape (N, nv) [N m].
            v: optional measured joint velocities, shape (N, nv) [rad/s], for observers
                that use them.
            t: optional sample times, shape (N,) [s], strictly increasing, with a median
                interval within 25 % of dt; gaps in them are handled by the rules of
                :class:`FaultSettings`. ``None`` means
                t_k = t0 + k·dt.
            t0: time of the first sample [s], when ``t`` is not given.
            **initial: observer-specific initial state, as for :meth:`reset`.

        Returns:
            The estimates at every sample, arrays of shape (N, nv).

        Raises:
            ShapeError: wrong shapes, or fewer than two samples.
            NonFiniteError: NaN or infinity in q, τ or v (names the sample and column).
            ImplausibleInputError: positions far outside the joint limits (degrees?),
                unless ``FaultSettings.check_units`` is off.
        """
        self._check_initial("estimate", initial, ("v", "t", "t0"))
        q = as_samples("q", q, self.nv, nq=self.robot.nq)
        tau = as_samples("tau", tau, self.nv)
        n = q.shape[0]
        if n < 2:
            raise ShapeError(
                "q",
                f"(N, {self.nv}) with N >= 2",
                q.shape,
                hint="A log needs at least two samples; for a single sample use "
                "reset(q0) and update(q0, tau0).",
            )
        if tau.shape[0] != n:
            raise ShapeError("tau", q.shape, tau.shape, hint="q and tau need one row per sample.")
        if self.fault_settings.check_units:
            check_samples_plausible(self.robot, q)
        if self._continuous.size:
            q[:, self._continuous] = np.unwrap(q[:, self._continuous], axis=0)
        vm = None
        if v is not None:
            self._refuse_velocity_if_unused()
            vm = as_samples("v", v, self.nv)
            if vm.shape[0] != n:
                raise ShapeError("v", q.shape, vm.shape, hint="v needs one row per sample.")
        if t is None:
            times = t0 + self.dt * np.arange(n)
            gaps = None
        else:
            times = self._check_times(t, n)
            self._check_interval(times)
            t0 = float(times[0])
            steps = np.rint(np.diff(times) / self.dt).astype(np.int64)
            gaps = np.concatenate(([1], np.maximum(steps, 1)))
        vel = np.empty((n, self.nv))
        text = np.empty((n, self.nv))
        sl = np.empty((n, self.nv))
        faults = np.zeros(n, dtype=np.uint8)
        self.reset(q[0], t0=t0, **initial)
        process = self._process
        for k in range(n):
            gap = 1 if gaps is None else int(gaps[k])
            if gap > 1:
                self._q_last[:] = q[k - 1]
                self._tau_last[:] = tau[k - 1]
            faults[k] = process(
                k,
                float(times[k]),
                gap,
                q[k],
                tau[k],
                None if vm is None else vm[k],
                vel[k],
                text[k],
                sl[k],
            )
            self._k = k + 1
        self._v[:] = vel[-1]
        self._tau[:] = text[-1]
        self._s[:] = sl[-1]
        return ObserverResult(
            t=times,
            velocity=vel,
            tau_ext=text,
            sliding=sl,
            valid=faults == 0,
            joint_names=tuple(self.robot.joint_names),
            observer=self.name or type(self).__name__,
            faults=faults,
        )

    def _check_interval(self, times: FloatArray) -> None:
        """Refuse sample times whose median interval disagrees with dt by more than 25 %."""
        med = float(np.median(np.diff(times)))
        if not abs(med - self.dt) <= T_DT_RTOL * self.dt:
            raise InvalidParameterError(
                f"The sample times t have a median interval of {med:.6g} s, but the observer "
                f"was built for dt = {self.dt:.6g} s; build it with the log's sample period, "
                "or give t in seconds."
            )

    @staticmethod
    def _check_times(t: Any, n: int) -> FloatArray:
        """Validate sample times: shape (N,), finite, strictly increasing."""
        times = np.array(t, dtype=np.float64)
        if times.shape != (n,):
            raise ShapeError("t", (n,), times.shape, hint="Give one time per sample.")
        bad = np.flatnonzero(~np.isfinite(times))
        if bad.size:
            raise NonFiniteError("t", int(bad[0]), float(times[bad[0]]))
        back = np.flatnonzero(np.diff(times) <= 0.0)
        if back.size:
            i = int(back[0]) + 1
            raise InvalidParameterError(
                f"Sample times must increase strictly, but t[{i}] = {times[i]!r} s comes "
                f"after t[{i - 1}] = {times[i - 1]!r} s; sort the log or drop repeated rows."
            )
        return times

    # -- to implement --------------------------------------------------------------------
    @abc.abstractmethod
    def _reset(self, q0: FloatArray, **initial: Any) -> None:
        """Reset internal state for a run whose first measurement is ``q0``."""

    @abc.abstractmethod
    def _step(
        self,
        index: int,
        first: bool,
        q: FloatArray,
        tau: FloatArray,
        v: FloatArray | None,
        out_velocity: FloatArray,
        out_tau_ext: FloatArray,
        out_sliding: FloatArray,
    ) -> int:
        """Process the sample at stream index ``index`` into the ``out_*`` rows.

        ``first`` marks the first sample after a (re)set. ``index`` counts the samples
        since :meth:`reset` (or the start of :meth:`estimate`), also across the
        re-initialisations the fault rules make; use it in messages and errors.

        Returns:
            :class:`Fault` bits the observer found itself (0 when clean).
        """


def raise_not_reset(cls_name: str) -> None:
    """Raise the error for :meth:`Observer.update` called before :meth:`Observer.reset`."""
    raise ObserverStateError(
        f"{cls_name}.update() needs reset(q0) first (never reset, or the state diverged); "
        "call reset(q0)."
    )
