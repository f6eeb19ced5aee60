"""Faults during a run: gaps, spikes, jumps, saturation, resets and divergence."""

from __future__ import annotations

import numpy as np
import pytest

import ismo
from ismo import Fault, FaultSettings, IntegralSlidingModeObserver, ISMOGains
from ismo.model.robot import JointLimits
from ismo.sim.scenarios import paper_scenario

BACKENDS = ["numpy", "auto"]  # "auto" is the compiled kernel when numba is installed


@pytest.fixture(scope="module")
def run() -> ismo.SimulationResult:
    return paper_scenario("sin", dt=1e-3, duration=3.0).run(substeps=4)


#: The tests of the other rules isolate them from the start-up rule (which flags the
#: first samples of a run RECOVERING); the start-up rule has its own tests below.
NO_STARTUP = FaultSettings(startup_tolerance=None)


def _obs(robot: ismo.Robot, backend: str = "auto", **kw: object) -> IntegralSlidingModeObserver:
    kw.setdefault("faults", NO_STARTUP)
    return IntegralSlidingModeObserver(robot, ISMOGains.paper(), 1e-3, backend=backend, **kw)


@pytest.mark.parametrize("backend", BACKENDS)
def test_short_gap_is_integrated_across(paper_arm, run, backend):
    keep = np.ones(len(run.t), dtype=bool)
    keep[1500:1506] = False  # six samples lost in the middle of the first pulse
    t, q, tau = run.t[keep], run.q[keep], run.tau[keep]
    res = _obs(paper_arm, backend).estimate(q, tau, t=t)
    np.testing.assert_array_equal(res.t, t)
    k = int(np.flatnonzero(t > 1.5)[0])
    assert res.faults[k] & Fault.GAP and not res.valid[k]
    # The recovery scales with the gap: as many RECOVERING samples as were missing.
    np.testing.assert_array_equal(res.faults[k + 1 : k + 7], Fault.RECOVERING)
    assert res.valid[k + 7 :].all() and res.valid[:k].all()
    # Across the gap the estimate stays near the truth (τ was held and q interpolated, so
    # it is off by a few percent, flagged), and is back within 5% once recovered.
    err = np.abs(res.tau_ext - run.tau_ext[keep])
    assert err[k:].max() < 0.1 * 18.0
    assert err[k + 7 :].max() < 0.05 * 18.0


@pytest.mark.parametrize("backend", BACKENDS)
def test_long_gap_resets(paper_arm, run, backend):
    keep = np.ones(len(run.t), dtype=bool)
    keep[1200:1400] = False  # 200 ms lost: longer than max_gap = 50 ms
    t, q, tau = run.t[keep], run.q[keep], run.tau[keep]
    res = _obs(paper_arm, backend).estimate(q, tau, t=t)
    k = int(np.flatnonzero(t >= 1.4)[0])
    assert res.faults[k] & Fault.RESET
    np.testing.assert_array_equal(res.velocity[k], np.zeros(3))  # re-initialised: x̂2 = 0
    late = t > 1.6
    assert res.valid[late].all()
    assert np.abs(res.tau_ext[late] - run.tau_ext[keep][late]).max() < 0.05 * 18.0


@pytest.mark.parametrize("backend", BACKENDS)
def test_position_spike_is_rejected(paper_arm, run, backend):
    clean = _obs(paper_arm, backend).estimate(run.q, run.tau)
    q = run.q.copy()
    q[1000, 0] += 0.2  # one bad encoder sample
    res = _obs(paper_arm, backend).estimate(q, run.tau)
    assert res.faults[1000] == Fault.GLITCH and not res.valid[1000]
    assert res.valid[np.arange(len(q)) != 1000].all()
    # One bad sample must not produce a contact-sized torque estimate.
    assert np.abs(res.tau_ext - clean.tau_ext).max() < 0.5
    unguarded = _obs(
        paper_arm, backend, faults=FaultSettings(glitch_threshold=None, startup_tolerance=None)
    )
    spiky = unguarded.estimate(q, run.tau)
    assert np.abs(spiky.tau_ext - clean.tau_ext).max() > 20.0  # what the check prevents


def test_spike_rejection_works_for_baselines(paper_arm, run):
    q = run.q.copy()
    q[1000, 1] -= 0.1
    obs = ismo.make_observer("momentum", paper_arm, dt=1e-3)
    clean = obs.estimate(run.q, run.tau)
    res = obs.estimate(q, run.tau)
    assert res.faults[1000] == Fault.GLITCH
    assert np.abs(res.tau_ext - clean.tau_ext).max() < 0.5


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("k", [0, 1])
def test_spike_in_the_first_two_samples_restarts(paper_arm, backend, k):
    # At rest with no torque, d_ext = 0. Samples 0 and 1 have no second difference to test;
    # a 0.2 rad spike there used to give |d̂| ≈ 2e3 N m flagged valid, then ≈ 2e4 N m.
    q = np.tile([0.25, 0.4, 0.1], (300, 1))
    q[k, 0] += 0.2
    res = _obs(paper_arm, backend).estimate(q, np.zeros_like(q))
    assert np.abs(res.tau_ext).max() < 0.5
    # Restarted from each newer sample until two agree: at 1 (and at 2 for a spike at 1).
    restarts = np.flatnonzero(res.faults & Fault.RESET)
    np.testing.assert_array_equal(restarts, [1] if k == 0 else [1, 2])
    assert not res.valid[1 : restarts[-1] + 50].any()  # flagged for recovery_time
    assert res.valid[restarts[-1] + 51 :].all()


@pytest.mark.parametrize("backend", BACKENDS)
def test_fast_start_is_not_restarted_forever(paper_arm, backend):
    # Joint 1 moves at 30 rad/s from the first sample, far beyond its 3 rad/s limit: the
    # first difference looks like a spike, but after glitch_max_samples restarts in a row
    # the motion is taken as real and the observer runs on.
    t = np.arange(200) * 1e-3
    q = np.tile([-2.5, 0.4, 0.1], (200, 1))
    q[:, 0] += 30.0 * t  # ends at 3.5 rad, inside the unit check's band around ±π
    res = _obs(paper_arm, backend).estimate(q, np.zeros_like(q))
    restarts = np.flatnonzero(res.faults & Fault.RESET)
    np.testing.assert_array_equal(restarts, [1, 2, 3])
    # Spinning at 30 rad/s without torque takes an external torque C(q, q̇)q̇ + G of
    # ‖M⁻¹·‖ ≈ 680 rad/s², far beyond what Table V balances (147 rad/s²): the only flag
    # left is OUT_OF_BOUNDS (the ISMO's; the estimate itself is right).
    other = res.faults[3 + 51 :] & ~np.uint8(Fault.OUT_OF_BOUNDS)
    assert not other.any()


def test_positions_in_degrees_are_refused(paper_arm, run):
    deg = np.rad2deg(run.q)  # joint 1 reaches 57 "rad", far outside [−π, π]
    obs = _obs(paper_arm)
    with pytest.raises(ismo.ImplausibleInputError, match="degrees"):
        obs.estimate(deg, run.tau)
    with pytest.raises(ismo.ImplausibleInputError, match="q0"):
        obs.reset(deg[-1])
    # The check can be turned off, for a model whose limits are known to be wrong.
    off = _obs(paper_arm, faults=FaultSettings(check_units=False, startup_tolerance=None))
    assert off.estimate(deg[:10], run.tau[:10]).tau_ext.shape == (10, 3)


@pytest.mark.parametrize("backend", BACKENDS)
def test_persistent_jump_is_taken_as_real(paper_arm, run, backend):
    q = run.q.copy()
    q[800:, 0] += 0.3  # the encoder was re-homed: joint 1 jumps for good
    res = _obs(paper_arm, backend).estimate(q, run.tau)
    assert np.all(res.faults[800:803] == Fault.GLITCH)
    assert res.faults[803] & Fault.RESET
    late = res.t > 1.0
    assert res.valid[late].all()
    # M does not depend on q1 for the planar arm, so the offset leaves the truth unchanged.
    assert np.abs(res.tau_ext[late] - run.tau_ext[late]).max() < 0.05 * 18.0


@pytest.mark.parametrize("backend", BACKENDS)
def test_torque_saturation_is_flagged(run, backend):
    base = ismo.Robot.paper_arm()
    lim = base.joint_limits
    low = JointLimits(lim.lower, lim.upper, lim.velocity, np.array([10.0, 10.0, 10.0]))
    robot = ismo.Robot(base.model, joint_limits=low, source="paper arm, 10 N m limits")
    res = _obs(robot, backend).estimate(run.q, run.tau)
    saturated = np.any(np.abs(run.tau) >= 10.0, axis=1)
    assert saturated.any() and not saturated.all()
    np.testing.assert_array_equal((res.faults & Fault.SATURATION) != 0, saturated)
    # A saturated sample is invalid, and so are the samples its effect lasts for (the
    # applied torque is unknown there): each sample right after one is RECOVERING.
    assert not res.valid[saturated].any()
    after = np.flatnonzero(saturated[:-1] & ~saturated[1:]) + 1
    assert (res.faults[after] & Fault.RECOVERING).all()
    # ... measured, not forever: the log has clean estimates again between saturations.
    assert res.valid.sum() > 0.2 * len(res.valid)


@pytest.mark.parametrize("backend", BACKENDS)
def test_streaming_equals_batch_with_faults(paper_arm, run, backend):
    keep = np.ones(len(run.t), dtype=bool)
    keep[600:610] = False
    t, q, tau = run.t[keep], run.q[keep].copy(), run.tau[keep]
    q[900, 2] += 0.5
    obs = _obs(paper_arm, backend)
    res = obs.estimate(q, tau, t=t)
    obs.reset(q[0], t0=t[0])
    for k in range(len(t)):
        step = obs.update(q[k], tau[k], t=t[k])
        assert step.faults == res.faults[k] and step.valid == res.valid[k]
        np.testing.assert_array_equal(step.tau_ext, res.tau_ext[k])
        np.testing.assert_array_equal(step.velocity, res.velocity[k])
    assert len(np.unique(res.faults)) >= 3  # the run really exercised the fault paths


def test_backends_agree_on_faults(paper_arm, run):
    pytest.importorskip("numba", reason="the compiled backend needs numba (ismo[fast])")
    q = run.q.copy()
    q[700, 1] += 0.05
    q[1500:, 0] -= 0.2
    a = _obs(paper_arm, "numpy").estimate(q, run.tau)
    b = _obs(paper_arm, "numba").estimate(q, run.tau)
    np.testing.assert_array_equal(a.faults, b.faults)
    np.testing.assert_allclose(b.tau_ext, a.tau_ext, atol=1e-8)


@pytest.mark.parametrize("backend", BACKENDS)
def test_reset_in_the_middle_of_a_stream(paper_arm, run, backend):
    obs = _obs(paper_arm, backend)
    obs.reset(run.q[0])
    for k in range(1000):
        obs.update(run.q[k], run.tau[k])
    obs.reset(run.q[1000])
    steps = [obs.update(run.q[k], run.tau[k]) for k in range(1000, 1300)]
    fresh = _obs(paper_arm, backend).estimate(run.q[1000:1300], run.tau[1000:1300])
    for j, st in enumerate(steps):
        assert st.k == j
        np.testing.assert_array_equal(st.tau_ext, fresh.tau_ext[j])


def test_divergence_is_raised_and_reset_recovers(paper_arm, run):
    obs = IntegralSlidingModeObserver(
        paper_arm, ISMOGains.paper(), dt=2e-2, discretization="euler", divergence_threshold=1e3
    )
    q, tau = run.q[::20], run.tau[::20]
    obs.reset(np.zeros(3))
    with pytest.raises(ismo.ObserverDivergedError) as info:
        for k in range(len(q)):
            obs.update(q[k], tau[k])
    assert "divergence_threshold" in str(info.value)
    with pytest.raises(ismo.ObserverStateError, match="reset"):
        obs.update(q[0], tau[0])
    # A good observer recovers after reset() and matches a fresh one.
    good = _obs(paper_arm)
    good.reset(run.q[0])
    good.update(run.q[0], run.tau[0])
    good._set_row(ismo.observers.step.ROWS.index("x2"), np.nan)  # corrupt the state
    with pytest.raises(ismo.ObserverDivergedError):
        good.update(run.q[1], run.tau[1])
    good.reset(run.q[0])
    steps = [good.update(run.q[k], run.tau[k]).tau_ext for k in range(50)]
    np.testing.assert_array_equal(
        np.array(steps), _obs(paper_arm).estimate(run.q[:50], run.tau[:50]).tau_ext
    )


def test_timestamps_must_increase(paper_arm, run):
    t = run.t[:100].copy()
    t[40] = t[39]
    with pytest.raises(ismo.InvalidParameterError, match=r"t\[40\]"):
        _obs(paper_arm).estimate(run.q[:100], run.tau[:100], t=t)
    obs = _obs(paper_arm)
    obs.reset(run.q[0])
    obs.update(run.q[0], run.tau[0], t=0.0)
    with pytest.raises(ismo.InvalidParameterError, match="increase"):
        obs.update(run.q[1], run.tau[1], t=-1e-3)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"max_gap": 0.0},
        {"recovery_time": -1.0},
        {"glitch_threshold": 0.0},
        {"glitch_max_samples": 1.5},
        {"check_units": "yes"},
        {"flag_saturation": 1},
    ],
)
def test_fault_settings_are_validated(kwargs):
    with pytest.raises(ismo.InvalidParameterError):
        FaultSettings(**kwargs)


@pytest.mark.parametrize("backend", BACKENDS)
def test_wrapped_continuous_joint_is_unwrapped(backend):
    # A continuous joint logged in (−π, π], as Pinocchio itself returns angles, spinning at
    # ~3 rad/s: each wrap used to be taken for a 2π jump (GLITCH, then RESET, |d̂| ≈ 6 N m).
    robot = ismo.Robot.from_example_robot_data("double_pendulum_continuous")
    dt, n = 1e-3, 3000
    t = np.arange(n) * dt
    q = np.c_[1.0 + 3.0 * t + 0.2 * np.sin(2 * t), 0.3 * np.sin(3 * t)]
    v = np.c_[3.0 + 0.4 * np.cos(2 * t), 0.9 * np.cos(3 * t)]
    a = np.c_[-0.8 * np.sin(2 * t), -2.7 * np.sin(3 * t)]
    tau = np.array([robot.inverse_dynamics(q[k], v[k], a[k]) for k in range(n)])
    wrapped = np.arctan2(np.sin(q), np.cos(q))
    assert np.abs(np.diff(wrapped[:, 0])).max() > 6.0  # it does wrap
    obs = _obs(robot, backend)
    plain = obs.estimate(q, tau)
    res = obs.estimate(wrapped, tau)
    assert res.valid.all()
    np.testing.assert_allclose(res.tau_ext, plain.tau_ext, atol=1e-9)
    # Streaming unwraps against the last sample, with the same numbers.
    obs.reset(wrapped[0])
    steps = np.array([obs.update(wrapped[k], tau[k]).tau_ext for k in range(n)])
    np.testing.assert_allclose(steps, res.tau_ext, atol=1e-9)


# -- the start-up rule (FaultSettings.startup_tolerance) -----------------------------------
START_OBSERVERS = ["ismo", "momentum", "smo", "super_twisting", "kalman"]


def _started(name: str, robot: ismo.Robot, **faults: object) -> ismo.Observer:
    kw: dict[str, object] = {"gains": ISMOGains.paper()} if name == "ismo" else {}
    return ismo.make_observer(name, robot, dt=1e-3, faults=FaultSettings(**faults), **kw)


@pytest.mark.parametrize("name", START_OBSERVERS)
def test_start_on_a_moving_arm_is_recovering_until_the_transient_is_below_tolerance(
    paper_arm, run, name
):
    """The paper run starts at |q̇| = 0.88 rad/s with x̂2(0) = 0: a transient of 10²–10³ N m."""
    tol = 1e-2
    res = _started(name, paper_arm, startup_tolerance=tol).estimate(run.q[:1000], run.tau[:1000])
    err = np.linalg.norm(res.tau_ext - run.tau_ext[:1000], axis=1)
    flagged = np.flatnonzero(res.faults)
    n = flagged.size
    assert n > 10
    np.testing.assert_array_equal(flagged, np.arange(n))  # one window from sample 0
    assert (res.faults[:n] == Fault.RECOVERING).all()
    assert err[:n].max() > 50.0  # the window covers a real transient
    # After the window the transient is below the tolerance, above the observer's own
    # steady error (its largest value from 0.25 s to the first pulse at 0.5 s).
    assert n < 250
    assert err[n:250].max() <= tol + err[250:495].max()
    # Streaming gives the same flags as the batch run.
    obs = _started(name, paper_arm, startup_tolerance=tol)
    obs.reset(run.q[0])
    bits = [obs.update(run.q[k], run.tau[k]).faults for k in range(n + 5)]
    np.testing.assert_array_equal(bits, res.faults[: n + 5])


def test_a_looser_tolerance_ends_the_window_earlier_and_none_turns_it_off(paper_arm, run):
    q, tau = run.q[:600], run.tau[:600]
    counts = [
        int(
            np.count_nonzero(
                _started("ismo", paper_arm, startup_tolerance=t).estimate(q, tau).faults
            )
        )
        for t in (1e-3, 1e-2, 1.0)
    ]
    assert counts[0] > counts[1] > counts[2] > 0
    off = _started("ismo", paper_arm, startup_tolerance=None).estimate(q, tau)
    assert not off.faults.any()


def test_a_start_at_rest_is_flagged_briefly(paper_arm):
    """No initial velocity error: no transient, so only the first samples are flagged."""
    q0 = np.array([0.25, 0.4, 0.1])
    q = np.tile(q0, (300, 1))
    tau = np.tile(paper_arm.gravity(q0), (300, 1))
    res = _started("ismo", paper_arm).estimate(q, tau)
    assert 0 < np.count_nonzero(res.faults) <= 2  # docs/reliability.md: "one or two samples"


def test_detector_fed_valid_samples_does_not_fire_on_the_start_up(paper_arm, run):
    """Thresholds from the quiet part of a contact-free run; started on the moving arm."""
    res = _started("ismo", paper_arm).estimate(run.q[:480], run.tau[:480])  # pulse at 0.5 s
    quiet = res.tau_ext[200:480]
    detector = ismo.ContactDetector.from_contact_free_run(quiet, 1e-3, k=5.0, floor=0.02)
    t, est = res.t[:480], res.tau_ext[:480]
    assert detector.detect(t, est).intervals  # without the flags the transient fires
    assert not detector.detect(t, est, valid=res.valid[:480]).intervals


def test_a_reset_after_a_long_gap_is_recovering_until_converged(paper_arm, run):
    keep = np.ones(495, dtype=bool)  # before the first pulse at 0.5 s
    keep[100:200] = False  # 100 ms: longer than max_gap, so a RESET on the moving arm
    t, q, tau = run.t[:495][keep], run.q[:495][keep], run.tau[:495][keep]
    res = _started("ismo", paper_arm).estimate(q, tau, t=t)
    k = 100  # the first sample after the gap
    assert res.faults[k] & Fault.RESET
    after = res.faults[k + 1 :]
    n = int(np.argmax(after == 0))
    assert (after[:n] == Fault.RECOVERING).all()
    assert n * 1e-3 >= FaultSettings().recovery_time  # at least recovery_time
    assert not after[n:].any()
    err = np.linalg.norm(res.tau_ext - run.tau_ext[:495][keep], axis=1)
    assert err[k : k + n].max() > 50.0  # the restart had a transient
    # Left after the window: below the tolerance above a clean run's error there.
    clean = _started("ismo", paper_arm, startup_tolerance=None).estimate(run.q[:495], run.tau[:495])
    floor = np.linalg.norm(clean.tau_ext - run.tau_ext[:495], axis=1)[300:].max()
    assert err[k + 1 + n :].max() <= 1e-2 + floor


def test_startup_tolerance_is_validated():
    for bad in (0.0, -1.0, float("nan"), True):
        with pytest.raises(ismo.InvalidParameterError, match="startup_tolerance"):
            FaultSettings(startup_tolerance=bad)


def test_detector_refuses_fault_bits_for_valid(paper_arm):
    det = ismo.ContactDetector(ismo.DetectorSettings(thresholds=np.ones(3)), 1e-3)
    with pytest.raises(ismo.InvalidParameterError, match="faults == 0"):
        det.detect(np.arange(4) * 1e-3, np.zeros((4, 3)), valid=np.zeros(4, dtype=np.uint8))
    with pytest.raises(ismo.ShapeError, match="valid"):
        det.detect(np.arange(4) * 1e-3, np.zeros((4, 3)), valid=np.ones(3, dtype=bool))
