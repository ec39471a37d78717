"""One sequential sweep of ``grass train prior``'s co-inference (core.model.prior._sweep): time per
shape, the search's part of it, and what making each shape's prior of the other shapes' nodes costs.

Run by hand:  python benchmarks/prior_sweep.py [--shapes 300] [--threads 2]
Shapes: the first N training shapes of the shipped model; their starting nodes: the hierarchies the
shipped prior infers for them (near the build's fixed point, as the late sweeps are). The sweep
searches against the other shapes' nodes at the shipped prior's bandwidth and weight.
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
    ap.add_argument("--shapes", type=int, default=300)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    model, _ = load_model(DEFAULT_MODEL)
    prior = default_prior(DEFAULT_MODEL)
    if prior is None:
        raise SystemExit(f"no node prior beside {DEFAULT_MODEL}; build it with: grass train prior")
    ds = load_dataset(DEFAULT_DATASET, max_hierarchies=1)
    train = recorded_split(DEFAULT_MODEL, ds)[0][:args.shapes]
    layouts = [layout_of(ds[i]) for i in train]
    search = {"beam": 1, "symmetric": True}
    own = [_internal_codes(model, [infer_hierarchy(model, *lay, prior=prior, **search).hierarchy]) for lay in layouts]
    nodes = sum(len(o) for o in own)
    t = time.perf_counter()
    for lay in layouts:  # the search alone, against the whole bank
        infer_hierarchy(model, *lay, prior=prior, **search)
    t_search = time.perf_counter() - t
    bank = _SweepBank(list(own), prior.bandwidth, prior.weight)
    t = time.perf_counter()
    for k in range(len(own)):  # what a sweep adds per shape: shape k's prior of the others' nodes
        bank.without(k).penalty(own[k][:1])
    t_view = time.perf_counter() - t
    t = time.perf_counter()
    changed = _sweep(model, layouts, own, prior.bandwidth, prior.weight, search, np.random.default_rng(0))
    t_sweep = time.perf_counter() - t
    print(f"{len(layouts)} shapes, {nodes} nodes in the sweep's bank; {changed} hierarchies changed")
    print(f"sweep: {1e3 * t_sweep / len(layouts):.1f} ms per shape; the search alone with the shipped prior "
          f"({len(prior.codes)} codes): {1e3 * t_search / len(layouts):.1f} ms per shape; the prior of the other shapes' nodes: "
          f"{1e3 * t_view / len(layouts):.2f} ms per shape")


if __name__ == "__main__":
    main()
