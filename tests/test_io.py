"""Log readers and writers: CSV, NPZ and ROS 2 bags, resampling and error messages."""

from __future__ import annotations

import csv
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import ismo
from ismo.errors import InvalidParameterError, LogFormatError, MissingDependencyError
from ismo.io.logs import (
    ResampledLogWarning,
    estimates_columns,
    read_estimates,
    read_log,
    resample_uniform,
    write_estimates,
    write_log,
)
from ismo.io.timestamps import tick
from ismo.sim.scenarios import paper_scenario


@pytest.fixture(scope="module")
def sim() -> ismo.SimulationResult:
    """A short Section IV run (0.3 s, 301 samples) with the (52) disturbance."""
    return paper_scenario("sin", duration=0.3, onsets=(0.05,)).run(substeps=2)


def write_bag(
    path: Path,
    t: np.ndarray,
    q: np.ndarray,
    tau: np.ndarray,
    names: list[str],
    *,
    v: np.ndarray | None = None,
    topic: str = "/joint_states",
    storage: str = "sqlite3",
    extra_publisher: bool = False,
) -> Path:
    """Write sensor_msgs/JointState messages into a ROS 2 bag with rosbags."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    joint_state = ts.types["sensor_msgs/msg/JointState"]
    header = ts.types["std_msgs/msg/Header"]
    stamp_t = ts.types["builtin_interfaces/msg/Time"]
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as w:
        conn = w.add_connection(topic, joint_state.__msgtype__, typestore=ts)
        for k in range(t.shape[0]):
            ns = int(round(t[k] * 1e9))
            vel = v[k] if v is not None else np.zeros(0)
            msg = joint_state(
                header=header(stamp=stamp_t(sec=ns // 10**9, nanosec=ns % 10**9), frame_id=""),
                name=list(names),
                position=np.ascontiguousarray(q[k], dtype=float),
                velocity=np.ascontiguousarray(vel, dtype=float),
                effort=np.ascontiguousarray(tau[k], dtype=float),
            )
            w.write(conn, ns, ts.serialize_cdr(msg, joint_state.__msgtype__))
            if extra_publisher:
                grip = joint_state(
                    header=header(stamp=stamp_t(sec=ns // 10**9, nanosec=ns % 10**9), frame_id=""),
                    name=["gripper_joint"],
                    position=np.array([0.01]),
                    velocity=np.zeros(0),
                    effort=np.array([0.0]),
                )
                w.write(conn, ns + 1, ts.serialize_cdr(grip, joint_state.__msgtype__))
    return path


# -- CSV ------------------------------------------------------------------------------------
def test_csv_round_trip_is_exact_and_reports_extra_columns(paper_arm, sim, tmp_path):
    path = write_log(
        tmp_path / "log.csv",
        sim.t,
        sim.q,
        sim.tau,
        paper_arm.joint_names,
        tau_ext=sim.tau_ext,
        v=sim.velocity,
        extra={"temperature": np.full(sim.t.shape, 30.0)},
    )
    log = read_log(path, paper_arm)
    np.testing.assert_array_equal(log.q, sim.q)
    np.testing.assert_array_equal(log.tau, sim.tau)
    np.testing.assert_array_equal(log.tau_ext, sim.tau_ext)
    np.testing.assert_array_equal(log.velocity, sim.velocity)
    np.testing.assert_allclose(log.t, sim.t, rtol=0, atol=1e-12)
    assert log.dt == pytest.approx(1e-3, rel=1e-9)
    assert log.ignored_columns == ("temperature",)
    assert not log.resampled
    assert log.joint_names == paper_arm.joint_names
    # One name for the joint velocity everywhere; Log.v is its deprecated alias.
    with pytest.warns(DeprecationWarning, match=r"Log\.v .*\.velocity"):
        assert log.v is log.velocity
    assert log.q.shape == (len(sim.t), paper_arm.nv)


def test_csv_columns_matched_by_name_not_position(paper_arm, sim, tmp_path):
    names = list(paper_arm.joint_names)
    header = ["tau_" + names[2], "q_" + names[1], "t", "q_" + names[2], "tau_" + names[0]]
    header += ["q_" + names[0], "tau_" + names[1]]
    cols = {"t": sim.t}
    for j, n in enumerate(names):
        cols["q_" + n] = sim.q[:, j]
        cols["tau_" + n] = sim.tau[:, j]
    with (tmp_path / "shuffled.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for k in range(len(sim.t)):
            w.writerow([repr(float(cols[h][k])) for h in header])
    log = read_log(tmp_path / "shuffled.csv", paper_arm)
    np.testing.assert_array_equal(log.q, sim.q)
    np.testing.assert_array_equal(log.tau, sim.tau)
    assert log.tau_ext is None and log.velocity is None
    assert log.ignored_columns == ()


def test_csv_missing_joint_lists_expected_columns(paper_arm, sim, tmp_path):
    names = list(paper_arm.joint_names)
    path = write_log(tmp_path / "two.csv", sim.t, sim.q[:, :2], sim.tau[:, :2], names[:2])
    with pytest.raises(LogFormatError) as info:
        read_log(path, paper_arm)
    msg = str(info.value)
    assert f"'q_{names[2]}'" in msg and f"'tau_{names[2]}'" in msg
    for n in names:
        assert f"q_{n}" in msg.split("expects:")[1]


@pytest.mark.parametrize(
    ("content", "fragment"),
    [
        ("", "empty"),
        ("t,q_joint1\n", "lacks"),
        ("t,q_joint1,q_joint2,q_joint3,tau_joint1,tau_joint2,tau_joint3\n", "no data rows"),
        (
            "t,q_joint1,q_joint2,q_joint3,tau_joint1,tau_joint2,tau_joint3\n0,1,2,3,4,5,6\n"
            "0.001,1,2,x,4,5,6\n",
            "row 2 (line 3), column 'q_joint3': 'x' is not a number",
        ),
        (
            "t,q_joint1,q_joint2,q_joint3,tau_joint1,tau_joint2,tau_joint3\n0,1,2,3,4,5\n",
            "has 6 fields but the header has 7",
        ),
        (
            "t,q_joint1,q_joint2,q_joint3,tau_joint1,tau_joint2,tau_joint3\n0,1,2,3,4,5,6\n"
            "0.001,1,2,3,nan,5,6\n",
            "sample 1 of 'tau_joint1' is nan",
        ),
        (
            "t,q_joint1,q_joint2,q_joint3,tau_joint1,tau_joint2,tau_joint3\n0,1,2,3,4,5,6\n"
            "0,1,2,3,4,5,6\n",
            "timestamps must increase",
        ),
        (
            "t,q_joint1,q_joint2,q_joint3,tau_joint1,tau_joint2,tau_joint3\n0,1,2,3,4,5,6\n",
            "at least 2",
        ),
        ("t,t,q_joint1\n", "repeats the column"),
    ],
)
def test_bad_csv_gives_clear_error(paper_arm, tmp_path, content, fragment):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    with pytest.raises(LogFormatError, match=None) as info:
        read_log(path, paper_arm)
    assert fragment in str(info.value)
    assert str(path) in str(info.value)


def test_missing_file_and_unknown_format(paper_arm, tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        read_log(tmp_path / "nope.csv", paper_arm)
    (tmp_path / "log.txt").write_text("t\n")
    with pytest.raises(LogFormatError, match=r"unsupported format '\.txt'"):
        read_log(tmp_path / "log.txt", paper_arm)
    with pytest.raises(InvalidParameterError, match="gap_threshold"):
        read_log(tmp_path / "log.txt", paper_arm, gap_threshold=0.5)


# -- NPZ ------------------------------------------------------------------------------------
def test_npz_maps_joint_names_and_ignores_extra_joints(paper_arm, sim, tmp_path):
    names = list(paper_arm.joint_names)
    perm = [2, 0, 1]
    file_names = [names[i] for i in perm] + ["extra_joint"]
    q = np.column_stack([sim.q[:, perm], np.ones(len(sim.t))])
    tau = np.column_stack([sim.tau[:, perm], np.zeros(len(sim.t))])
    np.savez(
        tmp_path / "log.npz",
        t=sim.t,
        q=q,
        tau=tau,
        joint_names=np.array(file_names),
        comment=np.array([1.0]),
    )
    log = read_log(tmp_path / "log.npz", paper_arm)
    np.testing.assert_array_equal(log.q, sim.q)
    np.testing.assert_array_equal(log.tau, sim.tau)
    assert "joint 'extra_joint'" in log.ignored_columns and "comment" in log.ignored_columns


def test_npz_round_trip_with_truth(paper_arm, sim, tmp_path):
    path = write_log(
        tmp_path / "w.npz", sim.t, sim.q, sim.tau, paper_arm.joint_names, tau_ext=sim.tau_ext
    )
    log = read_log(path, paper_arm)
    np.testing.assert_array_equal(log.tau_ext, sim.tau_ext)
    np.testing.assert_array_equal(log.q, sim.q)


def test_npz_errors(paper_arm, sim, tmp_path):
    np.savez(tmp_path / "a.npz", t=sim.t, q=sim.q)
    with pytest.raises(LogFormatError, match=r"lacks the array\(s\) \['tau'\]"):
        read_log(tmp_path / "a.npz", paper_arm)
    np.savez(tmp_path / "b.npz", t=sim.t, q=sim.q[:, :2], tau=sim.tau[:, :2])
    shape_msg = r"array 'q' has shape \(301, 2\), expected \(301, 3\)"
    with pytest.raises(LogFormatError, match=shape_msg):
        read_log(tmp_path / "b.npz", paper_arm)
    np.savez(
        tmp_path / "c.npz", t=sim.t, q=sim.q, tau=sim.tau, joint_names=np.array(["a", "b", "c"])
    )
    with pytest.raises(LogFormatError, match="lacks the joint") as info:
        read_log(tmp_path / "c.npz", paper_arm)
    assert "joint1, joint2, joint3" in str(info.value)
    (tmp_path / "d.npz").write_bytes(b"not a zip")
    with pytest.raises(LogFormatError, match="not a readable .npz"):
        read_log(tmp_path / "d.npz", paper_arm)


# -- timestamps -----------------------------------------------------------------------------
def _jittered(rng: np.random.Generator, n: int = 200, dt: float = 1e-3) -> np.ndarray:
    return np.cumsum(np.r_[0.0, dt * rng.uniform(0.6, 1.4, n - 1)])


def test_non_uniform_log_is_resampled_linear_q_zoh_tau(paper_arm, rng, tmp_path):
    t = _jittered(rng)
    n = t.shape[0]
    # q linear in t: linear interpolation must reproduce it exactly.
    slope = np.array([0.5, -1.0, 2.0])
    q = 0.1 + np.outer(t, slope)
    tau = rng.normal(size=(n, 3))
    path = write_log(tmp_path / "j.csv", t, q, tau, paper_arm.joint_names)
    with pytest.warns(ResampledLogWarning) as rec:
        log = read_log(path, paper_arm)
    d = np.diff(t)
    dt = tick(t)
    msg = str(rec[0].message)
    assert f"largest interval {d.max():.6g} s" in msg and f"after t = {t[np.argmax(d)]:.6g}" in msg
    assert log.resampled and log.dt == pytest.approx(dt)
    assert log.max_interval == pytest.approx(d.max())
    np.testing.assert_allclose(np.diff(log.t), dt, rtol=1e-9)
    assert log.t[0] == t[0] and log.t[-1] <= t[-1] + 1e-12 and t[-1] - log.t[-1] < dt
    np.testing.assert_allclose(log.q, 0.1 + np.outer(log.t, slope), rtol=0, atol=1e-12)
    # Zero-order hold: each grid point takes the last command at or before it.
    for k, tk in enumerate(log.t):
        last = max(i for i in range(n) if t[i] <= tk + 1e-15)
        np.testing.assert_array_equal(log.tau[k], tau[last])


def test_gap_is_refused_unless_allowed(paper_arm, sim, tmp_path):
    t = sim.t.copy()
    t[150:] += 0.05  # a 51 ms dropout in a 1 ms log
    path = write_log(tmp_path / "gap.csv", t, sim.q, sim.tau, paper_arm.joint_names)
    with pytest.raises(LogFormatError, match="--allow-gaps") as info:
        read_log(path, paper_arm)
    assert "gap of 0.051 s after t = 0.149 s" in str(info.value)
    with pytest.warns(ResampledLogWarning, match="largest interval 0.051 s"):
        log = read_log(path, paper_arm, allow_gaps=True)
    assert len(log) == int(np.floor((t[-1] - t[0]) / 1e-3 + 1e-9)) + 1
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # A threshold above the gap accepts it without allow_gaps (still resampled).
        with pytest.raises(ResampledLogWarning):
            read_log(path, paper_arm, gap_threshold=100.0)


def test_small_jitter_counts_as_uniform(paper_arm, sim, tmp_path):
    t = np.round(sim.t, 6) + 1e-7 * np.sin(np.arange(len(sim.t)))  # 0.01 % jitter
    path = write_log(tmp_path / "u.csv", t, sim.q, sim.tau, paper_arm.joint_names)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        log = read_log(path, paper_arm)
    np.testing.assert_array_equal(log.q, sim.q)
    np.testing.assert_allclose(np.diff(log.t), log.dt, rtol=1e-12)


def test_resample_unwraps_continuous_joints():
    t = np.array([0.0, 1.0, 2.5, 3.0])
    wrapped = np.array([[3.0], [-3.0], [-2.5], [-2.0]])  # crosses +pi -> -pi
    grid, (q, _, _, _) = resample_uniform(
        t, 1.0, wrapped, np.zeros((4, 1)), continuous=np.array([True])
    )
    np.testing.assert_array_equal(grid, [0.0, 1.0, 2.0, 3.0])
    un = np.unwrap(wrapped[:, 0])
    np.testing.assert_allclose(q[:, 0], np.interp(grid, t, un))
    assert abs(q[1, 0] - (2 * np.pi - 3.0)) < 1e-12  # not the -3 -> 3 average


# -- writing estimates ----------------------------------------------------------------------
def test_write_estimates_csv_and_npz(paper_arm, sim, tmp_path):
    obs = ismo.IntegralSlidingModeObserver(paper_arm, ismo.ISMOGains.paper(), dt=1e-3)
    res = obs.estimate(sim.q, sim.tau)
    names = paper_arm.joint_names
    write_estimates(tmp_path / "e.csv", res)
    with (tmp_path / "e.csv").open() as fh:
        header = next(csv.reader(fh))
    assert header == estimates_columns(names)
    data = np.loadtxt(tmp_path / "e.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(data[:, 0], res.t)
    np.testing.assert_array_equal(data[:, 1:4], res.velocity)
    np.testing.assert_array_equal(data[:, 4:7], res.tau_ext)
    np.testing.assert_array_equal(data[:, 7:10], res.sliding)
    np.testing.assert_array_equal(data[:, 10], res.valid)
    np.testing.assert_array_equal(data[:, 11], res.faults)
    assert b"\r" not in (tmp_path / "e.csv").read_bytes()
    write_estimates(tmp_path / "e.npz", res)
    with np.load(tmp_path / "e.npz") as z:
        for key in header:
            assert key in z.files
        np.testing.assert_array_equal(z["tau_ext"], res.tau_ext)
        np.testing.assert_array_equal(z["tau_ext_joint2"], res.tau_ext[:, 1])
        np.testing.assert_array_equal(z["sliding"], res.sliding)
        np.testing.assert_array_equal(z["valid"], res.valid)
        np.testing.assert_array_equal(z["faults"], res.faults)
        assert list(z["joint_names"]) == list(names)
    with pytest.raises(LogFormatError, match="use .csv or .npz"):
        write_estimates(tmp_path / "e.json", res)


def test_estimates_files_name_each_quantity_as_observer_result_does(paper_arm, sim, tmp_path):
    # One name per quantity (issue 16): the API's velocity / tau_ext / sliding, in the CSV
    # header and the NPZ keys; t, valid, faults and tau_ext_<joint> as issue 13 named them.
    res = ismo.IntegralSlidingModeObserver(paper_arm, ismo.ISMOGains.paper(), dt=1e-3).estimate(
        sim.q, sim.tau
    )
    write_estimates(tmp_path / "e.csv", res)
    header = (tmp_path / "e.csv").read_text().splitlines()[0].split(",")
    j = ["joint1", "joint2", "joint3"]
    assert header == (
        ["t"]
        + [f"velocity_{n}" for n in j]
        + [f"tau_ext_{n}" for n in j]
        + [f"sliding_{n}" for n in j]
        + ["valid", "faults"]
    )
    write_estimates(tmp_path / "e.npz", res)
    with np.load(tmp_path / "e.npz") as z:
        assert set(z.files) == {"velocity", "tau_ext", "sliding", "joint_names", *header}
        for field in ("velocity", "tau_ext", "sliding"):
            np.testing.assert_array_equal(z[field], getattr(res, field))
            np.testing.assert_array_equal(z[f"{field}_joint2"], getattr(res, field)[:, 1])


@pytest.mark.parametrize("suffix", ["csv", "npz"])
def test_read_estimates_round_trip_is_exact(suffix, paper_arm, sim, tmp_path):
    res = ismo.IntegralSlidingModeObserver(paper_arm, ismo.ISMOGains.paper(), dt=1e-3).estimate(
        sim.q, sim.tau
    )
    assert not res.valid.all() and res.valid.any()  # the start-up rule flags the first samples
    path = write_estimates(tmp_path / f"e.{suffix}", res)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the current names read without a warning
        back = read_estimates(path, observer="ismo")
    assert back.joint_names == res.joint_names and back.observer == "ismo"
    for field in ("t", "velocity", "tau_ext", "sliding", "faults", "valid"):
        np.testing.assert_array_equal(getattr(back, field), getattr(res, field), field)
    assert ismo.read_estimates is read_estimates


def _old_release_files(res: ismo.ObserverResult, folder: Path) -> tuple[Path, Path]:
    """The files an earlier release wrote: v_/s_ columns, NPZ keys v, s, v_<joint>, s_<joint>."""
    names = list(res.joint_names)
    header = (
        ["t"]
        + [f"v_{n}" for n in names]
        + [f"tau_ext_{n}" for n in names]
        + [f"s_{n}" for n in names]
        + ["valid", "faults"]
    )
    table = np.column_stack(
        [res.t, res.velocity, res.tau_ext, res.sliding, res.valid.astype(int), res.faults]
    )
    csv_path = folder / "old.csv"
    with csv_path.open("w", newline="") as fh:
        fh.write(",".join(header) + "\n")
        for row in table:
            fh.write(",".join(repr(float(x)) for x in row) + "\n")
    arrays = {"t": res.t, "v": res.velocity, "tau_ext": res.tau_ext, "s": res.sliding}
    arrays.update(valid=res.valid, faults=res.faults, joint_names=np.array(names))
    for j, n in enumerate(names):
        arrays.update({f"v_{n}": res.velocity[:, j], f"s_{n}": res.sliding[:, j]})
    npz_path = folder / "old.npz"
    np.savez(npz_path, **arrays)
    return csv_path, npz_path


def test_read_estimates_reads_old_names_with_a_deprecation_warning(paper_arm, sim, tmp_path):
    res = ismo.IntegralSlidingModeObserver(paper_arm, ismo.ISMOGains.paper(), dt=1e-3).estimate(
        sim.q, sim.tau
    )
    old_csv, old_npz = _old_release_files(res, tmp_path)
    for path, old, new in ((old_csv, "v_<joint>", "velocity_<joint>"), (old_npz, "v", "velocity")):
        with pytest.warns(DeprecationWarning) as record:
            back = read_estimates(path)
        messages = [str(w.message) for w in record]
        assert len(messages) == 2, messages  # one for the velocity, one for the sliding
        assert f"names {new!r} {old!r}" in messages[0] and "next release" in messages[0]
        assert record[0].filename == __file__  # points at the caller
        for field in ("t", "velocity", "tau_ext", "sliding", "faults"):
            np.testing.assert_array_equal(getattr(back, field), getattr(res, field), field)


def test_read_estimates_errors(paper_arm, sim, tmp_path):
    res = ismo.IntegralSlidingModeObserver(paper_arm, ismo.ISMOGains.paper(), dt=1e-3).estimate(
        sim.q, sim.tau
    )
    with pytest.raises(LogFormatError, match="unsupported suffix"):
        read_estimates(tmp_path / "e.json")
    with pytest.raises(FileNotFoundError, match="does not exist"):
        read_estimates(tmp_path / "none.csv")
    path = write_estimates(tmp_path / "e.csv", res)
    lines = path.read_text().splitlines()
    cut = tmp_path / "cut.csv"
    drop = lines[0].split(",").index("sliding_joint3")
    cut.write_text("\n".join(",".join(np.delete(ln.split(","), drop)) for ln in lines) + "\n")
    with pytest.raises(LogFormatError, match=r"lacks 'sliding_<joint>'"):
        read_estimates(cut)
    header, first, *rest = lines
    cells = first.split(",")
    cells[-2] = "1" if cells[-2] == "0" else "0"  # valid no longer faults == 0
    edited = tmp_path / "edited.csv"
    edited.write_text("\n".join([header, ",".join(cells), *rest]) + "\n")
    with pytest.raises(LogFormatError, match="valid column is not faults == 0"):
        read_estimates(edited)
    write_estimates(tmp_path / "e.npz", res)
    with np.load(tmp_path / "e.npz") as z:
        arrays = {k: z[k] for k in z.files if k != "sliding"}
    np.savez(tmp_path / "no_s.npz", **arrays)
    with pytest.raises(LogFormatError, match="lacks 'sliding'"):
        read_estimates(tmp_path / "no_s.npz")
    (tmp_path / "bad.npz").write_bytes(b"PK\x03\x04 truncated")
    with pytest.raises(LogFormatError, match="not a readable .npz file"):
        read_estimates(tmp_path / "bad.npz")


def test_default_layout_reads_velocity_columns_by_either_name(paper_arm, sim, tmp_path):
    # The default input layout's v_<joint> (issue 13) may also be velocity_<joint>, the name
    # of Log.velocity and of the estimates files.
    names = paper_arm.joint_names
    path = write_log(tmp_path / "v.csv", sim.t, sim.q, sim.tau, names, v=sim.velocity)
    text = path.read_text()
    renamed = tmp_path / "velocity.csv"
    renamed.write_text(text.replace("v_joint", "velocity_joint", len(names)))
    log = read_log(renamed, paper_arm)
    np.testing.assert_array_equal(log.velocity, sim.velocity)
    assert not any(c.startswith("velocity_") for c in log.ignored_columns)
    # Both present: v_<joint> is the layout's pattern and is used; the other is ignored.
    header, *rows = text.splitlines()
    both = tmp_path / "both.csv"
    extra = ",".join(f"velocity_{n}" for n in names)
    both.write_text("\n".join([f"{header},{extra}", *(f"{r},0,0,0" for r in rows)]) + "\n")
    log = read_log(both, paper_arm)
    np.testing.assert_array_equal(log.velocity, sim.velocity)
    assert {f"velocity_{n}" for n in names} <= set(log.ignored_columns)
    # A layout with its own velocity pattern does not take velocity_<joint>.
    custom = ismo.io.formats.DEFAULT_FORMAT.replace(v="vel_{joint}")
    assert read_log(renamed, paper_arm, format=custom).velocity is None
    # NPZ: the key "velocity" when there is no "v".
    np.savez(tmp_path / "v.npz", t=sim.t, q=sim.q, tau=sim.tau, velocity=sim.velocity)
    log = read_log(tmp_path / "v.npz", paper_arm)
    np.testing.assert_array_equal(log.velocity, sim.velocity)
    assert log.ignored_columns == ()


def test_csv_writer_round_trips_every_float64(paper_arm, tmp_path):
    """Shortest round-trip decimals: every float64 (random bit patterns) reads back exactly."""
    rng = np.random.default_rng(11)
    n, nv = 4000, paper_arm.nv
    raw = rng.integers(0, 2**64, size=(n, 3 * nv), dtype=np.uint64).view(np.float64)
    special = [0.0, -0.0, 5e-324, -2.2250738585072014e-308, 1.7976931348623157e308, 1e-5]
    special += [0.1, 1 / 3, 1e16, 123456789.0, np.nan, np.inf, -np.inf]
    raw[: len(special), 0] = special
    t = 1e-3 * np.arange(n) + 1.7e9  # epoch-like times keep all their digits too
    res = ismo.ObserverResult(
        t=t,
        velocity=raw[:, :nv],
        tau_ext=raw[:, nv : 2 * nv],
        sliding=raw[:, 2 * nv :],
        joint_names=paper_arm.joint_names,
        observer="ismo",
        faults=rng.integers(0, 256, n).astype(np.uint8),
    )
    path = write_estimates(tmp_path / "e.csv", res)
    text = path.read_bytes()
    assert b"\r" not in text and b'"' not in text and text.endswith(b"\n")
    lines = text.decode().split("\n")[:-1]
    assert lines[0] == ",".join(estimates_columns(paper_arm.joint_names))
    fields = [line.split(",") for line in lines[1:]]
    assert len(fields) == n and {len(f) for f in fields} == {2 + 3 * nv + 1}
    back = np.array([[float(x) for x in f[:-2]] for f in fields])
    expected = np.column_stack([t, raw])
    same = (back.view(np.int64) == expected.view(np.int64)) | (np.isnan(back) & np.isnan(expected))
    assert same.all(), np.argwhere(~same)[:5]
    # the notation may differ from repr (0.0001 for 1e-04, 0 for 0.0), the value may not
    assert {float(f[1]) for f in fields[:2]} == {0.0} and fields[1][1].startswith("-0")
    ints = np.array([[int(x) for x in f[-2:]] for f in fields])
    np.testing.assert_array_equal(ints[:, 0], res.valid)
    np.testing.assert_array_equal(ints[:, 1], res.faults)


def test_write_log_csv_reads_back_bit_for_bit(paper_arm, rng, tmp_path):
    n = 3000
    t = 1e-3 * np.arange(n)
    q = rng.normal(0.0, 0.5, (n, 3)) * 10.0 ** rng.integers(-12, 3, (n, 3))
    tau = rng.normal(0.0, 20.0, (n, 3))
    path = write_log(tmp_path / "log.csv", t, q, tau, paper_arm.joint_names, extra={"x": t})
    log = read_log(path, paper_arm)
    np.testing.assert_array_equal(log.q.view(np.int64), q.view(np.int64))
    np.testing.assert_array_equal(log.tau.view(np.int64), tau.view(np.int64))
    assert log.ignored_columns == ("x",)


def test_interrupted_csv_write_leaves_no_partial_file(paper_arm, sim, tmp_path, monkeypatch):
    import pyarrow.csv

    import ismo.io.logs as logs_mod

    obs = ismo.IntegralSlidingModeObserver(paper_arm, ismo.ISMOGains.paper(), dt=1e-3)
    res = obs.estimate(sim.q, sim.tau)
    monkeypatch.setattr(logs_mod, "_WRITE_CHUNK", 64)  # several blocks
    calls = []
    real = pyarrow.csv.CSVWriter

    class Interrupted(real):  # type: ignore[misc]
        def write_batch(self, batch):
            calls.append(batch.num_rows)
            if len(calls) == 3:
                raise KeyboardInterrupt
            return super().write_batch(batch)

    monkeypatch.setattr(pyarrow.csv, "CSVWriter", Interrupted)
    (tmp_path / "e.csv").write_text("old\n")
    with pytest.raises(KeyboardInterrupt):
        write_estimates(tmp_path / "e.csv", res)
    assert calls == [64, 64, 64]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["e.csv"]
    assert (tmp_path / "e.csv").read_text() == "old\n"  # the previous file is untouched


# -- ROS 2 bags -----------------------------------------------------------------------------
@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_rosbag_round_trip(paper_arm, sim, tmp_path, storage):
    pytest.importorskip("rosbags", reason="rosbags (extra ismo[ros]) is not installed")
    names = list(paper_arm.joint_names)
    perm = [1, 2, 0]  # message order differs from the model order
    bag = write_bag(
        tmp_path / f"bag_{storage}",
        sim.t + 100.0,
        sim.q[:, perm],
        sim.tau[:, perm],
        [names[i] for i in perm],
        v=sim.velocity[:, perm],
        storage=storage,
        extra_publisher=True,
    )
    log = read_log(bag, paper_arm)
    np.testing.assert_array_equal(log.q, sim.q)
    np.testing.assert_array_equal(log.tau, sim.tau)
    np.testing.assert_array_equal(log.velocity, sim.velocity)
    assert log.dt == pytest.approx(1e-3, rel=1e-6)
    assert log.t[0] == pytest.approx(100.0)
    assert log.ignored_columns == ("joint 'gripper_joint'",)


def test_rosbag_topic_option_and_errors(paper_arm, sim, tmp_path):
    pytest.importorskip("rosbags", reason="rosbags (extra ismo[ros]) is not installed")
    names = list(paper_arm.joint_names)
    bag = write_bag(tmp_path / "b", sim.t[:20], sim.q[:20], sim.tau[:20], names, topic="/arm/js")
    with pytest.raises(LogFormatError, match=r"no topic '/joint_states'.*/arm/js") as info:
        read_log(bag, paper_arm)
    assert "--topic" in str(info.value)
    log = read_log(bag, paper_arm, topic="/arm/js")
    np.testing.assert_array_equal(log.q, sim.q[:20])
    short = write_bag(tmp_path / "c", sim.t[:5], sim.q[:5, :2], sim.tau[:5, :2], names[:2])
    with pytest.raises(LogFormatError, match="lacks .*'joint3'"):
        read_log(short, paper_arm)
    with pytest.raises(InvalidParameterError, match="only applies to ROS 2 bags"):
        write_log(tmp_path / "x.csv", sim.t, sim.q, sim.tau, names)
        read_log(tmp_path / "x.csv", paper_arm, topic="/js")


def test_rosbag_without_rosbags_asks_for_the_extra(paper_arm, tmp_path, monkeypatch):
    (tmp_path / "bag").mkdir()
    (tmp_path / "bag" / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    monkeypatch.setitem(sys.modules, "rosbags.highlevel", None)
    with pytest.raises(MissingDependencyError, match=r"pip install 'ismo\[ros\]'"):
        read_log(tmp_path / "bag", paper_arm)


def test_epoch_timestamps_keep_the_sample_period_exact(tmp_path):
    # At t ≈ 1.7e9 s a float resolves only ~2.4e-7 s; the median interval then misread dt
    # (0.000999928 s) and a 4 kHz log was taken as non-uniform and resampled.
    robot = ismo.Robot.paper_arm()
    rng = np.random.default_rng(0)
    n = 1001
    q = 0.1 * rng.standard_normal((n, 3))
    tau = rng.standard_normal((n, 3))
    for dt in (1e-3, 2.5e-4):
        path = tmp_path / f"epoch_{dt:g}.csv"
        write_log(path, 1.7e9 + dt * np.arange(n), q, tau, robot.joint_names)
        log = read_log(path, robot)
        assert not log.resampled and len(log) == n
        assert abs(log.dt - dt) < 1e-9 * dt


def test_csv_with_a_byte_order_mark_is_read(tmp_path):
    robot = ismo.Robot.paper_arm()
    path = tmp_path / "plain.csv"
    t = 1e-3 * np.arange(5)
    write_log(path, t, np.zeros((5, 3)), np.ones((5, 3)), robot.joint_names)
    bom = tmp_path / "bom.csv"
    bom.write_bytes(b"\xef\xbb\xbf" + path.read_bytes())  # as spreadsheet exports write it
    np.testing.assert_array_equal(read_log(bom, robot).tau, read_log(path, robot).tau)


def test_complex_arrays_in_npz_are_refused(tmp_path):
    robot = ismo.Robot.paper_arm()
    path = tmp_path / "complex.npz"
    t = 1e-3 * np.arange(5)
    np.savez(path, t=t, q=np.zeros((5, 3)) + 1j, tau=np.zeros((5, 3)))
    with pytest.raises(ismo.LogFormatError, match="complex"):
        read_log(path, robot)


def test_repair_auto_times_a_log_from_its_velocity_and_otherwise_snaps(paper_arm, sim, tmp_path):
    # A logger that stamps late: ±0.3 ms of jitter on a 1 kHz log with a velocity column.
    rng = np.random.default_rng(7)
    t = sim.t + rng.uniform(-3e-4, 3e-4, len(sim.t))
    t[0] = sim.t[0]
    with_v = write_log(tmp_path / "v.csv", t, sim.q, sim.tau, paper_arm.joint_names, v=sim.velocity)
    without = write_log(tmp_path / "n.csv", t, sim.q, sim.tau, paper_arm.joint_names)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        auto_v = read_log(with_v, paper_arm, repair_timestamps="auto", resample=False)
        auto_n = read_log(without, paper_arm, repair_timestamps="auto", resample=False)
        snap = read_log(with_v, paper_arm, repair_timestamps="snap", resample=False)
    assert auto_v.repairs is not None and auto_v.repairs.from_velocity
    assert "rebuilt from the velocity" in auto_v.repairs.summary()
    assert auto_n.repairs is not None and not auto_n.repairs.from_velocity
    assert snap.repairs is not None and "snapped" in snap.repairs.summary()
    # Timed from the velocity, the intervals are the robot's 1 ms ticks again.
    np.testing.assert_allclose(np.diff(auto_v.t), 1e-3, rtol=0, atol=1e-6)
    with pytest.raises(InvalidParameterError, match="'auto'"):
        read_log(with_v, paper_arm, repair_timestamps="sometimes")
