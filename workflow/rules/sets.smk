# The constraint-admissible sets P-tilde (eqs. 4, 5, 14), one per horizon a controller needs.
# Each is computed once and shared by both axes; it is rebuilt only when its inputs change.


SET_KEYS = ("timing.Ts", "timing.N", "limits", "plant.slow", "sets", "robust")


rule admissible_set:
    """The constraint-admissible set P-tilde (eqs. 4, 5, 14) for horizon nbar, redundant rows removed, as .npz."""
    output:
        "results/sets/nbar{nbar}.npz",
    wildcard_constraints:
        nbar=r"\d+",
    params:
        sig=lambda w: dw.signature(CFG, *SET_KEYS),
        dualstage=DUALSTAGE,
        config=CONFIG_FILE,
    threads: 1
    resources:
        mem_mb=2000,
        runtime=30,
    log:
        "results/logs/sets/nbar{nbar}.log",
    shell:
        "{params.dualstage} sets --nbar {wildcards.nbar} --config {params.config} --out {output} > {log} 2>&1"


rule set_figure:
    """Two slices of the ECG's admissible set with the constraint boundaries drawn."""
    input:
        f"results/sets/nbar{CFG.governor.nbar}.npz",
    output:
        report("results/figures/set_slices.png", caption="../report/set_slices.rst", category="Admissible set"),
    params:
        sig=lambda w: dw.signature(CFG, *SET_KEYS, "governor.nbar"),
        dualstage=DUALSTAGE,
        config=CONFIG_FILE,
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    log:
        "results/logs/sets/figure.log",
    shell:
        "{params.dualstage} set-figure --set-file {input} --config {params.config} --out {output} > {log} 2>&1"
