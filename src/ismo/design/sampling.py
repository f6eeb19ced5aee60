"""Configuration sampling and local refinement shared by the bounds and the design rule.

Every supremum of :mod:`ismo.design.bounds` and :mod:`ismo.design.sets` is estimated the
same way: evaluate a function of q on a scrambled Halton sequence over the joint-limit box
(:func:`configuration_box`, :func:`sample_configurations`), then start a bounded L-BFGS-B
search from the worst samples (:func:`worst_indices`, :func:`refine_extreme`). A convex
function of a vector in a box (vᵀMv, ‖M⁻¹d‖) is maximised over its vertices
(:func:`half_box_vertices`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ismo._types import FloatArray
from ismo._validation import whole_number

if TYPE_CHECKING:
    from ismo.model.robot import Robot

__all__ = [
    "DEFAULT_SAMPLES",
    "MAX_VERTEX_JOINTS",
    "REFINE_STARTS",
    "configuration_box",
    "half_box_vertices",
    "refine_extreme",
    "sample_configurations",
    "worst_indices",
]

#: Default number of quasi-random configurations.
DEFAULT_SAMPLES = 4096
#: How many of the worst samples each refinement starts from.
REFINE_STARTS = 4
#: Largest joint count for which a maximum over a box is taken exactly over its
#: 2^(n-1) vertices; beyond it the enclosing ball gives a guaranteed bound.
MAX_VERTEX_JOINTS = 14


def configuration_box(robot: Robot) -> tuple[FloatArray, FloatArray]:
    """Return the box sampled for bounds: the joint limits, one full turn where unlimited.

    A continuous joint, or a joint without limits, spans [−π, π]; a joint limited on one
    side only spans one turn from that side [rad].
    """
    lower, upper = (np.array(x, dtype=np.float64) for x in robot.position_limits)
    cont = np.asarray(robot.continuous, dtype=bool)
    lo_inf = ~np.isfinite(lower) | cont
    hi_inf = ~np.isfinite(upper) | cont
    both = lo_inf & hi_inf
    lower[both], upper[both] = -math.pi, math.pi
    only_hi = hi_inf & ~lo_inf
    upper[only_hi] = lower[only_hi] + 2.0 * math.pi
    only_lo = lo_inf & ~hi_inf
    lower[only_lo] = upper[only_lo] - 2.0 * math.pi
    return lower, upper


def sample_configurations(robot: Robot, samples: int, *, seed: int = 0) -> FloatArray:
    """Quasi-random configurations in :func:`configuration_box`, shape (samples, nv) [rad].

    Uses a scrambled Halton sequence (``scipy.stats.qmc``), reproducible from ``seed``.
    """
    from scipy.stats import qmc

    n = whole_number("samples", samples)
    lower, upper = configuration_box(robot)
    halton = qmc.Halton(d=robot.nv, scramble=True, seed=np.random.default_rng(seed))
    return np.asarray(qmc.scale(halton.random(n), lower, upper), dtype=np.float64)


def half_box_vertices(half_width: Any) -> FloatArray:
    """One vertex of each ± pair of the box |x_i| ≤ b_i, shape (2^(n-1), n).

    A function with f(x) = f(−x) (vᵀMv, ‖M⁻¹d‖) takes every value of the box's 2ⁿ
    vertices on these; the first coordinate is always +b_1.

    Args:
        half_width: the half-widths b_i, shape (n,) [unit of x].

    Returns:
        The vertices, one per row [unit of x].
    """
    b = np.asarray(half_width, dtype=np.float64)
    n = b.shape[0]
    signs = np.array(np.meshgrid(*([[-1.0, 1.0]] * (n - 1)), indexing="ij")).reshape(n - 1, -1)
    return np.vstack([np.ones(signs.shape[1]), signs]).T * b


def worst_indices(values: FloatArray, k: int) -> NDArray[np.intp]:
    """Indices of the ``k`` largest values, largest first (the refinement's starts)."""
    k = min(k, values.shape[0])
    idx = np.argpartition(-values, k - 1)[:k]
    return np.asarray(idx[np.argsort(-values[idx])], dtype=np.intp)


def refine_extreme(
    objective: Callable[[FloatArray], float],
    starts: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    *,
    maxiter: int = 30,
) -> tuple[float, FloatArray]:
    """Minimise ``objective`` by L-BFGS-B in the box from each start; return the best.

    Args:
        objective: scalar function of q [rad] to minimise (negate to maximise).
        starts: start configurations, shape (k, nv) [rad].
        lower: lower corner of the box [rad].
        upper: upper corner of the box [rad].
        maxiter: iteration limit per start.

    Returns:
        ``(value, q)`` of the smallest value found (never worse than the best start).
    """
    from scipy.optimize import minimize

    box = list(zip(lower.tolist(), upper.tolist(), strict=True))
    best_q = np.array(starts[0], dtype=np.float64)
    best = objective(best_q)
    for q0 in starts:
        f0 = objective(q0)
        if f0 < best:
            best, best_q = f0, np.array(q0, dtype=np.float64)
        res = minimize(
            objective,
            q0,
            method="L-BFGS-B",
            bounds=box,
            options={"maxiter": maxiter, "eps": 1e-7},
        )
        # Clip: finite-difference steps may leave the box by eps.
        q = np.clip(np.asarray(res.x, dtype=np.float64), lower, upper)
        f = objective(q)
        if f < best:
            best, best_q = f, q
    return float(best), best_q
