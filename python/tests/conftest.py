"""Shared fixtures: the CLI that wrote the datasets the Python side is checked against."""

import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def cli() -> str:
    """The `cloth-gpu` binary: $CLOTH_GPU_BIN, then the release build's, then PATH's."""
    candidates = [os.environ.get("CLOTH_GPU_BIN")]
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    candidates.append(str(target / "release" / "cloth-gpu"))
    candidates.append(shutil.which("cloth-gpu"))
    for c in candidates:
        if c and Path(c).is_file():
            return c
    raise RuntimeError("no cloth-gpu binary: run `cargo build --release` first or set CLOTH_GPU_BIN")


def generate(out: Path, *args: str) -> Path:
    subprocess.run([cli(), "generate", "--out", str(out), "--stepper", "cpu", *args], check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    return out


@pytest.fixture(scope="session")
def crumpled(tmp_path_factory) -> Path:
    """Four 2-push paper samples at 48 px with every output, seed 21."""
    out = tmp_path_factory.mktemp("data") / "crumpled"
    return generate(out, "--instances", "4", "--seed", "21", "--pushes", "2", "--size", "48",
                    "--outputs", "rgb,depth,mask,uv")
