"""Score a model on a log: per-joint RMS and relative error of the torque prediction.

:func:`validate` compares the torque a model predicts from a log's motion with the
torque the log measured (free motion: no contact), in one of two protocols:

``"band"`` (default)
    ismo's own: :func:`ismo.identification.identify.prepare_data` with the given
    :class:`~ismo.identification.identify.IdentificationSettings` (zero-phase
    Butterworth of q̇ and τ at ``cutoff``, q̈ from the filtered q̇, trimmed and decimated),
    prediction by :func:`~ismo.identification.identify.model_torque`: exactly the figures
    :func:`ismo.identify` reports for its held-out samples.
``"raw"``
    the measured torque **unfiltered**; q̇ filtered zero-phase (Butterworth of
    ``filter_order`` at ``cutoff``), q̈ the central difference of the filtered q̇ on
    the samples' own times, filtered again; friction evaluated on the filtered q̇. With
    ``filter_order = 5`` and a cut-off of 0.15 of the Nyquist frequency this is the
    protocol of ``filterData.m`` / ``validate_dynamic_params.m`` of
    ``shamilmamedov/dynamic_calibration`` (:func:`raw_cutoff` gives the cut-off).

Both report the RMS error per joint [N m] and the relative error
100·‖τ_m − τ_p‖ / ‖τ_m‖ [%] per joint (the norm over the samples).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from ismo._types import FloatArray
from ismo.errors import IdentificationError, InvalidParameterError
from ismo.identification.identify import (
    IdentificationSettings,
    _check_log,
    model_torque,
    prepare_data,
)
from ismo.identification.regressor import (
    friction_regressor,
    joint_torque_regressor,
    standard_parameters,
)
from ismo.io.logs import Log
from ismo.model.robot import Robot

__all__ = ["PROTOCOLS", "ValidationResult", "raw_cutoff", "relative_error", "validate"]

#: The protocols of :func:`validate`.
PROTOCOLS = ("band", "raw")


@dataclass(frozen=True)
class ValidationResult:
    """A model's torque prediction on a log (:func:`validate`).

    Attributes:
        t: sample times [s], shape (N,).
        measured: the measured torque as compared [N m], shape (N, n) (filtered in the
            ``"band"`` protocol, as logged in ``"raw"``).
        predicted: the model's torque [N m], shape (N, n).
        rms: per-joint RMS of ``measured − predicted`` [N m], shape (n,).
        relative_error: per-joint 100·‖measured − predicted‖ / ‖measured‖ [%], shape (n,).
        protocol: ``"band"`` or ``"raw"``.
        cutoff: the filter's cut-off [Hz].
        joint_names: the joint of each column.
        source: the log.
    """

    t: FloatArray
    measured: FloatArray
    predicted: FloatArray
    rms: FloatArray
    relative_error: FloatArray
    protocol: str
    cutoff: float
    joint_names: tuple[str, ...]
    source: str

    def __post_init__(self) -> None:
        """Check that every per-sample and per-joint array has the right shape."""
        n = len(self.joint_names)
        shape = (self.t.shape[0], n)
        if self.measured.shape != shape or self.predicted.shape != shape:
            raise InvalidParameterError(
                f"ValidationResult: measured {self.measured.shape} and predicted "
                f"{self.predicted.shape} must both be {shape}.",
                name="measured",
                value=self.measured.shape,
            )
        if self.rms.shape != (n,) or self.relative_error.shape != (n,):
            raise InvalidParameterError(
                "ValidationResult: rms and relative_error need one value per joint.",
                name="rms",
                value=self.rms.shape,
            )

    def report(self) -> str:
        """A Markdown table: per joint, the RMS [N m] and the relative error [%]."""
        lines = [
            f"# Validation: {self.source}",
            "",
            f"- protocol: {self.protocol} (cut-off {self.cutoff:.4g} Hz), "
            f"{self.t.shape[0]} samples, {self.t[-1] - self.t[0]:.3f} s",
            "",
            "| joint | RMS [N m] | relative error [%] |",
            "|---|---|---|",
        ]
        for j, name in enumerate(self.joint_names):
            lines.append(f"| {name} | {self.rms[j]:.4f} | {self.relative_error[j]:.2f} |")
        lines.append(f"| mean | {self.rms.mean():.4f} | {self.relative_error.mean():.2f} |")
        return "\n".join(lines) + "\n"


def relative_error(measured: FloatArray, predicted: FloatArray) -> FloatArray:
    """Per column 100·‖measured − predicted‖ / ‖measured‖ [%] (norms over the rows)."""
    num = np.linalg.norm(measured - predicted, axis=0)
    den = np.linalg.norm(measured, axis=0)
    return np.asarray(100.0 * num / np.where(den > 0.0, den, np.nan), dtype=np.float64)


def raw_cutoff(log: Log, normalized: float = 0.15) -> float:
    """The cut-off [Hz] that is ``normalized`` × the Nyquist frequency of the log's mean rate.

    MATLAB's ``designfilt(..., 'HalfPowerFrequency', 0.15)`` without a sample rate, as
    ``filterData.m`` uses it.
    """
    t = np.asarray(log.t, dtype=np.float64)
    mean_dt = (t[-1] - t[0]) / max(t.shape[0] - 1, 1)
    return float(normalized * 0.5 / mean_dt)


def validate(
    robot: Robot,
    log: Log | str | Path,
    *,
    protocol: Literal["band", "raw"] = "band",
    settings: IdentificationSettings | None = None,
    cutoff: float | None = None,
    filter_order: int | None = None,
) -> ValidationResult:
    """Score ``robot``'s torque prediction on a free-motion log (module docstring).

    Args:
        robot: the model (with its friction and armature), e.g. from ``ismo identify``.
        log: the log (an :class:`ismo.Log`, or a path read with :func:`ismo.read_log`).
        protocol: ``"band"`` or ``"raw"`` (module docstring).
        settings: the data handling of the ``"band"`` protocol (defaults:
            :func:`ismo.identify`'s); its ``cutoff`` and ``filter_order`` are those of
            ``"raw"`` too unless given below.
        cutoff: the cut-off of ``"raw"`` [Hz]; default the settings' (5 Hz).
        filter_order: the Butterworth order of ``"raw"``; default the settings'.

    Returns:
        The measured and predicted torques, per-joint RMS and relative error.

    Raises:
        IdentificationError: the log is too short to filter, or its joints are not the
            robot's.
        InvalidParameterError: an unknown protocol or a cut-off at or above Nyquist.
    """
    if protocol not in PROTOCOLS:
        raise InvalidParameterError(
            f"protocol={protocol!r} is unknown; use 'band' (ismo's filtered band) or 'raw' "
            "(unfiltered measured torque, as filterData.m).",
            name="protocol",
            value=protocol,
        )
    s = settings or IdentificationSettings()
    log = _check_log(robot, log)
    if protocol == "band":
        data, _ = prepare_data(log, s)
        measured = data.tau
        predicted = model_torque(robot, data)
        t = data.t
        fc = s.cutoff
    else:
        fc = s.cutoff if cutoff is None else float(cutoff)
        order = s.filter_order if filter_order is None else int(filter_order)
        t, measured, predicted = _raw(robot, log, fc, order)
    err = measured - predicted
    return ValidationResult(
        t=t,
        measured=measured,
        predicted=predicted,
        rms=np.sqrt(np.mean(err**2, axis=0)),
        relative_error=relative_error(measured, predicted),
        protocol=protocol,
        cutoff=fc,
        joint_names=robot.joint_names,
        source=log.source,
    )


def _raw(
    robot: Robot, log: Log, cutoff: float, order: int
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The ``"raw"`` protocol: (t, unfiltered τ, predicted τ) on the log's own samples."""
    import scipy.signal

    t = np.asarray(log.t, dtype=np.float64)
    n = t.shape[0]
    mean_dt = (t[-1] - t[0]) / max(n - 1, 1)
    wn = cutoff * 2.0 * mean_dt
    if not 0.0 < wn < 1.0:
        raise InvalidParameterError(
            f"cutoff = {cutoff!r} Hz is not below the Nyquist frequency "
            f"{0.5 / mean_dt:.4g} Hz of the log; lower it.",
            name="cutoff",
            value=cutoff,
        )
    b, a = scipy.signal.butter(order, wn)
    if n <= 3 * max(len(a), len(b)) + 2:
        raise IdentificationError(
            f"The log {log.source!r} has {n} samples, too few to filter; record a longer log."
        )
    q = np.asarray(log.q, dtype=np.float64)
    v_raw = (
        np.asarray(log.velocity, dtype=np.float64)
        if log.velocity is not None
        else np.gradient(q, t, axis=0)
    )
    v = scipy.signal.filtfilt(b, a, v_raw, axis=0)
    acc = np.zeros_like(v)
    acc[1:-1] = (v[2:] - v[:-2]) / (t[2:] - t[:-2])[:, None]
    acc = scipy.signal.filtfilt(b, a, acc, axis=0)
    y = joint_torque_regressor(robot, q, v, acc)
    predicted = y @ standard_parameters(robot) + robot.armature * acc
    fr = robot.friction
    if not fr.is_zero:
        phi = np.concatenate([fr.viscous, fr.coulomb, fr.offset])
        predicted += friction_regressor(v, fr.sign_velocity, dead_band=fr.dead_band) @ phi
    return t, np.asarray(log.tau, dtype=np.float64), predicted
