"""Benchmark: a long run, its wall time and peak memory (the whole `dualstage run` process).

    python benchmarks/long_run.py [--points 100000]

Generates a paper-like pattern of that many points at the default pattern's
density, machines it with the ECG (recording included) and reports the wall
time and the process's peak resident memory (getrusage of the child).
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=100000)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        pattern, out = Path(tmp) / "long.csv", Path(tmp) / "run"
        length = 1.6 * args.points / 4000  # the default pattern's density
        cli = [sys.executable, "-m", "dualstage"]
        subprocess.run([*cli, "pattern", "--family", "paper_like", "--param", f"n_points={args.points}", "--param", f"path_length={length}", "--out", str(pattern)], check=True)
        t0 = time.perf_counter()
        subprocess.run([*cli, "run", "--pattern", str(pattern), "--controller", "ecg", "--out", str(out), "--set", "simulation.time_limit_s=100000", "--no-progress"], check=True)
        wall = time.perf_counter() - t0
        peak_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
        m = json.loads((out / "run.json").read_text())["metrics"]
        size = sum(f.stat().st_size for f in out.iterdir()) / 1e6
        print(f"{args.points} points: machined {m['n_machined']} in {m['machining_time_s']:.1f} s (complete: {m['complete']}); "
              f"wall {wall:.1f} s; peak memory {peak_mb:.0f} MB; run directory {size:.0f} MB")


if __name__ == "__main__":
    main()
