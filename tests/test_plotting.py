"""Tests of ismo.plotting: plot_estimates output and contents, figure_formats, path checks.

test_cli.py already covers check_figure_path's case-insensitive suffix, an unknown suffix
and .pgf without TeX; the CLI's --plot errors are tested there too.
"""

from __future__ import annotations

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


def _clip(truth: np.ndarray) -> tuple[float, float]:
    """The y range documented in _clip_to: the values' span with 30 % padding."""
    lo, hi = float(truth.min()), float(truth.max())
    span = max(hi - lo, 0.05 * max(abs(lo), abs(hi)), 1e-3)
    return lo - 0.3 * span, hi + 0.3 * span


# ------------------------------------------------------------------ files
def test_plot_estimates_writes_a_png_of_the_documented_size(result, run, tmp_path):
    out = plot_estimates(
        result, tmp_path / "est.png", tau_ext_true=run.tau_ext, velocity_true=run.v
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
        velocity_true=run.v,
        title="Section IV",
        joints=joints,
    )
    (fig,) = figures
    assert fig.get_suptitle() == "Section IV"
    axes = np.array(fig.axes).reshape(len(joints), 3)
    for row, j in enumerate(joints):
        torque, velocity, sliding = axes[row]
        assert torque.get_ylabel().startswith(result.joint_names[j] + "\n")
        truth, estimate = torque.get_lines()
        np.testing.assert_array_equal(truth.get_xdata(), result.t)
        np.testing.assert_array_equal(truth.get_ydata(), run.tau_ext[:, j])
        np.testing.assert_array_equal(estimate.get_ydata(), result.tau_ext[:, j])
        # the axis holds the truth and the whole estimate
        both = np.concatenate([run.tau_ext[:, j], result.tau_ext[:, j]])
        np.testing.assert_allclose(torque.get_ylim(), _clip(both))
        truth, estimate = velocity.get_lines()
        np.testing.assert_array_equal(truth.get_ydata(), run.v[:, j])
        np.testing.assert_array_equal(estimate.get_ydata(), result.velocity[:, j])
        both = np.concatenate([run.v[:, j], result.velocity[:, j]])
        np.testing.assert_allclose(velocity.get_ylim(), _clip(both))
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


def test_flat_truth_axis_contains_the_estimate(result, tmp_path, figures):
    # A zero reference (a free-motion check) must not put the estimate off-scale.
    levels = np.array([0.0, 10.0, -4.0])
    flat = np.tile(levels, (len(result), 1))
    plot_estimates(result, tmp_path / "f.png", tau_ext_true=flat)
    axes = np.array(figures[0].axes).reshape(3, 3)
    for row, level in enumerate(levels):
        lo, hi = axes[row, 0].get_ylim()
        est = result.tau_ext[:, row]
        assert lo < min(level, est.min()) and hi > max(level, est.max())
        assert (lo, hi) == pytest.approx(_clip(np.concatenate([flat[:, row], est])))


def test_constant_values_still_get_a_usable_y_range(result, tmp_path, figures):
    # span = max(0, 0.05 |level|, 1e-3), padded by 30 % on each side.
    levels, spans = np.array([0.0, 10.0, -4.0]), [1e-3, 0.5, 0.2]
    flat = np.tile(levels, (len(result), 1))
    const = ismo.ObserverResult(
        t=result.t,
        velocity=result.velocity,
        tau_ext=flat.copy(),
        sliding=result.sliding,
        valid=result.valid,
        joint_names=result.joint_names,
        observer="x",
    )
    plot_estimates(const, tmp_path / "f.png", tau_ext_true=flat)
    axes = np.array(figures[0].axes).reshape(3, 3)
    for row, (level, span) in enumerate(zip(levels, spans, strict=True)):
        lo, hi = axes[row, 0].get_ylim()
        assert lo == pytest.approx(level - 0.3 * span) and hi == pytest.approx(level + 0.3 * span)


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
