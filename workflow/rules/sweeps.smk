# Parameter sweeps (config `sweeps`, dualstage.sweeps): every point a validated configuration file,
# each run of a point the ordinary `dualstage run` on it. Admissible sets and patterns are named by
# the signature of what they depend on, so runs that share a set share one artifact (a delta sweep
# builds one set, an nbar sweep one per value), across sweeps too.

import re

from dualstage import sweeps as ds

try:  # every point of every sweep validated before any work
    SWEEPS = {name: ds.expand(CFG, name) for name in CFG.sweeps}
except ConfigError as err:
    sys.exit(f"dualstage: error: {err}")
SWEEP_SETS = {sig: nbar for e in SWEEPS.values() for sig, nbar in e.sets().items()}  # sig -> nbar
SWEEP_PATTERNS = {key: point for e in SWEEPS.values() for key, point in e.patterns().items()}  # (sig, pattern) -> point
# a shared file, by its path without the suffix -> the path (their configurations are named after them)
SWEEP_ARTIFACTS = {str(f.with_suffix("")): str(f) for f in [*map(ds.set_path, SWEEP_SETS), *(ds.pattern_path(*k) for k in SWEEP_PATTERNS)]}
SWEEP_RUNS = {str(r.path): r for e in SWEEPS.values() for r in e.runs}
# a point's configuration depends on every section a run reads, not on the other sweeps
POINT_SIG = dw.signature(CFG, *RUN_KEYS, "patterns", "controllers", "extensions")


wildcard_constraints:
    sweep="|".join(SWEEPS) or "(?!)",
    point=r"p[0-9a-f]{12}",
    psig=r"[0-9a-f]{16}",
    ssig=r"[0-9a-f]{16}",


rule sweeps:
    """Every configured sweep's table, figure and recording."""
    input:
        expand("results/sweeps/{sweep}/table.csv", sweep=SWEEPS),


rule sweep_point:
    """One sweep point's configuration: the effective configuration with the point's values, validated."""
    output:
        "results/sweeps/{sweep}/points/{point}.yaml",
    localrule: True
    threads: 1
    resources:
        mem_mb=500,
        runtime=5,
    params:
        sig=POINT_SIG,
        values=lambda w: ds.point_json(SWEEPS[w.sweep].point(w.point).values),
        dualstage=DUALSTAGE,
        config=CONFIG_FILE,
    log:
        "results/logs/sweeps/{sweep}/points/{point}.log",
    shell:
        "{params.dualstage} sweep-point --config {params.config} --point {params.values:q} --out {output} > {log} 2>&1"


rule sweep_artifact_config:
    # not an input naming a point's file: which point comes first changes with the grid and the sweeps configured
    """The configuration a shared set or pattern file is built from: that of any point that reads it."""
    output:
        "{artifact}.config.yaml",
    wildcard_constraints:
        artifact="|".join(map(re.escape, SWEEP_ARTIFACTS)) or "(?!)",
    localrule: True
    threads: 1
    resources:
        mem_mb=500,
        runtime=5,
    params:
        artifact=lambda w: SWEEP_ARTIFACTS[w.artifact],
        code=dw.code_signature(),
        dualstage=DUALSTAGE,
        config=CONFIG_FILE,
    log:
        "results/logs/sweeps/artifacts/{artifact}.log",
    shell:
        "{params.dualstage} sweep-point --config {params.config} --for {params.artifact} --out {output} > {log} 2>&1"


rule sweep_pattern:
    """A pattern as a sweep point configures it, shared by every point with the same pattern signature."""
    input:
        config="results/patterns/sig-{psig}/{pattern}.config.yaml",
        source=sweep_pattern_source,
    output:
        "results/patterns/sig-{psig}/{pattern}.csv",
    threads: 1
    resources:
        mem_mb=500,
        runtime=5,
    group: "prepare"
    params:
        code=dw.code_signature(),
        dualstage=DUALSTAGE,
    log:
        "results/logs/pattern/sig-{psig}/{pattern}.log",
    shell:
        "{params.dualstage} pattern --name {wildcards.pattern} --config {input.config} --out {output} > {log} 2>&1"


rule sweep_set:
    """An admissible set (eqs. 4, 5, 14) as a sweep point configures it, shared by every run with its signature."""
    input:
        "results/sets/sig-{ssig}.config.yaml",
    output:
        "results/sets/sig-{ssig}.npz",
    threads: 1
    resources:
        mem_mb=2000,
        runtime=30,
    params:
        nbar=lambda w: SWEEP_SETS[w.ssig],
        code=dw.code_signature(),
        dualstage=DUALSTAGE,
    log:
        "results/logs/sets/sig-{ssig}.log",
    shell:
        "{params.dualstage} sets --nbar {params.nbar} --config {input} --out {output} > {log} 2>&1"


rule sweep_run:
    """One run of a sweep: a point's configuration, a pattern, a controller (stuck runs are results here)."""
    input:
        config=lambda w: str(sweep_run(w).point.path),
        pattern=lambda w: str(sweep_run(w).pattern_file),
        sets=lambda w: [str(f) for f in sweep_run(w).set_files],
    output:
        directory("results/sweeps/{sweep}/runs/{point}/{pattern}/{controller}"),
    threads: 1
    resources:
        mem_mb=1000,
        runtime=30,
    group: "runs"
    params:
        code=dw.code_signature(),
        sets=lambda w, input: " ".join(f"--set-file {f}" for f in input.sets),
        dualstage=DUALSTAGE,
    log:
        "results/logs/sweeps/{sweep}/runs/{point}/{pattern}/{controller}.log",
    shell:
        "{params.dualstage} run --pattern {input.pattern} --controller {wildcards.controller} {params.sets}"
        " --config {input.config} --no-progress --no-recording --allow-incomplete --out {output} > {log} 2>&1"


rule sweep_table:
    """A sweep's table (one row per point x pattern x controller), its figure and one recording of its runs."""
    input:
        runs=lambda w: [str(r.path) for r in SWEEPS[w.sweep].runs],
        sets=lambda w: [str(ds.set_path(s)) for s in SWEEPS[w.sweep].sets()],
    output:
        table="results/sweeps/{sweep}/table.csv",
        parquet="results/sweeps/{sweep}/table.parquet",
        figure=report("results/sweeps/{sweep}/figure.png", caption="../report/sweep.rst", category="Sweeps"),
        recording="results/sweeps/{sweep}/recording.rrd",
    threads: 1
    resources:
        mem_mb=2000,
        runtime=20,
    params:
        sig=lambda w: dw.signature(CFG, f"sweeps.{w.sweep}"),
        dualstage=DUALSTAGE,
        config=CONFIG_FILE,
    log:
        "results/logs/sweeps/{sweep}/table.log",
    shell:
        "{params.dualstage} sweep-table --config {params.config} --sweep {wildcards.sweep}"
        " --out-dir results/sweeps/{wildcards.sweep} > {log} 2>&1"
