"""How long a short model call waits while a worker fits codes: the GUI thread's encode and
decode of one shape (what setting A or B, or a slider step, does) against a worker running
``Studio.refined_codes`` (the code fit of an interpolation end point), with Studio's fair lock and,
for comparison, with a plain ``threading.Lock`` in its place.

    python benchmarks/model_lock.py [--fits 3] [--threads 2]
"""
from __future__ import annotations

import argparse
import sys
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def measure(studio, hierarchies, fits: int) -> np.ndarray:
    """Latencies (s) of encode + decode on this thread while a worker runs ``fits`` code fits."""
    def work():
        for _ in range(fits):
            studio.refined_codes(hierarchies[:1])

    worker = threading.Thread(target=work)
    worker.start()
    lat = []
    while worker.is_alive():
        t = time.perf_counter()
        studio.decode(studio.encode(hierarchies[1:2]))
        lat.append(time.perf_counter() - t)
        time.sleep(0.02)  # a user's pace: one call every 20 ms
    worker.join()
    return np.array(lat)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--fits", type=int, default=3, help="code fits the worker runs per measurement")
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    if args.fits < 1 or args.threads < 1:
        raise SystemExit("--fits and --threads must be at least 1")
    import torch

    from core.assets import DEFAULT_DATASET, DEFAULT_MODEL
    from core.formats import load_dataset
    from core.studio import Studio

    sys.setswitchinterval(0.001)  # as the app sets it
    torch.set_num_threads(args.threads)
    studio = Studio.load(DEFAULT_MODEL)
    ds = load_dataset(DEFAULT_DATASET, max_hierarchies=1)
    hs = [ds[i].hierarchy for i in range(2)]
    studio.decode(studio.encode(hs))  # warm up
    idle = []
    for _ in range(20):
        t = time.perf_counter()
        studio.decode(studio.encode(hs[1:2]))
        idle.append(time.perf_counter() - t)
    print(f"encode + decode of one shape, idle: median {1e3 * np.median(idle):.1f} ms ({args.threads} threads)")
    fair = studio._lock
    for name, lock in (("plain threading.Lock", threading.Lock()), ("Studio's fair lock", fair)):
        studio._lock = lock
        lat = measure(studio, hs, args.fits)
        p = 1e3 * np.percentile(lat, [50, 90, 99, 100])
        print(f"while a worker fits codes, {name}: median {p[0]:.1f}, 90% {p[1]:.1f}, 99% {p[2]:.1f}, "
              f"worst {p[3]:.1f} ms ({len(lat)} calls)")
    studio._lock = fair


if __name__ == "__main__":
    main()
