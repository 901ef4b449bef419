#!/usr/bin/env bash
# The physics report of issue #32: for each preset and each number of pushes K, generate N cloths
# (16-px images: the simulation is the cost) and summarise their label rows: crossed layers in the
# final mesh, settled within the cap (and how fast the others still moved when the cap stopped
# them), the worst edge's stretch and compression at rest, the largest strain during the run away
# from the grip and with it. One markdown table on stdout.
#   scripts/physics-report.sh [--instances 400] [--seed 1] [--pushes 1,2,3,4] [--presets paper,random] [--out DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
instances=400 seed=1 pushes=1,2,3,4 presets=paper,random out=""
while [ $# -gt 0 ]; do
    case "$1" in
        --instances) instances="$2"; shift 2 ;;
        --seed) seed="$2"; shift 2 ;;
        --pushes) pushes="$2"; shift 2 ;;
        --presets) presets="$2"; shift 2 ;;
        --out) out="$2"; shift 2 ;;
        -h|--help) sed -n 2,6p "$0"; exit 0 ;;
        *) echo "physics-report: unknown argument $1 (see --help)" >&2; exit 2 ;;
    esac
done
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/target}"
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp}"
cargo build --release --bin cloth-gpu -q
bin="${CLOTH_GPU_BIN:-$CARGO_TARGET_DIR/release/cloth-gpu}"
if [ -z "$out" ]; then
    out="$(mktemp -d)"
    trap 'rm -rf "$out"' EXIT
fi
echo "CPU: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | xargs), family $(grep -m1 'cpu family' /proc/cpuinfo | cut -d: -f2 | xargs), model $(grep -m1 '^model' /proc/cpuinfo | cut -d: -f2 | xargs); commit $(git rev-parse --short HEAD 2>/dev/null || echo unknown)"
echo "command: generate --instances $instances --seed $seed --pushes K --preset P --size 16 --stepper cpu"
echo
echo "| preset | K | crossed layers | settled | unsettled: final speed, median / worst | rest stretch: median / worst | rest compression: median / worst | strain during the run off the grip: median / worst | with the grip: median / worst | s |"
echo "|---|---|---|---|---|---|---|---|---|---|"
for preset in ${presets//,/ }; do
    for k in ${pushes//,/ }; do
        dir="$out/$preset-k$k"
        start=$(date +%s)
        "$bin" generate --instances "$instances" --seed "$seed" --pushes "$k" --preset "$preset" --size 16 \
            --stepper cpu --out "$dir" --force >/dev/null 2>&1
        secs=$(( $(date +%s) - start ))
        python3 - "$dir/labels.csv" "$preset" "$k" "$secs" <<'EOF'
import csv, statistics, sys
path, preset, k, secs = sys.argv[1:]
rows = list(csv.DictReader(open(path)))
n = len(rows)
pct = lambda c: f"{100 * c / n:.1f} % ({c})"
crossed = sum(int(r["self_intersections"]) > 0 for r in rows)
at_rest = lambda r: r["settled"] in ("1", "true")
settled = sum(map(at_rest, rows))
def spread(key):
    v = [100 * float(r[key]) for r in rows]
    return f"{statistics.median(v):.1f} % / {max(v):.1f} %"
moving = [1e3 * float(r["final_speed_m_s"]) for r in rows if not at_rest(r)]
speeds = f"{statistics.median(moving):.0f} / {max(moving):.0f} mm/s" if moving else "none"
print(f"| {preset} | {k} | {pct(crossed)} | {pct(settled)} | {speeds} | {spread('rest_strain')} | "
      f"{spread('rest_compression')} | {spread('max_strain_off_grip')} | {spread('max_strain')} | {secs} |")
EOF
    done
done
