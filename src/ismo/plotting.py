"""Figures in the style of the paper's Figs. 2 and 5–7 (needs the extra ``ismo[plot]``).

Every figure is drawn with the non-interactive Agg backend, so it renders headless.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ismo._types import FloatArray
from ismo._validation import nonnegative_scalar
from ismo.errors import InvalidParameterError, MissingDependencyError

if TYPE_CHECKING:
    from ismo.observers.base import ObserverResult

__all__ = ["check_figure_path", "figure_formats", "fit_y_limits", "plot_estimates"]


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
        what: how the messages name the path, e.g. ``"--plot"`` for a command-line option;
            a command-line flag is also the errors' ``name``, anything else names ``path``.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        InvalidParameterError: ``path`` is a directory, or has no suffix, or a suffix that
            is not a format matplotlib can write; the message lists the valid suffixes.
        MissingDependencyError: matplotlib is not installed, or the suffix is ``.pgf`` and
            the TeX program is not on PATH.
    """
    out = Path(path)
    name = what if what.startswith("--") else "path"
    formats = figure_formats()
    valid = ", ".join(f".{ext}" for ext in formats)
    if out.is_dir():
        raise InvalidParameterError(
            f"{what} {str(out)!r} is a directory; give a file name in it, e.g. "
            f"{str(out / 'figure.png')!r}.",
            name=name,
            value=path,
        )
    suffix = out.suffix.lower()
    if not suffix:
        raise InvalidParameterError(
            f"{what} {str(out)!r} has no file suffix, so the figure format is unknown; end "
            f"it in one of {valid} (e.g. {str(out.with_suffix('.png'))!r}).",
            name=name,
            value=path,
        )
    if suffix == ".pgf" and "pgf" not in formats:
        raise MissingDependencyError(
            f"{what} {str(out)!r}: a .pgf figure needs the TeX program {_pgf_tex()[0]!r}, "
            f"which is not on PATH; install a TeX distribution or use one of {valid}."
        )
    if suffix[1:] not in formats:
        raise InvalidParameterError(
            f"{what} {str(out)!r} has the suffix {out.suffix!r}, which matplotlib cannot "
            f"write; use one of {valid} (e.g. {str(out.with_suffix('.png'))!r}).",
            name=name,
            value=path,
        )
    return out


#: Fraction of the data span added above and below it by :func:`fit_y_limits`.
Y_PAD = 0.08
#: gid of the markers :func:`fit_y_limits` draws where a curve leaves the axes.
CLIP_GID = "clipped"


def fit_y_limits(
    ax: Any,
    t: FloatArray,
    curves: list[tuple[FloatArray, str]],
    *,
    transient: float = 0.0,
) -> int:
    """Set the y-limits of ``ax`` to show every curve, marking what still falls outside.

    The limits span every curve's samples at t ≥ t[0] + ``transient`` (padded by
    :data:`Y_PAD` of the span; a flat curve still gets a usable range). Samples in the
    first ``transient`` seconds, e.g. an observer's start-up transient from x̂(0) ≠ x(0),
    do not widen the axes; where one lies outside, a triangle at the axis edge (gid
    :data:`CLIP_GID`, in the curve's colour) marks each off-scale stretch, so nothing
    is hidden silently.

    Args:
        ax: the matplotlib axes.
        t: sample times [s], shape (N,).
        curves: (values of shape (N,), colour) of each curve drawn on ``ax``.
        transient: start-up time not used to fit the limits [s].

    Returns:
        The number of off-scale stretches marked.
    """
    tt = np.asarray(t, dtype=float)
    fit = tt >= tt[0] + transient
    values = [np.asarray(y, dtype=float) for y, _ in curves]
    pool = np.concatenate([y[fit & np.isfinite(y)] for y in values])
    if pool.size == 0:
        pool = np.concatenate([y[np.isfinite(y)] for y in values] + [np.zeros(1)])
    lo, hi = float(pool.min()), float(pool.max())
    span = max(hi - lo, 0.05 * max(abs(lo), abs(hi)), 1e-3)
    lo, hi = lo - Y_PAD * span, hi + Y_PAD * span
    ax.set_ylim(lo, hi)
    edge = ax.get_xaxis_transform()  # x in data, y in axes coordinates
    marked = 0
    for y, colour in zip(values, (c for _, c in curves), strict=True):
        for side, out, marker, ypos in ((1, y > hi, "^", 1.0), (-1, y < lo, "v", 0.0)):
            if not out.any():
                continue
            # One marker per contiguous off-scale stretch, at its most extreme sample.
            edges = np.flatnonzero(np.diff(np.r_[0, out.astype(np.int8), 0]))
            xs = []
            for a, b in zip(edges[::2], edges[1::2], strict=True):
                k = a + int(np.argmax(side * y[a:b]))
                xs.append(tt[k])
            ax.plot(
                xs,
                [ypos] * len(xs),
                ls="none",
                marker=marker,
                ms=7,
                color=colour,
                transform=edge,
                clip_on=False,
                zorder=5,
                gid=CLIP_GID,
                label="_off-scale",
            )
            marked += len(xs)
    return marked


def plot_estimates(
    result: ObserverResult,
    path: str | Path,
    *,
    tau_ext_true: FloatArray | None = None,
    velocity_true: FloatArray | None = None,
    title: str = "",
    joints: list[int] | None = None,
    transient: float = 0.0,
) -> Path:
    """Write a figure with one row per joint: d̂_ext, x̂2 and s, against truth if given.

    The y-limits of every panel contain the truth and the whole estimate except its first
    ``transient`` seconds; an estimate sample outside them is marked by a triangle at the
    axis edge (:func:`fit_y_limits`). The truth is drawn over the estimate, so it stays
    visible inside a chattering one. The legend sits below the panels, outside every
    axes, and the title above the column headings.

    Args:
        result: the observer result to draw.
        path: output file; the format follows the suffix (``.png``, ``.pdf``, ``.svg``, or
            any other of :func:`figure_formats`).
        tau_ext_true: true external torque, shape (N, nv) [N m].
        velocity_true: true joint velocity, shape (N, nv) [rad/s].
        title: figure title.
        joints: joint indices to draw (default all).
        transient: start-up time whose estimates may fall off-scale (marked) [s], e.g.
            the 0.1 s of the reproduction's x̂1(0) = 0 start; 0 shows everything.

    Returns:
        The path written.

    Raises:
        InvalidParameterError: ``path`` is a directory or its suffix is not a figure format
            (checked before anything is drawn; see :func:`check_figure_path`), or
            ``transient`` is negative.
        MissingDependencyError: matplotlib is not installed (or TeX, for ``.pgf``).
    """
    out = check_figure_path(path)
    transient = nonnegative_scalar("transient", transient)
    plt = _pyplot()
    idx = list(range(result.velocity.shape[1])) if joints is None else list(joints)
    fig, axes = plt.subplots(
        len(idx),
        3,
        figsize=(13, 2.6 * len(idx) + 0.8),
        squeeze=False,
        layout="constrained",
    )
    t = result.t
    handles: dict[str, Any] = {}
    clipped = False

    def keep(line: Any) -> None:
        handles.setdefault(line.get_label(), line)

    for row, j in enumerate(idx):
        name = result.joint_names[j] if j < len(result.joint_names) else f"joint {j}"
        for col, (est, truth, colour, labels, ylabel) in enumerate(
            (
                (
                    result.tau_ext[:, j],
                    None if tau_ext_true is None else tau_ext_true[:, j],
                    "r",
                    (r"$d_{ext}$ (truth)", r"$\hat d_{ext}$ (estimate)"),
                    f"{name}\nexternal torque [N m]",
                ),
                (
                    result.velocity[:, j],
                    None if velocity_true is None else velocity_true[:, j],
                    "b",
                    (r"$\dot q$ (truth)", r"$\hat x_2$ (estimate)"),
                    "velocity [rad/s]",
                ),
            )
        ):
            ax = axes[row, col]
            curves = [(est, colour)]
            keep(ax.plot(t, est, "--", color=colour, lw=0.9, label=labels[1], zorder=2)[0])
            if truth is not None:
                keep(ax.plot(t, truth, "k-", lw=1.2, label=labels[0], zorder=3)[0])
                curves.append((truth, "k"))
            fit_y_limits(ax, t, curves, transient=transient)
            ax.set_ylabel(ylabel)
        ax = axes[row, 2]
        keep(ax.plot(t, result.sliding[:, j], "g-", lw=1.0, label="$s$")[0])
        fit_y_limits(ax, t, [(result.sliding[:, j], "g")], transient=transient)
        ax.set_ylabel("switching function s [rad]")
        for ax in axes[row]:
            ax.grid(True, alpha=0.3)
            ax.set_xlabel("time [s]")
            clipped = clipped or any(ln.get_gid() == CLIP_GID for ln in ax.get_lines())
    axes[0, 0].set_title("(a) external joint torque")
    axes[0, 1].set_title("(b) joint velocity")
    axes[0, 2].set_title("(c) switching function")
    if clipped:
        proxy = plt.Line2D([], [], ls="none", marker="^", ms=7, color="0.3")
        handles["off-scale, clipped (marked at the edge)"] = proxy
    fig.legend(
        list(handles.values()),
        list(handles),
        loc="outside lower center",
        ncols=min(len(handles), 6),
        fontsize=9,
    )
    if title:
        fig.suptitle(title)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=110)
    finally:
        plt.close(fig)
    return out
