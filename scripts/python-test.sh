#!/usr/bin/env bash
# The Python package's tests: a fresh virtual environment, `pip install ".[test]"` (maturin builds
# the extension: no CLI, no Burn; the test extra brings torch for cloth_gpu.torch), then pytest,
# which checks the package against the CLI's own output (the CLI is built first: a no-op when
# it is up to date).
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/target}"
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp}"
if ! python3 -m venv --help >/dev/null 2>&1 || ! python3 -c 'import ensurepip' >/dev/null 2>&1; then
    SUDO=""
    [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    echo "python-test: installing python3-venv"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq python3-venv
fi
# A fresh environment each run (removed at exit: torch makes it ~5 GB), unless CLOTH_GPU_VENV
# names one to keep.
if [ -n "${CLOTH_GPU_VENV:-}" ]; then
    venv="$CLOTH_GPU_VENV"
else
    scratch="$(mktemp -d)"
    trap 'rm -rf "$scratch"' EXIT
    venv="$scratch/venv"
fi
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
"$venv/bin/pip" install -q --disable-pip-version-check ".[test]"
cargo build --release --bin cloth-gpu
CLOTH_GPU_BIN="$CARGO_TARGET_DIR/release/cloth-gpu" "$venv/bin/python" -m pytest -q python/tests
