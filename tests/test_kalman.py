"""The extended Kalman filter observer: its steady-state gain, noise settings and estimates."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

import ismo
from ismo import InvalidParameterError, Robot, ShapeError
from ismo.observers.bandwidth import calibration_joint
from ismo.observers.kalman import KalmanObserver, KalmanSettings, steady_state_gain
from ismo.sim.scenarios import paper_scenario


def _scipy_gain(settings: KalmanSettings, dt: float) -> np.ndarray:
    """Steady-state gain of q̈ = d, ḋ = w_d, z = q + n, computed here from scratch."""
    phi = np.array([[1.0, dt, dt * dt / 2.0], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    s2 = settings.disturbance_noise**2
    q = s2 * np.array(
        [
            [dt**5 / 20, dt**4 / 8, dt**3 / 6],
            [dt**4 / 8, dt**3 / 3, dt**2 / 2],
            [dt**3 / 6, dt**2 / 2, dt],
        ]
    )
    h = np.array([[1.0, 0.0, 0.0]])
    r = np.array([[settings.position_noise**2]])
    p = scipy.linalg.solve_discrete_are(phi.T, h.T, q, r)
    return (p @ h.T / (h @ p @ h.T + r))[:, 0]


@pytest.mark.parametrize("dt", [1e-3, 2e-3])
def test_gain_converges_to_the_steady_state_kalman_gain_on_a_linear_joint(dt: float) -> None:
    # One joint of unit inertia, no gravity or friction: q̈ = τ + d_ext is linear, so the EKF
    # is the linear Kalman filter and its gain must converge to the Riccati solution.
    settings = KalmanSettings(position_noise=1e-5, disturbance_noise=200.0)
    joint = calibration_joint()
    obs = KalmanObserver(joint, dt, settings=settings)
    rng = np.random.default_rng(3)
    n = 3000
    t = dt * np.arange(n)
    q = (0.1 * np.sin(3.0 * t) + rng.normal(0.0, 1e-5, n))[:, None]
    tau = (-0.9 * np.sin(3.0 * t))[:, None]
    obs.estimate(q, tau, covariance0=np.diag([1e-2, 1.0, 1e4]))
    want = _scipy_gain(settings, dt)
    np.testing.assert_allclose(obs.gain[:, 0], want, rtol=1e-6)
    np.testing.assert_allclose(steady_state_gain(settings, dt)[0], want, rtol=1e-9)
    # From the large initial covariance the first gains were far from the steady state.
    first = KalmanObserver(joint, dt, settings=settings)
    first.estimate(q[:3], tau[:3], covariance0=np.diag([1e-2, 1.0, 1e4]))
    assert abs(first.gain[2, 0] / want[2] - 1.0) > 0.5


def test_default_start_is_the_steady_state() -> None:
    settings = KalmanSettings()
    obs = KalmanObserver(calibration_joint(), 1e-3)
    obs.estimate(np.zeros((2, 1)), np.zeros((2, 1)))
    np.testing.assert_allclose(obs.gain[:, 0], steady_state_gain(settings, 1e-3)[0], rtol=1e-9)


def test_acceleration_noise_enters_the_process_noise() -> None:
    a = KalmanSettings(acceleration_noise=0.0).process_noise(1e-3)
    b = KalmanSettings(acceleration_noise=10.0).process_noise(1e-3)
    np.testing.assert_allclose((b - a)[1, 1], 100.0 * 1e-3)
    assert np.all(np.linalg.eigvalsh(b) >= -1e-30)


def test_recovers_a_square_pulse_on_the_paper_arm(paper_arm: Robot) -> None:
    run = paper_scenario("square", duration=0.6, plant=paper_arm, onsets=(0.2,)).run(substeps=4)
    res = KalmanObserver(paper_arm, run.dt).estimate(run.q, run.tau, v0_hat=run.velocity[0])
    late = (run.t > 0.3) & (run.t < 0.6)
    err = np.abs(res.tau_ext[late] - run.tau_ext[late]).max()
    assert err < 0.01 * np.abs(run.tau_ext).max()
    assert np.abs(res.velocity[late] - run.velocity[late]).max() < 1e-3


def test_settings_and_options_are_checked(paper_arm: Robot) -> None:
    with pytest.raises(InvalidParameterError, match="position_noise"):
        KalmanSettings(position_noise=0.0)
    with pytest.raises(InvalidParameterError, match="acceleration_noise"):
        KalmanSettings(acceleration_noise=-1.0)
    with pytest.raises(InvalidParameterError, match="KalmanSettings"):
        KalmanObserver(paper_arm, 1e-3, settings=3.0)  # type: ignore[arg-type]
    obs = KalmanObserver(paper_arm, 1e-3)
    with pytest.raises(ShapeError, match="covariance0"):
        obs.reset(np.zeros(3), covariance0=np.eye(3))
    with pytest.raises(InvalidParameterError, match="symmetric"):
        obs.reset(np.zeros(3), covariance0=np.triu(np.ones((9, 9))))
    assert math.isclose(KalmanSettings().position_noise * math.sqrt(12.0), 2 * math.pi / 8e5)


def test_gains_is_the_noise_model_and_settings_its_first_name(paper_arm):
    noise = KalmanSettings(disturbance_noise=9.0)
    a = KalmanObserver(paper_arm, 1e-3, gains=noise)
    b = KalmanObserver(paper_arm, 1e-3, settings=noise)
    assert a.gains is a.settings is noise and b.gains is noise
    with pytest.raises(ismo.InvalidParameterError, match="not both") as info:
        KalmanObserver(paper_arm, 1e-3, gains=noise, settings=noise)
    assert info.value.name == "gains"
    with pytest.raises(ismo.InvalidParameterError, match="gains must be") as info:
        KalmanObserver(paper_arm, 1e-3, gains=3.0)  # type: ignore[arg-type]
    assert info.value.name == "gains" and info.value.value == 3.0
