"""Tests of the result types: validity is derived from the fault bits."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import ismo
from ismo.observers import base, results


def _result(faults: object) -> results.ObserverResult:
    n = 4
    return results.ObserverResult(
        t=np.arange(n) * 1e-3,
        velocity=np.zeros((n, 2)),
        tau_ext=np.zeros((n, 2)),
        sliding=np.zeros((n, 2)),
        joint_names=("a", "b"),
        observer="test",
        faults=faults,  # type: ignore[arg-type]
    )


def test_valid_is_derived_from_the_faults_and_read_only():
    res = _result(np.array([0, 4, 0, 24], dtype=np.uint8))
    np.testing.assert_array_equal(res.valid, [True, False, True, False])
    with pytest.raises(ValueError):
        res.valid[0] = False
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.valid = np.ones(4, dtype=bool)  # type: ignore[misc]
    with pytest.raises(TypeError):
        results.ObserverResult(  # type: ignore[call-arg]
            t=res.t,
            velocity=res.velocity,
            tau_ext=res.tau_ext,
            sliding=res.sliding,
            joint_names=res.joint_names,
            observer="x",
            faults=res.faults,
            valid=res.valid,
        )
    # A replaced result re-derives its validity.
    clean = dataclasses.replace(res, faults=np.zeros(4, dtype=np.uint8))
    assert clean.valid.all()


def test_faults_are_checked():
    assert _result([0, 1, 2, 3]).faults.dtype == np.uint8
    with pytest.raises(ismo.ShapeError, match="faults"):
        _result(np.zeros(3, dtype=np.uint8))
    for bad in ([0, 1, 2, 256], [0, -1, 0, 0], [0.5, 0, 0, 0]):
        with pytest.raises(ismo.ShapeError, match="faults"):
            _result(np.array(bad))


def test_step_validity_follows_its_faults():
    step = results.ObserverStep(3, 0.003, np.zeros(2), np.zeros(2), np.zeros(2), 8)
    assert step.valid is False and step.faults == 8
    assert results.ObserverStep(0, 0.0, np.zeros(2), np.zeros(2), np.zeros(2)).valid is True


def test_old_import_paths_keep_working():
    assert base.ObserverResult is results.ObserverResult is ismo.ObserverResult
    assert base.ObserverStep is results.ObserverStep is ismo.ObserverStep
    assert base.Fault is ismo.Fault and base.FaultSettings is ismo.FaultSettings
    from ismo.observers import faults

    assert faults.Fault is ismo.Fault
