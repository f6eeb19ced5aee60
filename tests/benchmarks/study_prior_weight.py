"""How to choose the prior weight λ of ``identify`` without the validation windows.

A study behind tests/benchmarks/README.md (issue 14, "Prior weight"), not a benchmark
with a target. On the Gaz et al. log (read with ``repair_timestamps="velocity"``) it

1. finds the trajectory's period T from q (the lag that minimises the RMS of
   q(t + T) − q(t));
2. runs K-fold cross-validation on the *fitted* samples of each split, in blocks of the
   phase (t mod T), so that a block and its replay are held out together, for a grid of
   λ, with a linear surrogate of the fit (weighted least squares on the base regressor
   and the friction columns with the same prior as ``identify``, no consistency map);
3. prints the λ it picks and, for reference, the surrogate's validation RMS at each λ;
4. with ``--evidence``, also the λ that maximises the Bayesian evidence of the same
   surrogate on the fitted samples (the prior as a Gaussian of precision λ/s², the
   friction flat), with the residual's variance as measured and inflated by fs / 2B for
   the samples that the filter's band B makes dependent.

Run: ``python tests/benchmarks/study_prior_weight.py --data DIR/rbt_log``
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np

import ismo
from ismo.identification.identify import (
    IdentificationSettings,
    _prior_scales,
    _solve_gram,
    prepare_data,
)
from ismo.identification.regressor import (
    base_parameters,
    friction_regressor,
    joint_torque_regressor,
    standard_parameters,
)

PHASE = (9.4, 13.4)
WEIGHTS = (1e1, 1e2, 1e3, 1e4, 3e4, 1e5, 3e5, 1e6)


def period_of(t: np.ndarray, q: np.ndarray, shortest: float = 2.0) -> tuple[float, float]:
    """The lag T [s] minimising RMS(q(t + T) − q(t)), and that RMS over q's RMS spread [-]."""
    dt = float(np.median(np.diff(t)))
    best = (np.inf, 0.0)
    for lag in range(int(shortest / dt), q.shape[0] - int(shortest / dt)):
        d = float(np.sqrt(np.mean((q[lag:] - q[:-lag]) ** 2)))
        best = min(best, (d, lag * dt))
    return best[1], best[0] / float(np.sqrt(np.mean(q.std(axis=0) ** 2)))


def main() -> int:
    """Print the period, the cross-validated λ per split and the surrogate's figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True, help="the Gaz rbt_log folder")
    parser.add_argument("--blocks", type=int, nargs="+", default=[4, 6, 10])
    parser.add_argument("--evidence", action="store_true", help="also the evidence's λ")
    args = parser.parse_args()
    robot = ismo.Robot.from_example_robot_data("panda").without_subtree("panda_hand")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        log = ismo.read_log(
            args.data, robot, format="gaz", repair_timestamps="velocity", allow_gaps=True
        )
    data, _ = prepare_data(log, IdentificationSettings())
    t = data.t
    period, spread = period_of(t, data.q)
    print(f"period {period:.2f} s (replay RMS / spread of q: {spread:.3f})")
    y = joint_torque_regressor(robot, data.q, data.velocity, data.acceleration)
    yf = friction_regressor(data.velocity, 0.02, sign=data.sign)
    x_all = np.concatenate([y, yf], axis=2)
    pi0 = standard_parameters(robot)
    scales = _prior_scales(pi0)
    cols = np.concatenate([base_parameters(robot).independent, np.arange(70, x_all.shape[2])])

    def solve(
        rows: np.ndarray, lam: float, inflate: float = 1.0
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The surrogate fitted on ``rows`` with weight ``lam``: θ̂, A, b and AᵀA + P_λ.

        A and b are the regressor and τ whitened per joint by the residual std of an
        unweighted fit (times √``inflate``); P_λ is the prior's precision, λ/s² on the 70
        standard parameters and zero on the friction columns.
        """
        c = _solve_gram(x_all[rows][:, :, cols].reshape(-1, cols.size), data.tau[rows].ravel())
        sigma = np.sqrt(np.mean((data.tau[rows] - x_all[rows][:, :, cols] @ c) ** 2, axis=0))
        sigma = sigma * np.sqrt(inflate)
        a = (x_all[rows] / sigma[None, :, None]).reshape(-1, x_all.shape[2])
        b = (data.tau[rows] / sigma).ravel()
        p = np.zeros((x_all.shape[2],) * 2)
        p[:70, :70] = np.diag(lam / scales**2)
        r = np.zeros(x_all.shape[2])
        r[:70] = lam * pi0 / scales**2
        g = a.T @ a
        h = g + p + 1e-10 * np.max(np.diag(g)) * np.eye(g.shape[0])
        return np.linalg.solve(h, a.T @ b + r), a, b, h

    def evidence(rows: np.ndarray, lam: float, inflate: float) -> float:
        """Log evidence of the surrogate on ``rows`` at prior weight ``lam``, up to a constant.

        log p(τ | λ) = −½ (χ² + λ‖(θ̂ − θ₀)/s‖²) − ½ log det(AᵀA + P_λ) + ½·70·log λ with A
        the whitened regressor (noise std σ_j·√``inflate`` per joint); the friction's flat
        prior adds a constant.
        """
        theta, a, b, h = solve(rows, lam, inflate)
        chi2 = float(np.sum((b - a @ theta) ** 2))
        chi2 += lam * float(np.sum(((theta[:70] - pi0) / scales) ** 2))
        return -0.5 * chi2 - 0.5 * float(np.linalg.slogdet(h)[1]) + 35.0 * float(np.log(lam))

    def fit(rows: np.ndarray, lam: float) -> np.ndarray:
        """Per-sample error of the linear surrogate fitted on ``rows`` with weight ``lam``."""
        return data.tau - x_all @ solve(rows, lam)[0]

    for label, val in (
        ("time split", t >= t[0] + 0.7 * (t[-1] - t[0])),
        ("phase split", (t >= PHASE[0]) & (t <= PHASE[1])),
    ):
        train = ~val
        if args.evidence:
            grid = 10.0 ** (np.arange(0, 29) / 4.0)
            dependent = 1.0 / (2.0 * IdentificationSettings().cutoff * np.median(np.diff(t)))
            for inflate in (1.0, dependent):
                ev = [evidence(train, float(lam), inflate) for lam in grid]
                print(f"{label}: the evidence (noise variance × {inflate:.3g}) picks "
                      f"λ = {grid[int(np.argmax(ev))]:.3g}")  # fmt: skip
        phase = (t - t[0]) % period
        for k in args.blocks:
            edges = np.quantile(phase[train], np.linspace(0.0, 1.0, k + 1))
            edges[-1] = np.inf
            scores = []
            for lam in WEIGHTS:
                sse, count = np.zeros(robot.nv), 0
                for i in range(k):
                    hold = train & (phase >= edges[i]) & (phase < edges[i + 1])
                    err = fit(train & ~hold, lam)
                    sse += np.sum(err[hold] ** 2, axis=0)
                    count += int(hold.sum())
                scores.append(float(np.sqrt(sse / count).mean()))
            pick = WEIGHTS[int(np.argmin(scores))]
            print(f"{label}, {k} phase blocks: CV mean RMS "
                  + ", ".join(f"{w:g}: {s:.4f}" for w, s in zip(WEIGHTS, scores, strict=True))
                  + f" -> λ = {pick:g}")  # fmt: skip
        for lam in WEIGHTS:
            rv = np.sqrt(np.mean(fit(train, lam)[val] ** 2, axis=0))
            print(f"  surrogate at λ = {lam:g}: validation mean {rv.mean():.4f}, "
                  f"worst {rv.max():.3f}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
