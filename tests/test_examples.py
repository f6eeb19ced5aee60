"""Run the example scripts in-process with short horizons."""

from __future__ import annotations

import math
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]
from types import ModuleType

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402

from _helpers import (  # noqa: E402
    assert_curves_inside_axes,
    assert_legends_clear_of_data,
    assert_title_clear_of_headings,
    load_script,
)

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
# Saved design_gains output for the Panda: skips the design's bound search (seconds) here.
PANDA_GAINS = EXAMPLES / "gains_panda.toml"


def _load(name: str) -> ModuleType:
    return load_script(EXAMPLES / f"{name}.py", f"_example_{name}")


@pytest.fixture
def figures(monkeypatch: pytest.MonkeyPatch) -> list:
    """Keep every figure the examples close, so what they show can be checked."""
    kept: list = []
    close = plt.close

    def keep(fig=None):
        kept.append(fig)
        close(fig)

    monkeypatch.setattr(plt, "close", keep)
    return kept


def _check_figures(figures: list) -> None:
    assert figures
    for fig in figures:
        assert_curves_inside_axes(fig)
        assert_legends_clear_of_data(fig)
        assert_title_clear_of_headings(fig)


def test_panda_example(tmp_path: Path, figures: list) -> None:
    panda = _load("panda")
    args = ["--duration", "1.3", "--substeps", "2", "--out", str(tmp_path)]
    summary = panda.main(args + ["--gains", str(PANDA_GAINS), "--plot-joints", "0"])
    # One push (0.6-1.1 s, 15 N) falls in the run: estimated, detected, no false contact.
    (push,) = summary["pushes"]
    assert push["force_N"] == pytest.approx(15.0)
    assert push["rms_pct"] < 20.0
    assert push["delay_ms"] <= 15.0
    det = summary["detection"]
    assert det.missed == 0 and det.false_positives == 0
    assert 0.0 < det.delays[0] < 0.05
    for fig in summary["figures"]:
        assert fig.is_file() and fig.stat().st_size > 10_000
    assert len(figures) == 2
    _check_figures(figures)


def test_admittance_example() -> None:
    adm = _load("admittance")
    summary = adm.main(
        ["--duration", "1.5", "--no-plot", "--kd-values", "50", "0.2", "--bisect", "0"]
        + ["--gains", str(PANDA_GAINS)]
    )
    for name in ("paper_arm", "panda"):
        entry = summary[name]
        y = entry["yield"]
        # It yields along the push and is on its way back at the end of the run.
        assert y["hand_motion_along_push_mm"] > 1.0
        assert y["joint_deflection_at_end_rad"] < 0.8 * y["joint_deflection_at_push_end_rad"]
        # What (57) promises: the reference yields along d̂_ext, as (57) driven by the
        # true push would, and returns; the robot's q adds the inner loop's tracking error.
        assert y["reference_along_estimate_fraction"] == 1.0
        assert y["reference_vs_ideal_57_pct"] < 5.0
        assert (
            y["reference_deflection_at_end_rad"] < 0.8 * y["reference_deflection_at_push_end_rad"]
        )
        assert y["reference_hand_motion_along_push_mm"] > 1.0
        assert entry["last_stable_kd"] == 50.0
        assert entry["first_unstable_kd"] == 0.2
        assert "figure" not in entry


def test_admittance_figure_shows_reference_yield_and_force_against_displacement(
    tmp_path: Path, figures: list
) -> None:
    adm = _load("admittance")
    case = adm.paper_arm_case()
    window = (0.2, 0.7)
    res = adm.run_case(case, 50.0, 1.2, window, 1)
    adm.plot_case(case, res, window, tmp_path)
    (fig,) = figures
    _check_figures([fig])
    axes = np.array(fig.axes).reshape(case.robot.nv, 3)
    for i in range(case.robot.nv):
        labels = [ln.get_label() for ln in axes[i, 0].get_lines()]
        assert "q_r of (57) with d̂_ext" in labels and "q_r of (57) with the true push" in labels
        # (b) plots the torque against the reference's deflection z = q_r − q_d.
        est = axes[i, 1].get_lines()[0]
        np.testing.assert_array_equal(est.get_xdata(), res.q_r[:, i] - res.q_d[:, i])
        np.testing.assert_array_equal(est.get_ydata(), res.tau_ext_hat[:, i])
    assert axes[-1, 1].get_xlabel() == "q_r − q_d [rad]"


def test_paper_arm_example(tmp_path: Path) -> None:
    paper = _load("paper_arm")
    summary = paper.main(["--duration", "0.5", "--out", str(tmp_path)])
    assert set(summary) == {"implicit", "euler"}
    for metrics in summary.values():
        assert all(isinstance(v, float) for v in metrics.values())
        assert math.isfinite(metrics["velocity_rms_rad_s"])
    assert any(tmp_path.iterdir())
    assert np.isfinite(summary["implicit"]["max_s_norm_after_0.1s"])


def test_gain_files_are_reproducible(tmp_path: Path) -> None:
    # The committed examples/gains_*.toml are make_gain_files.py's output: the same keys
    # and every number within a relative 1e-9 (the design's sampled bounds may differ in
    # the last digits between platforms and library versions; a decision of the steering).
    make = _load("make_gain_files")
    written = make.main(["--out", str(tmp_path)])
    assert [p.name for p in written] == list(make.FILES)
    for p in written:
        committed = EXAMPLES / p.name
        fresh = tomllib.loads(p.read_text(encoding="utf-8"))
        kept = tomllib.loads(committed.read_text(encoding="utf-8"))
        _assert_close(fresh, kept, f"{committed} (rerun examples/make_gain_files.py)")


def _assert_close(a: object, b: object, where: str) -> None:
    """Equal structure, strings and bools; numbers within a relative 1e-9."""
    if isinstance(a, dict) and isinstance(b, dict):
        assert sorted(a) == sorted(b), (where, sorted(set(a) ^ set(b)))
        for k in a:
            _assert_close(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list) and isinstance(b, list):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _assert_close(x, y, f"{where}[{i}]")
    elif isinstance(a, (int, float)) and not isinstance(a, bool) and isinstance(b, (int, float)):
        assert a == pytest.approx(b, rel=1e-9, abs=1e-300), where
    else:
        assert a == b, where
