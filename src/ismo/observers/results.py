"""Result types shared by every observer: a whole log and one sample.

Validity is derived from the fault bits, ``valid = (faults == 0)``, by the results
themselves, so the two can never disagree.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from ismo._types import FloatArray
from ismo.errors import ShapeError

__all__ = ["ObserverResult", "ObserverStep"]


@dataclass(frozen=True)
class ObserverResult:
    """Estimates over a whole log. Every per-joint array has shape (N, nv).

    Attributes:
        t: sample times, shape (N,) [s].
        velocity: estimated joint velocity x̂2, shape (N, nv) [rad/s or m/s].
        tau_ext: estimated external joint torque d̂_ext, shape (N, nv) [N m or N].
        sliding: switching function s of (18)/(50), shape (N, nv) [rad]; zeros for an
            observer without one.
        joint_names: the joint order of every column.
        observer: the name of the observer that produced the result.
        faults: per-sample :class:`~ismo.observers.faults.Fault` bits, shape (N,) uint8.
        valid: per-sample validity mask, shape (N,), read-only: ``faults == 0``, derived
            by the result (not a constructor argument), so the two never disagree.
    """

    t: FloatArray
    velocity: FloatArray
    tau_ext: FloatArray
    sliding: FloatArray
    joint_names: tuple[str, ...]
    observer: str
    faults: NDArray[np.uint8]
    valid: NDArray[np.bool_] = field(init=False)

    def __post_init__(self) -> None:
        """Check ``faults`` (one entry per sample, whole numbers 0–255), derive ``valid``."""
        n = int(np.shape(self.t)[0])
        faults = np.asarray(self.faults)
        if faults.shape != (n,):
            raise ShapeError("faults", (n,), faults.shape, hint="Give one fault word per sample.")
        if faults.dtype != np.uint8:
            as_int = faults.astype(np.int64)
            if not (
                np.array_equal(as_int, faults) and (as_int >= 0).all() and (as_int < 256).all()
            ):
                raise ShapeError(
                    "faults",
                    "(N,) of whole numbers 0-255",
                    faults.shape,
                    hint="Fault words are bits of ismo.Fault.",
                )
            faults = as_int.astype(np.uint8)
        object.__setattr__(self, "faults", faults)
        valid = faults == 0
        valid.setflags(write=False)
        object.__setattr__(self, "valid", valid)

    def __len__(self) -> int:
        """Return the number of samples N."""
        return int(self.t.shape[0])

    def __repr__(self) -> str:
        """Shapes and a summary (span, peak |d̂_ext| per joint, faults), not the arrays."""
        n = len(self)
        span = f"t = {self.t[0]:.6g}..{self.t[-1]:.6g} s" if n else "no samples"
        peak = np.abs(self.tau_ext).max(axis=0) if n else np.zeros(0)
        joints = ", ".join(f"{j} {p:.3g}" for j, p in zip(self.joint_names, peak, strict=False))
        bad = int(np.count_nonzero(~self.valid))
        shape = "×".join(str(x) for x in self.velocity.shape)
        return (
            f"ObserverResult(observer={self.observer!r}, N={n}, nv={len(self.joint_names)}, "
            f"{span}; velocity, tau_ext, sliding: {shape}; max |tau_ext| [N m]: {joints}; "
            f"invalid samples: {bad})"
        )


class ObserverStep(NamedTuple):
    """Estimates at one sample. Per-joint arrays have shape (nv,) and are copies.

    Immutable, like every result; a named tuple rather than a frozen dataclass because
    :meth:`~ismo.Observer.update` builds one per sample, and a frozen dataclass costs
    about 1.5 µs more to construct (about 10 % of a Panda update).

    Attributes:
        k: sample index since the last :meth:`~ismo.Observer.reset`.
        t: sample time [s].
        velocity: estimated joint velocity x̂2 [rad/s].
        tau_ext: estimated external joint torque d̂_ext [N m].
        sliding: switching function s [rad].
        faults: the :class:`~ismo.observers.faults.Fault` bits of this sample.
    """

    k: int
    t: float
    velocity: FloatArray
    tau_ext: FloatArray
    sliding: FloatArray
    faults: int = 0

    @property
    def valid(self) -> bool:
        """``faults == 0``: False when the estimate is known to be affected by a fault."""
        return self.faults == 0
