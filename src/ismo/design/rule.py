"""The design rule: ISMO gains from the sufficient conditions (26), (35) and (47).

The rule is documented in :func:`design_report` and docs/gain_design.md. The disturbance
sets are in :mod:`ismo.design.sets`, the inequalities in :mod:`ismo.design.conditions`,
the report in :mod:`ismo.design.report`; their public names are importable from here too.
"""

from __future__ import annotations

import inspect
import math
import warnings
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from ismo._types import FloatArray
from ismo._validation import check_keywords, nonnegative_scalar
from ismo.design.bounds import (
    DynamicsBounds,
    compute_bounds,
    speed_of_velocity_set,
    velocity_set,
)
from ismo.design.conditions import INEQUALITY_UNITS as INEQUALITY_UNITS
from ismo.design.conditions import Inequality as Inequality
from ismo.design.conditions import check_conditions as check_conditions
from ismo.design.conditions import convergence_times as convergence_times
from ismo.design.conditions import gains_check as gains_check
from ismo.design.report import GAIN_UNITS as GAIN_UNITS
from ismo.design.report import REPORT_FIELDS as REPORT_FIELDS
from ismo.design.report import DesignReport
from ismo.design.sampling import DEFAULT_SAMPLES, sample_configurations
from ismo.design.sets import Box as Box
from ismo.design.sets import ContactForce as ContactForce
from ismo.design.sets import DisturbanceBound as DisturbanceBound
from ismo.design.sets import DisturbanceSet, disturbance_bound_of_sets
from ismo.design.sets import NormBall as NormBall
from ismo.design.sets import Polytope as Polytope
from ismo.design.sets import compute_disturbance_bound as compute_disturbance_bound
from ismo.design.sets import disturbance_sets as disturbance_sets
from ismo.errors import InvalidParameterError
from ismo.observers.gains import ISMOGains

if TYPE_CHECKING:
    from ismo.model.robot import Robot

__all__ = [
    "DEFAULT_STEP_GAIN",
    "design_gains",
    "design_report",
    "joint_envelope",
    "minimum_delay",
]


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
#: Noise of the extracted d̂ [rad/s²] per position noise σ [rad], times the delay squared:
#: std(d̂) ≈ EXTRACTION_NOISE_GAIN · σ / D² [-]. Measured on a unit joint with white
#: uniform quantisation noise, disturbance feedback on, 17-bit encoder, UR5 and Panda
#: gains: 0.41–0.48 · Δ/D² for the critically damped and Butterworth extractions at
#: D = 4–17 ms, i.e. 1.4–1.7 · σ/D² with σ = Δ/√12.
EXTRACTION_NOISE_GAIN = 1.6
#: Largest noise of d̂_ext on a joint the design accepts, as a share of that joint's
#: disturbance bound [-].
NOISE_SHARE = 0.05
#: Shortest delay :func:`design_report` picks [s]: the ISMO's default (3.2 ms at 1 kHz).
MIN_DESIGN_DELAY = 3.2e-3
#: ... and in sample periods [-]: the e2 loop alone lags by 1/L2 = dt/step_gain (1.25 dt)
#: and the feedback loop needs τ above about 0.5 dt, so the extraction needs a few ticks of
#: its own; 6 is the shortest at which the Panda's MuJoCo pushes meet issue 7's targets
#: at 1 kHz (docs/theory.md, "Low sample rates", with the figures at 5 and 6 ticks).
DELAY_TICKS = 6.0
#: Longest delay :func:`design_report` picks [s].
MAX_DESIGN_DELAY = 0.1
#: A joint's disturbance bound in the delay rule is at least this share of the largest [-].
MIN_BOUND_SHARE = 0.1
#: Configurations sampled for the per-joint inertia and contact torque of the delay rule.
DELAY_SAMPLES = 64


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
    position_noise: float = 0.0,
    discretization: Literal["implicit", "euler"] = "implicit",
    step_gain: float = DEFAULT_STEP_GAIN,
    velocity_bound: Any = None,
    initial_error: tuple[float, float | None] = (0.0, None),
    samples: int = DEFAULT_SAMPLES,
    seed: int = 0,
    velocity_hat_bound: float | None = None,
) -> DesignReport:
    r"""Design ISMO gains from (26), (35) and (47) and return the full design report.

    Conditions (each gain exceeds its bound by the factor 1 + ``margin``):

    * (26): ϱ_s = (1+margin)·√(K_O/m_o), so ϱ_0 = margin·√(K_O/m_o);
    * (35) with (50): ε_s = 2(1+margin)·(d_O + h_O), so ε_0 = (1+2·margin)·(d_O + h_O):
      inside the layer u2 = ε_s u1/(‖u1‖+δ_u) is only ε_s/2 at ‖u1‖ = δ_u, and e2
      stays in ‖e2‖ ≤ δ_u only if ε_s/2 + Γ2δ_u > d_O + h_O (Table V: 95 + 52 > 62);
    * (47): Γ2 = (1+margin)·c_rel·v̂ (``DynamicsBounds.c_rel_max``), v̂ =
      min(‖v‖ over the velocity set, √(K_O/m_o)) (both bound ‖x2‖; x̂2 tracks x2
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
        disturbance_bound: an :class:`~ismo.NormBall`, :class:`~ismo.Box` or
            :class:`~ismo.Polytope` [N m], a :class:`~ismo.ContactForce` [N], or a
            sequence of these sets (their bounds add up); deprecated: a scalar ball
            [N m], an (nv,) box or (k, nv) polytope vertices.
        contact_force_bound: ball of contact forces [N] at ``contact_frame``.
        contact_frame: frame name for ``contact_force_bound``.
        uncertainty_bound: h_O of (21) [rad/s²].
        bounds: precomputed :func:`~ismo.compute_bounds`; computed if None.
        margin: relative margin (> 0) of every gain over its condition.
        quantization: encoder step q_step [rad]; 0 for none. It sets the δ_s floor and,
            with ``position_noise``, the extraction delay (below).
        position_noise: standard deviation of white position noise besides the
            quantisation [rad]; 0 for none.
        discretization: the observer's discretisation.
        step_gain: target dt·(Γ2 + ε_s/δ_u).
        velocity_bound: the joint velocity set [rad/s], as for
            :func:`~ismo.compute_bounds`: None for the URDF velocity limits, a scalar
            for the ball ‖v‖ ≤ r, one value per joint for a box. It sets K_O (when
            ``bounds`` is computed here) and v̂, the largest ‖v‖ in it, for Γ2 in (47).
        initial_error: (‖e1(0)‖ [rad], ‖e2(t1)‖ [rad/s] or None for v̂) for t1, t2.
        samples: configurations sampled for bounds and d_O.
        seed: sampling seed.
        velocity_hat_bound: deprecated (a DeprecationWarning; removed next release): v̂
            itself [rad/s], for Γ2 only; use ``velocity_bound``.

    Returns:
        The report; ``report.gains`` are the gains.

    Raises:
        InvalidParameterError: bad arguments, or no disturbance description.
    """
    if discretization not in ("implicit", "euler"):
        raise InvalidParameterError(
            f"discretization must be 'implicit' or 'euler', got {discretization!r}.",
            name="discretization",
            value=discretization,
        )
    dt = _positive("dt", dt)
    margin = _positive("margin", margin)
    step_gain = _positive("step_gain", step_gain)
    h_o = nonnegative_scalar("uncertainty_bound", uncertainty_bound)
    q_step = nonnegative_scalar("quantization", quantization)
    sigma_q = math.hypot(
        q_step / math.sqrt(12.0), nonnegative_scalar("position_noise", position_noise)
    )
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
            "contact_frame, or a non-zero uncertainty_bound.",
            name="disturbance_bound",
            value=disturbance_bound,
        )
    if velocity_hat_bound is not None:
        warnings.warn(
            "design_report(velocity_hat_bound=) is deprecated and will be removed in the next "
            "release; pass velocity_bound= (the velocity set [rad/s], the keyword "
            "compute_bounds takes), which sets v̂ and K_O together.",
            DeprecationWarning,
            stacklevel=2,
        )
        if velocity_bound is not None:
            raise InvalidParameterError(
                "Give velocity_bound= only (velocity_hat_bound= is its deprecated form).",
                name="velocity_hat_bound",
                value=velocity_hat_bound,
            )
    if bounds is None:
        bounds = compute_bounds(robot, samples=samples, seed=seed, velocity_bound=velocity_bound)
    elif bounds.nv != robot.nv:
        raise InvalidParameterError(
            f"bounds were computed for {bounds.nv} joints but the robot has {robot.nv}.",
            name="bounds",
            value=bounds,
        )
    dist = disturbance_bound_of_sets(robot, sets, samples=samples, seed=seed, refine=True)
    notes: list[str] = []
    nv = robot.nv
    if velocity_hat_bound is not None:
        v_hat = _positive("velocity_hat_bound", velocity_hat_bound)
    elif velocity_bound is not None:
        v_hat = min(speed_of_velocity_set(robot, velocity_bound), bounds.kinetic_speed_bound)
    else:
        v_hat = min(bounds.speed_limit, bounds.kinetic_speed_bound)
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
            "substeps (use a smaller dt or a tighter velocity_bound)."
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
    m_diag, envelope = joint_envelope(robot, sets, samples=min(samples, DELAY_SAMPLES), seed=seed)
    delay = _design_delay(dt, m_diag, envelope, sigma_q)
    notes.append(
        f"extraction delay {1e3 * delay:.3g} [ms]: the shortest (at least "
        f"{1e3 * minimum_delay(dt):.3g} [ms], {DELAY_TICKS:g} sample periods) at which the "
        f"position noise σ = {sigma_q:.3g} [rad] leaves d̂_ext noise below "
        f"{100 * NOISE_SHARE:g} % of every joint's disturbance bound."
    )
    torque_bound = (
        tuple(float(x) for x in envelope) if sets and bool(np.all(envelope > 0.0)) else None
    )
    vel_kind, vel_lim = velocity_set(robot, velocity_bound, strict=False)
    velocity_box = np.full(nv, vel_lim[0]) if vel_kind == "ball" else vel_lim
    gains = ISMOGains(
        alpha_s=alpha_s,
        rho_s=rho_s,
        eps_s=eps_s,
        gamma1=gamma1,
        gamma2=gamma2,
        delta_e=delta_e,
        delta_s=delta_s,
        delta_u=delta_u,
        delay=delay,
        torque_bound=torque_bound,
        velocity_bound=tuple(float(x) for x in velocity_box),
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
        disturbance_bound: an :class:`~ismo.NormBall`, :class:`~ismo.Box` or
            :class:`~ismo.Polytope` [N m], a :class:`~ismo.ContactForce` [N], or a
            sequence of these sets (their bounds add up); deprecated: a scalar ball
            [N m], an (nv,) box or (k, nv) polytope vertices.
        contact_force_bound: ball of contact forces [N] at ``contact_frame``.
        contact_frame: frame name for ``contact_force_bound``.
        uncertainty_bound: h_O of (21) [rad/s²].
        bounds: precomputed dynamics bounds; computed if None.
        margin: relative margin (> 0) of every gain over its condition.
        **options: further keywords of :func:`design_report` (quantization,
            discretization, step_gain, velocity_bound, initial_error, samples, seed).

    Returns:
        The gains.

    Raises:
        UnknownKeywordError: an option is not a keyword of :func:`design_report`; the
            message names ``design_gains`` and lists the valid keywords.
    """
    valid = [p for p in inspect.signature(design_report).parameters if p != "robot"]
    check_keywords("design_gains", options, valid)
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


def minimum_delay(dt: float) -> float:
    """The shortest extraction delay the design picks at sample period ``dt`` [s].

    ``max(MIN_DESIGN_DELAY, DELAY_TICKS·dt)``: 6 ms at 1 kHz, 60 ms at 100 Hz.
    """
    return max(MIN_DESIGN_DELAY, DELAY_TICKS * dt)


def joint_envelope(
    robot: Robot, sets: Sequence[DisturbanceSet], *, samples: int, seed: int
) -> tuple[FloatArray, FloatArray]:
    """Per joint, the largest inertia M_jj and the largest |d_ext,j| of the sets.

    Over ``samples`` sampled configurations: M_jj [kg m²] and A_j [N m] (a contact force
    through its frame's Jacobian column norms, a ball by its radius, a box by its
    half-width, a polytope by its largest |vertex_j|; the sets add up), at least
    ``MIN_BOUND_SHARE`` of the largest A_j.

    Returns:
        (M_jj, A_j), each of shape (nv,).
    """
    nv = robot.nv
    qs = sample_configurations(robot, samples, seed=seed)
    dyn = robot.dynamics()
    m_diag = np.zeros(nv)
    a = np.zeros(nv)
    jac_max = np.zeros(nv)
    contacts = [s for s in sets if isinstance(s, ContactForce)]
    for q in qs:
        m_diag = np.maximum(m_diag, np.diag(dyn.mass_matrix(q)))
        for c in contacts:
            fid = int(robot.model.getFrameId(c.frame))
            jac = dyn.frame_jacobian(q, fid, reference="world")[:3]
            jac_max = np.maximum(jac_max, c.force * np.linalg.norm(jac, axis=0))
    for st in sets:
        if isinstance(st, NormBall):
            a += st.radius
        elif isinstance(st, Box):
            a += np.asarray(st.half_width)
        elif isinstance(st, Polytope):
            a += np.abs(np.asarray(st.vertices)).max(axis=0)
    a += jac_max
    # A joint the set barely loads (a force along its axis) is held to a share of the
    # largest joint bound: its estimate's noise alone would leave a bound of 0, and the
    # delay rule would ask for an endless delay.
    return m_diag, np.maximum(a, MIN_BOUND_SHARE * a.max())


def _design_delay(dt: float, m_diag: FloatArray, a: FloatArray, sigma_q: float) -> float:
    """The extraction delay [s] for position noise σ_q [rad].

    Joint j's d̂_ext noise is about M_jj · EXTRACTION_NOISE_GAIN · σ_q / D² [N m]; it must
    stay below NOISE_SHARE times A_j, the largest |d_ext,j| of the disturbance sets. So
    D = max_j √(M_jj · EXTRACTION_NOISE_GAIN · σ_q / (NOISE_SHARE · A_j)), within
    [:func:`minimum_delay`, MAX_DESIGN_DELAY], with M_jj the largest diagonal inertia over
    sampled configurations and A_j at least MIN_BOUND_SHARE of the largest A_j. Without
    noise (σ_q = 0) or a bound, the minimum delay.
    """
    low = minimum_delay(dt)
    if sigma_q <= 0.0 or not a.max() > 0.0:
        return low
    need = m_diag * EXTRACTION_NOISE_GAIN * sigma_q / (NOISE_SHARE * a)
    return min(max(MAX_DESIGN_DELAY, low), max(low, float(np.sqrt(need.max()))))


def _positive(name: str, value: Any) -> float:
    v = nonnegative_scalar(name, value)
    if v == 0.0:
        raise InvalidParameterError(f"{name} must be > 0, got {v!r}.", name=name, value=value)
    return v
