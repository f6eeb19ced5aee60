"""Fault handling shared by every observer: the fault bits, their settings, and the rules.

Every estimate carries fault bits (:class:`Fault`) and a validity flag,
``valid = (faults == 0)`` (docs/reliability.md). Gaps in explicit timestamps are
integrated across or reset, isolated position spikes are rejected, saturated torque
commands are flagged. :class:`FaultStateMachine` runs these rules on every sample, around
the observer's own ``_observe``/``_command``; :class:`~ismo.observers.base.Observer`
inherits it. The spike and saturation tests themselves are
:func:`ismo.observers.step.screen` and :func:`ismo.observers.step.saturation`, the same
functions the ISMO's compiled update runs.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ismo._types import FloatArray
from ismo._validation import nonnegative_scalar, positive_scalar, whole_number
from ismo.errors import InvalidParameterError, ObserverDivergedError
from ismo.observers import step as _step

if TYPE_CHECKING:
    from ismo.model.robot import Robot

__all__ = [
    "GAP_FLAG_TICKS",
    "SPIKE_FACTOR",
    "SPIKE_NOISE_SAMPLES",
    "UNLIMITED_SPEED",
    "Fault",
    "FaultSettings",
    "FaultStateMachine",
    "effect_samples",
    "spike_step",
]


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
    #: The estimate is still settling: from a (re)set until the start-up transient has
    #: decayed below ``startup_tolerance`` (and for at least ``recovery_time`` after a
    #: RESET), or for as many samples as were missing after a GAP.
    RECOVERING = 16
    #: The disturbance left the observer's design set: its injection saturated for longer
    #: than a set time (ISMO: ``ismo.observers.ismo.OUT_OF_BOUNDS_TIME``).
    OUT_OF_BOUNDS = 32


_GLITCH = int(Fault.GLITCH)
_SATURATION = int(Fault.SATURATION)
_RECOVERING = int(Fault.RECOVERING)
_RESTARTED = int(Fault.GAP | Fault.RESET)
_RESET = int(Fault.RESET)
#: Intervals of up to this many ticks are integrated without a flag; a longer one (up to
#: ``FaultSettings.max_gap``) is flagged ``Fault.GAP`` [-].
GAP_FLAG_TICKS = 3
#: Relative difference from dt below which an interval counts as dt itself [-].
_SAME_INTERVAL = 1e-9
#: Speed assumed for the first-difference test of a joint without a velocity limit
#: [rad/s or m/s] (:class:`FaultSettings`).
UNLIMITED_SPEED = 20.0
#: The noise-scaled spike test: a third difference of q beyond this many times the
#: joint's running mean |third difference| is a candidate spike [-]
#: (:meth:`FaultStateMachine._spike_test`). For Gaussian noise the mean |x| is 0.8 σ, so
#: 8 is 6.4 σ: one false candidate in ~10⁹ samples per joint.
SPIKE_FACTOR = 8.0
#: Samples over which the running mean |third difference| of q is averaged [-].
SPIKE_NOISE_SAMPLES = 100
#: Samples after a (re)set that only learn the noise level, without testing [-].
SPIKE_LEARN_SAMPLES = 8
#: The error of a one-sample position spike a at its own sample, bounded like a velocity
#: error of a/(dt·this) under the start-up envelope [-]. Measured on the paper arm (ISMO,
#: Table V): a 10 µrad spike gives 0.46 N m at its sample, the envelope bound with a/dt
#: 8.4 N m, 18 times more; 10 keeps a margin of 1.8.
CANDIDATE_BOUND_RATIO = 10.0
#: Tolerance of the effect windows when the start-up rule is off [N m].
EFFECT_TOLERANCE = 1e-2


def effect_samples(envelope: FloatArray, size: float, tolerance: float) -> int:
    """Samples for which an effect of ``size`` stays above ``tolerance`` under ``envelope``.

    Args:
        envelope: G, the observer's start-up envelope per sample, non-increasing
            [N m per (rad/s) per kg m²] (:func:`ismo.observers.bandwidth.startup_envelope`).
        size: ‖M‖₂ · Δv, the size of the disturbance of the state [N m per unit G].
        tolerance: the error still accepted on a valid sample [N m].

    Returns:
        The first sample index i with size · G_i ≤ tolerance (the window's length), or
        the envelope's length when it never falls that far.
    """
    above = np.flatnonzero(size * np.asarray(envelope) > tolerance)
    return int(above[-1]) + 1 if above.size else 0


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
        startup_tolerance: the start-up rule [N m or N]: after every (re)set, including
            the first :meth:`Observer.reset`, estimates are flagged ``RECOVERING`` until
            the bound of the start-up transient, ‖M(q_0)‖₂ · Δv · G(t − t_0), has fallen
            below this, where Δv [rad/s] is the largest initial velocity error seen so
            far and G the observer's own start-up envelope
            (:func:`ismo.observers.bandwidth.startup_envelope`; docs/reliability.md,
            "The start-up transient"). A detector fed only valid samples then does not
            fire on the transient of an observer started on a moving arm. ``None`` turns
            the rule off.
    """

    max_gap: float = 0.05
    recovery_time: float = 0.05
    glitch_threshold: float | None = 1e-2
    glitch_max_samples: int = 3
    flag_saturation: bool = True
    check_units: bool = True
    startup_tolerance: float | None = 1e-2

    def __post_init__(self) -> None:
        """Validate every field."""
        positive_scalar("max_gap", self.max_gap)
        nonnegative_scalar("recovery_time", self.recovery_time, unit="[s]")
        if self.glitch_threshold is not None:
            positive_scalar("glitch_threshold", self.glitch_threshold)
        object.__setattr__(
            self,
            "glitch_max_samples",
            whole_number("glitch_max_samples", self.glitch_max_samples, minimum=0),
        )
        if self.startup_tolerance is not None:
            positive_scalar("startup_tolerance", self.startup_tolerance)
        for name in ("flag_saturation", "check_units"):
            if not isinstance(getattr(self, name), bool):
                raise InvalidParameterError(
                    f"{name} must be True or False, but got {getattr(self, name)!r}.",
                    name=name,
                    value=getattr(self, name),
                )


def spike_step(q: Any, h1: Any, h2: Any, r: Any, noise: Any, floor: Any, state: Any) -> int:
    """One sample of the noise-scaled spike test (docs/reliability.md, "Spikes").

    The third difference e_k = Δ³q_k is the innovation of a constant-acceleration
    prediction: white noise of σ gives abs(e) ≈ 3.6 σ, smooth motion dt³·|d³q/dt³|. Per joint
    a running mean of abs(e) over :data:`SPIKE_NOISE_SAMPLES` samples scales the test, which
    therefore follows the sensor's noise (and the motion's own jerk). A sample with
    abs(e) > :data:`SPIKE_FACTOR` × that mean, and above 4 × the joint's resolution (the
    smallest non-zero abs(e) seen: an encoder's quantum, whose toggling gives abs(e) ≤ 3 quanta),
    is a candidate. On the next sample a spike (or a
    position step) shows as e_{k+1} of the opposite sign and at least 1.5 times as large
    (a spike a gives a, −3a; a step a, −2a), while a real change of the acceleration (a
    contact) gives e_{k+1} ≈ 0: only then is it confirmed. The four samples whose e a
    spike enters are kept out of the running mean; an unconfirmed candidate lifts the
    joint's mean, and every joint's to its next abs(e), at once (a new level of the motion's
    jerk).

    Args:
        q: q_k [rad or m], shape (nv,).
        h1: q_{k−1}, updated in place.
        h2: q_{k−2}, updated in place.
        r: the previous second difference, updated in place.
        noise: running mean abs(e) per joint, updated in place.
        floor: smallest non-zero abs(e) per joint so far (inf before), updated in place.
        state: [samples seen since the differences (re)started, samples held out,
            candidate joint or −1, the candidate's e, the confirmed spike's e, 1 once the
            noise level is learned (after a bridged gap the differences start again but
            the level is kept)], updated in place.

    Returns:
        0: nothing; 1: a candidate at this sample; 2: the previous sample's candidate is
        confirmed (its e in ``state[4]``); 3: confirmed, and a new candidate here.
    """
    n = int(state[0])
    code = 0
    nv = len(q)
    if n >= 2:
        if n >= 3:
            cand = int(state[2])
            if cand >= 0:
                e0 = state[3]
                ej = q[cand] - 2.0 * h1[cand] + h2[cand] - r[cand]
                state[2] = -1.0
                if ej * e0 < 0.0 and abs(ej) >= 1.5 * abs(e0):
                    state[4] = e0
                    code = 2
                else:
                    # not a spike: the motion's own jerk changed (a contact, a pulse). Take
                    # the new level at once, so that it is not flagged again and again.
                    state[1] = 0.0
                    if noise[cand] < abs(e0):
                        noise[cand] = abs(e0)
                    for i in range(nv):  # every joint's jerk changes with the dynamics
                        lift = abs(q[i] - 2.0 * h1[i] + h2[i] - r[i])
                        if noise[i] < lift:
                            noise[i] = lift
            hold = int(state[1])
            best = 0.0
            jbest = -1
            if (n >= SPIKE_LEARN_SAMPLES or state[5] > 0.0) and hold == 0:
                for i in range(nv):
                    e = q[i] - 2.0 * h1[i] + h2[i] - r[i]
                    res = floor[i] if floor[i] < math.inf else 0.0
                    over = abs(e) - (SPIKE_FACTOR * noise[i] + 4.0 * res)
                    if over > best:
                        best = over
                        jbest = i
                if jbest >= 0:
                    state[2] = float(jbest)
                    state[3] = q[jbest] - 2.0 * h1[jbest] + h2[jbest] - r[jbest]
                    state[1] = 4.0
                    hold = 4
                    code = 3 if code == 2 else 1
            for i in range(nv):  # the resolution: the smallest non-zero |e| so far
                d = abs(q[i] - 2.0 * h1[i] + h2[i] - r[i])
                # Above the float rounding of the numbers themselves (a log of decimals:
                # 1e-4 rad steps difference to 1e-17, which is no resolution).
                qi = abs(q[i])
                if d > 1e-9 * (qi if qi > 1.0 else 1.0) and d < floor[i]:
                    floor[i] = d
            if n >= SPIKE_LEARN_SAMPLES:
                state[5] = 1.0
            if hold > 0:
                state[1] = float(hold - 1)
            else:
                m = n - 2 if state[5] == 0.0 else SPIKE_NOISE_SAMPLES
                w = 1.0 / (m if m < SPIKE_NOISE_SAMPLES else SPIKE_NOISE_SAMPLES)
                for i in range(nv):
                    e = q[i] - 2.0 * h1[i] + h2[i] - r[i]
                    noise[i] += w * (abs(e) - noise[i])
        for i in range(nv):
            r[i] = q[i] - 2.0 * h1[i] + h2[i]
    for i in range(nv):
        h2[i] = h1[i]
        h1[i] = q[i]
    state[0] = float(n + 1)
    return code


_SPIKE_FN: list[Any] = []
#: Non-empty while an observer builds its start-up envelope (which runs observers).
_BUILDING_ENVELOPE: list[bool] = []


def _compiled_spike_step() -> Any:
    """:func:`spike_step`, compiled by numba when it is installed (once per process)."""
    if not _SPIKE_FN:
        fn: Any = spike_step
        if _step.have_numba():
            try:
                import numba

                fn = numba.njit(cache=True, nogil=True)(spike_step)
            except Exception:  # pragma: no cover - numba present but unusable
                fn = spike_step
        _SPIKE_FN.append(fn)
    return _SPIKE_FN[0]


class FaultStateMachine:
    """The fault rules of :class:`FaultSettings`, run on every sample (a mixin).

    The class using it provides ``nv``, ``dt``, ``fault_settings``, ``_screens_inside``
    (True when its ``_observe`` screens q for spikes itself), ``_reset(q, **initial)``,
    ``_observe(index, first, q, v, out_velocity, out_tau_ext, out_sliding) -> faults``,
    ``_command(tau)``, ``_initial_for_restart()`` and, for the start-up rule,
    ``_startup_envelope() -> G`` and ``_mass_norm(q) -> ‖M(q)‖₂``, and calls
    :meth:`_init_fault_state` once and :meth:`_clear_fault_state` on every reset.
    """

    nv: int
    dt: float
    fault_settings: FaultSettings
    _screens_inside: bool
    _k: int
    _dyn: Any

    def _init_fault_state(self, robot: Robot) -> None:
        """Precompute the limits the rules use and allocate their buffers."""
        faults = self.fault_settings
        lim = np.asarray(robot.effort_limits, dtype=float)
        usable = np.isfinite(lim) & (lim > 0.0)
        # 1/limit, 0 where a joint has no limit: |τ|·inv ≥ 1 means saturated.
        self._inv_effort = np.where(usable, 1.0 / np.where(usable, lim, 1.0), 0.0)
        # What the saturation test multiplies |τ| by: zeros when it is off (the same call
        # then only tests that τ is finite).
        check = bool(faults.flag_saturation and usable.any())
        self._inv_saturation = self._inv_effort if check else np.zeros(self.nv)
        self._glitch = (
            math.inf if faults.glitch_threshold is None else float(faults.glitch_threshold)
        )
        # Bound of |q_1 − q_0| for the second sample after a (re)set, which has no second
        # difference to test: the spike threshold plus twice the joint's speed limit.
        vlim = np.asarray(robot.velocity_limits, dtype=float)
        speed = np.where(np.isfinite(vlim) & (vlim > 0.0), vlim, UNLIMITED_SPEED)
        self._first_max = self._glitch + 2.0 * self.dt * speed
        self._check_first = faults.glitch_threshold is not None
        n = self.nv
        self._q_first = np.zeros(n)
        self._q_screened = np.zeros(n)
        self._q1 = np.zeros(n)
        self._q2 = np.zeros(n)
        self._q_last = np.zeros(n)
        self._q_effect = self._q_last
        self._tau_last = np.zeros(n)
        self._scratch = np.zeros((3, n))
        # The screen, compiled when numba is installed (the same source either way).
        fns = _step.compiled() if _step.have_numba() else vars(_step)
        self._screen_fn = fns["screen"]
        self._saturation_fn = fns["saturation"]
        self._finite_fn = fns["finite"]
        #: The interval [s] the observer's coefficients were last set for (its own dt
        #: when built).
        self._interval_used = self.dt
        self._envelope: FloatArray | None = None  # G of the start-up rule, built when needed
        self._settle_q = np.zeros(n)  # the last sample's q in the start-up window
        self._settle_v0 = np.zeros(n)  # x̂2 at the (re)set
        self._settle_m = 0.0  # ‖M(q_0)‖₂
        self._settle_dv = 0.0  # Δv so far
        # The noise-scaled spike test and the effect windows (saturation, spikes).
        self._inv_effort_or_zero = self._inv_effort
        self._effort = np.where(usable, lim, 0.0)
        self._sp_h1 = np.zeros(n)  # q_{k−1}, q_{k−2} and the second difference r_{k−1}
        self._sp_h2 = np.zeros(n)
        self._sp_r = np.zeros(n)
        self._sp_noise = np.zeros(n)  # running mean |third difference| [rad or m]
        self._sp_floor = np.full(n, np.inf)  # resolution: smallest non-zero |Δ³q| seen
        # [samples seen, samples held out, candidate joint or -1, its e, the confirmed e,
        #  1 once the noise level is learned]
        self._sp_state = np.zeros(6)
        self._sp_t = 0.0
        self._sp_test = faults.glitch_threshold is not None
        self._spike_fn = _compiled_spike_step()
        self._clear_fault_state(0.0)

    def _clear_fault_state(self, t0: float) -> None:
        """Forget the history: the next sample is the first of a run starting at ``t0``."""
        self._t_last = t0 - self.dt
        self._kl = 0
        self._recover_until = -math.inf
        self._glitch_run = 0
        self._early_restarts = 0
        self._n_hist = 0
        self._arm_startup()
        self._clear_effects()

    # -- effect windows: a screened sample invalidates what its effect lasts for ----------
    def _clear_effects(self) -> None:
        self._effect_until = -math.inf
        self._sp_state[:] = (0.0, 0.0, -1.0, 0.0, 0.0, 0.0)
        self._sp_noise[:] = 0.0
        self._sp_floor[:] = np.inf

    def _arm_effect(self, tk: float, q: FloatArray, dv: float) -> None:
        """Flag RECOVERING from t_k while an error Δv = ``dv`` [rad/s] of the state lasts.

        The window is measured, not a fixed count: it lasts while ‖M(q)‖₂ · Δv · G(t − t_k)
        exceeds the start-up tolerance, G being the observer's own start-up envelope (the
        decay of its response to a unit velocity error, with its margin), so a larger
        disturbance, or a slower observer, gets a longer window.
        """
        n = self._effect_length(q, dv)
        if n > 0:
            self._effect_until = max(self._effect_until, tk + (n + 0.5) * self.dt)

    def _effect_length(self, q: FloatArray, dv: float) -> int:
        """Samples for which a velocity error ``dv`` [rad/s] of the state exceeds the tolerance.

        ‖M(q)‖₂ · Δv · G_i > tolerance (:func:`effect_samples`); 0 inside the start-up
        envelope's own calibration run, which has no windows.
        """
        if not dv > 0.0:
            return 0
        if self._envelope is None:
            if _BUILDING_ENVELOPE:  # the envelope's own calibration run: no windows there
                return 0
            _BUILDING_ENVELOPE.append(True)
            try:
                self._envelope = self._startup_envelope()
            finally:
                _BUILDING_ENVELOPE.pop()
        tol = self.fault_settings.startup_tolerance or EFFECT_TOLERANCE
        size = self._mass_norm(q) * dv if math.isfinite(dv) else math.inf
        if not math.isfinite(size):
            return len(self._envelope)
        return effect_samples(self._envelope, size, tol)

    def _note_saturation(self, tk: float, q: FloatArray, tau: FloatArray) -> None:
        """A saturated τ_k: its effect on the state lasts for the window of :meth:`_arm_effect`.

        The applied torque is unknown (anywhere within the effort limit), so the observer's
        τ may be wrong by up to |τ_i| + limit_i on each saturated joint for one sample: a
        velocity error of Δv = dt · ‖Δτ‖ / λ_min(M(q)).
        """
        over = np.abs(tau) * self._inv_effort_or_zero >= 1.0
        dtau = float(np.linalg.norm(np.where(over, np.abs(tau) + self._effort, 0.0)))
        try:
            lam = float(np.linalg.eigvalsh(self._dyn.mass_matrix(q))[0])
        except Exception:  # an observer without a dynamics model: use ‖M‖
            lam = self._mass_norm(q)
        self._arm_effect(tk, q, self.dt * dtau / max(lam, 1e-12))

    def _spike_test(self, tk: float, q: FloatArray) -> int:
        """The noise-scaled spike test of q_k (:func:`spike_step`); its fault bits.

        ``RECOVERING`` on a candidate spike; once the next sample confirms it, the spike's
        effect window is armed from the spike's time (:meth:`_arm_effect`, Δv = 2a/dt, the
        doublet of a spike a in the velocity).
        """
        st = self._sp_state
        code = self._spike_fn(
            q, self._sp_h1, self._sp_h2, self._sp_r, self._sp_noise, self._sp_floor, st
        )
        if code == 0:
            return 0
        bits = 0
        if code >= 2:  # the previous sample's candidate is confirmed: arm its window
            self._arm_effect(self._sp_t, q, 2.0 * abs(float(st[4])) / self.dt)
            bits = _RECOVERING
        if code in (1, 3):
            # A candidate's own estimate already carries a spike's error, so it is flagged
            # now, if that error can exceed the tolerance (CANDIDATE_BOUND_RATIO). A kink of
            # a smooth disturbance on noise-free data (|e| ≈ 1e-8 rad) stays below it.
            self._sp_t = tk
            dv = abs(float(st[3])) / (self.dt * CANDIDATE_BOUND_RATIO)
            if self._effect_length(q, dv) > 0:
                bits = _RECOVERING
        return bits

    # -- the start-up rule ---------------------------------------------------------------
    def _arm_startup(self) -> None:
        """A (re)set: flag RECOVERING from the next sample until the transient has decayed."""
        self._settling = self.fault_settings.startup_tolerance is not None
        self._settle_t0: float | None = None

    def _startup(self, tk: float, q: FloatArray, x2: FloatArray) -> int:
        """``RECOVERING`` while the start-up transient may exceed ``startup_tolerance``.

        The bound at t_k is ‖M(q_0)‖₂ · Δv · G(t_k − t_0) [N m]: G is the observer's
        start-up envelope per unit initial velocity error on a unit inertia
        (:func:`ismo.observers.bandwidth.startup_envelope`), Δv [rad/s] the largest
        initial velocity error seen since the (re)set, from both the estimate,
        ‖x̂2_k − x̂2_0‖, and the positions, ‖(q_k − q_{k−1})/(t_k − t_{k−1}) − x̂2_0‖.
        Once the bound is below the tolerance the rule is off until the next (re)set.
        """
        if self._settle_t0 is None:
            if self._envelope is None:
                self._envelope = self._startup_envelope()
            self._settle_t0 = tk
            self._settle_v0[:] = x2
            self._settle_m = self._mass_norm(q)
            self._settle_dv = 0.0
        else:
            # _t_last is still the previous sample's time here.
            fd = (q - self._settle_q) / (tk - self._t_last) - self._settle_v0
            dv = max(float(np.linalg.norm(x2 - self._settle_v0)), float(np.linalg.norm(fd)))
            self._settle_dv = max(self._settle_dv, dv)
            i = round((tk - self._settle_t0) / self.dt)
            env = self._envelope
            g = float(env[i]) if env is not None and i < env.shape[0] else 0.0
            tol = self.fault_settings.startup_tolerance
            if tol is not None and self._settle_m * self._settle_dv * g <= tol:
                self._settling = False
                return 0
        self._settle_q[:] = q
        return _RECOVERING

    def _observe_sample(
        self,
        k: int,
        tk: float,
        gap: int,
        q: FloatArray,
        v: FloatArray | None,
        out_v: FloatArray,
        out_tau: FloatArray,
        out_s: FloatArray,
    ) -> int:
        """Run q_k through the fault rules and the observer's ``_observe``; return its bits."""
        # Plain ints, not Fault members: IntFlag arithmetic costs microseconds per sample.
        faults = 0
        try:
            if self._kl:
                faults = self._interval_rules(k, tk, gap, q)
            elif self._interval_used != self.dt:
                # A first sample (after a (re)set) has no interval: the nominal one.
                self._set_interval(self.dt)
                self._interval_used = self.dt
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
                faults |= self._restart(k, q, v, out_v, out_tau, out_s)
            else:
                if kl == 0:
                    self._q_first[:] = q
                elif kl == 1:
                    self._early_restarts = 0
                if self._screens_inside:
                    faults |= self._observe(k, kl == 0, q, v, out_v, out_tau, out_s)
                else:
                    q_use, faults_in = self._screen(q)
                    faults |= faults_in | self._observe(k, kl == 0, q_use, v, out_v, out_tau, out_s)
                self._kl = kl + 1
                if faults & _GLITCH:
                    self._glitch_run += 1
                    if self._glitch_run > self.fault_settings.glitch_max_samples:
                        # Too many in a row for a spike: the position really jumped.
                        faults = (faults & ~_GLITCH) | self._restart(k, q, v, out_v, out_tau, out_s)
                elif self._glitch_run:
                    self._glitch_run = 0
        except ObserverDivergedError:
            self._k = -1  # the state is unusable until reset()
            raise
        if faults & _RESTARTED:
            self._recover_until = max(self._recover_until, tk + self._recovery(faults, gap))
            if faults & _RESET:
                self._clear_effects()
            else:  # a bridged gap: the differences start again, the noise level is kept
                self._sp_state[0] = 0.0
                self._sp_state[2] = -1.0
        elif tk < self._recover_until:
            faults |= _RECOVERING
        if gap > 1 and not faults & _RESTARTED:
            # An interval of several ticks, integrated without a flag (issue 22): the spike
            # test's differences assume one tick, so they start again, as after a gap.
            self._sp_state[0] = 0.0
            self._sp_state[2] = -1.0
        if self._settling:
            faults |= self._startup(tk, q, out_v)
        if self._sp_test:
            if faults & _GLITCH:
                # Rejected: the history goes on with the constant-acceleration prediction
                # (e = 0), so the spike does not enter the test's differences.
                q_used = 2.0 * self._sp_h1 - self._sp_h2 + self._sp_r
                self._spike_test(tk, q_used)
            else:
                faults |= self._spike_test(tk, q)
        if tk < self._effect_until:
            faults |= _RECOVERING
        self._q_effect = q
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

    def _command_sample(self, tau: FloatArray) -> int:
        """Flag a saturated (finite) τ_k and hand it to the observer's ``_command``; its bits.

        A saturated τ_k also invalidates the samples its effect lasts for
        (:meth:`_note_saturation`).
        """
        faults = self._saturation_fn(tau, self._inv_saturation)
        if faults & _SATURATION:
            self._note_saturation(self._t_last, self._q_effect, tau)
        self._command(tau)
        return int(faults)

    def _interval_rules(self, k: int, tk: float, gap: int, q: FloatArray) -> int:
        """Integrate the interval since the last sample, or reset after a long gap.

        Every interval up to ``max_gap`` is integrated over its own length
        t_k − t_{k−1}: uneven intervals, jitter and dropped ticks are normal input. An
        interval of ``gap`` = round((t_k − t_{k−1})/dt) ticks is run as ``gap`` steps of
        (t_k − t_{k−1})/gap each (:meth:`_set_interval`), the ones in between on q
        interpolated linearly with τ held (what was not logged), so that the model is
        evaluated at the tick rate. An interval of more than :data:`GAP_FLAG_TICKS` ticks
        is flagged ``GAP`` (the positions in between were not seen); one longer than
        ``max_gap`` re-initialises the observer at q_k. The caller has stored the last
        sample's q and τ in ``_q_last``/``_tau_last`` when ``gap`` > 1.
        """
        interval = tk - self._t_last
        if interval > self.fault_settings.max_gap:
            self._kl = 0
            self._n_hist = 0
            self._reset(q, **self._initial_for_restart())
            self._arm_startup()
            return int(Fault.RESET)
        n = max(1, gap)
        h = interval / n
        dt = self.dt
        if abs(h - dt) <= _SAME_INTERVAL * dt:
            h = dt  # a uniform log's rounding noise is not a new interval
        if h != self._interval_used:
            self._set_interval(h)
            self._interval_used = h
        if n > 1:
            buf = self._scratch
            q0 = self._q_last.copy()
            for j in range(1, n):
                qj = q0 + (j / n) * (q - q0)
                if not self._screens_inside:
                    qj = self._screen(qj)[0]
                self._observe(k, self._kl == 0, qj, None, buf[0], buf[1], buf[2])
                self._command(self._tau_last)
                self._kl += 1
        return int(Fault.GAP) if n > GAP_FLAG_TICKS else 0

    def _set_interval(self, interval: float) -> None:
        """Make the next ``_observe`` integrate over ``interval`` [s] (observers override)."""

    def _restart(
        self,
        k: int,
        q: FloatArray,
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
        self._arm_startup()
        if not self._screens_inside:
            self._screen(q)
        self._q_first[:] = q
        faults = self._observe(k, True, q, v, out_v, out_tau, out_s)
        self._kl = 1
        return int(faults & ~Fault.GLITCH) | int(Fault.RESET)

    def _screen(self, q: FloatArray) -> tuple[FloatArray, int]:
        """Reject a position spike (:func:`ismo.observers.step.screen`); (q to use, bits)."""
        q_use = self._q_screened
        faults = self._screen_fn(q, self._q1, self._q2, float(self._n_hist), self._glitch, q_use)
        self._q2[:] = self._q1
        self._q1[:] = q_use
        self._n_hist += 1
        return q_use, int(faults)

    # -- provided by the observer ----------------------------------------------------------
    def _reset(self, q0: FloatArray, **initial: Any) -> None:
        raise NotImplementedError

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
        raise NotImplementedError

    def _command(self, tau: FloatArray) -> None:
        raise NotImplementedError

    def _initial_for_restart(self) -> dict[str, Any]:
        """Initial state for a fault-induced re-initialisation: the defaults."""
        return {}

    def _startup_envelope(self) -> FloatArray:
        """G of the start-up rule, per sample from the (re)set [N m per (rad/s) per kg m²]."""
        raise NotImplementedError

    def _mass_norm(self, q: FloatArray) -> float:
        """‖M(q)‖₂, the largest eigenvalue of the mass matrix [kg m² or kg]."""
        raise NotImplementedError
