"""One suite that every observer must pass: shapes, streaming == batch, convergence, errors."""

from __future__ import annotations

import numpy as np
import pytest

import ismo
from ismo import InvalidParameterError, NonFiniteError, Robot, ShapeError
from ismo.errors import UnknownObserverError
from ismo.observers.registry import available_observers, make_observer
from ismo.sim.scenarios import paper_scenario
from ismo.sim.simulation import SimulationResult

NAMES = ("ismo", "momentum", "smo", "super_twisting", "kalman")


@pytest.fixture(scope="module")
def arm() -> Robot:
    return Robot.paper_arm()


@pytest.fixture(scope="module")
def quiet_run(arm: Robot) -> SimulationResult:
    """Section IV trajectory with no disturbance, 1 s at 1 kHz."""
    return paper_scenario("sin", duration=1.0, plant=arm, onsets=()).run(substeps=4)


def test_registry_lists_every_observer() -> None:
    assert set(NAMES) == set(available_observers())


def test_unknown_name_lists_valid_ones(arm: Robot) -> None:
    with pytest.raises(UnknownObserverError) as info:
        make_observer("luenberger", arm)
    assert isinstance(info.value, ismo.IsmoError) and isinstance(info.value, ValueError)
    for name in NAMES:
        assert repr(name) in str(info.value)


def test_ismo_by_name_defaults_to_paper_gains(arm: Robot) -> None:
    obs = make_observer("ismo", arm, dt=1e-3)
    assert isinstance(obs, ismo.IntegralSlidingModeObserver)
    assert obs.gains == ismo.ISMOGains.paper()
    mine = ismo.ISMOGains.paper().replace(rho_s=300.0)
    assert make_observer("ismo", arm, dt=1e-3, gains=mine).gains.rho_s == 300.0


@pytest.mark.parametrize("name", NAMES)
def test_unknown_option_is_a_clear_error(arm: Robot, name: str) -> None:
    with pytest.raises(InvalidParameterError, match="bogus"):
        make_observer(name, arm, dt=1e-3, bogus=1.0)


@pytest.mark.parametrize("name", NAMES)
def test_is_an_observer_with_shapes(arm: Robot, quiet_run: SimulationResult, name: str) -> None:
    obs = make_observer(name, arm, dt=quiet_run.dt)
    assert isinstance(obs, ismo.Observer) and obs.name == name
    res = obs.estimate(quiet_run.q, quiet_run.tau)
    assert isinstance(res, ismo.ObserverResult)
    n = len(quiet_run.t)
    for arr in (res.velocity, res.tau_ext, res.sliding):
        assert arr.shape == (n, arm.nv)
    assert res.t.shape == (n,) and res.valid.shape == (n,)
    np.testing.assert_allclose(res.t, quiet_run.t, atol=1e-12)
    assert res.observer == name and res.joint_names == arm.joint_names


@pytest.mark.parametrize("name", NAMES)
def test_streaming_equals_batch(arm: Robot, quiet_run: SimulationResult, name: str) -> None:
    rng = np.random.default_rng(0)
    q = quiet_run.q[:300] + rng.normal(0.0, 1e-5, (300, arm.nv))
    tau = quiet_run.tau[:300]
    init = {"v0_hat": quiet_run.velocity[0] * 0.5}
    batch = make_observer(name, arm, dt=quiet_run.dt).estimate(q, tau, **init)
    obs = make_observer(name, arm, dt=quiet_run.dt)
    obs.reset(q[0], **init)
    for k in range(len(q)):
        step = obs.update(q[k], tau[k])
        assert step.k == k
        np.testing.assert_allclose(step.tau_ext, batch.tau_ext[k], rtol=0, atol=1e-12)
        np.testing.assert_allclose(step.velocity, batch.velocity[k], rtol=0, atol=1e-12)
        np.testing.assert_allclose(step.sliding, batch.sliding[k], rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", NAMES)
def test_converges_without_disturbance(arm: Robot, quiet_run: SimulationResult, name: str) -> None:
    # Wrong initial velocity (x̂2(0) = 0, true q̇(0) ≈ [0.45, 0.73, 0.18] rad/s).
    res = make_observer(name, arm, dt=quiet_run.dt).estimate(quiet_run.q, quiet_run.tau)
    late = quiet_run.t >= 0.5
    early = quiet_run.t < 0.05
    # 1 % of the paper's disturbance amplitude k_dst = [15, 18, 12] N m.
    assert np.abs(res.tau_ext[late]).max() < 0.15
    assert np.abs(res.velocity[late] - quiet_run.velocity[late]).max() < 0.01
    # It did converge from somewhere: the initial velocity error was large.
    assert np.abs(res.velocity[early] - quiet_run.velocity[early]).max() > 0.1


@pytest.mark.parametrize("name", NAMES)
def test_wrong_shapes_and_nan_are_clear(arm: Robot, quiet_run: SimulationResult, name: str) -> None:
    obs = make_observer(name, arm, dt=1e-3)
    q, tau = quiet_run.q[:10], quiet_run.tau[:10]
    with pytest.raises(ShapeError, match="'q'"):
        obs.estimate(q[:, :2], tau)
    with pytest.raises(ShapeError, match="'tau'"):
        obs.estimate(q, tau[:5])
    bad = q.copy()
    bad[4, 1] = np.nan
    with pytest.raises(NonFiniteError, match="sample 4"):
        obs.estimate(bad, tau)
    obs.reset(q[0])
    with pytest.raises(ShapeError, match="'tau'"):
        obs.update(q[1], tau[1, :2])
    with pytest.raises(NonFiniteError, match="'q'"):
        obs.update(np.array([0.1, np.inf, 0.0]), tau[1])


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("dt", [0.0, -1e-3, float("nan")])
def test_bad_dt_is_clear(arm: Robot, name: str, dt: float) -> None:
    with pytest.raises(InvalidParameterError, match="dt"):
        make_observer(name, arm, dt=dt)


@pytest.mark.parametrize("name", ["ismo", "smo", "super_twisting", "kalman"])
def test_position_only_observers_refuse_v(
    arm: Robot, quiet_run: SimulationResult, name: str
) -> None:
    obs = make_observer(name, arm, dt=1e-3)
    with pytest.raises(InvalidParameterError, match="velocity"):
        obs.estimate(quiet_run.q[:5], quiet_run.tau[:5], v=quiet_run.velocity[:5])


#: The keyword each observer's tuning goes by: the same word for every observer.
TUNING = {
    "ismo": lambda: ismo.ISMOGains.paper(),
    "momentum": lambda: 80.0,
    "smo": lambda: ismo.SMOGains(),
    "super_twisting": lambda: ismo.SuperTwistingGains(),
}


@pytest.mark.parametrize("name", sorted(TUNING))
def test_robot_dt_and_gains_are_accepted_by_keyword(arm: Robot, name: str) -> None:
    cls = type(make_observer(name, arm, dt=1e-3))
    obs = cls(robot=arm, dt=2e-3, gains=TUNING[name]())
    assert obs.robot is arm and obs.dt == 2e-3


def test_momentums_old_gain_keyword_still_works_with_a_deprecation(arm: Robot) -> None:
    with pytest.warns(DeprecationWarning, match="gains="):
        old = ismo.MomentumObserver(arm, 1e-3, gain=80.0)
    np.testing.assert_array_equal(old.gains, ismo.MomentumObserver(arm, 1e-3, gains=80.0).gains)
    with pytest.warns(DeprecationWarning, match=".gains"):
        np.testing.assert_array_equal(old.gain, old.gains)


@pytest.mark.parametrize("name", NAMES)
def test_a_misspelled_keyword_names_the_method_and_lists_the_valid_ones(
    arm: Robot, quiet_run: SimulationResult, name: str
) -> None:
    obs = make_observer(name, arm, dt=quiet_run.dt)
    cls = type(obs).__name__
    q, tau = quiet_run.q[:5], quiet_run.tau[:5]
    with pytest.raises(ismo.UnknownKeywordError) as info:
        obs.estimate(q, tau, foo=1)
    msg = str(info.value)
    assert msg.startswith(f"{cls}.estimate() got an unexpected keyword 'foo'")
    assert "reset()" not in msg and "v0_hat" in msg and "t0" in msg
    with pytest.raises(TypeError, match=rf"{cls}\.reset\(\).*'v0hat' \(did you mean 'v0_hat'"):
        obs.reset(q[0], v0hat=np.zeros(3))
    obs.reset(q[0])
    with pytest.raises(ismo.UnknownKeywordError, match=rf"{cls}\.update\(\).*'tt'"):
        obs.update(q[0], tau[0], tt=0.0)


@pytest.mark.parametrize("name", NAMES)
def test_a_pinocchio_configuration_names_from_pinocchio(name: str) -> None:
    cont = Robot.from_example_robot_data("double_pendulum_continuous")  # nq 4, nv 2
    obs = make_observer(name, cont, dt=1e-3)
    q_pin = np.tile(cont.to_pinocchio([0.1, 0.2]), (4, 1))
    with pytest.raises(ismo.ShapeError, match="from_pinocchio"):
        obs.estimate(q_pin, np.zeros((4, 2)))
    with pytest.raises(ismo.ShapeError, match="from_pinocchio"):
        obs.reset(q_pin[0])


def test_result_repr_shows_shapes_and_a_summary_not_the_arrays(
    arm: Robot, quiet_run: SimulationResult
) -> None:
    res = make_observer("ismo", arm, dt=quiet_run.dt).estimate(quiet_run.q, quiet_run.tau)
    text = repr(res)
    n = len(res)
    assert text.startswith(f"ObserverResult(observer='ismo', N={n}, nv=3, t = 0..")
    assert f"{n}×3" in text and "invalid samples: 0" in text
    peak = np.abs(res.tau_ext).max(axis=0)
    assert f"{arm.joint_names[0]} {peak[0]:.3g}" in text
    assert "array(" not in text and len(text) < 300
