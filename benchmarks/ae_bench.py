"""Autoencoder speed: batched vs per-node training epochs, free decoding, hierarchy inference.

Run by hand:  python benchmarks/ae_bench.py [--trees 2460] [--threads 2]
The data are the shared GRASS chairs, repeated to --trees trees (the port's 2,460 for scale).
Training epochs are timed on a fresh model (best of 3 batched epochs; the per-node epoch, minutes
long, is one pass over --reference-trees trees, scaled); decoding and hierarchy inference on the
shipped model (assets/ae.pt), whose decodes have as many boxes as real shapes.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch

from core.formats import read_grass_folder
from core.model.config import LossWeights
from core.model.grassae import GrassAE
from core.model.infer import infer_hierarchy
from core.model.plan import collate, plan_tree
from core.model.reference import reference_epoch
from core.procedural import generate
from core.structure.analyze import analyze_meshes

CHAIRS = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "grass_chairs"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--trees", type=int, default=2460)
    ap.add_argument("--batch-size", type=int, default=256)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--reference-trees", type=int, default=300, help="per-node epoch is timed on this many")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    base = read_grass_folder(CHAIRS)
    trees = [base[i % len(base)] for i in range(args.trees)]
    w = LossWeights()
    torch.manual_seed(0)
    model = GrassAE()
    opt = torch.optim.Adam(model.parameters(), 1e-3)
    t = time.perf_counter()
    plans = [plan_tree(h) for h in trees]
    t_plan = time.perf_counter() - t
    rng = np.random.default_rng(0)
    times = []
    for _ in range(3):
        t = time.perf_counter()
        order = rng.permutation(len(plans))
        for k in range(0, len(order), args.batch_size):
            loss = model.loss(collate([plans[i] for i in order[k:k + args.batch_size]]), w)["total"]
            opt.zero_grad()
            loss.backward()
            opt.step()
        times.append(time.perf_counter() - t)
    batched = min(times)
    ref_trees = trees[: args.reference_trees]
    t = time.perf_counter()
    reference_epoch(model, ref_trees, w, opt, args.batch_size, rng)
    per_node = (time.perf_counter() - t) * len(trees) / len(ref_trees)
    print(f"index plans (once per tree): {t_plan:.2f} s for {len(trees)} trees")
    print(f"batched epoch:  {batched:.3f} s for {len(trees)} trees (best of 3)")
    print(f"per-node epoch: {per_node:.2f} s (one pass over {len(ref_trees)} trees, scaled)")
    print(f"speed-up: {per_node / batched:.1f}x")

    from core.assets import DEFAULT_MODEL
    from core.model.train import load_model

    model, _ = load_model(DEFAULT_MODEL)  # trained: its decodes are whole shapes
    with torch.no_grad():
        mu, _ = model.encode(collate([plan_tree(h, subtrees=False) for h in base]))
    z = np.resize(np.asarray(mu), (1000, model.n))  # the chairs' codes, repeated to a batch of 1000
    ts = []
    for _ in range(3):
        t = time.perf_counter()
        out = model.decode(z)
        ts.append(time.perf_counter() - t)
    boxes = np.mean([h.expanded_count() for h in out])
    print(f"free decoding (shipped model): {1e3 * min(ts) / len(z):.3f} ms per code (batch of {len(z)} chair codes, "
          f"{boxes:.1f} boxes per decode, best of 3)")

    g = generate("chair", 0, 0)  # an armchair
    while len(g.parts) != 12:
        g = generate("chair", int(g.params["index"]) + 5, 0)
    a = analyze_meshes(g.meshes)
    ts = []
    for _ in range(5):
        t = time.perf_counter()
        infer_hierarchy(model, a.boxes, a.adjacency, a.symmetries)
        ts.append(time.perf_counter() - t)
    print(f"hierarchy inference (shipped model, beam search), {len(a.boxes)}-part chair ({g.subclass}): "
          f"{1e3 * np.median(ts):.0f} ms (median of 5)")


if __name__ == "__main__":
    main()
