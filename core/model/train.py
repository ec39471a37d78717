"""Training the autoencoder: ``grass train ae``.

One checkpoint dict per epoch, ``{"format", "format_version", "epoch", "model", "optimizer",
"scheduler", "config", "rng", "history", "best", "split", "shape_extent"}``, written to a
temporary file and renamed (``last.pt``; ``best.pt`` when the validation loss improves), with the
config also saved as ``config.json``. Resuming restores the model, optimizer, RNG state and
history, so a resumed run continues exactly as an uninterrupted one.
Under ``torchrun`` training is data-parallel (DistributedDataParallel, gloo on CPU); rank 0
writes checkpoints and logs.
"""
from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import torch

from ..atomic import atomic_path, atomic_write_text
from ..dataset import DataSet
from ..errors import GrassError, GrassWriteError
from .augment import augment_batch
from .config import TrainConfig
from .grassae import GrassAE
from .plan import TreePlan, collate, plan_tree

CHECKPOINT_FORMAT = "grass-studio-ae"
#: The layout of the checkpoint dict this version writes; a checkpoint without ``format_version``
#: (all written before it was recorded, the shipped ``assets/ae.pt`` among them) is version 1.
CHECKPOINT_VERSION = 1


class CheckpointError(GrassError):
    """A checkpoint is missing, corrupt or does not match the model."""


def save_checkpoint(path: str | Path, state: dict) -> None:
    """Write a checkpoint atomically (temp file, then rename); GrassWriteError when it cannot be
    written (torch reports a full disk as a RuntimeError, not an OSError)."""
    with atomic_path(path) as tmp:
        try:
            torch.save(state, tmp)
        except RuntimeError as e:
            raise GrassWriteError(f"{path}: the checkpoint could not be written (the disk may be full: "
                                  f"{str(e).splitlines()[0][:120]})") from None


def load_checkpoint(path: str | Path) -> dict:
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: checkpoint not found")
    import pickle
    import zipfile

    if not zipfile.is_zipfile(path):
        raise CheckpointError(f"{path}: not a GRASS Studio checkpoint (not a PyTorch zip archive: damaged, cut "
                              "short, or another kind of file)")
    try:
        with zipfile.ZipFile(path) as z:
            names = z.namelist()
    except (OSError, zipfile.BadZipFile):
        names = []
    if names and all(n.endswith(".npy") for n in names):  # numpy's .npz: a data set or a node prior
        kind = ("a node prior (pass it as --prior)" if "codes.npy" in names and "meta.npy" in names
                else "a data set (pass it as --data)" if "parts.npy" in names else "a numpy .npz archive")
        raise CheckpointError(f"{path}: not a checkpoint: this is {kind}; name a .pt checkpoint (grass train ae writes "
                              "RUN/last.pt)")
    try:
        # tensors and plain containers only: a checkpoint from elsewhere cannot run code on load
        state = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:  # torch's message suggests loading it unsafely: never
        if "Unsupported global" in str(e):
            raise CheckpointError(f"{path}: not a GRASS Studio checkpoint: it holds Python objects besides tensors "
                                  "and plain values (refused: loading them could run code)") from None
        raise CheckpointError(f"{path}: damaged checkpoint (its contents cannot be read back)") from None
    except Exception as e:
        raise CheckpointError(f"{path}: not a readable checkpoint ({type(e).__name__}: {e})") from None
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT or "model" not in state:
        raise CheckpointError(f"{path}: not a GRASS Studio autoencoder checkpoint")
    version = state.get("format_version", 1)
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise CheckpointError(f"{path}: damaged checkpoint (format version {version!r})")
    if version > CHECKPOINT_VERSION:
        raise CheckpointError(f"{path}: written by a newer GRASS Studio (checkpoint format {version}; this version "
                              f"reads up to {CHECKPOINT_VERSION}): update GRASS Studio to use it")
    return state


_MODEL_FLAGS = {"feature_size": "--feature-size", "hidden_size": "--hidden-size"}


def _config_difference(saved, asked) -> str:
    """What differs between a checkpoint's model config and the one asked for, as the options
    that would match it (``--feature-size 8``) where there are such options."""
    from dataclasses import fields

    parts, flags = [], []
    for f in fields(saved):
        a, b = getattr(saved, f.name), getattr(asked, f.name)
        if a != b:
            parts.append(f"{f.name} {a}, not {b}")
            if f.name in _MODEL_FLAGS:
                flags.append(f"{_MODEL_FLAGS[f.name]} {a}")
    text = "; ".join(parts)
    return text + (f": pass {' '.join(flags)} to match it" if flags else "")


def load_model(path: str | Path) -> tuple[GrassAE, TrainConfig]:
    """The model stored in a checkpoint, in eval mode; CheckpointError on any mismatch."""
    state = load_checkpoint(path)
    try:
        cfg = TrainConfig.from_dict(json.loads(state["config"]))
        m = cfg.model
        limits = (("max_depth", m.max_depth, 2, 1000), ("max_nodes", m.max_nodes, 1, 100_000),
                  ("feature_size", m.feature_size, 1, 100_000), ("hidden_size", m.hidden_size, 1, 100_000),
                  ("sampler", m.sampler, 0, m.feature_size if isinstance(m.feature_size, int) else 0))
        bad = [f"{k} {v!r}" for k, v, lo, hi in limits if not isinstance(v, int) or not lo <= v <= hi]
        if bad:
            raise CheckpointError(f"{path}: damaged checkpoint: its model config has {', '.join(bad)}")
        loss = cfg.loss
        weights = {k: v for k, v in vars(loss).items() if isinstance(v, (int, float)) and not isinstance(v, bool)}
        odd = [f"{k} {v!r}" for k, v in weights.items() if not (np.isfinite(v) and v >= 0)]
        if odd:
            raise CheckpointError(f"{path}: damaged checkpoint: its loss weights have {', '.join(odd)}")
        model = GrassAE(cfg.model)
        weights_in = state["model"]
        if not isinstance(weights_in, dict):
            raise CheckpointError(f"{path}: damaged checkpoint: its weights are not a table of tensors")
        mine = model.state_dict()
        missing = sorted(set(mine) - set(weights_in))
        extra = sorted(set(weights_in) - set(mine))
        wrong = [k for k in mine if k in weights_in and hasattr(weights_in[k], "shape")
                 and tuple(weights_in[k].shape) != tuple(mine[k].shape)]
        if missing or extra or wrong:  # one line, not torch's list of every tensor
            why = (f"{wrong[0]} is {tuple(weights_in[wrong[0]].shape)} where the config "
                   f"(feature size {m.feature_size}, hidden size {m.hidden_size}) makes it {tuple(mine[wrong[0]].shape)}"
                   if wrong else f"{len(missing)} tensors missing, {len(extra)} unknown ("
                                 f"{(missing or extra)[0]})")
            raise CheckpointError(f"{path}: checkpoint's weights do not match its own config: {why}"
                                  f"{f' (and {len(wrong) - 1} more)' if len(wrong) > 1 else ''}")
        model.load_state_dict(weights_in)
        model.score_box_frame = float(cfg.loss.box_frame)
        extent = state.get("shape_extent")
        if extent is not None:
            if not isinstance(extent, float) or not np.isfinite(extent) or extent <= 0:
                raise CheckpointError(f"{path}: damaged checkpoint: shape extent {extent!r}")
            model.shape_extent = extent
    except CheckpointError:
        raise
    except (ValueError, TypeError, KeyError, RuntimeError) as e:
        raise CheckpointError(f"{path}: checkpoint does not match this model ({e})") from None
    broken = [k for k, v in model.state_dict().items() if v.is_floating_point() and not torch.isfinite(v).all()]
    if broken:
        raise CheckpointError(f"{path}: damaged checkpoint: {', '.join(broken[:3])}"
                              f"{' …' if len(broken) > 3 else ''} hold NaN or infinite weights")
    model.eval()
    return model, cfg


def _resume_changes(saved: TrainConfig, cfg: TrainConfig, saved_split, splits: list[dict]) -> list[str]:
    """The settings a resumed run would change (all but the epoch count), by name. ``splits``: the
    split records the resumed run may match (one per record layout this version has written)."""
    a, b = asdict(saved), asdict(cfg)
    out = [k for k in sorted(set(a) | set(b)) if k != "epochs" and a.get(k) != b.get(k)]
    keys = ("train", "validation", "extra_train", "extra")
    if isinstance(saved_split, dict) and "data" in saved_split and not any(saved_split["data"] == s.get("data")
                                                                           for s in splits):
        out.append(f"the data set (the run trained on {saved_split['data']})")
    if isinstance(saved_split, dict) and not any(all(saved_split.get(k) == s.get(k) for k in keys) for s in splits):
        out.append("the training / validation shapes")
    return out


@dataclass
class Split:
    train: list[int]
    validation: list[int]


def split_record(ds: DataSet, split: Split, primary: int | None = None, extra: dict | None = None) -> dict:
    """What a checkpoint records of its run's split: the shape indices and which data set they
    index (name and shape count), so that evaluation can hold out exactly those shapes.
    ``primary``: only ``ds[:primary]`` is the data set named, the rest were added to training from
    another one (``--extra-data``); the record then indexes the named data set alone and counts
    the added shapes apart (``extra_train``; ``extra``: which data set and categories they came
    from), so that the run reads as trained on it."""
    n = len(ds) if primary is None else int(primary)
    rec = {"train": [int(i) for i in split.train if i < n],
           "validation": [int(i) for i in split.validation if i < n],
           "data": {"name": ds.name, "shapes": n}}
    if n < len(ds):
        rec["extra_train"] = sum(1 for i in split.train if i >= n)
        if extra is not None:
            rec["extra"] = dict(extra)
    return rec


def recorded_split(state: dict, ds: DataSet, where: str | Path | None = None) -> Split | None:
    """The split a checkpoint's run used, if ``ds`` is the data set it indexes; else None (no
    record, or the model was trained on another data set). ``where``: the checkpoint's path, for
    the message of a damaged record."""
    at = f"{where}: " if where is not None else ""
    rec = state.get("split")
    if not isinstance(rec, dict) or "train" not in rec or "validation" not in rec:
        return None
    if records_other_data(state, ds):
        return None  # (a record without "data" predates it: trusted as it is)
    try:
        train, val = [int(i) for i in rec["train"]], [int(i) for i in rec["validation"]]
    except (TypeError, ValueError):
        raise CheckpointError(f"{at}damaged checkpoint: its recorded split holds other values than shape indices") from None
    bad = [i for i in train + val if not 0 <= i < len(ds)]
    if bad and not isinstance(rec.get("data"), dict):
        return None  # a record from before splits named their data set: it indexes another one
    if bad:
        raise CheckpointError(f"{at}damaged checkpoint: its recorded split names shape {bad[0]}, but the data set "
                              f"{ds.name or ''} has {len(ds)} shapes")
    return Split(train, val)


def records_other_data(state: dict, ds: DataSet) -> bool:
    """True when a checkpoint records its run's split over a data set other than ``ds`` (another
    name or shape count), so that its shape indices mean nothing in ``ds``."""
    rec = state.get("split")
    data = rec.get("data") if isinstance(rec, dict) else None
    return isinstance(data, dict) and (data.get("shapes") != len(ds) or data.get("name") != ds.name)


def split_shapes(ds: DataSet, fraction: float, seed: int, group: int = 1) -> Split:
    """Shape indices for training and validation; ``group`` keeps runs of ``group`` consecutive
    shapes together (the GRASS release's 20 variants of one chair)."""
    n = len(ds)
    groups = np.arange(n) // max(group, 1)
    ug = np.unique(groups)
    rng = np.random.default_rng([seed, 99])
    n_val = int(round(fraction * len(ug)))
    val_groups = set(rng.permutation(ug)[:n_val].tolist()) if n_val else set()
    val = [i for i in range(n) if groups[i] in val_groups]
    train = [i for i in range(n) if groups[i] not in val_groups]
    return Split(train, val)


def training_extent(ds: DataSet, indices: list[int]) -> float | None:
    """The median longest extent of the shapes' primary hierarchies (None without any): the size
    of what a model trained on them knows, recorded in its checkpoints."""
    from ..structure.adjacency import shape_extent

    sizes = [shape_extent(ds[i].hierarchy.expanded_boxes()) for i in indices if ds[i].hierarchy is not None]
    return float(np.median(sizes)) if sizes else None


def plans_for(ds: DataSet, indices: list[int], subtrees: bool = True) -> list[tuple[int, TreePlan]]:
    out = []
    for i in indices:
        for h in ds[i].hierarchies:
            out.append((i, plan_tree(h, subtrees)))
    if not out:
        raise GrassError("no shapes to train on: every selected shape is held out for validation" if not indices
                         else "no hierarchies to train on: the selected shapes have none")
    return out


def _dist() -> tuple[int, int]:
    if "WORLD_SIZE" in os.environ and int(os.environ["WORLD_SIZE"]) > 1:
        import torch.distributed as dist

        if not dist.is_initialized():
            dist.init_process_group("gloo")
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


def train(ds: DataSet, cfg: TrainConfig, out_dir: str | Path, resume: bool = False,
          split: Split | None = None, log: Callable[[str], None] | None = None,
          progress: bool = True, init: str | Path | None = None, primary: int | None = None,
          extra: dict | None = None) -> dict:
    """Train; returns the final checkpoint state. ``split`` defaults to a validation fraction of
    ``cfg.validation_fraction`` by shape. ``init``: a checkpoint whose model weights (only) start
    a fresh run — pre-training on one data set, fine-tuning on another; ignored when resuming.
    ``primary``: ``ds[primary:]`` are shapes added to training from another data set, ``extra``
    says which (see :func:`split_record`)."""
    out = Path(out_dir)
    rank, world = _dist()
    torch.manual_seed(cfg.seed)
    split = split or split_shapes(ds, cfg.validation_fraction, cfg.seed)
    train_plans = plans_for(ds, split.train)
    extent = training_extent(ds, split.train)
    val_plans = plans_for(ds, split.validation, subtrees=True) if split.validation else []
    model = GrassAE(cfg.model)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    step = cfg.lr_decay_every or max(cfg.epochs // 3, 1)
    sched = torch.optim.lr_scheduler.StepLR(opt, step_size=step, gamma=cfg.lr_decay)
    start, history, best = 0, [], None
    if init is not None and not (resume and (out / "last.pt").is_file()):
        init_model, init_cfg = load_model(init)
        if init_cfg.model.sampler:
            raise CheckpointError(f"{init}: a generator of the adversarial stage (grass train gan), whose latent space "
                                  "it reparametrised: fine-tune the autoencoder it was made from instead (its "
                                  "checkpoint records it as gan.init)")
        if init_cfg.model != cfg.model:
            raise CheckpointError(f"{init}: made with another model config ({_config_difference(init_cfg.model, cfg.model)})")
        model.load_state_dict(init_model.state_dict())
    if resume and (out / "last.pt").is_file():
        last = out / "last.pt"
        state = load_checkpoint(last)
        try:
            saved = TrainConfig.from_dict(json.loads(state["config"]))
        except (ValueError, TypeError, KeyError) as e:
            raise CheckpointError(f"{last}: its run config is not one this version reads ({e}); "
                                  "train into a new folder instead of --resume") from None
        if saved.model != cfg.model:
            raise CheckpointError(f"{last}: the run was made with another model config "
                                  f"({_config_difference(saved.model, cfg.model)})")
        # (runs with added shapes recorded them among the named data set's before `primary` existed)
        changed = _resume_changes(saved, cfg, state.get("split"),
                                  [split_record(ds, split, primary, extra), split_record(ds, split)])
        if changed:
            raise CheckpointError(f"{last}: --resume continues the run as it was started, but {', '.join(changed)} "
                                  "changed; only --epochs may (train into a new folder to change the others)")
        try:
            model.load_state_dict(state["model"])
            opt.load_state_dict(state["optimizer"])
            sched.load_state_dict(state["scheduler"])
            torch.set_rng_state(state["rng"])
            start, history, best = int(state["epoch"]), list(state["history"]), state.get("best")
            if sched.step_size != step:  # more (or fewer) epochs than the run began with: their decay schedule,
                for g, base in zip(opt.param_groups, sched.base_lrs):  # as a fresh run of that count has it now
                    g["lr"] = base * sched.gamma ** (start // step)
                sched._last_lr = [g["lr"] for g in opt.param_groups]
                sched.step_size = step
        except (ValueError, TypeError, KeyError, RuntimeError) as e:
            raise CheckpointError(f"{last}: cannot resume from it ({type(e).__name__}: {e}); it was written by "
                                  "another version or is damaged — train into a new folder instead of --resume") from None
    net = model
    if world > 1:
        from torch.nn.parallel import DistributedDataParallel

        net = DistributedDataParallel(model, find_unused_parameters=True)
    tb = _tensorboard(out) if rank == 0 else None
    state = None
    for epoch in range(start, cfg.epochs):
        t0 = time.perf_counter()
        model.train()
        order = np.random.default_rng([cfg.seed, epoch]).permutation(len(train_plans))
        if cfg.hierarchies_per_shape:
            order = _one_per_shape(order, train_plans, cfg.hierarchies_per_shape, cfg.seed, epoch)
        batches = [order[k:k + cfg.batch_size] for k in range(0, len(order), cfg.batch_size)]
        batches = batches[rank::world]
        aug_rng = np.random.default_rng([cfg.seed, epoch, 2, rank])
        sums: dict[str, float] = {}
        bar = _bar(len(batches), f"epoch {epoch + 1}/{cfg.epochs}", progress and rank == 0)
        for idx in batches:
            b = collate([train_plans[i][1] for i in idx])
            b = augment_batch(b, aug_rng, cfg.augment_scale, cfg.augment_shift, cfg.augment_turns,
                              cfg.augment_tilts)
            losses = net(b, cfg.loss)
            opt.zero_grad(set_to_none=True)
            losses["total"].backward()
            opt.step()
            for k, v in losses.items():
                sums[k] = sums.get(k, 0.0) + float(v.detach())
            if bar is not None:
                bar.set_postfix({k: f"{v:.4f}" for k, v in losses.items() if k != "total"}, refresh=False)
                bar.update(1)
        if bar is not None:
            bar.close()
        sched.step()
        # once per epoch, before anything is saved: a loss that is no number makes the weights none too
        worst = torch.stack([p.detach().abs().max() for p in model.parameters()]).max()
        if not _all_finite(torch.stack([worst, torch.tensor(sums.get("total", 0.0))]), world):
            _diverged(out, epoch, cfg)  # (never saved: the last good checkpoint stays)
        rec = {"epoch": epoch + 1, "seconds": time.perf_counter() - t0}
        rec.update({f"train_{k}": v / max(len(batches), 1) for k, v in sums.items()})
        if val_plans:
            rec["val_total"] = evaluate_loss(model, [p for _, p in val_plans], cfg)
        history.append(rec)
        improved = "val_total" in rec and (best is None or rec["val_total"] < best)
        if improved:
            best = rec["val_total"]
        state = {"format": CHECKPOINT_FORMAT, "format_version": CHECKPOINT_VERSION, "epoch": epoch + 1,
                 "model": model.state_dict(), "optimizer": opt.state_dict(), "scheduler": sched.state_dict(), "config": cfg.to_json(),
                 "rng": torch.get_rng_state(), "history": history, "best": best,
                 "split": split_record(ds, split, primary, extra)}
        if extent is not None:
            state["shape_extent"] = extent
        if rank == 0:
            save_checkpoint(out / "last.pt", state)
            if improved:
                save_checkpoint(out / "best.pt", state)
            atomic_write_text(out / "config.json", cfg.to_json())
            if tb is not None:
                for k, v in rec.items():
                    if k != "epoch":
                        tb.add_scalar(k, v, epoch + 1)
            if log:
                log(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in rec.items()))
    if tb is not None:
        tb.close()
    if state is None:  # nothing left to train: hand back what was there
        state = load_checkpoint(out / "last.pt")
    return state


class TrainingDivergedError(GrassError):
    """The loss or the weights stopped being finite numbers: training is stopped, and the
    checkpoint of the last epoch that ended finite is kept as it was."""


def _all_finite(x: torch.Tensor, world: int) -> bool:
    """``x`` finite on every process (one all-reduce with several, so that all stop together)."""
    bad = torch.tensor(0.0 if bool(torch.isfinite(x).all()) else 1.0)
    if world > 1:
        import torch.distributed as dist

        dist.all_reduce(bad, op=dist.ReduceOp.MAX)
    return bool(bad.item() == 0.0)


def _diverged(out: Path, epoch: int, cfg: TrainConfig):
    kept = (f"{out / 'last.pt'} (epoch {epoch}) is kept as it was" if epoch > 0 and (out / "last.pt").is_file()
            else "no checkpoint was written")
    raise TrainingDivergedError(f"training diverged in epoch {epoch + 1}: the loss and the weights stopped being "
                                f"finite numbers; {kept}. "
                                f"Train again with a lower --lr (now {cfg.lr:g}) into a new folder")


@torch.no_grad()
def evaluate_loss(model: GrassAE, plans: list[TreePlan], cfg: TrainConfig, batch_size: int = 512) -> float:
    model.eval()
    total, n = 0.0, 0
    for k in range(0, len(plans), batch_size):
        chunk = plans[k:k + batch_size]
        total += float(model.loss(collate(chunk), cfg.loss, sample=False)["total"]) * len(chunk)
        n += len(chunk)
    model.train()
    return total / max(n, 1)


def _one_per_shape(order, plans, k, seed, epoch):
    rng = np.random.default_rng([seed, epoch, 1])
    by_shape: dict[int, list[int]] = {}
    for i in order:
        by_shape.setdefault(plans[i][0], []).append(int(i))
    picked = [j for v in by_shape.values() for j in rng.permutation(v)[:k]]
    return np.array(rng.permutation(picked), dtype=np.int64)


def _bar(total, desc, enabled):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, leave=False, unit="batch")


def _tensorboard(out: Path):
    try:
        from torch.utils.tensorboard import SummaryWriter
    except Exception:  # tensorboard is optional
        return None
    return SummaryWriter(str(out / "tb"))
