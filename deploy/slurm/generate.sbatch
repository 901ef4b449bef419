#!/usr/bin/env bash
# One shard of a cloth-gpu dataset per array task. Submit through submit.sh (which also queues
# the merge), or alone:
#   OUT=/shared/run1 INSTANCES=100000 SHARDS=100 sbatch --array=0-99 --export=ALL generate.sbatch
# Task K writes $OUT/shards/K. A failed task reruns alone with the same bytes:
#   OUT=... INSTANCES=... SHARDS=100 sbatch --array=K --export=ALL generate.sbatch
#SBATCH --job-name=cloth-gpu-generate
#SBATCH --cpus-per-task=2
#SBATCH --output=cloth-gpu-generate-%A_%a.log
set -euo pipefail
: "${OUT:?set OUT, the folder of the run, on a file system every node sees}"
: "${INSTANCES:?set INSTANCES, the samples of the whole run}"
: "${SHARDS:?set SHARDS, the number of array tasks}"
CLOTH_GPU="${CLOTH_GPU:-cloth-gpu}"
# --shard env takes K from SLURM_ARRAY_TASK_ID; --shard-count makes it the task id itself.
exec "$CLOTH_GPU" generate --instances "$INSTANCES" --seed "${SEED:-1}" --shard env --shard-count "$SHARDS" \
    --out "$OUT/shards/$SLURM_ARRAY_TASK_ID" ${GENERATE_ARGS:-}
