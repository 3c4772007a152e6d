# The paper's figures for the default pattern.


rule reference_figures:
    input:
        pattern=f"results/patterns/{DEFAULT}.csv",
        reference=f"results/references/{DEFAULT}.csv",
    output:
        "results/figures/fig1_pattern.png",
        "results/figures/fig2_targets.png",
        "results/figures/fig4_reference_x.png",
        "results/figures/fig5_reference_y.png",
    params:
        sig=lambda w: dw.signature(CFG, "stroke", "limits"),
    log:
        "results/logs/reference_figures.log",
    shell:
        "{DUALSTAGE} figures --pattern {input.pattern} --reference {input.reference}"
        " --config {CONFIG_FILE} --out-dir results/figures > {log} 2>&1"
