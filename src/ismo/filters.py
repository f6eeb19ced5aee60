"""Discrete filters used to extract the equivalent output injection.

The paper's filter (25) is F(s) = 1/(τ s + 1). It is discretised here exactly for a
zero-order-hold input, so its time constant does not depend on the sample period.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ismo._validation import positive_scalar

__all__ = ["FirstOrderLowPass"]


class FirstOrderLowPass:
    """First-order low-pass filter (25), F(s) = 1/(τ s + 1), one channel per joint.

    Discrete form (exact for a zero-order-hold input):
        y_k = y_{k-1} + β (u_k − y_{k-1}),  β = 1 − exp(−dt/τ).

    Args:
        time_constant: τ of (25) [s].
        dt: sample period [s].
        n: number of channels.
    """

    def __init__(self, time_constant: float, dt: float, n: int) -> None:
        """Build the filter with zero initial state."""
        self.time_constant = positive_scalar("filter_time_constant", time_constant)
        self.dt = positive_scalar("dt", dt)
        self.beta = -math.expm1(-self.dt / self.time_constant)
        self.state: NDArray[np.float64] = np.zeros(n)

    def reset(self, value: float | NDArray[np.float64] = 0.0) -> None:
        """Set the filter output to ``value`` (in place)."""
        self.state[:] = value

    def update(self, u: NDArray[np.float64]) -> NDArray[np.float64]:
        """Feed one sample and return the filter state (a view, updated in place)."""
        s = self.state
        s += self.beta * (u - s)
        return s
