"""Tests of ismo.observers.gains: ISMOGains (Table V, validation, per-joint diagonals, copies)."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from ismo import ISMOGains
from ismo.errors import InvalidParameterError, ShapeError

FIELDS = ("alpha_s", "rho_s", "eps_s", "gamma1", "gamma2", "delta_e", "delta_s", "delta_u")
#: Besides Table V: the designed extraction delay, None for the paper's gains.
EXTRA_FIELDS = ("delay", "torque_bound", "velocity_bound")
TABLE_V = {
    "alpha_s": 10.0,
    "rho_s": 240.0,
    "eps_s": 190.0,
    "gamma1": 112.0,
    "gamma2": 175.0,
    "delta_e": 0.2,  # printed as δ_a in Table V
    "delta_s": 0.1,
    "delta_u": 0.3,
}


def test_paper_gains_are_table_v():
    g = ISMOGains.paper()
    assert tuple(f.name for f in dataclasses.fields(g)) == FIELDS + EXTRA_FIELDS
    assert g.delay is None
    assert {name: getattr(g, name) for name in FIELDS} == TABLE_V
    assert g == ISMOGains(**TABLE_V)


def test_gains_are_frozen_and_hashable():
    g = ISMOGains.paper()
    with pytest.raises(dataclasses.FrozenInstanceError):
        g.rho_s = 1.0  # type: ignore[misc]
    assert g.rho_s == 240.0
    per_joint = g.replace(gamma1=(100.0, 110.0, 120.0))
    assert hash(per_joint) == hash(g.replace(gamma1=[100.0, 110.0, 120.0]))
    assert len({g, ISMOGains.paper(), per_joint}) == 2


def test_values_are_normalised_to_floats_and_tuples():
    g = ISMOGains(
        alpha_s=np.float32(10),
        rho_s=240,
        eps_s=np.array(190),
        gamma1=np.array([100, 110, 120]),
        gamma2=[175],
        delta_e=0,
        delta_s=np.float64(0.1),
        delta_u=1,
    )
    for name in ("alpha_s", "rho_s", "eps_s", "delta_e", "delta_s", "delta_u"):
        assert type(getattr(g, name)) is float, name
    assert g.gamma1 == (100.0, 110.0, 120.0)
    assert all(type(x) is float for x in g.gamma1)
    assert g.gamma2 == (175.0,)


@pytest.mark.parametrize("name", ["delta_e", "delta_s", "delta_u"])
def test_boundary_layers_may_be_zero_but_not_negative(name):
    assert getattr(ISMOGains.paper().replace(**{name: 0.0}), name) == 0.0  # unit vector (17)
    with pytest.raises(InvalidParameterError, match=f"'{name}'.*>= 0"):
        ISMOGains.paper().replace(**{name: -1e-12})


@pytest.mark.parametrize("name", ["alpha_s", "rho_s", "eps_s", "gamma1", "gamma2"])
@pytest.mark.parametrize("value", [0.0, -3.0, -math.inf, math.nan, None, 10**400])
def test_main_gains_must_be_finite_and_positive(name, value):
    with pytest.raises(InvalidParameterError, match=f"'{name}'"):
        ISMOGains.paper().replace(**{name: value})


@pytest.mark.parametrize(
    "value",
    [
        [[1.0, 2.0], [3.0, 4.0]],  # 2-D
        [],  # empty
        [1.0, [2.0, 3.0]],  # ragged
        "112",  # a string, though numpy would parse it
        b"112",
        [1.0, 0.0, 2.0],  # one entry not > 0
        [1.0, math.nan],
    ],
)
def test_bad_per_joint_gain_is_refused(value):
    with pytest.raises(InvalidParameterError, match="'gamma1'"):
        ISMOGains.paper().replace(gamma1=value)


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("alpha_s", True),
        ("delta_e", False),
        ("gamma1", True),
        ("gamma2", (True, 2.0, 3.0)),
        ("rho_s", np.bool_(True)),
    ],
)
def test_booleans_are_not_gains(name, value):
    with pytest.raises(InvalidParameterError, match=f"'{name}'"):
        ISMOGains.paper().replace(**{name: value})


def test_gamma_vectors_broadcast_a_scalar_and_keep_per_joint_values():
    g = ISMOGains.paper()
    np.testing.assert_array_equal(g.gamma1_vector(3), np.full(3, 112.0))
    np.testing.assert_array_equal(g.gamma2_vector(7), np.full(7, 175.0))
    per_joint = g.replace(gamma1=(100.0, 110.0, 120.0), gamma2=(1.0, 2.0, 3.0))
    v1 = per_joint.gamma1_vector(3)
    np.testing.assert_array_equal(v1, [100.0, 110.0, 120.0])
    np.testing.assert_array_equal(per_joint.gamma2_vector(3), [1.0, 2.0, 3.0])
    v1[:] = -1.0  # a new array: the gains do not change
    assert per_joint.gamma1 == (100.0, 110.0, 120.0)


@pytest.mark.parametrize("name", ["gamma1", "gamma2"])
@pytest.mark.parametrize("nv", [2, 4])
def test_wrong_length_per_joint_gain_is_refused_at_use(name, nv):
    g = ISMOGains.paper().replace(**{name: (100.0, 110.0, 120.0)})  # valid on its own
    with pytest.raises(ShapeError, match=f"'{name}'") as info:
        getattr(g, f"{name}_vector")(nv)
    assert f"({nv},)" in str(info.value) and "(3,)" in str(info.value)


def test_replace_copies_and_leaves_the_original():
    g = ISMOGains.paper()
    h = g.replace(rho_s=300.0, gamma2=(150.0, 160.0, 170.0))
    assert h is not g
    assert (h.rho_s, h.gamma2) == (300.0, (150.0, 160.0, 170.0))
    assert g == ISMOGains.paper()
    for name in set(FIELDS) - {"rho_s", "gamma2"}:
        assert getattr(h, name) == getattr(g, name)
    assert g.replace() == g and g.replace() is not g


def test_replace_refuses_unknown_fields_and_names_them():
    with pytest.raises(InvalidParameterError) as info:
        ISMOGains.paper().replace(rho=3.0, gamma=1.0, rho_s=250.0)
    message = str(info.value)
    assert "['gamma', 'rho']" in message
    for name in FIELDS:
        assert repr(name) in message  # the valid fields are listed


def test_to_dict_round_trip_through_json():
    g = ISMOGains.paper().replace(gamma1=(100.0, 110.0, 120.0), delta_s=0.0)
    d = g.to_dict()
    assert list(d) == list(FIELDS)
    assert d["gamma1"] == [100.0, 110.0, 120.0] and isinstance(d["gamma1"], list)
    assert d["gamma2"] == 175.0
    assert ISMOGains(**d) == g
    assert ISMOGains(**json.loads(json.dumps(d))) == g
    d["gamma1"].append(1.0)  # the mapping is a copy
    assert g.gamma1 == (100.0, 110.0, 120.0)
