"""One step of the adversarial stage (``grass train gan``, core.model.gan.train_gan): time per step
for a few batch sizes and candidate counts, on the default data set's training shapes and the
shipped model.

Run by hand:  python benchmarks/gan_step.py [--steps 40] [--threads 2]
A step decodes every candidate hierarchy of every code of the batch (one batched teacher-forced
decode and one batched discriminator pass, no gradients), then the kept hierarchies, the real
batch and the autoencoder's loss on it with gradients. Each figure is the mean over --steps
steps (the pool of hierarchies, built once before the first step, is timed apart; checkpoint
writing is not timed).
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import torch

from core.assets import DEFAULT_DATASET, DEFAULT_MODEL
from core.formats import load_dataset
from core.model.gan import GanConfig, _pool, gan_shapes, train_gan
from core.model.train import load_checkpoint, load_model


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    ds = load_dataset(DEFAULT_DATASET)
    ae, _ = load_model(DEFAULT_MODEL)
    shapes = gan_shapes(ds, load_checkpoint(DEFAULT_MODEL), None, DEFAULT_MODEL)
    t = time.perf_counter()
    _pool(ae, ds, shapes, 8)
    print(f"pool of {len(shapes)} shapes' hierarchies: {time.perf_counter() - t:.2f} s")
    for batch, near, rand in ((32, 4, 4), (32, 1, 0), (64, 4, 4), (32, 8, 8)):
        with tempfile.TemporaryDirectory() as tmp:
            cfg = GanConfig(steps=args.steps, batch_size=batch, candidates=near, random_candidates=rand,
                            save_every=args.steps)
            state = train_gan(ds, DEFAULT_MODEL, Path(tmp) / "run", cfg, progress=False)
        h = state["gan"]["history"]
        per = h[-1]["seconds"] / args.steps
        print(f"batch {batch:3d}, candidates {near} near + {rand} random: {1000 * per:6.1f} ms per step "
              f"({1000 * per / batch:.2f} ms per code; {args.threads} threads)")


if __name__ == "__main__":
    main()
