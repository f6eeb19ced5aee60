"""Disturbance sets and the bound d_O of (15) on ‖d‖ = ‖M⁻¹(q) d_ext‖ (9).

d_O is computed as the sup over sampled (and locally refined) configurations of the
tight value for the set the user describes:

* :class:`NormBall` ‖d_ext‖ ≤ r:          sup_q r/λ_min(M(q)) = r/m_o;
* :class:`Box` |d_ext,i| ≤ b_i:           max over the 2ⁿ vertices of ‖M⁻¹(q) d_ext‖;
* :class:`Polytope` conv{v_1 … v_k}:      max over the vertices of ‖M⁻¹(q) v_j‖;
* :class:`ContactForce` ‖f‖ ≤ F at frame: ‖M⁻¹(q) Jᵀ(q)‖₂ F (J: linear frame Jacobian).

‖M⁻¹ d‖ is convex in d, so the max over a box or polytope is at a vertex: these values are
exact per configuration. Sets given together add up (triangle inequality, per q).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ismo._types import FloatArray
from ismo._validation import nonnegative_scalar
from ismo.design.sampling import (
    DEFAULT_SAMPLES,
    MAX_VERTEX_JOINTS,
    REFINE_STARTS,
    configuration_box,
    half_box_vertices,
    refine_extreme,
    sample_configurations,
    worst_indices,
)
from ismo.errors import InvalidParameterError, UnknownFrameError

if TYPE_CHECKING:
    from ismo.model.robot import Robot

__all__ = [
    "Box",
    "ContactForce",
    "DisturbanceBound",
    "DisturbanceSet",
    "NormBall",
    "Polytope",
    "compute_disturbance_bound",
    "describe_sets",
    "disturbance_bound_of_sets",
    "disturbance_sets",
]


@dataclass(frozen=True)
class NormBall:
    """Disturbance set ‖d_ext‖ ≤ radius.

    Attributes:
        radius: bound on ‖d_ext‖ [N m].
    """

    radius: float

    def __post_init__(self) -> None:
        """Validate the radius (finite, >= 0)."""
        object.__setattr__(self, "radius", nonnegative_scalar("disturbance_bound", self.radius))


@dataclass(frozen=True)
class Box:
    """Disturbance set |d_ext,i| ≤ half_width_i.

    Attributes:
        half_width: per-joint bound b_i [N m].
    """

    half_width: tuple[float, ...]

    def __post_init__(self) -> None:
        """Validate the half-widths (finite, >= 0)."""
        hw = tuple(
            nonnegative_scalar(f"disturbance_bound[{i}]", v) for i, v in enumerate(self.half_width)
        )
        object.__setattr__(self, "half_width", hw)


@dataclass(frozen=True)
class Polytope:
    """Disturbance set conv{vertices}, e.g. ±k_dst for d_ext = σ(t) k_dst with |σ| ≤ 1.

    Attributes:
        vertices: the polytope's vertices, k rows of nv values [N m].
    """

    vertices: tuple[tuple[float, ...], ...]

    def __post_init__(self) -> None:
        """Validate the vertices (finite, equal lengths)."""
        arr = np.asarray(self.vertices, dtype=np.float64)
        if arr.ndim != 2 or arr.shape[0] < 1 or not np.all(np.isfinite(arr)):
            raise InvalidParameterError(
                "disturbance_bound as a polytope must be a finite (k, nv) array of vertices "
                f"with k >= 1, but got shape {arr.shape}.",
                name="disturbance_bound",
                value=self.vertices,
            )
        object.__setattr__(self, "vertices", tuple(tuple(float(x) for x in r) for r in arr))


@dataclass(frozen=True)
class ContactForce:
    """Disturbance set d_ext = Jᵀ(q) f with ‖f‖ ≤ force at a frame (linear Jacobian).

    Attributes:
        force: bound on the contact force ‖f‖ [N].
        frame: name of the frame in the robot's model where the force acts.
    """

    force: float
    frame: str

    def __post_init__(self) -> None:
        """Validate the force bound and the frame name type."""
        object.__setattr__(self, "force", nonnegative_scalar("contact_force_bound", self.force))
        if not isinstance(self.frame, str) or not self.frame:
            raise InvalidParameterError(
                f"contact_frame must be a frame name (a non-empty string), got {self.frame!r}.",
                name="contact_frame",
                value=self.frame,
            )


DisturbanceSet = NormBall | Box | Polytope | ContactForce
_SET_TYPES = (NormBall, Box, Polytope, ContactForce)


def disturbance_sets(
    nv: int,
    *,
    disturbance_bound: Any = None,
    contact_force_bound: float | None = None,
    contact_frame: str | None = None,
) -> tuple[DisturbanceSet, ...]:
    """Turn the user's description of d_ext into disturbance sets.

    Args:
        nv: number of joints.
        disturbance_bound: a :class:`NormBall`, :class:`Box`, :class:`Polytope` [N m] or
            :class:`ContactForce` [N], a sequence of them (their bounds add up, e.g. a
            contact at each of several frames), or None. Deprecated (a
            DeprecationWarning): a bare scalar (read as a ball ‖d_ext‖ ≤ r), (nv,) array
            (a box) or (k, nv) array (polytope vertices).
        contact_force_bound: ball of contact forces [N] at ``contact_frame``, or None.
        contact_frame: frame name; required with ``contact_force_bound``.

    Returns:
        The sets (possibly empty).
    """
    out: list[DisturbanceSet] = []
    if isinstance(disturbance_bound, _SET_TYPES):
        out.append(disturbance_bound)
    elif (
        isinstance(disturbance_bound, (tuple, list))
        and disturbance_bound
        and all(isinstance(s, _SET_TYPES) for s in disturbance_bound)
    ):
        out.extend(disturbance_bound)
    elif disturbance_bound is not None:
        arr = np.asarray(disturbance_bound, dtype=np.float64)
        if arr.ndim == 0:
            implicit: DisturbanceSet = NormBall(float(arr))
            spelled = f"ismo.NormBall({float(arr)!r})"
            reading = "a ball ‖d_ext‖ ≤ r"
        elif arr.ndim == 1 and arr.shape[0] == nv:
            implicit = Box(tuple(float(x) for x in arr))
            spelled = f"ismo.Box({list(implicit.half_width)!r})"
            reading = "a box |d_ext,i| ≤ b_i"
        elif arr.ndim == 2 and arr.shape[1] == nv:
            implicit = Polytope(tuple(tuple(float(x) for x in r) for r in arr))
            spelled = "ismo.Polytope(vertices)"
            reading = "the vertices of a polytope"
        else:
            raise InvalidParameterError(
                f"disturbance_bound must be an ismo.NormBall, ismo.Box or ismo.Polytope "
                f"(or, deprecated, a scalar [N m], a ({nv},) box or a (k, {nv}) array of "
                f"polytope vertices), but got shape {arr.shape}.",
                name="disturbance_bound",
                value=disturbance_bound,
            )
        warnings.warn(
            f"disturbance_bound as a bare {'number' if arr.ndim == 0 else 'array'} is "
            f"deprecated: it is read as {reading} [N m], and a scalar r (a ball) and [r]*nv "
            f"(a box) give different bounds. Say which with disturbance_bound={spelled}.",
            DeprecationWarning,
            stacklevel=3,
        )
        out.append(implicit)
    if contact_force_bound is not None:
        if contact_frame is None:
            raise InvalidParameterError(
                "contact_force_bound needs contact_frame, the name of the frame where the "
                "force acts (e.g. 'panda_hand_tcp').",
                name="contact_frame",
                value=contact_frame,
            )
        out.append(ContactForce(float(contact_force_bound), contact_frame))
    elif contact_frame is not None:
        raise InvalidParameterError(
            f"contact_frame={contact_frame!r} was given without contact_force_bound [N].",
            name="contact_frame",
            value=contact_frame,
        )
    for s in out:
        if isinstance(s, Box) and len(s.half_width) != nv:
            raise InvalidParameterError(
                f"disturbance_bound box has {len(s.half_width)} entries, the robot has {nv}.",
                name="disturbance_bound",
                value=s.half_width,
            )
        if isinstance(s, Polytope) and len(s.vertices[0]) != nv:
            raise InvalidParameterError(
                f"disturbance_bound vertices have {len(s.vertices[0])} entries, the robot has "
                f"{nv}.",
                name="disturbance_bound",
                value=s.vertices,
            )
    return tuple(out)


def describe_sets(sets: Sequence[DisturbanceSet]) -> str:
    """The disturbance sets in words, with their units (``"none"`` for no set)."""
    parts = []
    for s in sets:
        if isinstance(s, NormBall):
            parts.append(f"ball ‖d_ext‖ ≤ {s.radius!r} [N m]")
        elif isinstance(s, Box):
            parts.append(f"box |d_ext,i| ≤ {list(s.half_width)} [N m]")
        elif isinstance(s, Polytope):
            parts.append(f"polytope of {len(s.vertices)} vertices of d_ext [N m]")
        else:
            parts.append(f"contact force ‖f‖ ≤ {s.force!r} [N] at {s.frame!r}")
    return " + ".join(parts) if parts else "none"


class _DisturbanceEval:
    """Per-configuration tight sup of ‖M⁻¹(q) d_ext‖ over the given sets."""

    def __init__(self, robot: Robot, sets: Sequence[DisturbanceSet]) -> None:
        self.dyn = robot.dynamics()
        n = robot.nv
        self.radius = sum(s.radius for s in sets if isinstance(s, NormBall))
        verts: list[FloatArray] = []
        for s in sets:
            if isinstance(s, Box):
                b = np.asarray(s.half_width)
                if n > MAX_VERTEX_JOINTS:
                    # Too many vertices: the enclosing ball is a guaranteed bound.
                    self.radius += float(np.linalg.norm(b))
                    continue
                # ±d give the same norm: half the vertices suffice.
                verts.append(half_box_vertices(b))
            elif isinstance(s, Polytope):
                verts.append(np.asarray(s.vertices))
        self.vertex_sets = verts
        self.contacts: list[tuple[int, float]] = []
        model = robot.model
        for s in sets:
            if isinstance(s, ContactForce):
                if not model.existFrame(s.frame):
                    names = [f.name for f in model.frames]
                    raise UnknownFrameError(s.frame, names, source=robot.source or None)
                self.contacts.append((int(model.getFrameId(s.frame)), s.force))

    def __call__(self, q: FloatArray) -> float:
        dyn = self.dyn
        m = dyn.mass_matrix(q)
        total = 0.0
        if self.radius > 0.0:
            total += self.radius / float(np.linalg.eigvalsh(m)[0])
        for verts in self.vertex_sets:
            total += float(np.max(np.linalg.norm(np.linalg.solve(m, verts.T), axis=0)))
        for fid, force in self.contacts:
            jac = dyn.frame_jacobian(q, fid, "world")[:3]
            total += force * float(np.linalg.norm(np.linalg.solve(m, jac.T), ord=2))
        return total


@dataclass(frozen=True)
class DisturbanceBound:
    """d_O of (15) for a disturbance set, with the configuration attaining it.

    Attributes:
        d_max: d_O, sup over q of the tight sup of ‖M⁻¹(q) d_ext‖ [rad/s²].
        q_d_max: configuration attaining it [rad].
        d_max_sampled: the sampled-only value (optimistic) [rad/s²].
        description: the disturbance set in words, with its units.
        samples: number of configurations sampled [-].
        refined: True if the worst samples were refined by local optimisation [-].
    """

    d_max: float
    q_d_max: tuple[float, ...]
    d_max_sampled: float
    description: str
    samples: int
    refined: bool


def compute_disturbance_bound(
    robot: Robot,
    *,
    disturbance_bound: Any = None,
    contact_force_bound: float | None = None,
    contact_frame: str | None = None,
    samples: int = DEFAULT_SAMPLES,
    seed: int = 0,
    refine: bool = True,
) -> DisturbanceBound:
    """Compute d_O of (15) for a description of d_ext (see :func:`disturbance_sets`).

    Args:
        robot: the robot; its model is only read.
        disturbance_bound: scalar ball [N m], (nv,) box, or (k, nv) polytope vertices.
        contact_force_bound: ball of contact forces [N] at ``contact_frame``.
        contact_frame: frame name for ``contact_force_bound``.
        samples: number of quasi-random configurations.
        seed: seed of the scrambled Halton sequence.
        refine: refine the worst samples by bounded L-BFGS-B.

    Returns:
        The bound d_O [rad/s²] and where it is attained.
    """
    sets = disturbance_sets(
        robot.nv,
        disturbance_bound=disturbance_bound,
        contact_force_bound=contact_force_bound,
        contact_frame=contact_frame,
    )
    return disturbance_bound_of_sets(robot, sets, samples=samples, seed=seed, refine=refine)


def disturbance_bound_of_sets(
    robot: Robot, sets: Sequence[DisturbanceSet], *, samples: int, seed: int, refine: bool
) -> DisturbanceBound:
    """d_O of (15) for disturbance sets already built by :func:`disturbance_sets`.

    Args:
        robot: the robot; its model is only read.
        sets: the disturbance sets (their bounds add up).
        samples: number of quasi-random configurations.
        seed: seed of the scrambled Halton sequence.
        refine: refine the worst samples by bounded L-BFGS-B.

    Returns:
        The bound d_O [rad/s²] and where it is attained.
    """
    qs = sample_configurations(robot, samples, seed=seed)
    if not sets:
        return DisturbanceBound(0.0, tuple(qs[0]), 0.0, "none", samples, refine)
    fun = _DisturbanceEval(robot, sets)
    vals = np.array([fun(q) for q in qs])
    order = worst_indices(vals, REFINE_STARTS)
    sampled = float(vals[order[0]])
    best, q_best = sampled, qs[order[0]]
    if refine:
        lower, upper = configuration_box(robot)
        neg, q_best = refine_extreme(lambda q: -fun(q), qs[order], lower, upper)
        best = -neg
    return DisturbanceBound(
        d_max=float(best),
        q_d_max=tuple(float(x) for x in q_best),
        d_max_sampled=sampled,
        description=describe_sets(sets),
        samples=int(samples),
        refined=bool(refine),
    )
