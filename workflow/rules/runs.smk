# Machine every pattern with every controller (two-time-scale simulation), then compare.
# The rule is generic over {pattern} and {controller}: every controller writes the same run directory.

RUN_KEYS = ("timing", "limits", "stroke", "plant", "governor", "sets", "tolerances", "simulation", "robust")


def run_sets(wildcards):
    """The admissible sets the controller uses, by horizon."""
    return [f"results/sets/nbar{n}.npz" for n in dw.horizons(CFG, wildcards.controller)]


rule run:
    input:
        pattern="results/patterns/{pattern}.csv",
        sets=run_sets,
    output:
        directory("results/runs/{pattern}/{controller}"),
    params:
        sig=lambda w: dw.signature(CFG, *RUN_KEYS, f"controllers.{w.controller}"),
        sets=lambda w, input: " ".join(f"--set-file {f}" for f in input.sets),
        # baselines may strand points (that is a result: the comparison shows where they stopped);
        # the default controller leaving points makes the workflow fail (exit 3)
        allow=lambda w: "" if w.controller == CFG.default_controller else "--allow-incomplete",
    log:
        "results/logs/run/{pattern}/{controller}.log",
    shell:
        "{DUALSTAGE} run --pattern {input.pattern} --controller {wildcards.controller} {params.sets}"
        " --config {CONFIG_FILE} --no-progress {params.allow} --out {output} > {log} 2>&1"


rule run_figures:
    input:
        f"results/runs/{DEFAULT}/{CFG.default_controller}",
    output:
        "results/figures/fig6_response.png",
        "results/figures/fig7_stroke_x.png",
        "results/figures/fig8_stroke_y.png",
        "results/figures/fig9_velocity_acceleration.png",
        "results/figures/fig10_machined.png",
    params:
        sig=lambda w: dw.signature(CFG),
    log:
        "results/logs/run_figures.log",
    shell:
        "{DUALSTAGE} run-figures --run {input} --out-dir results/figures > {log} 2>&1"


rule compare:
    input:
        expand("results/runs/{pattern}/{controller}", pattern=PATTERNS, controller=CONTROLLERS + EXTRA_RUNS),
    output:
        "results/tables/comparison.csv",
        "results/tables/comparison.md",
        expand("results/figures/comparison_{pattern}.png", pattern=PATTERNS),
        "results/recordings/compare.rrd",
    params:
        sig=lambda w: dw.signature(CFG),
        runs=lambda w, input: " ".join(f"--run {d}" for d in input),
    log:
        "results/logs/compare.log",
    shell:
        "{DUALSTAGE} compare {params.runs} --out-dir results/tables --figure-dir results/figures"
        " --recording results/recordings/compare.rrd > {log} 2>&1"


rule study:
    input:
        f"results/patterns/{CFG.study.pattern}.csv",
    output:
        "results/tables/robustness.csv",
        "results/tables/robustness.md",
        "results/figures/robustness.png",
    params:
        sig=lambda w: dw.signature(CFG, *RUN_KEYS, "study", f"controllers.{CFG.study.controller}"),
    log:
        "results/logs/study.log",
    shell:
        "{DUALSTAGE} study --pattern {input} --config {CONFIG_FILE} --out-dir results/tables"
        " --figure results/figures/robustness.png > {log} 2>&1"
