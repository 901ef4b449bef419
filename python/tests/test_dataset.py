"""cloth_gpu.Dataset against what the Rust writer put in the files."""

import json

import numpy as np
import pytest
from PIL import Image

import cloth_gpu


def test_labels_manifest_and_outputs(crumpled):
    ds = cloth_gpu.Dataset(crumpled)
    manifest = json.loads((crumpled / "manifest.json").read_text())
    assert ds.manifest == manifest
    assert len(ds) == 4 == manifest["samples"]
    assert list(ds.labels.columns) == manifest["labels"]["columns"]
    assert ds.outputs == ("rgb", "depth", "mask", "uv")
    assert ds.labels["grab_u"].dtype == np.float64 and ds.labels["id"].tolist() == [0, 1, 2, 3]
    item = ds[1]
    assert set(item) == {"rgb", "depth", "mask", "uv", "label"}
    assert item["label"]["id"] == 1 and item["rgb"].shape == (48, 48, 3)
    with pytest.raises(IndexError):
        ds[4]


def test_images_keep_their_precision(crumpled):
    ds = cloth_gpu.Dataset(crumpled)
    # RGB: the same bytes Pillow reads (8-bit RGB is read right by both).
    assert np.array_equal(ds.read(0, "rgb"), np.array(Image.open(ds.file(0, "rgb")).convert("RGB")))
    uv, mask = ds.read(0, "uv"), ds.read(0, "mask")
    assert uv.dtype == np.float32 and uv.shape == (48, 48, 2)
    on = mask == 1
    assert on.any() and not on.all()
    # u and v span the flat cloth (Pillow's 8-bit reading gave values below 0.004).
    assert uv[on].max() > 0.9 and uv[on].min() < 0.1 and np.all(uv[~on] == 0)
    raw = cloth_gpu.read_png(str(ds.file(0, "uv")))
    assert raw.dtype == np.uint16 and raw.shape == (48, 48, 3)
    assert np.array_equal(raw[..., 2] == 65535, on), "uv's blue channel marks the cloth as the mask does"
    depth = ds.read(0, "depth")
    assert depth.dtype == np.float32 and 0.45 < float(depth.mean()) < 0.55


def test_a_folder_without_a_dataset_is_refused(tmp_path):
    with pytest.raises(FileNotFoundError, match="manifest.json"):
        cloth_gpu.Dataset(tmp_path)
    with pytest.raises(OSError):
        cloth_gpu.read_png(str(tmp_path / "none.png"))


def test_webdataset_shards_read_with_the_webdataset_package(crumpled, tmp_path):
    import subprocess

    import webdataset as wds

    from conftest import cli

    out = tmp_path / "wds"
    subprocess.run([cli(), "merge", "--format", "webdataset", "--shard-samples", "3", "--out", str(out), str(crumpled)],
                   check=True, stdout=subprocess.DEVNULL)
    manifest = json.loads((out / "manifest.json").read_text())
    shards = sorted(str(out / name) for name in manifest["webdataset"]["shards_sha256"])
    assert len(shards) == 2, "4 samples in tars of 3"
    ds = cloth_gpu.Dataset(crumpled)
    seen = []
    for sample in wds.WebDataset(shards, shardshuffle=False):
        i = int(sample["__key__"])
        seen.append(i)
        assert sample["png"] == ds.file(i, "rgb").read_bytes()
        assert sample["uv.png"] == ds.file(i, "uv").read_bytes()
        label = json.loads(sample["json"])
        assert label["id"] == i and label["grab_u"] == pytest.approx(float(ds.labels["grab_u"][i]))
    assert seen == [0, 1, 2, 3]
