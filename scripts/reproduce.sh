#!/bin/sh
# Set up (once) and reproduce the paper: snakemake -j2, everything into results/.
# Extra arguments go to snakemake, e.g.  sh scripts/reproduce.sh --config 'stroke={delta: 0.02}'
set -eu
cd "$(dirname "$0")/.."
sh scripts/setup.sh
PATH="$PWD/.venv/bin:$PATH" exec .venv/bin/snakemake -j2 "$@"
