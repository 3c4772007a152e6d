"""The Snakemake profiles (profiles/slurm, profiles/local), the rules' resources and groups, and the SLURM check.

The real SLURM run is .ci/run's (scripts/slurm_up.sh, a single-node cluster); here: the profiles parse,
Snakemake and the SLURM plugin accept every key (a dry run plans with each), the runs are grouped as the
profile says, and scripts/slurm_check.py tells a real SLURM run from a failed or a local one.
"""

from __future__ import annotations

import importlib.util
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
SNAKEMAKE = str(Path(sys.executable).with_name("snakemake"))
PROFILES = {name: ROOT / "profiles" / name / "config.v8+.yaml" for name in ("slurm", "local")}
RULE_FILES = sorted((ROOT / "workflow" / "rules").glob("*.smk"))
SMALL = ROOT / ".ci" / "small-sweep.yaml"  # what .ci/run sends through SLURM
TARGET = "results/sweeps/ci/table.csv"


def profile(name):
    return yaml.safe_load(PROFILES[name].read_text())


def rule_blocks():
    """rule name -> its text, for every rule of workflow/rules/."""
    blocks = {}
    for path in RULE_FILES:
        parts = re.split(r"^rule (\w+):\n", path.read_text(), flags=re.M)
        blocks.update(dict(zip(parts[1::2], parts[2::2])))
    return blocks


def test_slurm_profile_uses_the_plugin_without_accounting():
    p = profile("slurm")
    assert p["executor"] == "slurm"
    assert p["slurm-status-command"] == "squeue"  # sacct waits forever on a cluster without slurmdbd
    assert p["cores"] >= 1 and p["jobs"] >= 1
    assert {"mem_mb", "runtime"} <= set(p["default-resources"])


def test_local_profile_runs_here_on_every_core():
    p = profile("local")
    assert "executor" not in p and p["cores"] == "all"


def test_the_plugin_is_pinned():
    for lock in ("requirements.lock", "requirements-py3.12.lock", "requirements-py3.13.lock"):
        pins = dict(line.split("==") for line in (ROOT / lock).read_text().splitlines() if "==" in line)
        assert "snakemake-executor-plugin-slurm" in pins and "snakemake-executor-plugin-slurm-jobstep" in pins, lock
    assert "snakemake-executor-plugin-slurm" in (ROOT / "pyproject.toml").read_text()


def test_every_rule_declares_threads_memory_and_runtime():
    blocks = rule_blocks()
    assert {"run", "admissible_set", "pattern", "compare"} <= set(blocks)
    for name, text in blocks.items():
        if not re.search(r"^    (shell|run|script):", text, re.M):
            continue  # a target only (all, sweeps): no job runs it
        for key in ("threads:", "mem_mb=", "runtime="):
            assert key in text, f"rule {name} declares no {key.rstrip(':=')}"


def test_the_groups_of_the_rules_are_the_profiles():
    used = {m for text in rule_blocks().values() for m in re.findall(r'^    group: "(\w+)"$', text, re.M)}
    assert "runs" in used  # scripts/slurm_check.py finds the runs by this group's job logs
    assert used == set(profile("slurm")["group-components"])
    assert all(n > 1 for n in profile("slurm")["group-components"].values())


@pytest.fixture(scope="module")
def project(tmp_path_factory):
    d = tmp_path_factory.mktemp("profiles")
    for name in ("Snakefile", "workflow", "config", "data", "profiles"):
        (shutil.copytree if (ROOT / name).is_dir() else shutil.copy)(ROOT / name, d / name)
    shutil.copy(SMALL, d / SMALL.name)
    return d


def dry_run(project, *args):
    r = subprocess.run([SNAKEMAKE, "-n", TARGET, *args, "--configfile", SMALL.name], cwd=project, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-3000:]
    return r.stdout + r.stderr


@pytest.mark.slow  # a Snakefile parse each, seconds
def test_local_profile_plans_the_workflow(project):
    out = dry_run(project, "--profile", "profiles/local")
    assert re.search(r"^sweep_run\s+8$", out, re.M)  # the small sweep's 2 patterns x 2 controllers x 2 strokes


@pytest.mark.slow
def test_slurm_profile_plans_the_runs_in_groups(project):
    # what .ci/run submits: 8 runs, 4 to a scheduler job
    out = dry_run(project, "--profile", "profiles/slurm", "--cores", "2", "--group-components", "runs=4", "prepare=2")
    assert re.search(r"^sweep_run\s+8$", out, re.M)
    assert out.count("Group job runs ") == 2
    assert re.search(r"mem_mb=1000\b.*runtime=30\b", out)  # the run rule's own resources reach the job


# scripts/slurm_check.py on made-up logs and tables


def checker():
    spec = importlib.util.spec_from_file_location("slurm_check", ROOT / "scripts" / "slurm_check.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def job_log(path: Path, rule, outputs):
    """A job log as the plugin's jobs write it: each job named by its Snakemake, then by srun's."""
    path.parent.mkdir(parents=True, exist_ok=True)
    block = "".join(f"    rule {rule}:\n        input: x\n        output: {o}\n" for o in outputs)
    again = "".join(f"rule {rule}:\n    output: {o}\n" for o in outputs)
    path.write_text(block + again)


def table(d: Path, times, step_ms):
    path = d / "results" / "tables" / "comparison.csv"
    path.parent.mkdir(parents=True, exist_ok=True)
    n = len(times)
    pd.DataFrame({"pattern": ["p"] * n, "controller": [f"c{i}" for i in range(n)], "machining_time_s": times,
                  "run_dir": [f"{d}/results/runs/p/c{i}" for i in range(n)], "controller_median_ms": step_ms}).to_csv(path, index=False)
    return path


@pytest.fixture
def evidence(tmp_path):
    """A SLURM run of 8 runs in SLURM jobs 7 and 8 (and a set in job 6), all exited 0."""
    logs = tmp_path / "slurm" / ".snakemake" / "slurm_logs"
    lines, ctld = [], []
    for jid, where, rule, outs in [("6", "rule_admissible_set/40", "admissible_set", ["results/sets/nbar40.npz"]),
                                   ("7", "group_runs_run", "run", [f"results/runs/p/c{i}" for i in range(4)]),
                                   ("8", "group_runs_run", "run", [f"results/runs/p/c{i}" for i in range(4, 8)])]:
        log = logs / where / f"{jid}.log"
        job_log(log, rule, outs)
        lines.append(f"Job x has been submitted with SLURM jobid {jid} (log: {log}).")
        ctld += [f"[t] sched: Allocate JobId={jid} NodeList=vm #CPUs=2 Partition=debug",
                 f"[t] _job_complete: JobId={jid} WEXITSTATUS 0", f"[t] _job_complete: JobId={jid} done"]
    (tmp_path / "run.log").write_text("\n".join(lines) + "\n")
    (tmp_path / "slurmctld.log").write_text("\n".join(ctld) + "\n")
    times = [1.0 + i / 8 for i in range(8)]
    slurm = table(tmp_path / "slurm", times, [0.3] * 8)
    local = table(tmp_path / "local", times, [0.2] * 8)  # other step times: wall clock, not compared
    return tmp_path, slurm, local


def check(tmp_path, slurm, local, *extra):
    return checker().main(["--snakemake-log", str(tmp_path / "run.log"), "--slurmctld-log", str(tmp_path / "slurmctld.log"),
                           "--table", str(slurm), "--local-table", str(local), *extra])


def test_slurm_check_passes_a_real_run(evidence, capsys):
    assert check(*evidence) == 0
    out = capsys.readouterr().out
    assert "3 SLURM jobs" in out and "8 runs in 2 of them" in out and "{'admissible_set': 1, 'run': 8}" in out


def test_slurm_check_fails_a_different_table(evidence, capsys):
    tmp_path, slurm, _ = evidence
    other = table(tmp_path / "other", [1.0 + i / 8 for i in range(7)] + [9.0], [0.2] * 8)
    assert check(tmp_path, slurm, other) == 1
    assert "machining_time_s" in capsys.readouterr().err


def test_slurm_check_fails_a_job_that_did_not_exit_0(evidence, capsys):
    tmp_path = evidence[0]
    ctld = tmp_path / "slurmctld.log"
    ctld.write_text(ctld.read_text().replace("JobId=8 WEXITSTATUS 0", "JobId=8 WEXITSTATUS 1"))
    assert check(*evidence) == 1
    assert "SLURM jobs 8" in capsys.readouterr().err


def test_slurm_check_fails_runs_not_spread_over_jobs(evidence, capsys):
    assert check(*evidence, "--min-jobs", "3") == 1
    assert "8 runs in 2 SLURM jobs" in capsys.readouterr().err


def test_slurm_check_fails_a_run_that_never_reached_slurm(evidence, capsys):
    tmp_path = evidence[0]
    (tmp_path / "run.log").write_text("Building DAG of jobs...\n")  # a local run's log
    assert check(*evidence) == 1
    assert "nothing went through SLURM" in capsys.readouterr().err
