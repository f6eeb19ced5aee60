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
    "DEFAULT_CONDITION_WARNING",
    "DEFAULT_PRIOR_WEIGHT",
    "IdentificationResult",
    "IdentificationSettings",
    "ParameterEstimate",
    "Payload",
    "PreparedData",
    "Split",
    "condition_number",
    "identify",
    "model_torque",
    "prepare_data",
]


#: Condition number above which :func:`identify` warns that the log is poorly excited [-].
DEFAULT_CONDITION_WARNING = 1000.0
#: Length scale of the prior's first and second moments [m].
PRIOR_LENGTH = 0.1
#: Default weight λ of the pull toward the URDF (docs/identify.md: chosen on the Gaz log) [-].
DEFAULT_PRIOR_WEIGHT = 1e5
#: Weight of the payload's prior (a 0.1 kg sphere of 5 cm radius, scales 1 kg, 0.1 m) [-].
PAYLOAD_PRIOR_WEIGHT = 1.0
#: A parameter counts as identified when the data shrinks its prior std below this share.
_IDENTIFIED_SHARE = 0.5
#: Bound of the log-Cholesky exponents α, d_i during the fit [-] (e^40 ≈ 2e17).
_EXP_LIMIT = 20.0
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
            sign (:func:`ismo.model.friction.signum`).
        dead_band: δ of the Coulomb sign's dead band [rad/s]: the sign is 0 while
            |q̇| ≤ δ (:class:`ismo.Friction`); 0 is none.
        prior_weight: λ, the weight of the pull toward the URDF's parameters [-]. With
            the scales s of the module docstring, λ = 1e5 believes the URDF's masses to
            about 0.3 % and its moments to about 0.3 % of m·(0.1 m)²; small λ fits the
            log more closely and extrapolates worse (docs/identify.md).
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
            (τ_{k−1} + τ_k)/2. Leave False for measured (sensor) torques.
    """

    cutoff: float = 5.0
    filter_order: int = 4
    sign_velocity: float = 0.02
    dead_band: float = 0.0
    prior_weight: float = DEFAULT_PRIOR_WEIGHT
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
            object.__setattr__(self, name, nonnegative_scalar(name, getattr(self, name)))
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
        sign_velocity: the ε of ``sign`` [rad/s] (the settings' ``sign_velocity``).
        dead_band: the δ of ``sign`` [rad/s] (the settings' ``dead_band``).
    """

    t: FloatArray
    q: FloatArray
    velocity: FloatArray
    acceleration: FloatArray
    tau: FloatArray
    sign: FloatArray
    measured_velocity: bool
    sign_velocity: float
    dead_band: float = 0.0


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
        source: the log the model was identified from.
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
        t_log, (q, tau_log, _, v_log) = resample_uniform(t_log, dt, q, tau_log, None, v_log)
        notes.append(
            f"The log {log.source!r} is not on a uniform grid; it was resampled to dt = "
            f"{dt:.6g} s for the filter."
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
    sign = scipy.signal.sosfiltfilt(sos, signum(v_raw, s.sign_velocity, s.dead_band), axis=0)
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
            sign_velocity=float(s.sign_velocity),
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


_FRICTION_TERMS = (("viscous", "N m s/rad"), ("coulomb", "N m"), ("offset", "N m"))


# ---------------------------------------------------------------------- the entry point
def identify(
    robot: Robot,
    log: Log | str | Path,
    *,
    friction: Literal["fit", "robot", "none"] | Friction = "fit",
    payload_frame: str | None = None,
    validation: Literal["time"] | tuple[float, float] | None = "time",
    inertial: bool = True,
    settings: IdentificationSettings | None = None,
) -> IdentificationResult:
    """Identify a physically consistent model from a free-motion log (module docstring).

    Args:
        robot: the starting model (URDF values are the prior); not mutated.
        log: the log (an :class:`ismo.Log`, or a path read with :func:`ismo.read_log`),
            free motion: no contact, no external torque.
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
    log = _check_log(robot, log)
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
    data, notes = prepare_data(log, s)
    messages: list[str] = []
    for note in notes:
        warnings.warn(note, UserWarning, stacklevel=2)
        messages.append(note)
    train, val, kind, window = _split_masks(data.t, validation, s)
    split = Split(kind, window, int(train.sum()), int(val.sum()))
    nv = robot.nv
    names = robot.joint_names
    moving = np.ptp(data.q, axis=0) >= s.min_motion
    unidentified = tuple(n for n, m in zip(names, moving, strict=True) if not m)
    if unidentified:
        msg = (
            f"Joints {list(unidentified)} move less than {s.min_motion:g} rad peak-to-peak in "
            f"{log.source!r}: their friction is not fitted and is reported as unidentified."
        )
        warnings.warn(msg, UserWarning, stacklevel=2)
        messages.append(msg)

    if payload_frame is not None:
        fixed = friction if isinstance(friction, Friction) else robot.friction
        return _identify_payload(
            robot, log, data, payload_frame, fixed, train, val, split, unidentified, s, messages
        )

    y = joint_torque_regressor(robot, data.q, data.velocity, data.acceleration)
    fit_friction = friction == "fit"
    if isinstance(friction, Friction):
        prior_friction = friction
    elif friction == "none":
        prior_friction = Friction.none(nv)
    else:
        prior_friction = robot.friction
    # Friction columns fitted: every term of every moving joint.
    cols = [k * nv + j for k in range(3) for j in range(nv) if moving[j]] if fit_friction else []
    active = np.array(cols, dtype=np.intp)
    yf_all = friction_regressor(data.velocity, s.sign_velocity, sign=data.sign)
    prior_phi = np.concatenate(
        [prior_friction.viscous, prior_friction.coulomb, prior_friction.offset]
    )
    if fit_friction:
        fixed_fric = (
            yf_all[:, :, np.setdiff1d(np.arange(3 * nv), active)]
            @ prior_phi[np.setdiff1d(np.arange(3 * nv), active)]
        )
    else:
        fixed_fric = _friction_torque(prior_friction, data)
    target = data.tau - fixed_fric
    pi0 = standard_parameters(robot)
    base = base_parameters(robot) if inertial else None
    if base is not None:
        inertial_cols = y[:, :, base.independent]
    else:
        target = target - y @ pi0
        inertial_cols = np.zeros((len(data.t), nv, 0))
    n_unknown = inertial_cols.shape[2] + active.shape[0]
    if n_unknown == 0:
        raise IdentificationError(
            "Nothing to identify: inertial=False, and no friction is fitted (friction is held "
            "fixed or no joint moves)."
        )
    if train.sum() * nv < 3 * n_unknown:
        raise IdentificationError(
            f"The log {log.source!r} gives {int(train.sum()) * nv} equations for {n_unknown} "
            f"unknowns after filtering and the split ({log.duration:.3g} s); record a longer "
            "log (at least 3 equations per unknown)."
        )
    x_b = np.concatenate([inertial_cols, yf_all[:, :, active]], axis=2)
    # Step 3: per-joint weights from an ordinary least-squares fit on the fitted samples.
    a_tr = x_b[train].reshape(-1, n_unknown)
    b_tr = target[train].reshape(-1)
    x_ols = _solve_gram(a_tr, b_tr)
    res = target[train] - x_b[train] @ x_ols
    sigma = np.sqrt(np.mean(res**2, axis=0))
    sigma = np.maximum(sigma, 1e-6 * np.maximum(np.sqrt(np.mean(target**2, axis=0)), 1e-3))
    w = 1.0 / sigma
    cond = condition_number(x_b)
    if not cond <= s.condition_warning:
        msg = (
            f"The log {log.source!r} excites the parameters poorly: condition number "
            f"{cond:.4g} > {s.condition_warning:g} (a well-excited log, such as the Gaz et al. "
            "Panda trajectory, gives about 17). Use an exciting trajectory (ismo excite); "
            "parameters marked unidentified come from the prior."
        )
        warnings.warn(msg, PoorExcitationWarning, stacklevel=2)
        messages.append(msg)
    # Standard deviations: the posterior of the weighted least squares with the prior.
    a_w = (x_b[train] * w[None, :, None]).reshape(-1, n_unknown)
    info = a_w.T @ a_w
    lam_prior = float(s.prior_weight)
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

    lam = float(s.prior_weight)
    clamped: set[int] = set()
    for _ in range(2 * nv + 1):
        free = np.array([c for c in active if c not in clamped], dtype=np.intp)
        pi_hat, phi_free = fit(train, lam, free)
        negative = [
            int(c) for c, val_ in zip(free, phi_free, strict=True) if c < 2 * nv and val_ < 0.0
        ]
        phi = prior_phi.copy()
        phi[free] = phi_free
        for c in clamped:
            phi[c] = 0.0
        if not negative:
            break
        for c in negative:
            term = _FRICTION_TERMS[c // nv][0]
            msg = (
                f"The fitted {term} friction of joint {names[c % nv]!r} is negative "
                f"({float(phi[c]):.4g}); clamped to 0 and the fit repeated. Check the joint's "
                "torque sign and the log."
            )
            warnings.warn(msg, UserWarning, stacklevel=2)
            messages.append(msg)
            clamped.add(c)
    fric = Friction(
        viscous=phi[:nv],
        coulomb=phi[nv : 2 * nv],
        offset=phi[2 * nv :],
        sign_velocity=np.full(nv, s.sign_velocity)
        if fit_friction
        else prior_friction.sign_velocity,
        dead_band=np.full(nv, s.dead_band) if fit_friction else prior_friction.dead_band,
    )
    identified = _robot_with(robot, pi_hat if inertial else None, fric)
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
        source=log.source,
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
    log: Log,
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
    base_tau = y @ standard_parameters(robot) + _friction_torque(fixed, data)
    target = data.tau - base_tau
    a_tr = y_p[train].reshape(-1, 10)
    x_ols = _solve_gram(a_tr, target[train].reshape(-1))
    res = target[train] - y_p[train] @ x_ols
    sigma = np.maximum(np.sqrt(np.mean(res**2, axis=0)), 1e-9)
    w = 1.0 / sigma
    cond = condition_number(y_p)
    if not cond <= s.condition_warning:
        msg = (
            f"The log {log.source!r} excites the payload parameters poorly: condition number "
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
        source=log.source,
    )
