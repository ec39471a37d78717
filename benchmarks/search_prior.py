"""The §7 greedy hierarchy search with and without the node prior, with and without the
symmetry-preserving constraint (the evaluations' default): time per shape; with ``--sweep``, also
one sequential sweep of ``grass train prior``'s co-inference (core.model.prior._sweep).

Run by hand:  python benchmarks/search_prior.py [--shapes 200] [--threads 2] [--repeat 3] [--sweep]
    [--lookahead] [--unconstrained-prior PATH]
Shapes: N shapes spread evenly over the default data set (all five categories for any N); model
and prior: the shipped ones. Each figure is the median (and the fastest) of --repeat passes. The
shipped prior was built with the symmetric search; the unconstrained search is scored with it too
unless --unconstrained-prior names one built with ``grass train prior --no-symmetric --out PATH``
(as the README's unconstrained figures were). ``--lookahead`` adds the two-step lookahead search.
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
    ap.add_argument("--repeat", type=int, default=3, help="passes per figure (median and fastest reported)")
    ap.add_argument("--lookahead", action="store_true", help="also time the two-step lookahead search")
    ap.add_argument("--unconstrained-prior", metavar="PATH",
                    help="the prior for the unconstrained search (default: the shipped, symmetric one)")
    ap.add_argument("--sweep", action="store_true", help="also time one co-inference sweep over N training shapes")
    args = ap.parse_args()
    if args.shapes < 1 or args.repeat < 1 or args.threads < 1:
        raise SystemExit("--shapes, --repeat and --threads must be at least 1")
    torch.set_num_threads(args.threads)
    model, _ = load_model(DEFAULT_MODEL)
    prior = default_prior(DEFAULT_MODEL)
    if prior is None:
        raise SystemExit(f"no node prior beside {DEFAULT_MODEL}; build it with: grass train prior")
    free_prior = prior
    if args.unconstrained_prior:
        from core.model.prior import load_prior

        free_prior = load_prior(args.unconstrained_prior)
    ds = load_dataset(DEFAULT_DATASET, max_hierarchies=1)
    pick = np.unique(np.linspace(0, len(ds) - 1, min(args.shapes, len(ds))).round().astype(int))
    layouts = [layout_of(ds[int(i)]) for i in pick]
    parts = sum(len(b) for b, _, _ in layouts) / len(layouts)
    for p in {id(prior): prior, id(free_prior): free_prior}.values():
        p.nll(p.codes[:1])  # build the index once, as a long run would
    print(f"{len(layouts)} shapes ({parts:.1f} parts on average), {args.threads} threads, median (fastest) of "
          f"{args.repeat} passes; the unconstrained search's prior: "
          f"{args.unconstrained_prior or 'the shipped one, built for the symmetric search'}")
    runs = [(sym, False) for sym in (False, True)] + ([(True, True)] if args.lookahead else [])
    for sym, look in runs:
        p_with = prior if sym else free_prior
        for name, p in (("without prior", None), (f"with prior ({len(p_with.codes)} codes, bandwidth "
                                                 f"{p_with.bandwidth:.3f})", p_with)):
            times = []
            for _ in range(args.repeat):
                t = time.perf_counter()
                for b, a, s in layouts:
                    infer_hierarchy(model, b, a, s, beam=1, prior=p, symmetric=sym, lookahead=look)
                times.append(1e3 * (time.perf_counter() - t) / len(layouts))
            what = ("symmetric" if sym else "unconstrained") + (", two-step lookahead" if look else "")
            print(f"greedy search, {what}, {name}: {np.median(times):.1f} ({min(times):.1f}) ms per shape")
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
