#!/usr/bin/env bash
# Installs what cloth-gpu needs on a fresh Debian/Ubuntu machine: the Vulkan loader and Mesa's
# lavapipe software adapter (for machines without a GPU), and cargo-nextest for the tests.
set -euo pipefail
missing=()
for pkg in libvulkan1 mesa-vulkan-drivers; do
    dpkg -s "$pkg" >/dev/null 2>&1 || missing+=("$pkg")
done
if [ ${#missing[@]} -gt 0 ]; then
    SUDO=""
    [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    echo "setup: installing ${missing[*]}"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}"
fi
if ! cargo nextest --version >/dev/null 2>&1; then
    echo "setup: installing cargo-nextest"
    cargo install cargo-nextest --locked
fi
