# Minimal-motion slow-stage reference, eq. (20): taut string (default) and the LP, compared.


rule reference:
    """The minimal-motion slow-stage reference (eq. 20) of a pattern, by the taut-string method."""
    input:
        "results/patterns/{pattern}.csv",
    output:
        "results/references/{pattern}.csv",
    params:
        sig=lambda w: dw.signature(CFG, "stroke", "limits.position", "sets.steady_state_margin"),
        dualstage=DUALSTAGE,
        config=CONFIG_FILE,
    threads: 1
    resources:
        mem_mb=500,
        runtime=5,
    group: "prepare"
    log:
        "results/logs/reference/{pattern}.log",
    shell:
        "{params.dualstage} reference --pattern {input} --method taut --config {params.config} --out {output} > {log} 2>&1"


rule reference_table:
    """Travel and compute time of the reference by every method (taut string, LP), per pattern and axis."""
    input:
        expand("results/patterns/{pattern}.csv", pattern=PATTERNS),
    output:
        report("results/tables/reference.csv", caption="../report/reference_table.rst", category="Tables"),
    params:
        sig=lambda w: dw.signature(CFG, "stroke", "reference", "limits.position", "sets.steady_state_margin"),
        patterns=lambda w, input: " ".join(f"--pattern {p}" for p in input),
        dualstage=DUALSTAGE,
        config=CONFIG_FILE,
    threads: 1
    resources:
        mem_mb=1000,
        runtime=15,
    log:
        "results/logs/reference_table.log",
    shell:
        "{params.dualstage} reference-table {params.patterns} --config {params.config} --out {output} > {log} 2>&1"
