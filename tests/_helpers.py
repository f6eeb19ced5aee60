"""Helpers shared by several test modules (not a test module itself)."""

from __future__ import annotations

import inspect
import re
from typing import Any

import numpy as np
import pytest

from ismo import ObserverDivergedError, ObserverStateError


def attribute_docs(cls: type) -> dict[str, str]:
    """The entries of the Google-style ``Attributes:`` section of a class docstring."""
    section = inspect.cleandoc(cls.__doc__ or "").split("Attributes:", 1)[1]
    entries: dict[str, str] = {}
    name = ""
    for line in section.splitlines()[1:]:
        m = re.match(r"^    (\w+): (.*)$", line)
        if m:
            name = m[1]
            entries[name] = m[2]
        elif name and line.startswith("        "):
            entries[name] += " " + line.strip()
        else:
            break
    return entries


def check_divergence_at_first_crossing(
    cls: Any, robot: Any, run: Any, v0_hat_beyond: np.ndarray
) -> None:
    """``divergence_threshold`` raises at the first sample whose ‖x̂2‖ crosses it.

    Batch and streaming raise at the same sample; streaming then refuses ``update`` until
    ``reset``; an initial velocity estimate ``v0_hat_beyond`` past the threshold raises at
    sample 0.
    """
    q, tau = run.q[:100], run.tau[:100]
    threshold = 0.5  # [rad/s]; the true ‖q̇(0)‖ is 0.88 rad/s, so x̂2 must cross it
    free = cls(robot, run.dt).estimate(q, tau).velocity
    first = int(np.argmax(np.linalg.norm(free, axis=1) >= threshold))
    assert first > 0
    obs = cls(robot, run.dt, divergence_threshold=threshold)
    with pytest.raises(ObserverDivergedError, match=f"sample {first}") as info:
        obs.estimate(q, tau)
    assert info.value.step == first
    obs.reset(q[0])
    for k in range(first):
        obs.update(q[k], tau[k])
    with pytest.raises(ObserverDivergedError):
        obs.update(q[first], tau[first])
    with pytest.raises(ObserverStateError, match="reset"):
        obs.update(q[first], tau[first])
    obs.reset(q[0])
    np.testing.assert_array_equal(obs.update(q[0], tau[0]).velocity, free[0])
    with pytest.raises(ObserverDivergedError) as info:
        obs.estimate(q, tau, v0_hat=v0_hat_beyond)
    assert info.value.step == 0
