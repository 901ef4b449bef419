#!/usr/bin/env bash
# merge's peak memory and time against the shard count: one run of N samples is split into K
# shard folders with the bytes `generate --shard k/K` writes (each sample's files are the whole
# run's; run.json and the manifest say the shard), merged with /usr/bin/time. Prints one line per K.
#   scripts/bench-merge.sh [--instances 1000] [--shards 100,1000] [--size 16] [--format folder]
set -euo pipefail
cd "$(dirname "$0")/.."
instances=1000 shards=100,1000 size=16 format=folder
while [ $# -gt 0 ]; do
    case "$1" in
        --instances) instances="$2"; shift 2 ;;
        --shards) shards="$2"; shift 2 ;;
        --size) size="$2"; shift 2 ;;
        --format) format="$2"; shift 2 ;;
        *) echo "bench-merge: unknown argument $1" >&2; exit 2 ;;
    esac
done
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/target}"
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp}"
bin="$CARGO_TARGET_DIR/release/cloth-gpu"
[ -x "$bin" ] || cargo build --release --bin cloth-gpu
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
"$bin" generate --instances "$instances" --size "$size" --seed 1 --stepper cpu --out "$work/whole" >/dev/null
grep -m1 'model name' /proc/cpuinfo
for k in ${shards//,/ }; do
    python3 - "$work/whole" "$work/split$k" "$k" <<'PY'
import csv, io, json, os, shutil, sys
whole, out, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
run = json.load(open(f"{whole}/run.json"))
manifest = json.load(open(f"{whole}/manifest.json"))
lines = open(f"{whole}/labels.csv").read().splitlines()
header, rows = lines[0], lines[1:]
for k in range(n):
    d = f"{out}/{k}"
    mine = [r for r in rows if int(r.split(",", 1)[0]) % n == k]
    os.makedirs(f"{d}/images")
    files = {}
    for r in mine:
        name = f"images/{int(r.split(',', 1)[0]):06d}.png"
        os.link(f"{whole}/{name}", f"{d}/{name}")
        files[name] = manifest["files_sha256"][name]
    open(f"{d}/labels.csv", "w").write("\n".join([header] + mine) + "\n")
    files["labels.csv"] = "-"
    json.dump(dict(run, shard={"k": k, "n": n}), open(f"{d}/run.json", "w"))
    json.dump(dict(manifest, files_sha256=files, shard={"k": k, "n": n}), open(f"{d}/manifest.json", "w"))
PY
    /usr/bin/time -f "%M %e" -o "$work/time$k" "$bin" merge --format "$format" --out "$work/merged$k" $(ls -d "$work/split$k"/* | sort -V) >/dev/null
    read -r rss secs < "$work/time$k"
    echo "{\"shards\": $k, \"samples\": $instances, \"format\": \"$format\", \"peak_rss_mb\": $(( rss / 1024 )), \"wall_s\": $secs}"
    rm -rf "$work/split$k" "$work/merged$k"
done
