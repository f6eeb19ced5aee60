"""Reliability benchmark of issue 26: hostile inputs refused within 5 s and 200 MB.

Each case runs ``python -m ismo estimate`` on the paper arm in a fresh process and
measures its wall time and peak resident memory (``ru_maxrss`` of the child), printed
beside the target:

    * a 2 GB file without line breaks as ``--log`` (a CSV whose "header" never ends);
    * a FIFO (named pipe) as ``--log`` that nobody writes to;
    * ``/dev/zero`` as ``--log``;
    * an NPZ log whose ignored array is 8 GB of zeros compressed to a few MB (a
      compression bomb), and one whose ``q`` header claims 8 GB.

The bomb's ignored array is never decompressed, so that log is read and estimated
(exit 0); the others are refused with one ``ismo: error:`` line (exit 1). Every case
must take at most 5 s and 200 MB. The interpreter and imports alone take about 100 MB
(numpy, pyarrow, Pinocchio), which is part of the figure.

The 1 h soak (no drift, flat memory) is ``tests/benchmarks/bench_longrun.py``; run it
after this, as the issue asks it to be unchanged.

Usage:
    python tests/benchmarks/bench_reliability.py [--size-gb 2] [--bomb-gb 8] [--keep DIR]
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np

from ismo.io.logs import write_log
from ismo.model.robot import Robot, robots_dir
from ismo.sim.scenarios import paper_scenario

TIME_LIMIT = 5.0  # [s]
MEMORY_LIMIT = 200e6  # [bytes]


#: The child: the ismo command line, then its own peak RSS on stderr (VmHWM [kB]: unlike
#: ru_maxrss, which keeps the forking parent's peak across exec, it is the child's own).
_CHILD = (
    "import sys\n"
    "from ismo.cli import main\n"
    "code = main(sys.argv[1:])\n"
    "hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM')]\n"
    "print('MAXRSS', hwm[0].split()[1], file=sys.stderr)\n"
    "sys.exit(code)\n"
)


def run(argv: list[str], timeout: float = 60.0) -> tuple[int, float, float, str]:
    """(exit status, wall time [s], peak RSS of the child [bytes], its error line)."""
    start = time.perf_counter()
    try:
        proc = subprocess.run(
            [sys.executable, "-c", _CHILD, *argv],
            capture_output=True,
            text=True,
            timeout=timeout,
            env=dict(os.environ, MPLBACKEND="Agg"),
        )
    except subprocess.TimeoutExpired:
        return -1, time.perf_counter() - start, float("nan"), "timed out"
    wall = time.perf_counter() - start
    lines = [x for x in proc.stderr.splitlines() if x.strip()]
    rss = [1024.0 * float(x.split()[1]) for x in lines if x.startswith("MAXRSS")]
    errors = [x for x in lines if x.startswith("ismo: error")]
    return proc.returncode, wall, rss[0] if rss else float("nan"), errors[0] if errors else ""


def bomb(
    path: Path, t: np.ndarray, q: np.ndarray, tau: np.ndarray, gb: float, *, used: bool
) -> None:
    """An NPZ log with an ``gb``-GB array of zeros: ignored (``junk``), or claimed by ``q``."""
    n = int(gb * 1e9 / 8)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        arrays = {"t": t, "tau": tau} if used else {"t": t, "q": q, "tau": tau}
        for key, a in arrays.items():
            with z.open(f"{key}.npy", "w") as f:
                np.lib.format.write_array(f, np.asarray(a))
        with z.open("q.npy" if used else "junk.npy", "w", force_zip64=True) as f:
            header = {"descr": "<f8", "fortran_order": False, "shape": (n,)}
            np.lib.format.write_array_header_2_0(f, header)
            if not used:
                block = bytes(1 << 24)
                left = 8 * n
                while left > 0:
                    f.write(block[: min(left, len(block))])
                    left -= len(block)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--size-gb", type=float, default=2.0, help="size of the file without newlines")
    ap.add_argument("--bomb-gb", type=float, default=8.0, help="decompressed size of the bomb")
    ap.add_argument("--keep", type=Path, default=None, help="work in this folder and keep it")
    args = ap.parse_args()
    work = args.keep or Path(tempfile.mkdtemp(prefix="ismo-bench-reliability-"))
    work.mkdir(parents=True, exist_ok=True)
    urdf = work / "arm.urdf"
    shutil.copy(robots_dir() / "paper_arm.urdf", urdf)
    sim = paper_scenario("sin", duration=2.0).run(substeps=2)
    names = Robot.paper_arm().joint_names
    write_log(work / "base.csv", sim.t, sim.q, sim.tau, names)

    print(f"preparing in {work} ...", flush=True)
    big = work / "big.csv"
    with big.open("wb") as fh:
        block = b"t" * (1 << 24)
        for _ in range(int(args.size_gb * 1e9) // len(block)):
            fh.write(block)
    fifo = work / "fifo.csv"
    if not fifo.exists():
        os.mkfifo(fifo)
    start = time.perf_counter()
    bomb(work / "bomb.npz", sim.t, sim.q, sim.tau, args.bomb_gb, used=False)
    print(f"  the {args.bomb_gb:g} GB bomb: {(work / 'bomb.npz').stat().st_size / 1e6:.1f} MB "
          f"compressed, written in {time.perf_counter() - start:.0f} s")  # fmt: skip
    bomb(work / "claim.npz", sim.t, sim.q, sim.tau, args.bomb_gb, used=True)

    cases = {
        f"{args.size_gb:g} GB file without newlines": (big, 1),
        "a FIFO nobody writes to": (fifo, 1),
        "/dev/zero": (Path("/dev/zero"), 1),
        f"NPZ with an ignored {args.bomb_gb:g} GB compressed array": (work / "bomb.npz", 0),
        f"NPZ whose q header claims {args.bomb_gb:g} GB": (work / "claim.npz", 1),
        "baseline: the clean 2 s log": (work / "base.csv", 0),
    }
    print()
    print("| case | exit | wall [s] | peak RSS [MB] | target | met | message |")
    print("|---|---|---|---|---|---|---|")
    ok = True
    for name, (log, expected) in cases.items():
        out = work / "e.csv"
        code, wall, rss, msg = run(
            ["estimate", "--urdf", str(urdf), "--log", str(log), "--out", str(out), "--force"]
        )
        met = code == expected and wall <= TIME_LIMIT and rss <= MEMORY_LIMIT
        ok &= met or name.startswith("baseline")
        shown = msg if len(msg) < 90 else msg[:87] + "..."
        print(f"| {name} | {code} | {wall:.2f} | {rss / 1e6:.0f} | exit {expected}, ≤ "
              f"{TIME_LIMIT:g} s, ≤ {MEMORY_LIMIT / 1e6:.0f} MB | {'yes' if met else 'NO'} | "
              f"{shown} |")  # fmt: skip
    if args.keep is None:
        shutil.rmtree(work, ignore_errors=True)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
