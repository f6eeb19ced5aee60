"""Tests of the single ISMO sample update and input screen (ismo.observers.step)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import ismo
from ismo import FaultSettings, IntegralSlidingModeObserver, ISMOGains, ISMOSettings
from ismo.observers import step
from ismo.sim.scenarios import paper_scenario

PAPER_X0 = {"q0_hat": np.zeros(3), "v0_hat": np.zeros(3)}
N = 1500


@pytest.fixture(scope="module")
def run() -> ismo.SimulationResult:
    return paper_scenario("sin", dt=1e-3, duration=1.5).run(substeps=4)


def _faulty(run: ismo.SimulationResult) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """q, τ, t with a spike, a persistent jump, a short and a long gap, and saturation."""
    q, tau, t = run.q[:N].copy(), run.tau[:N].copy(), run.t[:N].copy()
    q[300, 1] += 0.05  # an isolated spike
    q[900:, 0] -= 0.2  # a real jump: re-initialised after glitch_max_samples
    keep = np.ones(N, dtype=bool)
    keep[500:503] = False  # a 4 ms gap, integrated across
    keep[1100:1180] = False  # an 81 ms gap, reset
    tau[700:720, 2] = 1e3  # saturation (effort limits below)
    return q[keep], tau[keep], t[keep]


# Every branch of the sample update: scalar and per-joint Γ2, both extractions, the three
# filters, substeps, both discretisations.
BRANCHES = {
    "default": {},
    "per-joint Γ2": {"gains": "per_joint"},
    "u2 extraction": {"extraction": "u2"},
    "first order": {"extraction_filter": "first_order"},
    "butterworth": {"extraction_filter": "butterworth"},
    "no feedback": {"disturbance_feedback": False},
    "output low-pass": {"output_filter_time_constant": 5e-3},
    "substeps": {"substeps": 3},
    "euler": {"discretization": "euler", "extraction_filter": "first_order"},
    "euler u2": {"discretization": "euler", "extraction": "u2"},
}


def _observer(robot: ismo.Robot, backend: str, options: dict) -> IntegralSlidingModeObserver:
    options = dict(options)
    gains = ISMOGains.paper()
    if options.pop("gains", None) == "per_joint":
        gains = ISMOGains(**{**gains.__dict__, "gamma2": (150.0, 175.0, 200.0)})
    return IntegralSlidingModeObserver(robot, gains, 1e-3, backend=backend, **options)


def _limited(robot: ismo.Robot) -> ismo.Robot:
    lim = robot.joint_limits
    effort = np.array([1e4, 1e4, 500.0])
    return ismo.Robot(
        robot.model,
        joint_limits=ismo.JointLimits(lim.lower, lim.upper, lim.velocity, effort),
        check_inertia=False,
    )


@pytest.mark.parametrize("faults", [False, True], ids=["clean", "faults"])
@pytest.mark.parametrize("branch", list(BRANCHES))
def test_numba_and_numpy_backends_are_bit_identical(paper_arm, run, branch, faults):
    pytest.importorskip("numba", reason="the compiled backend needs numba (ismo[fast])")
    robot = _limited(paper_arm) if faults else paper_arm
    if faults:
        q, tau, t = _faulty(run)
    else:
        q, tau, t = run.q[:N], run.tau[:N], None
    out = {}
    for backend in ("numpy", "numba"):
        obs = _observer(robot, backend, BRANCHES[branch])
        assert obs.backend == backend
        out[backend] = obs.estimate(q, tau, t=t, **PAPER_X0)
    for field in ("velocity", "tau_ext", "sliding", "faults"):
        np.testing.assert_array_equal(
            getattr(out["numba"], field), getattr(out["numpy"], field), err_msg=field
        )
    if faults:  # the run really went through every fault path
        bits = np.bitwise_or.reduce(out["numpy"].faults)
        assert bits == int(
            ismo.Fault.GAP
            | ismo.Fault.RESET
            | ismo.Fault.GLITCH
            | ismo.Fault.SATURATION
            | ismo.Fault.RECOVERING
            # The 1 kN m command the plant never got is, to the observer, a disturbance
            # far outside its design set for 20 ms.
            | ismo.Fault.OUT_OF_BOUNDS
        )
    assert np.abs(out["numpy"].tau_ext).max() > 1.0  # a real estimate, not zeros


def test_each_branch_changes_the_numbers(paper_arm, run):
    """The branches are really taken: each option gives different estimates."""
    ref = _observer(paper_arm, "numpy", {}).estimate(run.q[:N], run.tau[:N], **PAPER_X0)
    for branch, options in BRANCHES.items():
        if branch == "default":
            continue
        res = _observer(paper_arm, "numpy", options).estimate(run.q[:N], run.tau[:N], **PAPER_X0)
        assert not np.array_equal(res.tau_ext, ref.tau_ext), branch


def test_python_backend_runs_the_step_source(paper_arm):
    obs = IntegralSlidingModeObserver(paper_arm, ISMOGains.paper(), 1e-3, backend="numpy")
    assert obs._sample is step.ismo_sample
    if step.have_numba():
        fast = IntegralSlidingModeObserver(paper_arm, ISMOGains.paper(), 1e-3, backend="numba")
        compiled = fast._sample
        assert compiled is step.compiled()["ismo_sample"]
        assert compiled.py_func.__code__ is step.ismo_sample.__code__


def _screen(q_in, history=2.0, threshold=0.01):
    q_out = [9.0, 9.0]
    faults = step.screen(list(q_in), [1.0, 2.0], [0.9, 1.9], history, threshold, q_out)
    return faults, q_out


def test_screen_passes_a_clean_sample():
    assert _screen([1.1, 2.1]) == (0, [1.1, 2.1])


def test_screen_replaces_a_spike_by_the_extrapolation():
    faults, q = _screen([1.5, 2.1])
    assert faults == step.GLITCH
    assert q == [2.0 * 1.0 - 0.9, 2.0 * 2.0 - 1.9]
    # Without two samples of history there is no second difference to test.
    assert _screen([1.5, 2.1], history=1.0) == (0, [1.5, 2.1])
    assert _screen([1.5, 2.1], threshold=math.inf) == (0, [1.5, 2.1])


def test_saturation_is_flagged_only_with_a_limit():
    inv = [0.1, 0.0]
    assert step.saturation([10.0, 0.0], inv) == step.SATURATION
    assert step.saturation([-10.0, 0.0], inv) == step.SATURATION
    assert step.saturation([9.99, 0.0], inv) == 0
    assert step.saturation([0.0, 1e9], inv) == 0  # joint 2 has no limit


def test_compiled_screen_and_saturation_agree_with_python():
    pytest.importorskip("numba", reason="the compiled backend needs numba (ismo[fast])")
    fast = step.compiled()
    rng = np.random.default_rng(1)
    for _ in range(50):
        q = rng.normal(size=3) * 0.01
        p1, p2 = rng.normal(size=3) * 0.01, rng.normal(size=3) * 0.01
        out_a, out_b = np.zeros(3), np.zeros(3)
        a = step.screen(q, p1, p2, 2.0, 0.02, out_a)
        b = fast["screen"](q, p1, p2, 2.0, 0.02, out_b)
        assert a == b
        np.testing.assert_array_equal(out_a, out_b)
        tau, inv = rng.normal(size=3) * 10, np.abs(rng.normal(size=3)) * 0.1
        assert step.saturation(tau, inv) == fast["saturation"](tau, inv)


def test_base_screen_is_the_step_screen(paper_arm, run):
    """SMO and the others screen with the same rules: a spike is replaced identically."""
    q = run.q[:200].copy()
    q[100, 0] += 0.05
    smo = ismo.make_observer(
        "smo", paper_arm, dt=1e-3, faults=FaultSettings(startup_tolerance=None)
    )
    res = smo.estimate(q, run.tau[:200])
    assert res.faults[100] & int(ismo.Fault.GLITCH)
    assert not np.any(res.faults[:100])


def test_settings_are_frozen_validated_and_keywords_override(paper_arm):
    s = ISMOSettings(filter_time_constant=5e-3, extraction="u2")
    with pytest.raises(AttributeError):
        s.extraction = "injection"  # type: ignore[misc]
    obs = IntegralSlidingModeObserver(paper_arm, ISMOGains.paper(), 1e-3, settings=s)
    assert obs.settings == s and obs.filter_time_constant == 5e-3 and obs.extraction == "u2"
    obs = IntegralSlidingModeObserver(
        paper_arm, ISMOGains.paper(), 1e-3, settings=s, extraction="injection"
    )
    assert obs.settings == ISMOSettings(filter_time_constant=5e-3)
    for field, value in (
        ("filter_time_constant", 0.0),
        ("discretization", "rk4"),
        ("extraction", "u1"),
        ("extraction_filter", "cheby"),
        ("backend", "cuda"),
        ("substeps", 0),
        ("divergence_threshold", -1.0),
    ):
        with pytest.raises(ismo.InvalidParameterError, match=field):
            ISMOSettings(**{field: value})
    with pytest.raises(ismo.InvalidParameterError, match="settings"):
        IntegralSlidingModeObserver(paper_arm, ISMOGains.paper(), 1e-3, settings={})


def test_faults_settings_reach_the_step(paper_arm, run):
    q = run.q[:200].copy()
    q[100, 0] += 0.05
    obs = IntegralSlidingModeObserver(
        paper_arm,
        ISMOGains.paper(),
        1e-3,
        faults=FaultSettings(glitch_threshold=None, startup_tolerance=None),
    )
    assert not np.any(obs.estimate(q, run.tau[:200]).faults)


def test_fault_bits_of_the_step_are_the_fault_flags() -> None:
    assert step.GLITCH == ismo.Fault.GLITCH
    assert step.SATURATION == ismo.Fault.SATURATION
    assert step.OUT_OF_BOUNDS == ismo.Fault.OUT_OF_BOUNDS


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_saturation_and_finite_flag_every_non_finite_entry(backend: str) -> None:
    if backend == "numba":
        pytest.importorskip("numba")
    fns = step.compiled() if backend == "numba" else vars(step)
    inv = np.array([0.0, 0.1, 0.5])
    assert fns["saturation"](np.array([100.0, 1.0, 1.0]), inv) == 0  # joint 0 has no limit
    assert fns["saturation"](np.array([0.0, 10.0, 0.0]), inv) == step.SATURATION
    for bad in (math.nan, math.inf, -math.inf):
        for i in range(3):
            tau = np.array([1.0, 12.0, 0.0])  # saturated too: NOT_FINITE wins
            tau[i] = bad
            assert fns["saturation"](tau, inv) == step.NOT_FINITE
            assert fns["finite"](tau) is False
    assert fns["finite"](np.array([1e308, -1e308, 0.0])) is True


def test_output_low_pass_in_the_step_is_exact_for_a_held_input() -> None:
    """step.output: d̂_o ← a·d̂_o + (1 − a)·d̂ with a = exp(−dt/τ_o), computed by hand."""
    robot = ismo.Robot.paper_arm()
    tau_o = 5e-3
    obs = IntegralSlidingModeObserver(
        robot, ISMOGains.paper(), 1e-3, output_filter_time_constant=tau_o, backend="numpy"
    )
    ref = IntegralSlidingModeObserver(robot, ISMOGains.paper(), 1e-3, backend="numpy")
    rng = np.random.default_rng(3)
    q = np.cumsum(rng.normal(scale=1e-4, size=(200, 3)), axis=0)
    tau = rng.normal(scale=1.0, size=(200, 3))
    a = math.exp(-1e-3 / tau_o)
    obs.reset(q[0])
    ref.reset(q[0])
    d_o = np.zeros(3)
    for k in range(200):
        got = obs.update(q[k], tau[k])
        raw = ref.update(q[k], tau[k])
        # d̂_ext = M̂(q) d̂, linear in d̂: the filtered output is M̂(q)·(filtered d̂).
        d_raw = np.linalg.solve(robot.mass_matrix(q[k]), raw.tau_ext)
        d_o = a * d_o + (1.0 - a) * d_raw
        np.testing.assert_allclose(got.tau_ext, robot.mass_matrix(q[k]) @ d_o, atol=1e-9)


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_a_non_finite_q_in_the_steady_stream_is_refused_and_changes_nothing(
    paper_arm, run, backend
):
    """The step tests q_k itself before it changes any state (no second test outside)."""
    if backend == "numba":
        pytest.importorskip("numba")
    a = _observer(paper_arm, backend, {})
    b = _observer(paper_arm, backend, {})
    a.reset(run.q[0])
    b.reset(run.q[0])
    for k in range(50):
        a.update(run.q[k], run.tau[k])
        b.update(run.q[k], run.tau[k])
    for bad in (math.nan, math.inf):
        q = run.q[50].copy()
        q[1] = bad
        with pytest.raises(ismo.NonFiniteError, match="sample 50") as info:
            a.update(q, run.tau[50])
        assert info.value.index == (50, 1)
    for k in range(50, 120):
        ra, rb = a.update(run.q[k], run.tau[k]), b.update(run.q[k], run.tau[k])
        np.testing.assert_array_equal(ra.tau_ext, rb.tau_ext)
        assert ra.faults == rb.faults
