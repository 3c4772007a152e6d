# The constraint-admissible sets P-tilde (eqs. 4, 5, 14), one per horizon a controller needs.
# Each is computed once and shared by both axes (nbar{n}.npz); when plant.slow_y gives the y axis a
# model of its own, each axis has its own (nbar{n}_x.npz, nbar{n}_y.npz). Rebuilt only when its inputs change.


SET_KEYS = ("timing.Ts", "timing.N", "limits", "plant", "sets", "robust")


rule admissible_set:
    """The constraint-admissible set P-tilde (eqs. 4, 5, 14) for horizon nbar, redundant rows removed, as .npz."""
    output:
        "results/sets/nbar{nbar}{axis}.npz",
    wildcard_constraints:
        nbar=r"\d+",
        axis=r"(_[xy])?",
    params:
        sig=lambda w: dw.signature(CFG, *SET_KEYS),
        axis=lambda w: w.axis.lstrip("_") or "x",
        dualstage=DUALSTAGE,
        config=CONFIG_FILE,
    threads: 1
    resources:
        mem_mb=2000,
        runtime=30,
    log:
        "results/logs/sets/nbar{nbar}{axis}.log",
    shell:
        "{params.dualstage} sets --nbar {wildcards.nbar} --axis {params.axis} --config {params.config} --out {output} > {log} 2>&1"


rule set_figure:
    """Two slices of the ECG's admissible set with the constraint boundaries drawn."""
    input:
        dw.set_file(CFG, CFG.governor.nbar),  # the x axis's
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
