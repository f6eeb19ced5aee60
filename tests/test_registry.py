"""make_observer and available_observers: names, classes, options and their errors.

The registry checks shared with the observers (every registered name listed, the message of an
unknown name, an unknown option such as ``bogus``, a bad dt, the ISMO's paper gains)
live in test_observers_common.py.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from ismo import (
    FaultSettings,
    IntegralSlidingModeObserver,
    InvalidParameterError,
    ISMOGains,
    ObserverStateError,
    Robot,
)
from ismo.errors import UnknownObserverError
from ismo.observers.differentiation import DifferentiatorSettings
from ismo.observers.kalman import KalmanObserver, KalmanSettings
from ismo.observers.momentum import MomentumObserver
from ismo.observers.registry import available_observers, make_observer
from ismo.observers.smo import SlidingModeObserver, SMOGains
from ismo.observers.super_twisting import SuperTwistingGains, SuperTwistingObserver
from ismo.sim.scenarios import paper_scenario
from ismo.sim.simulation import SimulationResult

CLASSES = {
    "ismo": IntegralSlidingModeObserver,
    "momentum": MomentumObserver,
    "smo": SlidingModeObserver,
    "super_twisting": SuperTwistingObserver,
    "kalman": KalmanObserver,
}


@pytest.fixture(scope="module")
def run_2ms(paper_arm: Robot) -> SimulationResult:
    """0.3 s of Section IV at 500 Hz with a square pulse from 0.1 s."""
    return paper_scenario("square", dt=2e-3, duration=0.3, plant=paper_arm, onsets=(0.1,)).run(
        substeps=4
    )


@pytest.mark.parametrize("name", sorted(CLASSES))
def test_each_name_builds_a_new_unreset_observer_of_its_class(paper_arm: Robot, name: str) -> None:
    obs = make_observer(name, paper_arm, dt=2e-3)
    assert type(obs) is CLASSES[name]
    assert obs.dt == 2e-3
    assert obs.robot is paper_arm
    assert make_observer(name, paper_arm, dt=2e-3) is not obs
    with pytest.raises(ObserverStateError, match="reset"):
        obs.update(np.zeros(3), np.zeros(3))


def test_available_observers_is_the_sorted_tuple_of_class_names() -> None:
    names = available_observers()
    assert isinstance(names, tuple)
    assert names == tuple(sorted(cls.name for cls in CLASSES.values()))
    assert list(names) == sorted(names)


FAULTS = FaultSettings(max_gap=0.1, glitch_threshold=None)

#: name -> (options of make_observer, the same observer built by its constructor).
OPTIONS: dict[str, tuple[dict[str, Any], Any]] = {
    "ismo": (
        {
            "gains": ISMOGains.paper().replace(rho_s=300.0),
            "filter_time_constant": 4e-3,
            "extraction_filter": "first_order",
        },
        lambda robot, dt: IntegralSlidingModeObserver(
            robot,
            ISMOGains.paper().replace(rho_s=300.0),
            dt,
            filter_time_constant=4e-3,
            extraction_filter="first_order",
            faults=FAULTS,
        ),
    ),
    "momentum": (
        {"gains": 50.0, "differentiator": DifferentiatorSettings(time_constant=3e-3)},
        lambda robot, dt: MomentumObserver(
            robot,
            dt,
            gains=50.0,
            differentiator=DifferentiatorSettings(time_constant=3e-3),
            faults=FAULTS,
        ),
    ),
    "smo": (
        {"gains": SMOGains(rho=100.0, gamma2=120.0), "filter_time_constant": 4e-3},
        lambda robot, dt: SlidingModeObserver(
            robot,
            dt,
            gains=SMOGains(rho=100.0, gamma2=120.0),
            filter_time_constant=4e-3,
            faults=FAULTS,
        ),
    ),
    "super_twisting": (
        {"gains": SuperTwistingGains(alpha=500.0, lam=30.0), "filter_time_constant": 4e-3},
        lambda robot, dt: SuperTwistingObserver(
            robot,
            dt,
            gains=SuperTwistingGains(alpha=500.0, lam=30.0),
            filter_time_constant=4e-3,
            faults=FAULTS,
        ),
    ),
    "kalman": (
        {"settings": KalmanSettings(disturbance_noise=50.0)},
        lambda robot, dt: KalmanObserver(
            robot, dt, settings=KalmanSettings(disturbance_noise=50.0), faults=FAULTS
        ),
    ),
}


@pytest.mark.parametrize("name", sorted(OPTIONS))
def test_options_are_passed_to_the_constructor(
    paper_arm: Robot, run_2ms: SimulationResult, name: str
) -> None:
    options, direct = OPTIONS[name]
    dt = run_2ms.dt
    obs = make_observer(name, paper_arm, dt=dt, faults=FAULTS, **options)
    assert obs.dt == dt and obs.fault_settings is FAULTS
    for key, value in options.items():
        got = getattr(obs, key)
        if isinstance(got, np.ndarray):
            np.testing.assert_array_equal(got, value)
        else:
            assert got == value, key
    q, tau = run_2ms.q, run_2ms.tau
    res = obs.estimate(q, tau)
    ref = direct(paper_arm, dt).estimate(q, tau)
    np.testing.assert_array_equal(res.tau_ext, ref.tau_ext)
    np.testing.assert_array_equal(res.velocity, ref.velocity)
    # ... and the options matter: the defaults give other numbers.
    default = make_observer(name, paper_arm, dt=dt).estimate(q, tau)
    assert np.abs(default.tau_ext - res.tau_ext).max() > 1e-3


def test_ismo_gains_none_means_the_paper_gains(paper_arm: Robot) -> None:
    assert make_observer("ismo", paper_arm, dt=1e-3, gains=None).gains == ISMOGains.paper()


@pytest.mark.parametrize("name", ["ISMO", "smo ", "", "luenberger", None, 3, ["ismo"]])
def test_unknown_names_raise_unknown_observer_error(paper_arm: Robot, name: object) -> None:
    with pytest.raises(UnknownObserverError) as info:
        make_observer(name, paper_arm)  # type: ignore[arg-type]
    assert info.value.observer == str(name)
    assert info.value.valid == available_observers()
    assert "available_observers()" in str(info.value)


@pytest.mark.parametrize(
    "name, option",
    [
        ("smo", "gain"),  # the momentum observer's
        ("super_twisting", "extraction_filter"),  # the ISMO's
        ("momentum", "extraction"),  # the ISMO's
        ("momentum", "divergence_threshold"),
        ("ismo", "differentiator"),  # the momentum observer's
        ("ismo", "v0_hat"),  # an initial state belongs to reset()/estimate()
        ("super_twisting", "q0_hat"),
    ],
)
def test_options_of_other_observers_are_a_clear_ismo_error(
    paper_arm: Robot, name: str, option: str
) -> None:
    with pytest.raises(InvalidParameterError) as info:
        make_observer(name, paper_arm, dt=1e-3, **{option: 1.0})
    message = str(info.value)
    assert repr(option) in message
    assert f"make_observer({name!r}" in message
    assert f"help({CLASSES[name].__name__})" in message
    assert not isinstance(info.value, TypeError)
    assert isinstance(info.value.__cause__, TypeError)


@pytest.mark.parametrize("option", ["self", "name"])
@pytest.mark.parametrize("name", sorted(CLASSES))
def test_reserved_argument_names_as_options_are_a_clear_ismo_error(
    paper_arm: Robot, name: str, option: str
) -> None:
    with pytest.raises(InvalidParameterError, match=repr(option)):
        make_observer(name, paper_arm, dt=1e-3, **{option: 1.0})


@pytest.mark.parametrize("name", sorted(CLASSES))
def test_without_dt_it_raises_instead_of_assuming_1_ms(paper_arm: Robot, name: str) -> None:
    with pytest.raises(InvalidParameterError, match=r"needs dt.*no longer assumes 1 ms"):
        make_observer(name, paper_arm)


def test_a_misspelled_option_gets_its_close_match_and_the_valid_list(paper_arm: Robot) -> None:
    with pytest.raises(InvalidParameterError) as info:
        make_observer("ismo", paper_arm, dt=1e-3, filter_tau=2e-3)
    msg = str(info.value)
    assert "'filter_tau' (did you mean 'filter_time_constant'?)" in msg
    assert "Valid options: dt, gains, filter_time_constant" in msg
