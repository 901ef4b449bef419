#!/usr/bin/env bash
# The cluster recipes on a real scheduler: a one-node Slurm (Debian's 22.05, started here from a
# throwaway configuration, no systemd) runs deploy/slurm/submit.sh's array and merge; the merged
# dataset must equal one process's run, and a failed task rerun alone must complete its shard to
# the same bytes. Then deploy/k8s's Indexed Job: its container command, run with
# JOB_COMPLETION_INDEX set, must make the shard `--shard K/N` makes. Stops every daemon it started.
#   scripts/slurm-test.sh            (CLOTH_GPU: the binary; else this checkout's release build)
# Installs slurmctld, slurmd, slurm-client and munge with apt-get, and PyYAML with pip, when missing;
# skips with a clear message (exit 0) only where that is impossible.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
need=(sbatch squeue slurmctld slurmd munged)
missing() { for c in "${need[@]}"; do command -v "$c" >/dev/null || return 0; done; python3 -c 'import yaml' 2>/dev/null || return 0; return 1; }
if missing; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
        pkgs=(slurmctld slurmd slurm-client munge)
        export DEBIAN_FRONTEND=noninteractive
        apt-get install -y --no-install-recommends "${pkgs[@]}" >/dev/null 2>&1 ||
            { apt-get update -qq && apt-get install -y --no-install-recommends "${pkgs[@]}" >/dev/null; } || true
    fi
    # The python3 on PATH may not be Debian's: PyYAML from PyPI for it.
    python3 -c 'import yaml' 2>/dev/null || python3 -m pip install --quiet pyyaml >/dev/null 2>&1 || true
    if missing; then
        echo "slurm-test: SKIPPED: Slurm, munge or PyYAML is not installed and cannot be (not root, or no apt-get)"
        exit 0
    fi
fi
bin="${CLOTH_GPU:-${CARGO_TARGET_DIR:-$root/target}/release/cloth-gpu}"
[ -x "$bin" ] || { echo "error: no cloth-gpu binary at $bin (build with cargo build --release)" >&2; exit 1; }

t="$(mktemp -d /tmp/cloth-gpu-slurm.XXXXXX)"
pids=()
stop() {
    for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
    for p in "${pids[@]}"; do wait "$p" 2>/dev/null || true; done
}
trap stop EXIT
fail() {
    echo "slurm-test: FAILED: $*" >&2
    for f in "$t"/*.log "$t"/run/*.log; do [ -f "$f" ] && { echo "--- $f" >&2; tail -20 "$f" >&2; }; done
    exit 1
}

# munge: a fresh key and socket of our own.
dd if=/dev/urandom of="$t/munge.key" bs=1024 count=1 status=none
chmod 400 "$t/munge.key"
munged --foreground --force --key-file="$t/munge.key" --socket="$t/munge.sock" --pid-file="$t/munged.pid" \
    --log-file="$t/munged.log" --seed-file="$t/munged.seed" &
pids+=($!)
for _ in $(seq 50); do [ -S "$t/munge.sock" ] && break; sleep 0.1; done
[ -S "$t/munge.sock" ] || fail "munged did not start"

host="$(hostname -s)"
mkdir -p "$t/state" "$t/spool"
# Ports off the defaults, so a Slurm already on the machine is left alone.
cat >"$t/slurm.conf" <<CONF
ClusterName=clothgpu
SlurmctldHost=$host
SlurmctldPort=16817
SlurmdPort=16818
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$t/munge.sock
CredType=cred/munge
StateSaveLocation=$t/state
SlurmdSpoolDir=$t/spool
SlurmctldPidFile=$t/slurmctld.pid
SlurmdPidFile=$t/slurmd.pid
SlurmctldLogFile=$t/slurmctld.log
SlurmdLogFile=$t/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
SchedulerType=sched/builtin
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
MpiDefault=none
ReturnToService=2
NodeName=$host CPUs=$(nproc) State=UNKNOWN
PartitionName=ci Nodes=ALL Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF="$t/slurm.conf"
slurmctld -D -i &
pids+=($!)
slurmd -D &
pids+=($!)
for _ in $(seq 100); do
    sinfo -h -o %t 2>/dev/null | grep -qE '^(idle|mix|alloc)' && break
    sleep 0.2
done
sinfo -h -o %t 2>/dev/null | grep -qE '^(idle|mix|alloc)' || fail "the node did not come up ($(sinfo -h 2>&1 || true))"
echo "slurm-test: one-node Slurm up on $host"

# Waits until job $1 has left the queue (at most $2 s).
wait_job() {
    for _ in $(seq "$(($2 * 5))"); do
        squeue -h -j "$1" 2>/dev/null | grep -q . || return 0
        sleep 0.2
    done
    fail "job $1 still queued after $2 s"
}

args=(--stepper cpu --size 64 --supersample 1 --pushes 2)
run="$t/run"
CLOTH_GPU="$bin" "$root/deploy/slurm/submit.sh" --out "$run" --instances 24 --shards 4 --seed 3 -- "${args[@]}" >"$t/submit.out"
read -r _ array _ merge <"$t/submit.out"
wait_job "$array" 300
wait_job "$merge" 120
[ -f "$run/dataset/manifest.json" ] || fail "the merge job wrote no dataset"
"$bin" generate --instances 24 --seed 3 --out "$t/single" "${args[@]}" >/dev/null 2>&1 || fail "the single-process run failed"
same() { # the datasets' files but the manifests (they record where they were made)
    (cd "$1" && find . -type f ! -name manifest.json -print0 | sort -z | xargs -0 sha256sum) >"$t/a"
    (cd "$2" && find . -type f ! -name manifest.json -print0 | sort -z | xargs -0 sha256sum) >"$t/b"
    [ -s "$t/a" ] && cmp -s "$t/a" "$t/b"
}
same "$run/dataset" "$t/single" || fail "the merged dataset differs from one process's run"
echo "slurm-test: 4 array tasks and the merge made the single process's dataset"

# A failed task: shard 2 loses its manifest and an image; rerun alone, it completes to the same bytes.
cp -r "$run/shards/2" "$t/shard2.before"
rm "$run/shards/2/manifest.json" "$(find "$run/shards/2/images" -name '*.png' | sort | tail -1)"
rerun=$(OUT="$run" INSTANCES=24 SHARDS=4 SEED=3 GENERATE_ARGS="${args[*]}" CLOTH_GPU="$bin" \
    sbatch --parsable --array=2 --export=ALL --chdir="$run" "$root/deploy/slurm/generate.sbatch")
wait_job "${rerun%%;*}" 120
[ -f "$run/shards/2/manifest.json" ] || fail "the rerun task did not finish its shard"
same "$run/shards/2" "$t/shard2.before" || fail "the rerun shard differs from the first run's"
echo "slurm-test: a failed task rerun alone completed its shard to the same bytes"

# The merge job with FORMAT=webdataset: tars whose members are the folder dataset's files.
wds=$(OUT="$run" FORMAT=webdataset DATASET="$run/wds" CLOTH_GPU="$bin" \
    sbatch --parsable --export=ALL --chdir="$run" "$root/deploy/slurm/merge.sbatch")
wait_job "${wds%%;*}" 120
python3 - "$run/wds" "$run/dataset" <<'PY' || fail "the webdataset merge does not hold the folder dataset's files"
import glob, os, sys, tarfile
wds, folder = sys.argv[1:]
members = 0
for shard in sorted(glob.glob(f"{wds}/shards/*.tar")):
    with tarfile.open(shard) as tar:
        for m in tar.getmembers():
            key, ext = m.name.split(".", 1)
            if ext == "json":
                continue
            kind = "images" if ext == "png" else ext.split(".")[0]
            assert tar.extractfile(m).read() == open(f"{folder}/{kind}/{key}.png", "rb").read(), m.name
            members += 1
assert members == len(os.listdir(f"{folder}/images")), members
PY
echo "slurm-test: the merge job with FORMAT=webdataset packed the same files into tars"

# Kubernetes: the Indexed Job's container command, index 1 of its completions.
python3 - "$root/deploy/k8s/generate-job.yaml" >"$t/k8s.sh" <<'PY' || fail "deploy/k8s/generate-job.yaml is not the Indexed Job the recipe needs"
import shlex, sys, yaml
job = yaml.safe_load(open(sys.argv[1]))
spec = job["spec"]
assert job["kind"] == "Job" and spec["completionMode"] == "Indexed", "an Indexed Job"
c = spec["template"]["spec"]["containers"][0]
env = {e["name"]: str(e["value"]) for e in c.get("env", [])}
assert env.get("SHARDS") == str(spec["completions"]), "SHARDS is the Job's completions"
for e in c.get("env", []):
    print(f"export {e['name']}={shlex.quote(str(e['value']))}")
print(" ".join(shlex.quote(x) for x in c["command"] + c.get("args", [])))
PY
shards=$(sed -n 's/^export SHARDS=//p' "$t/k8s.sh")
mkdir -p "$t/k8s"
# The manifest's paths (/data, cloth-gpu on PATH) mapped onto this machine.
sed -e "s#/data#$t/k8s#g" "$t/k8s.sh" >"$t/k8s-local.sh"
PATH="$(dirname "$bin"):$PATH" JOB_COMPLETION_INDEX=1 GENERATE_ARGS="${args[*]}" bash "$t/k8s-local.sh" >/dev/null 2>&1 ||
    fail "the Indexed Job's command failed"
k8s_out=$(find "$t/k8s" -name manifest.json -path '*shards*' -printf '%h\n' | head -1)
[ -n "$k8s_out" ] || fail "the Indexed Job's command wrote no shard"
instances=$(python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['instances'])" "$k8s_out/manifest.json")
seed=$(python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['seed'])" "$k8s_out/manifest.json")
"$bin" generate --instances "$instances" --seed "$seed" --shard "1/$shards" --out "$t/fixed" "${args[@]}" >/dev/null 2>&1 ||
    fail "generate --shard 1/$shards failed"
same "$k8s_out" "$t/fixed" || fail "the Indexed Job's shard differs from --shard 1/$shards"
echo "slurm-test: the Indexed Job's command made shard 1/$shards"
echo "slurm-test: PASSED"
rm -rf "$t"
