"""What a sweep costs per run beyond the run's own compute: Snakemake -j2 over many small runs.

    nice .venv/bin/python benchmarks/bench_sweep.py                 # 200 runs, -j2, then with job groups
    nice .venv/bin/python benchmarks/bench_sweep.py --runs 40 --group-size 10

A scratch copy of the project runs one sweep of ``--runs`` points (a grid over
stroke.delta, ECG, a 12-point pattern, so that a run's simulation is tiny and
what is measured is the cost around it). The shared artifacts (point files,
pattern, the one admissible set) are built first; then only the runs are timed,
once as plain jobs and once with Snakemake job groups (``--groups
sweep_run=runs --group-components runs=G``). For each: the wall time of the
whole sweep, the wall time per run slot (wall x jobs / runs), the `dualstage
run` process's own time (its "done in", imports included) and the simulation's
wall time (run.json ``wall_time_s``), medians over the runs. The slot minus the
process time is the scheduler's overhead per job; the process minus the
simulation is the start-up (imports, reading the set, writing the run).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
SNAKEMAKE = str(Path(sys.executable).with_name("snakemake"))
TARGET = "results/sweeps/bench/table.csv"


def project(runs: int, reuse: str | None) -> Path:
    if reuse:  # a scratch project of an earlier call (--keep): what it built is not built again
        return Path(reuse)
    d = Path(tempfile.mkdtemp(prefix="bench_sweep_"))
    shutil.copy(ROOT / "Snakefile", d)
    shutil.copytree(ROOT / "workflow", d / "workflow")
    shutil.copytree(ROOT / "config", d / "config")
    (d / "data").symlink_to(ROOT / "data")  # the configured drill files (the DAG checks every pattern's input)
    deltas = [round(float(v), 7) for v in np.linspace(0.015, 0.035, runs)]
    config = {
        "patterns": {"paper_like": {"n_points": 12, "path_length": 0.03}},
        "governor": {"nbar": 5},  # a small set: the sweep's one set is not what is measured
        "sweeps": {"bench": {"patterns": ["paper_like"], "controllers": ["ecg"], "grid": {"stroke.delta": deltas}}},
    }
    (d / "bench.yaml").write_text(yaml.safe_dump(config))
    return d


def snakemake(cwd: Path, *args: str) -> float:
    t0 = time.perf_counter()
    # the target first: --omit-from, --groups and --configfile each take every word up to the next option
    r = subprocess.run([SNAKEMAKE, TARGET, *args, "--configfile", "bench.yaml"], cwd=cwd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if r.returncode:
        sys.exit(f"snakemake failed:\n{r.stderr[-3000:]}")
    return wall


def per_run(cwd: Path) -> tuple[list[float], list[float]]:
    """The `dualstage run` process times ("done in") and the simulations' wall times of every run."""
    process = [float(m[1]) for f in (cwd / "results/logs/sweeps/bench/runs").rglob("*.log")
               for m in re.finditer(r"done in ([0-9.]+) s", f.read_text())]  # fmt: skip
    compute = [json.loads(f.read_text())["metrics"]["wall_time_s"] for f in (cwd / "results/sweeps/bench/runs").rglob("run.json")]
    return process, compute


def phase(cwd: Path, jobs: int, extra: list[str]) -> dict[str, float]:
    shutil.rmtree(cwd / "results/sweeps/bench/runs", ignore_errors=True)
    shutil.rmtree(cwd / "results/logs/sweeps/bench/runs", ignore_errors=True)
    wall = snakemake(cwd, f"-j{jobs}", *extra, "--omit-from", "sweep_table")
    process, compute = per_run(cwd)
    n = len(compute)
    slot = wall * jobs / n
    return {
        "runs": n,
        "wall_s": wall,
        "slot_s": slot,
        "process_s": statistics.median(process),
        "compute_s": statistics.median(compute),
        "overhead_s": slot - statistics.median(process),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--group-size", type=int, default=25, help="runs per job group (0: no grouped phase)")
    ap.add_argument("--keep", action="store_true", help="keep the scratch project")
    ap.add_argument("--project", metavar="DIR", help="reuse the scratch project of an earlier --keep call")
    args = ap.parse_args()
    cwd = project(args.runs, args.project)
    print(f"scratch project {cwd}; load average before: {os.getloadavg()[0]:.2f}", flush=True)
    prep = snakemake(cwd, f"-j{args.jobs}", "--omit-from", "sweep_run")
    print(f"points, pattern and set: {prep:.1f} s", flush=True)
    phases = {"plain jobs": []}
    if args.group_size:
        phases[f"job groups of {args.group_size}"] = ["--groups", "sweep_run=runs", "--group-components", f"runs={args.group_size}"]
    print(f"| {args.runs} runs, -j{args.jobs} | total wall [s] | per run slot [s] | `dualstage run` process, median [s] "
          "| simulation, median [s] | scheduler overhead per job [s] |")  # fmt: skip
    print("|---|---:|---:|---:|---:|---:|", flush=True)
    rows = {}
    for name, extra in phases.items():  # each row as soon as it is measured
        r = rows[name] = phase(cwd, args.jobs, extra)
        print(f"| {name} | {r['wall_s']:.1f} | {r['slot_s']:.2f} | {r['process_s']:.2f} | {r['compute_s']:.3f} | {r['overhead_s']:.2f} |", flush=True)
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    plain = rows["plain jobs"]
    cores, total = 100, 10_000
    print(
        f"10,000 runs on {cores} cores at this per-run slot: {total * plain['slot_s'] / cores / 60:.1f} min, of which "
        f"{total * plain['overhead_s'] / cores / 60:.1f} min scheduler overhead and "
        f"{total * (plain['process_s'] - plain['compute_s']) / cores / 60:.1f} min process start-up "
        f"(simulation {total * plain['compute_s'] / cores / 60:.2f} min)"
    )
    if not (args.keep or args.project):
        shutil.rmtree(cwd)


if __name__ == "__main__":
    main()
