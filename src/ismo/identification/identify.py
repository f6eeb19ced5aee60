"""Identify a physically consistent model (inertials, friction, payload) from a free-motion log.

Pipeline of :func:`identify` (docs/identify.md):

1. **Data.** The log is put on a uniform grid if it is not one (q and q̇ linear, τ held;
   :func:`ismo.read_log` resamples by default). With ``torque_hold`` a commanded τ held
   over each sample is centred on the state it acts from. The velocity
   q̇ (from the log, else the central difference of q) and the torque τ are filtered by the
   same zero-phase Butterworth low-pass (``cutoff``, default 5 Hz, ``sosfiltfilt``); the
   acceleration is the central difference of the filtered velocity. The Coulomb column
   tanh(q̇/ε) is computed on the unfiltered velocity and then filtered like τ, since a
   sign's sharp switch is smoothed in the filtered τ too. ``trim`` seconds are
   dropped at both ends (filter transients) and the samples are decimated to
   ``sample_rate`` (the band is ≪ that rate, so nothing is lost).
2. **Regressor.** τ = Y(q, q̇, q̈) π + Y_F(q̇) φ (:mod:`ismo.identification.regressor`),
   friction per joint viscous + smooth Coulomb + offset (:class:`ismo.Friction`).
3. **Weights.** An ordinary least-squares fit of the base parameters gives each joint's
   residual standard deviation σ_j [N m]; every row of joint j is divided by σ_j.
4. **Consistent fit.** Each body's parameters are written through the log-Cholesky map
   π_b = π(θ_b) (:mod:`ismo.identification.consistency`), so every estimate is a real
   body, and ``Σ_j ‖(Y π(θ) + Y_F φ − τ)_j / σ_j‖² + λ ‖(π(θ) − π_URDF) / s‖²`` is
   minimised over (θ, φ) by a trust-region least-squares solver. The prior term (weight
   λ = ``prior_weight``, scales s = (m, mL, mL², L = 0.1 m) per body) decides the
   combinations the data cannot (unidentifiable or unexcited ones) and limits how far
   the well-excited ones follow one log (docs/identify.md shows the trade-off).
5. **Checks.** The condition number of the base regressor with unit-norm columns
   (friction columns included; the fitted and the held-out samples) is reported and a
   :class:`PoorExcitationWarning` given above ``condition_warning`` (default 1000: the
   Gaz et al. Panda log gives about 20, ordinary task logs 6e4–3e5). Joints that do not
   move (peak-to-peak below ``min_motion``) get no friction fit and are listed as
   unidentified; a base parameter whose posterior standard deviation is not below half
   its prior one is marked unidentified (its value is the prior's). A negative fitted viscous or
   Coulomb coefficient is clamped to 0 with a warning and the fit repeated.
6. **Validation** on held-out data: a time split (fit on the first 70 %, validate on the
   rest) or a phase split (validate on a window [t₀, t₁], fit on the remainder), RMS of
   the torque prediction error per joint in the filtered band.

A payload at a frame (``payload_frame``) is identified the same way with the base model
and its friction held fixed: ten consistent parameters of a body rigidly attached to the
frame.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ismo._types import FloatArray
from ismo._validation import nonnegative_scalar, positive_scalar, whole_number
from ismo.errors import (
    IdentificationError,
    InvalidParameterError,
    PoorExcitationWarning,
    UnknownFrameError,
)
from ismo.identification.consistency import (
    log_cholesky_from_parameters,
    parameters_from_log_cholesky,
)
from ismo.identification.regressor import (
    BaseParameters,
    base_parameters,
    friction_regressor,
    joint_torque_regressor,
    standard_parameters,
)
from ismo.io.logs import Log, read_log, resample_uniform
from ismo.model.friction import Friction, signum
from ismo.model.robot import Robot

__all__ = [
    "CV_BLOCKS",
    "CV_WEIGHTS",
    "DEFAULT_CONDITION_WARNING",
    "DEFAULT_PRIOR_WEIGHT",
    "SIGN_CANDIDATES",
    "IdentificationResult",
    "IdentificationSettings",
    "ParameterEstimate",
    "Payload",
    "PreparedData",
    "Selection",
    "Split",
    "condition_number",
    "identify",
    "model_torque",
    "prepare_as_fitted",
    "prepare_data",
]


#: Condition number above which :func:`identify` warns that the log is poorly excited [-].
DEFAULT_CONDITION_WARNING = 1000.0
#: Length scale of the prior's first and second moments [m].
PRIOR_LENGTH = 0.1
#: The weight λ of the pull toward the URDF that was the default until issue 23 (chosen on
#: the Gaz log, docs/identify.md); now the data choose it (``prior_weight="cv"``). Used
#: where a number is needed and the settings ask for none (a fit without inertials) [-].
DEFAULT_PRIOR_WEIGHT = 1e5
#: Weight of the payload's prior (a 0.1 kg sphere of 5 cm radius, scales 1 kg, 0.1 m) [-].
PAYLOAD_PRIOR_WEIGHT = 1.0
#: A parameter counts as identified when the data shrinks its prior std below this share.
_IDENTIFIED_SHARE = 0.5
#: Bound of the log-Cholesky exponents α, d_i during the fit [-] (e^40 ≈ 2e17).
_EXP_LIMIT = 20.0
#: Prior weights λ tried by ``prior_weight="cv"`` or ``"evidence"``: 10^(k/2), 1 … 1e6 [-].
CV_WEIGHTS = tuple(10.0 ** (k / 2.0) for k in range(13))
#: Number of contiguous blocks of the fitted samples (of each log) held out in turn [-].
CV_BLOCKS = 5
#: Coulomb sign models tried per joint by ``sign_velocity="auto"``: (ε, δ) [rad/s]; the
#: first is the smooth sign of issue 14, the last the hard sign sign(q̇).
SIGN_CANDIDATES = ((0.02, 0.0), (0.005, 0.0), (0.001, 0.0), (0.0, 0.0))
#: What the validation RMS rose to on the Gaz log without measured velocity [N m].
_NO_VELOCITY_COST = "0.105 -> 0.153 N m mean validation RMS on the Gaz et al. Panda log"


@dataclass(frozen=True)
class IdentificationSettings:
    """Settings of :func:`identify` (module docstring), validated on construction.

    Attributes:
        cutoff: cut-off frequency of the zero-phase low-pass of q̇ and τ [Hz].
        filter_order: order of the Butterworth low-pass (doubled by the forward-backward
            pass) [-].
        sign_velocity: ε of the smooth Coulomb sign tanh(q̇/ε) [rad/s]; 0 is the hard
            sign (:func:`ismo.model.friction.signum`). ``"auto"`` (default): chosen per
            joint among :data:`SIGN_CANDIDATES` by the same block cross-validation as the
            prior weight.
        dead_band: δ of the Coulomb sign's dead band [rad/s]: the sign is 0 while
            abs(q̇) ≤ δ (:class:`ismo.Friction`); 0 is none.
        prior_weight: λ, the weight of the pull toward the URDF's parameters [-]. With
            the scales s of the module docstring, λ = 1e5 believes the URDF's masses to
            about 0.3 % and its moments to about 0.3 % of m·(0.1 m)²; small λ fits the
            log more closely and extrapolates worse (docs/identify.md). ``"cv"``
            (default): chosen by the data, the λ of :data:`CV_WEIGHTS` with the least
            cross-validated error over :data:`CV_BLOCKS` contiguous blocks of the fitted
            samples (a linear surrogate of the fit); ``"evidence"``: the λ of the same
            grid that maximises the surrogate's Bayesian evidence.
        condition_warning: condition number above which a poor-excitation warning is
            given [-].
        min_motion: peak-to-peak motion below which a joint counts as not moving [rad].
        trim: time dropped at both ends of the log after filtering [s].
        validation_fraction: share of the log held out at its end by the time split [-].
        sample_rate: rate the filtered samples are decimated to for the fit [Hz]; at
            least 4·cutoff.
        max_iterations: iteration limit of the consistent fit [-].
        torque_hold: τ is a command held over each sample period (zero-order hold, as
            :class:`ismo.Log` documents for commanded torques): it acts on
            [t_k, t_k + dt], so the kinematics at t_k are compared with
            (τ_{k−1} + τ_k)/2, and a log off the uniform grid is resampled holding τ.
            Leave False for measured torques (sensor torque, K·i of motor currents):
            they are resampled linearly, like q.
    """

    cutoff: float = 5.0
    filter_order: int = 4
    sign_velocity: float | Literal["auto"] = "auto"
    dead_band: float = 0.0
    prior_weight: float | Literal["cv", "evidence"] = "cv"
    condition_warning: float = DEFAULT_CONDITION_WARNING
    min_motion: float = 0.05
    trim: float = 0.5
    validation_fraction: float = 0.3
    sample_rate: float = 200.0
    max_iterations: int = 200
    torque_hold: bool = False

    def __post_init__(self) -> None:
        """Validate every field."""
        for name in ("cutoff", "condition_warning", "min_motion"):
            object.__setattr__(self, name, positive_scalar(name, getattr(self, name)))
        for name in ("prior_weight", "trim", "sign_velocity", "dead_band"):
            value = getattr(self, name)
            if name == "prior_weight" and value in ("cv", "evidence"):
                continue
            if name == "sign_velocity" and value == "auto":
                continue
            if isinstance(value, str):
                choices = "'cv', 'evidence'" if name == "prior_weight" else "'auto'"
                raise InvalidParameterError(
                    f"{name}={value!r} is not understood; give a number or {choices}.",
                    name=name,
                    value=value,
                )
            object.__setattr__(self, name, nonnegative_scalar(name, value))
        object.__setattr__(self, "filter_order", whole_number("filter_order", self.filter_order))
        if not isinstance(self.torque_hold, bool):
            raise InvalidParameterError(
                f"torque_hold must be True or False, got {self.torque_hold!r}.",
                name="torque_hold",
                value=self.torque_hold,
            )
        object.__setattr__(
            self, "max_iterations", whole_number("max_iterations", self.max_iterations)
        )
        frac = positive_scalar("validation_fraction", self.validation_fraction)
        if frac >= 1.0:
            raise InvalidParameterError(
                f"validation_fraction must be in (0, 1), but got {frac!r}; 0.3 holds out the "
                "last 30 % of the log.",
                name="validation_fraction",
                value=self.validation_fraction,
            )
        object.__setattr__(self, "validation_fraction", frac)
        rate = positive_scalar("sample_rate", self.sample_rate)
        if rate < 4.0 * self.cutoff:
            raise InvalidParameterError(
                f"sample_rate = {rate!r} Hz is below 4 x cutoff = {4 * self.cutoff!r} Hz; the "
                "decimated samples would not resolve the filtered band. Raise it.",
                name="sample_rate",
                value=self.sample_rate,
            )
        object.__setattr__(self, "sample_rate", rate)


@dataclass(frozen=True)
class PreparedData:
    """Filtered, trimmed and decimated samples of a log, ready for the regressor.

    Attributes:
        t: sample times [s], shape (n,).
        q: joint positions [rad], shape (n, nv) (unfiltered: q is smooth already).
        velocity: filtered joint velocities [rad/s], shape (n, nv).
        acceleration: joint accelerations, derivative of the filtered velocity [rad/s²],
            shape (n, nv).
        tau: filtered joint torques [N m], shape (n, nv).
        sign: the smooth sign tanh(q̇/ε) of the *unfiltered* velocity, then filtered like τ
            [-], shape (n, nv): the Coulomb column as it appears in the filtered τ.
        measured_velocity: True if the log had a velocity column, False if q̇ was
            differentiated from q.
        sign_velocity: the ε of ``sign`` [rad/s] (the settings' ``sign_velocity``), a
            scalar or one per joint.
        dead_band: the δ of ``sign`` [rad/s] (the settings' ``dead_band``), a scalar or
            one per joint.
    """

    t: FloatArray
    q: FloatArray
    velocity: FloatArray
    acceleration: FloatArray
    tau: FloatArray
    sign: FloatArray
    measured_velocity: bool
    sign_velocity: float | FloatArray
    dead_band: float | FloatArray = 0.0


@dataclass(frozen=True)
class Split:
    """How a log was divided into fitted and held-out samples.

    Attributes:
        kind: ``"time"`` (hold out the end), ``"phase"`` (hold out a window) or
            ``"none"`` (fit on everything, no validation).
        validation: the held-out window (t₀, t₁) [s], or None for ``"none"``.
        train_samples: number of fitted (decimated) samples [-].
        validation_samples: number of held-out (decimated) samples [-].
    """

    kind: str
    validation: tuple[float, float] | None
    train_samples: int
    validation_samples: int


@dataclass(frozen=True)
class ParameterEstimate:
    """One identified parameter (a base parameter or a friction coefficient).

    Attributes:
        name: the parameter, e.g. ``"mcx[panda_joint2]"`` or ``"viscous[panda_joint4]"``.
        unit: its unit, e.g. ``"kg m"``.
        value: the estimate of the consistent fit [unit].
        std: standard deviation of the weighted least-squares estimate [unit]
            (white-noise assumption; ``inf`` if the data does not determine it).
        prior: the value the fit was pulled toward (URDF / given friction) [unit].
        identified: True if the data pins it down more tightly than the prior; False
            means the value is the prior's, not the data's.
    """

    name: str
    unit: str
    value: float
    std: float
    prior: float
    identified: bool


@dataclass(frozen=True)
class Payload:
    """A rigid payload at a frame, identified with the base model held fixed.

    Attributes:
        frame: the frame it is attached to.
        mass: its mass [kg].
        com: its centre of mass in the frame [m], shape (3,).
        inertia: its rotational inertia about the centre of mass, frame axes [kg m²],
            shape (3, 3).
        parameters: its ten dynamic parameters about the frame origin
            [kg, kg m, kg m²], shape (10,).
        std: standard deviations of ``parameters`` [kg, kg m, kg m²], shape (10,).
    """

    frame: str
    mass: float
    com: FloatArray
    inertia: FloatArray
    parameters: FloatArray
    std: FloatArray


@dataclass(frozen=True)
class Selection:
    """What :func:`identify` chose from the data: the prior weight and the Coulomb sign.

    Both by cross-validation over :data:`CV_BLOCKS` contiguous blocks of the fitted
    samples of each log (the held-out samples of the split are never looked at), with a
    linear surrogate of the fit: weighted least squares on the standard regressor and the
    friction and rotor columns, the prior λ‖(π − π_URDF)/s‖² as in the fit.

    Attributes:
        rule: how λ was chosen: ``"cv"`` (least cross-validated error), ``"evidence"``
            (largest Bayesian evidence of the surrogate on the fitted samples) or
            ``"fixed"`` (the settings' number).
        weights: the λ tried [-], shape (k,).
        scores: per λ, the mean over joints of the cross-validated RMS [N m] (``"cv"``,
            ``"fixed"``) or the log evidence [-] (``"evidence"``), shape (k,).
        prior_weight: the λ chosen [-].
        sign_candidates: the (ε, δ) of the Coulomb sign tried per joint [rad/s].
        sign_scores: per candidate and joint, the cross-validated RMS [N m] at that
            candidate's best λ, shape (m, nv); shape (1, nv) when the sign was given.
        sign_velocity: the ε chosen per joint [rad/s], shape (nv,).
        dead_band: the δ chosen per joint [rad/s], shape (nv,).
    """

    rule: str
    weights: FloatArray
    scores: FloatArray
    prior_weight: float
    sign_candidates: tuple[tuple[float, float], ...]
    sign_scores: FloatArray
    sign_velocity: FloatArray
    dead_band: FloatArray

    def summary(self, joint_names: tuple[str, ...]) -> str:
        """One line: the λ chosen and how, and each joint's Coulomb sign."""
        how = {
            "cv": f"least {CV_BLOCKS}-block cross-validated RMS",
            "evidence": "largest evidence",
            "fixed": "given",
        }[self.rule]
        signs = ", ".join(
            f"{n}: {'sign' if e == 0 else f'tanh(v/{e:g})'}" + (f", dead band {d:g}" if d else "")
            for n, e, d in zip(joint_names, self.sign_velocity, self.dead_band, strict=True)
        )
        return (
            f"Prior weight chosen by the data: lambda = {self.prior_weight:.3g} ({how} over "
            f"{self.weights[0]:g}..{self.weights[-1]:g}); Coulomb sign per joint (rad/s): "
            f"{signs}."
        )


@dataclass(frozen=True)
class IdentificationResult:
    """What :func:`identify` found.

    Attributes:
        robot: the identified Robot (consistent inertias, the fitted friction, the
            payload merged into its body); passes the Robot's inertia checks.
        friction: the friction model (also ``robot.friction``).
        parameters: every identified parameter: base parameters, then friction
            (viscous, Coulomb, offset per joint), or the payload's ten.
        base: the base-parameter map used.
        condition_number: condition number of the base regressor (friction columns
            included) of the whole prepared log, columns scaled to unit norm [-].
        condition_warning: the threshold it was compared with [-].
        rms_train: per-joint RMS torque error on the fitted samples, filtered band [N m].
        rms_validation: per-joint RMS on the held-out samples [N m]; None if no split.
        prediction_std_train: per-joint RMS over the fitted samples of the predicted
            torque's standard deviation, √(x_k Σ x_kᵀ) with x_k the sample's regressor row
            and Σ the posterior covariance behind ``ParameterEstimate.std`` [N m]. It
            treats the residual as white, so it is far below ``rms_train`` (filtered and
            correlated samples, model error); compare it with the next field, not with
            the RMS.
        prediction_std_validation: the same over the held-out samples [N m]; None if no
            split. Larger than on the fitted samples where the held-out motion lies
            outside what the fit saw (:attr:`extrapolation`).
        split: the split used.
        unidentified_joints: joints that did not move; their friction is the prior's.
        payload: the identified payload, or None.
        settings: the settings used.
        warnings: the warnings that were given, as text.
        joint_names: joint order of every per-joint vector.
        source: the log(s) the model was identified from.
        prior_weight: the prior weight λ the fit used [-] (the settings' number, or the
            one ``"cv"`` / ``"evidence"`` chose).
        selection: what the data chose (λ, the Coulomb sign per joint) and the scores it
            chose by, or None when nothing was chosen.
    """

    robot: Robot
    friction: Friction
    parameters: tuple[ParameterEstimate, ...]
    base: BaseParameters | None
    condition_number: float
    condition_warning: float
    rms_train: FloatArray
    rms_validation: FloatArray | None
    prediction_std_train: FloatArray
    prediction_std_validation: FloatArray | None
    split: Split
    unidentified_joints: tuple[str, ...]
    payload: Payload | None
    settings: IdentificationSettings
    warnings: tuple[str, ...] = field(default=())
    joint_names: tuple[str, ...] = field(default=())
    source: str = ""
    prior_weight: float = DEFAULT_PRIOR_WEIGHT
    selection: Selection | None = None

    @property
    def extrapolation(self) -> FloatArray | None:
        """Per joint, ``prediction_std_validation / prediction_std_train`` [-]; None if no split.

        About 1 where the held-out samples replay motion the fit saw (a time split of a
        repeating trajectory); well above 1 where they ask the model for motion the fitted
        samples do not contain, so that their RMS tests an extrapolation.
        """
        if self.prediction_std_validation is None:
            return None
        return self.prediction_std_validation / np.maximum(self.prediction_std_train, 1e-300)

    def report(self) -> str:
        """A Markdown report: excitation, per-joint RMS, parameters, what is unidentified."""
        lines = [
            f"# Identification report: {self.source}",
            "",
            f"- condition number (base regressor + friction, unit-norm columns): "
            f"{self.condition_number:.4g} [-] (warning above {self.condition_warning:.4g})",
            f"- filter: zero-phase Butterworth, cut-off {self.settings.cutoff:g} Hz",
            f"- split: {self.split.kind}"
            + (
                f", validation on {self.split.validation[0]:.3f}-{self.split.validation[1]:.3f} s"
                if self.split.validation is not None
                else ""
            )
            + f" ({self.split.train_samples} fitted, {self.split.validation_samples} held-out "
            "samples)",
            "- unidentified joints (no motion; friction left at the prior): "
            + (", ".join(self.unidentified_joints) or "none"),
            "",
            "## Torque prediction error (RMS in the filtered band) [N m]",
            "",
            "Extrapolation: the predicted torque's standard deviation on the held-out samples "
            "over that on the fitted ones; well above 1, the validation tests motion the fit "
            "did not see.",
            "",
            "| joint | train | validation | extrapolation [-] |",
            "|---|---|---|---|",
        ]
        ratio = self.extrapolation
        for j, name in enumerate(self.joint_names):
            val = "-" if self.rms_validation is None else f"{self.rms_validation[j]:.4f}"
            ext = "-" if ratio is None else f"{ratio[j]:.2f}"
            lines.append(f"| {name} | {self.rms_train[j]:.4f} | {val} | {ext} |")
        mean_val = "-" if self.rms_validation is None else f"{self.rms_validation.mean():.4f}"
        lines.append(f"| mean | {self.rms_train.mean():.4f} | {mean_val} | |")
        sel = self.selection
        lines += ["", f"## Prior weight: λ = {self.prior_weight:.4g}", ""]
        if sel is not None:
            lines += [sel.summary(self.joint_names), ""]
            what = "log evidence [-]" if sel.rule == "evidence" else "CV mean RMS [N m]"
            lines += [f"| λ | {what} |", "|---|---|"]
            lines += [
                f"| {w:.4g}{' (chosen)' if w == sel.prior_weight else ''} | {v:.5g} |"
                for w, v in zip(sel.weights, sel.scores, strict=True)
            ]
            lines += ["", "| Coulomb sign (ε, δ) [rad/s] | " + " | ".join(self.joint_names)
                      + " |", "|---|" + "---|" * len(self.joint_names)]  # fmt: skip
            for (e, d), row in zip(sel.sign_candidates, sel.sign_scores, strict=True):
                lines.append(f"| ({e:g}, {d:g}) | " + " | ".join(f"{x:.4f}" for x in row) + " |")
        lines += [
            "",
            "## Parameters",
            "",
            "| parameter | unit | value | std | prior | identified |",
            "|---|---|---|---|---|---|",
        ]
        for p in self.parameters:
            lines.append(
                f"| {p.name} | {p.unit} | {p.value:.6g} | {p.std:.3g} | {p.prior:.6g} | "
                f"{'yes' if p.identified else 'no (prior)'} |"
            )
        if self.payload is not None:
            pl = self.payload
            lines += [
                "",
                f"## Payload at {pl.frame!r}",
                "",
                f"- mass {pl.mass:.6g} kg, centre of mass {np.round(pl.com, 6).tolist()} m",
                f"- inertia about the centre of mass {np.round(pl.inertia, 8).tolist()} kg m²",
            ]
        if self.warnings:
            lines += ["", "## Warnings", ""] + [f"- {w}" for w in self.warnings]
        return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------- data handling
def prepare_data(
    log: Log, settings: IdentificationSettings | None = None
) -> tuple[PreparedData, list[str]]:
    """Filter, differentiate, trim and decimate a log (step 1 of the module docstring).

    Args:
        log: a log on a uniform grid (from :func:`ismo.read_log`).
        settings: the settings; defaults if None.

    Returns:
        The prepared samples, and notes (e.g. that the log had no velocity).

    Raises:
        IdentificationError: the log is too short for the filter and the trim.
    """
    import scipy.signal  # imported where first needed: `import ismo` stays light

    s = settings or IdentificationSettings()
    notes: list[str] = []
    dt = float(log.dt)
    fs = 1.0 / dt
    if s.cutoff >= 0.5 * fs:
        raise InvalidParameterError(
            f"cutoff = {s.cutoff!r} Hz is not below the Nyquist frequency {0.5 * fs!r} Hz of "
            f"the log (dt = {dt!r} s); lower it.",
            name="cutoff",
            value=s.cutoff,
        )
    sos = scipy.signal.butter(s.filter_order, s.cutoff, fs=fs, output="sos")
    n = len(log)
    pad = 3 * (2 * sos.shape[0] + 1)
    trim = int(round(s.trim / dt))
    if n <= max(2 * trim, pad) + 10:
        raise IdentificationError(
            f"The log {log.source!r} has {n} samples ({log.duration:.3g} s), too short to "
            f"filter at {s.cutoff:g} Hz and drop {s.trim:g} s at both ends; record a longer "
            "free-motion log (tens of seconds)."
        )
    q = np.asarray(log.q, dtype=np.float64)
    tau_log = np.asarray(log.tau, dtype=np.float64)
    v_log = None if log.velocity is None else np.asarray(log.velocity, dtype=np.float64)
    t_log = np.asarray(log.t, dtype=np.float64)
    if np.any(np.abs(np.diff(t_log) - dt) > 1e-3 * dt):
        # A log kept on its own timestamps (read_log(..., resample=False)): put it on the
        # uniform grid the filter needs (q, v linear, τ held), and say so.
        t_log, (q, tau_log, _, v_log) = resample_uniform(
            t_log, dt, q, tau_log, None, v_log, torque="hold" if s.torque_hold else "linear"
        )
        notes.append(
            f"The log {log.source!r} is not on a uniform grid; it was resampled to dt = "
            f"{dt:.6g} s for the filter (q and q̇ linearly, τ "
            + ("by zero-order hold: torque_hold" if s.torque_hold else "linearly")
            + ")."
        )
        n = t_log.shape[0]
    if v_log is not None:
        v_raw = v_log
        measured = True
    else:
        v_raw = np.gradient(q, dt, axis=0)
        measured = False
        notes.append(
            "The log has no velocity column: q̇ is the difference of q, so q̈ is a second "
            f"difference (measured cost: {_NO_VELOCITY_COST}). Log the velocity if you can."
        )
    v = scipy.signal.sosfiltfilt(sos, v_raw, axis=0)
    a = np.gradient(v, dt, axis=0)
    tau_raw = tau_log
    if s.torque_hold:
        tau_raw = np.concatenate([tau_raw[:1], 0.5 * (tau_raw[:-1] + tau_raw[1:])])
    tau = scipy.signal.sosfiltfilt(sos, tau_raw, axis=0)
    eps = SIGN_CANDIDATES[0][0] if s.sign_velocity == "auto" else float(s.sign_velocity)
    sign = scipy.signal.sosfiltfilt(sos, signum(v_raw, eps, s.dead_band), axis=0)
    step = max(1, int(math.floor(fs / s.sample_rate)))
    sel = slice(trim, n - trim, step)
    return (
        PreparedData(
            t=t_log[sel],
            q=q[sel],
            velocity=v[sel],
            acceleration=a[sel],
            tau=tau[sel],
            sign=sign[sel],
            measured_velocity=measured,
            sign_velocity=eps,
            dead_band=float(s.dead_band),
        ),
        notes,
    )


def model_torque(
    robot: Robot, data: PreparedData, *, regressor: FloatArray | None = None
) -> FloatArray:
    """The torque ``robot`` predicts on prepared samples, as :func:`identify` compares it [N m].

    τ̂_k = Y(q_k, q̇_k, q̈_k) π + Y_F,k φ + b ⊙ q̈_k: Pinocchio's joint-torque regressor
    times the robot's standard parameters π, plus the friction columns times its viscous,
    Coulomb and offset coefficients φ, plus the rotor inertia b (``robot.armature``) times
    the joint's own acceleration (the constant diagonal it adds to M(q)). The Coulomb
    column is ``data.sign``, the sign of the unfiltered velocity filtered like τ
    (:class:`PreparedData`), so a Coulomb switch is as smooth as in the filtered τ it is
    compared with; a joint whose friction has another ε or dead band than the data's
    takes the sign of the filtered velocity instead. The RMS
    figures of :class:`IdentificationResult` are those of
    ``data.tau − model_torque(result.robot, data)``.

    Args:
        robot: the model, e.g. ``IdentificationResult.robot``.
        data: samples from :func:`prepare_data` (with the settings of the fit).
        regressor: Y of these samples if already computed, shape (n, nv, 10·nv)
            [N m per unit of each parameter].

    Returns:
        τ̂, shape (n, nv) [N m].
    """
    y = (
        joint_torque_regressor(robot, data.q, data.velocity, data.acceleration)
        if regressor is None
        else regressor
    )
    tau = y @ standard_parameters(robot) + _friction_torque(robot.friction, data)
    arm = robot.armature
    if arm.any():
        tau += arm * data.acceleration
    return tau


def _friction_torque(friction: Friction, data: PreparedData) -> FloatArray:
    """``friction`` on prepared samples [N m], shape (n, nv) (:func:`model_torque`).

    A joint whose ε is the data's takes the filtered sign ``data.sign``; another ε has no
    filtered sign, so that joint's Coulomb column is tanh(q̇/ε) of the filtered velocity.
    """
    eps = np.asarray(friction.sign_velocity, dtype=np.float64)
    band = np.asarray(friction.dead_band, dtype=np.float64)
    own = signum(data.velocity, eps, band)
    same = (eps == data.sign_velocity) & (band == data.dead_band)
    sign = np.where(same, data.sign, own)
    phi = np.concatenate([friction.viscous, friction.coulomb, friction.offset])
    return friction_regressor(data.velocity, eps, sign=sign) @ phi


def condition_number(columns: Any) -> float:
    """Condition number of a stacked regressor with its columns scaled to unit norm [-].

    Args:
        columns: the regressor, shape (rows, p) (or (n, nv, p), stacked over samples).

    Returns:
        σ_max / σ_min of the column-normalised matrix, from the eigenvalues of its Gram
        matrix (``inf`` if a column is zero or the matrix is rank deficient).
    """
    x = np.asarray(columns, dtype=np.float64)
    x = x.reshape(-1, x.shape[-1])
    return _gram_condition(x.T @ x)


def _gram_condition(gram: FloatArray) -> float:
    """Condition number of X with unit-norm columns, from its Gram matrix XᵀX."""
    d = np.sqrt(np.diag(gram))
    if np.any(d == 0.0):
        return math.inf
    eig = np.linalg.eigvalsh(gram / np.outer(d, d))
    return float(math.sqrt(eig[-1] / eig[0])) if eig[0] > 0.0 else math.inf


def _compress(x: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray]:
    """R, z with ‖R b − z‖² = ‖X b − y‖² − const for every b (Gram eigen-decomposition).

    Works on XᵀX and Xᵀy only, so a rank-deficient X (the full standard regressor) is
    fine and no large LAPACK factorisation is needed.
    """
    gram = x.T @ x
    eig, vec = np.linalg.eigh(gram)
    keep = eig > 1e-12 * max(float(eig[-1]), 1e-300)
    root = np.sqrt(eig[keep])
    r_mat = root[:, None] * vec[:, keep].T
    z = (vec[:, keep].T @ (x.T @ y)) / root
    return r_mat, z


def _solve_gram(x: FloatArray, y: FloatArray) -> FloatArray:
    """Least-squares solution of X b ≈ y through the Gram matrix (pseudo-inverse)."""
    r_mat, z = _compress(x, y)
    return np.asarray(np.linalg.lstsq(r_mat, z, rcond=None)[0], dtype=np.float64)


# ---------------------------------------------------------------------- helpers
def _check_log(robot: Robot, log: Log | str | Path) -> Log:
    if isinstance(log, (str, Path)):
        log = read_log(log, robot)
    if not isinstance(log, Log):
        raise InvalidParameterError(
            f"log must be an ismo.Log (from ismo.read_log) or a path, got {type(log).__name__}.",
            name="log",
            value=log,
        )
    if tuple(log.joint_names) != tuple(robot.joint_names):
        raise IdentificationError(
            f"The log {log.source!r} has the joints {list(log.joint_names)}, but the robot has "
            f"{list(robot.joint_names)}; read the log with ismo.read_log(path, robot) or pick "
            "the matching robot (--remove-subtree / --locked-joint)."
        )
    if log.q.shape != (len(log), robot.nv) or log.tau.shape != (len(log), robot.nv):
        raise IdentificationError(
            f"The log {log.source!r} needs position and torque columns for all {robot.nv} "
            f"joints; it has q {log.q.shape} and tau {log.tau.shape}."
        )
    return log


def rank(columns: FloatArray) -> int:
    """Numerical rank of a stacked regressor with its columns scaled to unit norm [-]."""
    x = columns.reshape(-1, columns.shape[-1])
    g = x.T @ x
    d = np.sqrt(np.maximum(np.diag(g), 1e-300))
    eig = np.linalg.eigvalsh(g / np.outer(d, d))
    return int(np.sum(eig > 1e-10 * max(float(eig[-1]), 1e-300)))


def _spanned(base_cols: FloatArray, extra: FloatArray) -> NDArray[np.bool_]:
    """Per column of ``extra``: True if the base columns and the earlier kept ones span it."""
    current = base_cols.reshape(-1, base_cols.shape[-1])
    r0 = rank(current)
    out = np.zeros(extra.shape[-1], dtype=bool)
    flat = extra.reshape(-1, extra.shape[-1])
    for j in range(flat.shape[1]):
        if not flat[:, j].any():
            out[j] = True
            continue
        trial = np.column_stack([current, flat[:, j]])
        r = rank(trial)
        if r > r0:
            current, r0 = trial, r
        else:
            out[j] = True
    return out


def _blocks(train: NDArray[np.bool_], pieces: list[tuple[int, int]], k: int) -> NDArray[np.intp]:
    """Block number 0..k−1 of every fitted sample (contiguous in time, per log); −1 else."""
    block = np.full(train.shape, -1, dtype=np.intp)
    for a, b in pieces:
        rows = np.flatnonzero(train[a:b]) + a
        block[rows] = (np.arange(rows.shape[0]) * k) // max(rows.shape[0], 1)
    return block


def _surrogate_terms(
    a: FloatArray, tgt: FloatArray, w: FloatArray, rows: NDArray[np.bool_]
) -> tuple[FloatArray, FloatArray, float]:
    """AᵀA, Aᵀz and zᵀz of the whitened rows (A = a·w, z = τ·w)."""
    p = a.shape[2]
    aw = (a[rows] * w[None, :, None]).reshape(-1, p)
    zw = (tgt[rows] * w).reshape(-1)
    return aw.T @ aw, aw.T @ zw, float(zw @ zw)


def _prior_terms(
    lam: float, pi0: FloatArray, scales: FloatArray, p: int
) -> tuple[FloatArray, FloatArray]:
    """The prior's precision P and P·π0 on the first 10·nb columns (the rest flat)."""
    npi = pi0.shape[0]
    prec = np.zeros((p, p))
    prec[:npi, :npi] = np.diag(lam / scales**2)
    r = np.zeros(p)
    r[:npi] = lam * pi0 / scales**2
    return prec, r


def _cv_scores(
    a: FloatArray,
    tgt: FloatArray,
    w: FloatArray,
    train: NDArray[np.bool_],
    block: NDArray[np.intp],
    grid: tuple[float, ...],
    pi0: FloatArray,
    scales: FloatArray,
) -> FloatArray:
    """Per λ and joint, the block cross-validated RMS of the linear surrogate [N m]."""
    k = int(block.max()) + 1
    p = a.shape[2]
    terms = [_surrogate_terms(a, tgt, w, train & (block == b)) for b in range(k)]
    g_all = sum(t[0] for t in terms)
    h_all = sum(t[1] for t in terms)
    ridge = 1e-10 * max(float(np.max(np.diag(g_all))), 1e-300) * np.eye(p)
    out = np.zeros((len(grid), tgt.shape[1]))
    for i, lam in enumerate(grid):
        prec, r = _prior_terms(lam, pi0, scales, p)
        sse = np.zeros(tgt.shape[1])
        count = 0
        for b, (g_b, h_b, _) in enumerate(terms):
            theta = np.linalg.solve(g_all - g_b + prec + ridge, h_all - h_b + r)
            rows = train & (block == b)
            sse += np.sum((tgt[rows] - a[rows] @ theta) ** 2, axis=0)
            count += int(rows.sum())
        out[i] = np.sqrt(sse / max(count, 1))
    return out


def _evidence(
    a: FloatArray,
    tgt: FloatArray,
    w: FloatArray,
    train: NDArray[np.bool_],
    grid: tuple[float, ...],
    pi0: FloatArray,
    scales: FloatArray,
) -> FloatArray:
    """Per λ, the surrogate's log evidence on the fitted samples, up to a constant [-].

    log p(τ | λ) = −½ (χ² + λ‖(θ̂ − π0)/s‖²) − ½ log det(AᵀA + P_λ) + ½·n_π·log λ (the
    friction and rotor columns with a flat prior, a constant).
    """
    p = a.shape[2]
    g, h, zz = _surrogate_terms(a, tgt, w, train)
    ridge = 1e-10 * max(float(np.max(np.diag(g))), 1e-300) * np.eye(p)
    out = np.zeros(len(grid))
    npi = pi0.shape[0]
    for i, lam in enumerate(grid):
        prec, r = _prior_terms(lam, pi0, scales, p)
        hess = g + prec + ridge
        theta = np.linalg.solve(hess, h + r)
        chi2 = zz - 2.0 * float(theta @ h) + float(theta @ g @ theta)
        chi2 += lam * float(np.sum(((theta[:npi] - pi0) / scales) ** 2))
        out[i] = -0.5 * chi2 - 0.5 * float(np.linalg.slogdet(hess)[1])
        out[i] += 0.5 * npi * math.log(lam)
    return out


def _select(
    s: IdentificationSettings,
    logs: list[Log],
    data: PreparedData,
    train: NDArray[np.bool_],
    pieces: list[tuple[int, int]],
    columns: Any,
    weights: Any,
    y: FloatArray,
    active: NDArray[np.intp],
    pi0: FloatArray,
    scales: FloatArray,
    inertial: bool,
    *,
    choose_sign: bool = True,
) -> tuple[PreparedData, Selection]:
    """Choose λ and the Coulomb sign per joint from the fitted samples (:class:`Selection`)."""
    import dataclasses

    nv = data.q.shape[1]
    rule = s.prior_weight if isinstance(s.prior_weight, str) else "fixed"
    if rule != "fixed" and inertial:
        grid = CV_WEIGHTS
    else:
        grid = (DEFAULT_PRIOR_WEIGHT if isinstance(s.prior_weight, str) else s.prior_weight,)
    candidates: tuple[tuple[float, float], ...]
    if s.sign_velocity == "auto" and choose_sign:
        candidates = SIGN_CANDIDATES
    else:  # the given sign, or the data's when the friction is held (its own sign rules)
        eps0 = float(np.asarray(data.sign_velocity).flat[0])
        candidates = ((eps0, float(np.asarray(data.dead_band).flat[0])),)
    block = _blocks(train, pieces, CV_BLOCKS)
    prior = pi0 if inertial else pi0[:0]
    sc = scales if inertial else scales[:0]

    def surrogate(d: PreparedData) -> tuple[FloatArray, FloatArray, FloatArray]:
        yf, tgt, xb = columns(d)
        a = np.concatenate([y, yf[:, :, active]], axis=2) if inertial else yf[:, :, active]
        return a, tgt, weights(tgt, xb)

    signs: list[PreparedData] = []
    per = np.zeros((len(candidates), nv))
    for eps, band in candidates:
        if eps == data.sign_velocity and band == data.dead_band:
            d = data
        else:
            d = dataclasses.replace(
                data,
                sign=_prepare_logs(logs, dataclasses.replace(s, sign_velocity=eps, dead_band=band))[
                    0
                ].sign,
                sign_velocity=eps,
                dead_band=band,
            )
        signs.append(d)
        a, tgt, w = surrogate(d)
        sc_m = _cv_scores(a, tgt, w, train, block, grid, prior, sc)
        per[len(signs) - 1] = sc_m[int(np.argmin(sc_m.mean(axis=1)))]
    pick = np.argmin(per, axis=0)
    sign = np.column_stack([signs[int(m)].sign[:, j] for j, m in enumerate(pick)])
    eps_j = np.array([candidates[int(m)][0] for m in pick])
    band_j = np.array([candidates[int(m)][1] for m in pick])
    chosen = dataclasses.replace(data, sign=sign, sign_velocity=eps_j, dead_band=band_j)
    a, tgt, w = surrogate(chosen)
    if rule == "evidence" and len(grid) > 1:
        scores = _evidence(a, tgt, w, train, grid, prior, sc)
        lam = grid[int(np.argmax(scores))]
    else:
        scores = _cv_scores(a, tgt, w, train, block, grid, prior, sc).mean(axis=1)
        lam = grid[int(np.argmin(scores))]
    return chosen, Selection(
        rule=rule if len(grid) > 1 else "fixed",
        weights=np.array(grid, dtype=np.float64),
        scores=np.asarray(scores, dtype=np.float64),
        prior_weight=float(lam),
        sign_candidates=tuple(candidates),
        sign_scores=per,
        sign_velocity=eps_j,
        dead_band=band_j,
    )


def prepare_as_fitted(
    logs: Log | list[Log], result: IdentificationResult
) -> tuple[PreparedData, list[tuple[int, int]]]:
    """The samples of ``logs`` prepared as the fit of ``result`` saw them.

    :func:`prepare_data` of every log (stacked) with ``result.settings``, and the
    Coulomb sign column of each joint as the fit chose it (:class:`Selection`), so that
    ``model_torque(result.robot, data)`` reproduces the fit's RMS. Also the rows of each
    log (start, stop).
    """
    import dataclasses

    logs = logs if isinstance(logs, list) else [logs]
    s = result.settings
    data, _, pieces = _prepare_logs(logs, s)
    sel = result.selection
    if sel is None:
        return data, pieces
    cols = []
    cache: dict[tuple[float, float], FloatArray] = {}
    for j, (eps, band) in enumerate(zip(sel.sign_velocity, sel.dead_band, strict=True)):
        key = (float(eps), float(band))
        if key not in cache:
            d = _prepare_logs(logs, dataclasses.replace(s, sign_velocity=key[0], dead_band=key[1]))
            cache[key] = d[0].sign
        cols.append(cache[key][:, j])
    return (
        dataclasses.replace(
            data,
            sign=np.column_stack(cols),
            sign_velocity=np.asarray(sel.sign_velocity, dtype=np.float64),
            dead_band=np.asarray(sel.dead_band, dtype=np.float64),
        ),
        pieces,
    )


def _prepare_logs(
    logs: list[Log], s: IdentificationSettings
) -> tuple[PreparedData, list[str], list[tuple[int, int]]]:
    """:func:`prepare_data` of every log, stacked; the rows of each log (start, stop)."""
    parts = []
    notes: list[str] = []
    for lg in logs:
        d, n = prepare_data(lg, s)
        parts.append(d)
        notes += n
    if len(parts) == 1:
        return parts[0], notes, [(0, len(parts[0].t))]
    pieces = []
    start = 0
    for d in parts:
        pieces.append((start, start + len(d.t)))
        start += len(d.t)
    first = parts[0]
    stacked = PreparedData(
        t=np.concatenate([d.t for d in parts]),
        q=np.concatenate([d.q for d in parts]),
        velocity=np.concatenate([d.velocity for d in parts]),
        acceleration=np.concatenate([d.acceleration for d in parts]),
        tau=np.concatenate([d.tau for d in parts]),
        sign=np.concatenate([d.sign for d in parts]),
        measured_velocity=all(d.measured_velocity for d in parts),
        sign_velocity=first.sign_velocity,
        dead_band=first.dead_band,
    )
    return stacked, notes, pieces


def _split_logs(
    t: FloatArray, pieces: list[tuple[int, int]], validation: Any, s: IdentificationSettings
) -> tuple[NDArray[np.bool_], NDArray[np.bool_], str, tuple[float, float] | None]:
    """:func:`_split_masks` of one log; of several, the time split holds out each one's end."""
    if len(pieces) == 1:
        return _split_masks(t, validation, s)
    if validation is None or validation == "none":
        return np.ones(t.shape, bool), np.zeros(t.shape, bool), "none", None
    if validation != "time":
        raise InvalidParameterError(
            f"validation={validation!r} with {len(pieces)} logs: a phase window (t0, t1) "
            "names the times of one log; use 'time' (hold out the end of each log) or None.",
            name="validation",
            value=validation,
        )
    train = np.ones(t.shape, bool)
    for a, b in pieces:
        tr, _, _, _ = _split_masks(t[a:b], "time", s)
        train[a:b] = tr
    return train, ~train, "time", None


def _split_masks(
    t: FloatArray, validation: Any, s: IdentificationSettings
) -> tuple[NDArray[np.bool_], NDArray[np.bool_], str, tuple[float, float] | None]:
    if validation is None or validation == "none":
        return np.ones(t.shape, bool), np.zeros(t.shape, bool), "none", None
    if isinstance(validation, str):
        if validation != "time":
            raise InvalidParameterError(
                f"validation={validation!r} is not understood; use 'time' (hold out the last "
                f"{s.validation_fraction:.0%}), a window (t0, t1) [s], or None.",
                name="validation",
                value=validation,
            )
        t_split = t[0] + (1.0 - s.validation_fraction) * (t[-1] - t[0])
        window = (float(t_split), float(t[-1]))
        kind = "time"
    else:
        try:
            t0, t1 = (float(x) for x in validation)
        except (TypeError, ValueError):
            raise InvalidParameterError(
                f"validation={validation!r} is not understood; a phase split is a window "
                "(t0, t1) [s] of the log's time.",
                name="validation",
                value=validation,
            ) from None
        if not (t1 > t0):
            raise InvalidParameterError(
                f"validation window {validation!r} needs t1 > t0.",
                name="validation",
                value=validation,
            )
        window = (t0, t1)
        kind = "phase"
    val = (t >= window[0]) & (t <= window[1])
    train = ~val
    if val.sum() < 2 or train.sum() < 2:
        raise InvalidParameterError(
            f"The validation window {window} [s] leaves {int(train.sum())} fitted and "
            f"{int(val.sum())} held-out samples of the log's {t[0]:.3f}-{t[-1]:.3f} s; pick a "
            "window inside the log that leaves most of it for the fit.",
            name="validation",
            value=validation,
        )
    return train, val, kind, window


def _prior_scales(pi0: FloatArray) -> FloatArray:
    """Per-parameter scale s of the prior (module docstring) [kg, kg m, kg m²]."""
    masses = pi0[0::10]
    floor = 1e-3 * max(float(masses.sum()), 1e-6)
    scales = np.empty_like(pi0)
    for b, m in enumerate(masses):
        mb = max(float(m), floor)
        scales[10 * b] = mb
        scales[10 * b + 1 : 10 * b + 4] = mb * PRIOR_LENGTH
        scales[10 * b + 4 : 10 * b + 10] = mb * PRIOR_LENGTH**2
    return scales


def _theta_of(pi: FloatArray, where: str) -> FloatArray:
    """Log-Cholesky parameters of a body, nudging a degenerate (singular J) body inside."""
    from ismo.identification.consistency import (
        parameters_from_pseudo_inertia,
        pseudo_inertia,
    )

    j = pseudo_inertia(pi)
    eig = np.linalg.eigvalsh(j)
    if eig[0] <= 1e-9 * max(eig[-1], 1e-12):
        j = j + (1e-6 * max(eig[-1], 1e-6) - min(eig[0], 0.0)) * np.eye(4)
        pi = parameters_from_pseudo_inertia(j)
    return log_cholesky_from_parameters(pi, where=where)


def _pi_of(theta: FloatArray, nb: int) -> tuple[FloatArray, FloatArray]:
    """Stacked π(θ) and its block-diagonal Jacobian."""
    pi = np.empty(10 * nb)
    jac = np.zeros((10 * nb, 10 * nb))
    # Clip the exponents: a trial step of the solver must not overflow e^(2α + 2d).
    theta = theta.copy()
    for b in range(nb):
        theta[10 * b : 10 * b + 4] = np.clip(theta[10 * b : 10 * b + 4], -_EXP_LIMIT, _EXP_LIMIT)
    for b in range(nb):
        sl = slice(10 * b, 10 * b + 10)
        pb, jb = parameters_from_log_cholesky(theta[sl], jacobian=True)
        pi[sl] = pb
        jac[sl, sl] = jb
    return pi, jac


def _consistent_fit(
    r_mat: FloatArray,
    z: FloatArray,
    theta0: FloatArray,
    phi0: FloatArray,
    pi0: FloatArray,
    scales: FloatArray,
    weight: float,
    max_iterations: int,
) -> tuple[FloatArray, FloatArray]:
    """Minimise ‖R [π(θ); φ] − z‖² + λ‖(π(θ) − π0)/s‖² over (θ, φ)."""
    import scipy.optimize  # imported where first needed: `import ismo` stays light

    nb = theta0.shape[0] // 10
    npi = 10 * nb
    sq = math.sqrt(weight)

    def split(x: FloatArray) -> tuple[FloatArray, FloatArray]:
        return x[:npi], x[npi:]

    def fun(x: FloatArray) -> FloatArray:
        th, phi = split(x)
        pi, _ = _pi_of(th, nb)
        return np.concatenate([r_mat @ np.concatenate([pi, phi]) - z, sq * (pi - pi0) / scales])

    def jac(x: FloatArray) -> FloatArray:
        th, _ = split(x)
        _, dpi = _pi_of(th, nb)
        top = np.hstack([r_mat[:, :npi] @ dpi, r_mat[:, npi:]])
        bottom = np.hstack([sq * dpi / scales[:, None], np.zeros((npi, x.shape[0] - npi))])
        return np.vstack([top, bottom])

    x0 = np.concatenate([theta0, phi0])
    sol = scipy.optimize.least_squares(
        fun,
        x0,
        jac=jac,
        method="trf",
        tr_solver="exact",
        x_scale="jac",
        max_nfev=max_iterations,
        xtol=1e-10,
        ftol=1e-10,
        gtol=1e-10,
    )
    th, phi = split(sol.x)
    pi, _ = _pi_of(th, nb)
    return pi, phi


def _robot_with(
    robot: Robot, pi: FloatArray | None, friction: Friction, extra: tuple[int, Any] | None = None
) -> Robot:
    """A new Robot with the body parameters π (None: keep) and friction; input unmutated."""
    model = pin.Model(robot.model)
    if pi is not None:
        for b in range(robot.nv):
            model.inertias[b + 1] = pin.Inertia.FromDynamicParameters(pi[10 * b : 10 * b + 10])
    if extra is not None:
        jid, inertia = extra
        model.inertias[jid] = model.inertias[jid] + inertia
    out = Robot(
        model,
        joint_limits=robot.joint_limits,
        friction=friction,
        source=f"identified:{robot.source}",
        check_inertia=True,
    )
    return out


def _rms(err: FloatArray, mask: NDArray[np.bool_]) -> FloatArray:
    return np.sqrt(np.mean(err[mask] ** 2, axis=0))


def _prediction_std(
    x: FloatArray, cov: FloatArray, train: NDArray[np.bool_], val: NDArray[np.bool_]
) -> tuple[FloatArray, FloatArray | None]:
    """Per-joint RMS of √(x_k Σ x_kᵀ) [N m] on the fitted and the held-out samples.

    Args:
        x: the regressor of the unknowns, shape (N, nv, p) [N m per unit].
        cov: their posterior covariance Σ, shape (p, p) [unit²].
        train: the fitted samples, shape (N,).
        val: the held-out samples, shape (N,).
    """
    sd = np.sqrt(np.maximum(np.einsum("tjk,tjk->tj", x @ cov, x), 0.0))
    return _rms(sd, train), (_rms(sd, val) if val.any() else None)


_FRICTION_TERMS = (
    ("viscous", "N m s/rad"),
    ("coulomb", "N m"),
    ("offset", "N m"),
    ("armature", "kg m^2"),
)


# ---------------------------------------------------------------------- the entry point
def identify(
    robot: Robot,
    log: Log | str | Path | list[Log | str | Path] | tuple[Log | str | Path, ...],
    *,
    friction: Literal["fit", "robot", "none"] | Friction = "fit",
    payload_frame: str | None = None,
    validation: Literal["time"] | tuple[float, float] | None = "time",
    inertial: bool = True,
    settings: IdentificationSettings | None = None,
    armature: Literal["fit", "robot"] = "fit",
) -> IdentificationResult:
    """Identify a physically consistent model from a free-motion log (module docstring).

    Args:
        robot: the starting model (URDF values are the prior); not mutated.
        log: the log (an :class:`ismo.Log`, or a path read with :func:`ismo.read_log`),
            free motion: no contact, no external torque; or a list of logs fitted
            together (each prepared on its own timing and filtered on its own; cut a
            segment with :meth:`ismo.Log.rows`).
        friction: ``"fit"`` (viscous + smooth Coulomb + offset per joint), ``"robot"``
            (hold ``robot.friction`` fixed), ``"none"`` (no friction), or a
            :class:`ismo.Friction` to hold fixed.
        payload_frame: identify a payload at this frame instead, with the model and its
            friction (``robot.friction``, or the given Friction) held fixed.
        validation: ``"time"`` (hold out the last ``validation_fraction``), a phase window
            ``(t0, t1)`` [s] held out, or None (fit on the whole log).
        inertial: fit the inertial parameters; False holds the URDF's and fits friction
            only.
        settings: filter, prior and threshold settings.
        armature: ``"fit"`` (a rotor inertia b_j ≥ 0 per moving joint, the constant
            diagonal of M(q) that a motor behind the gear adds, fitted with the inertials;
            a negative fit is clamped to 0, as friction is) or ``"robot"`` (hold
            ``robot.armature``). With ``inertial=False`` it is held.

    Returns:
        The identified model, its parameters with standard deviations, the condition
        number, and the per-joint RMS on the fitted and held-out samples.

    Raises:
        IdentificationError: the log's joints do not match the robot, it is too short or
            has too few equations, or nothing is left to fit.
        UnknownFrameError: ``payload_frame`` is not a frame of the robot.

    Warns:
        PoorExcitationWarning: the condition number exceeds ``condition_warning``.
        UserWarning: a fitted viscous/Coulomb coefficient was negative and was clamped,
            a joint did not move, or the log had no velocity.
    """
    s = settings or IdentificationSettings()
    logs = [_check_log(robot, x) for x in (log if isinstance(log, (list, tuple)) else [log])]
    if not logs:
        raise InvalidParameterError("identify needs at least one log.", name="log", value=log)
    source = " + ".join(x.source for x in logs)
    duration = float(sum(x.duration for x in logs))
    if payload_frame is not None and not robot.model.existFrame(payload_frame):
        frames = [f.name for f in robot.model.frames]
        raise UnknownFrameError(payload_frame, frames, source=robot.source or None)
    if not (isinstance(friction, Friction) or friction in ("fit", "robot", "none")):
        raise InvalidParameterError(
            f"friction={friction!r} is not understood; use 'fit', 'robot', 'none' or an "
            "ismo.Friction to hold fixed.",
            name="friction",
            value=friction,
        )
    if isinstance(friction, Friction) and friction.nv != robot.nv:
        raise InvalidParameterError(
            f"The given friction has {friction.nv} joints, the robot {robot.nv}.",
            name="friction",
            value=friction,
        )
    data, notes, pieces = _prepare_logs(logs, s)
    messages: list[str] = []
    for note in notes:
        warnings.warn(note, UserWarning, stacklevel=2)
        messages.append(note)
    train, val, kind, window = _split_logs(data.t, pieces, validation, s)
    split = Split(kind, window, int(train.sum()), int(val.sum()))
    nv = robot.nv
    names = robot.joint_names
    moving = np.ptp(data.q, axis=0) >= s.min_motion
    unidentified = tuple(n for n, m in zip(names, moving, strict=True) if not m)
    if unidentified:
        msg = (
            f"Joints {list(unidentified)} move less than {s.min_motion:g} rad peak-to-peak in "
            f"{source!r}: their friction is not fitted and is reported as unidentified."
        )
        warnings.warn(msg, UserWarning, stacklevel=2)
        messages.append(msg)

    if payload_frame is not None:
        fixed = friction if isinstance(friction, Friction) else robot.friction
        return _identify_payload(
            robot, source, data, payload_frame, fixed, train, val, split, unidentified, s, messages
        )

    if armature not in ("fit", "robot"):
        raise InvalidParameterError(
            f"armature={armature!r} is not understood; use 'fit' or 'robot' (hold "
            "robot.armature, e.g. from a model file).",
            name="armature",
            value=armature,
        )
    y = joint_torque_regressor(robot, data.q, data.velocity, data.acceleration)
    fit_friction = friction == "fit"
    fit_armature = armature == "fit" and inertial
    if isinstance(friction, Friction):
        prior_friction = friction
    elif friction == "none":
        prior_friction = Friction.none(nv)
    else:
        prior_friction = robot.friction
    # Friction columns fitted: every term of every moving joint.
    # Rotor inertia columns after them: b_j q̈_j (the diagonal b adds to M(q)).
    cols = [k * nv + j for k in range(3) for j in range(nv) if moving[j]] if fit_friction else []
    cols += [3 * nv + j for j in range(nv) if moving[j]] if fit_armature else []
    active = np.array(cols, dtype=np.intp)
    y_arm = np.zeros((len(data.t), nv, nv))
    y_arm[:, np.arange(nv), np.arange(nv)] = data.acceleration
    pi0 = standard_parameters(robot)
    base = base_parameters(robot) if inertial else None
    spanned = np.zeros(nv, dtype=bool)
    if fit_armature and base is not None:
        # A rotor inertia the base parameters already span (its armature adds to M what a
        # link inertia adds too) is fitted, since the links' physical consistency may not
        # hold it, but the data cannot tell it apart: it is left out of the condition
        # number and reported as unidentified.
        spanned = _spanned(y[:, :, base.independent], y_arm)
    prior_phi = np.concatenate(
        [prior_friction.viscous, prior_friction.coulomb, prior_friction.offset, robot.armature]
    )
    held = np.setdiff1d(np.arange(4 * nv), active)
    scales = _prior_scales(pi0)

    def columns(d: PreparedData) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(all friction + rotor columns, the target τ − held terms, the unknowns' columns)."""
        yf = friction_regressor(d.velocity, d.sign_velocity, sign=d.sign)
        yf = np.concatenate([yf, y_arm], axis=2)
        if fit_friction:
            fixed = yf[:, :, held] @ prior_phi[held]
        else:
            held_arm = held[held >= 3 * nv]
            fixed = _friction_torque(prior_friction, d) + yf[:, :, held_arm] @ prior_phi[held_arm]
        tgt = d.tau - fixed
        if base is not None:
            inertial_cols = y[:, :, base.independent]
        else:
            tgt = tgt - y @ pi0
            inertial_cols = np.zeros((len(d.t), nv, 0))
        return yf, tgt, np.concatenate([inertial_cols, yf[:, :, active]], axis=2)

    def weights(tgt: FloatArray, xb: FloatArray) -> FloatArray:
        """Step 3: per-joint 1/σ_j from an ordinary least-squares fit on the fitted samples."""
        coef = _solve_gram(xb[train].reshape(-1, xb.shape[2]), tgt[train].reshape(-1))
        res = tgt[train] - xb[train] @ coef
        sig = np.sqrt(np.mean(res**2, axis=0))
        sig = np.maximum(sig, 1e-6 * np.maximum(np.sqrt(np.mean(tgt**2, axis=0)), 1e-3))
        return np.asarray(1.0 / sig, dtype=np.float64)

    n_unknown = (0 if base is None else base.count) + active.shape[0]
    if n_unknown == 0:
        raise IdentificationError(
            "Nothing to identify: inertial=False, and no friction is fitted (friction is held "
            "fixed or no joint moves)."
        )
    if train.sum() * nv < 3 * n_unknown:
        raise IdentificationError(
            f"The log {source!r} gives {int(train.sum()) * nv} equations for {n_unknown} "
            f"unknowns after filtering and the split ({duration:.3g} s); record a longer "
            "log (at least 3 equations per unknown)."
        )
    selection: Selection | None = None
    if s.prior_weight in ("cv", "evidence") or (s.sign_velocity == "auto" and fit_friction):
        data, selection = _select(
            s, logs, data, train, pieces, columns, weights, y, active, pi0, scales, inertial,
            choose_sign=fit_friction,
        )  # fmt: skip
        messages.append(selection.summary(names))
    yf_all, target, x_b = columns(data)
    w = weights(target, x_b)
    n_inertial = 0 if base is None else base.count
    distinct = np.array(
        [k for k in range(x_b.shape[2])
         if k < n_inertial or not (active[k - n_inertial] >= 3 * nv
                                   and spanned[active[k - n_inertial] - 3 * nv])],
        dtype=np.intp,
    )  # fmt: skip
    cond = condition_number(x_b[:, :, distinct])
    if not cond <= s.condition_warning:
        msg = (
            f"The log {source!r} excites the parameters poorly: condition number "
            f"{cond:.4g} > {s.condition_warning:g} (a well-excited log, such as the Gaz et al. "
            "Panda trajectory, gives about 17). Use an exciting trajectory (ismo excite); "
            "parameters marked unidentified come from the prior."
        )
        warnings.warn(msg, PoorExcitationWarning, stacklevel=2)
        messages.append(msg)
    # Standard deviations: the posterior of the weighted least squares with the prior.
    a_w = (x_b[train] * w[None, :, None]).reshape(-1, n_unknown)
    info = a_w.T @ a_w
    lam_prior = selection.prior_weight if selection is not None else float(s.prior_weight)
    prior_sd = np.full(n_unknown, np.inf)
    prior_info = np.zeros((n_unknown, n_unknown))
    if base is not None and lam_prior > 0.0:
        ks = base.matrix() * _prior_scales(pi0)
        prior_cov = ks @ ks.T / lam_prior
        nb_ = base.count
        prior_sd[:nb_] = np.sqrt(np.diag(prior_cov))
        prior_info[:nb_, :nb_] = np.linalg.pinv(prior_cov, hermitian=True)
    ridge = 1e-12 * max(float(np.max(np.diag(info))), 1e-300)
    cov = np.linalg.inv(info + prior_info + ridge * np.eye(n_unknown))
    std = np.sqrt(np.maximum(np.diag(cov), 0.0))
    pred_sd_train, pred_sd_val = _prediction_std(x_b, cov, train, val)
    std[std >= 0.5 / math.sqrt(ridge)] = np.inf

    phi = prior_phi.copy()
    pi_hat = pi0.copy()
    theta0 = (
        np.concatenate(
            [_theta_of(pi0[10 * b : 10 * b + 10], f"the body of {names[b]!r}") for b in range(nv)]
        )
        if inertial
        else np.zeros(0)
    )
    scales = _prior_scales(pi0)

    def fit(
        rows: NDArray[np.bool_], lam: float, free: NDArray[np.intp]
    ) -> tuple[FloatArray, FloatArray]:
        """(π, φ_free) fitted on the samples ``rows`` with prior weight ``lam``."""
        yf_free = yf_all[:, :, free]
        if not inertial:
            a_f = (yf_free[rows] * w[None, :, None]).reshape(-1, free.shape[0])
            return pi0, _solve_gram(a_f, (target[rows] * w).reshape(-1))
        x_s = np.concatenate([y, yf_free], axis=2)[rows] * w[None, :, None]
        r_mat, z = _compress(x_s.reshape(-1, x_s.shape[2]), (target[rows] * w).reshape(-1))
        return _consistent_fit(
            r_mat, z, theta0, prior_phi[free], pi0, scales, lam, s.max_iterations
        )

    lam = lam_prior
    clamped: set[int] = set()
    for _ in range(3 * nv + 1):
        free = np.array([c for c in active if c not in clamped], dtype=np.intp)
        pi_hat, phi_free = fit(train, lam, free)
        negative = [
            int(c)
            for c, val_ in zip(free, phi_free, strict=True)
            if (c < 2 * nv or c >= 3 * nv) and val_ < 0.0
        ]
        phi = prior_phi.copy()
        phi[free] = phi_free
        for c in clamped:
            phi[c] = 0.0
        if not negative:
            break
        rotors = [c for c in negative if c >= 3 * nv]
        if rotors:
            # Expected on a link-side torque sensor (the rotor is behind it): a note.
            messages.append(
                "Rotor inertia (armature) fitted negative on "
                + ", ".join(f"{names[c % nv]!r} ({float(phi[c]):.3g} kg m^2)" for c in rotors)
                + ": held at 0 (a rotor behind a link-side torque sensor adds nothing to "
                "the measured torque)."
            )
        for c in negative:
            clamped.add(c)
            if c >= 3 * nv:
                continue
            term = _FRICTION_TERMS[c // nv][0]
            msg = (
                f"The fitted {term} friction of joint {names[c % nv]!r} is negative "
                f"({float(phi[c]):.4g}); clamped to 0 and the fit repeated. Check the joint's "
                "torque sign and the log."
            )
            warnings.warn(msg, UserWarning, stacklevel=2)
            messages.append(msg)
    fric = Friction(
        viscous=phi[:nv],
        coulomb=phi[nv : 2 * nv],
        offset=phi[2 * nv : 3 * nv],
        sign_velocity=np.broadcast_to(data.sign_velocity, (nv,))
        if fit_friction
        else prior_friction.sign_velocity,
        dead_band=np.broadcast_to(data.dead_band, (nv,))
        if fit_friction
        else prior_friction.dead_band,
    )
    identified = _robot_with(robot, pi_hat if inertial else None, fric).with_armature(phi[3 * nv :])
    err = data.tau - model_torque(identified, data, regressor=y)
    rms_train = _rms(err, train)
    rms_val = _rms(err, val) if val.any() else None

    params: list[ParameterEstimate] = []
    if base is not None:
        beta = base.of(pi_hat)
        beta0 = base.of(pi0)
        units = [_unit_of(int(i)) for i in base.independent]
        for i, name in enumerate(base.names):
            params.append(
                ParameterEstimate(
                    name,
                    units[i],
                    float(beta[i]),
                    float(std[i]),
                    float(beta0[i]),
                    bool(std[i] < _IDENTIFIED_SHARE * prior_sd[i]),
                )
            )
    off = 0 if base is None else base.count
    std_of = {int(c): float(std[off + k]) for k, c in enumerate(active)}
    for k, (term, unit) in enumerate(_FRICTION_TERMS):
        for j in range(nv):
            c = k * nv + j
            fitted = c in std_of and c not in clamped
            params.append(
                ParameterEstimate(
                    f"{term}[{names[j]}]",
                    unit,
                    float(phi[c]),
                    std_of.get(c, math.inf) if fitted else math.inf,
                    float(prior_phi[c]),
                    fitted and math.isfinite(std_of.get(c, math.inf)),
                )
            )
    return IdentificationResult(
        robot=identified,
        friction=fric,
        parameters=tuple(params),
        base=base,
        condition_number=cond,
        condition_warning=s.condition_warning,
        rms_train=rms_train,
        rms_validation=rms_val,
        prediction_std_train=pred_sd_train,
        prediction_std_validation=pred_sd_val,
        split=split,
        unidentified_joints=unidentified,
        payload=None,
        settings=s,
        warnings=tuple(messages),
        joint_names=names,
        source=source,
        prior_weight=lam_prior,
        selection=selection,
    )


def _unit_of(i: int) -> str:
    from ismo.identification.regressor import PARAMETER_NAMES

    return PARAMETER_NAMES[i % 10][1]


def _payload_map(placement: Any) -> FloatArray:
    """Linear map A, shape (10, 10): π in the joint frame = A π in the payload frame."""
    rot = np.asarray(placement.rotation)
    p = np.asarray(placement.translation)

    def apply(x: FloatArray) -> FloatArray:
        m, h = x[0], x[1:4]
        i_f = np.array([[x[4], x[5], x[7]], [x[5], x[6], x[8]], [x[7], x[8], x[9]]])
        hr = rot @ h
        i_j = (
            rot @ i_f @ rot.T
            + 2.0 * float(p @ hr) * np.eye(3)
            - np.outer(hr, p)
            - np.outer(p, hr)
            + m * (float(p @ p) * np.eye(3) - np.outer(p, p))
        )
        hj = hr + m * p
        return np.array([m, *hj, i_j[0, 0], i_j[0, 1], i_j[1, 1], i_j[0, 2], i_j[1, 2], i_j[2, 2]])

    return np.column_stack([apply(e) for e in np.eye(10)])


def _identify_payload(
    robot: Robot,
    source: str,
    data: PreparedData,
    frame: str,
    fixed: Friction,
    train: NDArray[np.bool_],
    val: NDArray[np.bool_],
    split: Split,
    unidentified: tuple[str, ...],
    s: IdentificationSettings,
    messages: list[str],
) -> IdentificationResult:
    """Identify a payload at ``frame`` with the model and ``fixed`` friction held fixed."""
    model = robot.model
    fr = model.frames[model.getFrameId(frame)]
    jid = int(fr.parentJoint)
    if jid == 0:
        raise InvalidParameterError(
            f"Frame {frame!r} is fixed to the base; a payload there moves with no joint and "
            "cannot be identified. Pick a frame on the arm.",
            name="payload_frame",
            value=frame,
        )
    y = joint_torque_regressor(robot, data.q, data.velocity, data.acceleration)
    body = model.joints[jid].idx_v  # body index = joint order (one body per joint)
    a_map = _payload_map(fr.placement)
    y_p = y[:, :, 10 * body : 10 * body + 10] @ a_map
    base_tau = (
        y @ standard_parameters(robot)
        + _friction_torque(fixed, data)
        + robot.armature * data.acceleration
    )
    target = data.tau - base_tau
    a_tr = y_p[train].reshape(-1, 10)
    x_ols = _solve_gram(a_tr, target[train].reshape(-1))
    res = target[train] - y_p[train] @ x_ols
    sigma = np.maximum(np.sqrt(np.mean(res**2, axis=0)), 1e-9)
    w = 1.0 / sigma
    cond = condition_number(y_p)
    if not cond <= s.condition_warning:
        msg = (
            f"The log {source!r} excites the payload parameters poorly: condition number "
            f"{cond:.4g} > {s.condition_warning:g}; the parameters marked unidentified come "
            "from the prior (a 0.1 kg sphere of 5 cm radius at the frame)."
        )
        warnings.warn(msg, PoorExcitationWarning, stacklevel=3)
        messages.append(msg)
    a_w = (y_p[train] * w[None, :, None]).reshape(-1, 10)
    info = a_w.T @ a_w
    r_mat, z = _compress(a_w, (target[train] * w).reshape(-1))
    prior = np.asarray(pin.Inertia.FromSphere(0.1, 0.05).toDynamicParameters())
    scales = _prior_scales(np.array([1.0] + [0.0] * 9))
    prior_sd = scales / math.sqrt(PAYLOAD_PRIOR_WEIGHT)
    cov = np.linalg.inv(info + np.diag(1.0 / prior_sd**2))
    std = np.sqrt(np.maximum(np.diag(cov), 0.0))
    pred_sd_train, pred_sd_val = _prediction_std(y_p, cov, train, val)
    pi_p, _ = _consistent_fit(
        r_mat,
        z,
        log_cholesky_from_parameters(prior),
        np.zeros(0),
        prior,
        scales,
        PAYLOAD_PRIOR_WEIGHT,
        s.max_iterations,
    )
    inertia = pin.Inertia.FromDynamicParameters(pi_p)
    identified = _robot_with(robot, None, fixed, extra=(jid, fr.placement.act(inertia)))
    err = target - y_p @ pi_p
    mass = float(inertia.mass)
    payload = Payload(
        frame=frame,
        mass=mass,
        com=np.array(inertia.lever),
        inertia=np.array(inertia.inertia),
        parameters=pi_p,
        std=std,
    )
    from ismo.identification.regressor import PARAMETER_NAMES

    params = tuple(
        ParameterEstimate(
            f"{n}[payload@{frame}]",
            u,
            float(pi_p[i]),
            float(std[i]),
            float(prior[i]),
            bool(std[i] < _IDENTIFIED_SHARE * prior_sd[i]),
        )
        for i, (n, u) in enumerate(PARAMETER_NAMES)
    )
    return IdentificationResult(
        robot=identified,
        friction=fixed,
        parameters=params,
        base=None,
        condition_number=cond,
        condition_warning=s.condition_warning,
        rms_train=_rms(err, train),
        rms_validation=_rms(err, val) if val.any() else None,
        prediction_std_train=pred_sd_train,
        prediction_std_validation=pred_sd_val,
        split=split,
        unidentified_joints=unidentified,
        payload=payload,
        settings=s,
        warnings=tuple(messages),
        joint_names=robot.joint_names,
        source=source,
        prior_weight=PAYLOAD_PRIOR_WEIGHT,
    )
