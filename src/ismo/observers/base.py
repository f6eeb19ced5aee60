"""The abstract observer: input checks, the sample counter, the batch and streaming paths.

An observer is built once for a robot and a sample period, then either run on a whole
log with :meth:`Observer.estimate` or fed one sample at a time: :meth:`Observer.reset`,
then per sample :meth:`Observer.update` (q_k and τ_k together), or
:meth:`Observer.observe` (q_k, returns the estimate at k) followed by
:meth:`Observer.command` (τ_k, advances the interval) for a closed loop whose τ_k depends
on the estimate at k. All paths run the same per-sample code, so they give the same
numbers, validity flags included.

Sampling convention: sample k pairs the position q_k, measured at t_k = t_0 + k·dt, with
the torque τ_k, commanded at t_k and held until t_{k+1}. Estimate k uses q_0..q_k and
τ_0..τ_{k−1} only: it is ready before τ_k is needed.

Faults: :mod:`ismo.observers.faults` (the rules, run by :class:`Observer` through
:class:`~ismo.observers.faults.FaultStateMachine`); results: :mod:`ismo.observers.results`.
Both are re-exported here.
"""

from __future__ import annotations

import abc
import inspect
import math
from collections.abc import Callable, Hashable
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from ismo._timegrid import sample_ticks
from ismo._types import FloatArray
from ismo._validation import (
    as_samples,
    as_vector,
    check_increasing,
    check_keywords,
    check_median_interval,
    positive_scalar,
)
from ismo.errors import (
    InvalidParameterError,
    NonFiniteError,
    ObserverDivergedError,
    ObserverStateError,
    ShapeError,
)
from ismo.model.plausibility import check_positions_plausible, check_samples_plausible
from ismo.observers.faults import UNLIMITED_SPEED, Fault, FaultSettings, FaultStateMachine
from ismo.observers.results import ObserverResult, ObserverStep

if TYPE_CHECKING:
    from ismo.model.robot import Robot

__all__ = [
    "UNLIMITED_SPEED",
    "Fault",
    "FaultSettings",
    "Observer",
    "ObserverResult",
    "ObserverStep",
]


#: The float64 dtype (a singleton): the 1 kHz fast path compares it by identity.
_F64 = np.dtype(np.float64)
#: How often :meth:`Observer.estimate` calls its ``progress`` callback [samples].
PROGRESS_EVERY = 1000

#: Start-up envelopes by (class, dt, :meth:`Observer._startup_key`), shared by observers
#: built alike (read-only arrays); the oldest is dropped beyond _MAX_ENVELOPES.
_ENVELOPES: dict[Hashable, FloatArray] = {}
_MAX_ENVELOPES = 256


class Observer(FaultStateMachine, abc.ABC):
    """Abstract base of every velocity and external-torque observer.

    Subclasses implement :meth:`_reset`, :meth:`_observe` (q_k → the estimate at k) and
    :meth:`_command` (τ_k → the state for the next interval); this class validates input,
    keeps the sample counter, handles timestamps, gaps, position spikes and torque
    saturation (:class:`~ismo.observers.faults.FaultSettings`), and allocates results.

    Args:
        robot: the observer's model of the robot (it is not modified).
        dt: sample period [s].
        faults: fault handling; default :class:`FaultSettings()`.
    """

    #: Name under which :func:`ismo.make_observer` finds the observer.
    name: ClassVar[str] = ""
    #: Whether the observer uses a measured velocity ``v`` when one is given.
    accepts_velocity: ClassVar[bool] = False
    #: True when :meth:`_observe` screens q for spikes itself (the ISMO's update does).
    _screens_inside: bool = False
    #: True when :meth:`_observe` refuses a non-finite q_k itself before changing any state
    #: (the ISMO's update does), so that the steady stream skips a second test.
    _q_tested_inside: bool = False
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
                f"faults must be an ismo.FaultSettings, but got {type(faults).__name__}.",
                name="faults",
                value=faults,
            )
        self.fault_settings = faults
        # The observer's own dynamics workspace (own pinocchio Data; the model is only read).
        self._dyn = robot.dynamics()
        # Continuous joints may be logged wrapped to (−π, π]: unwrap them against the last
        # sample, so that a wrap is not taken for a 2π jump of the position.
        self._continuous = np.flatnonzero(np.asarray(robot.continuous, dtype=bool))
        self._unwraps = bool(self._continuous.size)
        self._q_unwrapped = np.zeros(self.nv)
        self._init_fault_state(robot)
        self._k = -1
        self._shape = (self.nv,)
        self._t0 = 0.0
        self._v = np.zeros(self.nv)
        self._tau = np.zeros(self.nv)
        self._s = np.zeros(self.nv)
        # Between observe() and command(): the time and fault bits of the open sample.
        self._open = False
        self._open_timed = False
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
            raise InvalidParameterError(
                f"t0 must be finite [s], but got {t0!r}.", name="t0", value=t0
            )
        if self.fault_settings.check_units:
            check_positions_plausible(self.robot, q0, name="q0")
        self._q_unwrapped[:] = q0
        self._t0 = float(t0)
        self._k = 0
        self._open = False
        self._clear_fault_state(self._t0)
        self._initial = dict(initial)
        self._reset(q0, **initial)

    def update(
        self, q: Any, tau: Any, *, t: float | None = None, **measurements: Any
    ) -> ObserverStep:
        """Process one sample and return the estimates at its time.

        The same as :meth:`observe` (q_k) then :meth:`command` (τ_k), with the same
        numbers; the returned fault bits also hold :meth:`command`'s.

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
            ObserverStateError: not reset, or :meth:`observe` is waiting for its
                :meth:`command`.
        """
        k = self._k
        if k < 0 or self._open:
            self._sample_index("update")  # raises
        v = None
        if measurements:
            v = measurements.pop("v", None)
            if measurements:
                check_keywords(f"{type(self).__name__}.update", measurements, ("t", "v"))
            v = self._checked_v(v, k)
        q = self._checked_q(q, k, t is not None)
        tau, saturated = self._checked_tau(tau, k)
        if t is None:
            tk, gap = self._t0 + k * self.dt, 1
        else:
            tk, gap = self._time(t, k)
        faults = self._observe_sample(k, tk, gap, q, v, self._v, self._tau, self._s)
        if saturated & Fault.SATURATION:  # its effect lasts beyond this sample
            self._note_saturation(tk, self._q_effect, tau)
        self._command(tau)
        faults |= saturated
        if t is not None:  # what a gap before the next sample bridges from
            self._q_last[:] = q
            self._tau_last[:] = tau
        self._k = k + 1
        return ObserverStep(k, tk, self._v.copy(), self._tau.copy(), self._s.copy(), faults)

    def observe(self, q: Any, *, t: float | None = None, v: Any = None) -> ObserverStep:
        """Process the position q_k and return the estimates at t_k, before τ_k is known.

        For a closed loop: ``est = obs.observe(q_k)``, compute τ_k from ``est``, then
        ``obs.command(τ_k)``. Estimate k needs τ_0..τ_{k−1} only, so it has no
        one-sample delay. The pair gives the same numbers as :meth:`update`.

        Args:
            q: measured joint positions q_k, shape (nv,) [rad].
            t: time of this sample [s]; ``None`` means t_0 + k·dt.
            v: measured joint velocity [rad/s], for observers that use it.

        Returns:
            The estimates at t_k; their fault bits lack the saturation flag of τ_k, which
            :meth:`command` returns.

        Raises:
            ObserverStateError: not reset, or the previous :meth:`observe` has had no
                :meth:`command` yet.
            ObserverDivergedError: the state diverged; call :meth:`reset` to go on.
        """
        k = self._sample_index("observe")
        q = self._checked_q(q, k, t is not None)
        v = self._checked_v(v, k)
        tk, gap = self._time(t, k)
        faults = self._observe_sample(k, tk, gap, q, v, self._v, self._tau, self._s)
        self._open = True
        self._open_timed = t is not None
        if t is not None:  # what a gap before the next sample bridges from
            self._q_last[:] = q
        return ObserverStep(k, tk, self._v.copy(), self._tau.copy(), self._s.copy(), faults)

    def command(self, tau: Any) -> int:
        """Give the torque τ_k commanded at t_k (held until t_{k+1}) and close sample k.

        Args:
            tau: commanded joint torque τ_k, shape (nv,) [N m].

        Returns:
            The :class:`Fault` bits of τ_k (``Fault.SATURATION`` or 0); :meth:`update`
            adds them to the sample's bits.

        Raises:
            ObserverStateError: no :meth:`observe` is waiting for its command.
        """
        k = self._k
        if k < 0:
            raise_not_reset(type(self).__name__, "command")
        if not self._open:
            raise ObserverStateError(
                f"{type(self).__name__}.command() closes the sample that observe(q) opened; "
                f"call observe(q) for sample {k} first."
            )
        tau, faults = self._checked_tau(tau, k)
        if faults & Fault.SATURATION:  # its effect lasts beyond this sample
            self._note_saturation(self._t_last, self._q_effect, tau)
        self._command(tau)
        if self._open_timed:
            self._tau_last[:] = tau
        self._open = False
        self._k = k + 1
        return faults

    def _sample_index(self, method: str) -> int:
        """The index of the next sample; refuse it before reset() or with one open."""
        k = self._k
        if k < 0:
            raise_not_reset(type(self).__name__, method)
        if self._open:
            raise ObserverStateError(
                f"{type(self).__name__}.{method}(): sample {k} was observed but has no "
                "command yet; call command(tau) first."
            )
        return k

    def _checked_q(self, q: Any, k: int, timed: bool) -> FloatArray:
        """q_k as a finite float64 vector, continuous joints unwrapped.

        ``timed``: the sample has an explicit time, so a gap may be bridged from q_k.
        """
        # Fast path for the 1 kHz loop: float64 vectors of the right shape pass as they are.
        try:
            if type(q) is not np.ndarray or q.dtype is not _F64 or q.shape != self._shape:
                q = as_vector("q", q, self.nv)
        except NonFiniteError as exc:
            raise _at_sample(exc, k) from exc
        # The ISMO's compiled sample tests q_k first itself. Elsewhere, and wherever the
        # fault rules (first samples, gap bridges) or the unwrapping read q before the
        # sample, it is tested here.
        inside = self._q_tested_inside and self._kl >= 2 and not (timed or self._unwraps)
        if not inside and not self._finite_fn(q):
            self._check_finite(k, q=q)
        if self._unwraps:
            c = self._continuous
            q = q.copy()
            last = self._q_unwrapped
            q[c] = last[c] + np.remainder(q[c] - last[c] + math.pi, 2.0 * math.pi) - math.pi
            last[:] = q
        return q

    def _checked_tau(self, tau: Any, k: int) -> tuple[FloatArray, int]:
        """(τ_k as a finite float64 vector, its ``Fault.SATURATION`` bit or 0)."""
        try:
            if type(tau) is not np.ndarray or tau.dtype is not _F64 or tau.shape != self._shape:
                tau = as_vector("tau", tau, self.nv)
        except NonFiniteError as exc:
            raise _at_sample(exc, k) from exc
        faults = self._saturation_fn(tau, self._inv_saturation)
        if faults < 0:  # step.NOT_FINITE
            self._check_finite(k, tau=tau)
        return tau, faults

    def _checked_v(self, v: Any, k: int) -> FloatArray | None:
        """A measured velocity, refused by observers that do not use one."""
        if v is None:
            return None
        self._refuse_velocity_if_unused()
        v = as_vector("v", v, self.nv)
        self._check_finite(k, v=v)
        return v

    def _time(self, t: float | None, k: int) -> tuple[float, int]:
        """(t_k [s], samples since the last one) from an explicit time or the grid."""
        if t is None:
            return self._t0 + k * self.dt, 1
        tk = float(t)
        if not math.isfinite(tk) or tk <= self._t_last:
            raise InvalidParameterError(
                f"Sample {k}: time t = {t!r} s does not come after the previous sample's "
                f"{self._t_last!r} s; timestamps must increase strictly.",
                name="t",
                value=t,
            )
        gap = max(1, round((tk - self._t_last) / self.dt)) if k > 0 else 1
        return tk, gap

    def _finish(
        self,
        index: int,
        q: FloatArray,
        x2: Any,
        d_hat: Any,
        out_velocity: FloatArray,
        out_tau_ext: FloatArray,
        norm_x2: float | None = None,
    ) -> None:
        """The shared tail of an observer's :meth:`_observe` at sample ``index``.

        Checks ‖x̂2‖ [rad/s] against ``divergence_threshold``, then writes x̂2 to
        ``out_velocity`` and d̂_ext = M̂(q) d̂ (24) to ``out_tau_ext`` (one RNEA at zero
        velocity and gravity on the dynamics workspace). The model acceleration for the
        next interval is the observer's :meth:`_command`: one ABA once τ_k is known.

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
        if out_velocity is not x2:  # the ISMO's update writes x̂2 in place
            out_velocity[:] = x2
        self._dyn.mass_times(q, d_hat, out_tau_ext)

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

    def _refuse_velocity_if_unused(self) -> None:
        """Raise for a measured velocity given to an observer that works without one."""
        if not self.accepts_velocity:
            raise InvalidParameterError(
                f"The {self.name or type(self).__name__} observer does not use a measured "
                "velocity; call it without v.",
                name="v",
                value=None,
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
        progress: Callable[[int], object] | None = None,
        **initial: Any,
    ) -> ObserverResult:
        """Run the observer over a whole log.

        Args:
            q: measured joint positions, shape (N, nv) [rad].
            tau: commanded joint torques, shape (N, nv) [N m].
            v: optional measured joint velocities, shape (N, nv) [rad/s], for observers
                that use them.
            t: optional sample times, shape (N,) [s], strictly increasing, with a median
                interval within a factor 4 of dt; each sample is integrated over its own
                interval, and gaps are handled by the rules of :class:`FaultSettings`.
                ``None`` means t_k = t0 + k·dt.
            t0: time of the first sample [s], when ``t`` is not given.
            progress: called with the number of samples processed so far, every
                :data:`PROGRESS_EVERY` samples and once at the end (for a progress bar);
                it must not touch the observer.
            **initial: observer-specific initial state, as for :meth:`reset`.

        Returns:
            The estimates at every sample, arrays of shape (N, nv).

        Raises:
            ShapeError: wrong shapes, or fewer than two samples.
            NonFiniteError: NaN or infinity in q, τ or v (names the sample and column).
            ImplausibleInputError: positions far outside the joint limits (degrees?),
                unless ``FaultSettings.check_units`` is off.
        """
        self._check_initial("estimate", initial, ("v", "t", "t0", "progress"))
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
            clock = times
        else:
            times = self._check_times(t, n)
            self._check_interval(times)
            t0 = float(times[0])
            # Jitter up to half a tick is jitter, not a gap (ismo._timegrid.sample_ticks).
            gaps = np.concatenate(([1], sample_ticks(times, self.dt)))
            clock = _clock(q, times, gaps, self.dt)
        vel = np.empty((n, self.nv))
        text = np.empty((n, self.nv))
        sl = np.empty((n, self.nv))
        faults = np.zeros(n, dtype=np.uint8)
        self.reset(q[0], t0=t0, **initial)
        observe = self._observe_sample
        command = self._command_sample
        report = PROGRESS_EVERY if progress is not None else n
        for k in range(n):
            if k == report:
                progress(k)  # type: ignore[misc]
                report += PROGRESS_EVERY
            gap = 1 if gaps is None else int(gaps[k])
            if gap > 1:
                self._q_last[:] = q[k - 1]
                self._tau_last[:] = tau[k - 1]
            faults[k] = observe(
                k,
                float(clock[k]),
                gap,
                q[k],
                None if vm is None else vm[k],
                vel[k],
                text[k],
                sl[k],
            ) | command(tau[k])
            self._k = k + 1
        self._v[:] = vel[-1]
        self._tau[:] = text[-1]
        self._s[:] = sl[-1]
        if progress is not None:
            progress(n)
        return ObserverResult(
            t=times,
            velocity=vel,
            tau_ext=text,
            sliding=sl,
            joint_names=tuple(self.robot.joint_names),
            observer=self.name or type(self).__name__,
            faults=faults,
        )

    def _check_interval(self, times: FloatArray) -> None:
        """Refuse sample times whose median interval is not within a factor 4 of dt."""
        check_median_interval(times, self.dt, "the observer")

    @staticmethod
    def _check_times(t: Any, n: int) -> FloatArray:
        """Validate sample times: shape (N,), finite, strictly increasing."""
        times = np.array(t, dtype=np.float64)
        if times.shape != (n,):
            raise ShapeError("t", (n,), times.shape, hint="Give one time per sample.")
        bad = np.flatnonzero(~np.isfinite(times))
        if bad.size:
            raise NonFiniteError("t", int(bad[0]), float(times[bad[0]]))
        check_increasing(times, "sort the log or drop repeated rows.")
        return times

    # -- the start-up rule (FaultSettings.startup_tolerance) ------------------------------
    def _joint_copies(self, joint: Robot, faults: FaultSettings) -> list[Observer]:
        """One-joint versions of this observer, for the start-up envelope.

        :func:`~ismo.observers.bandwidth.startup_envelope` runs them. One per distinct set
        of joint gains, each built for ``joint`` with ``faults`` and
        the bandwidth this observer resolved (no new calibration). An observer without
        them returns ``[]``: its start-up is then flagged for its first sample only.
        """
        return []

    def _startup_envelope(self) -> FloatArray:
        """G of the start-up rule with its margin, from this observer's one-joint versions."""
        from ismo.observers.bandwidth import STARTUP_MARGIN, calibration_joint, startup_envelope

        key = self._startup_key()
        if key is not None:
            key = (type(self).__qualname__, self.dt, key)
            cached = _ENVELOPES.get(key)
            if cached is not None:
                return cached
        quiet = FaultSettings(startup_tolerance=None, check_units=False)
        env = STARTUP_MARGIN * startup_envelope(self._joint_copies(calibration_joint(), quiet))
        env.flags.writeable = False
        if key is not None:
            if len(_ENVELOPES) >= _MAX_ENVELOPES:
                _ENVELOPES.pop(next(iter(_ENVELOPES)))
            _ENVELOPES[key] = env
        return env

    def _startup_key(self) -> Hashable | None:
        """What decides :meth:`_joint_copies` besides the class and dt (hashable).

        Observers built alike then share one start-up envelope; ``None``: not shared.
        """
        return None

    def _mass_norm(self, q: FloatArray) -> float:
        """‖M(q)‖₂, the largest eigenvalue of the model's mass matrix [kg m² or kg]."""
        return float(np.linalg.eigvalsh(self._dyn.mass_matrix(q))[-1])

    # -- to implement --------------------------------------------------------------------
    @abc.abstractmethod
    def _reset(self, q0: FloatArray, **initial: Any) -> None:
        """Reset internal state for a run whose first measurement is ``q0``."""

    @abc.abstractmethod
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
        """Process the position of the sample at stream index ``index``.

        Advances the state from t_{k−1} to t_k with the τ_{k−1} given to the last
        :meth:`_command`, and writes the estimates at t_k into the ``out_*`` rows.
        ``first`` marks the first sample after a (re)set (no interval to advance).
        ``index`` counts the samples since :meth:`reset` (or the start of
        :meth:`estimate`), also across the re-initialisations the fault rules make; use
        it in messages and errors.

        Returns:
            :class:`Fault` bits the observer found itself (0 when clean).
        """

    @abc.abstractmethod
    def _command(self, tau: FloatArray) -> None:
        """Take τ_k, held until t_{k+1}: prepare the next :meth:`_observe` interval."""


#: The grid explains the positions better than the stamps when its roughness is below this
#: share of theirs [-] (:func:`_clock`).
GRID_CLOCK_SHARE = 0.5


def _clock(q: FloatArray, times: FloatArray, ticks: Any, dt: float) -> FloatArray:
    """The times to integrate on: the log's stamps, or the tick grid where it fits better.

    A logger's stamps may jitter around the robot's tick (positions sampled on the tick,
    stamped late), or the intervals may really be uneven (a UR's 10 and 12 ms): the stamps
    alone cannot tell. The positions can: the finite-difference velocity Δq/Δt is smooth on
    the clock the positions were sampled on. Its roughness, Σ_j median |Δ(Δq_j/Δt)|, is
    taken on the stamps and on the grid t_0 + dt·(ticks counted so far); the grid is used
    when its roughness is below ``GRID_CLOCK_SHARE`` of the stamps' (docs/theory.md, "Low
    sample rates and uneven intervals"). A log at rest, or a uniform one, keeps its stamps.
    """
    if times.shape[0] < 4:
        return times
    grid = times[0] + dt * np.concatenate(([0.0], np.cumsum(np.asarray(ticks[1:], float))))
    if np.array_equal(grid, times):
        return times
    dq = np.diff(q, axis=0)

    def roughness(t: FloatArray) -> float:
        v = dq / np.diff(t)[:, None]
        return float(np.sum(np.median(np.abs(np.diff(v, axis=0)), axis=0)))

    stamps, fitted = roughness(times), roughness(grid)
    return grid if fitted < GRID_CLOCK_SHARE * stamps else times


def _at_sample(exc: NonFiniteError, k: int) -> NonFiniteError:
    """The same NonFiniteError, naming the sample as well as the element."""
    return NonFiniteError(
        exc.name, (k, exc.index), exc.value, detail=f"sample {k} (joint column {exc.index})"
    )


def raise_not_reset(cls_name: str, method: str = "update") -> None:
    """Raise the error for a sample given to an observer before :meth:`Observer.reset`."""
    raise ObserverStateError(
        f"{cls_name}.{method}() needs reset(q0) first (never reset, or the state diverged); "
        "call reset(q0)."
    )
