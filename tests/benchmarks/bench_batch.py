"""Benchmark of ``ismo batch`` (issue 27): a simulated fleet on Dask, each target beside its figure.

Run::

    PYTHONPATH=src python tests/benchmarks/bench_batch.py [--logs 200] [--duration 60]
        [--long-duration 600] [--work DIR] [--skip-memory]

The fleet: ``--logs`` logs of the Panda (arm without hand), the UR10 and the paper arm,
``--duration`` s at 1 kHz each (tests/_fleet.py: a smooth motion, torque from the model's
inverse dynamics minus two external-torque pulses, the pulses as the reference column),
10 of them corrupted in the ways of the reliability battery. Targets:

1. every clean log's output identical bit for bit to the single-log command's (the serial
   loop below *is* the single-log command, ``ismo.cli.main`` per log), and one row with an
   error per corrupted log;
2. 2 local workers against the serial loop: >= 1.7x faster;
3. scheduler overhead per log <= 5 % of its estimate time (the gap between a worker's
   consecutive jobs, plus the job's own time outside the command: hashing, summary rows,
   record);
4. the batch killed (SIGKILL of its process group) at about half way and rerun: only the
   unfinished logs run again, and the final summary equals the uninterrupted run's
   (``run_time`` aside: a wall time; ``output`` relative to each run's folder);
5. a real ``dask scheduler`` and two ``dask worker`` processes through ``--scheduler``:
   the same summary as the local run;
6. memory per worker on 10-minute 1 kHz logs (Panda, UR10): peak RSS <= 1 GB.

The default gains are designed once per robot into a temporary ``ISMO_CACHE_DIR`` before
anything is timed. The machine is shared: the figures of one run are ratios within it.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(HERE.parent))  # tests/_fleet.py

import ismo  # noqa: E402
from _fleet import CORRUPTIONS, corrupt, trajectory, write_fleet_log  # noqa: E402
from ismo.batch import run  # noqa: E402
from ismo.cli import main  # noqa: E402

PAPER_URDF = str(ROOT / "robots" / "paper_arm.urdf")
ROBOTS = {
    "panda": "--robot panda --locked-joint panda_finger_joint1 panda_finger_joint2 "
    "--remove-subtree panda_hand",
    "ur10": "--robot ur10",
    "paper_arm": f"--urdf {PAPER_URDF}",
}


def robot(name: str) -> ismo.Robot:
    if name == "panda":
        r = ismo.Robot.from_example_robot_data(
            "panda", locked_joints=("panda_finger_joint1", "panda_finger_joint2")
        )
        return r.without_subtree("panda_hand")
    if name == "ur10":
        return ismo.Robot.from_example_robot_data("ur10")
    return ismo.Robot.paper_arm()


def robot_table(path: Path) -> Path:
    lines = []
    for name, opts in ROBOTS.items():
        lines += [f"[robot.{name}]", f'logs = "{name}/*"', f'options = "{opts}"', ""]
    path.write_text("\n".join(lines))
    return path


def make_fleet(folder: Path, n: int, duration: float) -> list[tuple[str, Path]]:
    """n logs, (robot, path); the last 10 corrupted, one per corruption of the battery."""
    names = list(ROBOTS)
    trajs = {name: trajectory(robot(name), duration, 1e-3) for name in names}
    out = []
    for i in range(n):
        name = names[i % len(names)]
        (folder / name).mkdir(parents=True, exist_ok=True)
        k = i - (n - len(CORRUPTIONS))
        if k >= 0:
            path = folder / name / f"bad{k:02d}_{CORRUPTIONS[k]}.csv"
            corrupt(path, CORRUPTIONS[k], robot(name), trajs[name])
        else:
            path = folder / name / f"day{i:03d}.csv"
            write_fleet_log(path, robot(name), trajs[name], seed=i)
        out.append((name, path))
    return out


def serial_loop(logs: list[tuple[str, Path]], out: Path) -> tuple[float, dict[str, bytes]]:
    """The single-log command over every log, one after the other, in this process."""
    outputs = {}
    cpu = time.process_time()
    start = time.perf_counter()
    for name, path in logs:
        target = out / name / f"{path.stem}_estimates.csv"
        argv = ["estimate", *ROBOTS[name].split(), "--log", str(path), "--out", str(target)]
        with open(os.devnull, "w") as sink:
            old, sys.stdout, olderr, sys.stderr = sys.stdout, sink, sys.stderr, sink
            try:
                code = main(argv)
            finally:
                sys.stdout, sys.stderr = old, olderr
        if code == 0:
            outputs[f"{name}/{path.stem}"] = target.read_bytes()
    SERIAL_CPU.append(time.process_time() - cpu)
    return time.perf_counter() - start, outputs


#: CPU time [s] of each serial loop (this process), for the load-independent figure.
SERIAL_CPU: list[float] = []


def comparable(df, out: Path):
    """The summary without its wall times, outputs relative to the batch's folder."""
    keep = df.drop(columns=["run_time"]).copy()
    keep["output"] = [str(o).replace(str(out), "OUT") for o in keep["output"]]
    return keep.reset_index(drop=True)


def local_client(workers: int):
    """The cluster `ismo batch` starts without --scheduler (ismo.batch.engine.local_cluster)."""
    from distributed import Client

    from ismo.batch.engine import local_cluster

    cluster = local_cluster(workers, dashboard_address=None)
    return Client(cluster), cluster


def overhead(outcomes) -> dict[str, float]:
    """Per-log overhead [s]: the gap between a worker's consecutive jobs plus the job's time
    outside the command, in steady state (each worker's first job, which imports ismo and
    builds its caches, is reported apart as start-up), and the mean command time [s]."""
    ran = [o for o in outcomes if not o.skipped and not o.failed]
    by_worker: dict[str, list] = {}
    for o in ran:
        by_worker.setdefault(o.worker, []).append(o)
    steady, first = [], []
    for jobs in by_worker.values():
        jobs.sort(key=lambda o: o.started)
        first.append((jobs[0].finished - jobs[0].started) - jobs[0].command_time)
        for prev, o in zip(jobs[:-1], jobs[1:], strict=True):
            gap = max(0.0, o.started - prev.finished)
            steady.append(gap + (o.finished - o.started) - o.command_time)
    return {
        "steady": float(np.mean(steady)) if steady else float("nan"),
        "first": float(np.mean(first)),
        "command": float(np.mean([o.command_time for o in ran])),
    }


def killed_and_rerun(table: Path, pattern: str, out: Path, total: int) -> dict[str, object]:
    """Start the CLI batch, SIGKILL its process group at ~half way, rerun it in-process."""
    shutil.rmtree(out, ignore_errors=True)
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    cmd = [sys.executable, "-m", "ismo", "batch", "estimate", "--logs", pattern, "--out",
           str(out), "--robots", str(table), "--workers", "2"]  # fmt: skip
    proc = subprocess.Popen(
        cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
    )
    records = out / ".ismo-batch"
    clean = total - len(CORRUPTIONS)
    while proc.poll() is None:
        done = len(list(records.rglob("*.json"))) if records.exists() else 0
        if done >= clean // 2:
            break
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    time.sleep(1.0)
    before = len(list(records.rglob("*.json")))
    client, cluster = local_client(2)
    outcomes: list = []
    try:
        df = run(pattern, "estimate", client, out=out, robots=str(table), outcomes=outcomes)
    finally:
        client.close()
        cluster.close()
    ran = sum(not o.skipped for o in outcomes)
    skipped = sum(o.skipped for o in outcomes)
    return {"records_at_kill": before, "skipped": skipped, "ran": ran, "df": df}


def real_scheduler(table: Path, pattern: str, out: Path, work: Path) -> tuple[object, float]:
    """`dask scheduler` + two `dask worker` processes, the batch through --scheduler."""
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    dask = str(Path(sys.executable).with_name("dask"))
    sched_file = work / "scheduler.json"
    shutil.rmtree(out, ignore_errors=True)
    sched_file.unlink(missing_ok=True)

    def spawn(*args: str) -> subprocess.Popen:
        return subprocess.Popen([dask, *args], env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, start_new_session=True)  # fmt: skip

    procs = [spawn("scheduler", "--scheduler-file", str(sched_file), "--port", "0",
                   "--no-dashboard")]  # fmt: skip
    try:
        for _ in range(100):
            if sched_file.exists() and sched_file.stat().st_size:
                break
            time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        for _ in range(2):
            procs.append(spawn("worker", address, "--nthreads", "1", "--nworkers", "1",
                               "--no-dashboard"))  # fmt: skip
        from distributed import Client

        with Client(address) as c:
            c.wait_for_workers(2, timeout=60)
        start = time.perf_counter()
        code = subprocess.run(
            [sys.executable, "-m", "ismo", "batch", "estimate", "--logs", pattern, "--out",
             str(out), "--robots", str(table), "--scheduler", address],  # fmt: skip
            env=env, capture_output=True, text=True,
        ).returncode  # fmt: skip
        elapsed = time.perf_counter() - start
        assert code == 0, code
        from ismo.batch import read_summary

        return read_summary(str(out)), elapsed
    finally:
        for p in reversed(procs):
            os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            p.wait(timeout=30)


def memory(work: Path, duration: float) -> dict[str, float]:
    """Peak RSS [MB] of each of 2 fresh local workers on one long log each."""
    folder = work / "long"
    for i, name in enumerate(("panda", "ur10")):
        (folder / name).mkdir(parents=True, exist_ok=True)
        r = robot(name)
        write_fleet_log(folder / name / "long.csv", r, trajectory(r, duration, 1e-3), seed=i)
    table = robot_table(work / "robots_long.toml")
    shutil.rmtree(work / "long_out", ignore_errors=True)
    client, cluster = local_client(2)
    try:
        df = run(str(folder / "*" / "*.csv"), "estimate", client, out=work / "long_out",
                 robots=str(table))  # fmt: skip
        assert (df["status"] == "ok").all(), df["error"].dropna().tolist()

        def peak() -> float:
            import resource

            return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0

        peaks = client.run(peak)
    finally:
        client.close()
        cluster.close()
    return {str(k): float(v) for k, v in peaks.items()}


def line(name: str, figure: str, target: str, met: bool | None) -> None:
    verdict = "" if met is None else "met" if met else "NOT MET"
    print(f"  {name:<58} {figure:>26}   target {target:<22} {verdict}")


def main_bench() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--logs", type=int, default=200)
    p.add_argument("--duration", type=float, default=60.0, help="length of each log [s]")
    p.add_argument("--long-duration", type=float, default=600.0, help="memory logs [s]")
    p.add_argument("--work", type=Path, default=None,
                   help="work folder (default: temporary); parts run later reuse its fleet "
                   "and its local batch")  # fmt: skip
    p.add_argument("--parts", default="speed,kill,remote,memory",
                   help="comma-separated parts: speed (targets 1-3), kill (4), remote (5), "
                   "memory (6); remote and kill compare with the speed part's summary")  # fmt: skip
    args = p.parse_args()
    parts = set(args.parts.split(","))
    work = args.work or Path(tempfile.mkdtemp(prefix="bench-batch-"))
    work.mkdir(parents=True, exist_ok=True)
    os.environ.setdefault("ISMO_CACHE_DIR", str(work / "gain-cache"))
    print(f"work folder {work}; ismo {ismo.__version__}; {os.cpu_count()} CPUs; parts {args.parts}")
    from ismo.batch import read_summary

    t0 = time.perf_counter()
    fleet = work / "fleet"
    spec = f"{args.logs} x {args.duration:g} s"
    if not (work / "fleet.txt").exists() or (work / "fleet.txt").read_text() != spec:
        logs = make_fleet(fleet, args.logs, args.duration)
        (work / "fleet.txt").write_text(spec)
    else:
        logs = [(p.parent.name, p) for p in sorted(fleet.glob("*/*.csv"))]
    table = robot_table(work / "robots.toml")
    pattern = str(fleet / "*" / "*.csv")
    took = time.perf_counter() - t0
    print(f"fleet: {len(logs)} logs of {args.duration:g} s at 1 kHz ({took:.0f} s)")
    clean = len(logs) - len(CORRUPTIONS)
    results = []

    if "speed" in parts:
        # Design (or load) each robot's default gains once, before anything is timed.
        for name in ROBOTS:
            first = next(p for n, p in logs if n == name and p.stem.startswith("day"))
            serial_loop([(name, first)], work / "warm")
        load0 = os.getloadavg()[0]
        t_serial, serial = serial_loop(logs, work / "serial")
        print(f"serial loop: {t_serial:.1f} s ({len(serial)} outputs); load average "
              f"{load0:.1f} at the start, {os.getloadavg()[0]:.1f} at the end")  # fmt: skip
        shutil.rmtree(work / "batch", ignore_errors=True)  # a batch there would be skipped
        client, cluster = local_client(2)
        outcomes: list = []
        try:
            cpu0 = client.run(time.process_time)
            load0 = os.getloadavg()[0]
            start = time.perf_counter()
            df = run(pattern, "estimate", client, out=work / "batch", robots=str(table),
                     outcomes=outcomes)  # fmt: skip
            t_batch = time.perf_counter() - start
            cpu1 = client.run(time.process_time)
            batch_cpu = sum(cpu1[k] - cpu0[k] for k in cpu1)
            print(f"    load average {load0:.1f} at the start, {os.getloadavg()[0]:.1f} at the end")
        finally:
            client.close()
            cluster.close()
        print(f"batch, 2 local workers: {t_batch:.1f} s (cluster start-up included)")
        per_log = df.drop_duplicates("key")
        ok = per_log[per_log["status"] == "ok"]
        failed = per_log[per_log["status"] != "ok"]
        same = sum(
            (work / "batch" / f"{k}_estimates.csv").read_bytes() == serial.get(k, b"")
            for k in ok["key"]
        )
        for _, row in failed.iterrows():
            print(f"    failed {row['key']}: {row['error'][:100]}")
        cost = overhead(outcomes)
        print(f"    per worker start-up (first job, outside the command): {cost['first']:.2f} s")
        results += [
            ("outputs identical to the single-log command's", f"{same} of {clean}",
             f"{clean} of {clean}", same == clean == len(ok)),
            ("corrupted logs as summary rows with their errors", f"{len(failed)} rows",
             f"{len(CORRUPTIONS)} rows",
             len(failed) == len(CORRUPTIONS) and bool(failed["error"].notna().all())),
            ("2 local workers vs the serial loop",
             f"{t_serial:.0f} s / {t_batch:.0f} s = {t_serial / t_batch:.2f}x", ">= 1.7x",
             t_serial / t_batch >= 1.7),
            ("  CPU time: serial loop / the 2 workers together",
             f"{SERIAL_CPU[-1]:.0f} s / {batch_cpu:.0f} s = {SERIAL_CPU[-1] / batch_cpu:.2f}",
             "(2 x this: idle-machine bound)", None),
            ("scheduler overhead per log / its estimate time",
             f"{1e3 * cost['steady']:.0f} ms / {1e3 * cost['command']:.0f} ms = "
             f"{100 * cost['steady'] / cost['command']:.1f} %", "<= 5 %",
             cost["steady"] / cost["command"] <= 0.05),
        ]  # fmt: skip
    reference = comparable(read_summary(str(work / "batch")), work / "batch")

    if "kill" in parts:
        rerun = killed_and_rerun(table, pattern, work / "killed", len(logs))
        same_summary = comparable(rerun["df"], work / "killed").equals(reference)
        redo = rerun["ran"] == len(logs) - rerun["skipped"]
        results += [
            ("killed at ~half way: records at the kill / skipped on rerun",
             f"{rerun['records_at_kill']} / {rerun['skipped']} (ran {rerun['ran']})",
             "skipped = records", redo and rerun["skipped"] == rerun["records_at_kill"]),
            ("  final summary equal to the uninterrupted run's", str(same_summary), "True",
             same_summary),
        ]  # fmt: skip

    if "remote" in parts:
        remote, t_remote = real_scheduler(table, pattern, work / "remote", work)
        same_remote = comparable(remote, work / "remote").equals(reference)
        results.append(("dask scheduler + 2 dask workers via --scheduler: same summary",
                        f"{same_remote} ({t_remote:.0f} s)", "True", same_remote))  # fmt: skip

    if "memory" in parts:
        peaks = memory(work, args.long_duration)
        worst = max(peaks.values())
        results.append((f"peak RSS per worker, {args.long_duration / 60:g}-min 1 kHz logs",
                        " / ".join(f"{v:.0f} MB" for v in peaks.values()), "<= 1024 MB",
                        worst <= 1024))  # fmt: skip

    print(f"\ntargets (issue 27), fleet of {spec}:")
    for r in results:
        line(*r)
    print(f"\ntotal {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main_bench())
