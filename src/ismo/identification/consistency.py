"""Physically consistent rigid-body parameters: the pseudo-inertia and its log-Cholesky map.

A body's ten dynamic parameters, in Pinocchio's order (``Inertia.toDynamicParameters``)::

    π = [m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]

(mass [kg], first moment [kg m], rotational inertia about the body frame's origin
[kg m²]) are *physically consistent* when they are those of a real mass distribution. That
holds exactly when the 4×4 pseudo-inertia (Wensing, Kim, Slotine 2017)::

    J(π) = [[Σ, h], [hᵀ, m]],   Σ = ½ tr(I) 1₃ − I,   h = m c

is positive definite (positive mass, positive definite inertia about the centre of mass
whose principal moments satisfy the strict triangle inequality). The log-Cholesky
parameters θ ∈ R¹⁰ of Rucker and Wensing ("Smooth parameterization of rigid-body inertia",
IEEE RA-L 2022) write ``J = U Uᵀ`` with::

    U = e^α [[e^{d1}, s12, s13, t1],
             [0,      e^{d2}, s23, t2],
             [0,      0,      e^{d3}, t3],
             [0,      0,      0,      1]],   θ = (α, d1, d2, d3, s12, s23, s13, t1, t2, t3)

so *every* θ gives a consistent body and every consistent body has exactly one θ: a fit
over θ is physically consistent by construction. The ordering of θ is Pinocchio's
``LogCholeskyParameters``; :func:`parameters_from_log_cholesky` agrees with it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ismo._types import FloatArray
from ismo.errors import InertiaError

__all__ = [
    "consistency_margin",
    "log_cholesky_from_parameters",
    "parameters_from_log_cholesky",
    "parameters_from_pseudo_inertia",
    "pseudo_inertia",
]


# Entries of U (row, column) set by θ[4:]: s12, s23, s13, t1, t2, t3.
_OFF = ((0, 1), (1, 2), (0, 2), (0, 3), (1, 3), (2, 3))


def pseudo_inertia(pi: Any) -> FloatArray:
    """The 4×4 pseudo-inertia ``J(π)`` of one body's dynamic parameters.

    Args:
        pi: ten dynamic parameters in Pinocchio's order (module docstring) [kg, kg m, kg m²].

    Returns:
        ``J`` [kg, kg m, kg m²], shape (4, 4), symmetric.
    """
    p = np.asarray(pi, dtype=np.float64)
    inertia = np.array([[p[4], p[5], p[7]], [p[5], p[6], p[8]], [p[7], p[8], p[9]]])
    j = np.empty((4, 4))
    j[:3, :3] = 0.5 * np.trace(inertia) * np.eye(3) - inertia
    j[:3, 3] = j[3, :3] = p[1:4]
    j[3, 3] = p[0]
    return j


def parameters_from_pseudo_inertia(j: Any) -> FloatArray:
    """Inverse of :func:`pseudo_inertia`: ``I = tr(Σ) 1₃ − Σ``, ``h``, ``m`` from ``J``.

    Args:
        j: pseudo-inertia, shape (4, 4) [kg, kg m, kg m²].

    Returns:
        The ten dynamic parameters [kg, kg m, kg m²], shape (10,).
    """
    j = np.asarray(j, dtype=np.float64)
    sigma = 0.5 * (j[:3, :3] + j[:3, :3].T)
    inertia = np.trace(sigma) * np.eye(3) - sigma
    return np.array(
        [
            j[3, 3],
            j[0, 3],
            j[1, 3],
            j[2, 3],
            inertia[0, 0],
            inertia[0, 1],
            inertia[1, 1],
            inertia[0, 2],
            inertia[1, 2],
            inertia[2, 2],
        ]
    )


def consistency_margin(pi: Any) -> float:
    """Smallest eigenvalue of ``J(π)`` over its largest [-]: > 0 iff π is consistent.

    Args:
        pi: ten dynamic parameters [kg, kg m, kg m²].

    Returns:
        ``λ_min(J) / λ_max(J)`` (``-inf`` if ``J`` is zero or not finite).
    """
    j = pseudo_inertia(pi)
    if not np.all(np.isfinite(j)):
        return -np.inf
    eig = np.linalg.eigvalsh(j)
    return float(eig[0] / eig[-1]) if eig[-1] > 0.0 else -np.inf


def _u_matrix(theta: FloatArray) -> FloatArray:
    u = np.zeros((4, 4))
    u[0, 0], u[1, 1], u[2, 2] = np.exp(theta[1:4])
    for (r, c), value in zip(_OFF, theta[4:], strict=True):
        u[r, c] = value
    u[3, 3] = 1.0
    return np.exp(theta[0]) * u


def parameters_from_log_cholesky(
    theta: Any, *, jacobian: bool = False
) -> FloatArray | tuple[FloatArray, FloatArray]:
    """Map log-Cholesky parameters θ to dynamic parameters π (always consistent).

    Args:
        theta: ``(α, d1, d2, d3, s12, s23, s13, t1, t2, t3)`` [-, -, -, -, √kg m, ...],
            shape (10,).
        jacobian: also return ``∂π/∂θ``.

    Returns:
        π [kg, kg m, kg m²], shape (10,); with ``jacobian`` also ``∂π/∂θ``, shape (10, 10).
    """
    th = np.asarray(theta, dtype=np.float64)
    u = _u_matrix(th)
    pi = parameters_from_pseudo_inertia(u @ u.T)
    if not jacobian:
        return pi
    jac = np.empty((10, 10))
    scale = np.exp(th[0])
    for k in range(10):
        du = np.zeros((4, 4))
        if k == 0:
            du = u
        elif k < 4:
            du[k - 1, k - 1] = u[k - 1, k - 1]
        else:
            r, c = _OFF[k - 4]
            du[r, c] = scale
        dj = du @ u.T
        jac[:, k] = parameters_from_pseudo_inertia(dj + dj.T)
    return pi, jac


def log_cholesky_from_parameters(pi: Any, *, where: str = "the body") -> FloatArray:
    """Map consistent dynamic parameters π to their log-Cholesky parameters θ.

    Args:
        pi: ten dynamic parameters [kg, kg m, kg m²] with ``J(π)`` positive definite.
        where: what the parameters belong to, for the error message.

    Returns:
        θ, shape (10,), with ``parameters_from_log_cholesky(θ) == π`` (to rounding).

    Raises:
        InertiaError: ``J(π)`` is not positive definite (not a consistent body).
    """
    j = pseudo_inertia(pi)
    flip = j[::-1, ::-1]
    try:
        lower = np.linalg.cholesky(flip)
    except np.linalg.LinAlgError as exc:
        raise InertiaError(
            f"The inertial parameters of {where} are not physically consistent (their "
            f"pseudo-inertia has eigenvalues {np.linalg.eigvalsh(j).tolist()}); give a body "
            "with positive mass and a positive definite inertia about its centre of mass."
        ) from exc
    u = lower[::-1, ::-1]  # upper triangular with U Uᵀ = J
    alpha = float(np.log(u[3, 3]))
    un = u / u[3, 3]
    theta = np.empty(10)
    theta[0] = alpha
    theta[1:4] = np.log(np.diag(un)[:3])
    for k, (r, c) in enumerate(_OFF):
        theta[4 + k] = un[r, c]
    return theta
