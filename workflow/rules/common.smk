# Input functions shared by the rules (Snakemake's convention: functions here, rules in their own files).
#
# Each rule declares threads (all are single-threaded), mem_mb (about twice the peak memory measured)
# and runtime [min], a scheduler's time limit well above the time measured (docs/cluster.md has both);
# `group:` puts small jobs in one scheduler job (profiles/slurm says how many). Only a cluster uses them.


def pattern_source(wildcards):
    """A file-based pattern depends on its file."""
    spec = CFG.patterns[wildcards.pattern]
    return [spec.params["path"]] if "path" in spec.params else []


def run_sets(wildcards):
    """The admissible sets the controller uses, by horizon (and by axis, when the axes' models differ)."""
    return dw.set_files(CFG, wildcards.controller)


def sweep_run(wildcards):
    """The sweep run (dualstage.sweeps.RunSpec) a sweep_run job makes."""
    w = wildcards
    return SWEEP_RUNS[f"results/sweeps/{w.sweep}/runs/{w.point}/{w.pattern}/{w.controller}"]


def sweep_pattern_source(wildcards):
    """A file-based pattern of a sweep depends on its file."""
    params = SWEEP_PATTERNS[(wildcards.psig, wildcards.pattern)].cfg.patterns[wildcards.pattern].params
    return [params["path"]] if "path" in params else []
