"""The §7 greedy hierarchy search with and without the node prior, with and without the
symmetry-preserving constraint (the evaluations' default): time per shape; with ``--sweep``, also
one sequential sweep of ``grass train prior``'s co-inference (core.model.prior._sweep).

Run by hand:  python benchmarks/search_prior.py [--shapes 200] [--threads 2] [--sweep]
Shapes: every (1000 / N)-th shape of the default data set; model and prior: the shipped ones.
The sweep: the first N training shapes of the shipped model, starting from the hierarchies the
shipped prior infers for them (near the build's fixed point, as the late sweeps are), searched
against the other shapes' nodes at the shipped prior's bandwidth and weight; it reports the time
per shape and what making each shape's prior of the other shapes' nodes costs on its own.
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from core.assets import DEFAULT_DATASET, DEFAULT_MODEL
from core.evaluation.cli import recorded_split
from core.formats import load_dataset
from core.model.evaluate import layout_of
from core.model.infer import infer_hierarchy
from core.model.prior import _internal_codes, _sweep, _SweepBank, default_prior
from core.model.train import load_model


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--shapes", type=int, default=200)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--sweep", action="store_true", help="also time one co-inference sweep over N training shapes")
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
    if args.sweep:
        sweep(model, prior, ds, args.shapes)


def sweep(model, prior, ds, shapes: int) -> None:
    train = recorded_split(DEFAULT_MODEL, ds)[0][:shapes]
    layouts = [layout_of(ds[i]) for i in train]
    search = {"beam": 1, "symmetric": True}
    own = [_internal_codes(model, [infer_hierarchy(model, *lay, prior=prior, **search).hierarchy]) for lay in layouts]
    bank = _SweepBank(list(own), prior.bandwidth, prior.weight)
    t = time.perf_counter()
    for k in range(len(own)):  # what a sweep adds per shape: shape k's prior of the others' nodes
        bank.without(k).penalty(own[k][:1])
    t_view = time.perf_counter() - t
    t = time.perf_counter()
    changed = _sweep(model, layouts, own, prior.bandwidth, prior.weight, search, np.random.default_rng(0))
    t_sweep = time.perf_counter() - t
    print(f"co-inference sweep of {len(layouts)} training shapes ({sum(len(o) for o in own)} nodes in its bank, "
          f"{changed} hierarchies changed): {1e3 * t_sweep / len(layouts):.1f} ms per shape, of which making each "
          f"shape's prior of the other shapes' nodes {1e3 * t_view / len(layouts):.2f} ms")


if __name__ == "__main__":
    main()
