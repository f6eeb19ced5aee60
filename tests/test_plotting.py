"""Tests of ismo.plotting: plot_estimates output and contents, figure_formats, path checks.

test_cli.py already covers check_figure_path's case-insensitive suffix, an unknown suffix
and .pgf without TeX; the CLI's --plot errors are tested there too.
"""

from __future__ import annotations

import dataclasses
import shutil
import struct
import subprocess
import sys

import numpy as np
import pytest

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402

import ismo  # noqa: E402
import ismo.plotting as plotting  # noqa: E402
from _helpers import (  # noqa: E402
    assert_curves_inside_axes,
    assert_legends_clear_of_data,
    assert_title_clear_of_headings,
)
from ismo.errors import InvalidParameterError  # noqa: E402
from ismo.plotting import check_figure_path, figure_formats, plot_estimates  # noqa: E402
from ismo.sim.scenarios import paper_scenario  # noqa: E402

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def run() -> ismo.SimulationResult:
    return paper_scenario("sin", duration=0.3, onsets=(0.1,)).run(substeps=2)


@pytest.fixture(scope="module")
def result(paper_arm, run) -> ismo.ObserverResult:
    obs = ismo.IntegralSlidingModeObserver(paper_arm, ismo.ISMOGains.paper(), dt=run.dt)
    return obs.estimate(run.q, run.tau)


@pytest.fixture
def figures(monkeypatch) -> list:
    """Keep every figure plot_estimates closes, so its contents can be inspected."""
    kept: list = []
    close = plt.close

    def keep(fig=None):
        kept.append(fig)
        close(fig)

    monkeypatch.setattr(plt, "close", keep)
    return kept


def _fitted(*curves: np.ndarray, t: np.ndarray | None = None, transient: float = 0.0):
    """The y range documented in fit_y_limits: the curves' span with Y_PAD padding."""
    pool = np.concatenate([c if t is None else c[t >= t[0] + transient] for c in curves])
    lo, hi = float(pool.min()), float(pool.max())
    span = max(hi - lo, 0.05 * max(abs(lo), abs(hi)), 1e-3)
    return lo - plotting.Y_PAD * span, hi + plotting.Y_PAD * span


# ------------------------------------------------------------------ files
def test_plot_estimates_writes_a_png_of_the_documented_size(result, run, tmp_path):
    out = plot_estimates(
        result, tmp_path / "est.png", tau_ext_true=run.tau_ext, velocity_true=run.velocity
    )
    assert out == tmp_path / "est.png"
    data = out.read_bytes()
    assert data[:8] == PNG_SIGNATURE
    # IHDR: figsize (13, 2.6 n + 0.8) inches at 110 dpi, n = 3 joint rows.
    assert data[12:16] == b"IHDR"
    width, height = struct.unpack(">II", data[16:24])
    assert (width, height) == (round(13 * 110), round((2.6 * 3 + 0.8) * 110))
    assert len(data) > 10_000


@pytest.mark.parametrize(
    ("name", "check"),
    [
        ("a/b/fig.PDF", lambda data: data.startswith(b"%PDF-")),
        ("fig.Svg", lambda data: b"<svg" in data[:2000]),
    ],
)
def test_format_follows_the_suffix_in_any_case(result, tmp_path, name, check):
    out = plot_estimates(result, tmp_path / name, joints=[0])
    assert out.is_file() and check(out.read_bytes())  # parent folders are created


@pytest.mark.parametrize(
    ("name", "fragment"),
    [(".", "is a directory"), ("est", "no file suffix"), ("est.txt", "'.txt'")],
)
def test_bad_path_is_refused_before_anything_is_drawn(
    result, tmp_path, monkeypatch, name, fragment
):
    def no_drawing():
        raise AssertionError("pyplot was reached")

    monkeypatch.setattr(plotting, "_pyplot", no_drawing)
    before = sorted(tmp_path.iterdir())
    with pytest.raises(InvalidParameterError, match=fragment) as info:
        plot_estimates(result, tmp_path / name)
    assert ".png" in str(info.value)  # the message suggests a valid format
    assert sorted(tmp_path.iterdir()) == before


# ------------------------------------------------------------------ contents
def test_figure_draws_each_selected_joint_against_truth(result, run, tmp_path, figures):
    joints = [2, 0]
    plot_estimates(
        result,
        tmp_path / "f.png",
        tau_ext_true=run.tau_ext,
        velocity_true=run.velocity,
        title="Section IV",
        joints=joints,
    )
    (fig,) = figures
    assert fig.get_suptitle() == "Section IV"
    axes = np.array(fig.axes).reshape(len(joints), 3)
    for row, j in enumerate(joints):
        torque, velocity, sliding = axes[row]
        assert torque.get_ylabel().startswith(result.joint_names[j] + "\n")
        estimate, truth = torque.get_lines()[:2]
        np.testing.assert_array_equal(truth.get_xdata(), result.t)
        np.testing.assert_array_equal(truth.get_ydata(), run.tau_ext[:, j])
        np.testing.assert_array_equal(estimate.get_ydata(), result.tau_ext[:, j])
        assert truth.get_zorder() > estimate.get_zorder()  # the truth stays visible
        # The axes hold the truth and the whole estimate (transient=0 by default).
        np.testing.assert_allclose(
            torque.get_ylim(), _fitted(run.tau_ext[:, j], result.tau_ext[:, j])
        )
        estimate, truth = velocity.get_lines()[:2]
        np.testing.assert_array_equal(truth.get_ydata(), run.velocity[:, j])
        np.testing.assert_array_equal(estimate.get_ydata(), result.velocity[:, j])
        np.testing.assert_allclose(
            velocity.get_ylim(), _fitted(run.velocity[:, j], result.velocity[:, j])
        )
        (s,) = sliding.get_lines()
        np.testing.assert_array_equal(s.get_ydata(), result.sliding[:, j])


def test_without_truth_only_estimates_are_drawn(result, tmp_path, figures):
    plot_estimates(result, tmp_path / "f.png", joints=[1])
    (fig,) = figures
    assert len(fig.axes) == 3
    torque, velocity, _ = fig.axes
    (line,) = torque.get_lines()
    np.testing.assert_array_equal(line.get_ydata(), result.tau_ext[:, 1])
    assert len(velocity.get_lines()) == 1
    assert fig.get_suptitle() == ""  # no title given


def test_flat_truth_and_estimate_still_get_a_usable_y_range(result, tmp_path, figures):
    # span = max(0, 0.05 |level|, 1e-3), padded by Y_PAD on each side.
    levels, spans = np.array([0.0, 10.0, -4.0]), [1e-3, 0.5, 0.2]
    flat = np.tile(levels, (len(result), 1))
    same = dataclasses.replace(result, tau_ext=flat.copy())
    plot_estimates(same, tmp_path / "f.png", tau_ext_true=flat)
    axes = np.array(figures[0].axes).reshape(3, 3)
    pad = plotting.Y_PAD
    for row, (level, span) in enumerate(zip(levels, spans, strict=True)):
        lo, hi = axes[row, 0].get_ylim()
        assert lo == pytest.approx(level - pad * span) and hi == pytest.approx(level + pad * span)


def test_an_estimate_is_shown_where_the_truth_is_zero(result, tmp_path, figures):
    # Fitted to the truth alone, a zero truth hid the whole estimate.
    zero = np.zeros_like(result.tau_ext)
    plot_estimates(result, tmp_path / "f.png", tau_ext_true=zero, velocity_true=zero)
    (fig,) = figures
    assert_curves_inside_axes(fig)
    torque = fig.axes[0]
    lo, hi = torque.get_ylim()
    assert lo <= result.tau_ext[:, 0].min() and result.tau_ext[:, 0].max() <= hi


@pytest.fixture(scope="module")
def square(paper_arm):
    """A square pulse from x̂(0) = 0: a start-up transient and three jumps."""
    sim = paper_scenario("square", duration=1.2, onsets=(0.2, 0.8)).run(substeps=2)
    obs = ismo.IntegralSlidingModeObserver(paper_arm, ismo.ISMOGains.paper(), dt=sim.dt)
    z = np.zeros(paper_arm.nv)
    return sim, obs.estimate(sim.q, sim.tau, q0_hat=z, v0_hat=z)


def test_transient_is_clipped_only_with_a_visible_marker(square, tmp_path, figures):
    sim, res = square
    plot_estimates(
        res, tmp_path / "f.png", tau_ext_true=sim.tau_ext, velocity_true=sim.velocity, transient=0.1
    )
    (fig,) = figures
    assert_curves_inside_axes(fig)
    torque = fig.axes[0]
    # The start-up spike is off-scale and marked; after 0.1 s everything is inside.
    np.testing.assert_allclose(
        torque.get_ylim(), _fitted(sim.tau_ext[:, 0], res.tau_ext[:, 0], t=res.t, transient=0.1)
    )
    marks = [ln for ln in torque.get_lines() if ln.get_gid() == plotting.CLIP_GID]
    assert marks and all(np.all(np.asarray(m.get_xdata()) < 0.1) for m in marks)
    assert "off-scale" in " ".join(t.get_text() for t in fig.legends[0].get_texts())


def test_square_figure_keeps_legend_off_the_data_and_title_off_the_headings(
    square, tmp_path, figures
):
    sim, res = square
    plot_estimates(
        res,
        tmp_path / "f.png",
        tau_ext_true=sim.tau_ext,
        velocity_true=sim.velocity,
        title="Paper arm, disturbance (55) (square), implicit discretisation",
        transient=0.1,
    )
    (fig,) = figures
    assert_legends_clear_of_data(fig)
    assert_title_clear_of_headings(fig)


def test_title_clears_the_headings_of_a_tall_figure(result, run, tmp_path, figures):
    # Seven rows, like the Panda: tight_layout put the suptitle on "(b) joint velocity".
    plot_estimates(
        result,
        tmp_path / "f.png",
        tau_ext_true=run.tau_ext,
        velocity_true=run.velocity,
        title="Panda: ISMO d̂_ext vs true Jᵀ F",
        joints=[0, 1, 2, 0, 1, 2, 0],
    )
    (fig,) = figures
    assert_title_clear_of_headings(fig)
    assert_legends_clear_of_data(fig)
    assert_curves_inside_axes(fig)


def test_fit_y_limits_refuses_a_negative_transient(result, tmp_path):
    with pytest.raises(InvalidParameterError, match="transient"):
        plot_estimates(result, tmp_path / "f.png", transient=-1.0)


# ------------------------------------------------------------------ formats and paths
def test_figure_formats_are_matplotlibs_sorted_by_suffix(monkeypatch):
    from matplotlib.backend_bases import FigureCanvasBase

    supported = FigureCanvasBase.get_supported_filetypes()
    monkeypatch.setattr(shutil, "which", lambda name: f"/usr/bin/{name}")  # TeX "present"
    formats = figure_formats()
    assert list(formats) == sorted(supported)
    assert formats == dict(supported)
    assert all(k == k.lower() and not k.startswith(".") for k in formats)
    if "pgf" in supported:  # with TeX on PATH, .pgf is offered and passes the check
        assert check_figure_path("fig.pgf").suffix == ".pgf"


def test_check_figure_path_returns_a_path_and_uses_the_label(tmp_path):
    assert check_figure_path(str(tmp_path / "x.svg")) == tmp_path / "x.svg"
    with pytest.raises(InvalidParameterError, match=r"^Output figure .* is a directory") as info:
        check_figure_path(tmp_path, what="Output figure")
    assert repr(str(tmp_path / "figure.png")) in str(info.value)
    with pytest.raises(InvalidParameterError, match=r"^--fig .*no file suffix.*'.*x\.png'"):
        check_figure_path(tmp_path / "x", what="--fig")


def test_checking_formats_does_not_import_pyplot(tmp_path):
    code = (
        "import sys; from ismo.plotting import check_figure_path, figure_formats; "
        f"figure_formats(); check_figure_path({str(tmp_path / 'a.png')!r}); "
        "print('matplotlib' in sys.modules, 'matplotlib.pyplot' in sys.modules)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["True", "False"]
