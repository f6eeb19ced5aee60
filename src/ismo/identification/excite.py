"""Exciting trajectories for identification: a finite Fourier series per joint (Swevers 1997).

Joint j follows, with ω = 2π / period and H harmonics::

    q̇_j(t) = Σ_{l=1..H} a_jl cos(l ω t) + b_jl sin(l ω t)
    q_j(t)  = q0_j + Σ_l (a_jl sin(l ω t) − b_jl cos(l ω t) + b_jl) / (l ω)

The coefficients obey Σ_l a_jl = 0 and Σ_l l b_jl = 0, so the trajectory starts and ends
each period at rest (q̇ = q̈ = 0) at q0, the middle of the joint's range: a user moves the
robot to q0 and plays the CSV. For a candidate shape, each joint's coefficients are scaled
by the largest factor that keeps it within ``position_fraction`` of its position range,
``velocity_fraction`` of its velocity limit and its acceleration limit, so every
candidate is feasible. The shape minimises the condition number of the regressor
(base parameters + friction columns, unit-norm columns, :func:`ismo.identification.
condition_number`, the quantity :func:`ismo.identify` reports) over one period. The
scaling makes the cost non-smooth, so it is minimised by a seeded (1+1) evolution
strategy with the 1/5 success rule (Rechenberg): the best of ``starts`` random shapes is
perturbed by Gaussian steps of size σ, a better shape is kept and σ grows ×1.5, a worse
one shrinks σ by 1.5^(−1/4); σ is reset when it collapses.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ismo._types import FloatArray
from ismo._validation import positive_scalar, whole_number
from ismo.errors import InvalidParameterError
from ismo.identification.identify import condition_number
from ismo.identification.regressor import (
    base_parameters,
    friction_regressor,
    joint_torque_regressor,
)
from ismo.model.robot import Robot

__all__ = ["ExcitationSettings", "ExcitingTrajectory", "excite", "write_trajectory"]


#: Initial (and reset) step size of the evolution strategy, relative to the shapes [-].
_SIGMA0 = 0.3
#: Acceleration limit used where none is given: this many times the velocity limit [1/s].
DEFAULT_ACCELERATION_PER_VELOCITY = 3.0


@dataclass(frozen=True)
class ExcitationSettings:
    """Settings of :func:`excite`, validated on construction.

    Attributes:
        duration: length of the trajectory [s]; a whole number of periods.
        period: period of the Fourier series [s].
        harmonics: number of harmonics H per joint [-].
        dt: sample period of the written trajectory [s].
        position_fraction: share of each joint's position range the motion may use [-].
        velocity_fraction: share of each velocity limit the motion may use [-].
        acceleration_limits: acceleration limit per joint [rad/s²] (a scalar or (nv,));
            None uses DEFAULT_ACCELERATION_PER_VELOCITY × the velocity limit.
        samples: samples per period at which the condition number is evaluated [-].
        iterations: evolution-strategy steps (cost evaluations) after the starts [-].
        starts: random shapes evaluated first [-].
        sign_velocity: ε of the smooth Coulomb sign in the friction columns [rad/s].
        seed: seed of the random start [-].
    """

    duration: float = 20.0
    period: float = 10.0
    harmonics: int = 5
    dt: float = 1e-3
    position_fraction: float = 0.8
    velocity_fraction: float = 0.7
    acceleration_limits: Any = None
    samples: int = 100
    iterations: int = 1000
    starts: int = 30
    sign_velocity: float = 0.02
    seed: int = 0

    def __post_init__(self) -> None:
        """Validate every field."""
        for name in ("duration", "period", "dt", "sign_velocity"):
            object.__setattr__(self, name, positive_scalar(name, getattr(self, name)))
        for name in ("harmonics", "samples", "iterations", "starts"):
            object.__setattr__(self, name, whole_number(name, getattr(self, name)))
        object.__setattr__(self, "seed", whole_number("seed", self.seed, minimum=0))
        for name in ("position_fraction", "velocity_fraction"):
            value = positive_scalar(name, getattr(self, name))
            if value > 1.0:
                raise InvalidParameterError(
                    f"{name} must be in (0, 1], got {value!r}.",
                    name=name,
                    value=getattr(self, name),
                )
            object.__setattr__(self, name, value)
        periods = self.duration / self.period
        if abs(periods - round(periods)) > 1e-9 * periods or round(periods) < 1:
            raise InvalidParameterError(
                f"duration = {self.duration!r} s must be a whole number of periods "
                f"({self.period!r} s), so the trajectory ends at rest where it started.",
                name="duration",
                value=self.duration,
            )


@dataclass(frozen=True)
class ExcitingTrajectory:
    """An exciting trajectory, sampled.

    Attributes:
        t: sample times [s], shape (N,).
        q: joint positions [rad], shape (N, nv).
        velocity: joint velocities [rad/s], shape (N, nv).
        acceleration: joint accelerations [rad/s²], shape (N, nv).
        q0: start (= end) configuration, the middle of each range [rad], shape (nv,).
        coefficients_a: cosine coefficients a_jl of q̇ [rad/s], shape (nv, H).
        coefficients_b: sine coefficients b_jl of q̇ [rad/s], shape (nv, H).
        period: period of the series [s].
        condition_number: condition number of its regressor (module docstring) [-].
        joint_names: joint order of the columns.
    """

    t: FloatArray
    q: FloatArray
    velocity: FloatArray
    acceleration: FloatArray
    q0: FloatArray
    coefficients_a: FloatArray
    coefficients_b: FloatArray
    period: float
    condition_number: float
    joint_names: tuple[str, ...]


def _limits(robot: Robot, s: ExcitationSettings) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(q0, half-range allowed, velocity limit, acceleration limit) per joint."""
    lower, upper = robot.position_limits
    vel = np.asarray(robot.velocity_limits, dtype=float)
    if not np.all(np.isfinite(vel) & (vel > 0)):
        raise InvalidParameterError(
            f"excite needs a positive velocity limit for every joint; the robot has "
            f"{vel.tolist()} rad/s. Give them in the URDF's <limit velocity=...>.",
            name="robot",
            value=robot,
        )
    if s.acceleration_limits is None:
        acc = DEFAULT_ACCELERATION_PER_VELOCITY * vel
    else:
        acc = np.broadcast_to(np.asarray(s.acceleration_limits, dtype=float), vel.shape).copy()
        if not np.all(np.isfinite(acc) & (acc > 0)):
            raise InvalidParameterError(
                f"acceleration_limits must be positive numbers [rad/s²], got {acc.tolist()}.",
                name="acceleration_limits",
                value=s.acceleration_limits,
            )
    bounded = np.isfinite(lower) & np.isfinite(upper)
    q0 = np.where(bounded, 0.5 * (lower + upper), 0.0)
    half = np.where(bounded, 0.5 * (upper - lower) * s.position_fraction, math.pi)
    return q0, np.stack([half, s.velocity_fraction * vel, acc]), vel


def _series(
    coef: FloatArray, t: FloatArray, omega: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Displacement q − q0, q̇ and q̈ of coefficients (nv, 2, H) at times t."""
    h = coef.shape[2]
    lw = omega * np.arange(1, h + 1)
    ph = np.outer(t, lw)  # (N, H)
    sn, cs = np.sin(ph), np.cos(ph)
    a, b = coef[:, 0, :], coef[:, 1, :]
    v = cs @ a.T + sn @ b.T
    acc = (-sn * lw) @ a.T + (cs * lw) @ b.T
    q = (sn / lw) @ a.T - (cs / lw) @ b.T + (b / lw).sum(axis=1)
    return q, v, acc


def _shape(x: FloatArray, nv: int, h: int) -> FloatArray:
    """Coefficients (nv, 2, H) from free values, with the rest conditions imposed."""
    c = np.zeros((nv, 2, h))
    free = x.reshape(nv, 2, h - 1)
    c[:, :, 1:] = free
    c[:, 0, 0] = -free[:, 0, :].sum(axis=1)
    c[:, 1, 0] = -(free[:, 1, :] * np.arange(2, h + 1)).sum(axis=1)
    return c


def _scaled(coef: FloatArray, t: FloatArray, omega: float, bounds: FloatArray) -> FloatArray:
    """Scale each joint's coefficients to the largest feasible amplitude."""
    q, v, a = _series(coef, t, omega)
    peaks = np.stack([np.abs(q).max(axis=0), np.abs(v).max(axis=0), np.abs(a).max(axis=0)])
    with np.errstate(divide="ignore"):
        k = np.min(np.where(peaks > 0, bounds / np.where(peaks > 0, peaks, 1.0), np.inf), axis=0)
    k = np.where(np.isfinite(k), k, 0.0)
    return coef * k[:, None, None]


def excite(robot: Robot, *, settings: ExcitationSettings | None = None) -> ExcitingTrajectory:
    """Design an exciting trajectory for ``robot`` (module docstring).

    Args:
        robot: the model (its limits bound the motion; not mutated).
        settings: the design settings.

    Returns:
        The optimised trajectory, sampled every ``dt`` over ``duration``.

    Raises:
        InvalidParameterError: a joint has no velocity limit, or the settings are invalid.
    """
    s = settings or ExcitationSettings()
    nv, h = robot.nv, s.harmonics
    if h < 2:
        raise InvalidParameterError(
            "excite needs harmonics >= 2 (one is used for the rest).",
            name="harmonics",
            value=s.harmonics,
        )
    q0, bounds, _ = _limits(robot, s)
    omega = 2.0 * math.pi / s.period
    t_eval = np.asarray(np.arange(s.samples) * (s.period / s.samples), dtype=np.float64)
    t_check = np.asarray(np.linspace(0.0, s.period, 40 * h + 1), dtype=np.float64)
    base = base_parameters(robot)

    def regressor(coef: FloatArray) -> FloatArray:
        dq, v, a = _series(coef, t_eval, omega)
        y = joint_torque_regressor(robot, q0 + dq, v, a)[:, :, base.independent]
        return np.concatenate([y, friction_regressor(v, s.sign_velocity)], axis=2)

    def cost(x: FloatArray) -> float:
        coef = _scaled(_shape(x, nv, h), t_check, omega, bounds)
        c = condition_number(regressor(coef))
        return math.log(c) if math.isfinite(c) else 50.0

    rng = np.random.default_rng(s.seed)
    size = nv * 2 * (h - 1)
    best_x = rng.standard_normal(size)
    best = cost(best_x)
    for _ in range(s.starts - 1):
        x = rng.standard_normal(size)
        c = cost(x)
        if c < best:
            best_x, best = x, c
    sigma = _SIGMA0
    for _ in range(s.iterations):
        x = best_x + sigma * rng.standard_normal(size)
        c = cost(x)
        if c < best:
            best_x, best = x, c
            sigma *= 1.5
        else:
            sigma *= 1.5**-0.25
            if sigma < 1e-4:
                sigma = _SIGMA0
    n = int(round(s.duration / s.dt)) + 1
    t = np.asarray(np.arange(n) * s.dt, dtype=np.float64)
    # Scale on the written samples themselves, so no written sample exceeds a limit.
    coef = _scaled(_shape(best_x, nv, h), t[t <= s.period], omega, bounds)
    cond = condition_number(regressor(coef))
    dq, v, a = _series(coef, t, omega)
    return ExcitingTrajectory(
        t=t,
        q=q0 + dq,
        velocity=v,
        acceleration=a,
        q0=q0,
        coefficients_a=coef[:, 0, :].copy(),
        coefficients_b=coef[:, 1, :].copy(),
        period=s.period,
        condition_number=cond,
        joint_names=robot.joint_names,
    )


def write_trajectory(trajectory: ExcitingTrajectory, path: str | Path) -> Path:
    """Write a trajectory as CSV, one row per sample.

    The columns are ``t`` [s], ``q_<joint>`` [rad], ``v_<joint>`` [rad/s] and
    ``a_<joint>`` [rad/s²].

    Args:
        trajectory: the trajectory.
        path: the output file.

    Returns:
        The path written.
    """
    out = Path(path)
    names = trajectory.joint_names
    header = (
        ["t"] + [f"q_{j}" for j in names] + [f"v_{j}" for j in names] + [f"a_{j}" for j in names]
    )
    table = np.column_stack(
        [trajectory.t, trajectory.q, trajectory.velocity, trajectory.acceleration]
    )
    from ismo.io.output import atomic_path

    with atomic_path(out) as tmp, tmp.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(header)
        writer.writerows([[repr(float(x)) for x in row] for row in table])
    return out
