#!/bin/bash
# Writes a tiled bake's index once every shard has finished (run it after the array,
# e.g. sbatch --dependency=afterok:JOB deploy/slurm/merge.sbatch SCENE CONFIG DIR/NAME.irvset).
# It fails, naming them, if tiles are missing; resubmit those shards and merge again.
#SBATCH --job-name=irv-merge
#SBATCH --cpus-per-task=1
#SBATCH --output=irv-merge-%j.log
set -euo pipefail
if [ "$#" -ne 3 ]; then
    echo "usage: sbatch $0 SCENE CONFIG DIR/NAME.irvset" >&2
    exit 2
fi
exec "${IRV:-irv}" bake "$1" --config "$2" -o "$3" --backend "${IRV_BACKEND:-auto}" --quiet --merge
