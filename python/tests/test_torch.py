"""cloth_gpu.torch against `cloth-gpu predict`: the exported weights load into the PyTorch twins
with load_state_dict and answer as the Rust networks do, within 1e-4, on the same images."""

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
import torch

import cloth_gpu
import cloth_gpu.torch as ct
from conftest import ROOT, cli, generate


def export(run: Path, out: Path) -> Path:
    subprocess.run([cli(), "export", "--model", str(run), "--out", str(out)], check=True, stdout=subprocess.DEVNULL)
    return out


def predict(run: Path, images: list[Path], depth: list[Path] = ()) -> list[dict]:
    args = [cli(), "predict", "--json", "--model", str(run)]
    for i in images:
        args += ["--image", str(i)]
    for d in depth:
        args += ["--depth", str(d)]
    out = subprocess.run(args, check=True, capture_output=True, text=True).stdout
    return [json.loads(line) for line in out.splitlines() if line.startswith("{")]


def images_of(ds: cloth_gpu.Dataset) -> tuple[list[Path], torch.Tensor]:
    files = [ds.file(i, "rgb") for i in range(len(ds))]
    return files, ct.images_tensor(np.stack([ds.read(i, "rgb") for i in range(len(ds))]))


def assert_same(rust: list[dict], twin: list[dict], size: int) -> None:
    assert len(rust) == len(twin) == 8
    for r, t in zip(rust, twin):
        motion = np.array(r["grab_px"] + r["drop_px"]) / size
        np.testing.assert_allclose(t["motion"], motion, atol=1e-4)
        assert t["lift_m"] == pytest.approx(r["lift_m"]) and t["stop"] == r["stop"]
        assert t["stop_p"] == pytest.approx(r["stop_p"], abs=1e-4)
        assert (t["gain"] is None) == (r["gain"] is None)
        if r["gain"] is not None:
            assert t["gain"] == pytest.approx(r["gain"], abs=1e-4)


@pytest.fixture(scope="module")
def eight(tmp_path_factory):
    """Eight 2-push crumples at 128 px with depth, seed 31 (unseen by the shipped policies), per preset."""
    root = tmp_path_factory.mktemp("t")
    return {
        preset: cloth_gpu.Dataset(generate(root / preset, "--instances", "8", "--seed", "31", "--pushes", "2",
                                           "--size", "128", "--preset", preset, "--outputs", "rgb,depth"))
        for preset in ("paper", "random")
    }


@pytest.mark.parametrize("preset", ["paper", "random"])
def test_the_shipped_policies_answer_as_predict_does(eight, preset, tmp_path):
    run = ROOT / "assets" / "models" / f"policy-{preset}"
    model = ct.load_model(export(run, tmp_path / "policy.safetensors"))
    assert isinstance(model, torch.nn.Module) and not model.training
    assert model.card == json.loads((run / "model.json").read_text())
    ds = eight[preset]
    files, x = images_of(ds)
    depth_files = [ds.file(i, "depth") for i in range(len(ds))]
    if model.card["inputs"] == "rgb+depth":
        with pytest.raises(ValueError, match="rgb\\+depth"):
            model.decide(x)
        x = ct.images_tensor(np.stack([ds.read(i, "rgb") for i in range(len(ds))]),
                             np.stack([ds.read(i, "depth") for i in range(len(ds))]))
        assert x.shape == (8, 4, 128, 128) and float(x[:, 3].max()) > 0.0
    else:
        depth_files = []
    maps = model(x)
    assert maps["pick"].shape == (8, 32, 32) and maps["place"].shape == (8, 2, 32, 32)
    assert maps["grasp"].shape == (8, 3, 32, 32) and maps["stop"].shape == (8,)
    assert_same(predict(run, files, depth_files), model.decide(x), 128)


@pytest.mark.parametrize("kind, size, width", [("keypoint", 64, None), ("paper", 256, None), ("policy", 64, None),
                                               ("policy", 64, 12)])
def test_a_trained_network_answers_as_predict_does(kind, size, width, tmp_path):
    data = generate(tmp_path / "d", "--instances", "8", "--seed", "4", "--size", str(size))
    run = tmp_path / "run"
    subprocess.run([cli(), "train", "--data", str(data), "--out", str(run), "--model", kind, "--epochs", "2",
                    "--size", str(size)] + (["--width", str(width)] if width else []),
                   check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    model = ct.load_model(export(run, tmp_path / f"{kind}.safetensors"))
    if width:
        # A wider (here narrower) policy's card says so, and PyTorch builds it at that width.
        assert model.card["width"] == width and model.net.head.in_channels == width
    files, x = images_of(cloth_gpu.Dataset(data))
    if kind == "policy":
        # A policy trained today has a gain map; learned from no rollout's drags, it decides nothing.
        assert model(x)["gain"].shape == (8, size // 4, size // 4)
        assert not model.card.get("gain_learned", False) and all(d["gain"] is None for d in model.decide(x))
        assert_same(predict(run, files), model.decide(x), size)
        # Marked learned, with a threshold between its gains, both sides read and stop alike.
        card_file = run / "model.json"
        card = json.loads(card_file.read_text())
        # Halfway between the 4th and 5th of the eight picks' gains: four stop, four act.
        maps = model.net.maps_symmetric(x)
        gains = sorted(r["gain"] for r in ct.decode_policy({k: v.detach() for k, v in maps.items()}))
        card.update(gain_learned=True, gain_stop_below=(gains[3] + gains[4]) / 2)
        card_file.write_text(json.dumps(card))
        model = ct.load_model(export(run, tmp_path / "learned.safetensors"))
        decided = model.decide(x)
        # Four fall below the threshold; each stops by it or by its stop head (near 0.5 in a
        # barely trained net, so either way), as the card's rule says.
        thr = card["gain_stop_below"]
        assert all(d["gain"] is not None for d in decided) and sum(d["gain"] < thr for d in decided) == 4
        assert all(d["stop"] == (d["stop_p"] > ct.STOP_THRESHOLD or d["gain"] < thr) for d in decided)
        assert_same(predict(run, files), decided, size)
        # Picking among three peaks by their gain: another grab for some, where predict grabs.
        card.update(gain_peaks=3)
        card_file.write_text(json.dumps(card))
        model = ct.load_model(export(run, tmp_path / "peaks.safetensors"))
        among = model.decide(x)
        assert any(a["motion"][:2] != d["motion"][:2] for a, d in zip(among, decided))
        assert all(a["gain"] >= d["gain"] for a, d in zip(among, decided)), "the likeliest peak is one of the three"
        decided = among
    else:
        assert model(x).shape == (8, 4)
        decided = model.decide(x)
    assert_same(predict(run, files), decided, size)


def test_a_file_without_a_card_is_refused(tmp_path):
    bad = tmp_path / "bare.safetensors"
    header = json.dumps({"w": {"dtype": "F32", "shape": [1], "data_offsets": [0, 4]}}).encode()
    bad.write_bytes(len(header).to_bytes(8, "little") + header + b"\0\0\0\0")
    with pytest.raises(ValueError, match="cloth_gpu.card"):
        ct.load_model(bad)


def test_a_policy_taught_the_homes_drops_at_them_as_predict_does(tmp_path):
    """`collect` writes home maps, `train --teach-homes` gives the policy a home map and a card
    that drops at home: the twin reads it and drops where `predict` does, not at the place map's."""
    data = generate(tmp_path / "d", "--instances", "8", "--seed", "4", "--pushes", "2", "--size", "64")
    states = tmp_path / "c"
    subprocess.run([cli(), "collect", "--data", str(data), "--out", str(states), "--steps", "1", "--stepper", "cpu"],
                   check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    run = tmp_path / "run"
    subprocess.run([cli(), "train", "--data", str(states), "--out", str(run), "--model", "policy", "--epochs", "1",
                    "--size", "64", "--teach-homes"], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    card_file = run / "model.json"
    card = json.loads(card_file.read_text())
    assert card["home_reach"] == 1.0
    files, x = images_of(cloth_gpu.Dataset(data))
    model = ct.load_model(export(run, tmp_path / "home.safetensors"))
    assert model(x)["home"].shape == (8, 2, 16, 16)
    at_home = model.decide(x)
    assert_same(predict(run, files), at_home, 64)
    del card["home_reach"]
    card_file.write_text(json.dumps(card))
    at_place = ct.load_model(export(run, tmp_path / "place.safetensors")).decide(x)
    assert_same(predict(run, files), at_place, 64)
    assert all(abs(a["motion"][2] - b["motion"][2]) > 1e-4 for a, b in zip(at_home, at_place))
