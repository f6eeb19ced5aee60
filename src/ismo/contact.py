"""Contact wrench at a robot frame from joint-space external torques.

The paper compares its joint-space estimate d̂_ext with a force sensor by mapping the
measured wrench into joint space (Section V.B)::

    τ_m = Jᵀ(q) T(q) F_m

:func:`joint_torque_from_wrench` is that map (with T absorbed into the choice of
``reference``), and :func:`contact_wrench` is its damped least-squares inverse, which
turns an estimate d̂_ext into a wrench at a named frame.

Conventions:
    * A wrench is a 6-vector ``[f_x, f_y, f_z, m_x, m_y, m_z]``: force first [N], then
      moment [N m], applied at the origin of ``frame``.
    * ``reference="world"`` (default): both parts are expressed in the world (base) axes,
      with the moment taken about the frame origin. This is Pinocchio's
      ``LOCAL_WORLD_ALIGNED`` Jacobian; a push of fixed world direction gives a constant
      wrench whatever the orientation of the hand.
    * ``reference="local"``: both parts are expressed in the frame's own axes (Pinocchio's
      ``LOCAL`` Jacobian), as a wrist force sensor reports them.
    * Pinocchio's names are accepted too, as upper-case strings or as
      ``pinocchio.ReferenceFrame`` values: ``"LOCAL_WORLD_ALIGNED"`` is ``"world"`` and
      ``"LOCAL"`` is ``"local"``. Pinocchio's ``WORLD`` (the spatial wrench, moment about
      the world origin) is refused: ismo's ``"world"`` keeps the moment about the frame
      origin, i.e. ``LOCAL_WORLD_ALIGNED``, not ``WORLD``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal, TypeAlias

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ismo._types import FloatArray
from ismo._validation import as_samples, positive_scalar
from ismo.errors import InvalidParameterError, ShapeError, UnknownFrameError

if TYPE_CHECKING:
    from ismo.model.robot import Robot

__all__ = [
    "DEFAULT_FORCE_SCALE",
    "DEFAULT_OBSERVABILITY_THRESHOLD",
    "Component",
    "Reference",
    "WrenchEstimate",
    "contact_wrench",
    "frame_jacobians",
    "joint_torque_from_wrench",
]

#: ismo's names, Pinocchio's names, or a ``pinocchio.ReferenceFrame`` value.
Reference: TypeAlias = Literal["world", "local", "LOCAL_WORLD_ALIGNED", "LOCAL"] | Any

#: Smallest singular value of J below which a wrench direction counts as unobservable.
#: J mixes units (linear rows [m/rad], angular rows [1]); 1e-2 is 1 cm of lever arm.
DEFAULT_OBSERVABILITY_THRESHOLD = 1e-2
#: Scale s of the force prior of the noise-weighted solve [N]: a firm push.
DEFAULT_FORCE_SCALE = 50.0
_LEVER = 0.1  # moment prior scale per unit force [m]

#: What :func:`contact_wrench` solves for.
Component: TypeAlias = Literal["wrench", "force", "moment"]
_COMPONENTS = {"wrench": [0, 1, 2, 3, 4, 5], "force": [0, 1, 2], "moment": [3, 4, 5]}

_REFERENCE_FRAMES = {
    "world": pin.ReferenceFrame.LOCAL_WORLD_ALIGNED,
    "local": pin.ReferenceFrame.LOCAL,
    "LOCAL_WORLD_ALIGNED": pin.ReferenceFrame.LOCAL_WORLD_ALIGNED,
    "LOCAL": pin.ReferenceFrame.LOCAL,
}


@dataclass(frozen=True)
class WrenchEstimate:
    """Wrenches at a frame, one row per sample.

    Attributes:
        wrench: shape (N, 6), ``[f_x, f_y, f_z, m_x, m_y, m_z]``: force [N] first, then
            moment about the frame origin [N m], in the axes given by ``reference``.
        sigma_min: smallest of the six singular values of the map F ↦ Jᵀ(q) F, shape (N,)
            [m/rad and 1, mixed]; 0 for a robot with fewer than six joints.
        rank: number of singular values above ``threshold``, shape (N,): how many
            independent wrench directions the joint torques can reveal.
        observable: shape (N,) bool; True where all six wrench directions are observable
            (``sigma_min > threshold``). Where it is False, the component of the wrench in
            the unobservable directions is set to zero by the damped inverse, so
            ``wrench`` is the smallest-norm wrench that explains the torques.
        frame: the frame name.
        reference: ``"world"`` or ``"local"`` (ismo's name also when Pinocchio's was
            given), see the module docstring.
        threshold: the singular value threshold used for ``rank`` and ``observable``.
        damping: λ of the damped least squares [same unit as J] (NaN with ``noise``).
        component: ``"wrench"``, ``"force"`` (a pure force at the frame origin, moment
            zero) or ``"moment"`` (a pure moment, force zero): what was solved for.
        noise_floor: RMS of the force that the joint-torque noise alone produces, per
            sample, shape (N,) [N] (``√trace`` of the force's covariance; for
            ``component="moment"`` the moment's [N m]); NaN when no ``noise`` was given.
    """

    wrench: FloatArray
    sigma_min: FloatArray
    rank: NDArray[np.int_]
    observable: NDArray[np.bool_]
    frame: str
    reference: str
    threshold: float
    damping: float
    component: str = "wrench"
    noise_floor: FloatArray | None = None

    @property
    def force(self) -> FloatArray:
        """Force part of the wrench, shape (N, 3) [N]."""
        return self.wrench[:, :3]

    @property
    def moment(self) -> FloatArray:
        """Moment part of the wrench, shape (N, 3) [N m]."""
        return self.wrench[:, 3:]

    @property
    def force_norm(self) -> FloatArray:
        """Magnitude of the force, shape (N,) [N]."""
        return np.linalg.norm(self.wrench[:, :3], axis=1)

    def __len__(self) -> int:
        """Return the number of samples N."""
        return int(self.wrench.shape[0])


def _frame_id(robot: Robot, frame: str) -> int:
    model = robot.model
    if not isinstance(frame, str) or not model.existFrame(frame):
        names = [f.name for f in model.frames]
        raise UnknownFrameError(str(frame), names, source=robot.source or None)
    return int(model.getFrameId(frame))


def _reference(reference: Any) -> Any:
    """Pinocchio's reference frame for ``reference`` (ismo's or Pinocchio's name)."""
    if isinstance(reference, pin.ReferenceFrame):
        name: Any = str(reference).rsplit(".", 1)[-1]
    else:
        name = reference
    if isinstance(name, str) and name in _REFERENCE_FRAMES:
        return _REFERENCE_FRAMES[name]
    world = (
        " Pinocchio's WORLD (moment about the world origin) is not supported."
        if str(name).upper() == "WORLD"
        else ""
    )
    raise InvalidParameterError(
        f"reference must be 'world' (world axes, moment about the frame origin: Pinocchio's "
        f"LOCAL_WORLD_ALIGNED) or 'local' (the frame's axes: Pinocchio's LOCAL), but got "
        f"{name!r}.{world}",
        name="reference",
        value=reference,
    )


def _samples(name: str, x: Any, n: int, nq: int | None = None) -> FloatArray:
    """Return ``x``, one (n,) sample or (N, n) samples, as an (N, n) array."""
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim == 1 and (arr.shape == (n,) or arr.shape == (nq,)):
        arr = arr.reshape(1, -1)
    return as_samples(name, arr, n, nq=nq)


def frame_jacobians(
    robot: Robot, q: Any, frame: str, *, reference: Reference = "world"
) -> FloatArray:
    """Frame Jacobians J(q), shape (N, 6, nv), mapping q̇ to ``[v; ω]`` of ``frame``.

    Args:
        robot: the robot model (not modified; a private ``pinocchio.Data`` is used).
        q: joint positions [rad or m], shape (nv,) or (N, nv).
        frame: frame name, e.g. ``"panda_hand"``.
        reference: ``"world"`` or ``"local"`` axes, see the module docstring.

    Returns:
        Jacobians, shape (N, 6, nv): linear rows [m/rad] first, angular rows [1] last.

    Raises:
        UnknownFrameError: ``frame`` is not a frame of the model (lists the valid ones).
    """
    fid = _frame_id(robot, frame)
    ref = "world" if _reference(reference) == _REFERENCE_FRAMES["world"] else "local"
    qs = _samples("q", q, robot.nv, robot.nq)
    dyn = robot.dynamics()  # the model layer's one definition of a frame Jacobian
    out = np.empty((qs.shape[0], 6, robot.nv))
    for k in range(qs.shape[0]):
        out[k] = dyn.frame_jacobian(qs[k], fid, ref)
    return out


def joint_torque_from_wrench(
    robot: Robot, q: Any, wrench: Any, frame: str, *, reference: Reference = "world"
) -> FloatArray:
    """Joint torque of a wrench applied at a frame, τ = Jᵀ(q) F (the paper's τ_m = Jᵀ T F_m).

    Args:
        robot: the robot model.
        q: joint positions [rad or m], shape (nv,) or (N, nv).
        wrench: ``[f; m]`` [N, N m] applied at the frame origin, shape (6,) or (N, 6), in
            the axes of ``reference``. A single wrench is applied at every q and vice versa.
        frame: frame name.
        reference: ``"world"`` or ``"local"``, see the module docstring.

    Returns:
        Joint torque [N m or N]: shape (nv,) when both q and wrench are single samples,
        else (N, nv).

    Raises:
        ShapeError: q and wrench have different numbers of samples (neither is single).
        UnknownFrameError: ``frame`` is not a frame of the model.
    """
    nv = robot.nv
    q_arr = np.asarray(q, dtype=np.float64)
    w_arr = np.asarray(wrench, dtype=np.float64)
    single = q_arr.ndim == 1 and w_arr.ndim == 1
    qs = as_samples("q", q_arr.reshape(1, -1) if q_arr.ndim == 1 else q_arr, nv, nq=robot.nq)
    ws = as_samples("wrench", w_arr.reshape(1, -1) if w_arr.ndim == 1 else w_arr, 6)
    if qs.shape[0] != ws.shape[0] and 1 not in (qs.shape[0], ws.shape[0]):
        raise ShapeError(
            "wrench",
            (qs.shape[0], 6),
            ws.shape,
            hint="Pass one wrench per configuration, or a single wrench (6,).",
        )
    jac = frame_jacobians(robot, qs, frame, reference=reference)
    tau = np.einsum("kij,ki->kj", jac, np.broadcast_to(ws, (max(len(qs), len(ws)), 6)))
    return tau[0] if single else tau


def contact_wrench(
    robot: Robot,
    q: Any,
    tau_ext: Any,
    frame: str,
    *,
    damping: float = 1e-3,
    reference: Reference = "world",
    threshold: float = DEFAULT_OBSERVABILITY_THRESHOLD,
    component: Component = "wrench",
    noise: Any = None,
    force_scale: float = DEFAULT_FORCE_SCALE,
) -> WrenchEstimate:
    """Wrench at ``frame`` that explains joint torques τ_ext = Jᵀ(q) F, by damped least squares.

    Solves min ‖Jᵀ F − τ_ext‖² + λ_k² ‖F‖² per sample, i.e. (the inverse of Section V.B's
    τ_m = Jᵀ T F_m)

        F = (J Jᵀ + λ_k² I₆)⁻¹ J τ_ext = U diag(σᵢ/(σᵢ² + λ_k²)) Vᵀ τ_ext,   J = U Σ Vᵀ,

    with the variable damping of singularity-robust inverses (Nakamura and Hanafusa 1986;
    Maciejewski and Klein 1988): λ_k² = λ² (1 − (σ_k/ε)²) when σ_k < ε (ε = ``threshold``,
    σ_k the smallest of J's min(6, nv) singular values), else 0. Where the wrench is
    observable (σ_min ≥ ε) F is therefore the exact least-squares solution, and an exact
    τ_ext = Jᵀ F gives F back to round-off;
    towards a singularity the damping rises smoothly to λ, which keeps
    ‖F‖ ≤ ‖τ_ext‖ / (2λ √(1 − λ²/ε²)), as in KDL's and libfranka's damped pseudo-inverses.

    **With** ``noise`` (σ of τ_ext per joint [N m], e.g. the RMS of a contact-free estimate)
    the solve is the noise-weighted one with a Gaussian prior of scale ``force_scale``
    (moments ``force_scale`` × 0.1 m),

        F = (Mᵀ M + P⁻¹)⁻¹ Mᵀ Σ^{-1/2} τ_ext,   M = Σ^{-1/2} Jᵀ,   P = diag(s²),

    so a direction the torques do not see (a singular pose) shrinks to zero instead of
    amplifying noise: the force noise in any direction is at most s/2 whatever σ_min, and
    ``noise_floor`` gives the per-sample RMS of the force that noise alone produces. A
    force well above its noise floor is a contact; in free motion the force stays within
    a few noise floors everywhere, singular poses included (tests/benchmarks/bench_localize.py).

    ``component="force"`` solves for a pure force at the frame origin (3 unknowns, the
    moment zero, better conditioned than the wrench), ``component="moment"`` for a pure
    moment.

    The whole τ_ext is attributed to a single contact at ``frame``: torques from contacts
    elsewhere on the arm, or from model error, appear as a spurious wrench.

    Args:
        robot: the robot model.
        q: joint positions [rad or m], shape (nv,) or (N, nv).
        tau_ext: external joint torque, e.g. an observer's ``tau_ext`` [N m or N], shape
            (nv,) or (N, nv), same number of samples as q.
        frame: frame name, e.g. ``"panda_hand"``.
        damping: λ, the damping at a singularity (σ_min → 0) [same unit as J]; 0 < λ < ε.
            Larger values trade accuracy near singularities for boundedness.
        reference: ``"world"`` (world axes at the frame origin, default; Pinocchio's
            ``LOCAL_WORLD_ALIGNED``) or ``"local"`` (Pinocchio's ``LOCAL``); Pinocchio's
            names and ``pinocchio.ReferenceFrame`` values are accepted too.
        threshold: ε, singular value of J below which a wrench direction counts as
            unobservable, and below which the damping starts.
        component: ``"wrench"`` (default), ``"force"`` or ``"moment"``; the other part of
            the returned wrench is zero.
        noise: σ of τ_ext per joint [N m], scalar or (nv,); switches to the noise-weighted
            solve above and fills ``noise_floor``.
        force_scale: s, the prior's scale of the force [N] (with ``noise`` only).

    Returns:
        The wrenches (always 2-D, shape (N, 6)), σ_min and the observability flags.

    Raises:
        ShapeError: q and tau_ext have the wrong shapes or different sample counts.
        UnknownFrameError: ``frame`` is not a frame of the model (lists the valid ones).
        InvalidParameterError: ``damping`` or ``threshold`` is not > 0, ``damping`` is not
            below ``threshold``, or a bad reference.
    """
    lam = positive_scalar("damping", damping)
    thr = positive_scalar("threshold", threshold)
    if not lam < thr:
        raise InvalidParameterError(
            f"damping = {lam!r} must be below threshold = {thr!r}: the damping is applied "
            "only where σ_min < threshold; lower damping or raise threshold.",
            name="damping",
            value=damping,
        )
    nv = robot.nv
    qs = _samples("q", q, nv, robot.nq)
    taus = _samples("tau_ext", tau_ext, nv)
    if qs.shape[0] != taus.shape[0]:
        raise ShapeError(
            "tau_ext", qs.shape, taus.shape, hint="q and tau_ext need one row per sample."
        )
    if component not in _COMPONENTS:
        raise InvalidParameterError(
            f"component must be one of {tuple(_COMPONENTS)}, but got {component!r}.",
            name="component",
            value=component,
        )
    rows = _COMPONENTS[component]
    full = frame_jacobians(robot, qs, frame, reference=reference)
    jac = full[:, rows, :]
    ref_name = "world" if _reference(reference) == _REFERENCE_FRAMES["world"] else "local"
    u, s, vh = np.linalg.svd(jac, full_matrices=False)  # u (N,m,k), s (N,k), vh (N,k,nv)
    m = len(rows)
    sigma_min = np.zeros(qs.shape[0]) if s.shape[1] < m else s[:, -1].copy()
    rank = np.count_nonzero(s > thr, axis=1)
    if noise is not None:
        sig = np.broadcast_to(np.asarray(noise, dtype=np.float64), (nv,))
        if not np.all(np.isfinite(sig)) or np.any(sig <= 0.0):
            raise InvalidParameterError(
                f"noise must be > 0 [N m] per joint, but got {sig.tolist()!r}.",
                name="noise",
                value=noise,
            )
        scale = positive_scalar("force_scale", force_scale)
        prior = np.array([scale if r < 3 else scale * _LEVER for r in rows])
        mw = np.swapaxes(jac, 1, 2) / sig[None, :, None]  # Σ^{-1/2} Jᵀ, (N, nv, m)
        normal = np.swapaxes(mw, 1, 2) @ mw + np.diag(1.0 / prior**2)
        gain = np.linalg.solve(normal, np.swapaxes(mw, 1, 2))  # (N, m, nv)
        part = np.einsum("nij,nj->ni", gain, taus / sig)
        first = slice(0, 3) if m == 6 else slice(0, m)
        floor = np.sqrt(np.einsum("nij,nij->n", gain[:, first], gain[:, first]))
        wrench = np.zeros((qs.shape[0], 6))
        wrench[:, rows] = part
        damping_used = math.nan
    else:
        floor = np.full(qs.shape[0], np.nan)
        damping_used = lam
        wrench = _damped_solve(u, s, vh, taus, lam, thr, rows)
    return WrenchEstimate(
        wrench=wrench,
        sigma_min=sigma_min,
        rank=rank,
        observable=sigma_min > thr,
        frame=frame,
        reference=ref_name,
        threshold=thr,
        damping=damping_used,
        component=component,
        noise_floor=floor,
    )


def _damped_solve(
    u: FloatArray,
    s: FloatArray,
    vh: FloatArray,
    taus: FloatArray,
    lam: float,
    thr: float,
    rows: list[int],
) -> FloatArray:
    """The variable-damping least squares of :func:`contact_wrench`, shape (N, 6)."""
    # Variable damping: none where observable, rising to λ² at a singularity. It looks at
    # the smallest singular value J has (with nv < 6 the missing directions carry nothing).
    lam2 = lam * lam * np.clip(1.0 - (s[:, -1] / thr) ** 2, 0.0, None)
    den = s * s + lam2[:, None]
    gain = np.divide(s, den, out=np.zeros_like(s), where=den > 0.0)
    coeff = gain * np.einsum("nkj,nj->nk", vh, taus)
    wrench = np.zeros((taus.shape[0], 6))
    wrench[:, rows] = np.einsum("nik,nk->ni", u, coeff)
    return wrench
