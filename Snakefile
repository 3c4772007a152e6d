# dualstage: reproduce Kalabic, Goldsmith & Di Cairano (ACC 2017).
#
#   snakemake -j2                       everything into results/
#   snakemake -j2 --config 'stroke={delta: 0.02}'   one value (Snakemake refuses dotted keys)
#   snakemake -j2 --configfile my.yaml              your keys merged over config/config.yaml
#   snakemake -j2 --configfile config/sweeps/delta.yaml results/sweeps/delta/table.csv   a sweep
#
# Rules are thin: each calls the `dualstage` CLI of the environment Snakemake
# runs in. See README.md and workflow/rules/.

import sys

from snakemake.utils import min_version

from dualstage import workflow as dw
from dualstage.errors import ConfigError


min_version("9.0")


configfile: "config/config.yaml"


try:
    CFG = dw.load(config)
except ConfigError as err:
    sys.exit(f"dualstage: error: {err}")

DUALSTAGE = dw.console_script()
CONFIG_FILE = "results/config.effective.yaml"  # the validated configuration every rule's command reads
PATTERNS = list(CFG.select.patterns)
CONTROLLERS = list(CFG.select.controllers)
EXTRA_RUNS = list(CFG.extensions.runs)  # written by a user's own rules (extensions.rules)
DEFAULT = CFG.default_pattern


wildcard_constraints:  # any configured one can be built; the selection is what `all` asks for
    pattern="|".join(CFG.patterns),
    controller="|".join(CFG.controllers),


include: "workflow/rules/common.smk"
include: "workflow/rules/patterns.smk"
include: "workflow/rules/reference.smk"
include: "workflow/rules/figures.smk"
include: "workflow/rules/sets.smk"
include: "workflow/rules/runs.smk"
include: "workflow/rules/sweeps.smk"


for extra_rules in CFG.extensions.rules:

    include: extra_rules



onstart:  # only when jobs run: a dry run (-n), --lint or --list-rules writes nothing
    dw.write_effective_config(CFG, CONFIG_FILE)


rule all:
    """Everything: patterns, references, admissible sets, every run, the paper's figures, the comparison and the study."""
    input:
        expand("results/patterns/{pattern}.csv", pattern=PATTERNS),
        expand("results/references/{pattern}.csv", pattern=PATTERNS),
        "results/tables/reference.csv",
        rules.reference_figures.output,
        "results/figures/set_slices.png",
        rules.run_figures.output,
        rules.compare.output,
        rules.study.output,
