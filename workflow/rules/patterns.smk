# Patterns of target points, eq. (7): generated from a seed, or a user's file validated.


rule pattern:
    """A pattern of target points (eq. 7) as x,y CSV: generated from its family and seed, or read from the user's file and checked."""
    input:
        pattern_source,
    output:
        "results/patterns/{pattern}.csv",
    params:
        sig=lambda w: dw.signature(CFG, f"patterns.{w.pattern}", "limits.position", "sets.steady_state_margin"),
        dualstage=DUALSTAGE,
        config=CONFIG_FILE,
    threads: 1
    resources:
        mem_mb=500,
        runtime=5,
    group: "prepare"
    log:
        "results/logs/pattern/{pattern}.log",
    shell:
        "{params.dualstage} pattern --name {wildcards.pattern} --config {params.config} --out {output} > {log} 2>&1"
