"""Hierarchy inference quality: reconstruction error of the inferred hierarchy against the best
of the shape's synthesised training hierarchies (the issue's bound: within 1.5×), measured two ways:
the teacher-forced error per leaf that inference scores with (the checkpoint's box error), and the
box Chamfer distance of the free decode of each tree's refined code to the shape's parts (what
reconstruction delivers; ``--no-chamfer`` skips it).

Run by hand:  python benchmarks/infer_quality.py --model RUN/last.pt [--data assets/default_dataset.npz] [--shapes 100]
              [--beam B] [--score forest|subtree] [--lookahead] [--threads 2]
(``--score subtree --lookahead`` is the original greedy two-step search; the subtree score is
greedy, so --beam does not apply to it.)
Uses the shapes the run held out for validation when its config has a validation fraction,
else every 10th shape.
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from core.assets import DEFAULT_DATASET
from core.formats import load_dataset
from core.model.evaluate import layout_of
from core.model.infer import infer_hierarchy
from core.model.metrics import box_chamfer
from core.model.plan import collate, plan_tree
from core.model.refine import refine_codes
from core.box import boxes_from_array
from core.model.train import load_model, split_shapes


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", required=True)
    ap.add_argument("--data", default=str(DEFAULT_DATASET))
    ap.add_argument("--shapes", type=int, default=100)
    ap.add_argument("--beam", type=int, default=None, help="search width (default: infer_hierarchy's)")
    ap.add_argument("--score", choices=("forest", "subtree"), default="forest")
    ap.add_argument("--lookahead", action="store_true", help="two-step lookahead")
    ap.add_argument("--no-chamfer", action="store_true", help="skip the free-decode Chamfer ratio")
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    if args.beam is not None and args.beam < 1:
        raise SystemExit("--beam must be at least 1")
    if args.score == "subtree" and args.beam not in (None, 1):
        print("note: --score subtree is the greedy search (one forest); --beam is ignored", flush=True)
    torch.set_num_threads(max(1, args.threads))
    model, cfg = load_model(args.model)
    ds = load_dataset(args.data)
    held = split_shapes(ds, cfg.validation_fraction, cfg.seed).validation if cfg.validation_fraction else \
        list(range(0, len(ds), 10))
    held = held[: args.shapes]
    kw = {"score": args.score, "lookahead": args.lookahead} | ({"beam": args.beam} if args.beam else {})
    ratios, times, cham = [], [], []
    for i in held:
        s = ds[i]
        boxes, adj, syms = layout_of(s)
        t = time.perf_counter()
        inf = infer_hierarchy(model, boxes, adj, syms, **kw).hierarchy
        times.append(time.perf_counter() - t)
        errs = model.recon_errors(collate([plan_tree(h, subtrees=False) for h in [inf] + s.hierarchies]))
        ratios.append(errs[0] / max(errs[1:].min(), 1e-12))
        if not args.no_chamfer:
            target = boxes_from_array(s.parts)
            dec = model.decode(refine_codes(model, [inf] + s.hierarchies, None, cfg.loss))
            ch = np.array([box_chamfer(target, d.expanded_boxes(), seed=0) for d in dec])
            cham.append(ch[0] / max(ch[1:].min(), 1e-12))
    r = np.array(ratios)
    print(f"{len(r)} held-out shapes: inferred / best synthesised teacher-forced error — median {np.median(r):.2f}, "
          f"within 1.5x: {(r <= 1.5).mean():.1%}; inference {1e3 * np.median(times):.0f} ms median")
    if cham:
        c = np.array(cham)
        print(f"  free decode of refined codes, box Chamfer — median {np.median(c):.2f}, within 1.5x: "
              f"{(c <= 1.5).mean():.1%}, worst {c.max():.2f}")


if __name__ == "__main__":
    main()
