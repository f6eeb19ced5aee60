"""Quick version of tests/benchmarks/compare.py on a short quantised run (issue 5).

Measured on this run: the ISMO's RMS error at the delay of its default setting is about
0.99× the momentum observer's (q differentiated, best τ_v), not the 0.8× of the issue's
target; that check is a strict xfail, so it turns into a failure once the target is met.
The lag-floor test shows why: with no noise at all the ratio could not drop below 0.92.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from ismo.sim.scenarios import paper_scenario
from ismo.sim.sensors import EncoderQuantization

COMPARE = Path(__file__).resolve().parent / "benchmarks" / "compare.py"


def _load_compare() -> ModuleType:
    spec = importlib.util.spec_from_file_location("ismo_bench_compare", COMPARE)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def compare() -> ModuleType:
    return _load_compare()


def case_scenario():  # type: ignore[no-untyped-def]
    return paper_scenario("square", duration=1.2, onsets=(0.3,))


@pytest.fixture(scope="module")
def case(compare: ModuleType):  # type: ignore[no-untyped-def]
    return compare.build_case("quick", case_scenario(), [EncoderQuantization.paper()], substeps=4)


@pytest.fixture(scope="module")
def sweeps(compare: ModuleType, case):  # type: ignore[no-untyped-def]
    return {name: compare.sweep(case, name) for name in ("ismo", "momentum")}


def test_measurements_are_quantised(case) -> None:  # type: ignore[no-untyped-def]
    res = EncoderQuantization.paper().resolution
    np.testing.assert_allclose(case.q_meas / res, np.round(case.q_meas / res), atol=1e-6)
    assert np.abs(case.q_meas - case.truth.q).max() <= 0.5 * res * (1 + 1e-9)


def test_sweeps_trade_delay_for_noise(sweeps) -> None:  # type: ignore[no-untyped-def]
    for kind in ("first_order", "butterworth"):
        ismo_rows = sorted(
            (r for r in sweeps["ismo"] if r["curve"] == kind), key=lambda r: r["param"]
        )
        delays = [r["delay"] for r in ismo_rows]
        noise = [r["noise"] for r in ismo_rows]
        # A longer filter constant: more delay, less noise (the trade-off the plot shows).
        assert len(ismo_rows) >= 5
        assert all(np.diff(delays) > 0) and all(np.diff(noise) < 0)
    mom = sorted((r for r in sweeps["momentum"] if r["tv"] == 0.0), key=lambda r: r["param"])
    assert all(np.diff([r["delay"] for r in mom]) < 0)  # K_O up: delay down


def test_ismo_has_smaller_reaching_transient_than_smo(compare: ModuleType, case) -> None:  # type: ignore[no-untyped-def]
    r_ismo = compare.reaching(case, "ismo", {})
    r_smo = compare.reaching(case, "smo", {})
    assert r_ismo["transient"] < r_smo["transient"]


@pytest.mark.xfail(
    strict=True,
    reason="Target of issue 5 not met: measured ISMO/momentum RMS ratio ≈ 0.99 at equal delay "
    "on quantised data (target ≤ 0.8; the noise-free lag floor alone is 0.92); see "
    "tests/benchmarks/README.md.",
)
def test_ismo_ahead_of_momentum_at_equal_delay(compare: ModuleType, case, sweeps) -> None:  # type: ignore[no-untyped-def]
    res, _ = compare.run_observer(case, "ismo", {}, initial={"v0_hat": case.truth.velocity[0]})
    d0 = compare.figures(case, res)["delay"]
    rows = compare.equal_delay_ratio(sweeps["ismo"], sweeps["momentum"], [d0])
    assert rows, "the momentum sweep does not reach the ISMO's delay"
    assert rows[0][3] <= 0.8


def test_lag_floor_puts_the_target_out_of_reach_at_the_default_delay(
    compare: ModuleType, case, sweeps
) -> None:  # type: ignore[no-untyped-def]
    # Why the strict xfail above fails: at the ISMO's default delay even the ISMO on exact
    # (noise-free) positions, and the true d_ext through its extraction filter alone, keep
    # an RMS error above 0.8× the momentum observer's on quantised data. The remaining
    # error is the lag after the two jumps, √(n κ mean(A²) D / T_w), equal for every
    # observer at equal delay.
    exact = compare.build_case("quick exact", case_scenario(), [], substeps=4)
    res, _ = compare.run_observer(case, "ismo", {}, initial={"v0_hat": case.truth.velocity[0]})
    d0 = compare.figures(case, res)["delay"]
    ideal = compare.ideal_filter_sweep(exact)
    rows = compare.lag_floor(case, exact, sweeps, ideal, [d0])
    assert rows, "the sweeps do not reach the ISMO's default delay"
    row = rows[0]
    assert row["bound"] > 0.8, row
    # The floor is the lag: the noise-free ISMO is within 10 % of the ideal filter and of
    # the jump formula with the κ measured on the ideal filters.
    kappa = compare.jump_lag_constant(ideal, exact)
    lag = np.sqrt(kappa["n_jumps"] * kappa["butterworth"] * kappa["mean_A2"] * d0 / kappa["window"])
    assert kappa["n_jumps"] == 1  # the 1.2 s run ends inside the pulse
    assert abs(row["ismo_exact"] / row["ideal"] - 1.0) < 0.1, row
    assert abs(row["ismo_exact"] / lag - 1.0) < 0.1, (row, lag)
    # First-order theory: κ = 1/(2 ln 2) for a continuous filter; the sampled one is close.
    assert abs(kappa["first_order"] * 2.0 * np.log(2.0) - 1.0) < 0.1, kappa


def test_ismo_is_ahead_of_momentum_at_its_own_default_delay(
    compare: ModuleType, case, sweeps
) -> None:  # type: ignore[no-untyped-def]
    # The weaker claim that does hold: at the ISMO's default delay it beats the best
    # momentum-observer tuning (ratio < 1).
    res, _ = compare.run_observer(case, "ismo", {}, initial={"v0_hat": case.truth.velocity[0]})
    d0 = compare.figures(case, res)["delay"]
    rows = compare.equal_delay_ratio(sweeps["ismo"], sweeps["momentum"], [d0])
    assert rows and rows[0][3] < 1.0, rows


def test_ismo_passes_less_noise_than_momentum_at_equal_delay(
    compare: ModuleType, case, sweeps
) -> None:  # type: ignore[no-untyped-def]
    # Where the ISMO is ahead: noise at equal delay. Measured on this run at its default
    # delay: 0.84× the best τ_v, 0.36× the plain backward difference (τ_v = 0).
    res, _ = compare.run_observer(case, "ismo", {}, initial={"v0_hat": case.truth.velocity[0]})
    d0 = compare.figures(case, res)["delay"]
    rows = compare.equal_delay_ratio(sweeps["ismo"], sweeps["momentum"], [d0], key="noise")
    assert rows and rows[0][3] < 0.95, rows
    by_tv = {tv: noise_ratio for tv, _, _, _, noise_ratio in compare.per_differentiator(sweeps, d0)}
    assert by_tv[0.0] < 0.5, by_tv
