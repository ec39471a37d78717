"""Training and measuring the part geometry networks (§6) on a data set's part meshes.

Training pairs are the generator leaves of every shape's primary hierarchy: the part mesh the
leaf stands for, voxelized in the leaf box's canonical grid (:mod:`core.partgeom.voxels`), and
the leaf's SARF under the autoencoder (:mod:`core.partgeom.sarf`); a symmetry's other members
are copies of their generator and add nothing. Only shapes that can rebuild their part meshes
(procedural ones) give pairs. The shapes the autoencoder's run held out stay out here too, and
are what the figures are measured on.
"""
from __future__ import annotations

import json
import math
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import torch
import torch.nn.functional as F

from ..dataset import DataSet, Shape
from ..errors import GrassError
from .network import GeometryConfig, PartGeometryNet, encoder_digest, save_geometry
from .sarf import sarf_features
from .voxels import RESOLUTION, voxelize_part


@dataclass
class GeometryTrainConfig:
    epochs: int = 40
    batch_size: int = 64
    lr: float = 1e-3
    map_weight: float = 1.0  # the Euclidean loss of GeoMap beside the sigmoid cross entropy of GeoDec
    # whether the Euclidean loss also moves GeoEnc's codes towards what GeoMap predicts (True: the
    # paper's joint training of shared code neurons) or only GeoMap towards the codes
    joint: bool = True
    # the sigmoid cross entropy of GeoDec's grid decoded from GeoMap's code (the synthesis path,
    # SARF → GeoMap → GeoDec) beside the two losses above; 0: the paper's training, which reaches
    # the synthesis path only through the Euclidean loss on the codes (held-out IoU 0.815 after 40
    # epochs, against 0.834 at 1; see the README)
    synthesis_weight: float = 1.0
    resolution: int = RESOLUTION
    code_size: int = 32
    seed: int = 0
    validation_fraction: float = 0.1  # when the autoencoder's run recorded no split

    def check(self) -> None:
        ok = (isinstance(self.epochs, int) and 1 <= self.epochs <= 100_000
              and isinstance(self.batch_size, int) and 1 <= self.batch_size <= 100_000
              and math.isfinite(self.lr) and 0 < self.lr <= 1 and math.isfinite(self.map_weight)
              and self.map_weight >= 0 and math.isfinite(self.synthesis_weight) and self.synthesis_weight >= 0
              and 0 <= self.validation_fraction < 1)
        if not ok:
            raise GrassError(f"bad part geometry training settings: {asdict(self)} (epochs and batch size ≥ 1, "
                             "0 < learning rate ≤ 1, map and synthesis weights ≥ 0, 0 ≤ validation fraction < 1)")
        GeometryConfig(resolution=self.resolution, code_size=self.code_size).check()  # before any voxelizing


@dataclass
class PartSet:
    """Training pairs: voxels (N, R, R, R) bool, sarf (N, 3n) float32, and per pair the data-set
    index of its shape, its leaf index in the primary hierarchy, its category and label."""

    voxels: np.ndarray
    sarf: np.ndarray
    shape: np.ndarray
    leaf: np.ndarray
    category: list[str] = field(default_factory=list)
    label: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)  # shapes whose meshes could not be rebuilt or voxelized

    def __len__(self) -> int:
        return len(self.shape)

    def subset(self, mask: np.ndarray) -> "PartSet":
        idx = np.nonzero(mask)[0]
        return PartSet(self.voxels[idx], self.sarf[idx], self.shape[idx], self.leaf[idx],
                       [self.category[i] for i in idx], [self.label[i] for i in idx], self.skipped)


def _shape_voxels(args) -> list[tuple[int, np.ndarray]]:
    """(leaf index, grid) for each generator leaf of one shape whose part mesh exists; None when
    the shape's meshes cannot be rebuilt or voxelized (another generator version, a broken part)."""
    shape, resolution = args
    from ..procedural.dataset import shape_meshes

    try:
        meshes = shape_meshes(shape)
        out = []
        for j, leaf in enumerate(shape.hierarchy.leaves()):
            if leaf.part is not None and 0 <= leaf.part < len(meshes):
                out.append((j, voxelize_part(meshes[leaf.part], leaf.box, resolution, seed=j)))
    except GrassError:
        return None
    return out


def build_part_set(ae, ds: DataSet, indices: list[int], resolution: int = RESOLUTION, workers: int = 1,
                   progress: Callable[[int, int], None] | None = None) -> PartSet:
    """The training pairs of the shapes ``indices`` (those with part meshes and a hierarchy);
    GrassError when none of them has part meshes."""
    usable = [i for i in indices if ds[i].hierarchy is not None and ds[i].metadata.get("generator")]
    if not usable:
        raise GrassError("none of the selected shapes has part meshes to learn geometry from (the GRASS release "
                         "stores boxes only): train on the procedural data set, e.g. assets/default_dataset.npz")
    jobs = [(ds[i], resolution) for i in usable]
    grids: list[list[tuple[int, np.ndarray]]] = []
    if workers > 1 and len(jobs) > 8:
        with ProcessPoolExecutor(max_workers=workers) as ex:
            for g in ex.map(_shape_voxels, jobs, chunksize=8):
                grids.append(g)
                if progress:
                    progress(len(grids), len(jobs))
    else:
        for job in jobs:
            grids.append(_shape_voxels(job))
            if progress:
                progress(len(grids), len(jobs))
    with torch.no_grad():
        feats = sarf_features(ae, [ds[i].hierarchy for i in usable])
    vox, sarf, shape_of, leaf_of, cats, labels = [], [], [], [], [], []
    skipped = [ds[i].name for i, g in zip(usable, grids) if g is None]
    for i, g, f in zip(usable, grids, feats):
        if g is None:
            continue
        s: Shape = ds[i]
        leaves = s.hierarchy.leaves()
        for j, grid in g:
            vox.append(grid)
            sarf.append(f[j])
            shape_of.append(i)
            leaf_of.append(j)
            cats.append(s.category or "")
            p = leaves[j].part
            labels.append(s.labels[p] if s.labels and p is not None and p < len(s.labels) else "")
    if not vox:
        raise GrassError("the selected shapes' hierarchies name no parts whose meshes could be voxelized"
                         + (f" ({len(skipped)} shapes' meshes could not be rebuilt, e.g. {skipped[0]}: regenerate "
                            "the data set with this GRASS Studio)" if skipped else ""))
    return PartSet(np.stack(vox), np.stack(sarf).astype(np.float32), np.array(shape_of), np.array(leaf_of),
                   cats, labels, skipped)


def iou(pred: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """(N,) intersection over union of (N, R, R, R) bool grids (1 where both are empty)."""
    p = pred.reshape(len(pred), -1)
    t = truth.reshape(len(truth), -1)
    inter = (p & t).sum(1)
    union = (p | t).sum(1)
    return np.where(union > 0, inter / np.maximum(union, 1), 1.0)


@torch.no_grad()
def predict(net: PartGeometryNet, sarf: np.ndarray | None = None, voxels: np.ndarray | None = None,
            batch: int = 128) -> np.ndarray:
    """Occupancy probabilities (N, R, R, R): from SARF through GeoMap and GeoDec (synthesis), or,
    given ``voxels``, through GeoEnc and GeoDec (the part autoencoder)."""
    net.eval()
    src = sarf if voxels is None else voxels
    out = []
    for k in range(0, len(src), batch):
        x = torch.from_numpy(np.ascontiguousarray(src[k:k + batch]))
        code = net.map(x.float()) if voxels is None else net.encode(x)
        out.append(torch.sigmoid(net.decode(code)).numpy())
    r = net.config.resolution
    return np.concatenate(out) if out else np.zeros((0, r, r, r), np.float32)


def evaluate_parts(net: PartGeometryNet, test: PartSet, train: PartSet | None = None) -> dict:
    """Mean IoU on ``test`` of the synthesised grids (SARF → GeoMap → GeoDec, what sampling uses), of
    the part autoencoder's reconstructions (GeoEnc → GeoDec), of two baselines — the whole box
    filled, and the training part whose SARF is nearest (a lookup instead of the learned map) —
    and per category of the synthesised grids and the whole box."""
    synth = predict(net, sarf=test.sarf) >= 0.5
    recon = predict(net, voxels=test.voxels) >= 0.5
    res = {"parts": len(test), "iou_synthesized": float(iou(synth, test.voxels).mean()),
           "iou_autoencoded": float(iou(recon, test.voxels).mean()),
           "iou_full_box": float(iou(np.ones_like(test.voxels), test.voxels).mean())}
    if train is not None and len(train):
        from sklearn.neighbors import NearestNeighbors

        nearest = NearestNeighbors(n_neighbors=1).fit(train.sarf).kneighbors(test.sarf, return_distance=False)[:, 0]
        res["iou_nearest_training_part"] = float(iou(train.voxels[nearest], test.voxels).mean())
    s_iou = iou(synth, test.voxels)
    b_iou = iou(np.ones_like(test.voxels), test.voxels)
    cats = np.array(test.category)
    res["per_category"] = {c: {"parts": int((cats == c).sum()), "iou_synthesized": float(s_iou[cats == c].mean()),
                               "iou_full_box": float(b_iou[cats == c].mean())} for c in sorted(set(test.category))}
    return res


def held_out_split(ae_state: dict | None, ae_path, ds: DataSet, fraction: float = 0.1,
                   seed: int = 0) -> tuple[list[int], list[int]]:
    """(training, held-out) shape indices: the autoencoder run's own split of ``ds`` when it
    recorded one, so that the shapes it never saw are the ones measured on; else ``fraction`` of
    the shapes drawn with ``seed``."""
    from ..model.train import recorded_split, split_shapes

    rec = recorded_split(ae_state, ds, ae_path) if ae_state is not None else None
    if rec is not None and rec.validation:
        held = set(rec.validation)
        return [i for i in range(len(ds)) if i not in held], sorted(held)
    s = split_shapes(ds, fraction, seed)
    return s.train, s.validation


def train_geometry(ae_path: str | Path, ds: DataSet, cfg: GeometryTrainConfig, out: str | Path,
                   workers: int = 1, log: Callable[[str], None] | None = None, progress: bool = False) -> dict:
    """Train the part geometry networks for the autoencoder ``ae_path`` on ``ds``'s part meshes;
    writes ``out`` (a checkpoint, atomically, after every epoch) and returns its figures."""
    from ..model.train import load_checkpoint, load_model, TrainingDivergedError

    cfg.check()
    log = log or (lambda m: None)
    ae, _ = load_model(ae_path)
    ae_state = load_checkpoint(ae_path)
    train_idx, val_idx = held_out_split(ae_state, ae_path, ds, cfg.validation_fraction, cfg.seed)
    t0 = time.perf_counter()
    bar = _bar(len(train_idx) + len(val_idx), "voxelizing parts", progress)
    done = [0]

    def tick(k, n):
        bar.update(k - done[0]) if bar else None
        done[0] = k
    parts = build_part_set(ae, ds, train_idx + val_idx, cfg.resolution, workers, progress=tick)
    if bar:
        bar.close()
    is_val = np.isin(parts.shape, val_idx)
    train, val = parts.subset(~is_val), parts.subset(is_val)
    if not len(train):
        raise GrassError("no training parts left: every shape with part meshes is held out")
    log(f"{len(train)} training parts, {len(val)} held-out parts ({time.perf_counter() - t0:.0f} s to voxelize)"
        + (f"; {len(parts.skipped)} shapes left out, their meshes could not be rebuilt (e.g. {parts.skipped[0]})"
           if parts.skipped else ""))
    torch.manual_seed(cfg.seed)
    net = PartGeometryNet(GeometryConfig(resolution=cfg.resolution, code_size=cfg.code_size, sarf_size=3 * ae.n))
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, cfg.epochs)
    rng = np.random.default_rng(cfg.seed)
    digest = encoder_digest(ae)
    history = []

    def record(**more) -> dict:
        return {"history": history, "train_config": json.dumps(asdict(cfg)), "ae_path": Path(ae_path).name,
                "data": ds.name, "held_out": list(map(int, val_idx)), **more}
    vox_t = torch.from_numpy(train.voxels)
    sarf_t = torch.from_numpy(train.sarf)
    for epoch in range(cfg.epochs):
        net.train()
        order = rng.permutation(len(train))
        sums = np.zeros(3)
        steps = range(0, len(order), cfg.batch_size)
        ebar = _bar(len(steps), f"epoch {epoch + 1}/{cfg.epochs}", progress)
        for k in steps:
            idx = torch.from_numpy(order[k:k + cfg.batch_size])
            v = vox_t[idx].float()
            code = net.encode(v)
            rec = F.binary_cross_entropy_with_logits(net.decode(code), v)
            guess = net.map(sarf_t[idx])
            mapped = F.mse_loss(guess, code if cfg.joint else code.detach())
            loss = rec + cfg.map_weight * mapped
            synth = F.binary_cross_entropy_with_logits(net.decode(guess), v) if cfg.synthesis_weight > 0 else None
            if synth is not None:
                loss = loss + cfg.synthesis_weight * synth
            if not torch.isfinite(loss):
                raise TrainingDivergedError(f"part geometry training diverged in epoch {epoch + 1} (loss {loss.item()}): "
                                            "try a lower --lr")
            opt.zero_grad()
            loss.backward()
            opt.step()
            sums += [rec.item() * len(idx), mapped.item() * len(idx), 0.0 if synth is None else synth.item() * len(idx)]
            if ebar:
                ebar.update(1)
        if ebar:
            ebar.close()
        sched.step()
        row = {"epoch": epoch + 1, "recon": float(sums[0] / len(train)), "map": float(sums[1] / len(train))}
        if cfg.synthesis_weight > 0:
            row["synthesis"] = float(sums[2] / len(train))
        if len(val):
            row["val_iou_synthesized"] = float(iou(predict(net, sarf=val.sarf) >= 0.5, val.voxels).mean())
        history.append(row)
        log(json.dumps(row))
        save_geometry(out, net, digest, record())
    figures = evaluate_parts(net, val, train) if len(val) else {}
    save_geometry(out, net, digest, record(figures=json.dumps(figures)))
    return {"training_parts": len(train), "held_out_parts": len(val), "seconds": time.perf_counter() - t0,
            **figures}


def _bar(total: int, desc: str, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, leave=False, file=None)


def default_workers() -> int:
    return min(os.cpu_count() or 1, 4)
