#!/usr/bin/env bash
# Iterated DAgger for the smoothing policy, into one folder:
#   1. crumple training cloths (--pushes; --train N of each seed of --train-seeds, 1 by default)
#      and roll the supervisor out on them (`collect`: every state labelled with the supervisor's
#      action, its stops and grasps included);
#   2. train the policy network on those states (with --init MODEL: MODEL is round 0's policy,
#      nothing is trained: a shipped policy goes on with more rounds);
#   3. each round: crumple new cloths (seed 100 + round), roll the current policy out on them and
#      relabel every state it visits with the supervisor, train on everything so far (starting
#      from the last round's weights; --round-epochs "10 8": 10 in round 1, 8 from round 2 on), and
#      print the round's table: the policy and doing nothing on held-out validation cloths (seed 3,
#      two pushes). --first-round R numbers the rounds from R (their seeds 100 + R on), so
#      that a policy's later rounds crumple cloths its earlier ones did not.
# The round whose policy leaves the validation cloths with the highest mean coverage (or, within
# 0.01 of it, brings more of them to 0.95) is copied to DIR/policy; with --stop-below "-0.01 0.01"
# that round is also tried with each of those `gain_stop_below` in its card (it stops where the
# gain it predicts at its pick is below it), and the one that brings the most validation cloths to
# 0.95 for at most 0.01 of the round's mean coverage is kept; with --gain-peaks "2 3" each of
# those stops (its own too) is also tried grabbing at the best of that many peaks of its pick map
# by their gain (the card's `gain_peaks`), by the same rule. With --rollout-stop G the rounds'
# rollouts use the last round's policy stopping below G (a copy of its card) instead of its own
# stop. DIR/protocol.log has every command's output with times.
# Rerun with the same arguments after an interruption, it goes on where it stopped: finished
# datasets and collections are kept, training resumes from its checkpoint.
#
#   scripts/policy-protocol.sh [--out DIR] [--preset paper|random] [--config FILE] [--train "N..."]
#       [--train-seeds "S..."] [--pushes "2 3"] [--rounds R] [--dagger N] [--val N] [--steps S]
#       [--epochs E] [--round-epochs "E..."] [--size PX] [--inputs rgb|rgb+depth] [--width C]
#       [--candidate-temperature T] [--teach-homes] [--teach-chosen-gains] [--stop-below "G..."]
#       [--gain-peaks "K..."]
#       [--rollout-stop G] [--init MODEL] [--first-round R]
# A list gives one value per training seed or round, its last repeating: --train "400 800"
# --train-seeds "1 11" crumples 400 cloths of seed 1 and 800 of seed 11.
#
# Defaults fit 2 CPU cores in under 2 hours. CLOTH_GPU_BIN=PATH uses that binary.
set -euo pipefail
cd "$(dirname "$0")/.."

out=policy-protocol
preset=paper
config=
train_n=300
train_seeds=1
pushes="2 3"
rounds=2
dagger_n=200
val_n=100
steps=3
epochs=12
round_epochs=6
size=128
inputs=rgb
width=32
temperature=0
homes=()
chosen_gains=()
stop_below=
gain_peaks=
rollout_stop=
init_model=
first_round=1
while [ $# -gt 0 ]; do
    case "$1" in
        --out) out="$2"; shift ;;
        --preset) preset="$2"; shift ;;
        --config) config="$2"; shift ;;
        --train) train_n="$2"; shift ;;
        --train-seeds) train_seeds="$2"; shift ;;
        --pushes) pushes="$2"; shift ;;
        --rounds) rounds="$2"; shift ;;
        --dagger) dagger_n="$2"; shift ;;
        --val) val_n="$2"; shift ;;
        --steps) steps="$2"; shift ;;
        --epochs) epochs="$2"; shift ;;
        --round-epochs) round_epochs="$2"; shift ;;
        --size) size="$2"; shift ;;
        --inputs) inputs="$2"; shift ;;
        --width) width="$2"; shift ;;
        --candidate-temperature) temperature="$2"; shift ;;
        --teach-homes) homes=(--teach-homes) ;;
        --teach-chosen-gains) chosen_gains=(--teach-chosen-gains) ;;
        --stop-below) stop_below="$2"; shift ;;
        --gain-peaks) gain_peaks="$2"; shift ;;
        --rollout-stop) rollout_stop="$2"; shift ;;
        --init) init_model="$2"; shift ;;
        --first-round) first_round="$2"; shift ;;
        -h|--help) sed -n 2,34p "$0"; exit 0 ;;
        *) echo "error: unknown argument $1 (see --help)" >&2; exit 2 ;;
    esac
    shift
done

if [ -n "$init_model" ] && [ ! -f "$init_model/model.json" ]; then
    echo "error: --init $init_model has no model.json (a run folder of train)" >&2
    exit 2
fi
bin="${CLOTH_GPU_BIN:-}"
if [ -z "$bin" ]; then
    cargo build --release --quiet
    bin="${CARGO_TARGET_DIR:-target}/release/cloth-gpu"
fi
mkdir -p "$out/data"
log="$out/protocol.log"
start=$(date +%s)
stamp() { echo "[$(( $(date +%s) - start )) s] $*" | tee -a "$log"; }
run() { "$bin" "$@" 2>>"$log" | tee -a "$log"; }
# collect, unless an earlier run of this protocol finished that set.
collect() { local dest="${*: -1}"; [ -f "$dest/manifest.json" ] && { stamp "kept $dest"; return; }; run collect --stepper cpu --steps "$steps" "$@"; }
# The $1-th (from 1) of the list $2, its last word past its end.
nth() { local words=($2); echo "${words[$(( $1 <= ${#words[@]} ? $1 - 1 : ${#words[@]} - 1 ))]}"; }
scene=(--preset "$preset")
[ -n "$config" ] && scene+=(--config "$config")
grep -m1 'model name' /proc/cpuinfo | tee -a "$log" || true

stamp "generate: {$train_n} training cloths per K in {$pushes} (seeds {$train_seeds}), $val_n validation cloths (seed 3, 2 pushes)"
sets=()
i=0
for seed in $train_seeds; do
    i=$((i + 1))
    n=$(nth "$i" "$train_n")
    # The first seed's folders keep the names they had before there could be more.
    tag=$([ "$i" = 1 ] || echo "-s$seed")
    for k in $pushes; do
        run generate "${scene[@]}" --instances "$n" --seed "$seed" --pushes "$k" --out "$out/data/train$tag-k$k" --stepper cpu
        stamp "collect: the supervisor's rollouts on train$tag-k$k ($steps steps)"
        collect --data "$out/data/train$tag-k$k" --out "$out/data/sup$tag-k$k"
        sets+=(--data "$out/data/sup$tag-k$k")
    done
done
run generate "${scene[@]}" --instances "$val_n" --seed 3 --pushes 2 --out "$out/data/val" --stepper cpu

# The round table; the run whose policy leaves the validation cloths with the highest mean
# coverage is the one kept, except that a later round within 0.01 of it (what 100 cloths resolve)
# that brings more of them to 0.95 is preferred.
best_cov=-1
best_success=-1
best=
# The run $1 on the validation cloths (report in val-$2): sets cov and success.
measure() {
    read -r cov success < <(run smooth --model "$1" --data "$out/data/val" --out "$out/val-$2" --steps 5 --policies model,nothing --stepper cpu |
        awk '/^Model:/ { match($0, /success [0-9]+%/); print $5 + 0, substr($0, RSTART + 8, RLENGTH - 9) + 0 }')
    stamp "$2: the policy's mean coverage on the validation cloths $cov, $success % at 0.95"
}
table() {
    measure "$1" "$2"
    if better "$cov" "$success" "$best_cov" "$best_success"; then best_cov=$cov; best_success=$success; best=$1; fi
}
# Whether a stop with mean coverage $1 and $2 % at 0.95 beats $3 with $4 %: more at 0.95 (or as
# many, more coverage) for at most 0.01 of the round's mean $5.
finishes_more() {
    awk -v a="$1" -v sa="$2" -v b="$3" -v sb="$4" -v r="$5" \
        'BEGIN { exit !(a >= r - 0.01 && (sa > sb || (sa == sb && a > b))) }'
}
# Whether mean coverage $1 with $2 % at 0.95 beats $3 with $4 %.
better() {
    awk -v a="$1" -v sa="$2" -v b="$3" -v sb="$4" \
        'BEGIN { exit !(a > b + 0.01 || (a >= b - 0.01 && sa > sb) || (a > b && sa >= sb)) }'
}

# A copy of run $1 in $2 whose card stops below gain $3 (empty or absent: the run's own stop)
# and grabs at the best of $4 peaks (absent: 1, the likeliest); no checkpoint.
with_card() {
    rm -rf "$2"
    cp -r "$1" "$2"
    rm -rf "$2/checkpoint" "$2/checkpoint.old"
    python3 - "$2/model.json" "${3:-}" "${4:-1}" <<'EOF'
import json, sys
path, g, peaks = sys.argv[1], sys.argv[2], int(sys.argv[3])
card = json.load(open(path))
if g:
    card["gain_stop_below"] = float(g)
if peaks != 1:
    card["gain_peaks"] = peaks
json.dump(card, open(path, "w"), indent=2)
EOF
}

if [ -n "$init_model" ]; then
    stamp "round 0 is $init_model (--init): not trained"
    with_card "$init_model" "$out/run-0"
else
    stamp "train the policy on the supervisor's states ($epochs epochs at $size px, $inputs)"
    run train --model policy --size "$size" --inputs "$inputs" --width "$width" --candidate-temperature "$temperature" "${homes[@]}" "${chosen_gains[@]}" "${sets[@]}" --out "$out/run-0" --epochs "$epochs" --patience "$epochs"
fi
table "$out/run-0" round0
last="$out/run-0"
for r in $(seq "$first_round" $((first_round + rounds - 1))); do
    seed=$((100 + r))
    stamp "round $r: $dagger_n new cloths (seed $seed, K in {$pushes}), the policy rolls out, the supervisor relabels"
    rollout=$last
    if [ -n "$rollout_stop" ]; then
        rollout="$out/rollout$r"
        with_card "$last" "$rollout" "$rollout_stop"
    fi
    for k in $pushes; do
        run generate "${scene[@]}" --instances "$dagger_n" --seed "$seed" --pushes "$k" --out "$out/data/round$r-k$k" --stepper cpu
        collect --data "$out/data/round$r-k$k" --model "$rollout" --out "$out/data/dagger$r-k$k"
        sets+=(--data "$out/data/dagger$r-k$k")
    done
    e=$(nth "$r" "$round_epochs")
    stamp "round $r: train on every state so far, from $last ($e epochs)"
    run train --model policy --size "$size" --inputs "$inputs" --width "$width" --candidate-temperature "$temperature" "${homes[@]}" "${chosen_gains[@]}" "${sets[@]}" --out "$out/run-$r" --init "$last" --epochs "$e" --patience "$e"
    table "$out/run-$r" "round$r"
    last="$out/run-$r"
done
# The kept round with other stops and peaks (a copy whose card says where it stops and how many
# peaks it weighs): the one that finishes the most validation cloths for at most 0.01 of the
# round's mean coverage.
round=$best
round_cov=$best_cov
for k in 1 $gain_peaks; do
    for g in "" $stop_below; do
        [ "$k" = 1 ] && [ -z "$g" ] && continue
        name=$([ "$k" = 1 ] || echo "peaks$k${g:+-}")$([ -z "$g" ] || echo "stop$g")
        with_card "$round" "$out/$name" "$g" "$k"
        measure "$out/$name" "$name"
        if finishes_more "$cov" "$success" "$best_cov" "$best_success" "$round_cov"; then
            best_cov=$cov; best_success=$success; best="$out/$name"
        fi
    done
done
rm -rf "$out/policy"
cp -r "$best" "$out/policy"
stamp "done: $out/policy is $best (mean coverage $best_cov on the validation cloths; tables: $out/val-*/smooth.md)"
