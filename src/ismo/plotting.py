"""Figures in the style of the paper's Figs. 2 and 5–7 (needs the extra ``ismo[plot]``).

Every figure is drawn with the non-interactive Agg backend, so it renders headless.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ismo.errors import InvalidParameterError, MissingDependencyError

if TYPE_CHECKING:
    from ismo.observers.base import ObserverResult

__all__ = ["check_figure_path", "figure_formats", "plot_estimates"]


def _matplotlib() -> Any:
    try:
        import matplotlib
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise MissingDependencyError(
            "Plotting needs matplotlib; install it with: pip install 'ismo[plot]'."
        ) from exc
    return matplotlib


def _pyplot() -> Any:
    matplotlib = _matplotlib()
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _pgf_tex() -> tuple[str, bool]:
    """The TeX program matplotlib's PGF output runs, and whether it is on PATH."""
    import matplotlib

    tex = str(matplotlib.rcParams["pgf.texsystem"])
    return tex, shutil.which(tex) is not None


def figure_formats() -> dict[str, str]:
    """The figure formats matplotlib can write here, by suffix (needs the extra ``ismo[plot]``).

    These are matplotlib's supported file types, less ``pgf`` when the TeX program of
    ``rcParams["pgf.texsystem"]`` is not on PATH (matplotlib measures the text of a PGF
    figure with it). Only matplotlib itself is imported, not pyplot, and nothing is drawn.

    Returns:
        Description of each format, keyed by the lower-case suffix without the dot
        (``"png"``, ``"pdf"``, ``"svg"``, ...), sorted by suffix.

    Raises:
        MissingDependencyError: matplotlib is not installed.
    """
    _matplotlib()
    from matplotlib.backend_bases import FigureCanvasBase

    formats: dict[str, str] = dict(FigureCanvasBase.get_supported_filetypes())
    if "pgf" in formats and not _pgf_tex()[1]:
        del formats["pgf"]
    return dict(sorted(formats.items()))


def check_figure_path(path: str | Path, *, what: str = "Figure path") -> Path:
    """Check that a figure can be written to ``path``, before any work is done.

    The suffix (case-insensitive) must be a format of :func:`figure_formats`.

    Args:
        path: the figure file to be written.
        what: how the messages name the path, e.g. ``"--plot"`` for a command-line option.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        InvalidParameterError: ``path`` is a directory, or has no suffix, or a suffix that
            is not a format matplotlib can write; the message lists the valid suffixes.
        MissingDependencyError: matplotlib is not installed, or the suffix is ``.pgf`` and
            the TeX program is not on PATH.
    """
    out = Path(path)
    formats = figure_formats()
    valid = ", ".join(f".{ext}" for ext in formats)
    if out.is_dir():
        raise InvalidParameterError(
            f"{what} {str(out)!r} is a directory; give a file name in it, e.g. "
            f"{str(out / 'figure.png')!r}."
        )
    suffix = out.suffix.lower()
    if not suffix:
        raise InvalidParameterError(
            f"{what} {str(out)!r} has no file suffix, so the figure format is unknown; end "
            f"it in one of {valid} (e.g. {str(out.with_suffix('.png'))!r})."
        )
    if suffix == ".pgf" and "pgf" not in formats:
        raise MissingDependencyError(
            f"{what} {str(out)!r}: a .pgf figure needs the TeX program {_pgf_tex()[0]!r}, "
            f"which is not on PATH; install a TeX distribution or use one of {valid}."
        )
    if suffix[1:] not in formats:
        raise InvalidParameterError(
            f"{what} {str(out)!r} has the suffix {out.suffix!r}, which matplotlib cannot "
            f"write; use one of {valid} (e.g. {str(out.with_suffix('.png'))!r})."
        )
    return out


def _clip_to(ax: Any, truth: NDArray[np.float64]) -> None:
    """Scale the y axis to the given values (truth and estimate), padded; NaN ignored."""
    lo, hi = float(np.nanmin(truth)), float(np.nanmax(truth))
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
        path: output file; the format follows the suffix (``.png``, ``.pdf``, ``.svg``, or
            any other of :func:`figure_formats`).
        tau_ext_true: true external torque, shape (N, nv) [N m].
        velocity_true: true joint velocity, shape (N, nv) [rad/s].
        title: figure title.
        joints: joint indices to draw (default all).

    Returns:
        The path written.

    Raises:
        InvalidParameterError: ``path`` is a directory or its suffix is not a figure format
            (checked before anything is drawn; see :func:`check_figure_path`).
        MissingDependencyError: matplotlib is not installed (or TeX, for ``.pgf``).
    """
    out = check_figure_path(path)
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
            # the axis holds the truth and the estimate (a zero truth must not hide it)
            _clip_to(ax, np.concatenate([tau_ext_true[:, j], result.tau_ext[:, j]]))
        ax = axes[row, 1]
        if velocity_true is not None:
            ax.plot(t, velocity_true[:, j], "k-", lw=1.2, label=r"$\dot q$ (truth)")
        ax.plot(t, result.velocity[:, j], "b--", lw=1.0, label=r"$\hat x_2$ (estimate)")
        ax.set_ylabel("velocity [rad/s]")
        if velocity_true is not None:
            _clip_to(ax, np.concatenate([velocity_true[:, j], result.velocity[:, j]]))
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
    try:
        fig.tight_layout()
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=110)
    finally:
        plt.close(fig)
    return out
