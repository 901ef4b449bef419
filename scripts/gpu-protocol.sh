#!/usr/bin/env bash
# The reference protocol end to end, into one folder: generate 3000 training and 200 test samples,
# train a network (the paper's CNN unless --model) with early stopping, evaluate like the paper, then smooth.
#
#   scripts/gpu-protocol.sh [--reduced] [--out DIR] [--time-limit SECONDS] [--model paper|keypoint]
#
# Full protocol (a GPU machine): training is capped at --time-limit seconds (default 360) so the
# whole script fits 10 minutes; the cap and the epochs it allowed are in DIR/report/.
# --reduced: the 2-core CPU protocol (fewer samples and epochs; under 30 minutes).
# --model: the network to train (default paper, the reference's CNN; keypoint is ours).
set -euo pipefail
cd "$(dirname "$0")/.."

reduced=0
out=protocol
time_limit=""
model=paper
while [ $# -gt 0 ]; do
    case "$1" in
        --reduced) reduced=1 ;;
        --out) out="$2"; shift ;;
        --time-limit) time_limit="$2"; shift ;;
        --model) model="$2"; shift ;;
        -h|--help) sed -n 2,11p "$0"; exit 0 ;;
        *) echo "error: unknown argument $1 (see --help)" >&2; exit 2 ;;
    esac
    shift
done

if [ "$reduced" = 1 ]; then
    train_n=400; test_n=100; epochs=40; patience=10; limit=${time_limit:-1200}; smooth_n=50
else
    train_n=3000; test_n=200; epochs=1500; patience=100; limit=${time_limit:-360}; smooth_n=200
fi

cargo build --release --quiet
bin="${CARGO_TARGET_DIR:-target}/release/cloth-gpu"
mkdir -p "$out"
log="$out/protocol.log"
start=$(date +%s)
stamp() { echo "[$(( $(date +%s) - start )) s] $*" | tee -a "$log"; }

stamp "generate $train_n training samples (seed 1) and $test_n test samples (seed 2)"
"$bin" generate --instances "$train_n" --out "$out/data/train" --seed 1 2>>"$log" | tee -a "$log"
"$bin" generate --instances "$test_n" --out "$out/data/test" --seed 2 2>>"$log" | tee -a "$log"
stamp "train the $model network (at most $epochs epochs, patience $patience, time limit $limit s)"
"$bin" train --data "$out/data/train" --out "$out/run" --model "$model" --epochs "$epochs" --patience "$patience" --time-limit "$limit" 2>>"$log" | tee -a "$log"
stamp "evaluate on the test set"
"$bin" evaluate --model "$out/run" --data "$out/data/test" --out "$out/report" 2>>"$log" | tee -a "$log"
stamp "smooth $smooth_n test cloths in closed loop"
"$bin" smooth --model "$out/run" --data "$out/data/test" --out "$out/report" --count "$smooth_n" 2>>"$log" | tee -a "$log"
cp "$out/run/loss.png" "$out/run/errors.png" "$out/run/metrics.csv" "$out/report/"
stamp "done: $out/report/report.md and $out/report/smooth.md"
