# Machine every pattern with every controller (two-time-scale simulation), then compare.
# The rule is generic over {pattern} and {controller}: every controller writes the same run directory.

RUN_KEYS = ("timing", "limits", "stroke", "plant", "governor", "sets", "tolerances", "simulation", "robust")
RUN_TAG = f"{DEFAULT}_{CFG.default_controller}"  # Figs. 6-10 are of the default pattern and controller


rule run:
    """Machine one pattern with one controller (two-time-scale simulation) into its run directory."""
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
        dualstage=DUALSTAGE,
        config=CONFIG_FILE,
    threads: 1
    resources:
        mem_mb=1000,
        runtime=30,
    group: "runs"
    log:
        "results/logs/run/{pattern}/{controller}.log",
    shell:
        "{params.dualstage} run --pattern {input.pattern} --controller {wildcards.controller} {params.sets}"
        " --config {params.config} --no-progress {params.allow} --out {output} > {log} 2>&1"


rule run_figures:
    """The paper's Figs. 6-10 (response, stroke per axis, velocity and acceleration, points machined) of the default run."""
    input:
        f"results/runs/{DEFAULT}/{CFG.default_controller}",
    output:
        report(f"results/figures/fig6_response_{RUN_TAG}.png", caption="../report/fig6_response.rst", category="Paper figures"),
        report(f"results/figures/fig7_stroke_x_{RUN_TAG}.png", caption="../report/fig7_stroke_x.rst", category="Paper figures"),
        report(f"results/figures/fig8_stroke_y_{RUN_TAG}.png", caption="../report/fig8_stroke_y.rst", category="Paper figures"),
        report(f"results/figures/fig9_velocity_acceleration_{RUN_TAG}.png", caption="../report/fig9_velocity_acceleration.rst", category="Paper figures"),
        report(f"results/figures/fig10_machined_{RUN_TAG}.png", caption="../report/fig10_machined.rst", category="Paper figures"),
    params:
        sig=lambda w: dw.signature(CFG),
        dualstage=DUALSTAGE,
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    log:
        "results/logs/run_figures.log",
    shell:
        "{params.dualstage} run-figures --run {input} --out-dir results/figures > {log} 2>&1"


rule compare:
    """The comparison of every run: table (CSV, Markdown), a figure per pattern and one recording of all runs."""
    input:
        expand("results/runs/{pattern}/{controller}", pattern=PATTERNS, controller=CONTROLLERS + EXTRA_RUNS),
    output:
        report("results/tables/comparison.csv", caption="../report/comparison.rst", category="Tables"),
        report("results/tables/comparison.md", caption="../report/comparison.rst", category="Tables"),
        report(
            expand("results/figures/comparison_{pattern}.png", pattern=PATTERNS),
            caption="../report/comparison_figure.rst",
            category="Comparison",
        ),
        "results/recordings/compare.rrd",
    params:
        sig=lambda w: dw.signature(CFG),
        runs=lambda w, input: " ".join(f"--run {d}" for d in input),
        dualstage=DUALSTAGE,
    threads: 1
    resources:
        mem_mb=2000,
        runtime=20,
    log:
        "results/logs/compare.log",
    shell:
        "{params.dualstage} compare {params.runs} --out-dir results/tables --figure-dir results/figures"
        " --recording results/recordings/compare.rrd > {log} 2>&1"


rule study:
    """The model-mismatch and noise sweep of the study controller, nominal against robust admissible set."""
    input:
        f"results/patterns/{CFG.study.pattern}.csv",
    output:
        report("results/tables/robustness.csv", caption="../report/robustness.rst", category="Tables"),
        report("results/tables/robustness.md", caption="../report/robustness.rst", category="Tables"),
        report("results/figures/robustness.png", caption="../report/robustness.rst", category="Model mismatch"),
    params:
        sig=lambda w: dw.signature(CFG, *RUN_KEYS, "study", f"controllers.{CFG.study.controller}"),
        dualstage=DUALSTAGE,
        config=CONFIG_FILE,
    threads: 1
    resources:
        mem_mb=2000,
        runtime=60,
    log:
        "results/logs/study.log",
    shell:
        "{params.dualstage} study --pattern {input} --config {params.config} --out-dir results/tables"
        " --figure results/figures/robustness.png > {log} 2>&1"
