"""A dataset folder written by ``cloth-gpu generate`` (or ``merge``), read into numpy.

``Dataset(path)`` is a map-style dataset (``len``, ``ds[i]``), so a PyTorch ``DataLoader`` takes
it as it is; torch is never imported here. Images come back at their full precision: the PNGs
are decoded by the package's Rust reader (Pillow reads the 16-bit RGB uv images as 8 bits).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from ._native import DEPTH_UNIT_M, OUTPUT_FOLDERS, read_png

# Output kind -> its folder (as the manifest's "outputs" names them), from the Rust writer.
FOLDERS = dict(OUTPUT_FOLDERS)


class Dataset:
    """The samples of one dataset folder.

    - ``labels``: labels.csv as a pandas DataFrame (one row per sample, in id order);
    - ``manifest``: manifest.json as a dict;
    - ``outputs``: the kinds this dataset holds ("rgb", and any of "depth", "mask", "uv");
    - ``ds[i]``: a dict with each output of sample row i and ``"label"``, the row as a dict;
    - ``ds.read(i, kind)``: one output of row i.

    Units: ``rgb`` uint8 (H, W, 3); ``depth`` float32 (H, W), metres along the optical axis;
    ``mask`` uint8 (H, W), 1 on the cloth; ``uv`` float32 (H, W, 2), the pixel's place on the flat
    cloth in 0..1 (0 off the cloth: see the mask).
    """

    def __init__(self, path: str | Path) -> None:
        import pandas

        self.path = Path(path)
        manifest_path = self.path / "manifest.json"
        labels_path = self.path / "labels.csv"
        for p in (manifest_path, labels_path):
            if not p.is_file():
                raise FileNotFoundError(f"{p} is missing: {self.path} is not a dataset made by `cloth-gpu generate`")
        with open(manifest_path, encoding="utf-8") as f:
            self.manifest: dict[str, Any] = json.load(f)
        if self.manifest.get("webdataset"):
            raise ValueError(f"{self.path} holds WebDataset tar shards: read them with the webdataset package")
        # health_flags is text; every other column keeps the type pandas reads.
        self.labels = pandas.read_csv(labels_path, dtype={"health_flags": str}, keep_default_na=False)
        folders = self.manifest.get("outputs") or {"images": "RGB8"}
        self.outputs = tuple(kind for kind, folder in FOLDERS.items() if folder in folders)
        side = self.manifest["image"]
        self.size = (int(side["height"]), int(side["width"]))

    def __len__(self) -> int:
        return len(self.labels)

    def __getitem__(self, i: int) -> dict[str, Any]:
        if not -len(self) <= i < len(self):
            raise IndexError(f"sample {i} of {len(self)}")
        i = i % len(self)
        item: dict[str, Any] = {kind: self.read(i, kind) for kind in self.outputs}
        item["label"] = self.labels.iloc[i].to_dict()
        return item

    def file(self, i: int, kind: str) -> Path:
        """The PNG of output ``kind`` of row ``i``."""
        if kind not in self.outputs:
            raise KeyError(f"{self.path} holds {', '.join(self.outputs)}, not {kind!r}")
        sample_id = int(self.labels["id"].iloc[i])
        return self.path / FOLDERS[kind] / f"{sample_id:06d}.png"

    def read(self, i: int, kind: str) -> np.ndarray:
        """Output ``kind`` of row ``i``, in the units of the class's docstring."""
        raw = read_png(str(self.file(i, kind)))
        if raw.shape[:2] != self.size:
            raise ValueError(f"{self.file(i, kind)} is {raw.shape[1]}x{raw.shape[0]} px, the manifest says {self.size[1]}x{self.size[0]}")
        if kind == "rgb":
            return raw
        if kind == "depth":
            return (raw.astype(np.float64) * DEPTH_UNIT_M).astype(np.float32)
        if kind == "mask":
            return (raw >= 128).astype(np.uint8)
        return (raw[..., :2].astype(np.float32) / 65535.0).astype(np.float32)
