"""Tests of the sensorless admittance controller (57) in closed loop with the ISMO."""

from __future__ import annotations

import numpy as np
import pytest

import ismo
from ismo.errors import InvalidParameterError, ObserverDivergedError
from ismo.sim.control import (
    AdmittanceController,
    AdmittanceSettings,
    constant_reference,
    simulate_admittance,
)
from ismo.sim.scenarios import pulse_disturbance

DT = 1e-3
Q0 = np.array([0.5, 0.8, 0.2])
PUSH = np.array([6.0, 4.0, 2.0])  # [N m]
T_ON, T_LEN = 0.2, 1.5


def _push(t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    return PUSH if T_ON < t <= T_ON + T_LEN else np.zeros(3)


@pytest.fixture(scope="module")
def run() -> tuple[ismo.Robot, ismo.sim.control.AdmittanceResult]:
    arm = ismo.Robot.paper_arm()
    obs = ismo.IntegralSlidingModeObserver(arm, ismo.ISMOGains.paper(), DT)
    res = simulate_admittance(
        arm,
        obs,
        AdmittanceSettings(),  # K_p = K_d = 50 I as in the paper
        constant_reference(Q0),
        push=_push,
        duration=3.6,
        dt=DT,
        substeps=4,
    )
    return arm, res


def test_yields_to_a_push(run: tuple[ismo.Robot, ismo.sim.control.AdmittanceResult]) -> None:
    arm, res = run
    k_end = int(round((T_ON + T_LEN) / DT))
    dev = res.q[k_end] - Q0
    # Expected deflection: the admittance reference z = (1 − e^{−(K_p/K_d) T}) d/K_p plus the
    # inner loop's static error M⁻¹ d / K_P (the inner law does not cancel d).
    s = AdmittanceSettings()
    z = (1.0 - np.exp(-(s.kp / s.kd) * T_LEN)) * PUSH / s.kp
    inner = np.linalg.solve(arm.mass_matrix(res.q[k_end]), PUSH) / s.KP
    np.testing.assert_allclose(dev, z + inner, rtol=0.05, atol=2e-3)
    assert np.all(dev * PUSH > 0), "the robot moves along the push"
    # The reference q_r itself is the admittance deflection.
    np.testing.assert_allclose(res.q_r[k_end] - Q0, z, rtol=0.05, atol=1e-3)
    # The estimate the loop used has converged to the push.
    np.testing.assert_allclose(res.tau_ext_hat[k_end], PUSH, rtol=0.05)
    # Before the push the robot holds still.
    assert np.abs(res.q[: int(T_ON / DT)] - Q0).max() < 1e-3


def test_returns_when_push_ends(run: tuple[ismo.Robot, ismo.sim.control.AdmittanceResult]) -> None:
    _, res = run
    k_end = int(round((T_ON + T_LEN) / DT))
    peak = np.abs(res.q[k_end] - Q0).max()
    final = np.abs(res.q[-1] - Q0).max()
    # After 1.9 s with time constant K_d/K_p = 1 s: e^{-1.9} ≈ 0.15 of the z part is left.
    assert final < 0.25 * peak
    assert np.abs(res.tau_ext_hat[-1]).max() < 0.1
    # And it decays monotonically on joint 0 (no oscillation) after the release transient.
    tail = np.abs(res.q[k_end + 500 :, 0] - Q0[0])
    assert np.all(np.diff(tail) <= 1e-6)


def test_uses_velocity_estimate_only() -> None:
    arm = ismo.Robot.paper_arm()
    ctrl = AdmittanceController(arm, AdmittanceSettings(), DT)
    ref = (Q0, np.zeros(3), np.zeros(3))
    tau1 = ctrl.step(0.0, Q0, np.zeros(3), np.zeros(3), ref)
    ctrl.reset()
    v_hat = np.array([0.1, -0.2, 0.3])
    tau2 = ctrl.step(0.0, Q0, v_hat, np.zeros(3), ref)
    # τ2 − τ1 = M̂ (−K_D x̂2) + Ĉ(q, x̂2) x̂2 exactly.
    expected = arm.mass_matrix(Q0) @ (-36.0 * v_hat) + arm.nonlinear_effects(Q0, v_hat)
    np.testing.assert_allclose(tau2 - tau1, expected - arm.nonlinear_effects(Q0, np.zeros(3)))
    # One step of the exact ZOH reference update with a held estimate.
    ctrl.reset()
    d_hat = np.array([5.0, 0.0, -5.0])
    ctrl.step(0.0, Q0, np.zeros(3), d_hat, ref)
    np.testing.assert_allclose(ctrl.offset, (1 - np.exp(-DT)) * d_hat / 50.0)


def test_small_kd_diverges() -> None:
    arm = ismo.Robot.paper_arm()
    # The extraction without disturbance feedback, the one the K_D condition was found for.
    obs = ismo.IntegralSlidingModeObserver(
        arm, ismo.ISMOGains.paper(), DT, disturbance_feedback=False
    )
    push = pulse_disturbance("square", PUSH, [0.1])
    with pytest.raises(ObserverDivergedError):
        simulate_admittance(
            arm,
            obs,
            AdmittanceSettings(kd=0.2),
            constant_reference(Q0),
            push=push,
            duration=1.0,
            dt=DT,
            substeps=2,
        )


def test_validation() -> None:
    with pytest.raises(InvalidParameterError, match="kd"):
        AdmittanceSettings(kd=0.0)
    arm = ismo.Robot.paper_arm()
    obs = ismo.IntegralSlidingModeObserver(arm, ismo.ISMOGains.paper(), 2e-3)
    with pytest.raises(InvalidParameterError, match="dt"):
        simulate_admittance(
            arm, obs, AdmittanceSettings(), constant_reference(Q0), push=None, duration=0.1, dt=DT
        )


def test_admittance_result_velocity_with_v_as_deprecated_alias() -> None:
    import dataclasses

    from ismo.sim.control import AdmittanceResult

    z = np.zeros((2, 3))
    names = [f.name for f in dataclasses.fields(AdmittanceResult)]
    assert "velocity" in names and "v" not in names
    res = AdmittanceResult(**{n: (1e-3 if n == "dt" else z) for n in names})
    with pytest.warns(DeprecationWarning, match=r"AdmittanceResult\.v "):
        assert res.v is res.velocity
