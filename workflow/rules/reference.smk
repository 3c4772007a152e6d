# Minimal-motion slow-stage reference, eq. (20): taut string (default) and the LP, compared.


rule reference:
    input:
        "results/patterns/{pattern}.csv",
    output:
        "results/references/{pattern}.csv",
    params:
        sig=lambda w: dw.signature(CFG, "stroke", "limits.position", "sets.steady_state_margin"),
    log:
        "results/logs/reference/{pattern}.log",
    shell:
        "{DUALSTAGE} reference --pattern {input} --method taut --config {CONFIG_FILE} --out {output} > {log} 2>&1"


rule reference_table:
    input:
        expand("results/patterns/{pattern}.csv", pattern=PATTERNS),
    output:
        "results/tables/reference.csv",
    params:
        sig=lambda w: dw.signature(CFG, "stroke", "reference", "limits.position", "sets.steady_state_margin"),
        patterns=lambda w, input: " ".join(f"--pattern {p}" for p in input),
    log:
        "results/logs/reference_table.log",
    shell:
        "{DUALSTAGE} reference-table {params.patterns} --config {CONFIG_FILE} --out {output} > {log} 2>&1"
