"""Library tests of the Lyapunov conditions of Theorems 1 and 2 along observer runs.

Positive tests: designed gains on the paper arm (Section IV run) and on the Panda.
Negative tests: gains that break (26), (35) or (39) on purpose, on runs made to expose it,
make the same checks fail; so the checks can fail.
"""

from __future__ import annotations

import numpy as np
import pytest

import ismo
from ismo import IntegralSlidingModeObserver, Robot
from ismo.design.bounds import DynamicsBounds, compute_bounds
from ismo.design.lyapunov import (
    LyapunovTrace,
    check_convergence_times,
    check_sliding_from_start,
    check_v1_rate,
    lyapunov_trace,
)
from ismo.design.rule import DesignReport, design_report
from ismo.sim.scenarios import PAPER_K_DST, computed_torque_pd, paper_scenario, pulse_disturbance
from ismo.sim.simulation import SimulationResult, simulate

POLY = np.vstack([PAPER_K_DST, -PAPER_K_DST])
POLY_SET = ismo.Polytope(POLY)  # the paper's pulses: ±k_dst, the vertices [N m]
PANDA_K = np.array([6.0, 6.0, 4.0, 4.0, 1.0, 1.0, 0.5])


@pytest.fixture(scope="module")
def arm_bounds(paper_arm: Robot) -> DynamicsBounds:
    return compute_bounds(paper_arm, samples=256)


@pytest.fixture(scope="module")
def arm_design(paper_arm: Robot, arm_bounds: DynamicsBounds) -> DesignReport:
    return design_report(
        paper_arm, dt=1e-3, disturbance_bound=POLY_SET, bounds=arm_bounds, samples=256
    )


@pytest.fixture(scope="module")
def arm_run() -> SimulationResult:
    # Section IV up to 1.5 s: x̂1(0) = 0 and the first pulse of (52) from 0.5 s.
    return paper_scenario("sin", duration=1.5).run(substeps=5)


def _trace(robot: Robot, gains, run: SimulationResult, **initial) -> LyapunovTrace:
    # The paper's observer, without disturbance feedback: Theorems 1 and 2 are about it.
    obs = IntegralSlidingModeObserver(robot, gains, run.dt, disturbance_feedback=False)
    return lyapunov_trace(obs, run, **initial)


@pytest.fixture(scope="module")
def arm_trace(paper_arm: Robot, arm_design: DesignReport, arm_run) -> LyapunovTrace:
    return _trace(paper_arm, arm_design.gains, arm_run, q0_hat=np.zeros(3))


def test_trace_values(paper_arm: Robot, arm_trace: LyapunovTrace, arm_run) -> None:
    tr = arm_trace
    k = 700
    m = paper_arm.mass_matrix(arm_run.q[k])
    assert tr.v_2[k] == pytest.approx(0.5 * tr.e2[k] @ m @ tr.e2[k])
    assert tr.v_1[k] == pytest.approx(0.5 * tr.e1[k] @ tr.e1[k])
    np.testing.assert_allclose(tr.e1[0], -arm_run.q[0])  # x̂1(0) = 0
    np.testing.assert_allclose(tr.e2[0], -arm_run.velocity[0])  # x̂2(0) = 0
    assert tr.v_s[0] == 0.0  # s(0) = 0 by (18)
    assert tr.s.shape == tr.e1.shape == tr.e2.shape == arm_run.q.shape


def test_paper_arm_slides_from_start(arm_trace: LyapunovTrace) -> None:
    res = check_sliding_from_start(arm_trace)
    assert res.passed, res.detail


def test_paper_arm_v1_rate(arm_trace: LyapunovTrace) -> None:
    assert arm_trace.e1_norm[0] > arm_trace.gains.delta_e  # the run starts outside the layer
    res = check_v1_rate(arm_trace)
    assert res.passed, res.detail


def test_paper_arm_convergence_times(
    arm_trace: LyapunovTrace, arm_design: DesignReport, arm_bounds: DynamicsBounds
) -> None:
    eps0 = arm_design.gains.eps_s - arm_design.d_max
    res = check_convergence_times(arm_trace, eps_0=eps0, m_min=arm_bounds.m_min)
    assert res.passed, res.detail
    # e2 stays in its layer through the disturbance pulse.
    assert arm_trace.e2_norm[600:].max() <= arm_design.gains.delta_u


def test_table_v_passes_the_same_checks(paper_arm: Robot, arm_run, arm_design) -> None:
    from ismo import ISMOGains

    tr = _trace(paper_arm, ISMOGains.paper(), arm_run, q0_hat=np.zeros(3))
    assert check_sliding_from_start(tr).passed
    assert check_v1_rate(tr).passed
    eps0 = ISMOGains.paper().eps_s - arm_design.d_max
    assert check_convergence_times(tr, eps_0=eps0, m_min=arm_design.bounds.m_min).passed


# ------------------------------------------------------------------ Panda
@pytest.fixture(scope="module")
def panda_case(panda: Robot):
    b = compute_bounds(panda, samples=256)
    rep = design_report(
        panda,
        dt=1e-3,
        disturbance_bound=ismo.Polytope(np.vstack([PANDA_K, -PANDA_K])),
        bounds=b,
        samples=256,
    )
    qm = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])
    amp = np.array([0.3, 0.2, 0.3, 0.3, 0.4, 0.3, 0.5])
    w = 2.0

    def ref(t: float):
        return qm + amp * np.sin(w * t), amp * w * np.cos(w * t), -amp * w * w * np.sin(w * t)

    run = simulate(
        panda,
        computed_torque_pd(panda, ref, 100.0, 20.0),
        q0=qm,
        v0=amp * w,
        duration=1.0,
        dt=1e-3,
        disturbance=pulse_disturbance("sin", PANDA_K, (0.3,)),
        substeps=4,
    )
    tr = _trace(panda, rep.gains, run, q0_hat=qm + 0.1)  # ‖e1(0)‖ = 0.26 rad > δ_e
    return rep, run, tr


def test_panda_lyapunov_conditions(panda_case) -> None:
    rep, _, tr = panda_case
    assert tr.e1_norm[0] > rep.gains.delta_e
    for res in (
        check_sliding_from_start(tr),
        check_v1_rate(tr),
        check_convergence_times(tr, eps_0=rep.gains.eps_s - rep.d_max, m_min=rep.bounds.m_min),
    ):
        assert res.passed, res.detail


# ------------------------------------------------------------------ negative tests
def test_breaking_26_breaks_sliding_from_start(
    paper_arm: Robot, arm_design: DesignReport, arm_bounds, arm_run
) -> None:
    # A large initial velocity error needs ϱ_s + ‖x̂2‖ > ‖e2‖ (31); ϱ_s = 0.05 breaks (26).
    # (The designed delay belongs to the designed gains: the broken ones run at the
    # observer's own default bandwidth.)
    bad = arm_design.gains.replace(rho_s=0.05, delay=None)
    assert [i.equation for i in bad.check(arm_bounds)] == ["(26)"]
    init = {"q0_hat": arm_run.q[0], "v0_hat": -3.0 * arm_run.velocity[0]}
    assert check_sliding_from_start(_trace(paper_arm, arm_design.gains, arm_run, **init))
    res = check_sliding_from_start(_trace(paper_arm, bad, arm_run, **init))
    assert not res.passed, res.detail


def test_breaking_35_lets_e2_leave_its_layer(
    paper_arm: Robot, arm_design: DesignReport, arm_bounds, arm_run
) -> None:
    bad = arm_design.gains.replace(eps_s=0.1 * arm_design.d_max, gamma2=1.0, delay=None)
    eqs = {
        i.equation
        for i in bad.check(arm_bounds, disturbance_bound=POLY_SET, robot=paper_arm, samples=128)
    }
    assert "(35)" in eqs
    tr = _trace(paper_arm, bad, arm_run, q0_hat=np.zeros(3))
    # The disturbance pulse (52) pushes e2 out of ‖e2‖ ≤ δ_u: the (36) check fails.
    assert tr.e2_norm[600:].max() > bad.delta_u
    res = check_convergence_times(tr, eps_0=1.0, m_min=arm_bounds.m_min)
    assert not res.passed, res.detail


def test_breaking_39_condition_breaks_v1_rate(
    paper_arm: Robot, arm_design: DesignReport, arm_bounds, arm_run
) -> None:
    bad = arm_design.gains.replace(gamma1=1.0)  # 2Γ1δ_e < α_s
    assert [i.equation for i in bad.check(arm_bounds)] == ["(39)+(50)"]
    res = check_v1_rate(_trace(paper_arm, bad, arm_run, q0_hat=np.zeros(3)))
    assert not res.passed, res.detail
