"""Figures in the style of the paper's Figs. 2 and 5–7 (needs the extra ``ismo[plot]``).

Every figure is drawn with the non-interactive Agg backend, so it renders headless.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ismo.errors import MissingDependencyError

if TYPE_CHECKING:
    from ismo.observers.base import ObserverResult

__all__ = ["plot_estimates"]


def _pyplot() -> Any:
    try:
        import matplotlib
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise MissingDependencyError(
            "Plotting needs matplotlib; install it with: pip install 'ismo[plot]'."
        ) from exc
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _clip_to(ax: Any, truth: NDArray[np.float64]) -> None:
    """Scale the y axis to the truth, so an initial transient does not flatten the plot."""
    lo, hi = float(np.min(truth)), float(np.max(truth))
    # A flat truth (e.g. a joint the contact force does not load) still gets a usable range.
    span = max(hi - lo, 0.05 * max(abs(lo), abs(hi)), 1e-3)
    pad = 0.3 * span
    ax.set_ylim(lo - pad, hi + pad)


def plot_estimates(
    result: ObserverResult,
    path: str | Path,
    *,
    tau_ext_true: NDArray[np.float64] | None = None,
    velocity_true: NDArray[np.float64] | None = None,
    title: str = "",
    joints: list[int] | None = None,
) -> Path:
    """Write a figure with one row per joint: d̂_ext, x̂2 and s, against truth if given.

    Args:
        result: the observer result to draw.
        path: output file (PNG, PDF or SVG by suffix).
        tau_ext_true: true external torque, shape (N, nv) [N m].
        velocity_true: true joint velocity, shape (N, nv) [rad/s].
        title: figure title.
        joints: joint indices to draw (default all).

    Returns:
        The path written.
    """
    plt = _pyplot()
    idx = list(range(result.velocity.shape[1])) if joints is None else list(joints)
    fig, axes = plt.subplots(len(idx), 3, figsize=(13, 2.6 * len(idx) + 0.8), squeeze=False)
    t = result.t
    for row, j in enumerate(idx):
        name = result.joint_names[j] if j < len(result.joint_names) else f"joint {j}"
        ax = axes[row, 0]
        if tau_ext_true is not None:
            ax.plot(t, tau_ext_true[:, j], "k-", lw=1.2, label="$d_{ext}$ (truth)")
        ax.plot(t, result.tau_ext[:, j], "r--", lw=1.0, label=r"$\hat d_{ext}$ (estimate)")
        ax.set_ylabel(f"{name}\nexternal torque [N m]")
        if tau_ext_true is not None:
            _clip_to(ax, tau_ext_true[:, j])
        ax = axes[row, 1]
        if velocity_true is not None:
            ax.plot(t, velocity_true[:, j], "k-", lw=1.2, label=r"$\dot q$ (truth)")
        ax.plot(t, result.velocity[:, j], "b--", lw=1.0, label=r"$\hat x_2$ (estimate)")
        ax.set_ylabel("velocity [rad/s]")
        if velocity_true is not None:
            _clip_to(ax, velocity_true[:, j])
        ax = axes[row, 2]
        ax.plot(t, result.sliding[:, j], "g-", lw=1.0, label="$s$")
        ax.set_ylabel("switching function s [rad]")
        for ax in axes[row]:
            ax.grid(True, alpha=0.3)
            ax.set_xlabel("time [s]")
        if row == 0:
            for ax in axes[row]:
                ax.legend(loc="upper right", fontsize=8)
    axes[0, 0].set_title("(a) external joint torque")
    axes[0, 1].set_title("(b) joint velocity")
    axes[0, 2].set_title("(c) switching function")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
