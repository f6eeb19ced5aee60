"""The sufficient conditions of Theorems 1 and 2: (26), (35), (39), (47) and the discrete ones.

:func:`check_conditions` evaluates every inequality for a gain set, bounds and d_O;
:func:`gains_check` (behind :meth:`ISMOGains.check <ismo.observers.gains.ISMOGains.check>`)
first computes d_O from a disturbance description; :func:`convergence_times` gives the
bounds t1, t2 of (36).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np

from ismo._validation import nonnegative_scalar
from ismo.design.sampling import DEFAULT_SAMPLES
from ismo.design.sets import NormBall, disturbance_bound_of_sets, disturbance_sets
from ismo.errors import GainConditionError, InvalidParameterError

if TYPE_CHECKING:
    from ismo.design.bounds import DynamicsBounds
    from ismo.model.robot import Robot
    from ismo.observers.gains import ISMOGains

__all__ = [
    "INEQUALITY_UNITS",
    "Inequality",
    "check_conditions",
    "convergence_times",
    "gains_check",
]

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
            min(speed_limit, kinetic_speed_bound) of ``bounds``.
        dt: sample period [s]; with it the discrete-time stability conditions are added.
        discretization: ``"implicit"`` or ``"euler"`` (which discrete conditions apply).

    Returns:
        All inequalities, satisfied or not.
    """
    nv = bounds.nv
    g1 = gains.gamma1_vector(nv)
    g2 = gains.gamma2_vector(nv)
    v_hat = (
        min(bounds.speed_limit, bounds.kinetic_speed_bound)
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
    """Check Theorem 1 (26) and Theorem 2 (35) (and, with ``dt``, the discretisation).

    ϱ_s > √(K_O/m_o) (26); α_s > 0, ε_s > h_O + d_O, Γ1 > 0 (35); for a scalar Γ2 the
    condition (47) that Theorem 2's proof uses, Γ2 > c_rel·‖x̂2‖ (Γ2 M + ½(C + Cᵀ) > 0;
    the printed (35), Γ2 > (c_O/m_o)‖x̂2‖, is a conservative sufficient form of it, see
    docs/gain_design.md), and for a per-joint Γ2 the printed (35); 2Γ1δ_e ≥ α_s, so
    (39) holds outside the e1 boundary layer. The disturbance is
    described as in :func:`ismo.design_gains`; without one, d_O = 0. This is what
    :meth:`ISMOGains.check <ismo.observers.gains.ISMOGains.check>` runs.

    Args:
        gains: the gains to check.
        bounds: dynamics bounds from :func:`ismo.compute_bounds`.
        disturbance_bound: scalar ball [N m], (nv,) box or (k, nv) polytope vertices.
        contact_force_bound: ball of contact forces [N] at ``contact_frame``.
        contact_frame: frame name for ``contact_force_bound``.
        uncertainty_bound: h_O of (21) [rad/s²].
        robot: needed for a box, polytope or contact-force disturbance.
        strict: raise :class:`~ismo.GainConditionError` if any condition fails.
        dt: sample period [s]; adds the discrete-time stability conditions.
        discretization: ``"implicit"`` or ``"euler"``.
        velocity_hat_bound: bound on ‖x̂2‖ for (35) [rad/s].
        samples: configurations sampled for d_O.
        seed: sampling seed.

    Returns:
        The violated inequalities (empty if all hold), each naming its equation.

    Raises:
        InvalidParameterError: a box, polytope or contact force without ``robot``.
        GainConditionError: ``strict`` and a condition fails.
    """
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
                "disturbance (d_O depends on M(q)); a scalar ball needs only the bounds.",
                name="robot",
                value=robot,
            )
        if robot is None:
            d_max = sum(s.radius for s in sets if isinstance(s, NormBall)) / bounds.m_min
        else:
            d_max = disturbance_bound_of_sets(
                robot, sets, samples=samples, seed=seed, refine=True
            ).d_max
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
            + ". Raise the named gains or use ismo.design_gains(...).",
            bad,
        )
    return bad
