"""Discrete filters used to extract the equivalent output injection.

The paper's filter (25) is F(s) = 1/(τ s + 1). It is discretised here exactly for a
zero-order-hold input, so its time constant does not depend on the sample period.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ismo._types import FloatArray
from ismo._validation import _to_float_array, positive_scalar, whole_number
from ismo.errors import ShapeError
from ismo.observers.step import first_order_gain, lowpass_transition

__all__ = ["FirstOrderLowPass", "SecondOrderLowPass", "filter_samples"]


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
        self.beta = first_order_gain(self.dt, self.time_constant)
        self.state: FloatArray = np.zeros(whole_number("n", n))

    def reset(self, value: float | FloatArray = 0.0) -> None:
        """Set the filter output to ``value`` (in place)."""
        self.state[:] = value

    @property
    def transition(self) -> tuple[FloatArray, FloatArray]:
        """(Φ, Γ) of the two-state form x_k = Φ x_{k−1} + Γ u_k used by the observer."""
        return np.array([[1.0 - self.beta, 0.0], [0.0, 0.0]]), np.array([self.beta, 0.0])

    def update(self, u: FloatArray) -> FloatArray:
        """Feed one sample and return the filter state (a view, updated in place)."""
        s = self.state
        s += self.beta * (u - s)
        return s


class SecondOrderLowPass:
    """Second-order low-pass, F(s) = ω²/(s² + 2ζω s + ω²), one channel per joint.

    The ISMO's default extraction filter (as a Butterworth) in place of the first-order
    filter (25): at equal delay it rolls off at −40 dB/decade instead of −20, so it passes
    less of the high-frequency (quantisation) part of the injection. Unit DC gain, so a
    constant injection is extracted without bias, as with (25).

    Discrete form, exact for an input held over (t_{k−1}, t_k] (the convention of
    :class:`FirstOrderLowPass`, whose output reacts to u_k at step k)::

        x_k = Φ x_{k−1} + Γ u_k,  y_k = x_k[0],  Φ = exp(A·dt),  Γ = (I − Φ)·[1, 0]ᵀ,
        A = [[0, 1], [−ω², −2ζω]]  (closed form: :func:`ismo.observers.step.lowpass_transition`).

    Args:
        natural_frequency: ω [rad/s].
        dt: sample period [s].
        n: number of channels.
        damping_ratio: ζ [1]; 1 is critically damped (two cascaded 1/(s/ω + 1)),
            1/√2 is a Butterworth filter.
    """

    def __init__(
        self, natural_frequency: float, dt: float, n: int, *, damping_ratio: float = 1.0
    ) -> None:
        """Build the filter with zero initial state."""
        self.natural_frequency = positive_scalar("natural_frequency", natural_frequency)
        self.dt = positive_scalar("dt", dt)
        self.damping_ratio = positive_scalar("damping_ratio", damping_ratio)
        coef = [0.0] * 6
        lowpass_transition(1.0 / self.natural_frequency, self.damping_ratio, self.dt, coef)
        self._phi = np.array(coef[:4]).reshape(2, 2)
        self._gamma = np.array(coef[4:])
        self._x = np.zeros((2, whole_number("n", n)))
        self.state: FloatArray = self._x[0]

    @classmethod
    def critically_damped(cls, time_constant: float, dt: float, n: int) -> SecondOrderLowPass:
        """Two cascaded first-order stages 1/(τ s + 1): ω = 1/τ, ζ = 1; delay ≈ 2τ [s]."""
        return cls(1.0 / positive_scalar("time_constant", time_constant), dt, n)

    @classmethod
    def butterworth(cls, cutoff: float, dt: float, n: int) -> SecondOrderLowPass:
        """Butterworth filter with −3 dB cutoff ``cutoff`` [Hz]: ω = 2π·cutoff, ζ = 1/√2."""
        w = 2.0 * math.pi * positive_scalar("cutoff", cutoff)
        return cls(w, dt, n, damping_ratio=1.0 / math.sqrt(2.0))

    @property
    def transition(self) -> tuple[FloatArray, FloatArray]:
        """(Φ, Γ) of the discrete form x_k = Φ x_{k−1} + Γ u_k (copies)."""
        return self._phi.copy(), self._gamma.copy()

    def reset(self, value: float | FloatArray = 0.0) -> None:
        """Set the output to ``value`` at rest (zero rate), in place."""
        self._x[0] = value
        self._x[1] = 0.0

    def update(self, u: FloatArray) -> FloatArray:
        """Feed one sample and return the filter output (a view, updated in place)."""
        x = self._x
        p, g = self._phi, self._gamma
        y0 = p[0, 0] * x[0] + p[0, 1] * x[1] + g[0] * u
        x[1] = p[1, 0] * x[0] + p[1, 1] * x[1] + g[1] * u
        x[0] = y0
        return self.state


def filter_samples(filt: FirstOrderLowPass | SecondOrderLowPass, u: Any) -> FloatArray:
    """Run a filter over a log offline, from its current state.

    Args:
        filt: the filter (its state is advanced).
        u: input samples, shape (N, n).

    Returns:
        The filter outputs, shape (N, n).
    """
    arr = _to_float_array("u", u)
    if arr.ndim != 2 or arr.shape[1] != filt.state.shape[0]:
        raise ShapeError("u", f"(N, {filt.state.shape[0]})", arr.shape)
    out = np.empty_like(arr)
    for k in range(arr.shape[0]):
        out[k] = filt.update(arr[k])
    return out
