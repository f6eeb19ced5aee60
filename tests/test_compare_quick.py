"""Quick version of tests/benchmarks/compare.py: equal delay by ``delay=`` (issue 15).

On a short paper-arm run with the paper encoder, every observer is built with the same
``delay``. Checked: the ISMO passes less noise than the momentum observer with its best
differentiator constant (target ≤ 0.8×) and is within 1.25× of the Kalman observer; on
the square pulse the RMS error at equal delay is the lag floor for every observer.
"""

from __future__ import annotations

from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from _helpers import load_script
from ismo.sim.sensors import EncoderQuantization

COMPARE = Path(__file__).resolve().parent / "benchmarks" / "compare.py"
DELAY = 5e-3


def _load_compare() -> ModuleType:
    return load_script(COMPARE, "ismo_bench_compare")


@pytest.fixture(scope="module")
def compare() -> ModuleType:
    return _load_compare()


@pytest.fixture(scope="module")
def truth(compare: ModuleType):  # type: ignore[no-untyped-def]
    return compare.simulate_pulses(1.2)["square"]


@pytest.fixture(scope="module")
def case(compare: ModuleType, truth):  # type: ignore[no-untyped-def]
    return compare.make_case("square", truth, EncoderQuantization.paper())


def test_measurements_are_quantised(case) -> None:  # type: ignore[no-untyped-def]
    res = EncoderQuantization.paper().resolution
    np.testing.assert_allclose(case.q_meas / res, np.round(case.q_meas / res), atol=1e-6)
    assert np.abs(case.q_meas - case.truth.q).max() <= 0.5 * res * (1 + 1e-9)


def _noise(compare: ModuleType, case, name: str, tv: float | None = None) -> float:  # type: ignore[no-untyped-def]
    res = compare.run(case, name, compare.options(name, case, DELAY, tv))
    assert res is not None, name
    return float(compare.figures(case, res.tau_ext)["noise"])


def test_ismo_passes_less_noise_than_momentum_and_about_the_kalman_noise(
    compare: ModuleType, case
) -> None:  # type: ignore[no-untyped-def]
    ismo = _noise(compare, case, "ismo")
    momentum = min(_noise(compare, case, "momentum", tv) for tv in (1e-3, 2e-3, 5e-3))
    kalman = _noise(compare, case, "kalman")
    assert ismo <= 0.8 * momentum, (ismo, momentum)
    assert ismo <= 1.25 * kalman, (ismo, kalman)


def test_square_pulse_rms_at_equal_delay_is_the_lag_floor(compare: ModuleType, truth) -> None:  # type: ignore[no-untyped-def]
    # Exact positions: no noise, so what is left of the RMS error is the lag after the jump,
    # the same for every observer at equal delay and for the ideal low-pass of the truth.
    exact = compare.make_case("square", truth, None)
    floor = compare.lag_floor(exact, DELAY)
    for name in ("ismo", "momentum", "kalman"):
        res = compare.run(exact, name, compare.options(name, exact, DELAY))
        rms = compare.figures(exact, res.tau_ext)["rms"]
        assert abs(rms / floor - 1.0) < 0.15, (name, rms, floor)


def test_ismo_has_smaller_reaching_transient_than_smo(compare: ModuleType, case) -> None:  # type: ignore[no-untyped-def]
    ismo, smo = compare.reaching(case, "ismo"), compare.reaching(case, "smo")
    assert ismo < smo
    # docs/comparison.md quotes both. The transient ends before the pulse, so this short
    # run gives the benchmark's 3 s run's figures.
    text = " ".join((COMPARE.parents[2] / "docs" / "comparison.md").read_text("utf-8").split())
    assert f"its transient is {ismo:.0f} N m, against {smo:.0f} N m for the SMO" in text
