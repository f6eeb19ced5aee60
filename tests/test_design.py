"""Tests of ismo.design.rule: d_O of (15), gains from (26)/(35), and ISMOGains.check."""

from __future__ import annotations

import math
import re
from dataclasses import fields

import numpy as np
import pytest

import ismo
from _helpers import attribute_docs
from ismo import GainConditionError, InvalidParameterError, ISMOGains, Robot
from ismo.design.bounds import DynamicsBounds, compute_bounds, sample_configurations
from ismo.design.rule import (
    GAIN_UNITS,
    INEQUALITY_UNITS,
    DesignReport,
    Inequality,
    compute_disturbance_bound,
    convergence_times,
    design_gains,
    design_report,
)
from ismo.sim.scenarios import PAPER_K_DST

POLY = np.vstack([PAPER_K_DST, -PAPER_K_DST])
POLY_SET = ismo.Polytope(POLY)  # the paper's pulses: ±k_dst, the vertices [N m]


@pytest.fixture(scope="module")
def arm_bounds(paper_arm: Robot) -> DynamicsBounds:
    return compute_bounds(paper_arm, samples=512)


@pytest.fixture(scope="module")
def arm_report(paper_arm: Robot, arm_bounds: DynamicsBounds) -> DesignReport:
    return design_report(
        paper_arm,
        dt=1e-3,
        disturbance_bound=POLY_SET,
        bounds=arm_bounds,
        samples=512,
        initial_error=(0.5, 1.0),
    )


def _grid_max(robot: Robot, fun) -> float:
    grid = np.linspace(-math.pi, math.pi, 121)
    return max(fun(robot.mass_matrix([0.0, a, b])) for a in grid for b in grid)


def test_paper_arm_tight_d_o_is_about_62(paper_arm: Robot) -> None:
    d = compute_disturbance_bound(paper_arm, disturbance_bound=POLY_SET, samples=512)
    exact = _grid_max(paper_arm, lambda m: np.linalg.norm(np.linalg.solve(m, PAPER_K_DST)))
    assert d.d_max == pytest.approx(exact, rel=5e-3)
    assert 60.0 < d.d_max < 64.0
    assert d.d_max < ISMOGains.paper().eps_s  # Table V's ε_s = 190 satisfies (35)
    assert d.d_max >= d.d_max_sampled


def test_box_and_ball_are_looser(paper_arm: Robot, arm_bounds: DynamicsBounds) -> None:
    box = compute_disturbance_bound(paper_arm, disturbance_bound=ismo.Box(PAPER_K_DST), samples=512)
    ball = compute_disturbance_bound(
        paper_arm, disturbance_bound=ismo.NormBall(float(np.linalg.norm(PAPER_K_DST))), samples=512
    )
    assert 400.0 < box.d_max < 430.0  # issue: about 415
    assert 445.0 < ball.d_max < 475.0  # issue: about 460
    assert ball.d_max == pytest.approx(np.linalg.norm(PAPER_K_DST) / arm_bounds.m_min, rel=1e-3)
    # Box vertices are exact: a brute-force check over random box points never exceeds it.
    rng = np.random.default_rng(0)
    for q in sample_configurations(paper_arm, 50, seed=3):
        minv = np.linalg.inv(paper_arm.mass_matrix(q))
        d = rng.uniform(-1, 1, (200, 3)) * PAPER_K_DST
        assert np.max(np.linalg.norm(d @ minv.T, axis=1)) <= box.d_max * (1 + 1e-9)


def test_contact_force_bound(panda: Robot) -> None:
    d = compute_disturbance_bound(
        panda, contact_force_bound=20.0, contact_frame="panda_hand_tcp", samples=128
    )
    # At its configuration, random forces on the ball never exceed ‖M⁻¹Jᵀ‖·F.
    import pinocchio as pin

    model, data = panda.model, panda.model.createData()
    q = np.array(d.q_d_max)
    fid = model.getFrameId("panda_hand_tcp")
    jac = pin.computeFrameJacobian(model, data, q, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    a = np.linalg.solve(panda.mass_matrix(q), jac[:3].T)
    assert np.linalg.norm(a, 2) * 20.0 == pytest.approx(d.d_max, rel=1e-9)
    naive = 30.0 / compute_bounds(panda, samples=128).m_min
    assert naive > 5000.0  # the naive bound of a 30 N m ball (≈ 7000)
    with pytest.raises(InvalidParameterError, match="contact_frame"):
        compute_disturbance_bound(panda, contact_force_bound=20.0, samples=8)
    with pytest.raises(ismo.UnknownFrameError, match="Unknown frame .nope."):
        compute_disturbance_bound(panda, contact_force_bound=1.0, contact_frame="nope", samples=8)


def test_designed_gains_satisfy_every_condition(
    paper_arm: Robot, arm_bounds: DynamicsBounds, arm_report: DesignReport
) -> None:
    rep = arm_report
    g = rep.gains
    assert rep.violated == ()
    assert (
        g.check(arm_bounds, disturbance_bound=POLY_SET, robot=paper_arm, dt=1e-3, samples=512) == []
    )
    # (26) and (35) with their margins.
    assert g.rho_s > math.sqrt(arm_bounds.kinetic_max / arm_bounds.m_min)
    assert g.eps_s > rep.d_max
    # Γ2 from (47), the condition (35) stands in for (see test_gamma2_makes_47_hold).
    assert min(g.gamma2_vector(3)) > arm_bounds.c_rel_max * rep.velocity_hat_bound
    names = {i.equation for i in rep.inequalities}
    assert {"(26)", "(35)", "(35)+(50)", "(39)+(50)"} <= names


def test_boundary_layer_rule(paper_arm: Robot, arm_bounds: DynamicsBounds) -> None:
    dt = 1e-3
    q_step = 2 * math.pi / 2**14
    rep = design_report(
        paper_arm,
        dt=dt,
        disturbance_bound=POLY_SET,
        bounds=arm_bounds,
        samples=256,
        quantization=q_step,
    )
    g = rep.gains
    l2 = float(np.max(g.gamma2_vector(3))) + g.eps_s / g.delta_u
    # The e2 loop inside the layers is at most step_gain/dt: no substeps, no needless gain.
    assert l2 * dt <= 0.8 + 1e-12
    assert g.delta_s >= 3 * q_step * math.sqrt(3) - 1e-15
    assert g.rho_s / g.delta_s >= 3 * l2 * (1 - 1e-12)  # s loop 3× faster than e2 loop
    assert dt * max(g.gamma1_vector(3)) < 0.2
    # A coarse encoder raises δ_s instead of amplifying its steps, and lowers the e2 loop.
    coarse = design_report(
        paper_arm,
        dt=dt,
        disturbance_bound=POLY_SET,
        bounds=arm_bounds,
        samples=256,
        quantization=1e-2,
    )
    assert coarse.gains.delta_s == pytest.approx(3e-2 * math.sqrt(3))
    assert coarse.e2_loop_gain < rep.e2_loop_gain
    assert any("floor" in n for n in coarse.notes)
    # Explicit Euler: the s loop obeys dt·(ϱ_s+v̂)/δ_s ≤ 0.8 < 2.
    eul = design_report(
        paper_arm,
        dt=dt,
        disturbance_bound=POLY_SET,
        bounds=arm_bounds,
        samples=256,
        discretization="euler",
    )
    ge = eul.gains
    assert dt * (ge.rho_s + eul.velocity_hat_bound) / ge.delta_s <= 0.8 + 1e-9
    assert eul.violated == ()


def test_convergence_times_in_report(arm_report: DesignReport) -> None:
    g = arm_report.gains
    b = arm_report.bounds
    eps0 = g.eps_s - arm_report.d_max
    assert arm_report.t1 == pytest.approx(0.5 / g.alpha_s)
    assert arm_report.t2 == pytest.approx(
        0.5 / g.alpha_s + math.sqrt(b.m_max) * 1.0 / (eps0 * math.sqrt(b.m_min))
    )
    assert convergence_times(1.0, 1.0, alpha_s=2.0, eps_0=0.0, m_min=1.0, m_max=1.0)[1] == math.inf
    text = arm_report.summary()
    assert "(26)" in text and "t1 ≤ " in text and "d_O=" in text
    assert f"t1 ≤ {arm_report.t1:.6g} [s]" in text and f"‖e1(0)‖={0.5:.6g} [rad]" in text


def test_check_reports_violations_and_strict_raises(
    paper_arm: Robot, arm_bounds: DynamicsBounds
) -> None:
    bad = ISMOGains.paper().replace(rho_s=1.0, eps_s=10.0, gamma2=0.5)
    violated = bad.check(arm_bounds, disturbance_bound=POLY_SET, robot=paper_arm, samples=256)
    eqs = sorted(i.equation for i in violated)
    assert eqs == ["(26)", "(35)", "(35)+(50)", "(47)"]
    assert all(not i.satisfied and i.margin <= 0 for i in violated)
    with pytest.raises(GainConditionError, match=r"\(26\)") as info:
        bad.check(
            arm_bounds,
            disturbance_bound=POLY_SET,
            robot=paper_arm,
            samples=256,
            strict=True,
        )
    assert info.value.violated == tuple(violated)  # the error carries the inequalities
    # A scalar ball needs no robot: d_O = r/m_o.
    v = ISMOGains.paper().check(arm_bounds, disturbance_bound=ismo.NormBall(1e4))
    assert [i.name for i in v] == ["eps_s", "eps_s_layer"]
    with pytest.raises(InvalidParameterError, match="robot"):
        ISMOGains.paper().check(arm_bounds, disturbance_bound=POLY_SET)
    # A per-joint Γ2 is checked against the printed (35), which 0.5 violates too.
    per_joint = bad.replace(gamma2=(0.5, 0.6, 0.7))
    eqs = sorted(
        i.equation
        for i in per_joint.check(
            arm_bounds, disturbance_bound=POLY_SET, robot=paper_arm, samples=256
        )
    )
    assert eqs == ["(26)", "(35)", "(35)", "(35)+(50)"]
    # Table V satisfies the paper's conditions on the paper arm at 1 kHz.
    assert (
        ISMOGains.paper().check(
            arm_bounds, disturbance_bound=POLY_SET, robot=paper_arm, dt=1e-3, samples=256
        )
        == []
    )


def test_design_gains_returns_gains_and_validates(paper_arm: Robot, arm_bounds) -> None:
    g = design_gains(paper_arm, dt=1e-3, disturbance_bound=POLY_SET, bounds=arm_bounds, samples=128)
    assert isinstance(g, ISMOGains)
    with pytest.raises(InvalidParameterError, match="disturbance"):
        design_gains(paper_arm, dt=1e-3, bounds=arm_bounds)
    with pytest.raises(InvalidParameterError, match="dt"):
        design_gains(paper_arm, dt=0.0, disturbance_bound=ismo.NormBall(1.0), bounds=arm_bounds)
    with pytest.raises(InvalidParameterError, match="shape"):
        design_gains(paper_arm, dt=1e-3, disturbance_bound=np.ones(5), bounds=arm_bounds)


def test_panda_design_with_tight_polytope(panda: Robot) -> None:
    b = compute_bounds(panda, samples=256)
    k = np.array([6.0, 6.0, 4.0, 4.0, 1.0, 1.0, 0.5])
    rep = design_report(
        panda, dt=1e-3, disturbance_bound=ismo.Polytope(np.vstack([k, -k])), bounds=b, samples=256
    )
    naive = np.linalg.norm(k) / b.m_min
    assert rep.d_max < 0.2 * naive  # the tight d_O is far below ‖d_ext‖/m_o
    assert rep.violated == ()
    assert rep.gains.eps_s < 0.5 * naive


@pytest.mark.parametrize("robot_name", ["paper_arm", "panda"])
def test_gamma2_makes_47_hold(robot_name: str, request: pytest.FixtureRequest) -> None:
    """Γ2 > c_rel·‖x̂2‖ makes Γ2 M + ½(C + Cᵀ)(q, x̂2) positive definite, and is tight."""
    from ismo import compute_bounds
    from ismo.design.bounds import sample_configurations

    robot = request.getfixturevalue(robot_name)
    b = compute_bounds(robot, samples=512)
    rng = np.random.default_rng(0)
    speed = 2.0
    gamma2 = 1.0001 * b.c_rel_max * speed
    worst = np.inf
    for q in sample_configurations(robot, 200, seed=1):
        m = robot.mass_matrix(q)
        for _ in range(5):
            v = rng.normal(size=robot.nv)
            v *= speed / np.linalg.norm(v)
            c = robot.coriolis_matrix(q, v)
            worst = min(worst, float(np.linalg.eigvalsh(gamma2 * m + 0.5 * (c + c.T))[0]))
    assert worst > 0.0
    # Close to tight: at the attaining configuration, maximise λ_max(−L⁻¹ sym C(q, v) L⁻ᵀ)
    # over unit v by alternating eigenvector / best-v steps; a Γ2 just below that fails.
    from ismo.design.bounds import coriolis_slices, relative_coriolis

    q = np.array(b.q_c_rel_max)
    m = robot.mass_matrix(q)
    a = relative_coriolis(m[None], coriolis_slices(robot, q)[None])[0]
    v = rng.normal(size=robot.nv)
    v /= np.linalg.norm(v)
    for _ in range(100):
        w, z = np.linalg.eigh(-np.einsum("i,iab->ab", v, a))
        g = -np.einsum("a,iab,b->i", z[:, -1], a, z[:, -1])
        v = g / np.linalg.norm(g)
    achieved = float(np.linalg.eigvalsh(-np.einsum("i,iab->ab", v, a))[-1])
    assert 0.5 * b.c_rel_max <= achieved <= b.c_rel_max * (1 + 1e-9)
    c = robot.coriolis_matrix(q, speed * v)
    assert np.linalg.eigvalsh(0.95 * achieved * speed * m + 0.5 * (c + c.T))[0] < 0.0
    # The printed (35) asks far more wherever M is ill-conditioned.
    assert b.c_rel_max <= b.c_max / b.m_min


@pytest.mark.parametrize(
    ("cls", "units"),
    [(ISMOGains, GAIN_UNITS), (DesignReport, DesignReport.UNITS)],
    ids=["gains", "report"],
)
def test_unit_tables_match_the_docstrings(cls: type, units) -> None:
    docs = attribute_docs(cls)
    assert list(docs) == [f.name for f in fields(cls)]
    assert set(units) <= set(docs)
    for name, unit in units.items():
        assert f"[{unit.replace('^2', '²')}]" in docs[name], (name, unit, docs[name])
    # Every numeric report field has a unit; the rest carry their own (or are text).
    own = {"gains", "bounds", "disturbance", "discretization", "inequalities", "notes"}
    if cls is DesignReport:
        assert set(units) == set(docs) - own
    else:
        assert list(units) == list(docs)


def test_every_line_of_the_summary_carries_a_unit(
    paper_arm: Robot, arm_bounds: DynamicsBounds
) -> None:
    known = {
        *DynamicsBounds.UNITS.values(),
        *DesignReport.UNITS.values(),
        *GAIN_UNITS.values(),
        *INEQUALITY_UNITS.values(),
        "N m",
    }
    # A coarse dt and a coarse encoder give all three notes (the dt, the δ_s floor and the
    # extraction delay); euler adds the discrete conditions.
    rep = design_report(
        paper_arm,
        dt=0.5,
        disturbance_bound=POLY_SET,
        bounds=arm_bounds,
        samples=64,
        quantization=0.01,
        discretization="euler",
    )
    assert len(rep.notes) == 3
    names = {i.name for i in rep.inequalities}
    assert names == set(INEQUALITY_UNITS)
    lines = rep.summary().splitlines()
    for line in lines:
        assert set(re.findall(r"\[([^\[\]]+)\]", line)) & known, line
    for ineq in rep.inequalities:
        assert f"margin {ineq.margin:.6g} [{ineq.unit}]" in str(ineq)
    text = "\n".join(lines)
    g = rep.gains
    assert f"alpha_s={g.alpha_s!r} [rad/s]" in text and f"eps_s={g.eps_s!r} [rad/s^2]" in text
    assert f"gamma1={g.gamma1!r} [1/s]" in text and f"delta_u={g.delta_u!r} [rad/s]" in text
    assert f"m_o={arm_bounds.m_min:.6g} [kg m^2]" in text and "polytope" in text
    assert f"d_O={rep.d_max:.6g} [rad/s^2]" in text and "dt=0.5 [s]" in text
    # An inequality of unknown name (an older file) prints without a unit.
    odd = Inequality("old", "(1)", "a > b", 2.0, 1.0, True, True, 1.0)
    assert odd.unit == "" and str(odd) == "(1) a > b: margin 1 (ok)"


def test_misspelled_option_names_design_gains_and_lists_the_keywords(paper_arm):
    # It used to surface as "design_report() got an unexpected keyword argument 'sample'".
    with pytest.raises(ismo.UnknownKeywordError) as info:
        ismo.design_gains(paper_arm, dt=1e-3, disturbance_bound=ismo.NormBall(10.0), sample=64)
    msg = str(info.value)
    assert msg.startswith("design_gains() got an unexpected keyword 'sample'")
    assert "did you mean 'samples'?" in msg and "design_report" not in msg
    assert "quantization" in msg and "margin" in msg
    assert isinstance(info.value, TypeError) and info.value.function == "design_gains"


def test_ball_and_box_are_named_and_the_bare_forms_are_deprecated(paper_arm):
    from ismo.design.sets import disturbance_sets

    # A scalar r is a ball, [r]*nv a box: different sets, so they are spelled out.
    assert disturbance_sets(3, disturbance_bound=ismo.NormBall(10.0)) == (ismo.NormBall(10.0),)
    box = ismo.Box((10.0, 10.0, 10.0))
    assert disturbance_sets(3, disturbance_bound=box) == (box,)
    with pytest.warns(DeprecationWarning, match=r"ball.*disturbance_bound=ismo\.NormBall\(10\.0\)"):
        assert disturbance_sets(3, disturbance_bound=10.0) == (ismo.NormBall(10.0),)
    with pytest.warns(DeprecationWarning, match=r"box.*ismo\.Box\(\[10\.0, 10\.0, 10\.0\]\)"):
        assert disturbance_sets(3, disturbance_bound=[10.0] * 3) == (box,)
    with pytest.warns(DeprecationWarning, match="Polytope"):
        disturbance_sets(3, disturbance_bound=[[1.0, 2.0, 3.0], [-1.0, -2.0, -3.0]])
    # The explicit and the old forms design the same gains.
    explicit = ismo.design_gains(paper_arm, dt=1e-3, disturbance_bound=box, samples=64)
    with pytest.warns(DeprecationWarning):
        old = ismo.design_gains(paper_arm, dt=1e-3, disturbance_bound=[10.0] * 3, samples=64)
    assert explicit == old


def test_velocity_bound_is_one_keyword_for_bounds_and_design(paper_arm):
    # compute_bounds(velocity_bound=) and design_report(velocity_hat_bound=) named one
    # quantity twice; design_report now takes velocity_bound, the velocity set itself.
    ball = ismo.NormBall(10.0)
    new = ismo.design_report(
        paper_arm, dt=1e-3, disturbance_bound=ball, velocity_bound=2.0, samples=64
    )
    assert new.bounds.speed_limit == 2.0  # K_O from the same set
    assert new.velocity_hat_bound == min(2.0, new.bounds.kinetic_speed_bound)
    with pytest.warns(DeprecationWarning, match="velocity_bound="):
        old = ismo.design_report(
            paper_arm, dt=1e-3, disturbance_bound=ball, velocity_hat_bound=2.0, samples=64
        )
    assert old.velocity_hat_bound == 2.0
    assert old.gains.gamma2 == new.gains.gamma2  # Γ2 = (1 + margin) c_rel v̂ in both
    with (
        pytest.raises(InvalidParameterError, match="velocity_bound= only"),
        pytest.warns(DeprecationWarning),
    ):
        ismo.design_report(
            paper_arm,
            dt=1e-3,
            disturbance_bound=ball,
            velocity_bound=2.0,
            velocity_hat_bound=2.0,
            samples=64,
        )
