"""The design report: everything :func:`~ismo.design.rule.design_report` used and concluded."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from types import MappingProxyType
from typing import ClassVar

from ismo.design.bounds import DynamicsBounds
from ismo.design.conditions import Inequality
from ismo.observers.gains import ISMOGains

__all__ = ["GAIN_UNITS", "REPORT_FIELDS", "DesignReport"]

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
        "delay": "s",
        "torque_bound": "N m",
        "velocity_bound": "rad/s",
    }
)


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
            f"√(K_O/m_o)={b.kinetic_speed_bound:.6g} [{bu['kinetic_speed_bound']}] "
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


# Public names of the dataclass fields, used by ismo.io.config.
REPORT_FIELDS = tuple(f.name for f in fields(DesignReport))
