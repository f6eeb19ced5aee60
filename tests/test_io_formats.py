"""Log layouts (ismo.io.formats, ismo.io.readers) and timestamps (ismo.io.timestamps).

The synthetic logs are written in libfranka's layout (indexed columns, time in ms, a
reference of opposite sign) with the faults real loggers add (repeated rows, jitter, gaps),
and must read back to the same numbers as the clean log in ismo's own layout.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

import ismo
from _franka_logs import T0_MS, clean_csv, franka_csv
from ismo.errors import ConfigError, InvalidParameterError, LogFormatError
from ismo.io.formats import DEFAULT_FORMAT, PRESETS, load_log_format, preset
from ismo.io.logs import RepeatedSamplesWarning, TimestampRepairWarning, read_log, write_log
from ismo.io.timestamps import repeated_samples, snap_to_tick, stale_positions, tick
from ismo.sim.simulation import simulate


def test_presets_are_valid_formats_and_documented():
    assert set(PRESETS) == {"franka", "gaz", "ur10e"}
    f = preset("franka")
    assert (f.time, f.time_unit, f.q, f.tau, f.v, f.reference) == (
        "duration",
        "ms",
        "q[{i}]",
        "tau_J[{i}]",
        "dq[{i}]",
        "tau_ext_hat_filtered[{i}]",
    )
    assert f.reference_scale == -1.0 and f.seconds_per_unit == 1e-3
    import ismo.io.formats as formats

    for field in ("duration", "q[i]", "dq[i]", "tau_J[i]", "tau_ext_hat_filtered[i]"):
        assert f"``{field}``" in formats.__doc__
    for field in ("timestamp", "actual_q_{i}", "actual_current_{i}", "target_moment_{i}"):
        assert f"``{field}``" in formats.__doc__
    with pytest.raises(InvalidParameterError, match="presets are: franka, ur10e, gaz"):
        preset("kuka")


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"time_unit": "min"}, "not a time unit"),
        ({"q_scale": 0.0}, "finite non-zero"),
        ({"tau_scale": True}, "finite non-zero"),
        ({"tau_scale": (1.0, 0.0)}, "one per joint"),
        ({"tau_scale": ()}, "one per joint"),
        ({"names": ()}, "names must be"),
        ({"names": ("t", "q{k}")}, "names entry"),
        ({"names": ("t",), "layout": "files"}, "names must be"),
        ({"q": "q[{k}]"}, "not valid"),
        ({"required": ("q",)}, "only v, reference"),
        ({"v": None, "required": ("v",)}, "pattern is None"),
        ({"layout": "hdf5"}, "layout"),
        ({"delimiter": "|"}, "delimiter"),
    ],
)
def test_log_format_refuses_bad_fields(change, match):
    with pytest.raises(InvalidParameterError, match=match):
        DEFAULT_FORMAT.replace(**change)


def test_log_format_round_trips_through_toml(tmp_path):
    path = tmp_path / "f.toml"
    path.write_text('preset = "franka"\ntime = "time"\nv = ""\nrequired = ["reference"]\n')
    f = load_log_format(path)
    assert f == preset("franka").replace(time="time", v=None, required=("reference",))
    (tmp_path / "bad.toml").write_text('colour = "red"\n')
    with pytest.raises(ConfigError, match="unknown key"):
        load_log_format(tmp_path / "bad.toml")
    (tmp_path / "bad2.toml").write_text('[format]\ntime_unit = "h"\n')
    with pytest.raises(ConfigError, match="not a time unit"):
        load_log_format(tmp_path / "bad2.toml")


def test_franka_layout_reads_as_the_clean_log(bare, panda_run, tmp_path):
    run = panda_run
    ms = (T0_MS + np.arange(len(run.t))).astype(float)
    fr = franka_csv(tmp_path / "franka.csv", ms, run.q, run.velocity, run.tau, run.tau_ext)
    clean = read_log(clean_csv(tmp_path / "clean.csv", run, bare.joint_names), bare)
    log = read_log(fr, bare, format="franka")
    for key in ("t", "q", "tau", "tau_ext", "velocity"):
        np.testing.assert_array_equal(getattr(log, key), getattr(clean, key), err_msg=key)
    assert log.dt == clean.dt and log.format == "franka"
    assert log.ignored_columns == ("success rate",)


def test_messy_franka_log_repaired_gives_the_clean_numbers(bare, panda_run, tmp_path):
    """Repeated rows, jitter and 1-3 sample gaps: repaired, the estimates are the clean ones."""
    run = panda_run
    rng = np.random.default_rng(7)
    n = len(run.t)
    keep = np.ones(n, dtype=bool)
    for k0, m in ((150, 1), (300, 2), (480, 3)):  # dropped samples (2-4 ms gaps)
        keep[k0 : k0 + m] = False
    idx = np.flatnonzero(keep)
    ms = (T0_MS + idx).astype(float)
    jitter = rng.uniform(-0.25, 0.25, idx.size)
    jitter[[0, -1]] = 0.0
    ms = ms + jitter
    rows = [run.q[idx], run.velocity[idx], run.tau[idx], run.tau_ext[idx]]
    # the logger writes 40 states twice (same values, a later timestamp)
    dup = np.sort(rng.choice(np.arange(5, idx.size - 5), 40, replace=False))
    order = np.sort(np.concatenate([np.arange(idx.size), dup]))
    ms_out = ms[order].copy()
    again = np.concatenate([[False], order[1:] == order[:-1]])
    ms_out[again] = 0.5 * (ms[order[again]] + ms[order[again] + 1])  # between two stamps
    q, dq, tau, text = (a[order] for a in rows)
    messy = franka_csv(tmp_path / "messy.csv", ms_out, q, dq, tau, text)

    with pytest.warns(RepeatedSamplesWarning, match="40 exactly repeated"):
        read_log(messy, bare, format="franka", resample=False)
    log = read_log(messy, bare, format="franka", resample=False, repair_timestamps=True)
    assert log.repairs is not None and log.repairs.repeated == 40
    assert log.repairs.missing_ticks == 6 and log.repairs.snapped > 0
    assert log.repairs.max_shift <= 0.5e-3
    assert log.repairs.velocity_disagreements == 0 and not log.repairs.snap_unreliable
    clean = read_log(
        clean_csv(tmp_path / "clean_gaps.csv", run, bare.joint_names, keep),
        bare,
        resample=False,
    )
    np.testing.assert_allclose(log.t, clean.t, rtol=0, atol=1e-9)
    for key in ("q", "tau", "tau_ext", "velocity"):
        np.testing.assert_array_equal(getattr(log, key), getattr(clean, key), err_msg=key)
    obs = ismo.IntegralSlidingModeObserver(bare, ismo.ISMOGains.paper(), dt=log.dt)
    a = obs.estimate(log.q, log.tau, t=log.t)
    b = obs.estimate(clean.q, clean.tau, t=clean.t)
    np.testing.assert_allclose(a.tau_ext, b.tau_ext, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(a.faults, b.faults)
    # Intervals of 2 and 3 ticks (1 and 2 missing samples) are integrated without a flag;
    # the 4-tick one (3 missing, GAP_FLAG_TICKS = 3) costs the GAP sample and 3 RECOVERING,
    # after the start-up window (RECOVERING from sample 0; this log starts nearly at rest)
    start = int(np.argmax(a.valid))
    assert 0 < start <= 5 and (a.faults[:start] == int(ismo.Fault.RECOVERING)).all()
    # and, since issue 26, one sample where the push starts and one where it ends: on
    # noise-free data the jump of the jerk there is a candidate of the noise-scaled spike
    # test (docs/reliability.md, "Effect windows"), RECOVERING, never confirmed
    ext = np.abs(clean.tau_ext).sum(axis=1)
    d2 = np.abs(np.diff(ext, 2))
    kinks = set(np.flatnonzero(d2 > 100.0 * np.median(d2) + 1e-12) + 1)
    kinks |= {k + 1 for k in kinks} | {k + 2 for k in kinks}
    extra = [int(k) for k in np.flatnonzero(~a.valid[start:]) + start if k in kinks]
    assert len(extra) <= 2 and all(a.faults[k] == int(ismo.Fault.RECOVERING) for k in extra)
    # Intervals of 2 and 3 ticks are integrated without a flag (issue 22); the 4-tick one
    # costs the GAP sample and 3 RECOVERING.
    assert int((~a.valid[start:]).sum()) == (1 + 3) + len(extra)


def test_time_in_ms_without_a_unit_is_refused_with_the_hint(bare, panda_run, tmp_path):
    run = panda_run
    names = bare.joint_names
    for unit, factor in (("ms", 1e3), ("us", 1e6), ("ns", 1e9)):
        path = write_log(tmp_path / f"{unit}.csv", run.t * factor + 5.0, run.q, run.tau, names)
        with pytest.raises(LogFormatError, match=f"--time-unit {unit}"):
            read_log(path, bare)
        log = read_log(path, bare, format=DEFAULT_FORMAT.replace(time_unit=unit))
        assert log.dt == pytest.approx(1e-3, rel=1e-9)


def test_robust_tick_ignores_jitter_and_counts_gaps():
    rng = np.random.default_rng(3)
    k = np.arange(20000)
    k = k[(k % 997) != 5]  # some dropped samples
    t = 12.0 + 1e-3 * k + rng.uniform(-20e-6, 20e-6, k.size)
    assert abs(tick(t) - 1e-3) < 1e-8  # the median interval alone shifts with the gaps
    snapped, rep = snap_to_tick(t)
    np.testing.assert_allclose(np.diff(snapped) / tick(t), np.diff(k), rtol=0, atol=1e-6)
    assert rep.missing_ticks == int(k[-1] - k[0] + 1 - k.size)


def test_repeated_samples_mask_and_duplicated_rows(bare, panda_run, tmp_path):
    q = np.array([[0.0, 1.0], [0.0, 1.0], [0.5, 1.0]])
    tau = np.ones((3, 2))
    np.testing.assert_array_equal(repeated_samples(q, tau), [False, True, False])
    ref = np.array([[np.nan, 1.0]] * 3)
    np.testing.assert_array_equal(repeated_samples(q, tau, ref), [False, False, False])
    run = panda_run
    t = run.t.copy()
    q2, tau2 = run.q.copy(), run.tau.copy()
    t[11], q2[11], tau2[11] = t[10], q2[10], tau2[10]  # a row written twice
    path = write_log(tmp_path / "dup.csv", t, q2, tau2, bare.joint_names)
    with pytest.raises(LogFormatError, match="--repair-timestamps"):
        read_log(path, bare)
    log = read_log(path, bare, repair_timestamps=True, resample=False)
    assert len(log) == len(t) - 1 and log.repairs is not None and log.repairs.repeated == 1
    # A run of repeats long enough to leave a gap: the refusal says the repair made it.
    t3, q3, tau3 = run.t.copy(), run.q.copy(), run.tau.copy()
    q3[20:40], tau3[20:40] = q3[19], tau3[19]  # 20 rows repeating sample 19
    path = write_log(tmp_path / "run.csv", t3, q3, tau3, bare.joint_names)
    with pytest.raises(LogFormatError, match=r"\(20 repeated or stale sample\(s\) the repair"):
        read_log(path, bare, repair_timestamps=True)


def test_stale_positions_are_found_only_while_the_arm_moves():
    # two joints printed to 6 decimals (resolution 1e-6 rad), one sweeping back and forth
    t = 1e-3 * np.arange(3000)
    q = np.round(np.column_stack([0.5 * np.sin(3.0 * t), 0.2 + 0.01 * np.cos(t)]), 6)
    moving = q.copy()
    moving[50] = moving[49]  # one stale row
    moving[1200:1203] = moving[1199]  # a run of three
    expected = np.zeros(t.size, dtype=bool)
    expected[[50, 1200, 1201, 1202]] = True
    np.testing.assert_array_equal(stale_positions(moving), expected)
    # an arm at rest repeats its positions legitimately; so do the log's first and last rows
    rest = np.repeat(q[:1], t.size, axis=0)
    rest[100:] += 1e-6  # one step of the resolution, not a motion
    rest[200:] += 3e-6
    assert not stale_positions(rest).any()
    ends = q.copy()
    ends[1], ends[-1] = ends[0], ends[-2]
    assert not stale_positions(ends).any()
    # a reversal (the velocity crosses zero) may stand still for a sample: not stale
    s = np.round(0.05 * (t - 0.1) ** 2, 6)[:, None]
    k = int(np.argmin(s[:, 0]))
    s[k + 1] = s[k]
    assert not stale_positions(s).any()


def test_stale_positions_warned_then_dropped_and_the_transient_goes(bare, panda_run, tmp_path):
    """A logger that writes a new τ beside the previous q: a jump, and a transient."""
    run = panda_run
    q, v, tau = run.q.copy(), run.velocity.copy(), run.tau.copy()
    k0 = 350  # while the arm moves
    q[k0], v[k0] = q[k0 - 1], v[k0 - 1]
    path = write_log(tmp_path / "stale.csv", run.t, q, tau, bare.joint_names, v=v)
    with pytest.warns(RepeatedSamplesWarning, match=rf"1 sample\(s\) with stale.*sample {k0}"):
        stale_log = read_log(path, bare, resample=False)
    log = read_log(path, bare, resample=False, repair_timestamps=True)
    assert log.repairs is not None and (log.repairs.stale, log.repairs.repeated) == (1, 0)
    assert "1 sample(s) with stale positions" in log.repairs.summary()
    np.testing.assert_array_equal(log.t, np.delete(run.t, k0))
    obs = ismo.IntegralSlidingModeObserver(bare, ismo.ISMOGains.paper(), dt=log.dt)
    clean = obs.estimate(run.q, run.tau).tau_ext
    as_logged = obs.estimate(stale_log.q, stale_log.tau, t=stale_log.t).tau_ext
    repaired = obs.estimate(log.q, log.tau, t=log.t)
    after = slice(k0 - 1, k0 + 60)  # the stale sample and what follows
    err_logged = np.abs(as_logged[after] - clean[after]).max()
    err_repaired = np.abs(repaired.tau_ext[after] - np.delete(clean, k0, axis=0)[after]).max()
    assert err_repaired < 0.05 * err_logged
    # The dropped sample leaves a 2-tick interval: integrated over its length, not flagged.
    assert not repaired.faults[k0] & int(ismo.Fault.GAP)


def test_nan_reference_voids_that_sample_only(bare, panda_run, tmp_path):
    run = panda_run
    ref = run.tau_ext.copy()
    ref[100, 2] = np.nan
    path = write_log(tmp_path / "nan.csv", run.t, run.q, run.tau, bare.joint_names, tau_ext=ref)
    log = read_log(path, bare)
    assert log.tau_ext is not None and np.isnan(log.tau_ext[100, 2])
    assert np.isfinite(np.delete(log.tau_ext.ravel(), 100 * 7 + 2)).all()
    q = run.q.copy()
    q[100, 2] = np.nan
    bad = write_log(tmp_path / "nanq.csv", run.t, q, run.tau, bare.joint_names)
    with pytest.raises(LogFormatError, match="non-finite"):
        read_log(bad, bare)


def test_header_problems_get_their_own_message(bare, panda_run, tmp_path):
    run = panda_run
    path = write_log(tmp_path / "ok.csv", run.t, run.q, run.tau, bare.joint_names)
    text = path.read_text()
    (tmp_path / "semi.csv").write_text(text.replace(",", ";"))
    with pytest.raises(LogFormatError, match="semicolon-delimited.*--delimiter ';'"):
        read_log(tmp_path / "semi.csv", bare)
    log = read_log(tmp_path / "semi.csv", bare, format=DEFAULT_FORMAT.replace(delimiter=";"))
    np.testing.assert_array_equal(log.q, read_log(path, bare).q)
    (tmp_path / "nohead.csv").write_text(text.split("\n", 1)[1])
    with pytest.raises(LogFormatError, match="no header row"):
        read_log(tmp_path / "nohead.csv", bare)


def test_missing_columns_name_the_preset_and_the_fix(bare, panda_run, tmp_path):
    run = panda_run
    ms = (T0_MS + np.arange(len(run.t))).astype(float)
    fr = franka_csv(tmp_path / "f.csv", ms, run.q, run.velocity, run.tau, None)
    with pytest.raises(LogFormatError, match="--preset franka"):
        read_log(fr, bare)  # default layout: q_<joint> missing, Franka names present
    with pytest.raises(LogFormatError, match=r"tau_ext_hat_filtered\[0\].*format 'franka'"):
        read_log(fr, bare, format="franka")  # a preset field missing from the log
    fmt = preset("franka").replace(reference=None, required=("v",))
    assert read_log(fr, bare, format=fmt).tau_ext is None
    with pytest.raises(LogFormatError, match=r"'pos\[0\]'"):
        read_log(fr, bare, format=fmt.replace(q="pos[{i}]"))  # a pattern matching nothing


def test_npz_and_bags_take_no_format(bare, panda_run, tmp_path):
    run = panda_run
    path = write_log(tmp_path / "a.npz", run.t, run.q, run.tau, bare.joint_names)
    with pytest.raises(InvalidParameterError, match="fixed layout"):
        read_log(path, bare, format="franka")


def test_gaz_folder_layout(bare, panda_run, tmp_path):
    run = panda_run
    folder = tmp_path / "rbt_log"
    folder.mkdir()
    np.savetxt(folder / "exciting_traj_time.txt", run.t)
    for name, a in (("positions", run.q), ("velocity", run.velocity), ("torques", run.tau)):
        np.savetxt(folder / f"exciting_traj_{name}.txt", a.reshape(-1))  # one value a line
    log = read_log(folder, bare, format="gaz")
    np.testing.assert_allclose(log.q, run.q, rtol=1e-15, atol=1e-15)
    np.testing.assert_allclose(log.velocity, run.velocity, rtol=1e-15, atol=1e-15)
    assert log.tau_ext is None and log.dt == pytest.approx(1e-3)
    (folder / "exciting_traj_torques.txt").write_text("1\n2\n")
    with pytest.raises(LogFormatError, match="holds 2 values"):
        read_log(folder, bare, format="gaz")


def test_wrong_tool_model_bias_disappears_with_the_right_model(panda, panda_run):
    """The plant is the bare arm; an observer that models the hand sees its weight."""
    run = panda_run
    bare = panda.without_subtree("panda_hand")
    still = (run.t > 0.08) & (run.t < 0.19)  # before the push: no external torque
    biases = {}
    for label, model in (("hand", panda), ("bare", bare)):
        obs = ismo.IntegralSlidingModeObserver(model, ismo.ISMOGains.paper(), dt=1e-3)
        res = obs.estimate(run.q, run.tau)
        biases[label] = np.abs((res.tau_ext - run.tau_ext)[still].mean(axis=0))
    assert biases["hand"][[1, 3]].min() > 1.0  # the hand's 0.76 kg on joints 2 and 4
    assert biases["bare"].max() < 0.05
    # and the same for a payload: the plant carries 1.2 kg at the flange
    loaded = bare.with_payload("panda_link8", 1.2, com=[0.0, 0.0, 0.05])
    q_ref = run.q[0]

    def control(t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return loaded.gravity(q) + 80.0 * (q_ref - q) - 8.0 * v

    sim = simulate(loaded, control, q0=q_ref, v0=np.zeros(7), duration=0.15, dt=1e-3, substeps=2)
    late = sim.t > 0.08
    for model, small in ((bare, False), (loaded, True)):
        obs = ismo.IntegralSlidingModeObserver(model, ismo.ISMOGains.paper(), dt=1e-3)
        bias = np.abs(obs.estimate(sim.q, sim.tau).tau_ext[late].mean(axis=0)).max()
        assert (bias < 0.05) if small else (bias > 1.0)


def test_resample_false_keeps_the_log_timestamps(bare, panda_run, tmp_path):
    run = panda_run
    t = run.t.copy()
    t[300:] += 2e-3  # a 3 ms interval
    path = write_log(tmp_path / "g.csv", t, run.q, run.tau, bare.joint_names)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        log = read_log(path, bare, resample=False)
    np.testing.assert_array_equal(log.t, t)
    assert not log.resampled and math.isclose(log.dt, 1e-3, rel_tol=1e-9)


def _jittered_motion(seed: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A 2-joint motion on a 1 ms tick with dropped ticks, logged on a jittered clock.

    Returns (true t, logged t, q, v); q printed to 6 decimals like a text log.
    """
    rng = np.random.default_rng(seed)
    steps = np.ones(3000, dtype=int)
    steps[rng.choice(3000, 200, replace=False)] = 2  # a dropped sample
    steps[rng.choice(3000, 20, replace=False)] = 5
    t_true = 1e-3 * np.concatenate(([0], np.cumsum(steps)))
    w = np.array([2.0, 3.1])
    # never at rest: every interval is timed from Δq (rest: the test below)
    q = np.round(np.sin(w * t_true[:, None]) + 4.0 * t_true[:, None], 6)
    v = w * np.cos(w * t_true[:, None]) + 4.0
    t_log = t_true + rng.uniform(-3e-4, 3e-4, t_true.shape)  # the logger's clock
    t_log = np.maximum.accumulate(t_log + 1e-9 * np.arange(t_log.size))
    return t_true, t_log, q, v


def test_ticks_from_velocity_recovers_the_robot_clock():
    from ismo.io.timestamps import ticks_from_velocity

    t_true, t_log, q, v = _jittered_motion()
    rebuilt, rep = ticks_from_velocity(t_log, q, v)
    assert rep.from_velocity and rep.tick == pytest.approx(1e-3, rel=1e-4)
    # every interval counted right: the rebuilt clock is the true one up to the tick's fit
    assert np.max(np.abs(np.diff(rebuilt) - np.diff(t_true))) < 1e-6
    assert rep.missing_ticks == int(round((t_true[-1] - t_true[0]) / 1e-3)) - (t_true.size - 1)
    assert "rebuilt from the velocity" in rep.summary()
    # snapping the jittered stamps counts every tick right too since issue 26 (jitter below
    # half a tick is placed on the grid), but its tick comes from the jittered end stamps:
    # the velocity's clock stays closer to the truth
    snapped, _ = snap_to_tick(t_log)
    np.testing.assert_array_equal(np.rint(np.diff(snapped) / 1e-3), np.rint(np.diff(t_true) / 1e-3))
    assert np.max(np.abs(snapped - t_true)) > 2 * np.max(np.abs(rebuilt - t_true))


def test_ticks_from_velocity_keeps_the_stamps_where_the_robot_rests():
    from ismo.io.timestamps import ticks_from_velocity

    t = 1e-3 * np.arange(50.0)
    t[20:] += 1e-3  # one dropped tick while at rest
    q = np.zeros((50, 2))
    v = np.zeros((50, 2))
    rebuilt, rep = ticks_from_velocity(t, q, v)
    np.testing.assert_allclose(rebuilt, t, atol=1e-12)
    assert rep.missing_ticks == 1
    # jittered stamps at rest: the run is snapped as a whole, not interval by interval
    rng = np.random.default_rng(4)
    jit = t + rng.uniform(-3e-4, 3e-4, t.size)
    rebuilt, rep = ticks_from_velocity(jit, q, v)
    assert rep.missing_ticks == 1
    np.testing.assert_allclose(np.diff(rebuilt), np.diff(t), atol=1e-4)


def test_read_log_rebuilds_time_from_velocity(bare, tmp_path):
    t_true, t_log, q2, v2 = _jittered_motion(seed=2)
    nv = bare.nv
    q = np.tile(q2[:, :1], (1, nv)) * 0.1 + np.linspace(0.1, 0.7, nv)
    q = np.round(q, 6)
    v = np.tile(v2[:, :1], (1, nv)) * 0.1
    tau = np.zeros_like(q)
    path = write_log(tmp_path / "jitter.csv", t_log, q, tau, bare.joint_names, v=v)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        log = read_log(path, bare, repair_timestamps="velocity", allow_gaps=True)
        plain = read_log(path, bare, allow_gaps=True)
    assert log.repairs is not None and log.repairs.from_velocity
    assert log.dt == pytest.approx(1e-3, rel=1e-4)
    # on the rebuilt uniform grid q matches the true motion at the true times
    truth = np.interp(log.t - log.t[0], t_true - t_true[0], q[:, 0])
    err = np.max(np.abs(log.q[:, 0] - truth))
    err_plain = np.max(np.abs(plain.q[:, 0] - np.interp(plain.t, t_true, q[:, 0])))
    assert err < 2e-6 < err_plain
    # snapping the same stamps: a ±0.3 ms jitter is below half a tick, so since issue 26
    # the tick is counted on the grid and the velocity agrees with every snapped interval
    with warnings.catch_warnings():
        warnings.simplefilter("error", TimestampRepairWarning)
        snapped = read_log(path, bare, repair_timestamps=True, allow_gaps=True, resample=False)
    rep = snapped.repairs
    assert rep is not None and not rep.snap_unreliable and rep.intervals == t_log.size - 1
    n_true = np.rint(np.diff(t_true) / 1e-3)
    n_snap = np.rint(np.diff(snap_to_tick(t_log)[0]) / rep.tick)
    assert rep.velocity_disagreements == int(np.count_nonzero(n_true != n_snap))
    # a jitter beyond half a tick: snapping miscounts, the velocity says so, and the repair too
    rng = np.random.default_rng(5)
    wide = np.sort(t_true + rng.uniform(-6e-4, 6e-4, t_true.shape)) + 1e-7 * np.arange(t_true.size)
    path2 = write_log(tmp_path / "wide.csv", wide, q, tau, bare.joint_names, v=v)
    with pytest.warns(TimestampRepairWarning, match="--time-from-velocity"):
        loose = read_log(path2, bare, repair_timestamps=True, allow_gaps=True, resample=False)
    assert loose.repairs is not None and loose.repairs.snap_unreliable
    no_v = write_log(tmp_path / "no_v.csv", t_log, q, tau, bare.joint_names)
    with pytest.raises(LogFormatError, match="no velocity column"):
        read_log(no_v, bare, repair_timestamps="velocity", allow_gaps=True)
    with pytest.raises(InvalidParameterError, match="'velocity'"):
        read_log(path, bare, repair_timestamps="yes")


def _ur_table(path, run, joint_names, gains, *, header=False):
    """A UR RTDE log as parseURData.m reads it: t, q, qd, i = τ/K, i_target, τ_target."""
    n = len(joint_names)
    v = np.gradient(run.q, run.t, axis=0)
    cols = [run.t[:, None] + 1017.78, run.q, v, run.tau / np.asarray(gains), run.tau, run.tau]
    rows = np.hstack(cols)
    with path.open("w") as fh:
        if header:
            fields = ["timestamp"] + [
                f"{k}_{i}"
                for k in ("actual_q", "actual_qd", "actual_current", "target_current", "x")
                for i in range(n)
            ]
            fh.write(",".join(fields) + "\n")
        np.savetxt(fh, rows, delimiter=",", fmt="%.17g")
    return path


def test_ur_layout_without_header_reads_currents_times_the_drive_gains(bare, panda_run, tmp_path):
    gains = (10.0, 10.6956, 8.4566, 9.0029, 9.48, 10.1232, 7.5)
    path = _ur_table(tmp_path / "ur.csv", panda_run, bare.joint_names, gains)
    with pytest.raises(LogFormatError, match="6 tau_scale values but the model has 7 joints"):
        read_log(path, bare, format="ur10e")
    fmt = preset("ur10e").replace(tau_scale=gains)
    log = read_log(path, bare, format=fmt)
    np.testing.assert_allclose(log.tau, panda_run.tau, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(log.q, panda_run.q, rtol=0, atol=0)
    np.testing.assert_allclose(log.t, panda_run.t + 1017.78, rtol=0, atol=1e-9)
    assert log.velocity is not None
    # A file with other columns than the format names: the counts are named.
    short = tmp_path / "short.csv"
    np.savetxt(short, np.loadtxt(path, delimiter=",")[:, :-1], delimiter=",")
    with pytest.raises(LogFormatError, match="35 columns in its first row.*names 36 for 7"):
        read_log(short, bare, format=fmt)
    # A header row where the format says there is none.
    with_header = _ur_table(tmp_path / "h.csv", panda_run, bare.joint_names, gains, header=True)
    with pytest.raises(LogFormatError, match="has a header row"):
        read_log(with_header, bare, format=fmt)


def test_per_joint_scale_and_names_round_trip_through_toml(tmp_path):
    fmt = preset("ur10e").replace(q_scale=(1.0, 2.0, 3.0, 4.0, 5.0, 6.0))
    from ismo.io.config import dumps

    path = tmp_path / "ur.toml"
    path.write_text(dumps(fmt.to_dict()))
    assert load_log_format(path) == fmt


def test_cli_takes_one_scale_or_one_per_joint():
    from ismo.cli import build_parser, log_format_from_args

    base = ["estimate", "--urdf", "x.urdf", "--log", "x.csv", "--preset", "ur10e"]
    args = build_parser().parse_args([*base, "--tau-scale", "1", "2", "3", "4", "5", "6"])
    assert log_format_from_args(args).tau_scale == (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)
    args = build_parser().parse_args([*base, "--tau-scale", "2"])
    assert log_format_from_args(args).tau_scale == 2.0
    args = build_parser().parse_args(base)
    assert log_format_from_args(args).tau_scale == ismo.io.formats.UR10E_DRIVE_GAINS
