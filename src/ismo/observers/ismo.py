"""The integral sliding mode observer (ISMO) of Zhang, Leibold and Wollherr.

Equations refer to the paper "Integral Sliding Mode Observer Based Disturbance Estimation
for Euler-Lagrangian Systems" (shared/paper). See docs/theory.md for the discretisation;
the sample update itself is :func:`ismo.observers.step.ismo_sample`, written once for
both backends.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Hashable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, Final, Literal

import numpy as np

from ismo._types import FloatArray
from ismo._validation import nonnegative_scalar, positive_scalar, whole_number
from ismo.errors import InvalidParameterError, MissingDependencyError
from ismo.observers import step
from ismo.observers.base import FaultSettings, Observer
from ismo.observers.filters import FirstOrderLowPass, SecondOrderLowPass
from ismo.observers.gains import ISMOGains
from ismo.observers.step import shrink_factor

if TYPE_CHECKING:
    from ismo.model.robot import Robot

__all__ = [
    "DEFAULT_FILTER_TIME_CONSTANT",
    "ISMOSettings",
    "IntegralSlidingModeObserver",
    "feedback_stability_limit",
    "shrink_factor",
]

#: Default extraction filter and its τ [s], with disturbance feedback; see docs/theory.md,
#: "Disturbance feedback" (the default, from the measurements): delay 3.2 ms at 1 kHz.
DEFAULT_EXTRACTION_FILTER: Final = "critically_damped"
DEFAULT_FILTER_TIME_CONSTANT = 1.5e-3
#: With ``delay=`` and no ``extraction_filter``: the critically damped filter below this
#: delay [s] (better damped with feedback), the Butterworth filter from it on (less noise
#: at equal delay; docs/theory.md).
BUTTERWORTH_FROM_DELAY = 4e-3
#: With ``delay=`` from OUTPUT_FILTER_FROM_DELAY [s] on: an output low-pass of τ_o = this
#: share of the delay after the extraction [-], a third order in all, which passes less
#: noise at equal delay (measured at 10 and 15 ms: 0.69–0.87× the noise without it; at
#: 7.5 ms the same; at 4–5 ms more, so not there).
OUTPUT_FILTER_SHARE = 0.35
OUTPUT_FILTER_FROM_DELAY = 7.5e-3
#: Fault.OUT_OF_BOUNDS: ‖u1‖ beyond this many boundary layers δ_u [-] ...
OUT_OF_BOUNDS_LAYERS = 3.0
#: ... or ‖d̂‖ beyond the injection's in-layer capacity ε_s/2 + min Γ2·δ_u, for this
#: long [s] without a break, flags the samples until it ends. Not checked within
#: ``FaultSettings.recovery_time`` of a (re)set, while x̂2 converges from x̂2(0).
OUT_OF_BOUNDS_TIME = 10e-3
#: Largest dt·(Γ2 + ε_s/δ_u) run without substeps; explicit first-order loops need < 2.
_MAX_EXPLICIT_LOOP_GAIN = 2.0
#: Most internal substeps per sample that ``substeps=`` accepts.
_MAX_SUBSTEPS = 1000
#: Most internal substeps the constructor chooses by itself (``substeps=None``): gains
#: that need more are far too stiff for dt (a log's time in ms read as seconds gives
#: dt = 1 s and 405 substeps with Table V), so the constructor refuses them unless
#: ``substeps=`` is given.
MAX_AUTO_SUBSTEPS = 10
_ROW = {name: i for i, name in enumerate(step.ROWS)}
_X2, _S, _E1, _ACC, _DH = _ROW["x2"], _ROW["s"], _ROW["e1"], _ROW["acc"], _ROW["dh"]
_QP, _QU, _X10, _DHO = _ROW["q_prev"], _ROW["q_used"], _ROW["x1_0"], _ROW["dh_out"]
_CONSTANT_ROWS = ("c1", "g1", "g2")
_P_FAULTS = step.PARAMS.index("faults_out")
_P_OOB_RUN = step.PARAMS.index("oob_run")
_GLITCH = step.GLITCH
_P_HISTORY = step.PARAMS.index("history")


def _extraction_filter(
    kind: str, time_constant: float, h: float, n: int
) -> FirstOrderLowPass | SecondOrderLowPass:
    """Build the extraction filter for a (sub)step h; see ``extraction_filter``."""
    if kind == "first_order":
        return FirstOrderLowPass(time_constant, h, n)
    if kind == "butterworth":
        return SecondOrderLowPass(1.0 / time_constant, h, n, damping_ratio=math.sqrt(0.5))
    return SecondOrderLowPass(1.0 / time_constant, h, n, damping_ratio=1.0)


def _choice(name: str, value: object, choices: tuple[str, ...]) -> None:
    if not (isinstance(value, str) and value in choices):
        listed = ", ".join(repr(c) for c in choices[:-1]) + f" or {choices[-1]!r}"
        raise InvalidParameterError(
            f"{name} must be {listed}, but got {value!r}.", name=name, value=value
        )


@dataclass(frozen=True)
class ISMOSettings:
    """Options of :class:`IntegralSlidingModeObserver` (settings; validated on construction).

    Attributes:
        filter_time_constant: τ of the extraction filter [s]; ``None`` (default): set by
            ``delay``, else by ``gains.delay``, else 1.5 ms.
        discretization: ``"implicit"`` (default) or ``"euler"`` (docs/theory.md).
        substeps: internal substeps per sample of the implicit scheme; ``None`` chooses
            the smallest number with dt/substeps·(Γ2 + ε_s/δ_u) ≤ 2, and refuses
            gains that need more than ``MAX_AUTO_SUBSTEPS`` (10) of them.
        extraction: ``"injection"`` (default, Γ2 u1 + u2) or ``"u2"`` (23).
        extraction_filter: ``"first_order"`` (25), ``"butterworth"`` or
            ``"critically_damped"``; ``None`` (default): critically damped, or with a
            delay of 4 ms or more the Butterworth filter.
        divergence_threshold: ‖x̂2‖ [rad/s] beyond which the observer raises
            :class:`~ismo.ObserverDivergedError`.
        backend: ``"auto"``, ``"numpy"`` or ``"numba"``: who runs the sample update.
        disturbance_feedback: feed the extracted d̂ back into the x̂2 dynamics, so that
            the injection balances only its change: an unbiased velocity under a lasting
            disturbance (docs/theory.md, "Disturbance feedback"); default True.
        delay: the delay [s] of d̂_ext to ½ of a step: sets ``filter_time_constant``
            (and, unless given, ``extraction_filter`` and ``output_filter_time_constant``)
            by :mod:`ismo.observers.bandwidth`. Give ``delay`` or
            ``filter_time_constant``, not both.
        output_filter_time_constant: τ_o [s] of a first-order low-pass on d̂ after the
            extraction, outside the feedback loop; ``None`` (default): none, or with a
            ``delay`` of 7.5 ms or more, 0.35 × the delay.
    """

    filter_time_constant: float | None = None
    discretization: Literal["implicit", "euler"] = "implicit"
    substeps: int | None = None
    extraction: Literal["injection", "u2"] = "injection"
    extraction_filter: Literal["first_order", "butterworth", "critically_damped"] | None = None
    divergence_threshold: float = 1e4
    backend: Literal["auto", "numpy", "numba"] = "auto"
    disturbance_feedback: bool = True
    delay: float | None = None
    output_filter_time_constant: float | None = None

    #: The accepted values of each choice field (the CLI offers these).
    DISCRETIZATIONS: ClassVar[tuple[str, ...]] = ("implicit", "euler")
    EXTRACTIONS: ClassVar[tuple[str, ...]] = ("injection", "u2")
    EXTRACTION_FILTERS: ClassVar[tuple[str, ...]] = (
        "first_order",
        "butterworth",
        "critically_damped",
    )
    BACKENDS: ClassVar[tuple[str, ...]] = ("auto", "numpy", "numba")

    def __post_init__(self) -> None:
        """Validate every field."""
        names = ("filter_time_constant", "divergence_threshold", "delay")
        for name in names:
            if getattr(self, name) is not None:
                object.__setattr__(self, name, positive_scalar(name, getattr(self, name)))
        if self.output_filter_time_constant is not None:
            object.__setattr__(
                self,
                "output_filter_time_constant",
                nonnegative_scalar("output_filter_time_constant", self.output_filter_time_constant),
            )
        if self.delay is not None and self.filter_time_constant is not None:
            raise InvalidParameterError(
                "Give the ISMO either filter_time_constant= [s] or delay= [s], not both.",
                name="delay",
                value=self.delay,
            )
        if not isinstance(self.disturbance_feedback, bool):
            raise InvalidParameterError(
                "disturbance_feedback must be True or False, but got "
                f"{self.disturbance_feedback!r}.",
                name="disturbance_feedback",
                value=self.disturbance_feedback,
            )
        _choice("discretization", self.discretization, self.DISCRETIZATIONS)
        _choice("extraction", self.extraction, self.EXTRACTIONS)
        if self.extraction_filter is not None:
            _choice("extraction_filter", self.extraction_filter, self.EXTRACTION_FILTERS)
        _choice("backend", self.backend, self.BACKENDS)
        if self.substeps is not None:
            object.__setattr__(
                self, "substeps", whole_number("substeps", self.substeps, maximum=_MAX_SUBSTEPS)
            )


class IntegralSlidingModeObserver(Observer):
    r"""Integral sliding mode observer of joint velocity and external joint torque.

    The observer (16) with the boundary-layer inputs (50):

    .. math::

        \dot{\hat x}_1 &= \hat x_2 - \Gamma_1 e_1 + u_1, \qquad e_1 = \hat x_1 - x_1 \\
        \dot{\hat x}_2 &= \hat M^{-1}(x_1)\,(\tau - \hat C(x_1,\hat x_2)\hat x_2
                          - \hat G(x_1) - \hat F(\hat x_2)) + \Gamma_2 u_1 + u_2 \\
        u_1 &= -\frac{\alpha_s e_1}{\|e_1\|+\delta_e}
               - (\varrho_s + \|\hat x_2\|)\frac{s}{\|s\|+\delta_s} \\
        u_2 &= \frac{\epsilon_s u_1}{\|u_1\| + \delta_u} \\
        s &= e_1 + \int_0^t \Big(\frac{\alpha_s e_1}{\|e_1\|+\delta_e}
             + \Gamma_1 e_1\Big)\,d\tau - e_1(0)          \quad (18), (50)

    The switching function obeys ṡ = e2 − (ϱ_s + ‖x̂2‖) s/(‖s‖ + δ_s) with
    e2 = x̂2 − x2, from (29).

    Disturbance extraction. From (20), when e1 and e2 rest near zero the whole injection
    Γ2 u1 + u2 balances d + h, so the estimate is the filtered injection (24):

    .. math::

        \hat d = F(s)\,[\Gamma_2 u_1 + u_2], \qquad \hat d_{ext} = \hat M(q)\,\hat d.

    The paper takes u2 alone (23); with boundary layers Γ2 u1 carries a large share of
    the disturbance, so u2 alone underestimates it (docs/theory.md). The paper's F is the
    first-order (25), 1/(τ s + 1); the default here is second order (the critically damped
    1/(τ s + 1)², τ = 1.5 ms): the injection carries encoder quantisation differentiated
    twice, and at equal delay a second-order filter passes several times less of it
    (docs/theory.md, "Extraction filter").

    Disturbance feedback (``disturbance_feedback``, default on): d̂ is added to the x̂2
    dynamics, ẋ̂2 = M̂⁻¹(τ − Ĉx̂2 − Ĝ − F̂) + d̂ + Γ2 u1 + u2, and F filters y + d̂, so the
    injection balances only the change of d: no velocity bias under a lasting disturbance.
    Stable for τ above :func:`feedback_stability_limit` (docs/theory.md, "Disturbance
    feedback"). ``Fault.OUT_OF_BOUNDS`` marks samples where ‖u1‖ > 3 δ_u or ‖d̂‖ exceeds
    ε_s/2 + min Γ2·δ_u, what the injection balances inside its layer, for 10 ms on end.

    Discretisation (``discretization``):
        * ``"implicit"`` (default): the two unit-vector terms of u1 are integrated by
          backward Euler, each in closed form (:func:`shrink_factor`); the dynamics term
          and the u2 injection are explicit. This removes the sample-rate chattering of
          explicit Euler, whose s-loop gain dt·(ϱ_s+‖x̂2‖)/δ_s is 2.4 with Table V at
          1 kHz. When dt·(Γ2 + ε_s/δ_u) exceeds 2, the stability limit of an
          explicit first-order loop, the interval is split into internal substeps
          with linearly interpolated positions.
        * ``"euler"``: forward Euler on (16), as in the paper.

    Options. The keyword options from ``filter_time_constant`` to ``backend`` are the
    fields of :class:`ISMOSettings`; ``None`` (the default) takes the field from
    ``settings`` (default ``ISMOSettings()``).

    Args:
        robot: the observer's model (M̂, Ĉ, Ĝ, F̂ come from it).
        gains: observer gains, e.g. ``ISMOGains.paper()`` (Table V).
        dt: sample period [s].
        filter_time_constant: τ of the extraction filter [s]; default: from ``delay``,
            else from ``gains.delay``, else 1.5 ms.
        discretization: ``"implicit"`` or ``"euler"``.
        substeps: internal substeps per sample for ``"implicit"``; ``None`` chooses
            the smallest number with dt/substeps·(Γ2 + ε_s/δ_u) ≤ 2, and refuses
            gains that need more than ``MAX_AUTO_SUBSTEPS`` (10) of them.
        extraction: ``"injection"`` (default) filters the whole injection Γ2 u1 + u2;
            ``"u2"`` filters u2 alone, as (23) reads (kept to show the bias).
        extraction_filter: the low-pass that extracts the equivalent injection:
            ``"first_order"`` is (25), 1/(τ s + 1), delay τ; ``"butterworth"`` is
            ω²/(s² + √2 ω s + ω²) with ω = 1/τ, delay ≈ √2 τ; ``"critically_damped"``
            is 1/(τ s + 1)², delay ≈ 2τ. At equal delay the second-order filters pass
            less of the injection's high-frequency (quantisation) content
            (docs/theory.md, "Extraction filter").
        divergence_threshold: a velocity estimate with a larger norm [rad/s] raises
            :class:`~ismo.ObserverDivergedError`.
        backend: who runs the sample update (:mod:`ismo.observers.step`): ``"numba"``
            (compiled, extra ``ismo[fast]``), ``"numpy"`` (the same source run by Python),
            or ``"auto"`` (numba when installed). Both give bit-identical numbers.
        faults: fault handling (gaps, spikes, saturation); default ``FaultSettings()``.
        settings: all of the options above except ``faults`` as one
            :class:`ISMOSettings`; a keyword given explicitly (not ``None``) overrides
            its field. The observer keeps the result as :attr:`settings`.
        disturbance_feedback: feed d̂ back into the x̂2 dynamics (default True).
        delay: the delay [s] of d̂_ext to ½ of a step; sets ``filter_time_constant`` and,
            unless given, ``extraction_filter`` (critically damped below 4 ms, else
            Butterworth) by :mod:`ismo.observers.bandwidth`.
    """

    name = "ismo"
    _label = "ISMO"
    _divergence_hint = "Check that the gains suit dt (ismo.design_gains) and that q is in radians."

    def __init__(
        self,
        robot: Robot,
        gains: ISMOGains,
        dt: float,
        *,
        filter_time_constant: float | None = None,
        discretization: Literal["implicit", "euler"] | None = None,
        substeps: int | None = None,
        extraction: Literal["injection", "u2"] | None = None,
        extraction_filter: Literal["first_order", "butterworth", "critically_damped"] | None = None,
        divergence_threshold: float | None = None,
        backend: Literal["auto", "numpy", "numba"] | None = None,
        faults: FaultSettings | None = None,
        settings: ISMOSettings | None = None,
        disturbance_feedback: bool | None = None,
        delay: float | None = None,
        output_filter_time_constant: float | None = None,
    ) -> None:
        """Build the observer; see the class docstring for the arguments."""
        super().__init__(robot, dt, faults=faults)
        if not isinstance(gains, ISMOGains):
            raise InvalidParameterError(
                f"gains must be an ismo.ISMOGains, but got {type(gains).__name__}; "
                "use ISMOGains.paper() or ismo.design_gains(...).",
                name="gains",
                value=gains,
            )
        if settings is None:
            settings = ISMOSettings()
        elif not isinstance(settings, ISMOSettings):
            raise InvalidParameterError(
                f"settings must be an ismo.ISMOSettings, but got {type(settings).__name__}.",
                name="settings",
                value=settings,
            )
        given: dict[str, Any] = {
            "filter_time_constant": filter_time_constant,
            "discretization": discretization,
            "substeps": substeps,
            "extraction": extraction,
            "extraction_filter": extraction_filter,
            "divergence_threshold": divergence_threshold,
            "backend": backend,
            "disturbance_feedback": disturbance_feedback,
            "delay": delay,
            "output_filter_time_constant": output_filter_time_constant,
        }
        given = {k: v for k, v in given.items() if v is not None}
        if given:
            if "filter_time_constant" in given:
                given.setdefault("delay", None)
            elif "delay" in given:
                given.setdefault("filter_time_constant", None)
            settings = dataclasses.replace(settings, **given)
        self.gains = gains
        #: The observer's options as given (``filter_time_constant`` and
        #: ``extraction_filter`` below are the values in use).
        self.settings = settings
        settings = self._resolve_bandwidth(settings, gains)
        self._resolved = settings  # with the bandwidth resolved (delay → filter)
        self.discretization = settings.discretization
        self.extraction = settings.extraction
        self.filter_time_constant = float(settings.filter_time_constant)  # type: ignore[arg-type]
        self.divergence_threshold = settings.divergence_threshold
        self.extraction_filter = str(settings.extraction_filter)
        self.disturbance_feedback = settings.disturbance_feedback
        #: τ_o of the output low-pass on d̂ [s]; 0 for none.
        self.output_filter_time_constant = float(settings.output_filter_time_constant or 0.0)
        tau_o = self.output_filter_time_constant
        self._out_a = math.exp(-self.dt / tau_o) if tau_o > 0.0 else 0.0
        n = self.nv
        g1 = gains.gamma1_vector(n)
        g2 = gains.gamma2_vector(n)
        loop_gain = float(g2.max()) + (
            gains.eps_s / gains.delta_u if gains.delta_u > 0 else math.inf
        )
        if settings.substeps is None:
            need = (
                self.dt * loop_gain / _MAX_EXPLICIT_LOOP_GAIN if math.isfinite(loop_gain) else 1.0
            )
            if not need <= MAX_AUTO_SUBSTEPS:
                raise InvalidParameterError(
                    f"The e2 loop gain Γ2 + ε_s/δ_u = {loop_gain:.6g} 1/s is too stiff for "
                    f"dt = {self.dt!r} s: it would need {need:.3g} internal substeps per "
                    f"sample (more than {MAX_AUTO_SUBSTEPS}). Is dt in seconds (a log's time "
                    "in ms gives dt = 1 s)? Otherwise design gains for this dt with "
                    "ismo.design_gains(robot, dt=...), or pass substeps= explicitly.",
                    name="dt",
                    value=dt,
                )
            m = max(1, math.ceil(need))
        else:
            m = settings.substeps
        self.substeps = m
        euler = settings.discretization == "euler"
        # The Euler scheme steps over the whole sample; the implicit one over substeps.
        h = self.dt if euler else self.dt / m
        self._h = h
        #: ε_s/2 + min Γ2·δ_u [rad/s²]: the largest ‖d‖ the injection balances with ‖u1‖ ≤ δ_u.
        self.injection_capacity = 0.5 * gains.eps_s + float(g2.min()) * gains.delta_u
        # OUT_OF_BOUNDS is not tested for recovery_time after a (re)set: x̂2 converges from
        # its initial value there, which saturates the injection without any disturbance.
        self._oob_skip = round(self.fault_settings.recovery_time / self.dt)
        phi, gam = _extraction_filter(
            self.extraction_filter, self.filter_time_constant, h, n
        ).transition
        rows = np.zeros((len(step.ROWS), n))
        rows[_ROW["c1"]] = 1.0 - h * g1  # e1 decay by Γ1 over one (sub)step
        rows[_ROW["g1"]] = g1
        rows[_ROW["g2"]] = g2
        params = {
            "h": h,
            "rho_s": gains.rho_s,
            "alpha_s": gains.alpha_s,
            "eps_s": gains.eps_s,
            "delta_e": gains.delta_e,
            "delta_s": gains.delta_s,
            "delta_u": gains.delta_u,
            "substeps": 1 if euler else m,
            "glitch_threshold": self._glitch,
            "faults_out": 0.0,
            "history": 0.0,
            "phi00": phi[0, 0],
            "phi01": phi[0, 1],
            "phi10": phi[1, 0],
            "phi11": phi[1, 1],
            "gam0": gam[0],
            "gam1": gam[1],
            "u2_only": 1.0 if settings.extraction == "u2" else 0.0,
            "euler": 1.0 if euler else 0.0,
            "feedback": 1.0 if settings.disturbance_feedback else 0.0,
            "y_max": gains.eps_s + float(g2.max()) * gains.delta_u,
            "u1_norm": 0.0,
            "out_a": self._out_a,
            # Fault.OUT_OF_BOUNDS (see OUT_OF_BOUNDS_LAYERS): the two thresholds and the run.
            "oob_u1": OUT_OF_BOUNDS_LAYERS * gains.delta_u,
            "oob_capacity": self.injection_capacity,
            "oob_samples": max(1, round(OUT_OF_BOUNDS_TIME / self.dt)),
            "oob_run": -self._oob_skip,
            "check_q": 0.0,  # set below with the backend
            "x2_norm": 0.0,
        }
        if settings.backend == "numba" and not step.have_numba():
            raise MissingDependencyError(
                "backend='numba' needs numba; install it with: pip install 'ismo[fast]'."
            )
        compiled = settings.backend != "numpy" and step.have_numba()
        #: The backend that runs the sample update: "numba" or "numpy".
        self.backend = "numba" if compiled else "numpy"
        # numba works on the arrays in place; Python on nested lists (faster to index).
        params["check_q"] = 1.0 if compiled else 0.0
        packed = np.array([float(params[k]) for k in step.PARAMS])
        self._state: Any = rows if compiled else rows.tolist()
        self._params: Any = packed if compiled else packed.tolist()
        self._sample = step.compiled()["ismo_sample"] if compiled else step.ismo_sample
        self._compiled = compiled
        # Row views the tail reads and writes (numba: into the state; numpy: a buffer).
        self._views = (rows[_QU], rows[_X2], rows[_DHO], rows[_S], rows[_ACC])
        if compiled:
            # update()'s estimates are the state rows themselves (copied into its result):
            # x̂2 and s are not changed between a sample and the next.
            self._v = rows[_X2]
            self._s = rows[_S]
        self._acc = np.zeros(n)
        self._state_rows = [i for i, r in enumerate(step.ROWS) if r not in _CONSTANT_ROWS]
        self._screens_inside = True
        # The compiled sample tests q_k itself (P[check_q]); in Python the base does.
        self._q_tested_inside = compiled

    # -- state ---------------------------------------------------------------------------
    def _row(self, i: int) -> FloatArray:
        """Row i of the state as a new array."""
        return np.array(self._state[i], dtype=np.float64)

    def _set_row(self, i: int, values: Any) -> None:
        """Overwrite row i of the state."""
        vec = np.broadcast_to(np.asarray(values, dtype=np.float64), (self.nv,))
        if self._compiled:
            self._state[i][:] = vec
        else:
            self._state[i] = vec.tolist()

    def _reset(
        self, q0: FloatArray, *, q0_hat: Any = None, v0_hat: Any = None, **extra: Any
    ) -> None:
        """Set x̂1(0) = ``q0_hat`` (default q0) and x̂2(0) = ``v0_hat`` (default 0)."""
        x1, v0 = self._initial_state(q0, q0_hat, v0_hat, extra)
        # Clear every state row (also after a divergence), keep the constant ones.
        for i in self._state_rows:
            self._set_row(i, 0.0)
        self._set_row(_X10, x1)
        self._set_row(_X2, v0)
        self._params[_P_FAULTS] = 0.0
        self._params[_P_HISTORY] = 0.0
        self._params[_P_OOB_RUN] = float(-self._oob_skip)

    @property
    def position_error(self) -> FloatArray:
        """e1 = x̂1 − x1 at the last sample [rad] (a copy)."""
        return self._row(_E1)

    @property
    def position_estimate(self) -> FloatArray:
        """x̂1 at the last sample [rad] (a copy)."""
        return self._row(_QP) + self._row(_E1)

    # -- one sample ----------------------------------------------------------------------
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
        P = self._params
        if self._compiled:
            nx2 = self._sample(self._state, P, q, first)
            if nx2 < 0.0:  # step.NOT_FINITE: q_k has a NaN or inf; nothing was changed
                self._check_finite(index, q=q)
            q_used, x2, d_out, s, _ = self._views
        else:
            S = self._state
            nx2 = self._sample(S, P, q.tolist(), first)
            # The screen passed q through unless it flagged a spike.
            q_used = self._row(_QU) if int(P[_P_FAULTS]) & _GLITCH else q
            x2, d_out, s = np.array(S[_X2]), np.array(S[_DHO]), S[_S]
            self._views = (q_used, x2, d_out, s, self._acc)
        # Step 7: d̂_ext = M̂(q_k) d̂ (24), d̂ through the output low-pass when there is one
        # (step.output, which also sets Fault.OUT_OF_BOUNDS).
        if out_sliding is not s:
            out_sliding[:] = s
        self._finish(index, q_used, x2, d_out, out_velocity, out_tau_ext, nx2)
        return int(P[_P_FAULTS])

    def _startup_key(self) -> Hashable:
        """Gains and resolved settings decide the start-up envelope."""
        return (self.gains, dataclasses.replace(self._resolved, backend="auto"))

    def _joint_copies(self, joint: Robot, faults: FaultSettings) -> list[Observer]:
        """One-joint versions for the start-up envelope (:meth:`Observer._joint_copies`)."""
        # The default divergence threshold: the calibration turns at STARTUP_SPEED.
        settings = dataclasses.replace(
            self._resolved,
            delay=None,
            backend=self.settings.backend,
            divergence_threshold=ISMOSettings().divergence_threshold,
        )
        g1 = self.gains.gamma1_vector(self.nv)
        g2 = self.gains.gamma2_vector(self.nv)
        pairs = sorted({(float(a), float(b)) for a, b in zip(g1, g2, strict=True)})
        return [
            IntegralSlidingModeObserver(
                joint,
                self.gains.replace(gamma1=a, gamma2=b, delay=None),
                self.dt,
                settings=settings,
                faults=faults,
            )
            for a, b in pairs
        ]

    def _command(self, tau: FloatArray) -> None:
        # Step 7: the model acceleration a for the next interval, with τ_k held until
        # t_{k+1}.
        q_used, x2, _, _, acc = self._views
        self._dyn.forward_dynamics(q_used, x2, tau, acc)
        if not self._compiled:
            self._state[_ACC] = acc.tolist()

    # -- bandwidth -----------------------------------------------------------------------
    def _resolve_bandwidth(self, settings: ISMOSettings, gains: ISMOGains) -> ISMOSettings:
        """Fill in the extraction filter and τ from ``delay``, ``gains.delay`` or defaults."""
        delay = settings.delay
        if delay is None and settings.filter_time_constant is None:
            delay = gains.delay
        #: The delay [s] τ was set from (``delay`` or ``gains.delay``), or None.
        self.delay: float | None = None
        kind = settings.extraction_filter
        if delay is None:
            tc = settings.filter_time_constant
            return dataclasses.replace(
                settings,
                extraction_filter=kind if kind is not None else DEFAULT_EXTRACTION_FILTER,
                filter_time_constant=tc if tc is not None else DEFAULT_FILTER_TIME_CONSTANT,
            )
        if kind is None:
            kind = "butterworth" if delay >= BUTTERWORTH_FROM_DELAY else "critically_damped"
        tau_o = settings.output_filter_time_constant
        if tau_o is None:
            tau_o = OUTPUT_FILTER_SHARE * delay if delay >= OUTPUT_FILTER_FROM_DELAY else 0.0
        from ismo.observers.bandwidth import solve_for_delay

        one = _one_joint_gains(gains)
        base = dataclasses.replace(
            settings, extraction_filter=kind, delay=None, output_filter_time_constant=tau_o
        )

        def build(joint: Robot, tc: float) -> IntegralSlidingModeObserver:
            return IntegralSlidingModeObserver(
                joint,
                one,
                self.dt,
                settings=dataclasses.replace(base, filter_time_constant=tc, substeps=None),
            )

        limit = (
            feedback_stability_limit(one, self.dt, kind) if settings.disturbance_feedback else 0.0
        )
        tc = solve_for_delay(
            delay,
            build,
            lower=max(1.05 * limit, 0.05 * self.dt),
            upper=1.0,
            increasing=True,
            what="filter_time_constant [s]",
        )
        self.delay = delay
        return dataclasses.replace(base, filter_time_constant=tc)


def _one_joint_gains(gains: ISMOGains) -> ISMOGains:
    """The gains for one joint: the largest Γ1 and Γ2 of per-joint diagonals, no delay."""
    g1 = gains.gamma1 if isinstance(gains.gamma1, float) else max(gains.gamma1)
    g2 = gains.gamma2 if isinstance(gains.gamma2, float) else max(gains.gamma2)
    return gains.replace(gamma1=g1, gamma2=g2, delay=None)


def feedback_stability_limit(
    gains: ISMOGains, dt: float, extraction_filter: str, *, substeps: int | None = None
) -> float:
    """Smallest τ [s] for which the disturbance-feedback loop of the sampled ISMO is stable.

    The loop is linear inside the boundary layers (docs/theory.md, "The stability
    condition of the feedback loop"). This takes the exact sampled update: on one joint of
    unit inertia at rest (:func:`ismo.observers.bandwidth.calibration_joint`), the
    Jacobian of one sample with respect to the state (x̂2, s, e1 and the filter's states)
    is taken by central differences of 1e-9 (inside every layer), and its spectral radius
    is bisected on log τ for the value 1. Stable means a radius below 1.

    Args:
        gains: the gains (per-joint Γ1, Γ2: the largest entry is used).
        dt: sample period [s].
        extraction_filter: ``"first_order"``, ``"butterworth"`` or ``"critically_damped"``.
        substeps: as for the observer; ``None`` chooses them the same way.

    Returns:
        τ_min [s]; every τ above it is stable (0 when even 1 µs is).
    """
    from ismo.observers.bandwidth import calibration_joint

    _choice("extraction_filter", extraction_filter, ISMOSettings.EXTRACTION_FILTERS)
    joint = calibration_joint()
    one = _one_joint_gains(gains)
    rows = (_X2, _S, _E1, _DH, _ROW["dh2"])
    used = rows if extraction_filter != "first_order" else rows[:-1]

    def radius(tc: float) -> float:
        obs = IntegralSlidingModeObserver(
            joint,
            one,
            dt,
            settings=ISMOSettings(
                filter_time_constant=tc,
                extraction_filter=extraction_filter,  # type: ignore[arg-type]
                substeps=substeps,
                backend="numpy",
            ),
        )
        obs.reset(np.zeros(1))
        obs._observe(0, True, np.zeros(1), None, *np.zeros((3, 1)))
        obs._command(np.zeros(1))

        def sample(x: FloatArray) -> FloatArray:
            for r, v in zip(used, x, strict=True):
                obs._state[r] = [float(v)]
            obs._state[_ACC] = [0.0]
            obs._sample(obs._state, obs._params, [0.0], False)
            return np.array([obs._state[r][0] for r in used])

        eps = 1e-9
        jac = np.empty((len(used), len(used)))
        for i in range(len(used)):
            e = np.zeros(len(used))
            e[i] = eps
            jac[:, i] = (sample(e) - sample(-e)) / (2.0 * eps)
        return float(np.max(np.abs(np.linalg.eigvals(jac))))

    lo, hi = math.log(1e-6), math.log(1.0)
    if radius(math.exp(lo)) < 1.0:
        return 0.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if radius(math.exp(mid)) < 1.0:
            hi = mid
        else:
            lo = mid
    return math.exp(hi)
