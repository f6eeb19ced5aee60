"""Bounds on the rigid-body dynamics over the joint limits: Properties 1–3 and Assumption 1.

The sufficient conditions (26) and (35) of Zhang, Leibold, Wollherr need the scalars

    m_o ≤ λ_i(M(q)) ≤ m_O                   (10)
    ‖C(q, v)‖ ≤ c_O ‖v‖                     (11)
    ‖G(q)‖ ≤ g_O                            (Property 3)
    vᵀ M(q) v ≤ K_O                         (12)
    ‖v‖ ≤ √(K_O / m_o)                      (14), Corollary 1

:func:`compute_bounds` estimates them for any :class:`~ismo.Robot`: it evaluates the
dynamics on a scrambled Halton sequence over the joint-limit box, then refines the worst
samples by bounded local optimisation (L-BFGS-B). Sampled extremes are optimistic (they
can only under-estimate a supremum), so the refined values are the ones to design with.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, fields
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from ismo._types import FloatArray
from ismo._validation import as_vector, whole_number
from ismo.design.sampling import DEFAULT_SAMPLES as DEFAULT_SAMPLES
from ismo.design.sampling import (
    MAX_VERTEX_JOINTS,
    REFINE_STARTS,
    half_box_vertices,
    worst_indices,
)
from ismo.design.sampling import configuration_box as configuration_box
from ismo.design.sampling import refine_extreme as refine_extreme
from ismo.design.sampling import sample_configurations as sample_configurations
from ismo.errors import InvalidParameterError

if TYPE_CHECKING:
    from ismo.design.conditions import Inequality
    from ismo.model.dynamics import Dynamics
    from ismo.model.robot import Robot
    from ismo.observers.gains import ISMOGains

__all__ = [
    "DynamicsBounds",
    "compute_bounds",
    "coriolis_norms",
    "coriolis_slices",
    "relative_coriolis",
    "speed_of_velocity_set",
]

Config = tuple[float, ...]

#: Numbers of the Coriolis slices C(q, e_i) held at once (nv³ per sample): 4·10⁶ float64,
#: 32 MB, i.e. 122 samples of a 32-joint robot, all 4096 of a 7-joint one.
CHUNK_NUMBERS = 4_000_000
#: The quantities refined after the sampling pass, in order.
_OBJECTIVES = ("m_min", "m_max", "c_max", "g_max", "kinetic_max", "c_rel_max")


@dataclass(frozen=True)
class DynamicsBounds:
    """Bounds on M, C, G and the kinetic energy over the joint-limit box (10)–(14).

    Every extreme is a supremum (or infimum) over configurations q estimated by sampling
    plus local refinement; ``refined`` says whether the refinement ran. The ``*_sampled``
    fields keep the sampled-only extremes, which are optimistic.

    Units are those of revolute joints: angles in rad, M in kg m², torques in N m (rad
    taken as 1 where they combine, so vᵀMv is in J). The class
    attribute :attr:`UNITS` maps every field to its unit in ASCII (``"kg m^2"`` for kg m²,
    ``"-"`` for a count, flag or label), and :meth:`summary` prints every field with it.

    Attributes:
        m_min: m_o of (10), the smallest eigenvalue of M(q) [kg m²].
        m_max: m_O of (10), the largest eigenvalue of M(q) [kg m²].
        c_max: c_O of (11) [kg m²/rad], the sup over q of a *guaranteed* per-configuration
            bound b(q) ≥ max_{‖v‖=1} ‖C(q, v)‖₂. With C_i = C(q, e_i), C(q, v) = Σ v_i C_i, so
            ‖C(q, v)‖₂ ≤ ‖C(q, v)‖_F ≤ σ_max([vec C_1 … vec C_n]) ‖v‖ and, by
            Cauchy–Schwarz, ‖C(q, v)‖₂ ≤ √(Σ ‖C_i‖₂²) ‖v‖; b(q) is the smaller of the two.
        c_max_unit_v: the *sampled* counterpart: the sup over q of max ‖C(q, v)‖₂ over unit
            v found by alternating power iteration [kg m²/rad]. It never exceeds the exact
            per-q value, and c_max_unit_v ≤ c_max.
        g_max: g_O of Property 3, the sup of ‖G(q)‖ [N m].
        kinetic_max: K_O of (12), the sup of vᵀ M(q) v over q and the velocity set [J]
            (kg m²·(rad/s)² with rad taken as 1), i.e. twice the kinetic energy, as (12)
            defines it.
        kinetic_speed_bound: √(K_O/m_o), the bound ‖x2‖ ≤ √(K_O/m_o) that Corollary 1
            (14) derives from the kinetic-energy bound K_O and m_o [rad/s]. It is loose
            when M(q) is ill-conditioned (137 rad/s on the Panda, whose joint speed limits
            give 6.3); ``speed_limit`` is the direct bound. Formerly ``velocity_max``
            (a deprecated alias for one release).
        speed_limit: the largest ‖v‖ in the velocity set itself [rad/s] (a tighter bound
            on ‖x2‖ than Corollary 1 when the velocity limits are known).
        q_m_min: configuration attaining ``m_min`` [rad].
        q_m_max: configuration attaining ``m_max`` [rad].
        q_c_max: configuration attaining ``c_max`` [rad].
        q_g_max: configuration attaining ``g_max`` [rad].
        q_kinetic_max: configuration attaining ``kinetic_max`` [rad].
        velocity_set: ``"box"`` (per-joint limits) or ``"ball"`` (a bound on ‖v‖) [-].
        velocity_limits: per-joint limits of the box, or (radius,) for a ball [rad/s].
        lower: lower corner of the sampled configuration box [rad].
        upper: upper corner of the sampled configuration box [rad].
        samples: number of quasi-random configurations evaluated [-].
        seed: seed of the scrambled Halton sequence [-].
        refined: True if the worst samples were refined by local optimisation [-].
        m_min_sampled: sampled-only m_o [kg m²].
        m_max_sampled: sampled-only m_O [kg m²].
        c_max_sampled: sampled-only c_O (guaranteed per-q bound) [kg m²/rad].
        g_max_sampled: sampled-only g_O [N m].
        kinetic_max_sampled: sampled-only K_O [J].
        c_rel_max: the sup over q of a *guaranteed* bound, per unit ‖v‖, of
            λ_max(−L⁻¹ ½(C(q, v) + C(q, v)ᵀ) L⁻ᵀ) with M = L Lᵀ [1/rad]: a scalar
            Γ2 > c_rel_max·‖x̂2‖ makes Γ2 M + ½(C + Cᵀ)(q, x̂2) positive definite, the
            condition (47) that Theorem 2's proof needs. (35) asks the cruder
            Γ2 > (c_O/m_o)‖x̂2‖, and c_rel_max ≤ c_O/m_o always.
        q_c_rel_max: configuration attaining ``c_rel_max`` [rad].
        c_rel_max_sampled: sampled-only ``c_rel_max`` [1/rad].
    """

    #: Unit of every field, in ASCII, in field order (``"-"``: a count, flag or label).
    UNITS: ClassVar[Mapping[str, str]] = MappingProxyType(
        {
            "m_min": "kg m^2",
            "m_max": "kg m^2",
            "c_max": "kg m^2/rad",
            "c_max_unit_v": "kg m^2/rad",
            "g_max": "N m",
            "kinetic_max": "J",
            "kinetic_speed_bound": "rad/s",
            "speed_limit": "rad/s",
            "q_m_min": "rad",
            "q_m_max": "rad",
            "q_c_max": "rad",
            "q_g_max": "rad",
            "q_kinetic_max": "rad",
            "velocity_set": "-",
            "velocity_limits": "rad/s",
            "lower": "rad",
            "upper": "rad",
            "samples": "-",
            "seed": "-",
            "refined": "-",
            "m_min_sampled": "kg m^2",
            "m_max_sampled": "kg m^2",
            "c_max_sampled": "kg m^2/rad",
            "g_max_sampled": "N m",
            "kinetic_max_sampled": "J",
            "c_rel_max": "1/rad",
            "q_c_rel_max": "rad",
            "c_rel_max_sampled": "1/rad",
        }
    )

    m_min: float
    m_max: float
    c_max: float
    c_max_unit_v: float
    g_max: float
    kinetic_max: float
    kinetic_speed_bound: float
    speed_limit: float
    q_m_min: Config
    q_m_max: Config
    q_c_max: Config
    q_g_max: Config
    q_kinetic_max: Config
    velocity_set: str
    velocity_limits: Config
    lower: Config
    upper: Config
    samples: int
    seed: int
    refined: bool
    m_min_sampled: float
    m_max_sampled: float
    c_max_sampled: float
    g_max_sampled: float
    kinetic_max_sampled: float
    c_rel_max: float
    q_c_rel_max: Config
    c_rel_max_sampled: float

    def __post_init__(self) -> None:
        """Validate values (finite, signs, ordering) and normalise tuples."""
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name.startswith("q_") or f.name in ("velocity_limits", "lower", "upper"):
                object.__setattr__(self, f.name, _config(f.name, v))
            elif f.name in ("samples", "seed"):
                if isinstance(v, bool) or int(v) != v or v < 0:
                    raise InvalidParameterError(
                        f"DynamicsBounds.{f.name} must be a non-negative integer, got {v!r}.",
                        name=f"DynamicsBounds.{f.name}",
                        value=v,
                    )
                object.__setattr__(self, f.name, int(v))
            elif f.name == "refined":
                object.__setattr__(self, f.name, bool(v))
            elif f.name == "velocity_set":
                if v not in ("box", "ball"):
                    raise InvalidParameterError(
                        f"DynamicsBounds.velocity_set must be 'box' or 'ball', got {v!r}.",
                        name="DynamicsBounds.velocity_set",
                        value=v,
                    )
            else:
                x = float(v)
                positive = f.name.startswith(("m_", "kinetic", "velocity", "speed"))
                if not math.isfinite(x) or x < 0.0 or (positive and x == 0.0):
                    need = "> 0" if positive else ">= 0"
                    raise InvalidParameterError(
                        f"DynamicsBounds.{f.name} must be finite and {need}, got {x!r}.",
                        name=f"DynamicsBounds.{f.name}",
                        value=v,
                    )
                object.__setattr__(self, f.name, x)
        if self.m_min > self.m_max:
            raise InvalidParameterError(
                f"DynamicsBounds.m_min = {self.m_min!r} exceeds m_max = {self.m_max!r}.",
                name="DynamicsBounds.m_min",
                value=self.m_min,
            )
        n = len(self.q_m_min)
        for name in (
            "q_m_max",
            "q_c_max",
            "q_g_max",
            "q_kinetic_max",
            "q_c_rel_max",
            "lower",
            "upper",
        ):
            if len(getattr(self, name)) != n:
                raise InvalidParameterError(
                    f"DynamicsBounds.{name} has {len(getattr(self, name))} entries but "
                    f"q_m_min has {n}; every configuration must have nv entries.",
                    name=f"DynamicsBounds.{name}",
                    value=getattr(self, name),
                )

    @property
    def velocity_max(self) -> float:
        """Deprecated name of :attr:`kinetic_speed_bound` [rad/s]; removed next release."""
        warnings.warn(
            "DynamicsBounds.velocity_max is deprecated and will be removed in the next "
            "release; it is √(K_O/m_o), now named kinetic_speed_bound.",
            DeprecationWarning,
            stacklevel=2,
        )
        return self.kinetic_speed_bound

    @property
    def nv(self) -> int:
        """Number of joints the bounds were computed for."""
        return len(self.q_m_min)

    def to_dict(self) -> dict[str, Any]:
        """Return the fields as a plain mapping (tuples become lists)."""
        out: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            out[f.name] = list(v) if isinstance(v, tuple) else v
        return out

    def summary(self) -> str:
        """Return one line per field, ``name  value  [unit]``, in field order.

        Floats are printed in full precision (``repr``), so every value parses back to the
        exact number; configurations and limits print as lists. The units are :attr:`UNITS`.
        This is the text ``ismo bounds`` prints.
        """
        values = self.to_dict()
        width = max(len(name) for name in values)
        return "\n".join(
            f"{name:<{width}}  {value}  [{self.UNITS[name]}]" for name, value in values.items()
        )

    def check_gains(self, gains: ISMOGains, **options: Any) -> list[Inequality]:
        """Check ISMO gains against these bounds; see :func:`ismo.design.conditions.gains_check`.

        :meth:`ISMOGains.check <ismo.observers.gains.ISMOGains.check>` calls this, so the
        observers never import the design family.

        Args:
            gains: the gains to check.
            **options: the keywords of :func:`~ismo.design.conditions.gains_check`.

        Returns:
            The violated inequalities (empty if all hold).
        """
        from ismo.design.conditions import gains_check

        return gains_check(gains, self, **options)


def _config(name: str, value: Any) -> Config:
    arr = np.asarray(value, dtype=np.float64).reshape(-1)
    if arr.size == 0 or not np.all(np.isfinite(arr)):
        raise InvalidParameterError(
            f"DynamicsBounds.{name} must be a non-empty sequence of finite numbers, got {value!r}.",
            name=f"DynamicsBounds.{name}",
            value=value,
        )
    return tuple(float(x) for x in arr)


def coriolis_slices(robot: Robot, q: Any) -> FloatArray:
    """Return C(q, e_i) for i = 1..nv stacked, shape (nv, nv, nv); C(q, v) = Σ v_i C(q, e_i)."""
    return _slices(robot.dynamics(), as_vector("q", q, robot.nv))


def _slices(dyn: Dynamics, q: FloatArray) -> FloatArray:
    """C(q, e_i) for every i [kg m²/rad], shape (nv, nv, nv), slice i first (no checks)."""
    return np.stack([dyn.coriolis_matrix(q, e) for e in np.eye(dyn.nv)])


def relative_coriolis(mass: FloatArray, slices: FloatArray) -> FloatArray:
    """Return A_i = L⁻¹ ½(C_i + C_iᵀ) L⁻ᵀ with M = L Lᵀ, for every slice C_i = C(q, e_i).

    The congruence keeps the signature: Γ2 M + ½(C + Cᵀ)(q, v) > 0 for a scalar Γ2 iff
    Γ2 > λ_max(−Σ_i v_i A_i), which :func:`coriolis_norms` bounds by ‖v‖ times its
    guaranteed value.

    Args:
        mass: M(q), shape (N, nv, nv).
        slices: C(q, e_i), shape (N, nv, nv, nv), slice i on axis 1.

    Returns:
        The A_i, shape (N, nv, nv, nv).
    """
    li = np.linalg.inv(np.linalg.cholesky(mass))[:, None]  # (N, 1, nv, nv)
    sym = 0.5 * (slices + np.swapaxes(slices, -1, -2))
    # Two batched matrix products, O(N nv⁴) (a single five-index einsum is O(N nv⁶)).
    return np.asarray(li @ sym @ np.swapaxes(li, -1, -2), dtype=np.float64)


def coriolis_norms(slices: FloatArray, *, iterations: int = 6) -> tuple[FloatArray, FloatArray]:
    """Guaranteed and sampled per-configuration bounds of ‖C(q, v)‖₂ over unit v.

    Args:
        slices: C(q, e_i) stacked, shape (N, nv, nv, nv) or (nv, nv, nv).
        iterations: alternating power iterations for the sampled value.

    Returns:
        ``(guaranteed, sampled)``, each shape (N,) (or scalars' arrays of shape ()):
        guaranteed = min(σ_max([vec C_i]), √(Σ‖C_i‖₂²)) ≥ max_{‖v‖=1}‖C(q, v)‖₂ ≥ sampled.
    """
    cs = np.asarray(slices, dtype=np.float64)
    single = cs.ndim == 3
    if single:
        cs = cs[None]
    n_conf, n = cs.shape[0], cs.shape[1]
    flat = cs.reshape(n_conf, n, n * n)  # row i: vec C_i
    gram = flat @ np.swapaxes(flat, -1, -2)
    w, vecs = np.linalg.eigh(gram)
    sigma_flat = np.sqrt(np.maximum(w[:, -1], 0.0))
    # √(Σ‖C_i‖₂²) is needed only where it may be below σ_flat: a lower bound of it from the
    # largest row and column norms of each C_i (‖C_i‖₂ ≥ both) settles most configurations.
    sq = cs * cs
    col2 = np.max(np.sum(sq, axis=-2), axis=-1)
    row2 = np.max(np.sum(sq, axis=-1), axis=-1)
    lower = np.sqrt(np.sum(np.maximum(col2, row2), axis=1))
    guaranteed = sigma_flat.copy()
    open_ = sigma_flat > lower * (1.0 - 1e-12)
    if open_.any():
        sub = cs[open_]
        # ‖C_i‖₂² = λ_max(C_iᵀ C_i): a symmetric eigenproblem instead of an SVD per slice.
        spec2 = np.maximum(np.linalg.eigvalsh(np.swapaxes(sub, -1, -2) @ sub)[..., -1], 0.0)
        guaranteed[open_] = np.minimum(sigma_flat[open_], np.sqrt(np.sum(spec2, axis=1)))
    # Higher-order power method: maximise yᵀ C(v) x over unit v, x, y.
    v = vecs[:, :, -1]
    best = np.zeros(n_conf)
    for _ in range(iterations):
        cv = (v[:, None, :] @ flat).reshape(n_conf, n, n)  # C(q, v) = Σ v_i C_i
        u, s, vt = np.linalg.svd(cv)
        best = np.maximum(best, s[:, 0])
        # v_i = yᵀ C_i x with y, x the leading singular pair of C(q, v).
        outer = (u[:, :, 0, None] * vt[:, 0, None, :]).reshape(n_conf, n * n, 1)
        v = (flat @ outer)[:, :, 0]
        nrm = np.linalg.norm(v, axis=1, keepdims=True)
        v = np.where(nrm > 0, v / np.where(nrm > 0, nrm, 1.0), v)
    if single:
        return guaranteed[0], best[0]
    return guaranteed, best


def speed_of_velocity_set(robot: Robot, velocity_bound: Any) -> float:
    """The largest ‖v‖ in the velocity set of ``velocity_bound`` [rad/s].

    Args:
        robot: the robot (its URDF velocity limits when ``velocity_bound`` is None).
        velocity_bound: as for :func:`compute_bounds`: None, a ball radius or a box.

    Returns:
        The radius of a ball, or ‖v_lim‖ of a box.
    """
    return _speed(*_velocity_set(robot, velocity_bound))


def _speed(kind: str, lim: FloatArray) -> float:
    """The largest ‖v‖ in a ``"ball"`` (radius lim[0]) or ``"box"`` (half-widths lim)."""
    return float(lim[0]) if kind == "ball" else float(np.linalg.norm(lim))


def velocity_set(
    robot: Robot, velocity_bound: Any, *, strict: bool = True
) -> tuple[str, FloatArray]:
    """The velocity set of ``velocity_bound``: (``"ball"``, [radius]) or (``"box"``, v_lim).

    None means the URDF velocity limits (a box) [rad/s or m/s]; with ``strict=False`` a
    joint without a usable limit gets ``inf`` instead of an error.
    """
    return _velocity_set(robot, velocity_bound, strict=strict)


def _velocity_set(
    robot: Robot, velocity_bound: Any, *, strict: bool = True
) -> tuple[str, FloatArray]:
    if velocity_bound is None:
        lim = np.asarray(robot.velocity_limits, dtype=np.float64)
        bad = ~np.isfinite(lim) | (lim <= 0.0)
        if bad.any() and not strict:
            return "box", np.where(bad, np.inf, lim)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise InvalidParameterError(
                f"Joint {robot.joint_names[i]!r} has no usable velocity limit in the URDF "
                f"({float(lim[i])!r}); pass velocity_bound=<rad/s> (a bound on ‖v‖, or one "
                "value per joint) to compute_bounds.",
                name="velocity_bound",
                value=velocity_bound,
            )
        return "box", lim
    arr = np.asarray(velocity_bound, dtype=np.float64)
    if arr.ndim == 0:
        r = float(arr)
        if not math.isfinite(r) or r <= 0.0:
            raise InvalidParameterError(
                f"velocity_bound must be finite and > 0 [rad/s], but got {r!r}.",
                name="velocity_bound",
                value=velocity_bound,
            )
        return "ball", np.array([r])
    lim = as_vector("velocity_bound", arr, robot.nv)
    if (lim <= 0.0).any():
        i = int(np.flatnonzero(lim <= 0.0)[0])
        raise InvalidParameterError(
            f"velocity_bound must be > 0 on every joint, but entry {i} is {float(lim[i])!r}.",
            name="velocity_bound",
            value=velocity_bound,
        )
    return "box", lim


def _progress_bar(progress: bool | None, total: int) -> Any:
    """A tqdm bar on stderr: shown on a terminal (``None``), always (True) or never (False)."""
    from tqdm import tqdm

    return tqdm(
        total=total,
        desc="compute_bounds",
        unit="step",
        disable=None if progress is None else not progress,
        leave=False,
    )


def _kinetic(mass: FloatArray, kind: str, lim: FloatArray) -> FloatArray:
    """Sup of vᵀ M v over the velocity set, for M of shape (N, n, n) -> (N,)."""
    n = mass.shape[-1]
    if kind == "ball":
        return np.asarray(np.linalg.eigvalsh(mass)[:, -1] * lim[0] ** 2, dtype=np.float64)
    if n > MAX_VERTEX_JOINTS:
        # Too many vertices: fall back to the guaranteed λ_max ‖v_lim‖².
        return np.asarray(np.linalg.eigvalsh(mass)[:, -1] * float(lim @ lim), dtype=np.float64)
    # vᵀMv is convex, so its max over the box is at a vertex; ±v give the same value.
    verts = half_box_vertices(lim)  # (2^(n-1), n)
    mv = mass @ verts.T
    return np.asarray(np.max(np.sum(verts.T[None] * mv, axis=1), axis=1), dtype=np.float64)


def compute_bounds(
    robot: Robot,
    *,
    samples: int = DEFAULT_SAMPLES,
    seed: int = 0,
    velocity_bound: float | Sequence[float] | FloatArray | None = None,
    refine: bool = True,
    progress: bool | None = None,
) -> DynamicsBounds:
    """Compute m_o, m_O, c_O, g_O, K_O of (10)–(12) and √(K_O/m_o) of Corollary 1.

    The joint-limit box (:func:`configuration_box`) is sampled with a scrambled Halton
    sequence; at each sample M(q) (CRBA), G(q) and the slices C(q, e_i) are evaluated on
    a workspace of its own (:meth:`ismo.Robot.dynamics`), a chunk of samples at a time
    (:data:`CHUNK_NUMBERS`), so memory does not grow with ``samples`` · nv³. Then the
    ``REFINE_STARTS`` worst samples of each quantity start a bounded L-BFGS-B search, which
    makes the extremes trustworthy (the sampled ones are optimistic: ``*_sampled`` fields).

    ``c_max`` is the guaranteed per-configuration bound of :func:`coriolis_norms`,
    maximised over q; ``c_max_unit_v`` is the sampled (power-iteration) value.

    Args:
        robot: the robot; its model is only read.
        samples: number of quasi-random configurations.
        seed: seed of the scrambled Halton sequence.
        velocity_bound: velocity set for K_O [rad/s]: None for the URDF velocity limits
            (a box), a scalar for a ball ‖v‖ ≤ r, or one value per joint for a box.
        refine: run the local refinement (recommended).
        progress: show a tqdm progress bar on stderr (one step per sample, one per
            refined quantity): ``None`` shows it only when stderr is a terminal, ``False``
            never, ``True`` always.

    Returns:
        The bounds, each with the configuration attaining it.

    Raises:
        InvalidParameterError: bad ``samples``, or no velocity limit and no
            ``velocity_bound``.
    """
    n_samples = whole_number("samples", samples)
    kind, vlim = _velocity_set(robot, velocity_bound)
    lower, upper = configuration_box(robot)
    qs = sample_configurations(robot, n_samples, seed=seed)
    dyn = robot.dynamics()
    n = robot.nv
    # Per-sample scores only: the slices C(q, e_i) (nv³ numbers per sample, 1 GB for 4096
    # samples of a 32-joint robot) are evaluated and reduced one chunk at a time.
    chunk = max(1, CHUNK_NUMBERS // (n**3))
    eig = np.empty((n_samples, n))
    grav = np.empty(n_samples)
    c_guar = np.empty(n_samples)
    c_samp = np.empty(n_samples)
    rel_guar = np.empty(n_samples)
    kin = np.empty(n_samples)
    with _progress_bar(progress, n_samples + len(_OBJECTIVES) * int(refine)) as bar:
        for start in range(0, n_samples, chunk):
            part = qs[start : start + chunk]
            mass = np.stack([dyn.mass_matrix(q) for q in part])
            cs = np.stack([_slices(dyn, q) for q in part])
            stop = start + part.shape[0]
            grav[start:stop] = [math.sqrt(float(np.sum(dyn.gravity(q) ** 2))) for q in part]
            eig[start:stop] = np.linalg.eigvalsh(mass)
            c_guar[start:stop], c_samp[start:stop] = coriolis_norms(cs)
            rel_guar[start:stop] = coriolis_norms(relative_coriolis(mass, cs), iterations=0)[0]
            kin[start:stop] = _kinetic(mass, kind, vlim)
            bar.update(part.shape[0])
        speed = _speed(kind, vlim)

        objectives: dict[str, tuple[FloatArray, Callable[[FloatArray], float]]] = {
            "m_min": (-eig[:, 0], lambda q: float(np.linalg.eigvalsh(dyn.mass_matrix(q))[0])),
            "m_max": (eig[:, -1], lambda q: -float(np.linalg.eigvalsh(dyn.mass_matrix(q))[-1])),
            "c_max": (c_guar, lambda q: -float(coriolis_norms(_slices(dyn, q), iterations=0)[0])),
            "g_max": (grav, lambda q: -float(np.linalg.norm(dyn.gravity(q)))),
            "kinetic_max": (
                kin,
                lambda q: -float(_kinetic(dyn.mass_matrix(q)[None], kind, vlim)[0]),
            ),
            "c_rel_max": (
                rel_guar,
                lambda q: (
                    -float(
                        coriolis_norms(
                            relative_coriolis(dyn.mass_matrix(q)[None], _slices(dyn, q)[None]),
                            iterations=0,
                        )[0][0]
                    )
                ),
            ),
        }
        sampled: dict[str, float] = {}
        values: dict[str, float] = {}
        configs: dict[str, FloatArray] = {}
        for name, (score, fun) in objectives.items():
            order = worst_indices(score, REFINE_STARTS)
            sign = 1.0 if name == "m_min" else -1.0  # score is −value for m_min
            sampled[name] = float(-score[order[0]]) if name == "m_min" else float(score[order[0]])
            configs[name] = qs[order[0]].copy()
            values[name] = sampled[name]
            if refine:
                bar.set_postfix_str(f"refining {name}")
                best, q_best = refine_extreme(fun, qs[order], lower, upper)
                values[name] = sign * best
                configs[name] = q_best
                bar.update(1)
    # The sampled unit-v value at the refined c configuration can only raise c_max_unit_v.
    c_unit = float(np.max(c_samp))
    if refine:
        c_unit = max(c_unit, float(coriolis_norms(_slices(dyn, configs["c_max"]))[1]))
    c_unit = min(c_unit, values["c_max"])
    return DynamicsBounds(
        m_min=values["m_min"],
        m_max=values["m_max"],
        c_max=values["c_max"],
        c_max_unit_v=c_unit,
        g_max=values["g_max"],
        kinetic_max=values["kinetic_max"],
        kinetic_speed_bound=math.sqrt(values["kinetic_max"] / values["m_min"]),
        speed_limit=speed,
        q_m_min=tuple(configs["m_min"]),
        q_m_max=tuple(configs["m_max"]),
        q_c_max=tuple(configs["c_max"]),
        q_g_max=tuple(configs["g_max"]),
        q_kinetic_max=tuple(configs["kinetic_max"]),
        velocity_set=kind,
        velocity_limits=tuple(vlim),
        lower=tuple(lower),
        upper=tuple(upper),
        samples=n_samples,
        seed=int(seed),
        refined=refine,
        m_min_sampled=sampled["m_min"],
        m_max_sampled=sampled["m_max"],
        c_max_sampled=sampled["c_max"],
        g_max_sampled=sampled["g_max"],
        kinetic_max_sampled=sampled["kinetic_max"],
        c_rel_max=values["c_rel_max"],
        q_c_rel_max=tuple(configs["c_rel_max"]),
        c_rel_max_sampled=sampled["c_rel_max"],
    )
