#!/bin/bash
# Solves a tiled bake's radiance cache once and saves it beside the index (NAME.cache),
# for every task of deploy/slurm/bake-array.sbatch to read instead of solving it again:
#   sbatch deploy/slurm/prepare.sbatch SCENE CONFIG DIR/NAME.irvset
# Give it the cores of a node: it is the one step that does not shard.
#SBATCH --job-name=irv-prepare
#SBATCH --output=irv-prepare-%j.log
set -euo pipefail
if [ "$#" -ne 3 ]; then
    echo "usage: sbatch $0 SCENE CONFIG DIR/NAME.irvset" >&2
    exit 2
fi
exec "${IRV:-irv}" bake "$1" --config "$2" -o "$3" --backend "${IRV_BACKEND:-auto}" \
    --threads "${SLURM_CPUS_PER_TASK:-0}" --quiet --prepare
