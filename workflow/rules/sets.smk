# The ECG's constraint-admissible set P-tilde (eqs. 4, 5, 14): computed once, shared by both axes.


SET_KEYS = ("timing.Ts", "timing.N", "limits", "plant.slow", "governor.nbar", "sets")


rule admissible_set:
    output:
        "results/sets/ecg.npz",
    params:
        sig=lambda w: dw.signature(CFG, *SET_KEYS),
    log:
        "results/logs/sets/ecg.log",
    shell:
        "{DUALSTAGE} sets --config {CONFIG_FILE} --out {output} > {log} 2>&1"


rule set_figure:
    input:
        "results/sets/ecg.npz",
    output:
        "results/figures/set_slices.png",
    params:
        sig=lambda w: dw.signature(CFG, *SET_KEYS),
    log:
        "results/logs/sets/figure.log",
    shell:
        "{DUALSTAGE} set-figure --set-file {input} --config {CONFIG_FILE} --out {output} > {log} 2>&1"
