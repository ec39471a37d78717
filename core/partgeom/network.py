"""The part geometry networks of §6 and their checkpoint.

* ``enc`` (the paper's GeoEnc): a 3-D convolutional encoder, voxel grid (R³) → part code (32-D);
* ``dec`` (GeoDec): its transposed mirror, part code → R³ occupancy logits (sigmoid cross
  entropy against the grid);
* ``map`` (GeoMap): an MLP, SARF (3n: the autoencoder's codes of the part's leaf, its parent and
  the root, :mod:`core.partgeom.sarf`) → part code (Euclidean loss against ``enc``'s code).

Trained jointly (both losses, one optimiser); synthesis chains ``map`` and ``dec``. The encoder
and decoder follow the shape of Girdhar et al.'s TL-embedding autoencoder (strided 4³
convolutions halving the grid, a linear bottleneck), smaller, so that it trains on CPUs.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np
import torch
from torch import nn

from ..errors import GrassError

CHECKPOINT_FORMAT = "grass-studio-geometry"
CHECKPOINT_VERSION = 1
MAX_WEIGHTS = 50_000_000  # the shipped networks have 0.7 million


class GeometryModelError(GrassError):
    """A part geometry checkpoint is missing, damaged, or made for another autoencoder."""


@dataclass
class GeometryConfig:
    resolution: int = 32  # R: the grid of one part (a multiple of 8)
    code_size: int = 32  # the part code (the paper's 32-D)
    channels: tuple[int, int, int] = (16, 32, 64)  # of the three strided convolutions
    sarf_size: int = 240  # 3 × the autoencoder's feature size
    hidden_size: int = 256  # of the mapping MLP

    def check(self) -> None:
        r, c = self.resolution, self.channels
        if not isinstance(r, int) or r < 8 or r % 8 or r > 128:
            raise GeometryModelError(f"the grid resolution must be a multiple of 8 from 8 to 128, got {r!r}")
        sizes = (("code size", self.code_size), ("SARF size", self.sarf_size), ("hidden size", self.hidden_size))
        for what, v in sizes + tuple((f"channel count {i + 1}", x) for i, x in enumerate(c)):
            if not isinstance(v, int) or isinstance(v, bool) or not 1 <= v <= 100_000:
                raise GeometryModelError(f"the {what} must be a whole number from 1 to 100000, got {v!r}")
        if len(c) != 3:
            raise GeometryModelError(f"three channel counts expected, got {len(c)}")
        flat = c[2] * (r // 8) ** 3
        weights = (2 * flat * self.code_size + 64 * (c[0] + c[0] * c[1] + c[1] * c[2]) * 2
                   + self.sarf_size * self.hidden_size + self.hidden_size ** 2 + self.hidden_size * self.code_size)
        if weights > MAX_WEIGHTS:  # before allocating: a damaged config must not ask for gigabytes
            raise GeometryModelError(f"these sizes make {weights:,} weights, more than the {MAX_WEIGHTS:,} allowed")

    def to_json(self) -> str:
        return json.dumps(asdict(self))

    @classmethod
    def from_json(cls, text: str) -> "GeometryConfig":
        d = json.loads(text)
        if not isinstance(d, dict):
            raise GeometryModelError(f"the part geometry config must be a JSON object, got {type(d).__name__}")
        known = {f.name for f in fields(cls)}
        cfg = cls(**{k: v for k, v in d.items() if k in known})
        cfg.channels = tuple(cfg.channels)
        return cfg


class PartGeometryNet(nn.Module):
    def __init__(self, config: GeometryConfig | None = None):
        super().__init__()
        self.config = c = config or GeometryConfig()
        c.check()
        c1, c2, c3 = c.channels
        self._low = c.resolution // 8
        flat = c3 * self._low ** 3
        self.enc = nn.Sequential(
            nn.Conv3d(1, c1, 4, 2, 1), nn.LeakyReLU(0.2),
            nn.Conv3d(c1, c2, 4, 2, 1), nn.BatchNorm3d(c2), nn.LeakyReLU(0.2),
            nn.Conv3d(c2, c3, 4, 2, 1), nn.BatchNorm3d(c3), nn.LeakyReLU(0.2),
            nn.Flatten(), nn.Linear(flat, c.code_size))
        self.dec_fc = nn.Sequential(nn.Linear(c.code_size, flat), nn.ReLU())
        self.dec = nn.Sequential(
            nn.ConvTranspose3d(c3, c2, 4, 2, 1), nn.BatchNorm3d(c2), nn.ReLU(),
            nn.ConvTranspose3d(c2, c1, 4, 2, 1), nn.BatchNorm3d(c1), nn.ReLU(),
            nn.ConvTranspose3d(c1, 1, 4, 2, 1))
        self.map = nn.Sequential(
            nn.Linear(c.sarf_size, c.hidden_size), nn.ReLU(),
            nn.Linear(c.hidden_size, c.hidden_size), nn.ReLU(),
            nn.Linear(c.hidden_size, c.code_size))

    def encode(self, voxels: torch.Tensor) -> torch.Tensor:
        """(B, R, R, R) occupancy (0/1) → (B, code) part codes."""
        return self.enc(voxels[:, None].float())

    def decode(self, codes: torch.Tensor) -> torch.Tensor:
        """(B, code) → (B, R, R, R) occupancy logits."""
        c = self.config
        x = self.dec_fc(codes).view(len(codes), c.channels[2], self._low, self._low, self._low)
        return self.dec(x)[:, 0]


def encoder_digest(ae) -> str:
    """A digest of the autoencoder's encoder weights (box_enc, adj_enc, sym_enc): the SARF a part
    geometry model was trained on are these networks' codes, and another encoder's mean nothing
    to it. A generator tuned from the autoencoder (the adversarial stage) tunes them too."""
    h = hashlib.sha256()
    state = ae.state_dict()
    for k in sorted(state):
        if k.split(".")[0] in ("box_enc", "adj_enc", "sym_enc"):
            h.update(k.encode())
            h.update(state[k].detach().cpu().numpy().astype(np.float32).tobytes())
    return h.hexdigest()[:16]


def geometry_path(model_path: str | Path) -> Path:
    """Where a checkpoint's part geometry networks live: beside it, ``X.pt`` → ``X.geometry.pt``
    (``grass train geometry`` writes there by default, and the app looks there)."""
    p = Path(model_path)
    return p.with_name(p.stem + ".geometry.pt")


def save_geometry(path: str | Path, net: PartGeometryNet, ae_digest: str, extra: dict | None = None) -> None:
    from ..model.train import save_checkpoint

    state = {"format": CHECKPOINT_FORMAT, "format_version": CHECKPOINT_VERSION, "config": net.config.to_json(),
             "model": net.state_dict(), "encoder_digest": ae_digest}
    state.update(extra or {})
    save_checkpoint(path, state)


def load_geometry(path: str | Path) -> tuple[PartGeometryNet, dict]:
    """The part geometry networks of a checkpoint (eval mode) and the checkpoint's other entries;
    GeometryModelError when it is missing, damaged or not a part geometry checkpoint."""
    import pickle
    import zipfile

    path = Path(path)
    if not path.is_file():
        raise GeometryModelError(f"{path}: part geometry checkpoint not found (train one for a model with: grass "
                                 "train geometry --model CKPT, which writes it beside the checkpoint)")
    if not zipfile.is_zipfile(path):
        raise GeometryModelError(f"{path}: not a part geometry checkpoint (not a PyTorch zip archive)")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError, ValueError) as e:
        raise GeometryModelError(f"{path}: damaged part geometry checkpoint ({type(e).__name__})") from None
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
        what = "an autoencoder checkpoint" if isinstance(state, dict) and state.get("format") == "grass-studio-ae" \
            else "not a part geometry checkpoint"
        raise GeometryModelError(f"{path}: {what}; part geometry needs a checkpoint of grass train geometry")
    version = state.get("format_version")
    if not isinstance(version, int) or version < 1:
        raise GeometryModelError(f"{path}: damaged part geometry checkpoint (format version {version!r})")
    if version > CHECKPOINT_VERSION:
        raise GeometryModelError(f"{path}: written by a newer GRASS Studio (format {version}): update to use it")
    try:
        net = PartGeometryNet(GeometryConfig.from_json(state["config"]))
        net.load_state_dict(state["model"])
    except GeometryModelError as e:
        raise GeometryModelError(f"{path}: damaged part geometry checkpoint: {e}") from None
    except (KeyError, TypeError, ValueError, RuntimeError, json.JSONDecodeError) as e:
        raise GeometryModelError(f"{path}: damaged part geometry checkpoint ({type(e).__name__}: "
                                 f"{str(e).splitlines()[0][:120]})") from None
    if not all(bool(torch.isfinite(v).all()) for v in net.state_dict().values() if v.is_floating_point()):
        raise GeometryModelError(f"{path}: damaged part geometry checkpoint: it holds NaN or infinite weights")
    if not isinstance(state.get("encoder_digest"), str):
        raise GeometryModelError(f"{path}: damaged part geometry checkpoint: no encoder digest")
    net.eval()
    return net, {k: v for k, v in state.items() if k not in ("model",)}


def check_pair(net: PartGeometryNet, meta: dict, ae, where: str = "") -> None:
    """GeometryModelError unless ``net`` was trained on the SARF of this autoencoder."""
    n3 = 3 * ae.n
    if net.config.sarf_size != n3:
        raise GeometryModelError(f"{where}the part geometry model reads {net.config.sarf_size}-D features, this "
                                 f"autoencoder makes {n3}-D ones (feature size {ae.n}): train one for it with "
                                 "grass train geometry --model CKPT")
    if meta.get("encoder_digest") != encoder_digest(ae):
        raise GeometryModelError(f"{where}the part geometry model was trained on another autoencoder's codes "
                                 "(its encoder differs): train one for this checkpoint with grass train geometry "
                                 "--model CKPT")
