"""Drive gains of a current-driven arm from a run without and one with a known payload.

An arm without joint torque sensors logs motor currents i [A]; its joint torque is
τ = K·i with one drive gain K_j [N m/A] per joint. The rigid-body model is linear in
its parameters, so a current log alone fixes K only up to a common scale with the
parameters (K·i = Y β has the solution (cK, cβ) for every c). A payload of **known mass**
m breaks the scale (``estimate_drive_gains.m`` of ``shamilmamedov/dynamic_calibration``):
the same motion without and with it gives

    diag(i_u) K = Y_u β + Y_F,u φ + diag(q̈_u) b                    (unloaded)
    diag(i_l) K = Y_l β + Y_F,l φ + diag(q̈_l) b + Y_p,l π_p + y_m m (loaded)

with β the base parameters, φ the friction (viscous, Coulomb, offset), b the rotor
inertias, π_p the payload's first moments and inertia (9 unknowns) and y_m m its known
mass term. Both logs are prepared as :func:`ismo.identify` prepares its logs
(:func:`~ismo.identification.identify.prepare_data`: the same filter on q̇ and i), and
the stacked equations are solved by bounded least squares with the physical constraints
the authors use: K > 0, viscous and Coulomb friction ≥ 0 and rotor inertia ≥ 0
(``scipy.optimize.lsq_linear``). A rotor-inertia column that the base parameters already
span (a joint whose axis never moves, such as a vertical first joint) is left out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ismo._types import FloatArray
from ismo.errors import IdentificationError, InvalidParameterError, UnknownFrameError
from ismo.identification.identify import (
    SIGN_CANDIDATES,
    IdentificationSettings,
    _check_log,
    _payload_map,
    _spanned,
    prepare_data,
)
from ismo.identification.regressor import (
    base_parameters,
    friction_regressor,
    joint_torque_regressor,
)
from ismo.io.logs import Log
from ismo.model.robot import Robot

__all__ = ["DriveGains", "estimate_drive_gains"]


@dataclass(frozen=True)
class DriveGains:
    """Drive gains estimated by :func:`estimate_drive_gains`.

    Attributes:
        gains: K per joint [N m/A], shape (nv,).
        std: their standard deviation from the least-squares fit (white residual) [N m/A].
        payload_mass: the known mass used [kg].
        payload_parameters: the payload's estimated first moment (3) [kg m] and inertia
            about the frame origin (ixx, ixy, iyy, ixz, iyz, izz) [kg m²], shape (9,).
        rms: per-joint RMS of the current residual over both logs [A], shape (nv,).
        joint_names: the joint order.
    """

    gains: FloatArray
    std: FloatArray
    payload_mass: float
    payload_parameters: FloatArray
    rms: FloatArray
    joint_names: tuple[str, ...]

    def report(self) -> str:
        """A Markdown table of the gains."""
        lines = [
            "# Drive gains",
            "",
            f"- payload of known mass {self.payload_mass:g} kg",
            "",
            "| joint | K [N m/A] | std [N m/A] | residual RMS [A] |",
            "|---|---|---|---|",
        ]
        for j, n in enumerate(self.joint_names):
            lines.append(f"| {n} | {self.gains[j]:.5g} | {self.std[j]:.3g} | {self.rms[j]:.4f} |")
        return "\n".join(lines) + "\n"


def estimate_drive_gains(
    robot: Robot,
    unloaded: Log,
    loaded: Log,
    *,
    payload_mass: float,
    payload_frame: str,
    settings: IdentificationSettings | None = None,
) -> DriveGains:
    """Estimate K [N m/A] per joint from two runs, without and with a payload (module docstring).

    Args:
        robot: the arm without the payload (URDF: its kinematics; its inertials are
            re-estimated).
        unloaded: the run without the payload, its torque columns the motor currents [A]
            (read with ``tau_scale = 1``).
        loaded: the same kind of motion with the payload, currents [A].
        payload_mass: the payload's mass [kg], > 0.
        payload_frame: the frame it is fixed to (e.g. ``"tool0"``).
        settings: the data handling (:func:`ismo.identify`'s defaults).

    Raises:
        UnknownFrameError: ``payload_frame`` is not a frame of the robot.
        InvalidParameterError: a mass that is not > 0, or a frame fixed to the base.
        IdentificationError: too few samples, or a log for other joints.
    """
    import scipy.optimize

    if not (isinstance(payload_mass, (int, float)) and math.isfinite(payload_mass)) or not (
        payload_mass > 0
    ):
        raise InvalidParameterError(
            f"payload_mass must be a mass > 0 [kg], got {payload_mass!r}.",
            name="payload_mass",
            value=payload_mass,
        )
    if not robot.model.existFrame(payload_frame):
        raise UnknownFrameError(
            payload_frame, [f.name for f in robot.model.frames], source=robot.source or None
        )
    fr = robot.model.frames[robot.model.getFrameId(payload_frame)]
    jid = int(fr.parentJoint)
    if jid == 0:
        raise InvalidParameterError(
            f"Frame {payload_frame!r} is fixed to the base; pick the frame the payload is on.",
            name="payload_frame",
            value=payload_frame,
        )
    s = settings or IdentificationSettings()
    if s.sign_velocity == "auto":
        import dataclasses

        s = dataclasses.replace(s, sign_velocity=SIGN_CANDIDATES[0][0])
    nv = robot.nv
    base = base_parameters(robot)
    body = robot.model.joints[jid].idx_v
    a_map = _payload_map(fr.placement)
    blocks = []
    for k, log in enumerate((unloaded, loaded)):
        data, _ = prepare_data(_check_log(robot, log), s)
        n = len(data.t)
        y = joint_torque_regressor(robot, data.q, data.velocity, data.acceleration)
        y_arm = np.zeros((n, nv, nv))
        y_arm[:, np.arange(nv), np.arange(nv)] = data.acceleration
        y_f = friction_regressor(data.velocity, s.sign_velocity, sign=data.sign)
        y_k = np.zeros((n, nv, nv))
        y_k[:, np.arange(nv), np.arange(nv)] = data.tau  # the currents
        y_p = y[:, :, 10 * body : 10 * body + 10] @ a_map
        if k == 0:
            y_p = np.zeros_like(y_p)
        blocks.append((y_k, y[:, :, base.independent], y_arm, y_f, y_p))
    # Rotor inertia columns the base parameters do not span.
    spanned = _spanned(
        np.concatenate([b[1] for b in blocks]), np.concatenate([b[2] for b in blocks])
    )
    keep_arm = [j for j in range(nv) if not spanned[j]]
    rows_a, rows_b = [], []
    for y_k, y_b, y_arm, y_f, y_p in blocks:
        a = np.concatenate([y_k, -y_b, -y_arm[:, :, keep_arm], -y_f, -y_p[:, :, 1:]], axis=2)
        rows_a.append(a.reshape(-1, a.shape[2]))
        rows_b.append((y_p[:, :, 0] * payload_mass).reshape(-1))
    a_mat = np.concatenate(rows_a)
    b_vec = np.concatenate(rows_b)
    p = a_mat.shape[1]
    na = len(keep_arm)
    lower = np.full(p, -np.inf)
    lower[:nv] = 1e-6  # K > 0
    off = nv + base.count
    lower[off : off + na] = 0.0  # rotor inertia ≥ 0
    lower[off + na : off + na + 2 * nv] = 0.0  # viscous, Coulomb ≥ 0
    scale = np.maximum(np.linalg.norm(a_mat, axis=0), 1e-300)
    sol = scipy.optimize.lsq_linear(a_mat / scale, b_vec, bounds=(lower * scale, np.inf))
    x = sol.x / scale
    if not np.all(np.isfinite(x)):
        raise IdentificationError("The drive-gain fit did not converge; check the logs.")
    res = b_vec - a_mat @ x
    dof = max(a_mat.shape[0] - p, 1)
    sigma2 = float(res @ res) / dof
    gram = (a_mat / scale).T @ (a_mat / scale)
    cov = np.linalg.pinv(gram, hermitian=True) * sigma2 / np.outer(scale, scale)
    n_rows = [r.shape[0] for r in rows_a]
    per = np.concatenate([r.reshape(-1, nv) for r in np.split(res, np.cumsum(n_rows)[:-1])])
    return DriveGains(
        gains=x[:nv].copy(),
        std=np.sqrt(np.maximum(np.diag(cov)[:nv], 0.0)),
        payload_mass=float(payload_mass),
        payload_parameters=x[-9:].copy(),
        rms=np.sqrt(np.mean(per**2, axis=0)) / np.maximum(x[:nv], 1e-300),
        joint_names=robot.joint_names,
    )
