"""Check that a workflow really ran through SLURM, and that its table equals the same workflow's run locally.

    python scripts/slurm_check.py --snakemake-log SLURM_RUN.log --slurmctld-log slurmctld.log \
        --table SLURM_PROJECT/results/.../table.csv --local-table LOCAL_PROJECT/results/.../table.csv \
        --min-runs 8 --min-jobs 2

Evidence, without an accounting database (no sacct): the SLURM job ids Snakemake's log says it submitted;
for each, slurmctld's own log must record it started and completed with exit status 0; and the job logs
of the `runs` group (.snakemake/slurm_logs/group_runs_*/ID.log, kept by profiles/slurm) must name at least
--min-runs jobs, spread over at least --min-jobs SLURM jobs. The tables must agree in every column but the
wall-clock ones (a controller's step time is measured, not computed), which are named and only checked
to be present in both. Exit 1 with what differs; 0 with a summary.
"""

from __future__ import annotations

import argparse
import re
import sys
from collections import Counter
from pathlib import Path

import pandas as pd

SUBMITTED = re.compile(r"submitted with SLURM jobid (\d+) \(log: (.+?)\)")
# a job as Snakemake logs it: rule name, then (input and) output; a job log names each job twice (the
# group's or job's own Snakemake, then the one that srun starts for it), so jobs are told by their output
JOB = re.compile(r"^\s*rule (\w+):\n(?:\s+input: .*\n)?\s+output: (.*)$", re.M)
WALL_CLOCK = re.compile(r"_ms$|seconds|_wall_s$|^set_s$")  # measured times: differ from run to run
RUNS_GROUP = "group_runs_"  # the plugin names a group job's log folder group_<group>_<rules>


def scheduler_jobs(snakemake_log: str) -> dict[str, Path]:
    """SLURM job id -> its job log, for every job Snakemake submitted."""
    return {m.group(1): Path(m.group(2)) for m in SUBMITTED.finditer(snakemake_log)}


def completed(slurmctld_log: str, job_id: str) -> bool:
    """Whether slurmctld started the job and saw it end with exit status 0."""
    started = re.search(rf"(Allocate|Started) JobId={job_id} ", slurmctld_log)  # main scheduler, backfill
    ok = re.search(rf"_job_complete: JobId={job_id} WEXITSTATUS 0\b", slurmctld_log)
    return bool(started and ok)


def jobs_in(log: Path) -> set[tuple[str, str]]:
    """The Snakemake jobs (rule, output) a SLURM job's log says it ran."""
    return set(JOB.findall(log.read_text())) if log.exists() else set()


def runs_per_job(jobs: dict[str, Path]) -> dict[str, int]:
    """SLURM job id -> how many Snakemake jobs it ran, for the SLURM jobs of the `runs` group."""
    return {jid: len(jobs_in(log)) for jid, log in jobs.items() if log.parent.name.startswith(RUNS_GROUP)}


def project_of(table: Path) -> str:
    """The project folder a table was written in (the parent of its results/)."""
    return str(next(p for p in table.resolve().parents if p.name == "results").parent)


def comparable(table: Path) -> tuple[pd.DataFrame, list[str]]:
    """The table with its wall-clock columns dropped (and named) and its project folder cut from text cells."""
    df = pd.read_csv(table)
    root = project_of(table) + "/"
    for col in df.columns:
        if pd.api.types.is_string_dtype(df[col]):
            df[col] = df[col].str.replace(root, "", regex=False)
    timing = [c for c in df.columns if WALL_CLOCK.search(c)]
    return df.drop(columns=timing), timing


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--snakemake-log", type=Path, required=True, help="the SLURM run's Snakemake output")
    ap.add_argument("--slurmctld-log", type=Path, required=True)
    ap.add_argument("--table", type=Path, required=True, help="the table the SLURM run wrote")
    ap.add_argument("--local-table", type=Path, required=True, help="the same table from a local run")
    ap.add_argument("--min-runs", type=int, default=8)
    ap.add_argument("--min-jobs", type=int, default=2, help="SLURM jobs the runs must be spread over")
    a = ap.parse_args(argv)

    problems = []
    jobs = scheduler_jobs(a.snakemake_log.read_text())
    ctld = a.slurmctld_log.read_text()
    failed = [j for j in jobs if not completed(ctld, j)]
    if not jobs:
        problems.append(f"{a.snakemake_log}: no 'submitted with SLURM jobid' line: nothing went through SLURM")
    if failed:
        problems.append(f"{a.slurmctld_log}: no start or no exit status 0 for SLURM jobs {', '.join(failed)}")
    grouped = runs_per_job(jobs)
    n_runs = sum(grouped.values())
    if n_runs < a.min_runs or len(grouped) < a.min_jobs:
        problems.append(f"the runs group: {n_runs} runs in {len(grouped)} SLURM jobs (want >= {a.min_runs} in >= {a.min_jobs})")

    slurm, timing = comparable(a.table)
    local, local_timing = comparable(a.local_table)
    if timing != local_timing:
        problems.append(f"wall-clock columns differ: {timing} against {local_timing}")
    if len(slurm) < a.min_runs:
        problems.append(f"{a.table}: {len(slurm)} rows (want >= {a.min_runs})")
    try:
        pd.testing.assert_frame_equal(slurm, local, check_exact=True)
    except AssertionError as err:
        problems.append(f"{a.table} differs from {a.local_table}: {err}")

    for p in problems:
        print(f"slurm_check: {p}", file=sys.stderr)
    if problems:
        return 1
    rules = Counter(rule for log in jobs.values() for rule, _ in jobs_in(log))
    print(f"slurm_check: {len(jobs)} SLURM jobs (ids {min(jobs, key=int)}-{max(jobs, key=int)}), each started and"
          f" exited 0 in slurmctld's log; {n_runs} runs in {len(grouped)} of them ({', '.join(f'job {j}: {n}' for j, n in grouped.items())});"
          f" jobs by rule: {dict(rules)}")
    print(f"slurm_check: {a.table.name}: {len(slurm)} rows, identical to the local run's in all"
          f" {slurm.shape[1]} columns but the wall-clock ones {timing}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
