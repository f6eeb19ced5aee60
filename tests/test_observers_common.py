"""One suite that every observer must pass: shapes, streaming == batch, convergence, errors."""

from __future__ import annotations

import numpy as np
import pytest

import ismo
from ismo import FaultSettings, InvalidParameterError, NonFiniteError, Robot, ShapeError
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


# The ISMO takes a measured velocity into its model terms (test_ismo.py).
@pytest.mark.parametrize("name", ["smo", "super_twisting", "kalman"])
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
    "kalman": lambda: ismo.KalmanSettings(disturbance_noise=9.0),
}


@pytest.mark.parametrize("name", sorted(TUNING))
def test_robot_dt_and_gains_are_accepted_by_keyword(arm: Robot, name: str) -> None:
    cls = type(make_observer(name, arm, dt=1e-3))
    gains = TUNING[name]()
    obs = cls(robot=arm, dt=2e-3, gains=gains)
    assert obs.robot is arm and obs.dt == 2e-3
    if name != "momentum":  # K_O becomes a per-joint vector
        assert obs.gains == gains
    assert sorted(TUNING) == sorted(NAMES)  # every registered observer takes gains=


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
    assert f"{n}×3" in text and f"invalid samples: {int(np.count_nonzero(~res.valid))}" in text
    peak = np.abs(res.tau_ext).max(axis=0)
    assert f"{arm.joint_names[0]} {peak[0]:.3g}" in text
    assert "array(" not in text and len(text) < 300


def _faulty_stream(run: SimulationResult) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """300 samples with a spike, a short gap (integrated across) and a long one (reset)."""
    q, tau, t = run.q[:330].copy(), run.tau[:330].copy(), run.t[:330].copy()
    q[60, 0] += 0.05
    keep = np.ones(330, dtype=bool)
    keep[120:122] = False  # 3 ms: integrated across
    keep[200:228] = False  # 29 ms, still within max_gap: integrated across
    keep[250:310] = False  # 61 ms: a reset
    return q[keep], tau[keep], t[keep]


@pytest.mark.parametrize("name", NAMES)
def test_observe_then_command_equals_update(
    arm: Robot, quiet_run: SimulationResult, name: str
) -> None:
    """The closed-loop split gives the same numbers as update(), faults included."""
    q, tau, t = _faulty_stream(quiet_run)
    init = {"v0_hat": quiet_run.velocity[0] * 0.5}
    joined = make_observer(name, arm, dt=quiet_run.dt)
    split = make_observer(name, arm, dt=quiet_run.dt)
    joined.reset(q[0], t0=t[0], **init)
    split.reset(q[0], t0=t[0], **init)
    bits = []
    for k in range(len(q)):
        a = joined.update(q[k], tau[k], t=t[k])
        b = split.observe(q[k], t=t[k])
        faults = b.faults | split.command(tau[k])
        assert (a.k, a.t) == (b.k, b.t)
        np.testing.assert_array_equal(b.velocity, a.velocity)
        np.testing.assert_array_equal(b.tau_ext, a.tau_ext)
        np.testing.assert_array_equal(b.sliding, a.sliding)
        assert faults == a.faults
        bits.append(faults)
    seen = int(np.bitwise_or.reduce(bits))
    assert seen & int(ismo.Fault.GLITCH) and seen & int(ismo.Fault.GAP)
    assert seen & int(ismo.Fault.RESET)
    # And the batch path agrees with both.
    res = make_observer(name, arm, dt=quiet_run.dt).estimate(q, tau, t=t, **init)
    np.testing.assert_array_equal(res.faults, np.array(bits, dtype=np.uint8))
    np.testing.assert_array_equal(res.valid, res.faults == 0)


@pytest.mark.parametrize("name", NAMES)
def test_observe_and_command_alternate(arm: Robot, quiet_run: SimulationResult, name: str) -> None:
    obs = make_observer(name, arm, dt=quiet_run.dt)
    q, tau = quiet_run.q, quiet_run.tau
    with pytest.raises(ismo.ObserverStateError, match="reset"):
        obs.observe(q[0])
    obs.reset(q[0])
    with pytest.raises(ismo.ObserverStateError, match="observe"):
        obs.command(tau[0])
    obs.observe(q[0])
    with pytest.raises(ismo.ObserverStateError, match="command"):
        obs.observe(q[1])
    with pytest.raises(ismo.ObserverStateError, match="command"):
        obs.update(q[1], tau[1])
    assert obs.command(tau[0]) == 0
    assert obs.observe(q[1]).k == 1


@pytest.mark.parametrize("name", NAMES)
def test_divergence_reports_the_stream_index_after_a_reset(
    arm: Robot, quiet_run: SimulationResult, name: str
) -> None:
    """A timestamp gap resets the observer at sample 200; the error names the stream index."""
    n = 260
    q, tau = quiet_run.q[:n].copy(), quiet_run.tau[:n]
    t = quiet_run.t[:n].copy()
    t[200:] += 0.2  # a 200 ms gap before sample 200: the observer is re-initialised there
    faults = FaultSettings(check_units=False)
    options: dict = {}
    v = None
    if name == "momentum":
        # The momentum observer diverges when its residual is no longer finite.
        v = quiet_run.velocity[:n].copy()
        v[203] = 1e200
        first = 203
    else:
        # After the reset, move three times as fast: x̂2 re-converges past the threshold.
        q[200:] = q[200] + 3.0 * (q[200:] - q[200])
        free = make_observer(name, arm, dt=1e-3, faults=faults).estimate(q, tau, t=t)
        speed = np.linalg.norm(free.velocity, axis=1)
        threshold = 1.2 * speed[:200].max()
        first = int(np.argmax(speed >= threshold))
        options["divergence_threshold"] = threshold
    assert first > 200
    obs = make_observer(name, arm, dt=1e-3, faults=faults, **options)
    with np.errstate(over="ignore", invalid="ignore"):
        with pytest.raises(ismo.ObserverDivergedError, match=f"sample {first}") as info:
            obs.estimate(q, tau, t=t, v=v)
        assert info.value.step == first
        obs.reset(q[0], t0=t[0])
        with pytest.raises(ismo.ObserverDivergedError) as info:
            for k in range(n):
                obs.update(q[k], tau[k], t=t[k], **({} if v is None else {"v": v[k]}))
    assert info.value.step == first


@pytest.mark.parametrize("name", NAMES)
def test_estimate_reports_progress_and_the_numbers_do_not_change(
    arm: Robot, quiet_run: SimulationResult, name: str
) -> None:
    from ismo.observers.base import PROGRESS_EVERY

    seen: list[int] = []
    obs = make_observer(name, arm, dt=quiet_run.dt)
    res = obs.estimate(quiet_run.q, quiet_run.tau, progress=seen.append)
    n = len(quiet_run.t)
    assert seen == [*range(PROGRESS_EVERY, n, PROGRESS_EVERY), n]
    plain = make_observer(name, arm, dt=quiet_run.dt).estimate(quiet_run.q, quiet_run.tau)
    np.testing.assert_array_equal(res.tau_ext, plain.tau_ext)
    np.testing.assert_array_equal(res.faults, plain.faults)


@pytest.fixture(scope="module")
def pulse_run(arm: Robot) -> SimulationResult:
    """Section IV with the sine pulse at 0.5 s, 1.5 s at 1 kHz."""
    return paper_scenario("sin", duration=1.5, plant=arm, onsets=(0.5,)).run(substeps=4)


@pytest.mark.parametrize("name", NAMES)
def test_uneven_intervals_and_dropped_ticks_are_integrated_not_flagged(
    arm: Robot, pulse_run: SimulationResult, name: str
) -> None:
    # Every third sample dropped: intervals alternate 1 and 2 ticks (a logger that drops
    # ticks); each sample must be integrated over its own interval, without a flag.
    keep = np.arange(len(pulse_run.t)) % 3 != 2
    t, q, tau = pulse_run.t[keep], pulse_run.q[keep], pulse_run.tau[keep]
    truth = pulse_run.tau_ext[keep]
    # The dropped command is the one the plant held over the first tick of a 2-tick
    # interval; hold the kept command over both, as a logger that dropped it would.
    full = make_observer(name, arm, dt=1e-3).estimate(pulse_run.q, pulse_run.tau)
    res = make_observer(name, arm, dt=1e-3).estimate(q, tau, t=t)
    assert not np.any(res.faults & int(ismo.Fault.GAP))
    late = res.t >= 0.3
    assert res.valid[late].all()
    err = np.sqrt(np.mean((res.tau_ext[late] - truth[late]) ** 2))
    ref = np.sqrt(np.mean((full.tau_ext[full.t >= 0.3] - pulse_run.tau_ext[full.t >= 0.3]) ** 2))
    peak = float(np.abs(pulse_run.tau_ext).max())
    # Within a few per cent of the pulse, and of the order of the full-rate run's error
    # (the dropped commands are lost information, bounded by the command's change).
    assert err <= max(3.0 * ref, 0.03 * peak), (err, ref, peak)
    # Treating each interval as one tick (what a fixed-dt observer does) is far worse.
    naive = make_observer(name, arm, dt=1e-3).estimate(q, tau)
    bad = np.sqrt(np.mean((naive.tau_ext[late] - truth[late]) ** 2))
    assert bad > 3.0 * err, (bad, err)


@pytest.mark.parametrize("name", NAMES)
def test_an_interval_of_more_than_three_ticks_is_flagged_gap(
    arm: Robot, quiet_run: SimulationResult, name: str
) -> None:
    keep = np.ones(len(quiet_run.t), dtype=bool)
    keep[401:404] = False  # 4 ticks between samples 400 and 404
    keep[601:603] = False  # 3 ticks: integrated without a flag
    res = make_observer(name, arm, dt=1e-3).estimate(
        quiet_run.q[keep], quiet_run.tau[keep], t=quiet_run.t[keep]
    )
    gap = np.flatnonzero(res.faults & int(ismo.Fault.GAP))
    assert res.t[gap].tolist() == pytest.approx([0.404])
