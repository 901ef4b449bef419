#!/usr/bin/env bash
# Learning across variety, into one folder: train the same network on the paper preset and on
# randomised scenes (assets/variety/train.toml), then evaluate both on three test sets: the paper
# preset, randomised scenes like the training ones, and held-out variation
# (assets/variety/heldout.toml: plaid, magenta-red cloths, cameras tilted past the training range).
#
#   scripts/variety-protocol.sh [--out DIR] [--train N] [--test N] [--time-limit SECONDS] [--model keypoint|paper]
#
# Defaults fit 2 CPU cores in about 25 minutes: 400 training and 100 test samples a set, each
# training capped at 540 s. The table is DIR/report/table.md. CLOTH_GPU_BIN=PATH uses that binary.
set -euo pipefail
cd "$(dirname "$0")/.."

out=variety
train_n=400
test_n=100
limit=540
model=keypoint
while [ $# -gt 0 ]; do
    case "$1" in
        --out) out="$2"; shift ;;
        --train) train_n="$2"; shift ;;
        --test) test_n="$2"; shift ;;
        --time-limit) limit="$2"; shift ;;
        --model) model="$2"; shift ;;
        -h|--help) sed -n 2,10p "$0"; exit 0 ;;
        *) echo "error: unknown argument $1 (see --help)" >&2; exit 2 ;;
    esac
    shift
done

# CLOTH_GPU_BIN: a built binary to use as it is (else this checkout is built).
bin="${CLOTH_GPU_BIN:-}"
if [ -z "$bin" ]; then
    cargo build --release --quiet
    bin="${CARGO_TARGET_DIR:-target}/release/cloth-gpu"
fi
mkdir -p "$out"
log="$out/protocol.log"
start=$(date +%s)
stamp() { echo "[$(( $(date +%s) - start )) s] $*" | tee -a "$log"; }
gen() { "$bin" generate --instances "$1" --seed "$2" --out "$out/data/$3" ${4:+--config "$4"} 2>>"$log" | tee -a "$log"; }

stamp "generate: $train_n training samples a set (seed 1), $test_n test samples a set (seeds 2 and 3)"
gen "$train_n" 1 train-paper
gen "$train_n" 1 train-random assets/variety/train.toml
gen "$test_n" 2 test-paper
gen "$test_n" 2 test-random assets/variety/train.toml
gen "$test_n" 3 test-heldout assets/variety/heldout.toml
"$bin" preview "$out/data/test-heldout" --out "$out/heldout_sheet.png" >>"$log"
for set in paper random; do
    stamp "train the $model network on train-$set (time limit $limit s)"
    "$bin" train --data "$out/data/train-$set" --out "$out/run-$set" --model "$model" --epochs 40 --patience 10 --time-limit "$limit" 2>>"$log" | tee -a "$log"
done
stamp "evaluate both on the three test sets"
"$bin" evaluate --model "trained-on-paper=$out/run-paper" --model "trained-on-random=$out/run-random" \
    --data "paper=$out/data/test-paper" --data "random=$out/data/test-random" --data "held-out=$out/data/test-heldout" \
    --out "$out/report" 2>>"$log" | tee -a "$log"
stamp "done: $out/report/table.md"
