"""Joint position sensor models: encoder quantisation, Gaussian noise, a sample delay.

Each model is a frozen dataclass of settings with an ``apply(q)`` method that maps a log
of true positions, shape (N, nv) [rad], to measured positions of the same shape.
:func:`measure` applies several in order. Random models take a seed, so a run is
reproducible.

The paper's platform (Section IV) has 2000-count encoders on the motors and a 1:100
gear; with 4× quadrature decoding that is 8000 counts per motor revolution, a joint
resolution of 2π/(8000·100) ≈ 7.85 µrad (:meth:`EncoderQuantization.paper`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from ismo._types import FloatArray
from ismo._validation import nonnegative_scalar, positive_scalar
from ismo.errors import InvalidParameterError, ShapeError

__all__ = [
    "EncoderQuantization",
    "GaussianNoise",
    "SampleDelay",
    "SensorModel",
    "measure",
]


class SensorModel(Protocol):
    """Anything with ``apply(q) -> q_measured`` on (N, nv) arrays [rad]."""

    def apply(self, q: Any) -> FloatArray:
        """Return the measured positions, same shape as ``q`` [rad]."""
        ...


def _as_log(q: Any) -> FloatArray:
    arr = np.array(q, dtype=np.float64)
    if arr.ndim != 2:
        raise ShapeError("q", "(N, nv)", arr.shape, hint="Pass one row of positions per sample.")
    return arr


@dataclass(frozen=True)
class EncoderQuantization:
    """An incremental encoder on the motor side of a gear.

    The joint resolution is Δ = 2π / (counts_per_revolution · gear_ratio) [rad] and the
    measured position is the nearest multiple of Δ: q_m = Δ·round(q/Δ) (a zero-mean error
    in [−Δ/2, Δ/2]).

    Attributes:
        counts_per_revolution: counts per motor revolution after decoding [1]
            (2000 lines with 4× quadrature give 8000).
        gear_ratio: motor revolutions per joint revolution [1] (100 for 1:100).
    """

    counts_per_revolution: float = 8000.0
    gear_ratio: float = 100.0

    def __post_init__(self) -> None:
        """Validate both settings: finite and > 0."""
        object.__setattr__(
            self,
            "counts_per_revolution",
            positive_scalar("counts_per_revolution", self.counts_per_revolution),
        )
        object.__setattr__(self, "gear_ratio", positive_scalar("gear_ratio", self.gear_ratio))

    @classmethod
    def paper(cls, *, quadrature: bool = True) -> EncoderQuantization:
        """The paper's platform: 2000 counts per motor revolution (×4 if ``quadrature``), 1:100."""
        return cls(counts_per_revolution=8000.0 if quadrature else 2000.0, gear_ratio=100.0)

    @property
    def resolution(self) -> float:
        """Joint-side resolution Δ [rad]."""
        return 2.0 * math.pi / (self.counts_per_revolution * self.gear_ratio)

    def apply(self, q: Any) -> FloatArray:
        """Quantise positions [rad] to the encoder grid."""
        arr = _as_log(q)
        res = self.resolution
        return np.round(arr / res) * res


@dataclass(frozen=True)
class GaussianNoise:
    """Additive white Gaussian position noise, q_m = q + n, n ~ N(0, std²), per sample.

    Attributes:
        std: standard deviation [rad].
        seed: seed of ``numpy.random.default_rng``; each ``apply`` restarts from it.
    """

    std: float
    seed: int = 0

    def __post_init__(self) -> None:
        """Validate ``std`` (finite, >= 0) and ``seed`` (an integer)."""
        std = nonnegative_scalar("std", self.std, unit="[rad]")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)):
            raise InvalidParameterError(
                f"seed must be an integer, but got {self.seed!r}.", name="seed", value=self.seed
            )
        object.__setattr__(self, "std", std)

    def apply(self, q: Any) -> FloatArray:
        """Add the noise to positions [rad]."""
        arr = _as_log(q)
        rng = np.random.default_rng(int(self.seed))
        return arr + rng.normal(0.0, self.std, size=arr.shape)


@dataclass(frozen=True)
class SampleDelay:
    """A measurement delay of whole samples: q_m[k] = q[max(k − samples, 0)].

    Attributes:
        samples: the delay in samples [1]; 1 is the one-sample delay of a sensor read
            at the end of the previous control cycle.
    """

    samples: int = 1

    def __post_init__(self) -> None:
        """Validate ``samples``: an integer >= 0."""
        if isinstance(self.samples, bool) or not isinstance(self.samples, (int, np.integer)):
            raise InvalidParameterError(
                f"samples must be an integer >= 0, but got {self.samples!r}.",
                name="samples",
                value=self.samples,
            )
        if self.samples < 0:
            raise InvalidParameterError(
                f"samples must be >= 0, but got {self.samples}.", name="samples", value=self.samples
            )

    def apply(self, q: Any) -> FloatArray:
        """Delay positions by ``samples`` rows, repeating the first row at the start."""
        arr = _as_log(q)
        d = int(self.samples)
        if d == 0:
            return arr
        out = np.empty_like(arr)
        out[d:] = arr[:-d] if d < arr.shape[0] else arr[:0]
        out[: min(d, arr.shape[0])] = arr[0]
        return out


def measure(q: Any, *models: SensorModel) -> FloatArray:
    """Apply sensor models to true positions, in the order given.

    Args:
        q: true joint positions, shape (N, nv) [rad].
        *models: e.g. ``SampleDelay(1), EncoderQuantization.paper()``.

    Returns:
        The measured positions, shape (N, nv) [rad].
    """
    out = _as_log(q)
    for m in models:
        if not hasattr(m, "apply"):
            raise InvalidParameterError(
                f"measure() needs sensor models with an apply(q) method, but got "
                f"{type(m).__name__}; use EncoderQuantization, GaussianNoise or SampleDelay.",
                name="models",
                value=m,
            )
        out = m.apply(out)
    return out
