# The constraint-admissible sets P-tilde (eqs. 4, 5, 14), one per horizon a controller needs.
# Each is computed once and shared by both axes; it is rebuilt only when its inputs change.


SET_KEYS = ("timing.Ts", "timing.N", "limits", "plant.slow", "sets", "robust")


rule admissible_set:
    output:
        "results/sets/nbar{nbar}.npz",
    wildcard_constraints:
        nbar=r"\d+",
    params:
        sig=lambda w: dw.signature(CFG, *SET_KEYS),
    log:
        "results/logs/sets/nbar{nbar}.log",
    shell:
        "{DUALSTAGE} sets --nbar {wildcards.nbar} --config {CONFIG_FILE} --out {output} > {log} 2>&1"


rule set_figure:
    input:
        f"results/sets/nbar{CFG.governor.nbar}.npz",
    output:
        "results/figures/set_slices.png",
    params:
        sig=lambda w: dw.signature(CFG, *SET_KEYS, "governor.nbar"),
    log:
        "results/logs/sets/figure.log",
    shell:
        "{DUALSTAGE} set-figure --set-file {input} --config {CONFIG_FILE} --out {output} > {log} 2>&1"
