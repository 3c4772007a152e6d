# Patterns of target points, eq. (7): generated from a seed, or a user's file validated.


def pattern_source(wildcards):
    """A file-based pattern depends on its file."""
    spec = CFG.patterns[wildcards.pattern]
    return [spec.params["path"]] if "path" in spec.params else []


rule pattern:
    input:
        pattern_source,
    output:
        "results/patterns/{pattern}.csv",
    params:
        sig=lambda w: dw.signature(CFG, f"patterns.{w.pattern}", "limits.position", "sets.steady_state_margin"),
    log:
        "results/logs/pattern/{pattern}.log",
    shell:
        "{DUALSTAGE} pattern --name {wildcards.pattern} --config {CONFIG_FILE} --out {output} > {log} 2>&1"
