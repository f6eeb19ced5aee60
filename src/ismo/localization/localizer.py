r"""Contact localization: which link was touched, where on its surface, and how hard.

A force f [N] at a point x on link ℓ produces the joint torque τ = J_p(q, x)ᵀ f, where
J_p = E(r) J_ℓ is the point's linear Jacobian: the Jacobian of the joint moving the link
(world-aligned axes, :meth:`ismo.model.dynamics.Dynamics.joint_jacobians`) shifted by the
offset r = x − o_ℓ (:func:`ismo.model.dynamics.point_map`, the one definition of both the
point Jacobian and its dual, the wrench [f; r × f]).

For every candidate point i of the :class:`~ismo.localization.geometry.ContactSurface`
the localizer solves the noise-weighted least squares

    f_i = argmin ‖Σ^{-1/2} (τ̂_ext − J_p(x_i)ᵀ f)‖²   subject to f in the friction cone at x_i

(the cone of half-angle atan μ around the inward normal: the force pushes into the
surface), and scores the point by the residual r_i, in units of the noise (Σ = diag σ²,
σ the per-joint noise of the estimate τ̂_ext). The unconstrained solution is a 3 × 3
solve per point; where it leaves the cone the minimum lies on the cone's surface and is
found by a search over the cone's azimuth (magnitude in closed form).

Tracking: the score is a running mean of r_i (time constant ``memory``), so a held
contact is located with the information of all its samples, including the change of
configuration of a moving arm. Every sample only ``candidates`` points (the best so far
and their surface neighbours) are evaluated; the whole surface is re-scored every
``stride`` samples. A contact starts when the whitened norm ‖Σ^{-1/2} τ̂‖ stays above
``threshold`` for ``debounce`` and ends below ``release``. When the best single point
cannot explain the torque (mean residual above ``misfit``) a second simultaneous contact
is searched (both points by alternating search, both forces jointly).

Ambiguity: the points whose score is within ``ambiguity_margin`` of the best explain the
torque equally well. Their largest distance from the reported point is the ambiguity
[m]; above ``ambiguity_radius`` (or spanning several links) the estimate is flagged
ambiguous. Joint torques cannot resolve a contact on a link moved by fewer joints than
the 5 unknowns of a point contact (2 surface coordinates, 3 force components): on a
7-joint arm links 1–4, see ``docs/localization.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ismo._types import FloatArray
from ismo._validation import (
    as_samples,
    as_vector,
    nonnegative_scalar,
    positive_scalar,
    whole_number,
)
from ismo.errors import InvalidParameterError, ShapeError
from ismo.model.dynamics import point_map
from ismo.observers.filters import FirstOrderLowPass, filter_samples

if TYPE_CHECKING:
    from ismo.localization.geometry import ContactSurface
    from ismo.model.robot import Robot

__all__ = [
    "ContactEstimate",
    "ContactLocalizer",
    "LocalizationResult",
    "LocalizerSettings",
    "MAX_CONTACTS",
]

#: Contacts the localizer reports at most per sample.
MAX_CONTACTS = 2
_AZIMUTHS = 48
_NOISE_FLOOR = 1e-6  # smallest σ accepted [N m]


@dataclass(frozen=True)
class LocalizerSettings:
    """Parameters of :class:`ContactLocalizer`.

    Attributes:
        friction: μ, the friction cone's half-angle is atan μ around the inward normal
            [-] (1: 45°; wide enough for a finger on a plastic cover plus the normal's
            error on a coarse collision mesh, whose facets turn by tens of degrees).
        threshold: whitened torque norm ‖Σ^{-1/2} τ̂‖ that starts a contact [-].
        release: whitened norm below which the contact ends [-] (< threshold).
        debounce: time above ``threshold`` before a contact is declared [s].
        memory: time constant of the score's running mean [s].
        stride: while a contact is held the whole surface is re-scored at samples 4, 8,
            16, ... after its start, then every ``stride`` samples [-].
        candidates: points evaluated at every sample [-].
        ambiguity_margin: mean whitened residual above the best's that still counts as
            explaining the torque equally well [-].
        ambiguity_radius: an equally good point farther than this flags the estimate
            ambiguous [m].
        misfit: mean whitened residual of the best single point above which a second
            simultaneous contact is searched [-], if it is also above ``misfit_fraction``
            of the whitened torque's energy ‖Σ^{-1/2} τ̂‖² (the surface's discretisation
            alone leaves a residual that grows with the force).
        misfit_fraction: see ``misfit`` [-].
        second_after: how long the misfit must last before a second contact is searched
            [s] (then again every ``stride`` samples while it lasts).
        min_force: contacts with a smaller estimated force are not reported [N].
        smoothing: time constant of the first-order low-pass applied to τ̂ before
            everything else [s] (0: none); the noise is measured through the same filter.
            The observer's estimate carries quantisation noise far above a contact's
            bandwidth (0.5 N m RMS on the Panda's shoulder with the paper's encoder,
            3–4 N m with a 17-bit encoder); a contact held for tenths of a second loses
            nothing to 30 ms.
    """

    friction: float = 1.0
    threshold: float = 6.0
    release: float = 4.0
    debounce: float = 0.005
    memory: float = 0.1
    stride: int = 100
    candidates: int = 16
    ambiguity_margin: float = 1.0
    ambiguity_radius: float = 0.05
    misfit: float = 25.0
    misfit_fraction: float = 0.003
    min_force: float = 2.0
    smoothing: float = 0.03
    second_after: float = 0.03

    def __post_init__(self) -> None:
        """Validate every field."""
        for name in ("friction", "threshold", "release", "debounce", "memory"):
            positive_scalar(name, getattr(self, name))
        for name in (
            "ambiguity_margin",
            "ambiguity_radius",
            "misfit",
            "misfit_fraction",
            "min_force",
        ):
            positive_scalar(name, getattr(self, name))
        nonnegative_scalar("smoothing", self.smoothing, unit="[s]")
        positive_scalar("second_after", self.second_after)
        whole_number("stride", self.stride)
        whole_number("candidates", self.candidates)
        if not self.release < self.threshold:
            raise InvalidParameterError(
                f"release = {self.release!r} must be below threshold = {self.threshold!r} "
                "(the hysteresis of the contact state); lower release.",
                name="release",
                value=self.release,
            )


@dataclass(frozen=True)
class ContactEstimate:
    """One located contact at one sample.

    Attributes:
        link: URDF name of the touched link.
        point: contact point in the world frame, shape (3,) [m].
        point_link: the point in the link's frame, shape (3,) [m].
        normal: outward surface normal at the point, world frame, shape (3,) [1].
        force: force on the robot, world frame, shape (3,) [N]; inside the friction
            cone around −normal.
        residual: ‖τ̂ − J_pᵀ f‖ of the whole explanation (all contacts) [N m].
        ambiguity: largest distance from ``point`` of a surface point that explains the
            torque equally well [m].
        ambiguous: True where joint torques cannot place this contact
            (ambiguity > ``ambiguity_radius`` or several links fit).
    """

    link: str
    point: FloatArray
    point_link: FloatArray
    normal: FloatArray
    force: FloatArray
    residual: float
    ambiguity: float
    ambiguous: bool


@dataclass(frozen=True)
class LocalizationResult:
    """Contacts located over a run, ``MAX_CONTACTS`` slots per sample.

    Slot 0 is the first contact, slot 1 a second simultaneous one; an empty slot has
    ``link_index = −1`` and NaN values.

    Attributes:
        t: sample times, shape (N,) [s].
        links: the surface's link names (``link_index`` indexes it).
        link_index: shape (N, 2), −1 for no contact.
        point: world points, shape (N, 2, 3) [m].
        point_link: points in their link frames, shape (N, 2, 3) [m].
        force: world forces on the robot, shape (N, 2, 3) [N].
        residual: ‖τ̂ − Σ J_pᵀ f‖, shape (N,) [N m] (NaN without contact).
        ambiguity: shape (N, 2) [m].
        ambiguous: shape (N, 2) bool.
        valid: shape (N,) bool: the input sample was valid and was used.
    """

    t: FloatArray
    links: tuple[str, ...]
    link_index: NDArray[np.intp]
    point: FloatArray
    point_link: FloatArray
    force: FloatArray
    residual: FloatArray
    ambiguity: FloatArray
    ambiguous: NDArray[np.bool_]
    valid: NDArray[np.bool_]

    def __post_init__(self) -> None:
        """Check the shapes agree."""
        n = self.t.shape[0]
        want = {
            "link_index": (n, MAX_CONTACTS),
            "point": (n, MAX_CONTACTS, 3),
            "point_link": (n, MAX_CONTACTS, 3),
            "force": (n, MAX_CONTACTS, 3),
            "residual": (n,),
            "ambiguity": (n, MAX_CONTACTS),
            "ambiguous": (n, MAX_CONTACTS),
            "valid": (n,),
        }
        for name, shape in want.items():
            got = getattr(self, name).shape
            if got != shape:
                raise ShapeError(name, shape, got)

    def __len__(self) -> int:
        """Number of samples N."""
        return int(self.t.shape[0])

    @property
    def in_contact(self) -> NDArray[np.bool_]:
        """Samples with at least one contact, shape (N,)."""
        return np.asarray(self.link_index[:, 0] >= 0)

    @property
    def n_contacts(self) -> NDArray[np.int_]:
        """Number of contacts per sample, shape (N,)."""
        return np.count_nonzero(self.link_index >= 0, axis=1)

    def link_names(self, slot: int = 0) -> list[str]:
        """The touched link per sample ("" for none) in ``slot``."""
        return [self.links[i] if i >= 0 else "" for i in self.link_index[:, slot]]


@dataclass
class _State:
    active: bool = False
    above: int = 0
    k_since: int = 0
    score: FloatArray = field(default_factory=lambda: np.zeros(0))
    cand: NDArray[np.intp] = field(default_factory=lambda: np.zeros(0, np.intp))
    first: int = -1
    second: int = -1
    settled: int = -1
    misfit: int = 0
    energy: float = 0.0
    ambiguity: tuple[float, float] = (math.nan, math.nan)
    ambiguous: tuple[bool, bool] = (False, False)


class ContactLocalizer:
    """Locate contacts on a robot's collision geometry from its external joint torque.

    Args:
        robot: the robot (not modified; the localizer has its own dynamics workspace).
        noise: standard deviation σ of the external-torque estimate per joint [N m],
            scalar or (nv,): the observer's noise and model error in contact-free motion
            (:meth:`from_contact_free_run` measures it).
        dt: sample period [s].
        surface: the contact surface (default: sampled from the robot's URDF,
            :meth:`ContactSurface.from_robot`).
        settings: the localizer's parameters (default :class:`LocalizerSettings`).

    Raises:
        URDFError: the URDF has no collision geometry on a moving link (pass a surface).
        InvalidParameterError: a non-positive noise or dt.
    """

    def __init__(
        self,
        robot: Robot,
        noise: Any,
        dt: float,
        *,
        surface: ContactSurface | None = None,
        settings: LocalizerSettings | None = None,
    ) -> None:
        """Build the workspace; see the class docstring for the arguments."""
        from ismo.localization.geometry import ContactSurface

        self.robot = robot
        self.dt = positive_scalar("dt", dt)
        sigma = np.broadcast_to(np.asarray(noise, dtype=np.float64), (robot.nv,)).copy()
        if not np.all(np.isfinite(sigma)) or np.any(sigma <= 0.0):
            raise InvalidParameterError(
                f"noise must be > 0 [N m] per joint, but got {sigma.tolist()!r}; measure it "
                "with ContactLocalizer.from_contact_free_run.",
                name="noise",
                value=noise,
            )
        self.noise = sigma
        self.settings = settings or LocalizerSettings()
        self.surface = surface if surface is not None else ContactSurface.from_robot(robot)
        s = self.surface
        self._joints, self._link_slot = np.unique(s.link_joint, return_inverse=True)
        self._point_slot = self._link_slot[s.link_of]
        self._dyn = robot.dynamics()
        self._point_maps = point_map(s.points_joint)
        cfg = self.settings
        self._cos = 1.0 / math.sqrt(1.0 + cfg.friction**2)
        self._sin = cfg.friction * self._cos
        phi = np.linspace(0.0, 2.0 * math.pi, _AZIMUTHS, endpoint=False)
        self._azimuth = np.stack([np.cos(phi), np.sin(phi)], axis=1)
        self._lam = math.exp(-self.dt / cfg.memory)
        self._last = 0
        self._debounce = max(1, int(round(cfg.debounce / self.dt)))
        self._persist = max(1, int(round(cfg.second_after / self.dt)))
        self._filter = (
            FirstOrderLowPass(cfg.smoothing, self.dt, robot.nv) if cfg.smoothing > 0 else None
        )
        self.reset()

    @classmethod
    def from_contact_free_run(
        cls, robot: Robot, tau_ext: Any, dt: float, **kwargs: Any
    ) -> ContactLocalizer:
        """Build a localizer whose noise is the RMS of a contact-free estimate per joint.

        Args:
            robot: the robot.
            tau_ext: an observer's external torque over contact-free motion, (N, nv)
                [N m]; its RMS includes the model error's bias, as it should.
            dt: sample period [s].
            **kwargs: ``surface`` and ``settings`` as for the constructor.
        """
        tau = as_samples("tau_ext", tau_ext, robot.nv)
        cfg = kwargs.get("settings") or LocalizerSettings()
        if cfg.smoothing > 0:  # the noise the localizer sees: through its own filter
            filt = FirstOrderLowPass(cfg.smoothing, positive_scalar("dt", dt), robot.nv)
            filt.reset(tau[0])
            tau = filter_samples(filt, tau)
        rms = np.sqrt(np.mean(tau * tau, axis=0))
        return cls(robot, np.maximum(rms, _NOISE_FLOOR), dt, **kwargs)

    def reset(self) -> None:
        """Forget every contact and the filter's state (as at the start of a run)."""
        self._release()
        if self._filter is not None:
            self._filter.reset(0.0)

    def _release(self) -> None:
        self._state = _State(score=np.zeros(len(self.surface)))

    # -- per-sample kinematics ---------------------------------------------------------
    def _terms(self, q: FloatArray, tau: FloatArray) -> dict[str, Any]:
        rot, pos, jac = self._dyn.joint_jacobians(q, self._joints)
        w = 1.0 / self.noise
        jw = jac * w  # whitened Jacobians (J Σ^{-1/2}), (Kj, 6, nv)
        z = tau * w
        h = jw @ np.swapaxes(jw, 1, 2)  # J Σ⁻¹ Jᵀ per joint, (Kj, 6, 6)
        g = jw @ z  # J Σ⁻¹ τ, (Kj, 6)
        # The same in each joint's own axes (blockdiag(R, R)ᵀ), where the surface points
        # and their point maps E(p) are constant.
        rb = np.zeros((len(rot), 6, 6))
        rb[:, :3, :3] = rot
        rb[:, 3:, 3:] = rot
        rbt = np.swapaxes(rb, 1, 2)
        return {
            "rot": rot,
            "pos": pos,
            "jac": jac,
            "jw": jw,
            "h": h,
            "g": g,
            "h_joint": rbt @ h @ rb,
            "g_joint": (rbt @ g[..., None])[..., 0],
            "c": float(z @ z),
            "tau": tau,
        }

    def _geometry(self, terms: dict[str, Any], idx: NDArray[np.intp]) -> tuple[Any, ...]:
        s, slot = self.surface, self._point_slot[idx]
        rot = terms["rot"][slot]
        r = (rot @ s.points_joint[idx][..., None])[..., 0]
        n = (rot @ s.normals_joint[idx][..., None])[..., 0]
        return slot, r, n, point_map(r)

    def _single(
        self, terms: dict[str, Any], idx: NDArray[np.intp]
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Whitened residual, world force and world point of single contacts at ``idx``.

        Solved in each point's joint frame (the residual does not depend on the axes).
        """
        slot = self._point_slot[idx]
        e = self._point_maps[idx]  # E(p) in the joint frame, constant
        a = e @ terms["h_joint"][slot] @ np.swapaxes(e, 1, 2)  # J_p Σ⁻¹ J_pᵀ, (K, 3, 3)
        b = (e @ terms["g_joint"][slot][..., None])[..., 0]
        f = self._cone_solve(a, b, -self.surface.normals_joint[idx])
        af = (a @ f[..., None])[..., 0]
        res = terms["c"] - np.sum(f * (2.0 * b - af), axis=1)
        rot = terms["rot"][slot]
        x = (rot @ self.surface.points_joint[idx][..., None])[..., 0] + terms["pos"][slot]
        return np.maximum(res, 0.0), (rot @ f[..., None])[..., 0], x

    def _cone_solve(self, a: FloatArray, b: FloatArray, d: FloatArray) -> FloatArray:
        """Argmin fᵀ A f − 2 bᵀ f over the friction cone around d, per row."""
        f = _solve3(a, b)
        axial = np.sum(f * d, axis=1)
        inside = axial >= self._cos * np.sqrt(np.sum(f * f, axis=1))
        out = np.flatnonzero(~inside)
        if out.size == 0:
            return f
        # On the cone's surface: u(φ) = cos θ d + sin θ (cos φ e1 + sin φ e2), f = s u,
        # with s = max(0, bᵀu)/(uᵀAu) in closed form and φ searched on a grid.
        dd = d[out]
        helper = np.zeros_like(dd)
        helper[np.arange(out.size), np.argmin(np.abs(dd), axis=1)] = 1.0
        e1 = helper - np.sum(helper * dd, axis=1, keepdims=True) * dd
        e1 /= np.sqrt(np.sum(e1 * e1, axis=1, keepdims=True))
        e2 = np.stack(
            [
                dd[:, 1] * e1[:, 2] - dd[:, 2] * e1[:, 1],
                dd[:, 2] * e1[:, 0] - dd[:, 0] * e1[:, 2],
                dd[:, 0] * e1[:, 1] - dd[:, 1] * e1[:, 0],
            ],
            axis=1,
        )
        basis = np.stack([dd, e1, e2], axis=2)  # columns d, e1, e2, (M, 3, 3)
        bb = (np.swapaxes(basis, 1, 2) @ b[out][..., None])[..., 0]
        ab = np.swapaxes(basis, 1, 2) @ a[out] @ basis
        cp, sp = self._azimuth[:, 0], self._azimuth[:, 1]
        co, si = self._cos, self._sin
        bu = co * bb[:, :1] + si * (cp * bb[:, 1:2] + sp * bb[:, 2:3])
        uau = (
            co * co * ab[:, 0, 0:1]
            + 2.0 * co * si * (cp * ab[:, 0, 1:2] + sp * ab[:, 0, 2:3])
            + si * si * (cp * cp * ab[:, 1, 1:2] + 2.0 * cp * sp * ab[:, 1, 2:3])
            + si * si * sp * sp * ab[:, 2, 2:3]
        )
        uau = np.maximum(uau, 1e-300)
        gain = np.where(bu > 0.0, bu * bu / uau, 0.0)
        best = np.argmax(gain, axis=1)
        rows = np.arange(out.size)
        mag = np.maximum(bu[rows, best], 0.0) / uau[rows, best]
        u = co * dd + si * (cp[best, None] * e1 + sp[best, None] * e2)
        f[out] = mag[:, None] * u
        return f

    def _pair(
        self, terms: dict[str, Any], first: int, idx: NDArray[np.intp]
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Whitened residual and both forces of contacts at ``first`` and each of ``idx``."""
        s1, r1, n1, e1 = self._geometry(terms, np.array([first]))
        s2, r2, n2, e2 = self._geometry(terms, idx)
        jw = terms["jw"]
        j1 = int(s1[0])
        cross = jw[j1] @ np.swapaxes(jw, 1, 2)  # J_1 Σ⁻¹ J_bᵀ for every joint b, (Kj, 6, 6)
        a11 = e1[0] @ terms["h"][j1] @ e1[0].T
        a12 = (e1[0] @ cross[s2]) @ np.swapaxes(e2, 1, 2)
        a22 = e2 @ terms["h"][s2] @ np.swapaxes(e2, 1, 2)
        k = len(idx)
        big = np.zeros((k, 6, 6))
        big[:, :3, :3] = a11
        big[:, :3, 3:] = a12
        big[:, 3:, :3] = np.swapaxes(a12, 1, 2)
        big[:, 3:, 3:] = a22
        rhs = np.zeros((k, 6))
        rhs[:, :3] = e1[0] @ terms["g"][j1]
        rhs[:, 3:] = np.einsum("kij,kj->ki", e2, terms["g"][s2])
        tr = np.trace(big, axis1=1, axis2=2)
        f = np.linalg.solve(big + (1e-9 * tr + 1e-12)[:, None, None] * np.eye(6), rhs[..., None])
        f = f[..., 0]
        # Forces outside their cones are projected onto them (then scored as they are).
        f[:, :3] = _project_cone(f[:, :3], np.broadcast_to(-n1, (k, 3)), self.settings.friction)
        f[:, 3:] = _project_cone(f[:, 3:], -n2, self.settings.friction)
        af = (big @ f[..., None])[..., 0]
        res = terms["c"] - np.sum(f * (2.0 * rhs - af), axis=1)
        return np.maximum(res, 0.0), f[:, :3], f[:, 3:]

    # -- the tracker ---------------------------------------------------------------------
    def update(self, q: Any, tau_ext: Any, *, valid: bool = True) -> list[ContactEstimate]:
        """Process one sample and return the contacts located in it (0, 1 or 2).

        Args:
            q: joint positions [rad or m], shape (nv,).
            tau_ext: estimated external joint torque [N m], shape (nv,).
            valid: False for a sample the observer marked invalid: it is skipped and no
                contact is reported (the state is kept).

        Returns:
            The contacts, first contact first.
        """
        nv = self.robot.nv
        qv = as_vector("q", q, nv)
        tau = as_vector("tau_ext", tau_ext, nv)
        st = self._state
        if not valid:
            return []
        if self._filter is not None:
            tau = np.array(self._filter.update(tau))
        cfg = self.settings
        level = float(np.linalg.norm(tau / self.noise))
        if not st.active:
            st.above = st.above + 1 if level > cfg.threshold else 0
            if st.above < self._debounce:
                return []
            st.active, st.k_since, st.second = True, 0, -1
        elif level < cfg.release:
            self._release()
            return []
        terms = self._terms(qv, tau)
        every = np.arange(len(self.surface))
        if st.k_since == 0:
            res, f_all, x_all = self._single(terms, every)
            st.score = res.copy()
            self._last = 0
            self._ambiguity(x_all, f_all)
            self._choose_candidates()
        elif self._rescore(st.k_since):
            res, f_all, x_all = self._single(terms, every)
            rest = np.ones(len(every), bool)
            rest[st.cand] = False
            lam = math.exp(-self.dt * max(1, st.k_since - self._last) / self.settings.memory)
            st.score[rest] = lam * st.score[rest] + (1 - lam) * res[rest]
            self._last = st.k_since
            self._ambiguity(x_all, f_all)
            self._choose_candidates()
        st.k_since += 1
        res_c, f_c, x_c = self._single(terms, st.cand)
        st.score[st.cand] = self._lam * st.score[st.cand] + (1 - self._lam) * res_c
        best_pos = int(np.argmin(st.score[st.cand]))
        best = int(st.cand[best_pos])
        # A second contact where one point cannot explain the torque.
        st.energy = (
            terms["c"] if st.k_since == 1 else self._lam * st.energy + (1 - self._lam) * terms["c"]
        )
        misfit = st.score[best] > max(cfg.misfit, cfg.misfit_fraction * st.energy)
        st.misfit = st.misfit + 1 if misfit else 0
        if not misfit:
            st.settled = best  # the contact as it was while one point explained τ̂
        elif st.misfit >= self._persist and (st.misfit - self._persist) % cfg.stride == 0:
            # A misfit that persists (not a transient of the observer) is a second contact.
            self._search_pair(terms, best, f_c[best_pos])
        if st.second >= 0:
            if not misfit:
                st.second = -1  # one contact explains it again
            else:
                res2, f1, f2 = self._pair(terms, st.first, np.array([st.second]))
                return self._report(terms, [st.first, st.second], [f1[0], f2[0]], tau)
        return self._report(terms, [best], [f_c[best_pos]], tau)

    def _rescore(self, k: int) -> bool:
        """Whether the whole surface is re-scored ``k`` samples after the contact began."""
        stride = self.settings.stride
        if k >= stride:
            return k % stride == 0
        return k >= 4 and k & (k - 1) == 0

    def _choose_candidates(self) -> None:
        st, m = self._state, self.settings.candidates
        score = st.score
        m = min(m, len(score))
        top = np.argpartition(score, m - 1)[:m]
        top = top[np.argsort(score[top])]
        near = self.surface.neighbours[top[: max(1, m // 8)]].reshape(-1)
        st.cand = np.unique(np.concatenate([top, near]))

    def _ambiguity(self, x: FloatArray, f: FloatArray) -> None:
        """Measure the equally good set; put its most upstream point first.

        A pure force is seen through its line of action, so the points where that line
        enters the robot explain the torque equally well; the one reached first along the
        force (the most upstream, min x·f̂) is the one a pusher from outside can touch
        without passing through the robot, and is made the best.
        """
        st, cfg, s = self._state, self.settings, self.surface
        best = int(np.argmin(st.score))
        good = np.flatnonzero(st.score <= st.score[best] + cfg.ambiguity_margin)
        norm = float(np.linalg.norm(f[best]))
        if good.size > 1 and norm > 0.0:
            first = int(good[np.argmin(x[good] @ (f[best] / norm))])
            if first != best:
                st.score[first] = st.score[best] - 1e-9
                best = first
        same = s.link_of[good] == s.link_of[best]
        # Distances in the joint frame of the best point's link (world-invariant there);
        # points on other links that fit as well make the link itself ambiguous.
        d = np.linalg.norm(s.points_joint[good[same]] - s.points_joint[best], axis=1)
        spread = float(d.max()) if d.size else 0.0
        other = bool(np.any(~same))
        st.ambiguity = (math.inf if other else spread, st.ambiguity[1])
        st.ambiguous = (other or spread > cfg.ambiguity_radius, st.ambiguous[1])

    def _best_partner(
        self, terms: dict[str, Any], first: int, cap: float
    ) -> tuple[int, float, NDArray[np.intp], FloatArray]:
        """The second point on another link that best explains τ̂ with ``first``."""
        s = self.surface
        others = np.flatnonzero(s.link_of != s.link_of[first])
        res2, f1, f2 = self._pair(terms, first, others)
        # Both forces must be real pushes (not the projection of pulls onto the cone) and
        # the pair must not explain the torque by two large opposing forces.
        n1, n2 = np.linalg.norm(f1, axis=1), np.linalg.norm(f2, axis=1)
        fmin = max(self.settings.min_force, 0.1 * (cap - 20.0) / 4.0)
        res2 = np.where((n1 >= fmin) & (n2 >= fmin) & (n1 + n2 <= cap), res2, np.inf)
        k = int(np.argmin(res2))
        return int(others[k]), float(res2[k]), others, res2

    def _search_pair(self, terms: dict[str, Any], best: int, f_single: FloatArray) -> None:
        """A second contact: the partner of the contact held before the misfit began.

        Two point contacts have 10 unknowns (4 surface coordinates, 6 force components)
        for nv = 7 joint torques, so a pair is not determined by one sample; what makes it
        so is that contacts rarely begin at the same instant: the first one is kept where
        it was located alone, and only the second one is searched. Where there was no
        such first contact, the search alternates (partner of the best single point,
        then partner of that partner).
        """
        st, s = self._state, self.surface
        if np.all(s.link_of == s.link_of[best]):
            return
        cap = 4.0 * float(np.linalg.norm(f_single)) + 20.0
        first = st.settled if st.settled >= 0 else best
        second, res, others, res2 = self._best_partner(terms, first, cap)
        for _ in range(2 if st.settled < 0 else 0):
            if not math.isfinite(res):
                break
            cand, res_c, others_c, res2_c = self._best_partner(terms, second, cap)
            if res_c >= res:
                break
            first, second, res, others, res2 = second, cand, res_c, others_c, res2_c
        single = float(st.score[best])
        if math.isfinite(res) and res * 4.0 < single:
            st.first, st.second = first, second
            # The second contact's ambiguity: pair fits within the margin.
            good = others[res2 <= res + self.settings.ambiguity_margin]
            same = s.link_of[good] == s.link_of[second]
            d = np.linalg.norm(s.points_joint[good[same]] - s.points_joint[second], axis=1)
            spread = float(d.max()) if d.size else 0.0
            other = bool(np.any(~same))
            st.ambiguity = (st.ambiguity[0], math.inf if other else spread)
            st.ambiguous = (
                st.ambiguous[0],
                other or spread > self.settings.ambiguity_radius,
            )
        else:
            st.second = -1

    def _report(
        self, terms: dict[str, Any], idx: list[int], forces: list[FloatArray], tau: FloatArray
    ) -> list[ContactEstimate]:
        s = self.surface
        arr = np.asarray(idx, dtype=np.intp)
        slot, r, n, e = self._geometry(terms, arr)
        jac = terms["jac"][slot]  # (m, 6, nv)
        pred = sum((e[i] @ jac[i]).T @ forces[i] for i in range(len(idx)))  # Σ J_pᵀ f [N m]
        residual = float(np.linalg.norm(tau - pred))
        out = []
        for i, p in enumerate(idx):
            if float(np.linalg.norm(forces[i])) < self.settings.min_force:
                continue
            out.append(
                ContactEstimate(
                    link=s.links[int(s.link_of[p])],
                    point=r[i] + terms["pos"][slot[i]],
                    point_link=s.points_link[p].copy(),
                    normal=n[i],
                    force=np.array(forces[i], dtype=np.float64),
                    residual=residual,
                    ambiguity=float(self._state.ambiguity[i]),
                    ambiguous=bool(self._state.ambiguous[i]),
                )
            )
        return out

    def localize(
        self, q: Any, tau_ext: Any, *, t: Any = None, valid: Any = None
    ) -> LocalizationResult:
        """Locate contacts over a run, from a reset state.

        Args:
            q: joint positions [rad or m], shape (N, nv).
            tau_ext: estimated external joint torque [N m], shape (N, nv), e.g. an
                observer's ``result.tau_ext``.
            t: sample times [s], shape (N,) (default k·dt).
            valid: per-sample validity, shape (N,) (default all valid), e.g.
                ``result.valid``.

        Returns:
            The contacts per sample.
        """
        nv = self.robot.nv
        qs = as_samples("q", q, nv)
        taus = as_samples("tau_ext", tau_ext, nv)
        n = qs.shape[0]
        if taus.shape[0] != n:
            raise ShapeError("tau_ext", qs.shape, taus.shape, hint="One row per sample of q.")
        ts: FloatArray = (
            np.arange(n, dtype=np.float64) * self.dt
            if t is None
            else np.asarray(t, dtype=np.float64)
        )
        ok = np.ones(n, bool) if valid is None else np.asarray(valid, dtype=bool)
        if ts.shape != (n,) or ok.shape != (n,):
            raise ShapeError("t", (n,), ts.shape, hint="t and valid need one entry per sample.")
        link = np.full((n, MAX_CONTACTS), -1, dtype=np.intp)
        point = np.full((n, MAX_CONTACTS, 3), np.nan)
        point_link = np.full((n, MAX_CONTACTS, 3), np.nan)
        force = np.full((n, MAX_CONTACTS, 3), np.nan)
        residual = np.full(n, np.nan)
        amb = np.full((n, MAX_CONTACTS), np.nan)
        flag = np.zeros((n, MAX_CONTACTS), dtype=bool)
        names = self.surface.links
        self.reset()
        for k in range(n):
            contacts = self.update(qs[k], taus[k], valid=bool(ok[k]))
            for i, c in enumerate(contacts):
                link[k, i] = names.index(c.link)
                point[k, i], point_link[k, i], force[k, i] = c.point, c.point_link, c.force
                residual[k] = c.residual
                amb[k, i], flag[k, i] = c.ambiguity, c.ambiguous
        return LocalizationResult(
            t=ts,
            links=names,
            link_index=link,
            point=point,
            point_link=point_link,
            force=force,
            residual=residual,
            ambiguity=amb,
            ambiguous=flag,
            valid=ok,
        )


def _solve3(a: FloatArray, b: FloatArray) -> FloatArray:
    """Solutions of the symmetric 3 × 3 systems a x = b (adjugate; tiny ridge if singular)."""
    a = a + (1e-9 * np.trace(a, axis1=1, axis2=2) + 1e-12)[:, None, None] * np.eye(3)
    c00 = a[:, 1, 1] * a[:, 2, 2] - a[:, 1, 2] * a[:, 2, 1]
    c01 = a[:, 1, 2] * a[:, 2, 0] - a[:, 1, 0] * a[:, 2, 2]
    c02 = a[:, 1, 0] * a[:, 2, 1] - a[:, 1, 1] * a[:, 2, 0]
    c11 = a[:, 0, 0] * a[:, 2, 2] - a[:, 0, 2] * a[:, 2, 0]
    c12 = a[:, 0, 1] * a[:, 2, 0] - a[:, 0, 0] * a[:, 2, 1]
    c22 = a[:, 0, 0] * a[:, 1, 1] - a[:, 0, 1] * a[:, 1, 0]
    det = a[:, 0, 0] * c00 + a[:, 0, 1] * c01 + a[:, 0, 2] * c02
    det = np.where(np.abs(det) > 1e-300, det, 1e-300)
    x0 = c00 * b[:, 0] + c01 * b[:, 1] + c02 * b[:, 2]
    x1 = c01 * b[:, 0] + c11 * b[:, 1] + c12 * b[:, 2]
    x2 = c02 * b[:, 0] + c12 * b[:, 1] + c22 * b[:, 2]
    return np.stack([x0, x1, x2], axis=1) / det[:, None]


def _project_cone(f: FloatArray, d: FloatArray, mu: float) -> FloatArray:
    """Euclidean projection of forces f onto the cones {ρ ≤ μ a} around unit axes d."""
    a = np.einsum("ki,ki->k", f, d)
    t = f - a[:, None] * d
    rho = np.linalg.norm(t, axis=1)
    out = f.copy()
    zero = mu * rho <= -a
    side = ~zero & (rho > mu * a)
    out[zero] = 0.0
    if np.any(side):
        s = (a[side] + mu * rho[side]) / (1.0 + mu * mu)
        unit = t[side] / np.maximum(rho[side], 1e-300)[:, None]
        out[side] = s[:, None] * (d[side] + mu * unit)
    return out
