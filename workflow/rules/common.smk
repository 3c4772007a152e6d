# Input functions shared by the rules (Snakemake's convention: functions here, rules in their own files).


def pattern_source(wildcards):
    """A file-based pattern depends on its file."""
    spec = CFG.patterns[wildcards.pattern]
    return [spec.params["path"]] if "path" in spec.params else []


def run_sets(wildcards):
    """The admissible sets the controller uses, by horizon."""
    return [f"results/sets/nbar{n}.npz" for n in dw.horizons(CFG, wildcards.controller)]
