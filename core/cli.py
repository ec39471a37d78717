"""The ``grass`` command line."""
from __future__ import annotations

import argparse
import json
import sys

from .errors import GrassError


def _cmd_info(args: argparse.Namespace) -> int:
    from .formats import load_dataset
    from .stats import dataset_info, format_info

    info = dataset_info(load_dataset(args.path))
    if args.json:
        json.dump(info, sys.stdout)
        sys.stdout.write("\n")
    else:
        print(format_info(info))
    return 0


def _parse_counts(text: str | None):
    if text is None:
        return None
    try:
        if "=" in text:
            return {k.strip(): int(v) for k, v in (kv.split("=") for kv in text.split(","))}
        return int(text)
    except ValueError:
        raise GrassError(f"--per-category takes a number or category=number pairs, got {text!r}") from None


def _cmd_dataset_make(args: argparse.Namespace) -> int:
    import time
    from pathlib import Path

    from tqdm import tqdm

    from .formats import save_dataset
    from .procedural.dataset import make_dataset

    cats = [c.strip() for c in args.categories.split(",")] if args.categories else None
    if cats is not None and not all(cats):
        raise GrassError(f"--categories wants names separated by commas (e.g. chair,bike), got {args.categories!r}")
    t0 = time.perf_counter()
    bar = tqdm(total=0, unit="shape", disable=args.quiet, file=sys.stderr)

    def progress(done, total):
        bar.total = total
        bar.n = done
        bar.refresh()

    from .atomic import check_location

    check_location(args.out, what="--out")  # before the build, not after it (a folder, a file on the way)
    out = Path(args.out)
    if out.suffix.lower() != ".npz":  # and where save_dataset will write it
        check_location(out.with_name(out.name + ".npz"), what="--out")
    ds = make_dataset(cats, _parse_counts(args.per_category), args.hierarchies, args.seed,
                      workers=args.workers, progress=progress, split_images=args.split_images)
    bar.close()
    path = save_dataset(ds, args.out)
    dt = time.perf_counter() - t0
    n_h = sum(len(s.hierarchies) for s in ds)
    print(f"wrote {path}: {len(ds)} shapes, {n_h} hierarchies (all valid) in {dt:.1f} s", file=sys.stderr)
    return 0


def _cmd_dataset_render(args: argparse.Namespace) -> int:
    from .formats import load_dataset
    from .render import render_shape

    ds = load_dataset(args.path)
    if not 0 <= args.index < len(ds):
        raise GrassError(f"--index {args.index} is out of range: the data set has {len(ds)} shapes")
    shape = ds[args.index]
    meshes = None
    if shape.metadata.get("generator"):
        from .procedural.dataset import shape_meshes

        meshes = shape_meshes(shape)
    if shape.parts is not None:  # the flat parts: colors match the meshes part for part
        boxes, colors = shape.part_boxes(), None
    elif shape.hierarchy is not None:  # expanded hierarchy: members share their generator's color
        ex = shape.hierarchy.expand()
        boxes, colors = [e.box for e in ex], [e.leaf for e in ex]
    else:
        raise GrassError(f"shape {shape.name} has neither parts nor a hierarchy to draw")
    title = shape.name + (f" ({shape.subclass})" if shape.subclass else "")
    render_shape(args.out, meshes=meshes, boxes=boxes, colors=colors, size=tuple(args.size), title=title)
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


def _cmd_dataset_check(args: argparse.Namespace) -> int:
    from .formats import load_dataset
    from .structure.evaluate import evaluate_analysis

    res = evaluate_analysis(load_dataset(args.path))
    if not res:
        raise GrassError(f"{args.path}: no shapes with generator ground truth to check against")
    if args.json:
        json.dump(res, sys.stdout)
        sys.stdout.write("\n")
    else:
        print(f"{'category':<12}{'shapes':>7}{'sym P':>8}{'sym R':>8}{'adj F1':>8}{'boxes=':>8}{'trees ok':>9}")
        for cat, r in res.items():
            print(f"{cat:<12}{r['shapes']:>7}{r['symmetry_precision']:>8.3f}{r['symmetry_recall']:>8.3f}"
                  f"{r['adjacency_f1']:>8.3f}{r['congruent_boxes_equal']:>8.3f}{r['hierarchies_valid']:>9.3f}")
    bad = [x for r in res.values() for x in r["invalid_examples"]]
    if bad:  # a broken data set fails the check (exit 1), beside its figures
        n = sum(r["hierarchies_invalid"] for r in res.values())
        print(f"{n} stored hierarchies do not expand back to their shape's parts, e.g. {bad[0]}; "
              "rebuild the data set (grass dataset make)", file=sys.stderr)
        return 1
    return 0


def _model_path(arg: str | None):
    from pathlib import Path

    from .assets import DEFAULT_MODEL

    p = Path(arg) if arg else DEFAULT_MODEL
    if not p.is_file():
        hint = "" if arg else "; train one with: grass train ae --data assets/default_dataset.npz --out runs/ae"
        raise GrassError(f"model checkpoint {p} not found{hint}")
    return p


def _cmd_train_ae(args: argparse.Namespace) -> int:
    import hashlib
    import math

    import torch

    from .formats import load_dataset
    from .model.config import TrainConfig
    from .model.train import Split, split_shapes, train

    if not 0.0 <= args.augment_tilts <= 1.0:
        raise GrassError(f"--augment-tilts is a probability in [0, 1], got {args.augment_tilts}")
    bad = [f"{name} {value}" for name, value, ok in (
        ("--epochs", args.epochs, args.epochs >= 1), ("--batch-size", args.batch_size, args.batch_size >= 1),
        ("--lr", args.lr, math.isfinite(args.lr) and args.lr > 0),
        ("--hierarchies-per-shape", args.hierarchies_per_shape, args.hierarchies_per_shape >= 0),
        ("--feature-size", args.feature_size, 1 <= args.feature_size <= MAX_LAYER),
        ("--hidden-size", args.hidden_size, 1 <= args.hidden_size <= MAX_LAYER),
        ("--val-fraction", args.val_fraction, 0.0 <= args.val_fraction < 1.0),
        ("--kl-weight", args.kl_weight, math.isfinite(args.kl_weight) and args.kl_weight >= 0),
        ("--subtree-weight", args.subtree_weight, math.isfinite(args.subtree_weight) and args.subtree_weight >= 0),
        ("--box-frame", args.box_frame, 0.0 <= args.box_frame <= 1.0),
        ("--weight-decay", args.weight_decay, math.isfinite(args.weight_decay) and args.weight_decay >= 0),
        ("--augment-scale", args.augment_scale, 0.0 <= args.augment_scale < 1.0),
        ("--augment-shift", args.augment_shift, math.isfinite(args.augment_shift) and args.augment_shift >= 0)) if not ok]
    if bad:  # (NaN fails every comparison, so it is out of range too)
        raise GrassError(f"out of range: {', '.join(bad)} (epochs, batch and code sizes at least 1, a learning "
                         "rate > 0, hierarchies per shape 0 (all) or more, a validation fraction and --augment-scale "
                         "in [0, 1), --box-frame in [0, 1], the other weights and --augment-shift finite and ≥ 0)")
    clash = [text for text, wrong in (
        ("--val-indices names the validation shapes itself: leave out --val-fraction",
         args.val_indices and args.val_fraction > 0),
        ("--val-indices names the validation shapes itself: leave out --val-rest", args.val_indices and args.val_rest),
        ("--val-rest validates on the shapes --indices leaves out: give --indices", args.val_rest and not args.indices),
        ("--extra-categories selects from --extra-data: give --extra-data", args.extra_categories and not args.extra_data),
    ) if wrong]
    if clash:
        raise GrassError("; ".join(clash))
    from pathlib import Path

    from .atomic import check_location

    run = Path(args.out)
    check_location(run, folder=True, what="--out")  # before training, not after its first epoch
    if args.resume and not (run / "last.pt").is_file():
        raise GrassError(f"--resume: {run} holds no run to continue (no last.pt); leave out --resume to start one")
    if not args.resume and any((run / f).exists() for f in ("last.pt", "best.pt")):
        raise GrassError(f"{run} holds a run already: --resume continues it; name a new folder to start another "
                         "(its best.pt and last.pt would be mixed with the new run's)")
    torch.set_num_threads(max(1, args.threads or torch.get_num_threads()))
    ds = load_dataset(args.data)
    if not len(ds):
        raise GrassError(f"{args.data}: the data set holds no shapes to train on")
    from .model.config import LossWeights, ModelConfig

    cfg = TrainConfig(model=ModelConfig(feature_size=args.feature_size, hidden_size=args.hidden_size),
                      loss=LossWeights(kl=args.kl_weight, subtree=args.subtree_weight, box_frame=args.box_frame),
                      epochs=args.epochs, batch_size=args.batch_size, seed=args.seed, lr=args.lr,
                      weight_decay=args.weight_decay,
                      validation_fraction=args.val_fraction, hierarchies_per_shape=args.hierarchies_per_shape,
                      augment_scale=args.augment_scale, augment_shift=args.augment_shift,
                      augment_turns=args.augment_turns, augment_tilts=args.augment_tilts)
    split = None
    if args.val_group > 1 and not args.indices:
        split = split_shapes(ds, args.val_fraction, args.seed, group=args.val_group)
    if args.indices:
        idx = _indices(args.indices, len(ds))
        rest = [i for i in range(len(ds)) if i not in set(idx)]
        split = Split(idx, rest if args.val_rest else [])
        if args.val_fraction > 0 and not args.val_rest:  # validate on whole groups of the selection
            sub = split_shapes(_Sized(len(idx)), args.val_fraction, args.seed, group=args.val_group)
            split = Split([idx[i] for i in sub.train], [idx[i] for i in sub.validation])
    if args.val_indices:
        val = _indices(args.val_indices, len(ds), "--val-indices")
        if split is None:
            split = Split([i for i in range(len(ds)) if i not in set(val)], val)
        else:
            split = Split([i for i in split.train if i not in set(val)], val)
    primary, extra_info = None, None
    if args.extra_data:  # more training shapes, e.g. the default data set's chairs beside real chairs
        extra = load_dataset(args.extra_data)
        cats = {c.strip() for c in args.extra_categories.split(",") if c.strip()} if args.extra_categories else None
        add = [s for s in extra.shapes if cats is None or s.category in cats]
        if not add:
            have = sorted({str(s.category) for s in extra.shapes})
            raise GrassError(f"{args.extra_data}: no shape of the categories {sorted(cats or [])} to add "
                             f"(its categories: {', '.join(have) or 'none'})")
        if split is None:
            split = split_shapes(ds, args.val_fraction, args.seed) if args.val_fraction > 0 \
                else Split(list(range(len(ds))), [])
        primary = len(ds)  # the checkpoint records its split over --data's shapes; the added ones apart
        extra_info = {"name": extra.name, "shapes": len(extra), "categories": sorted(cats) if cats else None,
                      "names_digest": hashlib.sha1("\n".join(s.name for s in add).encode()).hexdigest()[:16]}
        split = Split(split.train + list(range(len(ds), len(ds) + len(add))), split.validation)
        ds.shapes = ds.shapes + add
    state = train(ds, cfg, args.out, resume=args.resume, split=split,
                  log=lambda m: print(m, file=sys.stderr), progress=not args.quiet, init=args.init,
                  primary=primary, extra=extra_info)
    print(f"trained {state['epoch']} epochs; checkpoint {args.out}/last.pt", file=sys.stderr)
    _warn_stale_priors(args.out)
    return 0


def _cmd_train_gan(args: argparse.Namespace) -> int:
    from pathlib import Path

    import torch

    from .atomic import check_location
    from .formats import load_dataset
    from .model.gan import GanConfig, train_gan

    cats = [c.strip() for c in args.categories.split(",") if c.strip()] if args.categories else None
    cfg = GanConfig(steps=args.steps, batch_size=args.batch_size, candidates=args.candidates,
                    random_candidates=args.random_candidates, agree=args.agree_weight, match_dims=args.match_dims,
                    lr_g=args.lr_g, lr_d=args.lr_d, adversarial=args.adversarial_weight, recon=args.recon_weight,
                    kl=args.kl_weight, structure=args.structure_weight, noise=args.noise, cover=args.cover_weight,
                    cover_samples=args.cover_samples, tune_decoder=not args.sampler_only,
                    sampler_dims=args.sampler_dims, around=args.around,
                    whiten=not args.no_whiten, seed=args.seed, categories=cats, save_every=args.save_every)
    cfg.check()
    run = Path(args.out)
    check_location(run, folder=True, what="--out")
    if args.resume and not (run / "last.pt").is_file():
        raise GrassError(f"--resume: {run} holds no run to continue (no last.pt); leave out --resume to start one")
    if not args.resume and (run / "last.pt").exists():
        raise GrassError(f"{run} holds a run already: --resume continues it; name a new folder to start another")
    init = _model_path(args.init) if not args.resume else (args.init or "")  # (a resume goes on from its own)
    torch.set_num_threads(max(1, args.threads or torch.get_num_threads()))
    if args.data is None:
        from .assets import default_dataset_path

        args.data = str(default_dataset_path())
    ds = load_dataset(args.data)
    state = train_gan(ds, init, run, cfg, resume=args.resume, log=lambda m: print(m, file=sys.stderr),
                      progress=not args.quiet)
    print(f"adversarial stage: {state['gan']['step']} steps; generator checkpoint {run}/last.pt "
          f"(sample it: grass eval generation --model {run}/last.pt)", file=sys.stderr)
    return 0


def _geometry_path(arg: str | None, model):
    """The part geometry checkpoint: ``arg``, else the one beside the model's checkpoint."""
    from pathlib import Path

    from .partgeom.network import geometry_path

    p = Path(arg) if arg else geometry_path(model)
    if not p.is_file():
        hint = "" if arg else f" (none beside {model}); train one with: grass train geometry --model {model}"
        raise GrassError(f"part geometry checkpoint {p} not found{hint}")
    return p


def _cmd_train_geometry(args: argparse.Namespace) -> int:
    from pathlib import Path

    import torch

    from .atomic import check_location
    from .formats import load_dataset
    from .partgeom.train import GeometryTrainConfig, default_workers, train_geometry

    cfg = GeometryTrainConfig(epochs=args.epochs, batch_size=args.batch_size, lr=args.lr, map_weight=args.map_weight,
                              synthesis_weight=args.synthesis_weight,
                              resolution=args.resolution, seed=args.seed, joint=not args.map_only)
    cfg.check()
    model = _model_path(args.model)
    from .partgeom.network import geometry_path

    out = Path(args.out) if args.out else geometry_path(model)
    if args.data is None:
        from .assets import default_dataset_path

        args.data = str(default_dataset_path())
    for what, path in (("the autoencoder (--model)", model), ("the data set (--data)", args.data)):
        if out.resolve() == Path(path).resolve():
            raise GrassError(f"--out {out} is {what} itself: --overwrite would destroy it; name the networks' "
                             f"own file (default: {geometry_path(model)})")
    if out.suffix.lower() != ".pt":
        raise GrassError(f"--out {out}: part geometry networks are a checkpoint, name a .pt file "
                         f"(default: {geometry_path(model)})")
    check_location(out, what="--out")
    if out.exists() and not args.overwrite:
        raise GrassError(f"{out} exists: --overwrite replaces it (when the run ends well), or name a new file "
                         "with --out")
    torch.set_num_threads(max(1, args.threads or torch.get_num_threads()))
    ds = load_dataset(args.data)
    tmp = out.with_name(f".{out.name}.training")  # each epoch's checkpoint; the last replaces --out
    try:
        res = train_geometry(model, ds, cfg, tmp, workers=args.workers or default_workers(),
                             log=(lambda m: None) if args.quiet else (lambda m: print(m, file=sys.stderr)),
                             progress=not args.quiet)
        tmp.replace(out)
    finally:  # a run that fails or is interrupted leaves --out as it was, and nothing beside it
        tmp.unlink(missing_ok=True)
    if args.json:
        json.dump(res, sys.stdout)
        sys.stdout.write("\n")
    else:
        _print_geometry_figures(res)
    print(f"part geometry networks written to {out} (synthesise with: grass export samples --out DIR --geometry "
          f"--geometry-model {out} --model {model})", file=sys.stderr)
    return 0


def _print_geometry_figures(res: dict) -> None:
    if not res.get("parts"):
        print(f"no held-out parts to measure on ({res.get('training_parts', 0)} training parts): no figures; "
              "hold out shapes with part meshes to get them (the autoencoder's own split, or a larger data set)")
        return
    print(f"{res.get('parts', 0)} held-out parts, mean IoU:")
    for k, what in (("iou_synthesized", "synthesised from SARF (GeoMap → GeoDec)"),
                    ("iou_autoencoded", "part autoencoder (GeoEnc → GeoDec)"),
                    ("iou_full_box", "baseline: the whole box"),
                    ("iou_nearest_training_part", "baseline: the training part of nearest SARF")):
        if k in res:
            print(f"  {res[k]:.3f}  {what}")
    for c, v in res.get("per_category", {}).items():
        print(f"  {v['iou_synthesized']:.3f}  synthesised, {c} ({v['parts']} parts; the whole box {v['iou_full_box']:.3f})")


def _cmd_eval_geometry(args: argparse.Namespace) -> int:
    import torch

    from .formats import load_dataset
    from .model.train import load_checkpoint, load_model
    from .partgeom.network import check_pair, load_geometry
    from .partgeom.train import build_part_set, default_workers, evaluate_parts, held_out_split

    torch.set_num_threads(max(1, args.threads))
    mpath = _model_path(args.model)
    gpath = _geometry_path(args.geometry_model, mpath)
    net, meta = load_geometry(gpath)
    ae, _ = load_model(mpath)
    check_pair(net, meta, ae, where=f"{gpath}: ")
    if args.data is None:
        from .assets import default_dataset_path

        args.data = str(default_dataset_path())
    ds = load_dataset(args.data)
    held = meta.get("held_out")
    if meta.get("data") == ds.name and isinstance(held, list) and held and all(
            isinstance(i, int) and 0 <= i < len(ds) for i in held):  # the shapes its own run held out
        val_idx = sorted(set(held))
        train_idx = [i for i in range(len(ds)) if i not in set(val_idx)]
    else:
        train_idx, val_idx = held_out_split(load_checkpoint(mpath), mpath, ds)
    if not val_idx:
        raise GrassError(f"{mpath}'s run held no shapes out of {args.data}: there is nothing unseen to measure on")
    workers = args.workers or default_workers()
    test = build_part_set(ae, ds, val_idx, net.config.resolution, workers)
    train = build_part_set(ae, ds, train_idx, net.config.resolution, workers) if args.nearest_baseline else None
    res = evaluate_parts(net, test, train)
    if args.json:
        json.dump(res, sys.stdout)
        sys.stdout.write("\n")
    else:
        _print_geometry_figures(res)
    return 0


def _warn_stale_priors(run_dir) -> None:
    """A node prior left beside a checkpoint this run replaced no longer fits it: say so."""
    from pathlib import Path

    from .model.prior import PriorError, load_prior, prior_path

    for ckpt in (Path(run_dir) / "last.pt", Path(run_dir) / "best.pt"):
        p = prior_path(ckpt)
        if ckpt.is_file() and p.is_file():
            try:
                load_prior(p, ckpt)
            except PriorError:
                print(f"warning: {p} was built for the checkpoint this run replaced; the evaluations refuse it "
                      f"until it is rebuilt: grass train prior --model {ckpt}", file=sys.stderr)


def _prior_search(symmetric: bool | None) -> dict:
    """The search a node prior is co-inferred with: the §7 evaluations' (SEARCH), with
    ``symmetric`` as given (None: SEARCH's)."""
    from .evaluation.descriptors import search_settings

    return search_settings({} if symmetric is None else {"symmetric": bool(symmetric)})


def _cmd_train_prior(args: argparse.Namespace) -> int:
    import math
    from pathlib import Path

    import torch

    from .evaluation.cli import recorded_split
    from .formats import load_dataset
    from .model.evaluate import layout_of
    from .model.prior import build_prior, prior_path, save_prior
    from .model.train import load_model

    try:
        a, _, b = args.bandwidth.partition(":")
        scales = (float(a), float(b or a))
    except ValueError:
        raise GrassError(f"--bandwidth wants START:END or one number, got {args.bandwidth!r}") from None
    if args.rounds < 1 or args.sweeps < 0 or not (math.isfinite(args.weight) and args.weight >= 0):
        raise GrassError("--rounds must be at least 1, --sweeps 0 or more and --weight a finite number ≥ 0")
    if not all(math.isfinite(x) and x > 0 for x in scales):
        raise GrassError(f"--bandwidth values must be finite numbers > 0, got {args.bandwidth!r}")
    torch.set_num_threads(max(1, args.threads))
    mpath = _model_path(args.model)
    model, _ = load_model(mpath)
    if args.data is None:
        from .assets import DEFAULT_DATASET

        args.data = str(DEFAULT_DATASET)
    ds = load_dataset(args.data)
    if args.indices:
        idx, which = _indices(args.indices, len(ds)), f"shapes {args.indices}"
    else:
        rec = recorded_split(mpath, ds)
        if rec is None:
            from .model.train import load_checkpoint, records_other_data

            if records_other_data(load_checkpoint(mpath), ds):  # its training shapes are in another data set
                raise GrassError(f"{mpath} was trained on another data set than {args.data} (or on more shapes "
                                 "than it has); pass --data with that data set, or --indices to choose the shapes")
        idx, which = (rec[0], "the checkpoint's training shapes") if rec else (list(range(len(ds))), "all shapes")
    idx = [i for i in idx if ds[i].parts is not None]
    if not idx:
        raise GrassError(f"{args.data}: no selected shape has flat parts to infer hierarchies for")
    out = Path(args.out) if args.out else prior_path(mpath)
    if out.resolve() == Path(mpath).resolve():
        raise GrassError(f"--out {out} is the checkpoint itself: name the prior's own file (default: {prior_path(mpath)})")
    if out.resolve() == Path(args.data).resolve():
        raise GrassError(f"--out {out} is the data set itself: name the prior's own file (default: {prior_path(mpath)})")
    from .atomic import check_location

    check_location(out, what="--out")  # before the co-inference (minutes), not after it
    from tqdm import tqdm

    bar = tqdm(total=(args.rounds + args.sweeps) * len(idx), disable=args.quiet, desc="co-inference", unit="shape")

    def progress(r, k, n):
        bar.update(1)
        bar.set_postfix_str(f"round {r}/{args.rounds}" if r <= args.rounds else f"sweep {r - args.rounds}/{args.sweeps}")

    try:
        prior = build_prior(model, [layout_of(ds[i]) for i in idx], mpath, args.rounds, args.weight, scales,
                            search=_prior_search(args.symmetric), sweeps=args.sweeps,
                            info={"data": Path(args.data).name, "selection": which}, progress=progress)
        bar.total = bar.n  # the sweeps stop early once one changes nothing: end the bar at 100%
        bar.refresh()
    finally:
        bar.close()
    save_prior(prior, out)
    print(f"node prior of {len(prior.codes)} substructures from {prior.info['shapes']} shapes "
          f"({which}, {args.rounds} rounds, {prior.info.get('sweeps', 0)} sweeps) → {out}", file=sys.stderr)
    return 0


class _Sized:
    def __init__(self, n: int):
        self.n = n

    def __len__(self) -> int:
        return self.n


def _indices(text: str, n: int, option: str = "--indices") -> list[int]:
    if ":" not in text:  # "3" is not "3:", nor shape 3 alone
        raise GrassError(f"{option} takes A:B (shapes A to B − 1), got {text!r}; for shape {text} alone give {text}:"
                         + (f"{int(text) + 1}" if text.strip().lstrip("-").isdigit() else "B"))
    try:
        a, _, b = text.partition(":")
        lo = int(a) if a else 0
        hi = int(b) if b else n
    except ValueError:
        raise GrassError(f"{option} takes A:B, got {text!r}") from None
    if not (0 <= lo <= n and 0 <= hi <= n):
        raise GrassError(f"{option} {text} is outside 0:{n}")
    if lo >= hi:
        raise GrassError(f"{option} {text} selects no shape (A:B is shapes A to B − 1; B must be above A)")
    return list(range(lo, hi))


PROGRESS_PARTS = 16  # grass infer shows a progress bar from this many parts on (a few seconds' search)


def _cmd_infer(args: argparse.Namespace) -> int:
    from pathlib import Path

    import torch

    from .model.infer import hierarchy_json, infer_hierarchy
    from .model.train import load_model
    from .segmented import load_boxes_json, load_parts
    from .structure.analyze import analyze_boxes, analyze_meshes

    torch.set_num_threads(max(1, args.threads))
    model, _ = load_model(_model_path(args.model))
    path = Path(args.path)
    from .errors import GeometryError, HierarchyError

    try:  # (a reading error names the file itself; what the analysis and the search refuse, here)
        if path.suffix.lower() == ".json":
            a = analyze_boxes(load_boxes_json(path))
        else:
            meshes, _names = load_parts(path)
            a = analyze_meshes(meshes)
        bar = None
        if len(a.boxes) >= PROGRESS_PARTS and not args.quiet:  # (the search grows as the parts squared: 40 take 30 s)
            from tqdm import tqdm

            bar = tqdm(total=len(a.boxes) - 1, desc=f"inferring the hierarchy of {len(a.boxes)} parts", unit="merge",
                       file=sys.stderr, leave=False)

        def step(done, total):
            if bar is not None:
                bar.update(done - bar.n)
        try:
            inferred = infer_hierarchy(model, a.boxes, a.adjacency, a.symmetries, symmetric=args.symmetric,
                                       progress=step)
        finally:
            if bar is not None:
                bar.close()
    except (GeometryError, HierarchyError) as e:
        if str(path) in str(e):
            raise
        raise type(e)(f"{path}: {e}") from None
    if args.json:
        from .hierarchy import allow_json_nesting

        allow_json_nesting()
        json.dump(hierarchy_json(inferred), sys.stdout)
        sys.stdout.write("\n")
    else:
        print(inferred.hierarchy.describe())
    return 0


def _cmd_export_shape(args: argparse.Namespace) -> int:
    from pathlib import Path

    from .formats import load_dataset
    from .studio import shape_structure

    if args.geometry and (args.boxes or Path(args.out).suffix.lower() == ".json"):
        raise GrassError("--geometry writes synthesised part meshes: not with --boxes, nor to a .json hierarchy")
    _check_whole(args)
    from .export import MESH_FORMATS

    if Path(args.out).suffix.lower() not in (*MESH_FORMATS, ".json"):  # before loading anything
        raise GrassError(f"--out {args.out}: write .json (the hierarchy) or a mesh ({', '.join(MESH_FORMATS)})")
    ds = load_dataset(args.path)
    if not 0 <= args.index < len(ds):
        raise GrassError(f"--index {args.index} is out of range: the data set has {len(ds)} shapes")
    shape = ds[args.index]
    if shape.hierarchy is None:
        raise GrassError(f"shape {shape.name} is stored without a hierarchy; infer one with grass infer")
    s = shape_structure(shape, index=args.index, meshes=not args.boxes and not args.geometry)
    studio = None
    if args.geometry:
        import torch

        from .studio import Studio

        torch.set_num_threads(2)
        mpath = _model_path(args.model)
        studio = Studio.load(mpath)
        studio.load_geometry(_geometry_path(args.geometry_model, mpath))
    if args.whole:
        from .export import export_meshes
        from .partgeom.volume import whole_mesh
        from .studio import own_volumes

        if studio is None and s.meshes is None:
            raise GrassError(f"shape {shape.name}: {s.note or 'no part meshes'}; add --geometry to synthesise its "
                             "part geometry and make one solid of that")
        mesh = studio.whole_meshes([s], args.resolution)[0] if studio else whole_mesh(own_volumes(s), args.resolution)
        print(f"wrote {export_meshes(args.out, [mesh], ['shape'])} (one closed mesh, {len(mesh.faces)} triangles)",
              file=sys.stderr)
        return 0
    if studio is not None:
        s = studio.with_geometry([s])[0]
    if args.boxes:
        s.meshes = None
    elif s.meshes is None and Path(args.out).suffix.lower() != ".json":  # say why boxes are written
        print(f"note: {s.note}; writing its boxes", file=sys.stderr)
    from .export import export_structure

    print(f"wrote {export_structure(s, args.out)}", file=sys.stderr)
    return 0


def _check_whole(args: argparse.Namespace) -> None:
    """--whole / --resolution of the export commands, checked before anything is loaded (sets
    the default resolution)."""
    from pathlib import Path

    from .export import MESH_FORMATS
    from .partgeom.volume import MAX_RESOLUTION, MIN_RESOLUTION, RESOLUTION

    if args.resolution is None:
        args.resolution = RESOLUTION
    elif not args.whole:
        raise GrassError("--resolution sets the global volume of --whole: give --whole too")
    if not MIN_RESOLUTION <= args.resolution <= MAX_RESOLUTION:
        raise GrassError(f"--resolution must be from {MIN_RESOLUTION} to {MAX_RESOLUTION} cells, got {args.resolution}")
    if not args.whole:
        return
    if getattr(args, "boxes", False):
        raise GrassError("--whole makes one solid of the part geometry: not with --boxes")
    samples = getattr(args, "format", None) is not None
    if not samples and Path(args.out).suffix.lower() not in MESH_FORMATS:
        raise GrassError(f"--whole writes a mesh: name a {', '.join(MESH_FORMATS)} file, not {Path(args.out).name}")
    if samples and not args.geometry:
        raise GrassError("samples have no part geometry of their own: --whole needs --geometry, which synthesises it")


def _cmd_export_samples(args: argparse.Namespace) -> int:
    from pathlib import Path

    import torch

    from .export import export_structures
    from .studio import Studio

    out = Path(args.out)
    if out.exists():
        raise GrassError(f"{out} exists: name a new folder for the samples")
    _check_whole(args)
    torch.set_num_threads(max(1, args.threads))
    mpath = _model_path(args.model)
    studio = Studio.load(mpath)
    if args.geometry:
        studio.load_geometry(_geometry_path(args.geometry_model, mpath))
    structs = studio.sample(args.count, args.seed, args.spread)
    whole = None
    if args.whole:
        whole = studio.whole_meshes(structs, args.resolution)
    elif args.geometry:
        structs = studio.with_geometry(structs)
    export_structures(out.parent, [out.name], structs, args.format, solids=whole,  # whole, or nothing at all
                      check=_stop_if_terminated)
    print(f"wrote {len(structs)} samples (seed {args.seed}, spread {args.spread}) to {out}", file=sys.stderr)
    return 0


def _whole_args(p, what: str) -> None:
    from .partgeom.volume import RESOLUTION

    p.add_argument("--whole", action="store_true",
                   help=f"write {what} as one closed mesh: its parts' volumes embedded into one global volume and "
                        "meshed, as the paper meshes shapes (§6), instead of one mesh per part")
    p.add_argument("--resolution", type=int, default=None, metavar="CELLS",
                   help=f"--whole: global cells along the longest extent (default {RESOLUTION})")


def _cmd_export_dataset(args: argparse.Namespace) -> int:
    from pathlib import Path

    from .dataset import DataSet
    from .formats import load_dataset, save_dataset, write_grass_folder

    out = Path(args.out)
    if out.resolve() == Path(args.path).resolve():
        raise GrassError(f"--out {out} is the data set being exported: name a new file or folder (the data set is "
                         "left as it is)")
    ds = load_dataset(args.path)
    idx = _indices(args.indices, len(ds)) if args.indices else list(range(len(ds)))
    if out.suffix.lower() == ".npz":
        meta, name, extras = dict(ds.metadata), ds.name, dict(ds.extras)
        if "format" in meta:
            meta["converted_from"] = meta.pop("format")
        if len(idx) < len(ds):  # a selection: its own counts, and a name that says it is one
            name, meta["selected"] = f"{ds.name} [{args.indices}]", {"from": ds.name, "indices": args.indices}
            if isinstance(meta.get("counts"), dict):
                meta["counts"] = {c: n for c, n in ((c, sum(ds[i].category == c for i in idx)) for c in meta["counts"]) if n}
            if extras:  # data-set arrays of no known layout cannot be cut to the selection
                print(f"note: the data set's extra arrays ({', '.join(sorted(extras))}) are left out of a selection",
                      file=sys.stderr)
                extras = {}
        written = save_dataset(DataSet([ds[i] for i in idx], name=name, metadata=meta, extras=extras), out)
    elif out.suffix:
        raise GrassError(f"{out}: write a native data set (.npz) or a GRASS folder (a path without a suffix)")
    else:
        if out.exists() and (not out.is_dir() or any(out.iterdir())):  # never mixed with another data set's files
            raise GrassError(f"{out} exists{'' if out.is_dir() else ' and is a file'}: name a new (or empty) folder "
                             "for the GRASS files")
        missing = [ds[i].name for i in idx if ds[i].hierarchy is None]
        if missing:
            raise GrassError(f"{len(missing)} shapes have no hierarchy to write ({', '.join(missing[:3])}"
                             f"{' …' if len(missing) > 3 else ''}); "
                             "a GRASS folder holds one hierarchy per shape")
        write_grass_folder([ds[i].hierarchy for i in idx], out)
        written = out
    print(f"wrote {len(idx)} shapes to {written}", file=sys.stderr)
    return 0


def _cmd_eval_recon(args: argparse.Namespace) -> int:
    import torch

    from .formats import load_dataset
    from .model.evaluate import eval_recon
    from .model.train import load_model

    if not 0 <= args.refine <= MAX_REFINE:
        raise GrassError(f"--refine must be 0 to {MAX_REFINE} steps, got {args.refine}")
    torch.set_num_threads(max(1, args.threads))
    model, cfg = load_model(_model_path(args.model))
    ds = load_dataset(args.data)
    if not len(ds):
        raise GrassError(f"{args.data}: the data set holds no shapes")
    idx = _indices(args.indices, len(ds)) if args.indices else list(range(len(ds)))
    if args.held_out:  # the shapes the checkpoint's run held out for validation
        from .model.train import load_checkpoint, recorded_split, split_shapes

        state = load_checkpoint(_model_path(args.model))
        rec = recorded_split(state, ds, _model_path(args.model))
        if rec is not None:
            idx = rec.validation
        elif state.get("split") is not None:
            raise GrassError(f"--held-out: the checkpoint was trained on another data set than {args.data}")
        elif not cfg.validation_fraction:
            raise GrassError("--held-out: the checkpoint's run held no shapes out (validation fraction 0)")
        else:  # older checkpoints record only the fraction
            idx = split_shapes(ds, cfg.validation_fraction, cfg.seed).validation
        if not idx:
            raise GrassError("--held-out: the checkpoint's run held no shapes out")
    from .model.refine import RefineSettings

    res = eval_recon(model, ds, idx, RefineSettings(steps=args.refine), cfg.loss)
    if args.json:
        json.dump(res, sys.stdout)
        sys.stdout.write("\n")
    else:
        how = f"codes refined for {res['refine_steps']} steps" if res["refine_steps"] else "encoder means"
        print(f"{res['shapes']} shapes, {how}")
        for k in ("topology_exact", "box_count_exact", "center_error", "box_chamfer"):
            print(f"{k:<16}" + "  ".join(f"{r} {v:.4f}" for r, v in res[k].items()))
    return 0


def build_parser() -> argparse.ArgumentParser:
    from .model.prior import ROUNDS as PRIOR_ROUNDS, SWEEPS as PRIOR_SWEEPS, WEIGHT as PRIOR_WEIGHT

    parser = argparse.ArgumentParser(prog="grass", description="GRASS Studio: shape-structure tools.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    p = sub.add_parser("info", help="summarise a data set (GRASS folder, trainingData .mat or native .npz)")
    p.add_argument("path", help="data set path")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_info)

    ds = sub.add_parser("dataset", help="make, render and check procedural data sets")
    dsub = ds.add_subparsers(dest="dataset_command", required=True, metavar="ACTION")
    p = dsub.add_parser("make", help="generate and analyse the procedural data set")
    p.add_argument("--out", required=True, help="output .npz path")
    p.add_argument("--categories", help="comma-separated (default: all five)")
    p.add_argument("--per-category", help="shapes per category: N, or chair=500,bike=200,… (default: the paper's)")
    p.add_argument("--hierarchies", type=int, default=20, help="training hierarchies per shape (default 20)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=positive_int, default=None, help="processes (default: CPU count, at most 4)")
    p.add_argument("--split-images", action="store_true",
                   help="let a symmetry group an assembly while its image is still apart when synthesising "
                        "training hierarchies (symmetry groups over assemblies become several times as common)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_dataset_make)
    p = dsub.add_parser("render", help="draw a shape's part meshes beside its boxes (PNG, off-screen)")
    p.add_argument("path")
    p.add_argument("--index", type=int, required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--size", type=int, nargs=2, default=(900, 420), metavar=("W", "H"),
                   help="picture size in pixels (default 900 420)")
    p.set_defaults(func=_cmd_dataset_render)
    p = dsub.add_parser("check", help="measure the structure analysis against the generator's ground truth, and "
                                      "check that every stored hierarchy of those shapes expands back to its "
                                      "shape's parts (exit 1 if not)")
    p.add_argument("path")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_dataset_check)

    tr = sub.add_parser("train", help="train models")
    tsub = tr.add_subparsers(dest="train_command", required=True, metavar="MODEL")
    p = tsub.add_parser("ae", help="the recursive autoencoder (with its VAE sampler)")
    p.add_argument("--data", required=True, help="data set (native .npz, GRASS folder or trainingData .mat)")
    p.add_argument("--out", required=True, help="run folder (checkpoints, config.json, TensorBoard logs)")
    p.add_argument("--epochs", type=int, default=150)
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--feature-size", type=int, default=80, help="code size n (default 80, as in the paper)")
    p.add_argument("--hidden-size", type=int, default=100, help="hidden layer size (default 100, as in the paper)")
    p.add_argument("--kl-weight", type=float, default=0.002)
    p.add_argument("--weight-decay", type=float, default=1e-5)
    p.add_argument("--subtree-weight", type=float, default=1.0, help="weight of the decodes from internal nodes")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--val-fraction", type=float, default=0.0, help="shapes held out for validation (best.pt)")
    p.add_argument("--hierarchies-per-shape", type=int, default=0,
                   help="hierarchies of each shape used per epoch, drawn anew every epoch (default 0: all)")
    p.add_argument("--val-group", type=positive_int, default=1,
                   help="hold out runs of this many consecutive shapes together (20 for the GRASS release's variants)")
    p.add_argument("--indices", help="train on shapes A:B only")
    p.add_argument("--val-rest", action="store_true", help="with --indices: validate on the other shapes")
    p.add_argument("--val-indices", help="validate (best.pt) on shapes A:B, left out of training")
    p.add_argument("--augment-scale", type=float, default=0.0,
                   help="per tree and axis, scale each training tree by 1 ± this (default 0: off)")
    p.add_argument("--augment-shift", type=float, default=0.0,
                   help="per tree and axis, shift each training tree by ± this (default 0: off)")
    p.add_argument("--augment-turns", action="store_true",
                   help="turn each training tree by a random multiple of 90° about the up (y) axis")
    p.add_argument("--augment-tilts", type=float, default=0.0, metavar="P",
                   help="tilt each training tree with probability P by 90°, 180° or 270° about the front (x) "
                        "axis, so that mirror planes and rows of parts also lie across the up axis (default 0)")
    p.add_argument("--box-frame", type=float, default=0.0,
                   help="0…1: weight of the axis-order/sign-free box error (default 0: plain 12-D error)")
    p.add_argument("--init", help="start from this checkpoint's model weights (fine-tuning; not a resume)")
    p.add_argument("--extra-data", help="another data set whose shapes are all added to training")
    p.add_argument("--extra-categories", help="with --extra-data: only these categories (comma-separated)")
    p.add_argument("--threads", type=thread_count, default=None, help="torch threads (default: torch's, the CPU count)")
    p.add_argument("--resume", action="store_true", help="continue from RUN_DIR/last.pt")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_train_ae)

    p = tsub.add_parser("gan", help="the adversarial stage (§5): tune an autoencoder into a generator of "
                                    "plausible structures (VAE-GAN)")
    p.add_argument("--init", help="the autoencoder checkpoint to start from (default: the pretrained one in assets/; "
                                  "ignored with --resume)")
    p.add_argument("--data", help="data set (default: assets/default_dataset.npz); the checkpoint's held-out "
                                  "shapes stay out")
    p.add_argument("--out", required=True, help="run folder (last.pt: a generator checkpoint, gan_config.json)")
    p.add_argument("--steps", type=int, default=1000)
    p.add_argument("--batch-size", type=int, default=32)
    p.add_argument("--candidates", type=int, default=4,
                   help="hierarchies tried per draw: the training hierarchies whose codes are nearest its latent code "
                        "(the structure prior)")
    p.add_argument("--random-candidates", type=int, default=4, help="and training hierarchies drawn at random")
    p.add_argument("--agree-weight", type=float, default=1.0,
                   help="choosing among them: D's logit less this times the node classifier's cross entropy")
    p.add_argument("--match-dims", type=int, default=0,
                   help="leading latent coordinates the nearest shapes are found by (default 0: all)")
    p.add_argument("--lr-g", type=float, default=1e-4, help="the generator's learning rate")
    p.add_argument("--lr-d", type=float, default=1e-3, help="the discriminator's learning rate")
    p.add_argument("--adversarial-weight", type=float, default=1.0, help="weight of -log D(G(z)) (0: a control run)")
    p.add_argument("--recon-weight", type=float, default=1.0, help="weight of the autoencoder's loss on real shapes")
    p.add_argument("--kl-weight", type=float, default=None, help="its KL weight (default: the checkpoint's)")
    p.add_argument("--structure-weight", type=float, default=1.0,
                   help="weight of the node classifier's loss on the kept hierarchies")
    p.add_argument("--cover-weight", type=float, default=0.0,
                   help="weight of f_l's coverage loss (each real shape's latent to its nearest mapped draw)")
    p.add_argument("--cover-samples", type=int, default=256, help="draws per step for the coverage loss")
    p.add_argument("--around", type=float, default=0.0, metavar="S",
                   help="train G on draws around the training codes (f_l's inputs are hierarchies' latent means plus "
                        "S times N(0, I), the paper's constrained sampling) instead of draws of N(0, I) (default 0: "
                        "off; not with --sampler-dims)")
    p.add_argument("--sampler-dims", type=int, default=0, metavar="K",
                   help="f_l reads a draw's first K coordinates, so that samples lie on a K-dimensional manifold "
                        "of codes (default 0: every coordinate, z + f(z), starting as the identity)")
    p.add_argument("--sampler-only", action="store_true",
                   help="train f_l (and D) only: the autoencoder's weights stay as they are")
    p.add_argument("--no-whiten", action="store_true",
                   help="do not first reparametrise the latent space so that the training shapes fill N(0, I)")
    p.add_argument("--noise", type=float, default=0.01, help="instance noise on what the discriminator sees")
    p.add_argument("--categories", help="train on these categories only (comma-separated; the paper trains one "
                                        "generator per category)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--save-every", type=int, default=200, help="steps between checkpoints")
    p.add_argument("--threads", type=thread_count, default=None, help="torch threads (default: torch's, the CPU count)")
    p.add_argument("--resume", action="store_true", help="continue from RUN_DIR/last.pt")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_train_gan)

    p = tsub.add_parser("prior", help="the node prior of the §7 evaluations' hierarchy search (co-inference "
                                      "over the training shapes)")
    p.add_argument("--model", help="checkpoint (default: the pretrained one in assets/)")
    p.add_argument("--data", help="data set (default: assets/default_dataset.npz)")
    p.add_argument("--out", help="prior file (default: beside the checkpoint, X.pt → X.prior.npz)")
    p.add_argument("--indices", help="build from shapes A:B (default: the checkpoint's training shapes)")
    p.add_argument("--rounds", type=int, default=PRIOR_ROUNDS,
                   help=f"synchronous co-inference rounds (default {PRIOR_ROUNDS})")
    p.add_argument("--sweeps", type=int, default=PRIOR_SWEEPS,
                   help="then at most this many sequential sweeps, each shape re-inferred against the other "
                        f"shapes' current nodes; they stop when one changes nothing (default {PRIOR_SWEEPS})")
    p.add_argument("--bandwidth", default="4:2",
                   help="the kernel's bandwidth in units of the median distance of a round-1 node code to its "
                        "10 nearest, annealed from START to END by 0.5 per round (default 4:2; one number: fixed)")
    p.add_argument("--weight", type=float, default=PRIOR_WEIGHT,
                   help="score per nat of negative log density, against the summed reconstruction error "
                        f"(default {PRIOR_WEIGHT})")
    p.add_argument("--symmetric", action=argparse.BooleanOptionalAction, default=None,
                   help="co-infer with the symmetry-preserving search (default: as the evaluations search, on); "
                        "a prior is for the search it was built with")
    p.add_argument("--threads", type=thread_count, default=2, help="torch threads (default 2)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_train_prior)

    p = tsub.add_parser("geometry", help="the part geometry networks (§6): voxel grids of parts in their boxes, "
                                         "learnt from the parts' structural context (SARF)")
    p.add_argument("--model", help="the autoencoder whose codes make the SARF (default: the pretrained one)")
    p.add_argument("--data", help="data set with part meshes (default: assets/default_dataset.npz); the "
                                  "autoencoder's held-out shapes stay out and are measured on")
    p.add_argument("--out", help="checkpoint to write (default: beside the model, X.pt → X.geometry.pt, where the "
                                 "app and the export commands look for it)")
    p.add_argument("--overwrite", action="store_true", help="replace --out if it exists")
    p.add_argument("--epochs", type=int, default=40, help="(default 40, the shipped networks')")
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--map-weight", type=float, default=1.0, help="weight of GeoMap's Euclidean loss")
    p.add_argument("--synthesis-weight", type=float, default=1.0,
                   help="weight of the cross entropy of the grid decoded from GeoMap's code (SARF → GeoMap → GeoDec, "
                        "what synthesis uses; default 1, the shipped networks'); 0: the paper's two losses alone")
    p.add_argument("--map-only", action="store_true",
                   help="the Euclidean loss trains GeoMap only, not GeoEnc's codes (default: both, jointly)")
    p.add_argument("--resolution", type=int, default=32, help="voxels along each box axis (a multiple of 8)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=positive_int, default=None, help="voxelizing processes (default: CPU count, "
                                                                       "at most 4)")
    p.add_argument("--threads", type=thread_count, default=None, help="torch threads (default: torch's, the CPU count)")
    p.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    p.add_argument("--quiet", action="store_true", help="no progress bar or per-epoch lines")
    p.set_defaults(func=_cmd_train_geometry)

    p = sub.add_parser("infer", help="infer the hierarchy of a segmented mesh or a JSON box layout")
    p.add_argument("path", help="OBJ / GLB / PLY / STL (parts = groups or scene nodes, else connected components) "
                                "or JSON: {\"boxes\": [[12 numbers], …]}, or a hierarchy as grass export and "
                                "grass infer --json write it (its expanded boxes are the parts)")
    p.add_argument("--model", help="checkpoint (default: the pretrained one in assets/)")
    p.add_argument("--threads", type=thread_count, default=2, help="torch threads (default 2)")
    p.add_argument("--symmetric", action="store_true",
                   help="symmetry groups before the assemblies that would break them (Wang et al.'s M1 and M2, "
                        "as the §7 evaluations search); default: the beam search's best reconstruction alone")
    p.add_argument("--json", action="store_true")
    p.add_argument("--quiet", action="store_true", help=f"no progress bar (shown from {PROGRESS_PARTS} parts on)")
    p.set_defaults(func=_cmd_infer)

    ev = sub.add_parser("eval", help="evaluate models")
    esub = ev.add_subparsers(dest="eval_command", required=True, metavar="WHAT")
    p = esub.add_parser("recon", help="reconstruction with given and inferred hierarchies")
    p.add_argument("--model", help="checkpoint (default: the pretrained one in assets/)")
    p.add_argument("--data", required=True)
    which = p.add_mutually_exclusive_group()
    which.add_argument("--indices", help="shapes A:B")
    which.add_argument("--held-out", action="store_true",
                       help="only the shapes the checkpoint's training run held out (its --val-fraction, by shape)")
    p.add_argument("--refine", type=int, default=100, metavar="STEPS",
                   help="gradient steps fitting each root code to its shape, networks fixed (default 100; "
                        "0: the encoder's latent mean as it is)")
    p.add_argument("--threads", type=thread_count, default=2, help="torch threads (default 2)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_eval_recon)
    from .evaluation.cli import add_eval_commands

    add_eval_commands(esub, _model_path)  # rules, consistency, retrieval, partial, generation
    p = esub.add_parser("geometry", help="part geometry synthesis: IoU of synthesised part grids on held-out shapes")
    p.add_argument("--geometry-model", metavar="CKPT",
                   help="part geometry checkpoint (default: the one beside --model, X.pt → X.geometry.pt)")
    p.add_argument("--model", help="the autoencoder it was trained for (default: the pretrained one)")
    p.add_argument("--data", help="data set with part meshes (default: assets/default_dataset.npz)")
    p.add_argument("--nearest-baseline", action="store_true",
                   help="also score the lookup baseline (voxelizes every training part: minutes)")
    p.add_argument("--workers", type=positive_int, default=None, help="voxelizing processes")
    p.add_argument("--threads", type=thread_count, default=2, help="torch threads (default 2)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_eval_geometry)

    xp = sub.add_parser("export", help="write shapes, samples and data sets to other formats")
    xsub = xp.add_subparsers(dest="export_command", required=True, metavar="WHAT")
    p = xsub.add_parser("shape", help="one data-set shape: part meshes (GLB / OBJ / PLY / STL) or its hierarchy (JSON)")
    p.add_argument("path", help="data set")
    p.add_argument("--index", type=int, required=True)
    p.add_argument("--out", required=True, help="FILE.glb|.obj|.ply|.stl (meshes) or FILE.json (hierarchy)")
    p.add_argument("--boxes", action="store_true", help="write the shape's boxes as meshes, not its part meshes")
    p.add_argument("--geometry", action="store_true",
                   help="write part meshes synthesised for its boxes by the part geometry networks (§6), e.g. for a "
                        "GRASS chair, which stores boxes only")
    p.add_argument("--geometry-model", metavar="CKPT",
                   help="those networks (default: the ones beside --model, X.pt → X.geometry.pt)")
    p.add_argument("--model", help="the autoencoder that makes their features (default: the pretrained one)")
    _whole_args(p, "the shape")
    p.set_defaults(func=_cmd_export_shape)
    p = xsub.add_parser("samples", help="structures sampled from the model: boxes as meshes and hierarchy JSON "
                                        "per sample, and their codes (codes.npy)")
    p.add_argument("--out", required=True, help="a new folder")
    p.add_argument("--model", help="checkpoint (default: the pretrained one in assets/)")
    p.add_argument("--count", type=int, default=16)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--spread", type=float, default=1.0,
                   help="standard deviation of the sampled codes (default 1: the VAE prior)")
    p.add_argument("--format", default="glb", choices=("glb", "obj", "ply", "stl"), help="mesh format (default glb)")
    p.add_argument("--geometry", action="store_true",
                   help="write part meshes synthesised by the part geometry networks (§6) instead of the boxes")
    p.add_argument("--geometry-model", metavar="CKPT",
                   help="those networks (default: the ones beside --model, X.pt → X.geometry.pt)")
    p.add_argument("--threads", type=thread_count, default=2, help="torch threads (default 2)")
    _whole_args(p, "each sample (with --geometry)")
    p.set_defaults(func=_cmd_export_samples)
    p = xsub.add_parser("dataset", help="convert a data set: to a native .npz or to a GRASS folder")
    p.add_argument("path", help="data set (GRASS folder, trainingData .mat or native .npz)")
    p.add_argument("--out", required=True, help="OUT.npz, or a folder (box_data.mat, op_data.mat, sym_data.mat, "
                                               "weights.mat of the primary hierarchies)")
    p.add_argument("--indices", help="only shapes A:B")
    p.set_defaults(func=_cmd_export_dataset)
    return parser


def _stdout_gone() -> bool:
    """Whether standard output is a pipe whose reader has gone (poll reports an error on its write
    end); if so, standard output is pointed at /dev/null, so that the interpreter's own flush at
    exit stays quiet."""
    import os
    import select

    try:
        fd = sys.stdout.fileno()
        poller = select.poll()
        poller.register(fd, select.POLLOUT)
        gone = any(ev & select.POLLERR for _, ev in poller.poll(0))
    except (OSError, ValueError, AttributeError):  # no file descriptor, no poll: not ours to judge
        return False
    if gone:
        try:
            os.dup2(os.open(os.devnull, os.O_WRONLY), fd)
        except OSError:
            pass
    return gone


MAX_THREADS = 1024
MAX_LAYER = 100_000  # what load_model accepts of a checkpoint's feature and hidden sizes
MAX_REFINE = 10_000


def thread_count(text: str) -> int:
    """argparse type of ``--threads``: a whole number of threads, 1 to MAX_THREADS."""
    return positive_int(text, MAX_THREADS)


def positive_int(text: str, most: int | None = None) -> int:
    """argparse type: a whole number ≥ 1 (and ≤ ``most``)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a whole number, got {text!r}") from None
    if v < 1 or (most is not None and v > most):
        raise argparse.ArgumentTypeError(f"1 to {most}, got {v}" if most else f"at least 1, got {v}")
    return v


def _out_of_memory(e: BaseException) -> bool:
    return isinstance(e, MemoryError) or (isinstance(e, RuntimeError) and any(
        w in str(e) for w in ("can't allocate memory", "Out of memory", "out of memory", "not enough memory")))


class _Terminated(KeyboardInterrupt):
    """SIGTERM (a kill, a job scheduler's stop), raised like Ctrl-C so that what is being written
    is cleaned up on the way out (temporary files, a half-filled staging folder)."""


_MAIN_PID: int | None = None  # the process whose SIGTERM becomes _Terminated (not its forked workers)
_TERMINATED: list[bool] = []  # set by the handler: libraries that swallow BaseException (trimesh does, in
# places) may eat the exception, so long loops also call _stop_if_terminated and _run checks it at the end


def _on_sigterm(signum, frame):
    import os
    import signal

    if os.getpid() != _MAIN_PID:  # a forked worker (voxelizing, building a data set): die as it would have
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        os.kill(os.getpid(), signal.SIGTERM)
        return
    _TERMINATED.append(True)
    raise _Terminated()


def _stop_if_terminated() -> None:
    """A check for long loops: stop if SIGTERM came, even where its exception was swallowed."""
    if _TERMINATED:
        raise _Terminated()


def main(argv: list[str] | None = None) -> int:
    import signal
    import threading

    parser = build_parser()
    args = parser.parse_args(argv)
    global _MAIN_PID
    installed = threading.current_thread() is threading.main_thread()  # (signal handlers: the main thread only)
    if installed:
        import os

        _MAIN_PID = os.getpid()
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        return _run(args)
    finally:
        if installed:  # (None: a handler set outside Python, which cannot be put back: the default then)
            signal.signal(signal.SIGTERM, previous if previous is not None else signal.SIG_DFL)


def _run(args) -> int:
    _TERMINATED.clear()
    try:
        code = args.func(args)
        sys.stdout.flush()  # here, not at exit: a reader that went away is seen below
        _stop_if_terminated()  # (a SIGTERM whose exception a library swallowed: still said, still 143)
        return code
    except BrokenPipeError as e:
        if not _stdout_gone():  # another pipe broke (a file we wrote): an error like any other
            print(f"grass {args.command}: error: {e}", file=sys.stderr)
            return 2
        return 141  # the reader of our output (head, less) stopped reading: as a shell reports SIGPIPE
    except GrassError as e:
        print(f"grass {args.command}: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"grass {args.command}: error: {e}", file=sys.stderr)
        return 2
    except _Terminated:
        print("terminated", file=sys.stderr)
        return 143  # as a shell reports SIGTERM
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except (MemoryError, RuntimeError) as e:
        if not _out_of_memory(e):
            raise
        print(f"grass {args.command}: error: not enough memory for this run ({str(e).splitlines()[0][:100]}); "
              "choose smaller sizes or counts", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
