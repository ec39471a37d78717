"""Adjacency of parts: pairs whose surfaces come within a tolerance relative to the shape's size."""
from __future__ import annotations

import numpy as np

from ..box import OrientedBox, box_distance
from .surface import SampledParts

#: Contact tolerance as a fraction of the shape's longest extent (0.0154 at extent 1.4).
ADJACENCY_TOLERANCE = 0.011


def shape_extent(points_or_boxes) -> float:
    """Longest extent of a shape from its sample points (list of (N, 3)) or boxes."""
    if points_or_boxes and isinstance(points_or_boxes[0], OrientedBox):
        pts = np.concatenate([b.corners() for b in points_or_boxes])
    else:
        pts = np.concatenate(points_or_boxes)
    return float(np.ptp(pts, axis=0).max())


def mesh_adjacency(samples: SampledParts, tolerance: float = ADJACENCY_TOLERANCE) -> list[tuple[int, int]]:
    """Sorted pairs (i < j) of parts whose sampled surfaces come within ``tolerance · extent``."""
    tau = tolerance * shape_extent(samples.points)
    return sorted((i, j) for i, j in samples.candidate_pairs(tau) if samples.distance(i, j, upper=2 * tau) <= tau)


def box_adjacency(boxes: list[OrientedBox], tolerance: float = 0.03) -> list[tuple[int, int]]:
    """Pairs of boxes whose solids come within ``tolerance · extent`` (for box-only inputs such as
    the GRASS release's flat boxes, whose boxes only approximate the parts)."""
    if len(boxes) < 2:
        return []
    tau = tolerance * shape_extent(boxes)
    corners = np.array([b.corners() for b in boxes])
    lo, hi = corners.min(axis=1) - tau / 2, corners.max(axis=1) + tau / 2
    near = np.all((lo[:, None] <= hi[None]) & (lo[None] <= hi[:, None]), axis=2)
    out = []
    for i, j in zip(*np.nonzero(np.triu(near, 1))):
        if box_distance(boxes[i], boxes[j]) <= tau:
            out.append((int(i), int(j)))
    return out
