"""Shared fixtures: robots are loaded once per session; randomness is seeded."""

from __future__ import annotations

import numpy as np
import pytest

from ismo import Robot

PANDA_FINGERS = ("panda_finger_joint1", "panda_finger_joint2")

# Table IV of the paper.
ALPHA = (1.0425, 0.4398, 0.1788)
BETA = (0.0405, 0.1742, 0.0281)


#: Configurations sampled by the default gain design in tests (the library's: 4096).
TEST_GAIN_SAMPLES = 64


@pytest.fixture(scope="session", autouse=True)
def _default_gain_cache(tmp_path_factory: pytest.TempPathFactory) -> object:
    """Default gains (``ismo estimate`` without ``--gains``) are cached in a temporary dir,
    never in the user's home, and designed from few samples to keep the suite fast."""
    import ismo.design.defaults as defaults

    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("ISMO_CACHE_DIR", str(tmp_path_factory.mktemp("ismo-cache")))
        mp.setattr(defaults, "DEFAULT_GAIN_SAMPLES", TEST_GAIN_SAMPLES)
        yield


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)


@pytest.fixture(scope="session")
def paper_arm() -> Robot:
    return Robot.paper_arm()


@pytest.fixture(scope="session")
def panda() -> Robot:
    return Robot.from_example_robot_data("panda", locked_joints=PANDA_FINGERS)


@pytest.fixture(scope="session")
def bare(panda: Robot) -> Robot:
    """The Panda arm without its hand (panda_hand removed with the fingers)."""
    return panda.without_subtree("panda_hand")


@pytest.fixture(scope="session")
def panda_run(bare: Robot) -> object:
    """0.6 s of the bare Panda arm under PD + gravity control with a push (_franka_logs)."""
    from _franka_logs import bare_panda_run

    return bare_panda_run(bare)


@pytest.fixture(scope="session", params=["paper_arm", "panda"])
def any_robot(request: pytest.FixtureRequest) -> Robot:
    return request.getfixturevalue(request.param)


def random_state(robot: Robot, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A random configuration inside the position limits and a random velocity."""
    lower, upper = robot.position_limits
    lo = np.where(np.isfinite(lower), lower, -np.pi)
    hi = np.where(np.isfinite(upper), upper, np.pi)
    q = rng.uniform(lo, hi)
    v = rng.uniform(-2.0, 2.0, robot.nv)
    return q, v


def _hypothesis_home_outside_checkout() -> None:
    """Keep hypothesis' cache (constants, unicode tables) out of the source tree."""
    try:
        from hypothesis import configuration
    except ImportError:
        return
    import tempfile
    from pathlib import Path

    configuration.set_hypothesis_home_dir(Path(tempfile.gettempdir()) / "ismo-hypothesis")


_hypothesis_home_outside_checkout()
