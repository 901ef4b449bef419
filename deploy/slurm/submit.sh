#!/usr/bin/env bash
# Queues a whole run on Slurm: an array of SHARDS generate tasks, then the merge after all of them
# succeed. Prints the two job ids.
#   deploy/slurm/submit.sh --out /shared/run1 --instances 100000 --shards 100 [--seed 1]
#       [--format folder|webdataset] [-- GENERATE_ARGS...]
# Environment: CLOTH_GPU (the binary, default cloth-gpu on PATH), SBATCH_ARGS (e.g. a partition).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
seed=1
format=folder
while [ $# -gt 0 ]; do
    case "$1" in
        --out) OUT="$2"; shift ;;
        --instances) INSTANCES="$2"; shift ;;
        --shards) SHARDS="$2"; shift ;;
        --seed) seed="$2"; shift ;;
        --format) format="$2"; shift ;;
        --) shift; GENERATE_ARGS="$*"; break ;;
        -h|--help) sed -n 2,7p "$0"; exit 0 ;;
        *) echo "error: unknown argument $1 (see --help)" >&2; exit 2 ;;
    esac
    shift
done
: "${OUT:?--out is required}" "${INSTANCES:?--instances is required}" "${SHARDS:?--shards is required}"
export OUT INSTANCES SHARDS SEED="$seed" FORMAT="$format" GENERATE_ARGS="${GENERATE_ARGS:-}" CLOTH_GPU="${CLOTH_GPU:-cloth-gpu}"
mkdir -p "$OUT/shards"
# shellcheck disable=SC2086
array=$(sbatch --parsable ${SBATCH_ARGS:-} --array=0-$((SHARDS - 1)) --export=ALL --chdir="$OUT" "$here/generate.sbatch")
array=${array%%;*}
# shellcheck disable=SC2086
merge=$(sbatch --parsable ${SBATCH_ARGS:-} --dependency=afterok:"$array" --export=ALL --chdir="$OUT" "$here/merge.sbatch")
echo "array $array merge ${merge%%;*}"
