"""Reconstruction metrics between two structures (``grass eval recon``)."""
from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree

from ..box import OrientedBox
from ..hierarchy import Hierarchy

CHAMFER_POINTS = 2048


def sample_boxes(boxes: list[OrientedBox], n: int = CHAMFER_POINTS, seed: int = 0) -> np.ndarray:
    """(n, 3) points sampled by area on the union of the boxes' surfaces."""
    if not boxes:
        raise ValueError("no boxes to sample")
    areas = np.array([b.surface_area for b in boxes])
    rng = np.random.default_rng(seed)
    if areas.sum() <= 0:
        return np.repeat(np.array([b.center for b in boxes]), n // len(boxes) + 1, axis=0)[:n]
    counts = rng.multinomial(n, areas / areas.sum())
    return np.concatenate([b.sample_surface(k, rng) for b, k in zip(boxes, counts) if k])


def box_chamfer(a: list[OrientedBox], b: list[OrientedBox], n: int = CHAMFER_POINTS, seed: int = 0) -> float:
    """StructureNet's box Chamfer distance: n points by area on each union of boxes, the mean of
    the two directed mean nearest-neighbour distances (not squared)."""
    pa, pb = sample_boxes(a, n, seed), sample_boxes(b, n, seed + 1)
    da, _ = cKDTree(pb).query(pa)
    db, _ = cKDTree(pa).query(pb)
    return float(0.5 * (da.mean() + db.mean()))


def center_error(a: list[OrientedBox], b: list[OrientedBox]) -> float:
    """Mean distance between box centers matched one-to-one (Hungarian); with different counts,
    the smaller set is matched and the extra boxes are left out."""
    ca = np.array([x.center for x in a])
    cb = np.array([x.center for x in b])
    cost = np.linalg.norm(ca[:, None] - cb[None], axis=2)
    r, c = linear_sum_assignment(cost)
    return float(cost[r, c].mean())


def topology_equal(a: Hierarchy, b: Hierarchy) -> bool:
    """The node-type sequences (post-order) are equal."""
    return [n.type for n in a.post_order()] == [n.type for n in b.post_order()]
