"""``grass eval rules|consistency|retrieval|partial|generation`` (hooked into :mod:`core.cli`).

Every command takes ``--model CKPT`` and ``--data PATH`` (defaults: the pretrained model and the
default data set), ``--json`` (one JSON object on stdout) and ``--plots DIR`` (PNG figures);
``--per-category N`` / ``--indices A:B`` evaluate a subset (quick runs, tests). Heavy imports
happen inside the commands, so building the parser stays cheap.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..errors import GrassError


def _common(p: argparse.ArgumentParser, data: bool = True) -> None:
    p.add_argument("--model", help="checkpoint (default: the pretrained one in assets/)")
    p.add_argument("--data", help="data set (default: assets/default_dataset.npz)"
                   + ("" if data else "; the arrangements are built in, --plane auto reads only which way "
                                      "the shapes face"))
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plots", metavar="DIR", help="write PNG figures to DIR")
    from ..cli import thread_count

    p.add_argument("--threads", type=thread_count, default=2, help="torch threads (default 2)")
    if data:
        p.add_argument("--per-category", type=int, help="only the first N shapes of each category")
        p.add_argument("--categories", help="only these categories (comma-separated)")
        p.add_argument("--indices", help="only shapes A:B")
        p.add_argument("--cache", metavar="DIR", help="cache inferred hierarchies and codes in DIR "
                                                      "(keyed by model and data set content)")


def _search_args(p: argparse.ArgumentParser) -> None:
    """How hierarchies are inferred (keyword arguments of ``infer_hierarchy``; the defaults are
    the evaluations' SEARCH: the greedy search, one forest, unmerged parts scored by the model)."""
    g = p.add_argument_group("hierarchy search (default: the greedy search the evaluations use)")
    g.add_argument("--beam", type=int, help="forests kept per step (default 1: greedy)")
    g.add_argument("--singletons", choices=("model", "zero"),
                   help="what an unmerged part adds to a forest's score: the model's reconstruction of it "
                        "alone (default) or nothing")
    g.add_argument("--lookahead", action="store_true", help="score each merge by its best second merge")
    g.add_argument("--symmetric", action=argparse.BooleanOptionalAction, default=None,
                   help="Wang et al.'s M1 and M2 as a constraint: a symmetric part is grouped with its images, "
                        "or assembled with another member of its group, before anything else (default: on; "
                        "--no-symmetric: the model's scores alone)")
    g.add_argument("--score", choices=("forest", "subtree"),
                   help="a merge's score: the whole forest's error (default) or the merged subtree's mean")
    g.add_argument("--pick", choices=("decode", "recon"),
                   help="with --beam > 1: keep the finished tree that free-decodes nearest the input "
                        "(default) or the lowest teacher-forced error")
    g.add_argument("--prior", metavar="PATH|none",
                   help="node prior of the search (grass train prior): default the one beside the scoring "
                        "checkpoint (assets/ae.prior.npz for the pretrained model) when there is one; "
                        "'none': reconstruction error alone (checkpoints of --compare use their own)")
    g.add_argument("--scorer", metavar="CKPT",
                   help="score the search with this checkpoint's reconstruction error instead of --model's "
                        "(codes still come from --model)")


def _scorer(args):
    """(path, model) of ``--scorer``, loaded once per command; (None, None) without it."""
    if not getattr(args, "scorer", None):
        return None, None
    if getattr(args, "_scorer_loaded", None) is None:
        from ..model.train import load_model

        p = Path(args.scorer)
        if not p.is_file():
            raise GrassError(f"scorer checkpoint {p} not found")
        args._scorer_loaded = (p, load_model(p)[0])
    return args._scorer_loaded


def _search_json(args) -> dict:
    """The JSON keys that say how hierarchies were inferred."""
    path, _ = _scorer(args)
    search = _search(args)
    prior = search.pop("prior", None)
    return {"search": search, "scorer": None if path is None else str(path),
            "prior": None if prior is None else prior.describe() | {"path": str(args._prior_path)}}


def _prior(args, checkpoint, own: bool = True):
    """The node prior of ``--prior`` for the search scored by ``checkpoint``: the given file, none,
    or (default) the one beside the checkpoint when it exists. A checkpoint that is not the
    command's own (``own=False``: one of ``--compare``) always gets its own default unless
    ``--prior none``. Sets ``args._prior_path``."""
    from ..model.prior import default_prior, load_prior, prior_path

    want = getattr(args, "prior", None)
    if want is not None and want.lower() == "none":
        args._prior_path = None
        return None
    if want is None or not own:
        prior = default_prior(checkpoint)
        args._prior_path = prior_path(checkpoint) if prior is not None else None
        return prior
    args._prior_path = Path(want)
    return load_prior(want, checkpoint)


def _search(args, checkpoint=None) -> dict:
    """The search settings of the command line, over SEARCH, with the node prior for the
    checkpoint that scores the search (default: ``--scorer``, else the model; GrassError when
    invalid)."""
    from .descriptors import search_settings

    over = {k: getattr(args, k) for k in ("beam", "singletons", "score", "pick") if getattr(args, k, None) is not None}
    if getattr(args, "lookahead", False):
        over["lookahead"] = True
    if getattr(args, "symmetric", None) is not None:
        over["symmetric"] = bool(args.symmetric)
    if "beam" in over and over["beam"] < 1:
        raise GrassError("--beam must be at least 1")
    own = checkpoint is None
    if own:
        checkpoint = _scorer(args)[0] or args._model_path
    key = (str(checkpoint), own)  # a compared checkpoint never takes the command's own --prior PATH
    cache = args.__dict__.setdefault("_priors", {})
    if key not in cache:
        cache[key] = (_prior(args, checkpoint, own), args._prior_path)
    over["prior"], args._prior_path = cache[key]
    out = search_settings(over)
    _warn_prior_search(args, out)
    return out


def _warn_prior_search(args, search: dict) -> None:
    """A node prior co-inferred with the other setting of ``symmetric`` (priors built before the
    setting existed were built without it) still runs, but it banks another search's nodes: say
    so, once per prior."""
    prior = search.get("prior")
    if prior is None:
        return
    built = bool(((prior.info or {}).get("search") or {}).get("symmetric", False))
    if built != bool(search.get("symmetric", False)) and id(prior) not in args.__dict__.setdefault("_warned", set()):
        args._warned.add(id(prior))
        how = ("with the symmetric search, and this search is not symmetric: pass --symmetric, or rebuild it with "
               "grass train prior --no-symmetric" if built else
               "without the symmetric search, and this search is symmetric: pass --no-symmetric, or rebuild it "
               "with grass train prior")
        print(f"warning: the node prior {args._prior_path} was co-inferred {how}",
              file=sys.stderr)


def add_eval_commands(esub, model_path) -> None:
    """Add the five sub-commands to ``grass eval``'s sub-parsers; ``model_path(arg)`` resolves
    ``--model`` (the CLI's own helper: default checkpoint, GrassError when missing)."""
    p = esub.add_parser("rules", help="the seven grouping rules of Wang et al. (M1 … A2) on box arrangements")
    _common(p, data=False)
    p.add_argument("--plane", choices=("auto", "front", "side", "top"), default="auto",
                   help="lay the arrangements in the x–y plane (front), the z–y plane (side) or the x–z plane "
                        "(top, a floor plan); auto (default): the data set's front view, the plane of the up axis "
                        "and its shapes' mirror-plane normals (z–y for the default set and the GRASS chairs)")
    p.add_argument("--compare", nargs="+", metavar="CKPT",
                   help="also infer every arrangement with these checkpoints (other seeds or sizes of the "
                        "model) and report which rules all of them follow, which none, which only some")
    _search_args(p)
    p.set_defaults(func=lambda a: _cmd_rules(a, model_path))

    p = esub.add_parser("consistency", help="consistency C of inferred hierarchies on training and held-out shapes")
    _common(p)
    p.add_argument("--test-data", help="held-out shapes (default: the checkpoint's validation split, else "
                                       "fresh procedural shapes of a new seed)")
    p.add_argument("--test-per-category", type=int, default=40,
                   help="fresh held-out shapes per category (default 40)")
    p.add_argument("--test-seed", type=int, help="seed of the fresh held-out shapes (default: data seed + 1000)")
    _search_args(p)
    p.set_defaults(func=lambda a: _cmd_consistency(a, model_path))

    p = esub.add_parser("retrieval", help="fine-grained classification and retrieval, with two baselines")
    _common(p)
    _search_args(p)
    p.set_defaults(func=lambda a: _cmd_retrieval(a, model_path))

    p = esub.add_parser("partial", help="partial structure matching: precision@1/5/10 of subtree retrieval")
    _common(p)
    p.add_argument("--include-leaves", action="store_true", help="single parts are queries and candidates too")
    _search_args(p)
    p.set_defaults(func=lambda a: _cmd_partial(a, model_path))

    p = esub.add_parser("generation", help="samples of the prior vs the training shapes: coverage, MMD, 1-NNA, "
                                           "connected fraction")
    _common(p)
    p.add_argument("--samples", type=int, default=200, help="structures to sample (default 200)")
    p.add_argument("--references", type=int, default=200,
                   help="training shapes to compare with, drawn at random (default 200)")
    p.add_argument("--points", type=int, default=None, help="points per structure for the box Chamfer (default 256)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--spread", type=float, default=1.0,
                   help="standard deviation of the sampled codes (default 1: the VAE prior N(0, I))")
    p.add_argument("--baselines", action="store_true",
                   help="also score other training shapes (an ideal sampler) and their reconstructions "
                        "against the same references, for scale")
    p.set_defaults(func=lambda a: _cmd_generation(a, model_path))


# --- shared -----------------------------------------------------------------------------------
def _check_folders(args) -> None:
    """A --plots folder that cannot be one (a file, or under a file, or under a folder that cannot
    be written) is refused before any work, so that a run never prints its JSON and then fails; so
    is a --cache path that cannot be a folder (a read-only cache is fine: it is read, and results it
    cannot keep are kept in memory with a warning)."""
    from ..atomic import check_location

    if getattr(args, "plots", None):
        check_location(args.plots, folder=True, what="--plots")
    if getattr(args, "cache", None):
        check_location(args.cache, folder=True, what="--cache", writable=False)


def _setup(args, model_path):
    import torch

    from ..model.train import load_model

    _check_folders(args)
    torch.set_num_threads(max(1, args.threads))
    path = model_path(args.model)
    model, cfg = load_model(path)
    args._model_path = path
    return path, model, cfg


def _data_path(args) -> Path:
    from ..assets import default_dataset_path

    if args.data:
        p = Path(args.data)
        if not p.exists():
            raise GrassError(f"data set {p} not found")
        return p
    return default_dataset_path()


def _selection(args, ds):
    from .descriptors import select_indices

    idx = None
    if getattr(args, "indices", None):
        from ..cli import _indices

        idx = _indices(args.indices, len(ds))
    cats = [c.strip() for c in args.categories.split(",")] if getattr(args, "categories", None) else None
    return select_indices(ds, getattr(args, "per_category", None), cats, idx)


def _load(args, model_path):
    from ..formats import load_dataset

    mpath, model, cfg = _setup(args, model_path)
    dpath = _data_path(args)
    ds = load_dataset(dpath)
    if not len(ds):
        raise GrassError(f"{dpath}: the data set holds no shapes")
    return mpath, model, cfg, dpath, ds


def _codes(args, mpath, model, dpath, ds, indices):
    from .descriptors import shape_codes

    full = indices == list(range(len(ds)))
    spath, scorer = _scorer(args)
    return shape_codes(mpath, dpath, None if full else indices, cache_dir=args.cache, model=model, ds=ds,
                       search=_search(args), scorer_path=spath, scorer=scorer)


def _need_labels(ds, sel, what: str) -> None:
    from .descriptors import EvaluationError

    if not any(ds[i].labels for i in sel):
        raise EvaluationError(f"{what} needs per-part semantic labels; no selected shape of the data set has them "
                              "(the default data set has them: assets/default_dataset.npz)")


def _emit(args, res: dict, text: str) -> None:
    if args.json:
        json.dump(res, sys.stdout)
        sys.stdout.write("\n")
    else:
        print(text)


def _plot(args, name: str, make_fig) -> None:
    if not args.plots:
        return
    from .retrieval import save_figure

    path = Path(args.plots) / name
    save_figure(make_fig(), path)
    print(f"wrote {path}", file=sys.stderr)


# --- commands -------------------------------------------------------------------------------
def _cmd_rules(args, model_path) -> int:
    from .rules import rule_cases, rules_figure, run_rules

    if args.compare and getattr(args, "scorer", None):
        raise GrassError("--compare and --scorer do not combine: each compared checkpoint scores its own search")
    mpath, model, _ = _setup(args, model_path)
    if args.plane == "auto":
        from ..formats import load_dataset
        from .rules import front_view_plane

        data = args.data
        if data is None:
            from ..assets import default_dataset_path

            data = default_dataset_path()
        args.plane, args._plane_from = front_view_plane(load_dataset(data, max_hierarchies=1).shapes), str(data)
    cases = rule_cases(plane=args.plane)
    spath, scorer = _scorer(args)
    others = []
    for c in args.compare or []:  # load them all before the first inference: a bad path fails fast
        others.append((c, _setup(argparse.Namespace(model=c, threads=args.threads), model_path)[1]))
    searches = [_search(args)] + [_search(args, c) for c, _ in others]  # … and so does a bad prior
    res = run_rules(model if scorer is None else scorer, cases, diagnostics=True, search=searches[0])
    res |= {"plane": args.plane, "plane_from": getattr(args, "_plane_from", None), **_search_json(args)}
    if others:
        from .rules import agreement

        runs = [res] + [run_rules(m, cases, search=sr) for (_, m), sr in zip(others, searches[1:])]
        res["agreement"] = agreement(runs, [str(mpath)] + [c for c, _ in others])
    by = "the model" if spath is None else spath.name
    from .rules import PLANE_AXES

    axes = PLANE_AXES[args.plane]
    where = f"the {args.plane} plane, {axes}" + (f", the front view of {Path(res['plane_from']).name}'s shapes"
                                                  if res.get("plane_from") else "")
    lines = [f"rules passed: {res['passed']} / {res['total']} (arrangements in {where}; search scored by {by})"]
    if res["enforced"]:
        lines.append(f"the symmetric search imposes {', '.join(res['enforced'])}; of the rules the model decides: "
                     f"{res['learned_passed']} / {res['learned_total']}")
    for r, v in res["per_rule"].items():
        lines.append(f"{r:<4}{'pass' if v['passed'] else 'FAIL':<6}{v['variants_passed']}/{v['variants']} variants"
                     f"  — {v['rule']}{' (imposed by the search)' if v.get('enforced') else ''}")
        for c in v["cases"]:
            why = ""
            if c.get("best_expected_error") is not None:
                if c["best_expected_error"] > c["inferred_error"]:
                    who = "the model's miss"
                else:  # the expected tree reconstructs better: the search (or its prior) chose otherwise
                    who = "the search's miss" + ("" if res.get("prior") is None else " (or its node prior's)")
                why = (f"   [error inferred {c['inferred_error']:.4f}, best expected "
                       f"{c['best_expected_error']:.4f}: {who}]")
            lines.append(f"      {'ok ' if c['passed'] else 'no '} {c['variant']:<22} {c['tree']}{why}")
    if "agreement" in res:
        ag = res["agreement"]
        lines.append(f"across {len(ag['models'])} checkpoints (variants passed per checkpoint):")
        for r, v in ag["per_rule"].items():
            lines.append(f"{r:<4}{v['models_passed']}/{len(ag['models'])} checkpoints follow it   "
                         + " ".join(f"{n}/{v['variants']}" for n in v["variants_passed"]))
        for m in ag["models"]:
            lines.append(f"      {m['passed']} / {len(ag['per_rule'])}  {m['model']}")
        lines.append(f"followed by all: {', '.join(ag['followed_by_all']) or 'none'};  "
                     f"by none: {', '.join(ag['followed_by_none']) or 'none'}")
    _emit(args, res, "\n".join(lines))
    _plot(args, "rules.png", lambda: rules_figure(rule_cases(), res))  # drawn as laid out, in x–y
    return 0


def recorded_split(model_path, ds=None):
    """(train, validation) shape indices when the checkpoint records its run's split and ``ds``
    (when given) is the data set they index; else None."""
    from ..model.train import load_checkpoint
    from ..model.train import recorded_split as _recorded

    state = load_checkpoint(model_path)
    if ds is None:
        sp = state.get("split")
        if isinstance(sp, dict) and "train" in sp and "validation" in sp:
            return [int(i) for i in sp["train"]], [int(i) for i in sp["validation"]]
        return None
    sp = _recorded(state, ds, model_path)
    return None if sp is None else (sp.train, sp.validation)


def _records_other_data(model_path, ds) -> bool:
    """True when the checkpoint records a split over a different data set than ``ds``."""
    from ..model.train import load_checkpoint, records_other_data

    return records_other_data(load_checkpoint(model_path), ds)


def _split_note(cfg, ds, args, mpath=None):
    """(train indices, held-out data set or indices, description of the split)."""
    from ..model.train import split_shapes

    rec = recorded_split(mpath, ds) if mpath is not None and not args.test_data else None
    if rec is not None and rec[1]:
        return rec[0], rec[1], "the split recorded in the checkpoint"
    other = mpath is not None and _records_other_data(mpath, ds)  # trained on another data set
    if args.test_data:
        from ..formats import load_dataset

        test = load_dataset(args.test_data)
        if not len(test):
            raise GrassError(f"--test-data {args.test_data}: the data set holds no shapes")
        return None, test, f"held-out shapes from {args.test_data}"
    if cfg.validation_fraction and not other:
        sp = split_shapes(ds, cfg.validation_fraction, cfg.seed)
        return sp.train, sp.validation, (f"the checkpoint's validation split (fraction {cfg.validation_fraction}, "
                                         f"seed {cfg.seed}, by shape; a run made with --val-group or "
                                         f"--val-indices is not recorded: pass --test-data)")
    if ds.metadata.get("kind") == "procedural":
        from .consistency import heldout_dataset

        seed = args.test_seed if args.test_seed is not None else int(ds.metadata.get("seed", 0)) + 1000
        if seed < 0 or args.test_per_category < 1:
            raise GrassError(f"out of range: --test-seed {seed} or --test-per-category {args.test_per_category} "
                             "(a seed ≥ 0 and at least 1 shape per category)")
        cats = [c.strip() for c in args.categories.split(",")] if args.categories else None
        test = heldout_dataset(ds, args.test_per_category, seed)
        if cats:
            test.shapes = [s for s in test.shapes if s.category in cats]
        trained = ("the data set's shapes (the checkpoint records its split over another data set, so which of "
                   "them it trained on is not known here)" if other else
                   "the data set (the checkpoint records no validation split, so the model trained on all of it)")
        return None, test, (f"training: {trained}; held-out: {len(test)} fresh procedural shapes "
                            f"({args.test_per_category} per category, generator seed {seed})")
    sp = split_shapes(ds, 0.2, 0)
    return sp.train, sp.validation, ("a fixed 20% split (seed 0); the checkpoint records no validation split, so "
                                     "the model may have trained on the held-out shapes")


def _f3(x) -> str:
    return "-" if x is None else f"{x:.3f}"


def _failed(codes) -> list[dict]:
    return [] if codes is None else [{"index": int(i), "reason": r} for i, r in codes.failed]


def _failed_json(codes) -> dict:
    """{"failed_shapes": the shapes whose hierarchy could not be inferred, left out of the figure
    ([{"index", "reason"}]; empty when none)}."""
    return {"failed_shapes": _failed(codes)}


def _cmd_consistency(args, model_path) -> int:
    import numpy as np

    from .consistency import consistency_by_category, summary
    from .descriptors import EvaluationError, compute_codes

    mpath, model, cfg, dpath, ds = _load(args, model_path)
    sel = _selection(args, ds)
    _need_labels(ds, sel, "consistency")
    train_idx, test, note = _split_note(cfg, ds, args, mpath)
    cats = [c.strip() for c in args.categories.split(",")] if args.categories else None
    if train_idx is not None:
        keep = set(train_idx)
        train_sel = [i for i in sel if i in keep]
    else:
        train_sel = sel
    if not train_sel:
        raise EvaluationError("no training shapes in the selection")
    train_codes = _codes(args, mpath, model, dpath, ds, train_sel)
    train = summary(consistency_by_category(train_codes, cats))
    if isinstance(test, list):
        held = [i for i in sel if i in set(test)]
        test_codes = _codes(args, mpath, model, dpath, ds, held) if held else None
    else:
        test_codes = compute_codes(model, test, search=_search(args), scorer=_scorer(args)[1])
    if test_codes is None:
        raise EvaluationError("no held-out shapes in the selection")
    tst = summary(consistency_by_category(test_codes, cats))
    per = {c: {"train": train["per_category"].get(c), "test": tst["per_category"].get(c)}
           for c in sorted(set(train["per_category"]) | set(tst["per_category"]))}
    res_random = _random_baseline(ds, train_sel, cats)
    res_rule = _rule_reference(ds, train_sel, held if isinstance(test, list) else test, cats)
    paper = [c for c in ("chair", "candelabra") if c in train["per_category"] and c in tst["per_category"]]
    res = {"train": train["c"], "test": tst["c"], "per_category": per, "split": note, **_search_json(args),
           "definition": "1 − mean binary entropy of the order of ℓ1, ℓ2 below ℓ over label triplets; "
                         "per category, averaged over categories (core/evaluation/consistency.py)",
           "without_ties": {"train": train["c_without_ties"], "test": tst["c_without_ties"],
                            "note": "diagnostic, not C: the entropy of the order among the parts that do not tie "
                                    "(the formula's P renormalised); C counts a mix of ties and orders as "
                                    "inconsistency"},
           # indices into the data set, and for fresh held-out shapes into those
           "failed_shapes": {"train": _failed(train_codes), "test": _failed(test_codes)}}
    if res_random is not None:
        res["random_hierarchies"] = res_random
    if res_rule is not None:
        res["rule_hierarchies"] = res_rule
    if paper:
        res["paper_categories"] = {
            "categories": paper,
            "train": float(np.mean([train["per_category"][c]["c"] for c in paper])),
            "test": float(np.mean([tst["per_category"][c]["c"] for c in paper]))}
    lines = [f"consistency C: train {res['train']:.3f}  held-out {res['test']:.3f}"
             + (f"  (random hierarchies of the same shapes: {res_random['c']:.3f})" if res_random else ""),
             *[f"rule without a model, {k.replace('_', ' ')}: train {v['train']:.3f}  held-out {v['test']:.3f}"
               for k, v in (res_rule or {}).items()],
             f"split: {note}",
             f"{'category':<12}{'train':>8}{'test':>8}{'ties':>8}{'train*':>9}{'test*':>8}"]
    for c, v in per.items():
        tr, te = v["train"], v["test"]
        lines.append(f"{c:<12}{tr['c'] if tr else float('nan'):>8.3f}{te['c'] if te else float('nan'):>8.3f}"
                     f"{tr['tie_fraction'] if tr else float('nan'):>8.2f}"
                     f"{_f3(tr and tr['c_without_ties']):>9}{_f3(te and te['c_without_ties']):>8}")
    lines.append(f"* without ties, a diagnostic beside C (the order among the parts that do not tie): "
                 f"train {_f3(train['c_without_ties'])}  held-out {_f3(tst['c_without_ties'])}")
    _emit(args, res, "\n".join(lines))

    def fig():
        from matplotlib.figure import Figure

        f = Figure(figsize=(1.5 + 1.2 * len(per), 3.0))
        ax = f.subplots()
        x = np.arange(len(per))
        ax.bar(x - 0.2, [v["train"]["c"] if v["train"] else 0 for v in per.values()], 0.4, label="train")
        ax.bar(x + 0.2, [v["test"]["c"] if v["test"] else 0 for v in per.values()], 0.4, label="held-out")
        ax.set_xticks(x, list(per))
        ax.set_ylim(0, 1)
        ax.set_ylabel("consistency C")
        ax.legend(fontsize=8)
        f.tight_layout()
        return f

    _plot(args, "consistency.png", fig)
    return 0


def _random_baseline(ds, indices, cats):
    """C of the data set's own first hierarchy per shape (for the procedural data set: merged at
    random), on the same shapes — what C is without a model; None when there are none."""
    from .consistency import consistency_of, given_trees

    res = consistency_of(given_trees(ds, indices), cats)
    if res is None:
        return None
    return res | {"what": "the data set's first stored hierarchy of each training shape (synthesised by random merging)"}


RULE_REFERENCES = {
    "smallest_first": (False, "symmetry merges first, then adjacency; the smallest parts (least summed box "
                              "diagonal) first: a perceptual bottom-up grouping"),
    "grow_largest": (True, "symmetry merges first, then adjacency; the merge covering the most parts first, "
                           "so one group grows a part at a time: a degenerate hierarchy that C rewards"),
}


def _rule_reference(ds, train_idx, test, cats):
    """C of :func:`~core.structure.synthesis.rule_hierarchy` (no model) on the training and the
    held-out shapes, for each rule of RULE_REFERENCES; None when it cannot be measured."""
    from .consistency import consistency_of, rule_trees

    out = {}
    for name, (grow, what) in RULE_REFERENCES.items():
        tr = consistency_of(rule_trees(ds, train_idx, grow), cats)
        te = consistency_of(rule_trees(*((ds, test) if isinstance(test, list) else (test, None)), grow), cats)
        if tr is None or te is None:
            return None
        out[name] = {"train": tr["c"], "test": te["c"],
                     "per_category": {c: {"train": tr["per_category"].get(c), "test": te["per_category"].get(c)}
                                      for c in sorted(set(tr["per_category"]) | set(te["per_category"]))},
                     "what": what + " (core.structure.synthesis.rule_hierarchy)"}
    return out


def _cmd_retrieval(args, model_path) -> int:
    from .d2 import d2_descriptors
    from .retrieval import pr_figure, retrieval_json, run_retrieval

    mpath, model, _, dpath, ds = _load(args, model_path)
    sel = _selection(args, ds)
    if not any(ds[i].subclass for i in sel):
        from .descriptors import EvaluationError

        raise EvaluationError("retrieval needs shapes with sub-classes (fine-grained classes within a category); "
                              "no selected shape has one (the default data set has them)")
    pairs: dict = {}
    for i in sel:
        if ds[i].subclass:
            key = (ds[i].category, ds[i].subclass)
            pairs[key] = pairs.get(key, 0) + 1
    if not any(n >= 2 for n in pairs.values()):  # said before the inference, not after it
        from .descriptors import EvaluationError

        raise EvaluationError("retrieval needs two shapes of one sub-class at least (a query and a match); the "
                              "selection has one of each — select more shapes (e.g. a larger --per-category)")
    codes = _codes(args, mpath, model, dpath, ds, sel)
    results = run_retrieval(codes, d2_descriptors(ds, list(codes.indices)))
    res = retrieval_json(results, len(codes)) | _search_json(args) | _failed_json(codes)
    lines = [f"{len(codes)} shapes; leave-one-out within each category, L2, nearest-neighbour sub-class",
             f"{'descriptor':<12}{'accuracy':>10}{'mAP':>8}  per category accuracy"]
    for name, r in results.items():
        per = "  ".join(f"{c} {v.accuracy:.3f}" for c, v in r.per_category.items())
        lines.append(f"{name:<12}{r.accuracy:>10.4f}{r.mean_average_precision:>8.4f}  {per}")
    _emit(args, res, "\n".join(lines))
    _plot(args, "retrieval_pr.png", lambda: pr_figure(results))
    return 0


def _cmd_partial(args, model_path) -> int:
    from .partial import evaluate_partial, partial_figure

    mpath, model, _, dpath, ds = _load(args, model_path)
    sel = _selection(args, ds)
    _need_labels(ds, sel, "partial matching")
    codes = _codes(args, mpath, model, dpath, ds, sel)
    r = evaluate_partial(codes, include_leaves=args.include_leaves)
    res = r.to_json() | _search_json(args) | _failed_json(codes)
    lines = [f"{r.queries} query subtrees; hit = same set of part labels; mean over categories",
             "  ".join(f"P@{k} {r.precision[k]:.3f}" for k in r.ks)]
    for c, v in r.per_category.items():
        lines.append(f"  {c:<12}" + "  ".join(f"P@{k} {v[f'precision_at_{k}']:.3f}" for k in r.ks)
                     + f"  ({v['queries']} queries)")
    _emit(args, res, "\n".join(lines))
    _plot(args, "partial.png", lambda: partial_figure(codes, r))
    return 0


MAX_POINTS = 8192  # per structure (grass eval recon samples 2048)
MAX_SETS = 10_000  # samples or references: their distance matrices grow with the square


def _cmd_generation(args, model_path) -> int:
    import numpy as np

    from ..model.train import split_shapes
    from .generation import GEN_POINTS, evaluate_generation, generation_figure

    bad = [f"{name} {v}" for name, v, ok in (("--seed", args.seed, args.seed >= 0),
                                               ("--points", args.points,
                                                args.points is None or 1 <= args.points <= MAX_POINTS),
                                               ("--samples", args.samples, 2 <= args.samples <= MAX_SETS),
                                               ("--references", args.references, 2 <= args.references <= MAX_SETS))
           if not ok]
    if bad:
        raise GrassError(f"out of range: {', '.join(bad)} (a seed ≥ 0, 1 to {MAX_POINTS} points, 2 to {MAX_SETS} "
                         "samples and references)")
    mpath, model, cfg, dpath, ds = _load(args, model_path)
    sel = _selection(args, ds)
    rec = recorded_split(mpath, ds)
    if rec is not None or (cfg.validation_fraction and not _records_other_data(mpath, ds)):
        # compare with the shapes the model trained on
        train = set(rec[0] if rec is not None else split_shapes(ds, cfg.validation_fraction, cfg.seed).train)
        sel = [i for i in sel if i in train]
    sel = [i for i in sel if ds[i].parts is not None or ds[i].hierarchy is not None]
    rng = np.random.default_rng(args.seed)
    order = rng.permutation(sel).tolist()
    ref_idx, other_idx = sorted(order[:args.references]), sorted(order[args.references:args.references + args.samples])

    def boxes_of(i):
        return ds[i].part_boxes() if ds[i].parts is not None else ds[i].hierarchy.expanded_boxes()

    refs = [boxes_of(i) for i in ref_idx]
    points = args.points or GEN_POINTS
    r, samples = evaluate_generation(model, refs, args.samples, args.seed, points, spread=args.spread)
    res = r.to_json()
    res["spread"] = args.spread
    if args.baselines:
        from .generation import compare_sets, reconstructions

        if len(other_idx) < 2:
            raise GrassError("--baselines needs training shapes beyond the references")
        res["baselines"] = {
            "training_shapes": compare_sets([boxes_of(i) for i in other_idx], refs, points, args.seed).to_json(),
            "reconstructions": compare_sets(reconstructions(model, [ds[i].hierarchy for i in other_idx
                                                                    if ds[i].hierarchy is not None]),
                                            refs, points, args.seed).to_json()}
    lines = [f"{r.samples} samples (spread {args.spread}) vs {r.references} training shapes (box Chamfer, {r.points} points)",
             f"coverage {r.coverage:.3f}  MMD {r.mmd:.4f}  1-NN accuracy {r.one_nn_accuracy:.3f} (0.5 is best)",
             f"connected, no interpenetration: {r.connected_fraction:.3f} of samples "
             f"({r.reference_connected_fraction:.3f} of training shapes)"]
    for name, b in res.get("baselines", {}).items():
        lines.append(f"  {name:<18} coverage {b['coverage']:.3f}  MMD {b['mmd']:.4f}  1-NN accuracy "
                     f"{b['one_nn_accuracy']:.3f}  connected {b['connected_fraction']:.3f}")
    _emit(args, res, "\n".join(lines))
    _plot(args, "generation.png", lambda: generation_figure(r, samples))
    return 0
