"""Tests of ismo.design.bounds: dynamics bounds (10)-(14) over the joint limits."""

from __future__ import annotations

import math
from dataclasses import fields

import numpy as np
import pytest

import ismo.design.bounds as bounds_module
from _helpers import attribute_docs
from ismo import InvalidParameterError, Robot
from ismo.design.bounds import (
    DynamicsBounds,
    compute_bounds,
    configuration_box,
    coriolis_norms,
    coriolis_slices,
    sample_configurations,
)


@pytest.fixture(scope="module")
def arm_bounds(paper_arm: Robot) -> DynamicsBounds:
    return compute_bounds(paper_arm, samples=512, seed=0)


@pytest.fixture(scope="module")
def arm_bounds_sampled(paper_arm: Robot) -> DynamicsBounds:
    return compute_bounds(paper_arm, samples=512, seed=0, refine=False)


@pytest.fixture(scope="module")
def arm_grid(paper_arm: Robot) -> tuple[float, float]:
    # M of the paper arm depends on q2 and q3 only (Table I): a dense grid is exact enough.
    grid = np.linspace(-math.pi, math.pi, 241)
    lo, hi = math.inf, -math.inf
    for q2 in grid:
        for q3 in grid:
            w = np.linalg.eigvalsh(paper_arm.mass_matrix([0.0, q2, q3]))
            lo, hi = min(lo, w[0]), max(hi, w[-1])
    return lo, hi


def test_mass_depends_on_q2_q3_only(paper_arm: Robot, rng: np.random.Generator) -> None:
    q = rng.uniform(-3, 3, 3)
    q_other = q.copy()
    q_other[0] += 1.234
    np.testing.assert_allclose(paper_arm.mass_matrix(q), paper_arm.mass_matrix(q_other))


def test_refined_mass_bounds_match_dense_grid(
    arm_bounds: DynamicsBounds, arm_grid: tuple[float, float]
) -> None:
    lo, hi = arm_grid
    assert arm_bounds.refined
    assert abs(arm_bounds.m_min - lo) <= 0.005 * lo
    assert abs(arm_bounds.m_max - hi) <= 0.005 * hi
    # The configurations attain the recorded values.
    assert len(arm_bounds.q_m_min) == 3


def test_sampled_only_bounds_are_reported_as_such(
    arm_bounds_sampled: DynamicsBounds,
    arm_bounds: DynamicsBounds,
    arm_grid: tuple[float, float],
) -> None:
    lo, hi = arm_grid
    b = arm_bounds_sampled
    assert not b.refined
    assert b.m_min == b.m_min_sampled and b.m_max == b.m_max_sampled
    # Sampled extremes are optimistic: never beyond the true (grid-refined) extremes.
    assert b.m_min >= lo * (1 - 1e-9) and b.m_max <= hi * (1 + 1e-9)
    # Refinement only makes them more conservative.
    assert arm_bounds.m_min <= arm_bounds.m_min_sampled
    assert arm_bounds.m_max >= arm_bounds.m_max_sampled
    assert arm_bounds.c_max >= arm_bounds.c_max_sampled


def test_recorded_configurations_attain_values(
    paper_arm: Robot, arm_bounds: DynamicsBounds
) -> None:
    b = arm_bounds
    assert np.linalg.eigvalsh(paper_arm.mass_matrix(b.q_m_min))[0] == pytest.approx(b.m_min)
    assert np.linalg.eigvalsh(paper_arm.mass_matrix(b.q_m_max))[-1] == pytest.approx(b.m_max)
    guar, _ = coriolis_norms(coriolis_slices(paper_arm, b.q_c_max))
    assert float(guar) == pytest.approx(b.c_max)
    assert b.kinetic_speed_bound == pytest.approx(math.sqrt(b.kinetic_max / b.m_min))
    with pytest.warns(DeprecationWarning, match="kinetic_speed_bound"):
        assert b.velocity_max == b.kinetic_speed_bound  # the old name, for one release
    lo, hi = np.array(b.lower), np.array(b.upper)
    for q in (b.q_m_min, b.q_m_max, b.q_c_max, b.q_kinetic_max):
        assert np.all(np.array(q) >= lo) and np.all(np.array(q) <= hi)


def test_coriolis_bound_is_guaranteed_and_sampled_below_it(
    panda: Robot, rng: np.random.Generator
) -> None:
    for _ in range(5):
        q = sample_configurations(panda, 1, seed=int(rng.integers(1000)))[0]
        cs = coriolis_slices(panda, q)
        guar, samp = coriolis_norms(cs)
        # Random unit velocities never exceed the guaranteed bound.
        for _ in range(200):
            v = rng.normal(size=panda.nv)
            v /= np.linalg.norm(v)
            c = np.linalg.norm(panda.coriolis_matrix(q, v), 2)
            assert c <= guar * (1 + 1e-12)
        assert samp <= guar * (1 + 1e-12)
        # C(q, v) = Σ v_i C(q, e_i): the slices reproduce the robot's C.
        v = rng.normal(size=panda.nv)
        np.testing.assert_allclose(
            np.einsum("i,ijk->jk", v, cs), panda.coriolis_matrix(q, v), atol=1e-10
        )


def test_sampled_coriolis_value_attained(panda: Robot) -> None:
    q = sample_configurations(panda, 1, seed=3)[0]
    cs = coriolis_slices(panda, q)
    _, samp = coriolis_norms(cs)
    # The power iteration's value is a norm actually reached by some unit v (lower bound).
    worst = 0.0
    rng = np.random.default_rng(0)
    for _ in range(2000):
        v = rng.normal(size=panda.nv)
        v /= np.linalg.norm(v)
        worst = max(worst, np.linalg.norm(np.einsum("i,ijk->jk", v, cs), 2))
    assert samp >= worst * (1 - 1e-9)


def test_kinetic_bound_from_velocity_limits(paper_arm: Robot, arm_bounds: DynamicsBounds) -> None:
    rng = np.random.default_rng(0)
    vlim = paper_arm.velocity_limits
    worst = 0.0
    for _ in range(500):
        q = rng.uniform(-math.pi, math.pi, 3)
        v = rng.choice([-1.0, 1.0], size=3) * vlim
        worst = max(worst, v @ paper_arm.mass_matrix(q) @ v)
    assert worst <= arm_bounds.kinetic_max * (1 + 1e-9)
    assert arm_bounds.velocity_set == "box"
    assert arm_bounds.speed_limit == pytest.approx(np.linalg.norm(vlim))


def test_velocity_bound_ball(paper_arm: Robot, arm_bounds: DynamicsBounds) -> None:
    b = compute_bounds(paper_arm, samples=256, velocity_bound=2.0)
    assert b.velocity_set == "ball"
    assert b.kinetic_max == pytest.approx(b.m_max * 4.0, rel=1e-6)
    assert b.speed_limit == 2.0


def test_gravity_bound(panda: Robot) -> None:
    b = compute_bounds(panda, samples=256, seed=1)
    rng = np.random.default_rng(0)
    qs = sample_configurations(panda, 300, seed=7)
    g = max(np.linalg.norm(panda.gravity(q)) for q in qs)
    assert g <= b.g_max * (1 + 1e-9)
    assert np.linalg.norm(panda.gravity(b.q_g_max)) == pytest.approx(b.g_max)
    assert b.m_min < 0.01  # the Panda's wrist makes M nearly singular (issue: m_o ≈ 0.004)
    del rng


def test_continuous_joints_span_one_turn(paper_arm: Robot) -> None:
    lower, upper = configuration_box(paper_arm)
    assert np.all(upper - lower <= 2 * math.pi + 1e-12)
    qs = sample_configurations(paper_arm, 64, seed=0)
    assert qs.shape == (64, 3) and np.all(qs >= lower) and np.all(qs <= upper)
    # Seeded: same sequence twice, another for another seed.
    np.testing.assert_array_equal(qs, sample_configurations(paper_arm, 64, seed=0))
    assert not np.array_equal(qs, sample_configurations(paper_arm, 64, seed=1))


def test_bad_arguments(paper_arm: Robot) -> None:
    with pytest.raises(InvalidParameterError, match="samples"):
        compute_bounds(paper_arm, samples=0)
    with pytest.raises(InvalidParameterError, match="velocity_bound"):
        compute_bounds(paper_arm, samples=8, velocity_bound=-1.0)
    with pytest.raises(InvalidParameterError, match="m_min"):
        DynamicsBounds(**{**compute_bounds(paper_arm, samples=8).to_dict(), "m_min": 10.0})


def test_units_cover_every_field_and_match_the_docstring() -> None:
    names = [f.name for f in fields(DynamicsBounds)]
    assert list(DynamicsBounds.UNITS) == names
    docs = attribute_docs(DynamicsBounds)
    assert list(docs) == names
    for name, unit in DynamicsBounds.UNITS.items():
        assert f"[{unit.replace('^2', '²')}]" in docs[name], (name, unit, docs[name])
    assert DynamicsBounds.UNITS["m_min"] == "kg m^2"
    assert DynamicsBounds.UNITS["c_rel_max"] == "1/rad"
    assert DynamicsBounds.UNITS["kinetic_max"] == "J"
    with pytest.raises(TypeError):
        DynamicsBounds.UNITS["m_min"] = "kg"  # type: ignore[index]


def test_summary_prints_every_field_with_its_unit(arm_bounds: DynamicsBounds) -> None:
    lines = arm_bounds.summary().splitlines()
    d = arm_bounds.to_dict()
    assert "UNITS" not in d and len(lines) == len(d)
    for line, (name, value) in zip(lines, d.items(), strict=True):
        key, rest = line.split(None, 1)
        text, unit = rest.rsplit("  [", 1)
        assert key == name and unit == DynamicsBounds.UNITS[name] + "]"
        assert text.strip() == str(value)
    first = lines[0].split()
    assert first[0] == "m_min" and float(first[1]) == arm_bounds.m_min
    assert first[2:] == ["[kg", "m^2]"]
    # The units are a class attribute, not a field: the dict and equality are unchanged.
    assert DynamicsBounds(**d) == arm_bounds


def test_progress_bar_only_when_asked_or_on_a_terminal(paper_arm: Robot, capsys) -> None:
    compute_bounds(paper_arm, samples=32, refine=False, progress=True)
    assert "compute_bounds" in capsys.readouterr().err
    compute_bounds(paper_arm, samples=32, refine=False)  # stderr captured: not a terminal
    assert capsys.readouterr().err == ""
    compute_bounds(paper_arm, samples=32, refine=False, progress=False)
    assert capsys.readouterr().err == ""


def test_chunked_sampling_pass_gives_the_same_bounds(paper_arm: Robot, monkeypatch) -> None:
    whole = compute_bounds(paper_arm, samples=64, refine=False)
    monkeypatch.setattr(bounds_module, "CHUNK_NUMBERS", 5 * paper_arm.nv**3)  # 13 chunks
    assert compute_bounds(paper_arm, samples=64, refine=False) == whole


def test_a_bounds_file_with_the_old_velocity_max_key_still_loads(paper_arm, tmp_path):
    from ismo.io.config import load_bounds, save_bounds

    b = compute_bounds(paper_arm, samples=64, seed=0)
    path = save_bounds(b, tmp_path / "b.toml")
    text = path.read_text(encoding="utf-8")
    assert "kinetic_speed_bound = " in text and "velocity_max" not in text
    old = tmp_path / "old.toml"
    old.write_text(text.replace("kinetic_speed_bound = ", "velocity_max = "), encoding="utf-8")
    with pytest.warns(DeprecationWarning, match="'velocity_max' is deprecated"):
        assert load_bounds(old) == b
