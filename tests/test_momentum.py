"""Theory check of the momentum observer: with exact velocity, ṙ = K_O (d_ext − r)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ismo import Robot
from ismo.observers.differentiation import DifferentiatorSettings
from ismo.observers.momentum import MomentumObserver
from ismo.sim.scenarios import PAPER_K_DST, paper_scenario
from ismo.sim.simulation import SimulationResult

# Off the RK4 nodes of the simulation (every 0.25 ms): a pulse edge on a node is weighted
# 1/6 by RK4, which would shift the plant's input, not the observer's.
ONSET = 0.2001


@pytest.fixture(scope="module")
def arm() -> Robot:
    return Robot.paper_arm()


@pytest.fixture(scope="module")
def runs(arm: Robot) -> dict[str, SimulationResult]:
    return {
        kind: paper_scenario(kind, duration=1.0, plant=arm, onsets=(ONSET,)).run(substeps=4)
        for kind in ("square", "sin")
    }


def lowpass_of_pulse(kind: str, t: np.ndarray, gain: float) -> np.ndarray:
    """Closed-form response of 1/(s/K + 1) to the unit pulses (55)/(54) from rest."""
    tau = np.clip(t - ONSET, 0.0, None)
    if kind == "square":
        y = -np.expm1(-gain * tau)
    else:
        w = 0.5 * math.pi
        y = (
            gain
            / (gain**2 + w**2)
            * (gain * np.sin(w * tau) - w * np.cos(w * tau) + w * np.exp(-gain * tau))
        )
    return np.where(t > ONSET, y, 0.0)[:, None] * PAPER_K_DST


# K_O·dt ≤ 0.2: beyond that, sampling the square pulse's edge alone costs > 1 % (the
# observer sees only the interval mean of d_ext, the continuous filter its exact timing).
@pytest.mark.parametrize("kind", ["square", "sin"])
@pytest.mark.parametrize("gain", [20.0, 100.0, 200.0])
def test_residual_is_first_order_lowpass_of_dext(
    arm: Robot, runs: dict[str, SimulationResult], kind: str, gain: float
) -> None:
    run = runs[kind]
    obs = MomentumObserver(arm, run.dt, gains=gain)
    np.testing.assert_allclose(obs.time_constant, 1.0 / gain)
    res = obs.estimate(run.q, run.tau, v=run.velocity)
    np.testing.assert_array_equal(res.velocity, run.velocity)  # it used the measured velocity
    np.testing.assert_array_equal(res.sliding, 0.0)
    expected = lowpass_of_pulse(kind, run.t, gain)
    err = np.abs(res.tau_ext - expected).max(axis=0)
    # Within 1 % of the peak of d_ext, on every joint.
    assert np.all(err <= 0.01 * PAPER_K_DST), err / PAPER_K_DST
    # And it is not a trivially small signal: r reaches most of the pulse.
    assert np.abs(res.tau_ext).max(axis=0).min() > 0.3 * PAPER_K_DST.min()


def test_wrong_time_constant_is_detected(arm: Robot, runs: dict[str, SimulationResult]) -> None:
    # The check above can fail: the response of K_O = 100 is far from that of K_O = 50.
    run = runs["square"]
    res = MomentumObserver(arm, run.dt, gains=100.0).estimate(run.q, run.tau, v=run.velocity)
    err = np.abs(res.tau_ext - lowpass_of_pulse("square", run.t, 50.0)).max(axis=0)
    assert np.all(err > 0.05 * PAPER_K_DST)


def test_differentiated_velocity_is_documented_filter(
    arm: Robot, runs: dict[str, SimulationResult]
) -> None:
    run = runs["sin"]
    settings = DifferentiatorSettings(time_constant=3e-3)
    res = MomentumObserver(arm, run.dt, differentiator=settings).estimate(
        run.q, run.tau, v0_hat=run.velocity[0]
    )
    beta = 1.0 - math.exp(-run.dt / 3e-3)
    v = run.velocity[0].copy()
    for k in range(1, 50):
        v += beta * ((run.q[k] - run.q[k - 1]) / run.dt - v)
        np.testing.assert_allclose(res.velocity[k], v, rtol=0, atol=1e-12)
    # The differentiated velocity tracks the truth to a few mrad/s after the transient.
    late = run.t > 0.1
    assert np.abs(res.velocity[late] - run.velocity[late]).max() < 0.02
