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
