#!/bin/bash
# One shard of a tiled irv bake, as one task of a Slurm job array:
#
#   sbatch --array=0-3 deploy/slurm/bake-array.sbatch SCENE.gltf CONFIG.toml DIR/NAME.irvset
#
# Task I of an array of N runs `irv bake ... --shard I/N`: the tiles of shard I, each
# written atomically beside the index; a rerun keeps finished tiles, so a task that
# failed resumes when it is submitted again. Resubmitting part of the array changes
# Slurm's task count, so give the shard count then: IRV_SHARDS=4 sbatch --array=2 ...
# Environment: IRV (the irv binary; default `irv` on PATH), IRV_BACKEND (default auto),
# IRV_SHARDS (default SLURM_ARRAY_TASK_COUNT). The merge is deploy/slurm/merge.sbatch.
#SBATCH --job-name=irv-bake
#SBATCH --cpus-per-task=1
#SBATCH --output=irv-bake-%A_%a.log
set -euo pipefail
if [ "$#" -ne 3 ]; then
    echo "usage: sbatch --array=0-(N-1) $0 SCENE CONFIG DIR/NAME.irvset" >&2
    exit 2
fi
: "${SLURM_ARRAY_TASK_ID:?submit this as an array job: sbatch --array=0-(N-1) ...}"
shards="${IRV_SHARDS:-${SLURM_ARRAY_TASK_COUNT:?no task count: set IRV_SHARDS}}"
exec "${IRV:-irv}" bake "$1" --config "$2" -o "$3" \
    --backend "${IRV_BACKEND:-auto}" \
    --threads "${SLURM_CPUS_PER_TASK:-0}" \
    --quiet \
    --shard "${SLURM_ARRAY_TASK_ID}/${shards}"
