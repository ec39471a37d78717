"""Structure analysis measured against a generator's ground truth (procedural data sets)."""
from __future__ import annotations

from collections import defaultdict

import numpy as np

from ..box import OrientedBox, boxes_from_array
from ..dataset import DataSet
from ..symmetry import Symmetry


def _truth_symmetry(d: dict) -> Symmetry:
    return Symmetry.from_vector(np.asarray(d["vector"], float), np.zeros(3))


def congruent_boxes_equal(a: OrientedBox, b: OrientedBox, rel: float = 0.01) -> bool:
    """Box ``a`` (already mapped by the symmetry) equals box ``b`` within ``rel`` of b's size:
    centers, lengths, and every axis whose length is not tied with another."""
    size = max(b.lengths.max(), 1e-12)
    if np.linalg.norm(a.center - b.center) > rel * size:
        return False
    if np.abs(np.sort(a.lengths) - np.sort(b.lengths)).max() > rel * size:
        return False
    for k in range(3):
        if any(abs(a.lengths[k] - a.lengths[m]) <= rel * size for m in range(3) if m != k):
            continue
        m = int(np.argmin(np.abs(b.lengths - a.lengths[k])))
        # the axis ends may move by at most rel·size: |sin angle| · length/2 ≤ rel·size
        sin = np.linalg.norm(np.cross(a.axes[k], b.axes[m]))
        if sin * a.lengths[k] / 2 > rel * size:
            return False
    return True


def evaluate_analysis(ds: DataSet) -> dict:
    """Per category: symmetry-group precision / recall (a group counts when its member set and
    type match), adjacency precision / recall / F1, and the fraction of congruent part pairs
    whose fitted boxes agree within 1 % of their size."""
    acc = defaultdict(lambda: defaultdict(int))
    for s in ds.shapes:
        truth = s.metadata.get("truth")
        if truth is None:
            continue
        c = acc[s.category or ""]
        c["shapes"] += 1
        gt = {(t["kind"], frozenset(o)) for t in truth["symmetries"] for o in t["orbits"]}
        det = {(d["kind"], frozenset(o)) for d in s.metadata.get("symmetries", []) for o in d["orbits"]}
        c["sym_tp"] += len(gt & det)
        c["sym_gt"] += len(gt)
        c["sym_det"] += len(det)
        ga = {tuple(e) for e in truth["adjacency"]}
        da = {tuple(e) for e in s.metadata.get("adjacency", [])}
        c["adj_tp"] += len(ga & da)
        c["adj_gt"] += len(ga)
        c["adj_det"] += len(da)
        boxes = boxes_from_array(s.parts)
        for t in truth["symmetries"]:
            sym = _truth_symmetry(t)
            r, tr = sym.step_transform()
            for o in t["orbits"]:
                for p, q in zip(o, o[1:]):
                    c["box_pairs"] += 1
                    c["box_equal"] += congruent_boxes_equal(boxes[p].transformed(r, tr), boxes[q])
    out = {}
    for cat, c in sorted(acc.items()):
        p = c["sym_tp"] / c["sym_det"] if c["sym_det"] else 1.0
        r = c["sym_tp"] / c["sym_gt"] if c["sym_gt"] else 1.0
        ap = c["adj_tp"] / c["adj_det"] if c["adj_det"] else 1.0
        ar = c["adj_tp"] / c["adj_gt"] if c["adj_gt"] else 1.0
        out[cat] = {
            "shapes": c["shapes"],
            "symmetry_precision": p, "symmetry_recall": r, "symmetry_groups": c["sym_gt"],
            "adjacency_precision": ap, "adjacency_recall": ar,
            "adjacency_f1": 2 * ap * ar / (ap + ar) if ap + ar else 0.0,
            "congruent_boxes_equal": c["box_equal"] / c["box_pairs"] if c["box_pairs"] else 1.0,
            "congruent_pairs": c["box_pairs"],
        }
    return out
