"""PyTorch twins of cloth-gpu's networks, loading what ``cloth-gpu export`` writes.

    model = cloth_gpu.torch.load_model("model.safetensors")   # a torch.nn.Module, in eval mode
    x = cloth_gpu.torch.images_tensor(rgb, depth)   # depth only for a policy on rgb+depth
    y = model(x)           # x: [n, 3 or 4, H, W] in 0..1, as the Rust network takes it
    d = model.decide(x)    # what `cloth-gpu predict` answers, normalised by the image side

``forward`` returns what the Rust network returns: ``[n, 4]`` (grab u, v, drop u, v over the
image side, before the card's ``target_offset``) for ``paper`` and ``keypoint``; for ``policy`` its
maps (pick logits ``[n, h, w]``, place offsets ``[n, 2, h, w]``, grasp logits ``[n, 3, h, w]``, stop
logits ``[n]`` and, for policies trained with them, coverage gains ``[n, h, w]`` and home offsets
``[n, 2, h, w]``). The model card rides in the file's metadata (``model.card``). torch is imported
here only: ``import cloth_gpu`` never needs it.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from . import _native

# Mirrors of the Rust constants (src/learn/model.rs, src/learn/policy.rs, sim::scenario).
KEYPOINT_WIDTH = 32
KEYPOINT_DILATIONS = (1, 2, 4, 8)
POLICY_DILATIONS = (1, 2, 4, 8, 1)
SUPERVISOR_LIFTS = tuple(_native.SUPERVISOR_LIFTS)
# learn::inference::STOP_THRESHOLD (Burn's side: not in the extension).
STOP_THRESHOLD = 0.5
# learn::policy::GAIN_STOP_BELOW: a policy with a gain map stops where its drag would gain less.
GAIN_STOP_BELOW = 0.0
CARD_KEY = "cloth_gpu.card"


class PaperCnn(nn.Module):
    """The reference CNN: three valid convolutions with ReLU and max-pooling, four dense layers."""

    def __init__(self) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(3, 32, 6)
        self.conv2 = nn.Conv2d(32, 64, 5)
        self.conv3 = nn.Conv2d(64, 256, 4)
        self.fc1 = nn.Linear(256 * 5 * 5, 500)
        self.fc2 = nn.Linear(500, 200)
        self.fc3 = nn.Linear(200, 100)
        self.fc4 = nn.Linear(100, 4)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = F.max_pool2d(F.relu(self.conv1(x)), 4, 4)
        x = F.max_pool2d(F.relu(self.conv2(x)), 3, 3)
        x = F.max_pool2d(F.relu(self.conv3(x)), 3, 3)
        x = torch.flatten(x, 1)
        x = F.relu(self.fc1(x))
        x = F.relu(self.fc2(x))
        return self.fc4(F.relu(self.fc3(x)))


def cell_centres(h: int, w: int, device=None) -> tuple[torch.Tensor, torch.Tensor]:
    """Normalised (u, v) of the centres of an h x w grid of cells, row by row."""
    i = torch.arange(h * w, device=device)
    return ((i % w).float() + 0.5) / w, ((i // w).float() + 0.5) / h


class Trunk(nn.Module):
    """The fully convolutional trunk the keypoint network and the policy share."""

    def __init__(self, channels: int, dilations: tuple[int, ...], w: int = KEYPOINT_WIDTH) -> None:
        super().__init__()
        self.stem = nn.Conv2d(channels, 16, 5, stride=2, padding=2)
        self.down = nn.Conv2d(16, w, 3, stride=2, padding=1)
        self.context = nn.ModuleList(
            nn.Conv2d(w + 2 if k == 0 else w, w, 3, dilation=d, padding=d) for k, d in enumerate(dilations)
        )
        self.norms = nn.ModuleList(nn.BatchNorm2d(c) for c in [16] + [w] * (1 + len(dilations)))

    def features(self, x: torch.Tensor) -> torch.Tensor:
        x = F.relu(self.norms[0](self.stem(x)))
        x = F.relu(self.norms[1](self.down(x)))
        n, _, h, w = x.shape
        for k, conv in enumerate(self.context):
            if k == 0:
                u, v = cell_centres(h, w, x.device)
                coords = torch.stack([2 * u - 1, 2 * v - 1]).reshape(1, 2, h, w).expand(n, 2, h, w)
                x = torch.cat([x, coords], 1)
            x = F.relu(self.norms[2 + k](conv(x)))
        return x


def soft_argmax(logits: torch.Tensor) -> torch.Tensor:
    """[n, 2, h, w] logits -> [n, 4]: each map's softmax-weighted mean cell centre."""
    n, _, h, w = logits.shape
    p = torch.softmax(logits.reshape(n, 2, h * w), 2)
    u, v = cell_centres(h, w, logits.device)
    return torch.stack([(p * u).sum(2), (p * v).sum(2)], 2).reshape(n, 4)


class KeypointNet(Trunk):
    """Heatmaps at a quarter resolution and their soft-argmax."""

    def __init__(self) -> None:
        super().__init__(3, KEYPOINT_DILATIONS)
        self.head = nn.Conv2d(KEYPOINT_WIDTH, 2, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return soft_argmax(self.head(self.features(x)))


class PolicyNet(Trunk):
    """The smoothing policy: pick, place, grasp and stop maps, a gain map (runs saved before it
    have none: ``gain=False``) and, in runs taught the homes, a home map (``home=True``); its
    features ``width`` channels wide (the card's ``width``)."""

    def __init__(self, channels: int = 3, gain: bool = True, home: bool = False, width: int = KEYPOINT_WIDTH) -> None:
        super().__init__(channels, POLICY_DILATIONS, width)
        self.head = nn.Conv2d(width, 3 + len(SUPERVISOR_LIFTS), 1)
        self.stop = nn.Linear(2 * width, 1)
        self.gain = nn.Conv2d(width, 1, 1) if gain else None
        self.home = nn.Conv2d(width, 2, 1) if home else None

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        f = self.features(x)
        n, _, h, w = f.shape
        pooled = torch.cat([f.mean((2, 3)), f.amax((2, 3))], 1)
        y = self.head(f)
        out = {"pick": y[:, 0], "place": y[:, 1:3], "grasp": y[:, 3:], "stop": self.stop(pooled).reshape(n)}
        if self.gain is not None:
            out["gain"] = self.gain(f)[:, 0]
        if self.home is not None:
            out["home"] = self.home(f)
        return out

    def maps_symmetric(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        """The maps averaged over the square's eight symmetries, as the Rust policy answers."""
        total = None
        for code in range(8):
            t = x.transpose(2, 3) if code & 4 else x
            if code & 1:
                t = t.flip(3)
            if code & 2:
                t = t.flip(2)
            m = self(t)
            n, h, w = m["pick"].shape

            def back(a: torch.Tensor) -> torch.Tensor:
                if code & 1:
                    a = a.flip(3)
                if code & 2:
                    a = a.flip(2)
                return a.transpose(2, 3) if code & 4 else a

            def offsets_back(a: torch.Tensor) -> torch.Tensor:
                # An offset is a vector: a mirror turns its component back, a transpose swaps them.
                a = back(a)
                du, dv = a[:, :1], a[:, 1:]
                if code & 1:
                    du = -du
                if code & 2:
                    dv = -dv
                return torch.cat([dv, du] if code & 4 else [du, dv], 1)

            pick = back(torch.log_softmax(m["pick"].reshape(n, h * w), 1).reshape(n, 1, h, w))
            place = offsets_back(m["place"])
            one = {"pick": pick[:, 0], "place": place, "grasp": back(m["grasp"]), "stop": m["stop"]}
            if "gain" in m:
                one["gain"] = back(m["gain"][:, None])[:, 0]
            if "home" in m:
                one["home"] = offsets_back(m["home"])
            total = one if total is None else {k: total[k] + one[k] for k in one}
        return {k: v / 8 for k, v in total.items()}


def pick_cell(p: np.ndarray, gain: np.ndarray | None, w: int, peaks: int) -> int:
    """Rust's ``pick_cell``: the likeliest cell, or with a gain map and ``peaks`` > 1, of the
    ``peaks`` likeliest local maxima of the pick map the one with the highest gain."""
    # Rust's max_by keeps the last of equal maxima.
    best = len(p) - 1 - int(np.argmax(p[::-1]))
    if gain is None or peaks <= 1:
        return best
    h = len(p) // w

    def local_max(c: int) -> bool:
        i, j = c % w, c // w
        return all(
            p[o] < p[c] or (p[o] == p[c] and o <= c)
            for o in (y * w + x for y in range(max(j - 1, 0), min(j + 2, h)) for x in range(max(i - 1, 0), min(i + 2, w)))
        )

    maxima = sorted((c for c in range(len(p)) if local_max(c)), key=lambda c: (-p[c], -c))[:peaks]
    chosen = maxima[0]
    for c in maxima[1:]:
        if gain[c] > gain[chosen]:
            chosen = c
    return chosen


def decode_policy(maps: dict[str, torch.Tensor], peaks: int = 1) -> list[dict]:
    """Each image's decision from its maps: the best cell (``pick_cell``) refined by its 3x3
    soft-argmax."""
    out = []
    pick, place, grasp, stop = (maps[k].detach().cpu().numpy() for k in ("pick", "place", "grasp", "stop"))
    gain = maps["gain"].detach().cpu().numpy() if "gain" in maps else None
    home = maps["home"].detach().cpu().numpy() if "home" in maps else None
    n, h, w = pick.shape
    for b in range(n):
        p = pick[b].reshape(-1)
        best = pick_cell(p, None if gain is None else gain[b].reshape(-1), w, peaks)
        bi, bj = best % w, best // w
        su = sv = sp = 0.0
        for j in range(max(bj - 1, 0), min(bj + 2, h)):
            for i in range(max(bi - 1, 0), min(bi + 2, w)):
                e = float(np.exp(np.float32(p[j * w + i] - p[best])))
                su, sv, sp = su + e * (i + 0.5), sv + e * (j + 0.5), sp + e
        u, v = su / sp / w, sv / sp / h
        du, dv = float(place[b, 0].reshape(-1)[best]), float(place[b, 1].reshape(-1)[best])
        g = grasp[b].reshape(grasp.shape[1], -1)[:, best]
        k = len(g) - 1 - int(np.argmax(g[::-1]))
        out.append({
            "motion": [u, v, u + du, v + dv],
            "grasp": k,
            "stop_p": float(1 / (1 + np.exp(-stop[b]))),
            "gain": None if gain is None else float(gain[b].reshape(-1)[best]),
            "home": None if home is None else [float(home[b, 0].reshape(-1)[best]), float(home[b, 1].reshape(-1)[best])],
        })
    return out


class Model(nn.Module):
    """A loaded network with its model card: ``forward`` is the network's, ``decide`` `predict`'s."""

    def __init__(self, net: nn.Module, card: dict) -> None:
        super().__init__()
        self.net = net
        self.card = card

    def forward(self, x: torch.Tensor):
        return self.net(x)

    @torch.no_grad()
    def decide(self, x: torch.Tensor) -> list[dict]:
        """Per image: ``motion`` (grab u, v, drop u, v over the side, the card's offset added),
        ``lift_m`` and ``stop`` (a policy's; a press and no stop otherwise), ``stop_p`` and ``gain``
        (the coverage a policy with a gain map expects its drag to gain; None otherwise)."""
        side = int(self.card["input"])
        channels = 4 if self.card.get("inputs") == "rgb+depth" else 3
        if x.shape[1] != channels:
            raise ValueError(
                f"the model sees {self.card.get('inputs', 'rgb')} ({channels} channels), not {x.shape[1]}: "
                "images_tensor(rgb, depth) gives it depth"
            )
        if tuple(x.shape[-2:]) != (side, side):
            # `predict` resamples a policy's images to its side first (byte block means); give
            # them at that side here.
            raise ValueError(f"the model takes {side}x{side} images, not {tuple(x.shape[-2:])}")
        if self.card["model"] == "policy":
            learned = self.card.get("gain_learned", False)
            raw = decode_policy(self.net.maps_symmetric(x), self.card.get("gain_peaks", 1) if learned else 1)
            if not learned:
                # A gain map that learned from no rollout's drags is not used (as in Rust).
                raw = [{**r, "gain": None} for r in raw]
            reach = self.card.get("home_reach")
            if reach is not None:
                # Dropped at `home_reach` times the way home from the grab (PolicyDecision::dropping_home).
                raw = [
                    r if r["home"] is None else {**r, "motion": [r["motion"][0], r["motion"][1],
                        np.float32(r["motion"][0]) + np.float32(reach) * np.float32(r["home"][0]),
                        np.float32(r["motion"][1]) + np.float32(reach) * np.float32(r["home"][1])]}
                    for r in raw
                ]
        else:
            raw = [{"motion": m, "grasp": 0, "stop_p": 0.0, "gain": None} for m in self.net(x).tolist()]
        o = self.card.get("target_offset", [0.0] * 4)
        return [
            {
                "motion": [m + d for m, d in zip(r["motion"], o)],
                "lift_m": SUPERVISOR_LIFTS[min(r["grasp"], len(SUPERVISOR_LIFTS) - 1)],
                "stop": r["stop_p"] > STOP_THRESHOLD
                or (r["gain"] is not None and r["gain"] < self.card.get("gain_stop_below", GAIN_STOP_BELOW)),
                "stop_p": r["stop_p"],
                "gain": r["gain"],
            }
            for r in raw
        ]


def read_safetensors(path: str | Path) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """The tensors (float32 numpy arrays) and metadata of a safetensors file."""
    data = Path(path).read_bytes()
    if len(data) < 8:
        raise ValueError(f"{path}: not a safetensors file")
    (n,) = struct.unpack("<Q", data[:8])
    header = json.loads(data[8 : 8 + n])
    meta = header.pop("__metadata__", {}) or {}
    tensors = {}
    for name, t in header.items():
        if t["dtype"] != "F32":
            raise ValueError(f"{path}: tensor {name} is {t['dtype']}, not F32")
        a, b = t["data_offsets"]
        tensors[name] = np.frombuffer(data[8 + n + a : 8 + n + b], dtype="<f4").reshape(t["shape"]).copy()
    return tensors, meta


def load_model(path: str | Path) -> Model:
    """The network `cloth-gpu export` wrote to ``path``, in eval mode (batch norms use their
    running statistics)."""
    tensors, meta = read_safetensors(path)
    if CARD_KEY not in meta:
        raise ValueError(f"{path}: no {CARD_KEY} in its metadata: not written by `cloth-gpu export`")
    card = json.loads(meta[CARD_KEY])
    kind = card["model"]
    if kind == "paper":
        net: nn.Module = PaperCnn()
    elif kind == "keypoint":
        net = KeypointNet()
    elif kind == "policy":
        net = PolicyNet(
            4 if card.get("inputs") == "rgb+depth" else 3,
            gain="gain.weight" in tensors,
            home="home.weight" in tensors,
            width=int(card.get("width", KEYPOINT_WIDTH)),
        )
    else:
        raise ValueError(f"{path}: unknown model {kind!r}")
    state = {k: torch.from_numpy(v) for k, v in tensors.items()}
    for name, buf in net.state_dict().items():
        # Burn keeps no batch counter; PyTorch's only matters in training with momentum=None.
        if name.endswith("num_batches_tracked"):
            state[name] = buf
    net.load_state_dict(state, strict=True)
    model = Model(net, card)
    model.eval()
    return model


def images_tensor(images: np.ndarray, depth: np.ndarray | None = None) -> torch.Tensor:
    """HWC uint8 images (n, H, W, 3) as the networks take them: [n, 3, H, W] in 0..1. With
    ``depth`` (n, H, W) float32 metres (``Dataset.read(i, "depth")``, the env's depth), a fourth
    channel for a policy on rgb+depth: each pixel's height above the farthest point in its image,
    in 0.2 mm steps, as ``cloth-gpu predict --depth`` computes it."""
    x = np.ascontiguousarray(images)
    if depth is not None:
        if depth.shape != x.shape[:3]:
            raise ValueError(f"depth of shape {depth.shape} for images of shape {x.shape}")
        h = np.stack([_native.height_channel(np.ascontiguousarray(d, dtype=np.float32)) for d in depth])
        x = np.concatenate([x, h[..., None]], axis=3)
    # Multiplied by the f32 of 1/255, as the Rust side does: the same bits.
    return torch.from_numpy(x).permute(0, 3, 1, 2).float() * (1.0 / 255.0)
