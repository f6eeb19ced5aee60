"""Gain design from the sufficient conditions (26) and (35), and the check of those conditions.

Disturbance sets. The bound d_O of (15) is on ‖d‖ = ‖M⁻¹(q) d_ext‖ (9). It is computed
as the sup over sampled (and locally refined) configurations of the tight value for the
set the user describes:

* :class:`NormBall` ‖d_ext‖ ≤ r:          sup_q r/λ_min(M(q)) = r/m_o;
* :class:`Box` |d_ext,i| ≤ b_i:           max over the 2ⁿ vertices of ‖M⁻¹(q) d_ext‖;
* :class:`Polytope` conv{v_1 … v_k}:      max over the vertices of ‖M⁻¹(q) v_j‖;
* :class:`ContactForce` ‖f‖ ≤ F at frame: ‖M⁻¹(q) Jᵀ(q)‖₂ F (J: linear frame Jacobian).

‖M⁻¹ d‖ is convex in d, so the max over a box or polytope is at a vertex: these values are
exact per configuration. Sets given together add up (triangle inequality, per q).

The design rule is documented in :func:`design_report` and docs/gain_design.md.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, ClassVar, Literal

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ismo._validation import nonnegative_scalar
from ismo.design.bounds import (
    DEFAULT_SAMPLES,
    MAX_VERTEX_JOINTS,
    REFINE_STARTS,
    DynamicsBounds,
    _Dyn,
    _worst,
    compute_bounds,
    configuration_box,
    refine_extreme,
    sample_configurations,
)
from ismo.errors import GainConditionError, InvalidParameterError
from ismo.observers.gains import ISMOGains

if TYPE_CHECKING:
    from ismo.model.robot import Robot

__all__ = [
    "GAIN_UNITS",
    "INEQUALITY_UNITS",
    "Box",
    "ContactForce",
    "DesignReport",
    "DisturbanceBound",
    "Inequality",
    "NormBall",
    "Polytope",
    "check_conditions",
    "compute_disturbance_bound",
    "convergence_times",
    "design_gains",
    "design_report",
    "disturbance_sets",
]

FloatArray = NDArray[np.float64]

#: dt·(Γ2 + ε_s/δ_u) of the e2 loop inside the boundary layers (Table V at 1 kHz: 0.81).
DEFAULT_STEP_GAIN = 0.8
#: k_s/L2: s-loop bandwidth over e2-loop bandwidth; 3 gives damping ζ = √3/2 ≈ 0.87.
S_TO_E2_RATIO = 3.0
#: L2/L1: e2-loop bandwidth over e1-loop bandwidth (Table V: 808/162 ≈ 5).
E2_TO_E1_RATIO = 5.0
#: Γ1 share of the e1-loop gain L1 = Γ1 + α_s/δ_e (Table V: 112/162 ≈ 0.7).
GAMMA1_SHARE = 0.7
#: δ_e/δ_s (Table V: 0.2/0.1).
DELTA_E_OVER_S = 2.0
#: δ_s ≥ QUANT_STEPS · q_step · √nv: the s noise of an encoder stays inside the layer.
QUANT_STEPS = 3.0
#: ε_s/δ_u is at least this share of L2, so Γ2 never takes the whole e2 loop.
MIN_INJECTION_SHARE = 0.25

#: Unit of every :class:`~ismo.ISMOGains` field, in ASCII, as its docstring gives it.
GAIN_UNITS: Mapping[str, str] = MappingProxyType(
    {
        "alpha_s": "rad/s",
        "rho_s": "rad/s",
        "eps_s": "rad/s^2",
        "gamma1": "1/s",
        "gamma2": "1/s",
        "delta_e": "rad",
        "delta_s": "rad",
        "delta_u": "rad/s",
    }
)

#: Unit of both sides and of the margin of every :class:`Inequality`, by its ``name``
#: (``"-"``: a dimensionless discrete-time step, dt times a loop gain).
INEQUALITY_UNITS: Mapping[str, str] = MappingProxyType(
    {
        "rho_s": "rad/s",
        "alpha_s": "rad/s",
        "eps_s": "rad/s^2",
        "eps_s_layer": "rad/s^2",
        "gamma1": "1/s",
        "gamma2": "1/s",
        "v1_rate": "rad/s",
        "gamma1_dt": "-",
        "s_loop_dt": "-",
        "e2_loop_dt": "-",
        "e1_loop_dt": "-",
    }
)


# ------------------------------------------------------------------ disturbance sets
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
                f"with k >= 1, but got shape {arr.shape}."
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
                f"contact_frame must be a frame name (a non-empty string), got {self.frame!r}."
            )


DisturbanceSet = NormBall | Box | Polytope | ContactForce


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
        disturbance_bound: a scalar (ball ‖d_ext‖ ≤ r) [N m], a (nv,) array (box), a
            (k, nv) array (polytope vertices), a set object, or None.
        contact_force_bound: ball of contact forces [N] at ``contact_frame``, or None.
        contact_frame: frame name; required with ``contact_force_bound``.

    Returns:
        The sets (possibly empty).
    """
    out: list[DisturbanceSet] = []
    if isinstance(disturbance_bound, (NormBall, Box, Polytope, ContactForce)):
        out.append(disturbance_bound)
    elif disturbance_bound is not None:
        arr = np.asarray(disturbance_bound, dtype=np.float64)
        if arr.ndim == 0:
            out.append(NormBall(float(arr)))
        elif arr.ndim == 1 and arr.shape[0] == nv:
            out.append(Box(tuple(float(x) for x in arr)))
        elif arr.ndim == 2 and arr.shape[1] == nv:
            out.append(Polytope(tuple(tuple(float(x) for x in r) for r in arr)))
        else:
            raise InvalidParameterError(
                f"disturbance_bound must be a scalar [N m], a ({nv},) box or a (k, {nv}) "
                f"array of polytope vertices, but got shape {arr.shape}."
            )
    if contact_force_bound is not None:
        if contact_frame is None:
            raise InvalidParameterError(
                "contact_force_bound needs contact_frame, the name of the frame where the "
                "force acts (e.g. 'panda_hand_tcp')."
            )
        out.append(ContactForce(float(contact_force_bound), contact_frame))
    elif contact_frame is not None:
        raise InvalidParameterError(
            f"contact_frame={contact_frame!r} was given without contact_force_bound [N]."
        )
    for s in out:
        if isinstance(s, Box) and len(s.half_width) != nv:
            raise InvalidParameterError(
                f"disturbance_bound box has {len(s.half_width)} entries, the robot has {nv}."
            )
        if isinstance(s, Polytope) and len(s.vertices[0]) != nv:
            raise InvalidParameterError(
                f"disturbance_bound vertices have {len(s.vertices[0])} entries, the robot has {nv}."
            )
    return tuple(out)


def _describe(sets: Sequence[DisturbanceSet]) -> str:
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
        self.dyn = _Dyn(robot)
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
                grid = np.meshgrid(*([[-1.0, 1.0]] * (n - 1)), indexing="ij")
                signs = np.array(grid).reshape(n - 1, -1)
                # ±d give the same norm: half the vertices suffice.
                verts.append(np.vstack([np.ones(signs.shape[1]), signs]).T * b)
            elif isinstance(s, Polytope):
                verts.append(np.asarray(s.vertices))
        self.vertex_sets = verts
        self.contacts: list[tuple[int, float]] = []
        model = robot.model
        for s in sets:
            if isinstance(s, ContactForce):
                if not model.existFrame(s.frame):
                    names = [f.name for f in model.frames]
                    raise InvalidParameterError(
                        f"contact_frame {s.frame!r} is not a frame of the model; valid frames "
                        f"include {names[-6:]} (of {len(names)})."
                    )
                self.contacts.append((int(model.getFrameId(s.frame)), s.force))

    def __call__(self, q: FloatArray) -> float:
        dyn = self.dyn
        m = dyn.mass(q)
        total = 0.0
        if self.radius > 0.0:
            total += self.radius / float(np.linalg.eigvalsh(m)[0])
        for verts in self.vertex_sets:
            total += float(np.max(np.linalg.norm(np.linalg.solve(m, verts.T), axis=0)))
        if self.contacts:
            qp = dyn.qp(q)
            pin.computeJointJacobians(dyn.model, dyn.data, qp)
            pin.updateFramePlacements(dyn.model, dyn.data)
            for fid, force in self.contacts:
                jac = pin.getFrameJacobian(
                    dyn.model, dyn.data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
                )[:3]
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
    return _disturbance_bound(robot, sets, samples=samples, seed=seed, refine=refine)


def _disturbance_bound(
    robot: Robot, sets: Sequence[DisturbanceSet], *, samples: int, seed: int, refine: bool
) -> DisturbanceBound:
    qs = sample_configurations(robot, samples, seed=seed)
    if not sets:
        return DisturbanceBound(0.0, tuple(qs[0]), 0.0, "none", samples, refine)
    fun = _DisturbanceEval(robot, sets)
    vals = np.array([fun(q) for q in qs])
    order = _worst(vals, REFINE_STARTS)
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
        description=_describe(sets),
        samples=int(samples),
        refined=bool(refine),
    )


# ------------------------------------------------------------------ inequalities
@dataclass(frozen=True)
class Inequality:
    """One sufficient condition ``lhs > rhs`` (or ``>=``) evaluated for a gain set.

    Both sides and the margin are in the unit :attr:`unit` of the condition
    (:data:`INEQUALITY_UNITS`), e.g. rad/s for (26).

    Attributes:
        name: short identifier, e.g. ``"rho_s"``.
        equation: the paper's equation number, e.g. ``"(26)"``.
        text: the inequality in words, with the values substituted.
        lhs: left-hand side [unit].
        rhs: right-hand side [unit].
        strict: True for ``>``, False for ``>=``.
        satisfied: whether it holds.
        margin: lhs − rhs (ϱ_0, ε_0, … of the paper when positive) [unit].
    """

    name: str
    equation: str
    text: str
    lhs: float
    rhs: float
    strict: bool
    satisfied: bool
    margin: float

    @property
    def unit(self) -> str:
        """Unit of both sides and of the margin, in ASCII; ``""`` for an unknown name."""
        return INEQUALITY_UNITS.get(self.name, "")

    def __str__(self) -> str:
        """The inequality with its margin, e.g. ``(26) ϱ_s ≥ ...: margin 12.3 [rad/s] (ok)``."""
        state = "ok" if self.satisfied else "VIOLATED"
        unit = f" [{self.unit}]" if self.unit else ""
        return f"{self.equation} {self.text}: margin {self.margin:.6g}{unit} ({state})"


def _ineq(name: str, eq: str, text: str, lhs: float, rhs: float, *, strict: bool) -> Inequality:
    ok = lhs > rhs if strict else lhs >= rhs
    return Inequality(name, eq, text, float(lhs), float(rhs), strict, bool(ok), float(lhs - rhs))


def check_conditions(
    gains: ISMOGains,
    bounds: DynamicsBounds,
    *,
    d_max: float = 0.0,
    uncertainty_bound: float = 0.0,
    velocity_hat_bound: float | None = None,
    dt: float | None = None,
    discretization: str = "implicit",
) -> tuple[Inequality, ...]:
    """Evaluate every condition of Theorems 1 and 2 (and, with ``dt``, of the discretisation).

    Args:
        gains: the gains to check.
        bounds: dynamics bounds (m_o, c_O, K_O).
        d_max: d_O of (15) [rad/s²].
        uncertainty_bound: h_O of (21) [rad/s²].
        velocity_hat_bound: bound on ‖x̂2‖ for (35) [rad/s]; default
            min(speed_limit, velocity_max) of ``bounds``.
        dt: sample period [s]; with it the discrete-time stability conditions are added.
        discretization: ``"implicit"`` or ``"euler"`` (which discrete conditions apply).

    Returns:
        All inequalities, satisfied or not.
    """
    nv = bounds.nv
    g1 = gains.gamma1_vector(nv)
    g2 = gains.gamma2_vector(nv)
    v_hat = (
        min(bounds.speed_limit, bounds.velocity_max)
        if velocity_hat_bound is None
        else float(velocity_hat_bound)
    )
    v_cor = math.sqrt(bounds.kinetic_max / bounds.m_min)
    g2_35 = bounds.c_max / bounds.m_min * v_hat
    g2_47 = bounds.c_rel_max * v_hat
    scalar_g2 = bool(np.all(g2 == g2[0]))
    out = [
        _ineq(
            "rho_s",
            "(26)",
            f"ϱ_s = {gains.rho_s:.6g} ≥ √(K_O/m_o) + ϱ_0 = {v_cor:.6g} + ϱ_0, ϱ_0 > 0",
            gains.rho_s,
            v_cor,
            strict=True,
        ),
        _ineq("alpha_s", "(35)", f"α_s = {gains.alpha_s:.6g} > 0", gains.alpha_s, 0.0, strict=True),
        _ineq(
            "eps_s",
            "(35)",
            f"ε_s = {gains.eps_s:.6g} > ε_0 + h_O + d_O = ε_0 + {uncertainty_bound:.6g} + "
            f"{d_max:.6g}, ε_0 > 0",
            gains.eps_s,
            uncertainty_bound + d_max,
            strict=True,
        ),
        _ineq(
            "eps_s_layer",
            "(35)+(50)",
            f"ε_s/2 + min Γ2·δ_u = {gains.eps_s / 2 + g2.min() * gains.delta_u:.6g} > h_O + "
            f"d_O = {uncertainty_bound + d_max:.6g} (e2 stays in its layer δ_u)",
            gains.eps_s / 2.0 + float(g2.min()) * gains.delta_u,
            uncertainty_bound + d_max,
            strict=True,
        ),
        _ineq("gamma1", "(35)", f"min Γ1 = {g1.min():.6g} > 0", float(g1.min()), 0.0, strict=True),
        # (35) is a sufficient condition for (47), Γ2 M + ½(C + Cᵀ)(q, x̂2) > 0, which is
        # what the proof of Theorem 2 uses. For a scalar Γ2 (47) is checked itself: on the
        # Panda it needs 150 times less than (35) as printed (docs/gain_design.md).
        _ineq(
            "gamma2",
            "(47)",
            f"Γ2 = {g2.min():.6g} > c_rel·‖x̂2‖ = {bounds.c_rel_max:.6g}·{v_hat:.6g} = "
            f"{g2_47:.6g}, so Γ2 M + ½(C + Cᵀ) > 0 (the printed (35) asks "
            f"(c_O/m_o)‖x̂2‖ = {g2_35:.6g})",
            float(g2.min()),
            g2_47,
            strict=True,
        )
        if scalar_g2
        else _ineq(
            "gamma2",
            "(35)",
            f"min Γ2 = {g2.min():.6g} > (c_O/m_o)‖x̂2‖ = {bounds.c_max:.6g}/{bounds.m_min:.6g}"
            f"·{v_hat:.6g} = {g2_35:.6g} (per-joint Γ2: the printed (35) is checked)",
            float(g2.min()),
            g2_35,
            strict=True,
        ),
        _ineq(
            "v1_rate",
            "(39)+(50)",
            f"2·min Γ1·δ_e = {2 * g1.min() * gains.delta_e:.6g} ≥ α_s = {gains.alpha_s:.6g} "
            "(V̇1 ≤ −α_s√(2V1) outside the e1 layer)",
            2.0 * float(g1.min()) * gains.delta_e,
            gains.alpha_s,
            strict=False,
        ),
    ]
    if dt is not None:
        l2 = float(g2.max()) + (gains.eps_s / gains.delta_u if gains.delta_u > 0 else math.inf)
        out.append(
            _ineq(
                "gamma1_dt",
                "(16) discrete",
                f"1 > dt·max Γ1 = {dt * g1.max():.6g} (explicit Γ1 term; keep well below 1)",
                1.0,
                dt * float(g1.max()),
                strict=True,
            )
        )
        if discretization == "euler":
            ks = (gains.rho_s + v_hat) / gains.delta_s if gains.delta_s > 0 else math.inf
            l1 = float(g1.max()) + (
                gains.alpha_s / gains.delta_e if gains.delta_e > 0 else math.inf
            )
            out += [
                _ineq(
                    "s_loop_dt",
                    "(50) euler",
                    f"2 > dt·(ϱ_s+‖x̂2‖)/δ_s = {dt * ks:.6g}",
                    2.0,
                    dt * ks,
                    strict=True,
                ),
                _ineq(
                    "e2_loop_dt",
                    "(50) euler",
                    f"2 > dt·(Γ2+ε_s/δ_u) = {dt * l2:.6g}",
                    2.0,
                    dt * l2,
                    strict=True,
                ),
                _ineq(
                    "e1_loop_dt",
                    "(50) euler",
                    f"2 > dt·(Γ1+α_s/δ_e) = {dt * l1:.6g}",
                    2.0,
                    dt * l1,
                    strict=True,
                ),
            ]
    return tuple(out)


def convergence_times(
    e1_0: float, e2_t1: float, *, alpha_s: float, eps_0: float, m_min: float, m_max: float
) -> tuple[float, float]:
    """Upper bounds t1 and t2 of (36) [s].

    t1 < ‖e1(0)‖/α_s (41) and t2 < t1 + ‖ē2(t1)‖/(ε_0 √m_o) from the proof of Theorem 2,
    with ‖ē2(t1)‖ = ‖L_M e2(t1)‖ ≤ √m_O ‖e2(t1)‖. (36) prints ε_s in place of ε_0; the
    proof (after (48)) gives ε_0 = ε_s − d_O − h_O, the larger (safe) bound used here.

    Args:
        e1_0: ‖e1(0)‖ [rad].
        e2_t1: ‖e2(t1)‖ [rad/s] (or ‖ē2(t1)‖·/√m_O if known).
        alpha_s: α_s [rad/s].
        eps_0: ε_0 > 0 [rad/s²].
        m_min: m_o [kg m²].
        m_max: m_O [kg m²].

    Returns:
        ``(t1, t2)`` [s]; t2 is infinite when ε_0 ≤ 0.
    """
    t1 = float(e1_0) / alpha_s
    if eps_0 <= 0.0:
        return t1, math.inf
    return t1, t1 + math.sqrt(m_max) * float(e2_t1) / (eps_0 * math.sqrt(m_min))


# ------------------------------------------------------------------ design
@dataclass(frozen=True)
class DesignReport:
    """Everything :func:`design_report` used and concluded.

    The class attribute :attr:`UNITS` maps every numeric field to its unit in ASCII (the
    units of the gains are :data:`GAIN_UNITS`, of the bounds ``DynamicsBounds.UNITS``, of
    the inequalities :data:`INEQUALITY_UNITS`); :meth:`summary` prints each with its unit.

    Attributes:
        gains: the designed gains.
        bounds: the dynamics bounds used.
        d_max: d_O of (15) [rad/s²].
        q_d_max: where d_O is attained [rad].
        d_max_sampled: sampled-only d_O [rad/s²].
        disturbance: the disturbance set in words, with its units.
        uncertainty_bound: h_O of (21) [rad/s²].
        velocity_hat_bound: bound v̂ on ‖x̂2‖ used for Γ2 in (35) and (47) [rad/s].
        dt: sample period [s].
        discretization: ``"implicit"`` or ``"euler"``.
        margin: relative margin of every gain over its condition [-].
        quantization: encoder step used for the boundary-layer floor [rad].
        step_gain: target dt·(Γ2 + ε_s/δ_u) [-].
        e2_loop_gain: L2 = Γ2 + ε_s/δ_u inside the layers [1/s] (the implicit observer
            substeps when dt times it exceeds 2).
        s_loop_gain: k_s = ϱ_s/δ_s, smallest s-loop gain inside the layer [1/s].
        e1_loop_gain: L1 = Γ1 + α_s/δ_e [1/s].
        initial_e1: ‖e1(0)‖ for t1 [rad].
        initial_e2: ‖e2(t1)‖ for t2 [rad/s].
        t1: bound (36) on the e1 convergence time [s].
        t2: bound (36) on the e2 convergence time [s].
        inequalities: every condition with its margin.
        notes: remarks of the design (e.g. a rule that could not be met).
    """

    #: Unit of every numeric field, in ASCII (``"-"``: dimensionless).
    UNITS: ClassVar[Mapping[str, str]] = MappingProxyType(
        {
            "d_max": "rad/s^2",
            "q_d_max": "rad",
            "d_max_sampled": "rad/s^2",
            "uncertainty_bound": "rad/s^2",
            "velocity_hat_bound": "rad/s",
            "dt": "s",
            "margin": "-",
            "quantization": "rad",
            "step_gain": "-",
            "e2_loop_gain": "1/s",
            "s_loop_gain": "1/s",
            "e1_loop_gain": "1/s",
            "initial_e1": "rad",
            "initial_e2": "rad/s",
            "t1": "s",
            "t2": "s",
        }
    )

    gains: ISMOGains
    bounds: DynamicsBounds
    d_max: float
    q_d_max: tuple[float, ...]
    d_max_sampled: float
    disturbance: str
    uncertainty_bound: float
    velocity_hat_bound: float
    dt: float
    discretization: str
    margin: float
    quantization: float
    step_gain: float
    e2_loop_gain: float
    s_loop_gain: float
    e1_loop_gain: float
    initial_e1: float
    initial_e2: float
    t1: float
    t2: float
    inequalities: tuple[Inequality, ...]
    notes: tuple[str, ...] = field(default=())

    @property
    def violated(self) -> tuple[Inequality, ...]:
        """The inequalities that do not hold."""
        return tuple(i for i in self.inequalities if not i.satisfied)

    def summary(self) -> str:
        """A human-readable multi-line report; every quantity carries its unit in brackets.

        The lines are: the dynamics bounds used (6 significant digits; ``ismo bounds`` or
        :meth:`DynamicsBounds.summary` gives them in full), the disturbance with d_O and h_O,
        the bound v̂ on ‖x̂2‖, the gains (full precision), the loop gains L2, k_s and L1,
        the convergence times of (36), then one line per inequality (both sides and the
        margin in the unit printed after the margin) and the notes.
        """
        b = self.bounds
        bu = DynamicsBounds.UNITS
        u = self.UNITS
        gains = ", ".join(f"{k}={v!r} [{GAIN_UNITS[k]}]" for k, v in self.gains.to_dict().items())
        lines = [
            f"bounds: m_o={b.m_min:.6g} [{bu['m_min']}], m_O={b.m_max:.6g} [{bu['m_max']}], "
            f"c_O={b.c_max:.6g} [{bu['c_max']}], c_rel={b.c_rel_max:.6g} [{bu['c_rel_max']}], "
            f"g_O={b.g_max:.6g} [{bu['g_max']}], K_O={b.kinetic_max:.6g} [{bu['kinetic_max']}], "
            f"√(K_O/m_o)={b.velocity_max:.6g} [{bu['velocity_max']}] "
            f"(samples={b.samples} [{bu['samples']}], "
            f"{'refined' if b.refined else 'sampled only'})",
            f"disturbance: {self.disturbance}; d_O={self.d_max:.6g} [{u['d_max']}], "
            f"h_O={self.uncertainty_bound:.6g} [{u['uncertainty_bound']}]",
            f"velocity: ‖x̂2‖ ≤ v̂={self.velocity_hat_bound:.6g} [{u['velocity_hat_bound']}] "
            "(used for Γ2 in (35) and (47))",
            f"gains: {gains}",
            f"loops ({self.discretization}, dt={self.dt!r} [{u['dt']}]): "
            f"e2 L2=Γ2+ε_s/δ_u={self.e2_loop_gain:.6g} [{u['e2_loop_gain']}] "
            f"(dt·L2={self.dt * self.e2_loop_gain:.3g} [-]), "
            f"s k_s=ϱ_s/δ_s ≥ {self.s_loop_gain:.6g} [{u['s_loop_gain']}], "
            f"e1 L1=Γ1+α_s/δ_e={self.e1_loop_gain:.6g} [{u['e1_loop_gain']}]",
            f"convergence (36): t1 ≤ {self.t1:.6g} [{u['t1']}], t2 ≤ {self.t2:.6g} [{u['t2']}] "
            f"(‖e1(0)‖={self.initial_e1:.6g} [{u['initial_e1']}], "
            f"‖e2(t1)‖={self.initial_e2:.6g} [{u['initial_e2']}])",
        ]
        lines += [str(i) for i in self.inequalities]
        lines += [f"note: {n}" for n in self.notes]
        return "\n".join(lines)


def design_report(
    robot: Robot,
    *,
    dt: float,
    disturbance_bound: Any = None,
    contact_force_bound: float | None = None,
    contact_frame: str | None = None,
    uncertainty_bound: float = 0.0,
    bounds: DynamicsBounds | None = None,
    margin: float = 0.25,
    quantization: float = 0.0,
    discretization: Literal["implicit", "euler"] = "implicit",
    step_gain: float = DEFAULT_STEP_GAIN,
    velocity_hat_bound: float | None = None,
    initial_error: tuple[float, float | None] = (0.0, None),
    samples: int = DEFAULT_SAMPLES,
    seed: int = 0,
) -> DesignReport:
    r"""Design ISMO gains from (26), (35) and (47) and return the full design report.

    Conditions (each gain exceeds its bound by the factor 1 + ``margin``):

    * (26): ϱ_s = (1+margin)·√(K_O/m_o), so ϱ_0 = margin·√(K_O/m_o);
    * (35) with (50): ε_s = 2(1+margin)·(d_O + h_O), so ε_0 = (1+2·margin)·(d_O + h_O):
      inside the layer u2 = ε_s u1/(‖u1‖+δ_u) is only ε_s/2 at ‖u1‖ = δ_u, and e2
      stays in ‖e2‖ ≤ δ_u only if ε_s/2 + Γ2δ_u > d_O + h_O (Table V: 95 + 52 > 62);
    * (47): Γ2 = (1+margin)·c_rel·v̂ (``DynamicsBounds.c_rel_max``), v̂ =
      ``velocity_hat_bound`` or min(‖v_lim‖, √(K_O/m_o)) (both bound ‖x2‖; x̂2 tracks x2
      in the sliding mode). Theorem 2's proof needs Γ2 M + ½(C + Cᵀ) > 0, (47); (35)'s
      Γ2 > (c_O/m_o)‖x̂2‖ is a sufficient condition for it that is far more conservative
      when M is ill-conditioned (Panda: c_O/m_o = 843 against c_rel = 5.8 per rad/s).

    Boundary layers (inside them the observer is linear; rule calibrated on Table V, which
    it reproduces at 1 kHz up to ε_s and ϱ_s):

    1. e2 loop L2 = Γ2 + ε_s/δ_u = ``step_gain``/dt (0.8: the explicit injection needs no
       substeps; e2 ≈ −d/L2 and the estimate lags by 1/L2), with ε_s/δ_u ≥ L2/4: if Γ2
       of (35) is too large for dt, L2 = Γ2 + ε_s/δ_u grows, the implicit observer
       substeps, and a note says so; δ_u = ε_s/(L2 − Γ2);
    2. s loop k_s = ϱ_s/δ_s = 3·L2 (damping √3/2 of the s–e2 loop λ² + k_s λ + k_s L2),
       with the floor δ_s ≥ 3·q_step·√nv so encoder quantisation stays inside the layer;
       if the floor binds, L2 is lowered to k_s/3 rather than amplifying q_step;
       with ``"euler"`` also dt·(ϱ_s + v̂)/δ_s ≤ ``step_gain``;
    3. δ_e = 2·δ_s; e1 loop L1 = Γ1 + α_s/δ_e = min(L2, step_gain/dt)/5 with
       Γ1 = 0.7·L1 (dt·Γ1 ≤ 0.112 at step_gain 0.8), α_s = 0.3·L1·δ_e. Then
       2Γ1δ_e ≥ α_s, so V̇1 ≤ −α_s√(2V1) (39) holds outside the e1 layer.

    Args:
        robot: the observer's model.
        dt: sample period [s].
        disturbance_bound: scalar ball [N m], (nv,) box, or (k, nv) polytope vertices.
        contact_force_bound: ball of contact forces [N] at ``contact_frame``.
        contact_frame: frame name for ``contact_force_bound``.
        uncertainty_bound: h_O of (21) [rad/s²].
        bounds: precomputed :func:`~ismo.compute_bounds`; computed if None.
        margin: relative margin (> 0) of every gain over its condition.
        quantization: encoder step q_step [rad]; 0 for none.
        discretization: the observer's discretisation.
        step_gain: target dt·(Γ2 + ε_s/δ_u).
        velocity_hat_bound: bound on ‖x̂2‖ for (35) [rad/s].
        initial_error: (‖e1(0)‖ [rad], ‖e2(t1)‖ [rad/s] or None for v̂) for t1, t2.
        samples: configurations sampled for bounds and d_O.
        seed: sampling seed.

    Returns:
        The report; ``report.gains`` are the gains.

    Raises:
        InvalidParameterError: bad arguments, or no disturbance description.
    """
    if discretization not in ("implicit", "euler"):
        raise InvalidParameterError(
            f"discretization must be 'implicit' or 'euler', got {discretization!r}."
        )
    dt = _positive("dt", dt)
    margin = _positive("margin", margin)
    step_gain = _positive("step_gain", step_gain)
    h_o = nonnegative_scalar("uncertainty_bound", uncertainty_bound)
    q_step = nonnegative_scalar("quantization", quantization)
    sets = disturbance_sets(
        robot.nv,
        disturbance_bound=disturbance_bound,
        contact_force_bound=contact_force_bound,
        contact_frame=contact_frame,
    )
    if not sets and h_o == 0.0:
        raise InvalidParameterError(
            "design_gains needs a disturbance description: pass disturbance_bound [N m] "
            "(scalar, per-joint box or (k, nv) vertices) or contact_force_bound [N] with "
            "contact_frame, or a non-zero uncertainty_bound."
        )
    if bounds is None:
        bounds = compute_bounds(robot, samples=samples, seed=seed)
    elif bounds.nv != robot.nv:
        raise InvalidParameterError(
            f"bounds were computed for {bounds.nv} joints but the robot has {robot.nv}."
        )
    dist = _disturbance_bound(robot, sets, samples=samples, seed=seed, refine=True)
    notes: list[str] = []
    nv = robot.nv
    v_hat = (
        min(bounds.speed_limit, bounds.velocity_max)
        if velocity_hat_bound is None
        else _positive("velocity_hat_bound", velocity_hat_bound)
    )
    k = 1.0 + margin
    rho_s = k * math.sqrt(bounds.kinetic_max / bounds.m_min)
    # Factor 2: at ‖u1‖ = δ_u the layer halves u2, and e2 must stay in ‖e2‖ ≤ δ_u.
    eps_s = 2.0 * k * (dist.d_max + h_o)
    # Γ2 from (47), the condition (35) stands in for; see check_conditions.
    gamma2 = max(k * bounds.c_rel_max * v_hat, 1e-9)
    l2_dt = step_gain / dt
    injection = max(l2_dt - gamma2, MIN_INJECTION_SHARE * l2_dt)
    l2 = gamma2 + injection
    if injection > l2_dt - gamma2:
        notes.append(
            f"Γ2 = {gamma2:.6g} [1/s] from (47) leaves no room at dt = {dt!r} [s]: the e2 "
            f"loop is {l2:.6g} [1/s], dt·L2 = {dt * l2:.3g} [-]; the implicit observer "
            "substeps (use a smaller dt or a tighter velocity_hat_bound)."
        )
    delta_s = rho_s / (S_TO_E2_RATIO * l2)
    floor = QUANT_STEPS * q_step * math.sqrt(nv)
    if discretization == "euler":
        floor = max(floor, dt * (rho_s + v_hat) / step_gain)
    if delta_s < floor:
        delta_s = floor
        injection = max(rho_s / (S_TO_E2_RATIO * delta_s) - gamma2, MIN_INJECTION_SHARE * l2_dt)
        l2 = gamma2 + injection
        notes.append(
            f"δ_s raised to its floor {floor:.3g} [rad] (quantisation/discretisation); the "
            f"e2 loop is lowered to {l2:.6g} [1/s] so quantisation is not amplified."
        )
    delta_u = eps_s / injection
    delta_e = DELTA_E_OVER_S * delta_s
    # Γ1 is explicit: base the e1 loop on the dt-limited e2 loop, not an inflated one.
    l1 = min(l2, l2_dt) / E2_TO_E1_RATIO
    gamma1 = GAMMA1_SHARE * l1
    alpha_s = (1.0 - GAMMA1_SHARE) * l1 * delta_e
    gains = ISMOGains(
        alpha_s=alpha_s,
        rho_s=rho_s,
        eps_s=eps_s,
        gamma1=gamma1,
        gamma2=gamma2,
        delta_e=delta_e,
        delta_s=delta_s,
        delta_u=delta_u,
    )
    ineqs = check_conditions(
        gains,
        bounds,
        d_max=dist.d_max,
        uncertainty_bound=h_o,
        velocity_hat_bound=v_hat,
        dt=dt,
        discretization=discretization,
    )
    e1_0 = nonnegative_scalar("initial_error[0]", initial_error[0])
    e2_t1 = (
        v_hat
        if initial_error[1] is None
        else nonnegative_scalar("initial_error[1]", initial_error[1])
    )
    t1, t2 = convergence_times(
        e1_0,
        e2_t1,
        alpha_s=alpha_s,
        eps_0=eps_s - dist.d_max - h_o,
        m_min=bounds.m_min,
        m_max=bounds.m_max,
    )
    return DesignReport(
        gains=gains,
        bounds=bounds,
        d_max=dist.d_max,
        q_d_max=dist.q_d_max,
        d_max_sampled=dist.d_max_sampled,
        disturbance=dist.description,
        uncertainty_bound=h_o,
        velocity_hat_bound=v_hat,
        dt=dt,
        discretization=discretization,
        margin=margin,
        quantization=q_step,
        step_gain=step_gain,
        e2_loop_gain=l2,
        s_loop_gain=rho_s / delta_s,
        e1_loop_gain=gamma1 + alpha_s / delta_e,
        initial_e1=e1_0,
        initial_e2=e2_t1,
        t1=t1,
        t2=t2,
        inequalities=ineqs,
        notes=tuple(notes),
    )


def design_gains(
    robot: Robot,
    *,
    dt: float,
    disturbance_bound: Any = None,
    contact_force_bound: float | None = None,
    contact_frame: str | None = None,
    uncertainty_bound: float = 0.0,
    bounds: DynamicsBounds | None = None,
    margin: float = 0.25,
    **options: Any,
) -> ISMOGains:
    """Design ISMO gains from (26), (35) and (47); see :func:`design_report` for the rule.

    Args:
        robot: the observer's model.
        dt: sample period [s].
        disturbance_bound: scalar ball [N m], (nv,) box, or (k, nv) polytope vertices.
        contact_force_bound: ball of contact forces [N] at ``contact_frame``.
        contact_frame: frame name for ``contact_force_bound``.
        uncertainty_bound: h_O of (21) [rad/s²].
        bounds: precomputed dynamics bounds; computed if None.
        margin: relative margin (> 0) of every gain over its condition.
        **options: further keywords of :func:`design_report` (quantization,
            discretization, step_gain, velocity_hat_bound, initial_error, samples, seed).

    Returns:
        The gains.
    """
    return design_report(
        robot,
        dt=dt,
        disturbance_bound=disturbance_bound,
        contact_force_bound=contact_force_bound,
        contact_frame=contact_frame,
        uncertainty_bound=uncertainty_bound,
        bounds=bounds,
        margin=margin,
        **options,
    ).gains


def _positive(name: str, value: Any) -> float:
    v = nonnegative_scalar(name, value)
    if v == 0.0:
        raise InvalidParameterError(f"{name} must be > 0, got {v!r}.")
    return v


def gains_check(
    gains: ISMOGains,
    bounds: DynamicsBounds,
    *,
    disturbance_bound: Any = None,
    contact_force_bound: float | None = None,
    contact_frame: str | None = None,
    uncertainty_bound: float = 0.0,
    robot: Robot | None = None,
    strict: bool = False,
    dt: float | None = None,
    discretization: str = "implicit",
    velocity_hat_bound: float | None = None,
    samples: int = DEFAULT_SAMPLES,
    seed: int = 0,
) -> list[Inequality]:
    """Implementation of :meth:`ISMOGains.check`; see there."""
    sets = disturbance_sets(
        bounds.nv,
        disturbance_bound=disturbance_bound,
        contact_force_bound=contact_force_bound,
        contact_frame=contact_frame,
    )
    d_max = 0.0
    if sets:
        only_ball = all(isinstance(s, NormBall) for s in sets)
        if robot is None and not only_ball:
            raise InvalidParameterError(
                "ISMOGains.check needs robot=... to bound a box, polytope or contact-force "
                "disturbance (d_O depends on M(q)); a scalar ball needs only the bounds."
            )
        if robot is None:
            d_max = sum(s.radius for s in sets if isinstance(s, NormBall)) / bounds.m_min
        else:
            d_max = _disturbance_bound(robot, sets, samples=samples, seed=seed, refine=True).d_max
    ineqs = check_conditions(
        gains,
        bounds,
        d_max=d_max,
        uncertainty_bound=nonnegative_scalar("uncertainty_bound", uncertainty_bound),
        velocity_hat_bound=velocity_hat_bound,
        dt=dt,
        discretization=discretization,
    )
    bad = [i for i in ineqs if not i.satisfied]
    if strict and bad:
        raise GainConditionError(
            "The gains violate "
            + "; ".join(str(i) for i in bad)
            + ". Raise the named gains or use ismo.design_gains(...)."
        )
    return bad


# Public names of the dataclass fields, used by ismo.io.config.
REPORT_FIELDS = tuple(f.name for f in fields(DesignReport))
