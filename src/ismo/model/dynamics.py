"""A dynamics workspace: the analogue of Pinocchio's ``model.createData()`` for a Robot.

:meth:`ismo.Robot.dynamics` returns a :class:`Dynamics`: it reads the robot's
``pinocchio.Model`` (never mutating it) and owns its own ``pinocchio.Data``, so several
workspaces of one robot (an observer's, a bound computation's, the robot's own) never share
scratch space. Its methods evaluate the terms of the Euler-Lagrange equation (6) of Zhang,
Leibold, Wollherr::

    M(q) q̈ + C(q, q̇) q̇ + G(q) + F(q̇) = τ + d_ext

**without validating their arguments**: they expect float64 arrays of shape (nv,) in
:attr:`ismo.Robot.joint_names` order (joint coordinates, continuous joints as angles) and
are meant for loops that have already checked their input once. The validating public
methods of :class:`ismo.Robot` check and delegate here, so every term has one definition.
Every method returns a new array, never a view into ``pinocchio.Data``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ismo._types import FloatArray

if TYPE_CHECKING:
    from ismo.model.friction import Friction

__all__ = ["Dynamics", "point_map", "symmetric_crba"]


_REFERENCES = {
    "world": pin.ReferenceFrame.LOCAL_WORLD_ALIGNED,
    "local": pin.ReferenceFrame.LOCAL,
}


def symmetric_crba(model: Any, data: Any, q_pin: FloatArray) -> FloatArray:
    """Joint-space inertia matrix ``M(q)`` by CRBA, made exactly symmetric (Property 1).

    CRBA fills (at least) the upper triangle of ``data.M``; it is mirrored onto the lower
    one. This is the one definition of the symmetrised mass matrix in ismo.

    Args:
        model: a ``pinocchio.Model`` (only read).
        data: a ``pinocchio.Data`` of that model (scratch space).
        q_pin: Pinocchio configuration, shape (nq,).

    Returns:
        ``M(q)`` [kg m² / kg], shape (nv, nv), a new, exactly symmetric array.
    """
    upper = np.triu(pin.crba(model, data, q_pin))
    return upper + np.triu(upper, 1).T


def point_map(offset: Any) -> FloatArray:
    """E(r) = [I₃, −[r]×], shape (..., 3, 6): the point Jacobian and its dual, one definition.

    For a point at offset r [m] from a frame origin (world-aligned axes) and that frame's
    Jacobian J = [J_v; J_ω] (Pinocchio's ``LOCAL_WORLD_ALIGNED``, shape (6, nv)), the
    linear Jacobian of the point is J_p = E(r) J (v_p = v_o + ω × r), and a force f [N]
    at the point is the wrench Eᵀ f = [f; r × f] [N, N m] at the origin, whose joint
    torque is J_pᵀ f = Jᵀ Eᵀ f.

    Args:
        offset: r [m], shape (..., 3).

    Returns:
        E(r), shape (..., 3, 6), a new array.
    """
    r = np.asarray(offset, dtype=np.float64)
    out = np.zeros((*r.shape[:-1], 3, 6))
    out[..., 0, 0] = out[..., 1, 1] = out[..., 2, 2] = 1.0
    # −[r]× = [[0, r_z, −r_y], [−r_z, 0, r_x], [r_y, −r_x, 0]]
    out[..., 0, 4], out[..., 0, 5] = r[..., 2], -r[..., 1]
    out[..., 1, 3], out[..., 1, 5] = -r[..., 2], r[..., 0]
    out[..., 2, 3], out[..., 2, 4] = r[..., 1], -r[..., 0]
    return out


class Dynamics:
    """Fast, unvalidated dynamics of one robot with its own ``pinocchio.Data``.

    Build it with :meth:`ismo.Robot.dynamics`; see the module docstring for the contract
    (no argument checks, new arrays out, the model is never mutated).

    Args:
        model: the robot's ``pinocchio.Model`` (only read).
        friction: the robot's friction model, or ``None`` for none.
        config_maps: ``(plain_v, plain_q, cont_v, cont_cos, cont_sin)`` index arrays that
            map joint coordinates onto Pinocchio's configuration vector (continuous
            joints are stored as ``(cos, sin)`` pairs); ``None`` when q is the
            configuration vector itself.

    Attributes:
        model: the ``pinocchio.Model`` (do not mutate it).
        data: this workspace's own ``pinocchio.Data``.
        nv: number of joints.
        nq: size of Pinocchio's configuration vector.
        friction: the friction model ``F(q̇)``, ``None`` when it is zero.
    """

    __slots__ = (
        "_maps",
        "_masks",
        "_model0",
        "_data0",
        "_zero",
        "data",
        "friction",
        "model",
        "nq",
        "nv",
    )

    def __init__(
        self,
        model: Any,
        friction: Friction | None = None,
        config_maps: tuple[NDArray[np.intp], ...] | None = None,
    ) -> None:
        """Create the workspace's own Data; see the class docstring for the arguments."""
        self.model = model
        self.data = model.createData()
        self.nv = int(model.nv)
        self.nq = int(model.nq)
        self.friction = None if friction is None or friction.is_zero else friction
        self._maps = config_maps
        self._model0: Any = None
        self._data0: Any = None
        self._zero = np.zeros(self.nv)
        self._masks: dict[tuple[int, ...], FloatArray] = {}

    # -- configuration -----------------------------------------------------------------
    def configuration(self, q: FloatArray) -> FloatArray:
        """Pinocchio configuration of joint coordinates ``q`` [rad or m], shape (nq,).

        Continuous joints become ``(cos, sin)`` pairs. Without continuous joints ``q``
        itself is returned (not a copy).
        """
        maps = self._maps
        if maps is None:
            return q
        plain_v, plain_q, cont_v, cont_cos, cont_sin = maps
        q_pin = np.empty(self.nq)
        q_pin[plain_q] = q[plain_v]
        angles = q[cont_v]
        q_pin[cont_cos] = np.cos(angles)
        q_pin[cont_sin] = np.sin(angles)
        return q_pin

    # -- terms of (6) --------------------------------------------------------------------
    def mass_matrix(self, q: FloatArray) -> FloatArray:
        """``M(q)`` [kg m² / kg], shape (nv, nv), exactly symmetric (:func:`symmetric_crba`)."""
        return symmetric_crba(self.model, self.data, self.configuration(q))

    def gravity(self, q: FloatArray) -> FloatArray:
        """Generalized gravity torque ``G(q)`` [N m or N], shape (nv,)."""
        return np.array(pin.computeGeneralizedGravity(self.model, self.data, self.configuration(q)))

    def coriolis_matrix(self, q: FloatArray, v: FloatArray) -> FloatArray:
        """Coriolis matrix ``C(q, v)`` [N m s/rad], shape (nv, nv), from Christoffel symbols."""
        return np.array(pin.computeCoriolisMatrix(self.model, self.data, self.configuration(q), v))

    def friction_torque(self, v: FloatArray) -> FloatArray:
        """Friction torque ``F(v)`` [N m or N], shape (nv,) (zeros without friction)."""
        return np.zeros(self.nv) if self.friction is None else self.friction(v)

    def nonlinear_effects(self, q: FloatArray, v: FloatArray) -> FloatArray:
        """``C(q, v) v + G(q) + F(v)`` [N m or N], shape (nv,)."""
        h = np.array(pin.nonLinearEffects(self.model, self.data, self.configuration(q), v))
        if self.friction is not None:
            h += self.friction(v)
        return h

    def inverse_dynamics(self, q: FloatArray, v: FloatArray, a: FloatArray) -> FloatArray:
        """``τ = M(q) a + C(q, v) v + G(q) + F(v)`` [N m or N] by RNEA, shape (nv,)."""
        tau = np.array(pin.rnea(self.model, self.data, self.configuration(q), v, a))
        if self.friction is not None:
            tau += self.friction(v)
        return tau

    def forward_dynamics(
        self, q: FloatArray, v: FloatArray, tau: FloatArray, out: FloatArray | None = None
    ) -> FloatArray:
        """``q̈ = M(q)⁻¹ (τ − C(q, v) v − G(q) − F(v))`` [rad/s² or m/s²] by ABA, O(n).

        ``out``, when given, receives the result (and is returned) instead of a new array.
        """
        if self.friction is not None:
            tau = tau - self.friction(v)
        q_pin = q if self._maps is None else self.configuration(q)
        acc = pin.aba(self.model, self.data, q_pin, v, tau)
        if out is None:
            return np.array(acc)
        out[:] = acc
        return out

    def mass_times(self, q: FloatArray, x: FloatArray, out: FloatArray | None = None) -> FloatArray:
        """``M(q) x`` by RNEA at zero velocity on a gravity-free copy of the model, O(n).

        Args:
            q: joint positions [rad or m], shape (nv,).
            x: an acceleration-like vector [rad/s² or m/s²], shape (nv,).
            out: receives the result (and is returned) instead of a new array.

        Returns:
            ``M(q) x`` [N m or N], shape (nv,).
        """
        if self._model0 is None:
            self._gravity_free()
        q_pin = q if self._maps is None else self.configuration(q)
        mx = pin.rnea(self._model0, self._data0, q_pin, self._zero, x)
        if out is None:
            return np.array(mx)
        out[:] = mx
        return out

    def _gravity_free(self) -> None:
        """Build the gravity-free copy of the model that M·x uses (the model is not mutated)."""
        model0 = pin.Model(self.model)
        model0.gravity = pin.Motion.Zero()
        self._model0 = model0
        self._data0 = model0.createData()

    def frame_jacobian(self, q: FloatArray, frame_id: int, reference: str = "world") -> FloatArray:
        """Jacobian of a frame, shape (6, nv): linear rows [m/rad] first, angular [1] last.

        Args:
            q: joint positions [rad or m], shape (nv,).
            frame_id: Pinocchio frame index (``model.getFrameId(name)``).
            reference: ``"world"`` (the frame's origin, world-aligned axes) or ``"local"``
                (the frame's own axes).

        Returns:
            The Jacobian, a new array.
        """
        return np.array(
            pin.computeFrameJacobian(
                self.model, self.data, self.configuration(q), frame_id, _REFERENCES[reference]
            )
        )

    def joint_jacobians(
        self, q: FloatArray, joint_ids: NDArray[np.intp]
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """World placements and Jacobians of joints, in one kinematics pass.

        Args:
            q: joint positions [rad or m], shape (nv,).
            joint_ids: Pinocchio joint indices, shape (K,).

        Returns:
            ``(rotation, translation, jacobian)``: each joint frame's orientation in the
            world, shape (K, 3, 3); its origin [m], shape (K, 3); and its Jacobian at the
            origin in world-aligned axes (as :meth:`frame_jacobian` with ``"world"``),
            shape (K, 6, nv), linear rows [m/rad] first. New arrays.
        """
        model, data = self.model, self.data
        pin.computeJointJacobians(model, data, self.configuration(q))
        world = np.array(data.J)  # WORLD: linear rows are the velocity at the world origin
        ids = tuple(int(j) for j in joint_ids)
        mask = self._masks.get(ids)
        if mask is None:  # the velocity columns that move each joint
            mask = np.zeros((len(ids), self.nv))
            for i, jid in enumerate(ids):
                for sup in model.supports[jid][1:]:
                    joint = model.joints[int(sup)]
                    mask[i, joint.idx_v : joint.idx_v + joint.nv] = 1.0
            self._masks[ids] = mask
        rot = np.empty((len(ids), 3, 3))
        pos = np.empty((len(ids), 3))
        for i, jid in enumerate(ids):
            placement = data.oMi[jid]
            rot[i] = placement.rotation
            pos[i] = placement.translation
        jac = world[None, :, :] * mask[:, None, :]
        # The origin's velocity: v_o = v_0 + ω × o, i.e. the point map E(o) of the world rows.
        jac[:, :3, :] = point_map(pos) @ jac
        return rot, pos, jac
