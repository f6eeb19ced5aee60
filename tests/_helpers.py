"""Helpers shared by several test modules (not a test module itself)."""

from __future__ import annotations

import importlib.util
import inspect
import re
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest

from ismo import ObserverDivergedError, ObserverStateError


def attribute_docs(cls: type) -> dict[str, str]:
    """The entries of the Google-style ``Attributes:`` section of a class docstring."""
    section = inspect.cleandoc(cls.__doc__ or "").split("Attributes:", 1)[1]
    entries: dict[str, str] = {}
    name = ""
    for line in section.splitlines()[1:]:
        m = re.match(r"^    (\w+): (.*)$", line)
        if m:
            name = m[1]
            entries[name] = m[2]
        elif name and line.startswith("        "):
            entries[name] += " " + line.strip()
        else:
            break
    return entries


def check_divergence_at_first_crossing(
    cls: Any, robot: Any, run: Any, v0_hat_beyond: np.ndarray
) -> None:
    """``divergence_threshold`` raises at the first sample whose ‖x̂2‖ crosses it.

    Batch and streaming raise at the same sample; streaming then refuses ``update`` until
    ``reset``; an initial velocity estimate ``v0_hat_beyond`` past the threshold raises at
    sample 0.
    """
    q, tau = run.q[:100], run.tau[:100]
    threshold = 0.5  # [rad/s]; the true ‖q̇(0)‖ is 0.88 rad/s, so x̂2 must cross it
    free = cls(robot, run.dt).estimate(q, tau).velocity
    first = int(np.argmax(np.linalg.norm(free, axis=1) >= threshold))
    assert first > 0
    obs = cls(robot, run.dt, divergence_threshold=threshold)
    with pytest.raises(ObserverDivergedError, match=f"sample {first}") as info:
        obs.estimate(q, tau)
    assert info.value.step == first
    obs.reset(q[0])
    for k in range(first):
        obs.update(q[k], tau[k])
    with pytest.raises(ObserverDivergedError):
        obs.update(q[first], tau[first])
    with pytest.raises(ObserverStateError, match="reset"):
        obs.update(q[first], tau[first])
    obs.reset(q[0])
    np.testing.assert_array_equal(obs.update(q[0], tau[0]).velocity, free[0])
    with pytest.raises(ObserverDivergedError) as info:
        obs.estimate(q, tau, v0_hat=v0_hat_beyond)
    assert info.value.step == 0


# ------------------------------------------------------------------ figures
def _data_lines(ax: Any) -> list[Any]:
    """The curves of ``ax`` drawn in data coordinates (not the off-scale markers)."""
    return [ln for ln in ax.get_lines() if ln.get_transform() == ax.transData]


def assert_curves_inside_axes(fig: Any, clip_gid: str = "clipped") -> None:
    """Every sample of every curve is inside its axes' y-limits or marked off-scale.

    A sample outside the limits must belong to a contiguous off-scale stretch of its curve
    that has a marker (gid ``clip_gid``) at the same edge and at a time inside the stretch.
    """
    for ax in fig.axes:
        lo, hi = ax.get_ylim()
        markers = [ln for ln in ax.get_lines() if ln.get_gid() == clip_gid]
        for line in _data_lines(ax):
            x = np.asarray(line.get_xdata(), dtype=float)
            y = np.asarray(line.get_ydata(), dtype=float)
            for out, edge in ((y > hi, 1.0), (y < lo, 0.0)):
                at_edge = [
                    np.asarray(m.get_xdata(), dtype=float)
                    for m in markers
                    if np.all(np.asarray(m.get_ydata()) == edge)
                ]
                xs = np.concatenate(at_edge) if at_edge else np.empty(0)
                bounds = np.flatnonzero(np.diff(np.r_[0, out.astype(np.int8), 0]))
                for a, b in zip(bounds[::2], bounds[1::2], strict=True):
                    inside = (xs >= x[a]) & (xs <= x[b - 1])
                    assert inside.any(), (
                        f"{ax.get_ylabel()!r}: {line.get_label()!r} leaves the axes "
                        f"(y-limits {lo:.4g}..{hi:.4g}) on t = {x[a]:.4g}..{x[b - 1]:.4g} s "
                        "with no off-scale marker"
                    )


def _renderer(fig: Any) -> Any:
    """Lay ``fig`` out and draw it on an Agg canvas (also after ``plt.close``)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return canvas.get_renderer()


def assert_legends_clear_of_data(fig: Any) -> None:
    """No legend's box covers a plotted data point of any curve (display coordinates)."""
    renderer = _renderer(fig)
    legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
    assert legends, "the figure has no legend"
    for legend in legends:
        box = legend.get_window_extent(renderer)
        for ax in fig.axes:
            lo, hi = ax.get_ylim()
            for line in _data_lines(ax):
                xy = np.column_stack([line.get_xdata(), line.get_ydata()]).astype(float)
                xy = xy[np.isfinite(xy).all(axis=1) & (xy[:, 1] >= lo) & (xy[:, 1] <= hi)]
                px = line.get_transform().transform(xy)
                covered = (
                    (px[:, 0] >= box.x0)
                    & (px[:, 0] <= box.x1)
                    & (px[:, 1] >= box.y0)
                    & (px[:, 1] <= box.y1)
                )
                assert not covered.any(), (
                    f"the legend covers {int(covered.sum())} point(s) of "
                    f"{line.get_label()!r} in {ax.get_ylabel()!r}"
                )


def assert_title_clear_of_headings(fig: Any) -> None:
    """The figure's suptitle overlaps no axes and no axes heading."""
    renderer = _renderer(fig)
    sup = fig.get_suptitle()
    assert sup, "the figure has no suptitle"
    box = fig._suptitle.get_window_extent(renderer)
    for ax in fig.axes:
        assert not box.overlaps(ax.get_window_extent(renderer)), "suptitle overlaps an axes"
        if ax.get_title():
            heading = ax.title.get_window_extent(renderer)
            assert not box.overlaps(heading), f"suptitle overlaps {ax.get_title()!r}"


def load_script(path: Path, name: str) -> ModuleType:
    """Import a script that is not a package module (an example, a benchmark) as ``name``."""
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up here
    spec.loader.exec_module(module)
    return module


def doc_bound(page: str, phrase: str) -> float:
    """The number right after ``phrase`` in ``docs/<page>``: a bound on a measured figure.

    Tests that compute the figure check it against this bound, so the page cannot quote a
    figure the code no longer meets.
    """
    doc = Path(__file__).resolve().parents[1] / "docs" / page
    text = " ".join(doc.read_text(encoding="utf-8").split())
    m = re.search(re.escape(phrase) + r" (\d+(?:\.\d+)?e-?\d+)", text)
    assert m is not None, f"docs/{page} no longer says {phrase!r} followed by a number"
    return float(m[1])
