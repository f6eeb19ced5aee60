"""Nightly fuzz: the properties of tests/test_fuzz.py with many more examples.

Every outcome of ``estimate``, ``update``, ``read_log`` (CSV and NPZ) and ``load_gains`` on
random shapes, values and malformed files must be a valid result or an ``IsmoError``. The
suite runs 25 examples per property; this script runs ``--examples`` (default 2000) per
property in a pytest subprocess and prints the count and time beside the target (no
failure).

Usage:
    python tests/benchmarks/fuzz_long.py [--examples 2000] [-k test_fuzz_read_csv]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

TESTS = Path(__file__).resolve().parents[1]


def main() -> int:
    """Run the long fuzz; return pytest's exit code."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--examples", type=int, default=2000, help="examples per property")
    ap.add_argument("-k", default=None, help="pytest -k expression to select properties")
    args = ap.parse_args()
    env = dict(
        os.environ, ISMO_FUZZ_EXAMPLES=str(args.examples), ISMO_FUZZ_RANDOM="1", MPLBACKEND="Agg"
    )
    cmd = [
        sys.executable,
        "-m",
        "pytest",
        "-q",
        "-p",
        "no:cacheprovider",
        str(TESTS / "test_fuzz.py"),
        "--hypothesis-show-statistics",
    ]
    if args.k:
        cmd += ["-k", args.k]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, cwd=TESTS.parent, check=False)
    elapsed = time.perf_counter() - t0
    met = "yes" if proc.returncode == 0 else "**NO**"
    print("| metric | measured | target | met |\n|---|---|---|---|")
    print(
        f"| fuzz, {args.examples} examples per property | exit code {proc.returncode} in "
        f"{elapsed:.0f} s | every outcome a valid result or an IsmoError (exit 0) | {met} |"
    )
    return proc.returncode


if __name__ == "__main__":
    sys.exit(main())
