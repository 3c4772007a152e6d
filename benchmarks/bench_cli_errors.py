"""Benchmark: how soon `dualstage` reports bad input (the issue's goal: under 0.5 s).

    python benchmarks/bench_cli_errors.py [--repeats 7]

Runs each case as a user would (a fresh process of the console script) and
prints the median wall time, next to `dualstage --version` (the floor: Python
start-up plus the CLI's own imports) and a run that gets past validation
(a 20-point pattern: imports python-control, cvxpy, numba, then works).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

DUALSTAGE = str(Path(sys.executable).with_name("dualstage"))
DRILL = Path(__file__).resolve().parents[1] / "data" / "excellon" / "hackrf-one.drl"


def median_wall(args, repeats, cwd):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        subprocess.run([DUALSTAGE, *args], cwd=cwd, capture_output=True)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        Path(tmp, "cut.drl").write_bytes(DRILL.read_bytes()[:300])
        Path(tmp, "p.csv").write_text("x,y\n" + "".join(f"{0.1 + 0.001 * i},0.1\n" for i in range(20)))
        cases = {
            "--version (floor)": ["--version"],
            "unknown controller": ["run", "--pattern", "p.csv", "--controller", "ecgg", "--out", "o"],
            "bad config value": ["run", "--pattern", "p.csv", "--controller", "ecg", "--out", "o", "--set", "timing.M=0"],
            "missing pattern file": ["run", "--pattern", "nope.csv", "--controller", "ecg", "--out", "o"],
            "truncated drill file": ["run", "--pattern", "cut.drl", "--controller", "ecg", "--out", "o"],
            "a 20-point run (past validation)": ["run", "--pattern", "p.csv", "--controller", "ecg", "--out", "o", "--no-recording"],
        }
        results = {name: median_wall(argv, args.repeats, tmp) for name, argv in cases.items()}
    floor = results["--version (floor)"]
    print(f"median wall time of {args.repeats} runs each")
    for name, t in results.items():
        print(f"  {name:34s} {t:7.3f} s   {t / floor:5.2f} x floor")


if __name__ == "__main__":
    main()
