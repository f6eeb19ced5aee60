"""Linear-in-the-parameters form of the equation of motion (6) and its base parameters.

The inverse dynamics of (6) is linear in the ten dynamic parameters π_b of every body b
(:mod:`ismo.identification.consistency`) and in the friction coefficients φ::

    τ = M(q) q̈ + C(q, q̇) q̇ + G(q) + F(q̇) = Y(q, q̇, q̈) π + Y_F(q̇) φ

``Y`` [N m per parameter unit], shape (nv, 10·nb), is Pinocchio's
``computeJointTorqueRegressor`` (nb = nv bodies, one per joint; links fixed to a joint's
body are merged into it). ``Y_F`` holds, for joint j, the columns q̇_j (viscous),
``sgn_ε(q̇_j)`` (Coulomb, :meth:`ismo.Friction.smooth_sign`) and 1 (offset), in the
blocks ``[viscous_1..nv, coulomb_1..nv, offset_1..nv]``.

Not every column of ``Y`` is independent: some parameters never act (a body's inertia
about axes its joint cannot turn), others only in fixed combinations. The *base
parameters* β = K π are the largest independent set of combinations; they are found
numerically with a column-pivoted QR decomposition of ``Y`` stacked over random states
(Gautier 1990): the pivots give independent columns P₁ and dependent columns P₂ with
Y[:, P₂] = Y[:, P₁] R₁₁⁻¹ R₁₂, so ``β = π[P₁] + R₁₁⁻¹ R₁₂ π[P₂]`` and the base regressor
is simply ``Y[:, P₁]``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ismo._types import FloatArray
from ismo.model.friction import signum
from ismo.model.robot import Robot

__all__ = [
    "PARAMETER_NAMES",
    "BaseParameters",
    "base_parameters",
    "friction_regressor",
    "joint_torque_regressor",
    "standard_parameters",
]


#: Names of a body's ten dynamic parameters, Pinocchio's order, with their units.
PARAMETER_NAMES = (
    ("m", "kg"),
    ("mcx", "kg m"),
    ("mcy", "kg m"),
    ("mcz", "kg m"),
    ("Ixx", "kg m²"),
    ("Ixy", "kg m²"),
    ("Iyy", "kg m²"),
    ("Ixz", "kg m²"),
    ("Iyz", "kg m²"),
    ("Izz", "kg m²"),
)
#: Relative size of a QR pivot below which its column counts as dependent [-].
RANK_RTOL = 1e-8
#: Random states stacked to find the base parameters.
_BASE_SAMPLES = 40


def standard_parameters(robot: Robot) -> FloatArray:
    """The dynamic parameters of every joint's body, stacked [kg, kg m, kg m²].

    Args:
        robot: the model (not mutated).

    Returns:
        π, shape (10·nv,): body of joint 1 first, each in Pinocchio's order
        (:data:`PARAMETER_NAMES`), about the joint frame.
    """
    model = robot.model
    return np.concatenate(
        [np.asarray(model.inertias[j].toDynamicParameters()) for j in range(1, model.njoints)]
    )


def joint_torque_regressor(robot: Robot, q: Any, v: Any, a: Any) -> FloatArray:
    """Pinocchio's joint torque regressor ``Y(q, q̇, q̈)`` for each sample.

    Args:
        robot: the model (its own Data is not touched; a scratch Data is used).
        q: joint positions [rad or m], shape (N, nv).
        v: joint velocities [rad/s or m/s], shape (N, nv).
        a: joint accelerations [rad/s² or m/s²], shape (N, nv).

    Returns:
        ``Y`` [N m per parameter unit], shape (N, nv, 10·nv), with ``Y[k] @ π`` the rigid
        body part of τ at sample k (no friction).
    """
    q = np.atleast_2d(np.asarray(q, dtype=np.float64))
    v = np.atleast_2d(np.asarray(v, dtype=np.float64))
    a = np.atleast_2d(np.asarray(a, dtype=np.float64))
    model = robot.model
    data = model.createData()
    n, nv = q.shape
    out = np.empty((n, nv, 10 * (model.njoints - 1)))
    for k in range(n):
        out[k] = pin.computeJointTorqueRegressor(model, data, robot.to_pinocchio(q[k]), v[k], a[k])
    return out


def friction_regressor(
    v: Any, sign_velocity: Any, *, sign: Any = None, dead_band: Any = 0.0
) -> FloatArray:
    """Friction columns ``Y_F(q̇)`` (module docstring) for each sample.

    Args:
        v: joint velocities [rad/s or m/s], shape (N, nv).
        sign_velocity: ε of the smooth sign [rad/s or m/s], scalar or (nv,); 0 = sign.
        sign: the Coulomb columns if already computed [-], shape (N, nv) (e.g. the
            filtered sign of :func:`ismo.identification.identify.prepare_data`).
        dead_band: δ of the sign's dead band [rad/s or m/s], scalar or (nv,)
            (:func:`ismo.model.friction.signum`).

    Returns:
        ``Y_F``, shape (N, nv, 3·nv): viscous [rad/s], Coulomb [-] and offset [-] blocks.
    """
    v = np.atleast_2d(np.asarray(v, dtype=np.float64))
    n, nv = v.shape
    eps = np.broadcast_to(np.asarray(sign_velocity, dtype=np.float64), (nv,))
    if sign is not None:
        sgn = np.asarray(sign, dtype=np.float64)
    else:
        sgn = signum(v, eps, dead_band)
    out = np.zeros((n, nv, 3 * nv))
    idx = np.arange(nv)
    out[:, idx, idx] = v
    out[:, idx, nv + idx] = sgn
    out[:, idx, 2 * nv + idx] = 1.0
    return out


@dataclass(frozen=True)
class BaseParameters:
    """The base parameters β = K π of a model (module docstring).

    Attributes:
        independent: indices P₁ into π of the independent columns, shape (nβ,).
        dependent: indices P₂ of the dependent columns, shape (10·nv − nβ,).
        combination: ``R₁₁⁻¹ R₁₂``, shape (nβ, 10·nv − nβ): β = π[P₁] + combination π[P₂].
        names: a readable name per base parameter, e.g. ``"Izz_3 + 0.31 m_4 + ..."``.
    """

    independent: NDArray[np.intp]
    dependent: NDArray[np.intp]
    combination: FloatArray
    names: tuple[str, ...]

    @property
    def count(self) -> int:
        """Number of base parameters nβ (the rank of the regressor)."""
        return int(self.independent.shape[0])

    def matrix(self) -> FloatArray:
        """K, shape (nβ, 10·nv), with β = K π."""
        n = self.independent.shape[0] + self.dependent.shape[0]
        k = np.zeros((self.count, n))
        k[np.arange(self.count), self.independent] = 1.0
        k[:, self.dependent] = self.combination
        return k

    def of(self, pi: Any) -> FloatArray:
        """The base parameters β [parameter units] of the stacked dynamic parameters π."""
        pi = np.asarray(pi, dtype=np.float64)
        return pi[self.independent] + self.combination @ pi[self.dependent]


def _parameter_label(i: int, joint_names: tuple[str, ...]) -> str:
    return f"{PARAMETER_NAMES[i % 10][0]}[{joint_names[i // 10]}]"


def base_parameters(robot: Robot, *, seed: int = 0) -> BaseParameters:
    """Find the base parameters of ``robot`` from random states (module docstring).

    Args:
        robot: the model (not mutated).
        seed: seed of the random states (positions within the limits, velocities and
            accelerations standard normal [rad/s, rad/s²]).

    Returns:
        The base parameter map; its :attr:`BaseParameters.count` is the regressor rank.
    """
    import scipy.linalg  # imported where first needed: `import ismo` stays light

    rng = np.random.default_rng(seed)
    lower, upper = robot.position_limits
    lo = np.where(np.isfinite(lower), lower, -np.pi)
    hi = np.where(np.isfinite(upper), upper, np.pi)
    nv = robot.nv
    q = rng.uniform(lo, hi, size=(_BASE_SAMPLES, nv))
    v = rng.standard_normal((_BASE_SAMPLES, nv))
    a = rng.standard_normal((_BASE_SAMPLES, nv))
    y = joint_torque_regressor(robot, q, v, a).reshape(-1, 10 * nv)
    norms = np.linalg.norm(y, axis=0)
    scale = np.where(norms > 0, norms, 1.0)
    _, r, piv = scipy.linalg.qr(y / scale, mode="economic", pivoting=True)
    diag = np.abs(np.diag(r))
    rank = int(np.sum(diag > RANK_RTOL * diag[0]))
    p1, p2 = np.sort(piv[:rank]), piv[rank:]
    # Y[:, P2] = Y[:, P1] X  (least squares on the exact, noise-free columns).
    comb, *_ = np.linalg.lstsq(y[:, p1], y[:, p2], rcond=None)
    comb[np.abs(comb) < 1e-10] = 0.0
    names = []
    for row, i in enumerate(p1):
        label = _parameter_label(int(i), robot.joint_names)
        for col in np.flatnonzero(comb[row]):
            label += f" {comb[row, col]:+.4g} {_parameter_label(int(p2[col]), robot.joint_names)}"
        names.append(label)
    return BaseParameters(
        independent=p1.astype(np.intp),
        dependent=p2.astype(np.intp),
        combination=np.asarray(comb, dtype=np.float64),
        names=tuple(names),
    )
