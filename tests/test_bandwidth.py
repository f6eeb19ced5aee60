"""delay=: every observer's estimate reaches ½ of a step after the delay asked for."""

from __future__ import annotations

import numpy as np
import pytest

from ismo import InvalidParameterError, Robot
from ismo.observers.bandwidth import calibration_joint, half_step_delay
from ismo.observers.momentum import MomentumObserver
from ismo.observers.registry import make_observer
from ismo.sim.scenarios import paper_scenario, pulse_disturbance
from ismo.sim.simulation import SimulationResult

#: The step starts right after the sample at ONSET [s] (as in the calibration).
ONSET = 0.2
NAMES = ("ismo", "momentum", "smo", "super_twisting", "kalman")


@pytest.fixture(scope="module")
def step_run(paper_arm: Robot) -> SimulationResult:
    """The paper arm under PD with a square pulse of 0.3 × k_dst right after 0.2 s."""
    import dataclasses

    sc = paper_scenario("square", duration=0.3 + ONSET, plant=paper_arm, onsets=())
    d = pulse_disturbance("square", 0.3 * np.array([15.0, 18.0, 12.0]), (ONSET + 1e-9,))
    return dataclasses.replace(sc, disturbance=d).run(substeps=4)


def measured_delay(run: SimulationResult, tau_ext: np.ndarray) -> np.ndarray:
    """Per joint: time from the step to ½ of it, linear between samples [s]."""
    t = run.t
    k0 = int(np.searchsorted(t, ONSET + 1e-12))  # first sample after the step
    out = []
    for j in range(tau_ext.shape[1]):
        step = run.tau_ext[k0 + 10, j] - run.tau_ext[k0 - 1, j]
        y = (tau_ext[:, j] - tau_ext[k0 - 1, j]) / step
        k = k0 + int(np.flatnonzero(y[k0:] >= 0.5)[0])
        out.append(t[k - 1] + (t[k] - t[k - 1]) * (0.5 - y[k - 1]) / (y[k] - y[k - 1]) - ONSET)
    return np.array(out)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("delay", [3e-3, 1e-2])
def test_delay_is_the_time_to_half_a_step(
    paper_arm: Robot, step_run: SimulationResult, name: str, delay: float
) -> None:
    obs = make_observer(name, paper_arm, dt=step_run.dt, delay=delay)
    res = obs.estimate(step_run.q, step_run.tau, v0_hat=step_run.velocity[0])
    got = measured_delay(step_run, res.tau_ext)
    np.testing.assert_allclose(got, delay, rtol=0.1)


def test_calibration_of_the_momentum_observer_is_its_low_pass_plus_the_differentiator() -> None:
    # r follows d_ext through 1/(s/K_O + 1), ½ after log(2)/K_O, behind the differentiated
    # velocity, which lags by about τ_v = 2 ms (the default differentiator).
    obs = MomentumObserver(calibration_joint(), 1e-3, gains=50.0)
    got = half_step_delay(obs, duration=0.1)
    assert abs(got - (np.log(2.0) / 50.0 + 2e-3)) < 1e-3


@pytest.mark.parametrize("name", NAMES)
def test_delay_and_bandwidth_together_or_out_of_reach_are_refused(
    paper_arm: Robot, name: str
) -> None:
    own = {"momentum": "gains", "kalman": "settings"}.get(name, "filter_time_constant")
    if own != "settings":
        with pytest.raises(InvalidParameterError, match="not both"):
            make_observer(name, paper_arm, dt=1e-3, delay=5e-3, **{own: 1e-2})
    with pytest.raises(InvalidParameterError, match="out of reach"):
        make_observer(name, paper_arm, dt=1e-3, delay=1e-4)
