"""The paper reproduction library function (the CLI test runs it end to end)."""

from __future__ import annotations

import numpy as np
import pytest

import ismo
from ismo.metrics import recovery_times, rms_error, settling_time
from ismo.reproduce import SKIP, reproduce_paper
from ismo.sim.scenarios import paper_scenario

DURATION = 0.8


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    return reproduce_paper(tmp_path_factory.mktemp("rep"), duration=DURATION, plot=False)


def test_runs_and_table(report):
    names = [r.name for r in report.runs]
    assert names == [
        "(52) implicit",
        "(52) euler",
        "(54) implicit",
        "(55) implicit",
        "(56) implicit",
    ]
    text = report.table.read_text()
    for n in names:
        assert f"| {n} |" in text
    assert report.figures == ()
    assert all(r.figure is None for r in report.runs)
    assert all(len(r.rms_error_pct) == 3 for r in report.runs)


def test_metrics_equal_an_independent_recomputation(report):
    sc = paper_scenario("sin", duration=DURATION)
    sim = sc.run(substeps=4)
    z = np.zeros(3)
    # The Euler run is the paper's scheme: explicit Euler with its first-order filter (25),
    # without disturbance feedback.
    paper = {
        "extraction_filter": "first_order",
        "filter_time_constant": 2e-3,
        "disturbance_feedback": False,
    }
    for disc in ("implicit", "euler"):
        obs = ismo.IntegralSlidingModeObserver(
            sc.plant,
            ismo.ISMOGains.paper(),
            dt=sim.dt,
            discretization=disc,
            **(paper if disc == "euler" else {}),
        )
        res = obs.estimate(sim.q, sim.tau, q0_hat=z, v0_hat=z)
        got = report.run(f"(52) {disc}")
        rms = 100 * rms_error(res.t, res.tau_ext, sim.tau_ext, start=SKIP)
        np.testing.assert_allclose(got.rms_error_pct, rms, rtol=1e-12)
        assert got.settling_time == settling_time(res.t, res.tau_ext, sim.tau_ext)
        late = res.t >= SKIP
        assert got.max_s_norm == pytest.approx(
            np.linalg.norm(res.sliding[late], axis=1).max(), rel=1e-12
        )
        v_rms = np.sqrt(np.mean((res.velocity[late] - sim.velocity[late]) ** 2))
        assert got.velocity_rms == pytest.approx(v_rms, rel=1e-12)
    # (54) is the same disturbance as (52): the same numbers.
    assert report.run("(54) implicit").rms_error_pct == report.run("(52) implicit").rms_error_pct


def test_square_settling_is_the_initial_transient_and_recovery_is_per_jump(report):
    # Settling used to be the last jump plus its recovery (4.009 s over 6 s).
    sq = report.run("(55) implicit")
    assert sq.jumps == (0.5,)  # the only jump inside the 0.8 s run
    assert sq.settling_time < 0.1
    assert len(sq.recovery_times) == 1 and 0.0 < sq.recovery_times[0] < 0.03
    assert sq.recovery_time_max == sq.recovery_times[0]
    # Recomputed: settling up to the first jump, recovery from each jump.
    sc = paper_scenario("square", duration=DURATION)
    sim = sc.run(substeps=4)
    z = np.zeros(3)
    res = ismo.IntegralSlidingModeObserver(sc.plant, ismo.ISMOGains.paper(), dt=sim.dt).estimate(
        sim.q, sim.tau, q0_hat=z, v0_hat=z
    )
    assert sq.settling_time == settling_time(res.t, res.tau_ext, sim.tau_ext, stop=0.5)
    rec = recovery_times(res.t, res.tau_ext, sim.tau_ext, [0.5])
    assert sq.recovery_times == tuple(rec)
    text = report.table.read_text()
    assert f"| {1e3 * rec[0]:.0f} at 0.5 s |" in text
    assert "initial settling [s]" in text and "recovery per jump [ms]" in text


def test_square_run_reports_recovery_and_continuous_runs_do_not(report):
    assert np.isfinite(report.run("(55) implicit").recovery_time_max)
    assert report.run("(56) implicit").recovery_times == ()
    assert np.isnan(report.run("(56) implicit").recovery_time_max)
    with pytest.raises(KeyError, match="runs are"):
        report.run("(99) implicit")


def test_invalid_duration(tmp_path):
    with pytest.raises(ismo.InvalidParameterError, match="duration"):
        reproduce_paper(tmp_path, duration=0.0)
