# Input functions shared by the rules (Snakemake's convention: functions here, rules in their own files).


def pattern_source(wildcards):
    """A file-based pattern depends on its file."""
    spec = CFG.patterns[wildcards.pattern]
    return [spec.params["path"]] if "path" in spec.params else []


def run_sets(wildcards):
    """The admissible sets the controller uses, by horizon (and by axis, when the axes' models differ)."""
    return dw.set_files(CFG, wildcards.controller)
