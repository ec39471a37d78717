"""The §7 greedy hierarchy search with and without the node prior, with and without the
symmetry-preserving constraint (the evaluations' default): time per shape.

Run by hand:  python benchmarks/search_prior.py [--shapes 200] [--threads 2]
Shapes: every (1000 / N)-th shape of the default data set; model and prior: the shipped ones.
"""
from __future__ import annotations

import argparse
import time

import torch

from core.assets import DEFAULT_DATASET, DEFAULT_MODEL
from core.formats import load_dataset
from core.model.evaluate import layout_of
from core.model.infer import infer_hierarchy
from core.model.prior import default_prior
from core.model.train import load_model


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--shapes", type=int, default=200)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    model, _ = load_model(DEFAULT_MODEL)
    prior = default_prior(DEFAULT_MODEL)
    if prior is None:
        raise SystemExit(f"no node prior beside {DEFAULT_MODEL}; build it with: grass train prior")
    ds = load_dataset(DEFAULT_DATASET, max_hierarchies=1)
    step = max(1, len(ds) // args.shapes)
    layouts = [layout_of(ds[i]) for i in range(0, len(ds), step)][:args.shapes]
    parts = sum(len(b) for b, _, _ in layouts) / len(layouts)
    prior.nll(prior.codes[:1])  # build the index once, as a long run would
    with_prior = f"with prior ({len(prior.codes)} codes, bandwidth {prior.bandwidth:.3f})"
    for sym in (False, True):
        for name, p in (("without prior", None), (with_prior, prior)):
            t = time.perf_counter()
            for b, a, s in layouts:
                infer_hierarchy(model, b, a, s, beam=1, prior=p, symmetric=sym)
            dt = time.perf_counter() - t
            print(f"greedy search, {'symmetric' if sym else 'unconstrained'}, {name}: "
                  f"{1e3 * dt / len(layouts):.1f} ms per shape "
                  f"({len(layouts)} shapes, {parts:.1f} parts on average, {args.threads} threads)")


if __name__ == "__main__":
    main()
