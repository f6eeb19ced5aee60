"""Tests of ismo.batch: `ismo batch` on a small in-process Dask cluster (docs/fleet.md).

The logs are the paper arm's (Table V gains, nothing to design), 2 s at 1 kHz; the cluster
is one in-process worker with two threads, shared by the module, so the tests cost
seconds. The benchmark tests/benchmarks/bench_batch.py runs the issue's fleet.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("distributed", reason="ismo[batch] is part of the test extra")
fsspec = pytest.importorskip("fsspec")

from _fleet import corrupt, trajectory, write_fleet_log  # noqa: E402
from ismo import Robot  # noqa: E402
from ismo.batch import read_summary, report, run  # noqa: E402
from ismo.batch.summary import COLUMNS  # noqa: E402
from ismo.cli import comparison, main  # noqa: E402
from ismo.errors import InvalidParameterError, IsmoError  # noqa: E402
from ismo.io.logs import read_estimates, read_log  # noqa: E402
from ismo.model.robot import robots_dir  # noqa: E402

URDF = str(robots_dir() / "paper_arm.urdf")


@pytest.fixture(scope="module")
def client():
    from distributed import Client, LocalCluster

    cluster = LocalCluster(
        n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None
    )
    c = Client(cluster)
    yield c
    c.close()
    cluster.close()


@pytest.fixture(scope="module")
def traj():
    return trajectory(Robot.paper_arm(), 2.0, 1e-3)


@pytest.fixture
def fleet(tmp_path, traj):
    """Two robots' folders (a: 2 logs, b: 1 log and 1 corrupted log)."""
    arm = Robot.paper_arm()
    root = tmp_path / "fleet"
    (root / "a").mkdir(parents=True)
    (root / "b").mkdir()
    for i in range(2):
        write_fleet_log(root / "a" / f"day{i}.csv", arm, traj, seed=i)
    write_fleet_log(root / "b" / "day0.csv", arm, traj, seed=7)
    corrupt(root / "b" / "day1.csv", "nan_in_q", arm, traj)
    return root


def _single(log: Path, out: Path, *extra: str) -> bytes:
    assert main(["estimate", "--urdf", URDF, "--log", str(log), "--out", str(out), *extra]) == 0
    return out.read_bytes()


def test_outputs_are_the_single_log_commands_and_the_summary_measures_them(
    client, fleet, tmp_path, capsys
):
    out = tmp_path / "out"
    df = run(str(fleet / "*" / "*.csv"), "estimate", client, out=out, urdf=URDF)
    assert list(df.columns) == [c[0] for c in COLUMNS]
    assert (out / "summary.parquet").is_file()
    # The worker's printing is captured: nothing of the command reached the terminal.
    assert "estimates:" not in capsys.readouterr().out
    arm = Robot.paper_arm()
    for key in ("a/day0", "a/day1", "b/day0"):
        log = fleet / f"{key}.csv"
        produced = out / f"{key}_estimates.csv"
        assert produced.read_bytes() == _single(log, tmp_path / "single.csv")
        rows = df[df["key"] == key]
        assert list(rows["joint"]) == list(arm.joint_names)
        res = read_estimates(produced)
        ref = read_log(log, arm, resample=False).tau_ext
        c = comparison(res, ref)
        np.testing.assert_allclose(rows["bias"], c["bias"], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(rows["rms"], c["rms"], rtol=1e-12)
        assert rows["valid_share"].iloc[0] == pytest.approx(np.mean(res.valid))
        assert rows["samples"].iloc[0] == len(res)
        recovering = int(np.count_nonzero(np.asarray(res.faults) & 16))
        assert rows["faults_recovering"].iloc[0] == recovering
        assert set(rows["status"]) == {"ok"} and rows["error"].isna().all()
        assert rows["robot"].iloc[0] == "paper_arm"
        assert len(rows["settings_hash"].iloc[0]) == 64
    bad = df[df["key"] == "b/day1"]
    assert len(bad) == 1 and bad["status"].iloc[0] == "failed"
    error = bad["error"].iloc[0]
    assert "\n" not in error and "'q_joint1'" in error and "nan" in error
    assert not (out / "b" / "day1_estimates.csv").exists()


def test_a_rerun_redoes_only_what_is_unfinished_or_changed(client, fleet, tmp_path, traj):
    out = tmp_path / "out"
    pattern = str(fleet / "*" / "*.csv")
    first = run(pattern, "estimate", client, out=out, urdf=URDF)
    seen = []
    again = run(pattern, "estimate", client, out=out, urdf=URDF, progress=seen.append)
    # The corrupted log has no output, so it is tried again; the others are skipped.
    assert (seen[-1].done, seen[-1].skipped, seen[-1].failed) == (4, 3, 1)
    keep = [c for c in first.columns if c != "run_time"]
    ok = first["status"] == "ok"
    assert again[keep].equals(first[keep])
    assert again.loc[ok, "run_time"].equals(first.loc[ok, "run_time"])
    # An interrupted batch: one output lost, one log changed, one finished record.
    (out / "a" / "day1_estimates.csv").unlink()
    write_fleet_log(fleet / "b" / "day0.csv", Robot.paper_arm(), traj, seed=8)
    seen.clear()
    third = run(pattern, "estimate", client, out=out, urdf=URDF, progress=seen.append)
    assert (seen[-1].skipped, seen[-1].failed) == (1, 1)
    b0 = third[third["key"] == "b/day0"]
    assert (b0["input_hash"] != first[first["key"] == "b/day0"]["input_hash"].iloc[0]).all()
    # Other settings are another hash: nothing is skipped.
    seen.clear()
    run(pattern, "estimate", client, out=out, urdf=URDF, delay=0.01, progress=seen.append)
    assert seen[-1].skipped == 0


def test_strict_raises_after_writing_the_summary(client, fleet, tmp_path):
    out = tmp_path / "out"
    with pytest.raises(IsmoError, match="1 of 4 jobs failed"):
        run(str(fleet / "*" / "*.csv"), "estimate", client, out=out, urdf=URDF, strict=True)
    assert len(read_summary(str(out))) == 3 * 3 + 1


def test_the_command_line_through_a_scheduler_address(client, fleet, tmp_path, capsys):
    out = tmp_path / "out"
    listfile = tmp_path / "logs.lst"
    listfile.write_text(f"# two logs\n{fleet / 'a' / 'day0.csv'}\n{fleet / 'b' / 'day1.csv'}\n")
    argv = ["batch", "estimate", "--logs", str(listfile), "--out", str(out), "--urdf", URDF,
            "--scheduler", client.scheduler.address]  # fmt: skip
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "batch: 2/2 done (0 skipped, 1 failed)" in text
    assert "failed:" in text and "summary:" in text
    assert (out / "a" / "day0_estimates.csv").is_file()
    assert main([*argv, "--strict"]) == 1
    assert main(["batch", "report", str(out), "--plot", str(tmp_path / "fleet.png")]) == 0
    text = capsys.readouterr().out
    assert "paper_arm" in text and "valid_share" in text and "failed: b/day1" in text
    assert (tmp_path / "fleet.png").stat().st_size > 0


def test_in_memory_file_system(client, fleet, tmp_path):
    mem = fsspec.filesystem("memory")
    for p in sorted(fleet.rglob("*.csv")):
        mem.pipe(f"/fleet27/{p.relative_to(fleet).as_posix()}", p.read_bytes())
    try:
        df = run("memory://fleet27/*/*.csv", "estimate", client, out="memory://out27", urdf=URDF)
        assert (df["status"] == "ok").sum() == 9
        produced = mem.cat("/out27/a/day0_estimates.csv")
        assert produced == _single(fleet / "a" / "day0.csv", tmp_path / "single.csv")
        assert mem.exists("/out27/summary.parquet")
        assert len(read_summary("memory://out27")) == 10
        assert not [p for p in mem.find("/out27") if p.endswith(".tmp")]
    finally:
        mem.rm("/fleet27", recursive=True)
        mem.rm("/out27", recursive=True)


def test_sweep_runs_each_observer_and_delay_as_the_single_command(client, fleet, tmp_path):
    out = tmp_path / "out"
    log = fleet / "a" / "day0.csv"
    df = run([str(log)], "sweep", client, out=out, urdf=URDF, observers=["ismo", "momentum"],
             delays=[0.005, 0.02])  # fmt: skip
    assert sorted(set(zip(df["observer"], df["delay"], strict=True))) == [
        ("ismo", 0.005), ("ismo", 0.02), ("momentum", 0.005), ("momentum", 0.02)
    ]  # fmt: skip
    produced = out / "day0_momentum_20ms_estimates.csv"
    expected = _single(log, tmp_path / "s.csv", "--observer", "momentum", "--delay", "0.02")
    assert produced.read_bytes() == expected
    outputs = df.drop_duplicates("output")
    assert len(outputs) == 4 and len({Path(o).read_bytes() for o in outputs["output"]}) == 4


def test_detect_calibrates_per_robot_and_finds_the_pulses(client, tmp_path, traj):
    arm = Robot.paper_arm()
    root = tmp_path / "fleet"
    root.mkdir()
    write_fleet_log(root / "quiet.csv", arm, traj, seed=1, contacts=0)
    write_fleet_log(root / "busy.csv", arm, traj, seed=2, contacts=2)
    out = tmp_path / "out"
    df = run(str(root / "*.csv"), "detect", client, out=out, urdf=URDF,
             contact_free="quiet*", k=4.0)  # fmt: skip
    per_log = df.drop_duplicates("key").set_index("key")["contacts"]
    assert per_log["busy"] >= 1 and per_log["quiet"] == 0
    lines = (out / "busy_contacts.csv").read_text().splitlines()
    assert lines[0] == "start,end,onset,joints" and len(lines) == 1 + per_log["busy"]
    assert (df["threshold"] > 0).all()
    expected = _single(root / "busy.csv", tmp_path / "s.csv")
    assert (out / "busy_estimates.csv").read_bytes() == expected


def test_identify_is_one_model_per_robot(client, tmp_path, traj):
    arm = Robot.paper_arm()
    root = tmp_path / "fleet"
    root.mkdir()
    long = trajectory(arm, 6.0, 2e-3)
    write_fleet_log(root / "free.csv", arm, long, seed=3, contacts=0)
    out = tmp_path / "out"
    df = run(str(root / "*.csv"), "identify", client, out=out, urdf=URDF, validation="none")
    assert set(df["robot"]) == {"paper_arm"} and (df["status"] == "ok").all()
    single = tmp_path / "single" / "paper_arm.urdf"  # the model is named by its file
    single.parent.mkdir()
    argv = ["identify", "--urdf", URDF, "--log", str(root / "free.csv"), "--out", str(single),
            "--validation", "none"]  # fmt: skip
    assert main(argv) == 0
    assert (out / "paper_arm.urdf").read_bytes() == single.read_bytes()
    assert np.isfinite(df["rms"]).all()


def test_a_robot_table_names_the_robots(client, fleet, tmp_path):
    table = tmp_path / "robots.toml"
    table.write_text(
        f'[robot.left]\nlogs = "a/*"\noptions = "--urdf {URDF}"\n'
        f'[robot.right]\nlogs = "b/*"\noptions = "--urdf {URDF}"\n'
    )
    df = run(str(fleet / "*" / "*.csv"), "estimate", client, out=tmp_path / "o",
             robots=str(table))  # fmt: skip
    assert dict(df.drop_duplicates("key").set_index("key")["robot"]) == {
        "a/day0": "left", "a/day1": "left", "b/day0": "right", "b/day1": "right"
    }  # fmt: skip
    fleet_table = report(str(tmp_path / "o"), plot="", print_fn=lambda s: None)
    assert list(fleet_table.index) == ["left", "right"]
    assert fleet_table.loc["right", "failed"] == 1


def test_mistakes_are_refused_before_any_work(client, fleet, tmp_path):
    pattern = str(fleet / "*" / "*.csv")
    out = tmp_path / "out"
    cases = [
        (dict(task="nosuch"), "Unknown batch task"),
        (dict(logs=str(tmp_path / "none*.csv")), "matches no log"),
        (dict(nosuch_option=1), "--nosuch-option"),
        (dict(log="x.csv"), "--log is set by ismo batch"),
        (dict(task="sweep"), "--observers"),
        (dict(workers=2), "--workers sizes the local cluster"),
    ]
    for change, fragment in cases:
        kw = {"logs": pattern, "task": "estimate", "urdf": URDF, **change}
        with pytest.raises(InvalidParameterError, match=fragment):
            run(kw.pop("logs"), kw.pop("task"), client, out=out, **kw)
    assert not out.exists()
    assert main(["estimate", "--urdf", URDF, "--log", "x.csv", "--bogus"]) == 2
    assert main(["batch", "estimate", "--out", str(out)]) == 1


def test_help_names_the_tasks(capsys):
    assert main(["batch", "--help"]) == 0
    text = capsys.readouterr().out
    for word in ("estimate", "detect", "identify", "sweep", "report", "--scheduler", "[N m]"):
        assert word in text


def test_copy_of_a_batch_folder_resumes(client, fleet, tmp_path):
    """Records are relative to the output folder's own files, not to where it was."""
    out = tmp_path / "out"
    run(str(fleet / "a" / "*.csv"), "estimate", client, out=out, urdf=URDF)
    moved = tmp_path / "moved"
    shutil.copytree(out, moved)
    seen = []
    run(str(fleet / "a" / "*.csv"), "estimate", client, out=moved, urdf=URDF,
        progress=seen.append)  # fmt: skip
    assert seen[-1].skipped == 2
