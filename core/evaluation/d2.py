"""The structure-free baseline descriptor: Osada et al.'s D2 shape distribution.

Points are sampled by area on the union of a shape's part boxes (the same sampling as the box
Chamfer distance); the descriptor is the histogram of all pairwise point distances, divided by
their mean (scale invariance), over ``[0, D2_RANGE]`` in ``bins`` bins, normalised to sum 1. It
sees the whole shape's geometry but no parts, hierarchy or symmetry.
"""
from __future__ import annotations

from typing import Callable

import numpy as np
from scipy.spatial.distance import pdist

from ..dataset import DataSet
from ..model.metrics import sample_boxes

D2_BINS = 64
D2_POINTS = 512
D2_RANGE = 3.0


def d2_histogram(points: np.ndarray, bins: int = D2_BINS) -> np.ndarray:
    """points (P, 3) → (bins,) normalised histogram of pairwise distances / their mean."""
    d = pdist(np.asarray(points, dtype=float))
    mean = d.mean() if len(d) and d.mean() > 0 else 1.0
    h, _ = np.histogram(d / mean, bins=bins, range=(0.0, D2_RANGE))
    return h / max(h.sum(), 1)


def d2_descriptors(ds: DataSet, indices: list[int], bins: int = D2_BINS, points: int = D2_POINTS,
                   progress: Callable[[int, int], None] | None = None) -> np.ndarray:
    """(S, bins) D2 descriptors of the shapes ``indices`` (seeded by the shape index);
    ``progress(done, total)`` after each shape (it may raise to stop)."""
    out = np.zeros((len(indices), bins))
    for k, i in enumerate(indices):
        s = ds[int(i)]
        boxes = s.part_boxes() if s.parts is not None else s.hierarchy.expanded_boxes()
        out[k] = d2_histogram(sample_boxes(boxes, points, seed=int(i)), bins)
        if progress:
            progress(k + 1, len(indices))
    return out
