# The paper's figures for the default pattern.


rule reference_figures:
    """The paper's Figs. 1, 2, 4 and 5 (pattern, targets, reference per axis) for the default pattern."""
    input:
        pattern=f"results/patterns/{DEFAULT}.csv",
        reference=f"results/references/{DEFAULT}.csv",
    output:
        report(f"results/figures/fig1_pattern_{DEFAULT}.png", caption="../report/fig1_pattern.rst", category="Paper figures"),
        report(f"results/figures/fig2_targets_{DEFAULT}.png", caption="../report/fig2_targets.rst", category="Paper figures"),
        report(f"results/figures/fig4_reference_x_{DEFAULT}.png", caption="../report/fig4_reference_x.rst", category="Paper figures"),
        report(f"results/figures/fig5_reference_y_{DEFAULT}.png", caption="../report/fig5_reference_y.rst", category="Paper figures"),
    params:
        sig=lambda w: dw.signature(CFG, "stroke", "limits"),
        dualstage=DUALSTAGE,
        config=CONFIG_FILE,
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    log:
        "results/logs/reference_figures.log",
    shell:
        "{params.dualstage} figures --pattern {input.pattern} --reference {input.reference}"
        " --config {params.config} --out-dir results/figures > {log} 2>&1"
