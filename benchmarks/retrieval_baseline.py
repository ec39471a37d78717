"""Box Chamfer of the nearest-training-shape baseline (what a decoder must beat to generalise).

Run by hand:  python benchmarks/retrieval_baseline.py [--data PATH] [--train 0:240] [--test 240:300]
For each test shape, the training shape with the smallest box Chamfer distance is "retrieved";
prints the mean of those distances and, for scale, the distance between two samplings of one shape.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from core.formats import load_dataset
from core.model.metrics import box_chamfer

CHAIRS = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "grass_chairs"


def _range(text):
    a, b = text.split(":")
    return range(int(a), int(b))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=str(CHAIRS))
    ap.add_argument("--train", default="0:240")
    ap.add_argument("--test", default="240:300")
    args = ap.parse_args()
    ds = load_dataset(args.data)
    train = [ds[i].hierarchy.expanded_boxes() for i in _range(args.train)]
    best, self_d = [], []
    for i in _range(args.test):
        q = ds[i].hierarchy.expanded_boxes()
        best.append(min(box_chamfer(q, t, seed=i) for t in train))
        self_d.append(box_chamfer(q, q, seed=i))
    print(f"retrieval baseline box Chamfer: {np.mean(best):.4f} (shape units, not squared, as "
          f"grass eval recon reports it) over {len(best)} test shapes, each against its nearest of {len(train)} "
          "training shapes")
    print(f"two samplings of the same shape: {np.mean(self_d):.4f} (the floor of the measure)")


if __name__ == "__main__":
    main()
