"""Time `grass dataset make` with the defaults (the paper's 1,000 shapes, 20 hierarchies each).

Run by hand:  python benchmarks/dataset_make.py [--workers N]
Prints the wall time of the whole build and the time per shape of each stage on one process.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from core.procedural import CATEGORIES, generate
from core.procedural.dataset import make_dataset
from core.structure.analyze import analyze_meshes
from core.structure.synthesis import synthesize_hierarchies


def stages(n: int = 20) -> None:
    for cat in CATEGORIES:
        tg, ta, ts = [], [], []
        for i in range(n):
            t0 = time.perf_counter()
            g = generate(cat, i, 0)
            t1 = time.perf_counter()
            a = analyze_meshes(g.meshes)
            t2 = time.perf_counter()
            synthesize_hierarchies(a.boxes, a.adjacency, a.symmetries, 20, seed=i)
            t3 = time.perf_counter()
            tg.append(t1 - t0), ta.append(t2 - t1), ts.append(t3 - t2)
        print(f"{cat:<11} generate {1e3 * np.mean(tg):6.1f} ms  analyse {1e3 * np.mean(ta):6.1f} ms  "
              f"synthesise 20 {1e3 * np.mean(ts):6.1f} ms  (per shape, one process)")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--workers", type=int, default=None)
    args = ap.parse_args()
    stages()
    t = time.perf_counter()
    ds = make_dataset(workers=args.workers)
    dt = time.perf_counter() - t
    import os

    workers = args.workers if args.workers is not None else min(os.cpu_count() or 1, 4)
    print(f"full default data set: {len(ds)} shapes, {sum(len(s.hierarchies) for s in ds)} hierarchies "
          f"in {dt:.1f} s ({workers} worker processes)")


if __name__ == "__main__":
    main()
