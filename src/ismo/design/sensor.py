"""The position sensor, read off a log: resolution (quantisation step) and noise.

The extraction delay of the default design follows from the noise of the position
measurement (:func:`ismo.design.rule.design_report`, ``quantization`` and
``position_noise``). A log shows both, so the defaults need not guess them:

* **Resolution.** An encoder (or a logger that writes a fixed number of decimals) reports
  positions on a grid of step Δ, so every change |q_k − q_{k−1}| of a joint is a whole
  multiple of Δ. The step of joint j starts from the smallest change of its position above
  the float noise of the numbers themselves, c = min |Δq_j| over |Δq_j| > 1e-9·max(1, |q|);
  a joint that always moves by more than one step per sample shows only multiples of Δ,
  so Δ_j is the largest c/k (k = 1 … 8) of which at least 95 % of the changes are whole
  multiples (within 5 % of the step; a real-valued signal lands there 10 % of the time).
  Positions on no such grid (a filtered or simulated float signal) have Δ_j = 0, and their
  noise is all in σ; a joint that never moves has no estimate (NaN). The sensor's step
  is the largest Δ_j (the joints of one arm usually share an encoder type; the coarsest
  is what the design must hold).
* **Noise.** For a smooth motion the third difference Δ³q is dt³·q⃛, far below any sensor
  noise at 100 Hz–1 kHz, while white noise of standard deviation σ gives
  std(Δ³q) = √20·σ. So σ_j = 1.4826·MAD(Δ³q_j)/√20 (robust to the motion's own jerk
  peaks). The noise beyond quantisation is what is left of σ_j² after Δ_j²: a quantised
  slow motion is a staircase, whose third differences are ±Δ, ±2Δ wherever it steps, so
  up to about one step of σ_j is the staircase itself, not noise (the design adds the
  quantisation back as Δ/√12); it is 0 when quantisation explains all of it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ismo._validation import as_samples

__all__ = ["SensorEstimate", "estimate_sensor"]

#: Changes of a position smaller than this share of max(1, |q|) are float noise [-].
_FLOAT_NOISE = 1e-9
#: MAD to standard deviation of a normal distribution [-].
_MAD_TO_STD = 1.4826


@dataclass(frozen=True)
class SensorEstimate:
    """Resolution and noise of a log's position measurement.

    Attributes:
        quantization: the sensor's step Δ [rad or m], the largest of ``steps``; 0 when no
            joint moved.
        position_noise: standard deviation of the position noise beyond quantisation
            [rad or m] (the largest joint's); 0 when quantisation explains it all.
        steps: Δ_j per joint [rad or m]; NaN for a joint that never moved.
        noise: σ_j per joint, quantisation included [rad or m].
    """

    quantization: float
    position_noise: float
    steps: tuple[float, ...]
    noise: tuple[float, ...]

    def describe(self) -> str:
        """One line, e.g. ``position resolution 0.0001 rad (estimated from the log), ...``."""
        return (
            f"position resolution {self.quantization:.3g} rad (estimated from the log), "
            f"noise beyond it {self.position_noise:.3g} rad"
        )


#: Divisors of the smallest change tried as the grid step [-].
_MAX_DIVISOR = 8
#: Share of the changes that must be whole multiples of a step [-], and the tolerance [-].
_ON_GRID_SHARE = 0.95
_ON_GRID_TOL = 0.05


def _grid_step(changes: Any) -> float:
    """The grid step of positive position changes (module docstring, "Resolution")."""
    c = float(np.min(changes))
    for k in range(1, _MAX_DIVISOR + 1):
        step = c / k
        x = changes / step
        if np.mean(np.abs(x - np.rint(x)) <= _ON_GRID_TOL) >= _ON_GRID_SHARE:
            return step
    return 0.0


def estimate_sensor(q: Any) -> SensorEstimate:
    """Estimate the position sensor's resolution and noise from a log's positions.

    Args:
        q: joint positions, shape (N, nv) [rad or m], N ≥ 4.

    Returns:
        The estimate (see the module docstring for the method).
    """
    qs = as_samples("q", q, np.asarray(q).shape[-1] if np.ndim(q) == 2 else 1)
    n, nv = qs.shape
    dq = np.abs(np.diff(qs, axis=0))
    floor = _FLOAT_NOISE * np.maximum(1.0, np.abs(qs[1:]))
    steps = np.full(nv, math.nan)
    for j in range(nv):
        moved = dq[:, j][dq[:, j] > floor[:, j]]
        if moved.size:
            steps[j] = _grid_step(moved)
    noise = np.zeros(nv)
    if n >= 4:
        d3 = np.diff(qs, n=3, axis=0)
        med = np.median(d3, axis=0)
        noise = _MAD_TO_STD * np.median(np.abs(d3 - med), axis=0) / math.sqrt(20.0)
    finite = steps[np.isfinite(steps)]
    quant = float(finite.max()) if finite.size else 0.0
    grid = np.where(np.isfinite(steps), steps, 0.0)
    beyond = np.sqrt(np.maximum(noise**2 - grid**2, 0.0))
    return SensorEstimate(
        quantization=quant,
        position_noise=float(beyond.max()) if beyond.size else 0.0,
        steps=tuple(float(x) for x in steps),
        noise=tuple(float(x) for x in noise),
    )
