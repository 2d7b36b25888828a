#!/usr/bin/env bash
# Set up if needed, then run the main job on the embedded default (config/config.yaml).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup.sh
export PATH="$PWD/.venv/bin:$PATH"
exec .venv/bin/snakemake --cores "${CORES:-2}" --configfile config/config.yaml "$@"
