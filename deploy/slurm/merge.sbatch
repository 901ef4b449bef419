#!/usr/bin/env bash
# Joins the shards of $OUT/shards into $OUT/dataset (or $DATASET) once every array task has succeeded
# (submit.sh queues it with --dependency=afterok on the array). merge checks each file against
# its shard's manifest and refuses a missing or foreign shard. FORMAT=webdataset packs the samples
# into tar shards (dataset/shards/*.tar) instead of one file per output per sample.
#SBATCH --job-name=cloth-gpu-merge
#SBATCH --cpus-per-task=1
#SBATCH --output=cloth-gpu-merge-%j.log
set -euo pipefail
: "${OUT:?set OUT, the folder of the run}"
CLOTH_GPU="${CLOTH_GPU:-cloth-gpu}"
shopt -s nullglob
shards=("$OUT"/shards/*)
[ ${#shards[@]} -gt 0 ] || { echo "error: no shards in $OUT/shards" >&2; exit 2; }
exec "$CLOTH_GPU" merge --format "${FORMAT:-folder}" --out "${DATASET:-$OUT/dataset}" "${shards[@]}"
