"""The commanded-trajectory clock of tests/benchmarks/bench_real_logs.py (no data needed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from _helpers import load_script

BENCH = load_script(
    Path(__file__).resolve().parent / "benchmarks" / "bench_real_logs.py", "bench_real_logs"
)
TICK = 1e-3  # [s]


def _commanded(folder: Path, duration: float) -> tuple[np.ndarray, np.ndarray]:
    """A 7-joint sum-of-sines trajectory written in the Gaz layout; its q_d(t) and t grid."""
    rng = np.random.default_rng(3)
    amp = rng.uniform(0.2, 0.6, (3, 7))  # [rad]
    freq = 2 * np.pi * 0.15 * np.arange(1, 4)[:, None]  # [rad/s]
    # the published grid is uniform but not the robot's tick (Gaz et al.: 20.999 s / 20 544)
    t = np.linspace(0.0, duration, int(round(duration / (1.02 * TICK))) + 1)
    q0 = rng.uniform(-1.0, 1.0, 7)
    q = q0 + np.einsum("lj,tlj->tj", amp, np.sin(freq[None] * t[:, None, None]))
    dq = np.einsum("lj,tlj->tj", amp * freq, np.cos(freq[None] * t[:, None, None]))
    rbt = folder / "rbt_log"
    rbt.mkdir(parents=True)
    np.savetxt(folder / "gen_time.txt", t)
    np.savetxt(folder / "gen_dq.txt", dq.reshape(-1))
    np.savetxt(folder / "gen_q0.txt", q0)
    return q, t


def test_commanded_clock_counts_the_missed_ticks(tmp_path: Path) -> None:
    q_d, t_d = _commanded(tmp_path, 6.0)
    rng = np.random.default_rng(4)
    # the robot's ticks, 8 % of them missed by the logger, the arm 3.2 ms behind the command
    n = np.flatnonzero(rng.random(5800) > 0.08) + 50
    lag = 3.2e-3  # [s]
    true = n * TICK - lag
    q = np.stack([np.interp(true, t_d, q_d[:, j]) for j in range(7)], axis=1)
    q = np.round(q + 2e-4, 4)  # a constant tracking offset, positions written to 4 decimals
    clock = BENCH.commanded_clock(tmp_path / "rbt_log", q)
    assert clock is not None
    tau, fast = clock
    both = fast[1:] & fast[:-1]
    assert both.mean() > 0.9
    counts = np.rint(np.diff(tau) / TICK)
    np.testing.assert_array_equal(counts[both], np.diff(n)[both])
    assert np.count_nonzero(np.diff(n) > 1) > 300  # the check has missed ticks to find
    # the lag and the tracking offset stay in τ and move slowly, so they cancel in the
    # intervals; the rounding of q to 0.1 mrad leaves each interval right to a fraction of
    # a tick
    error = np.abs(np.diff(tau)[both] - np.diff(true)[both])
    assert np.percentile(error, 99) < 0.2 * TICK
    assert error.max() < 0.5 * TICK


def test_commanded_clock_without_the_files_is_none(tmp_path: Path) -> None:
    (tmp_path / "rbt_log").mkdir()
    assert BENCH.commanded_clock(tmp_path / "rbt_log", np.zeros((10, 7))) is None
