"""Structure analysis measured against a generator's ground truth (procedural data sets)."""
from __future__ import annotations

from collections import defaultdict

import numpy as np

from ..box import OrientedBox, boxes_from_array
from ..dataset import DataSet
from ..errors import GeometryError
from ..symmetry import Symmetry
from .symmetry_detect import DetectedSymmetry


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


def _index_list(x, n: int, what: str) -> list[int]:
    if not isinstance(x, (list, tuple)) or not all(isinstance(i, (int, np.integer)) and not isinstance(i, bool)
                                                   for i in x):
        raise GeometryError(f"{what} must be a list of part indices, got {x!r}")
    bad = [int(i) for i in x if not 0 <= int(i) < n]
    if bad:
        raise GeometryError(f"{what} names part {bad[0]}, and the shape has {n} parts")
    return [int(i) for i in x]


def _checked_records(s, n: int):
    """The shape's ground truth and detected structure, validated: (truth groups as (Symmetry,
    orbits), truth edges, detected groups, detected edges). GeometryError says what is wrong."""
    truth = s.metadata["truth"]
    if not isinstance(truth, dict):
        raise GeometryError(f"its ground truth must be an object, not {type(truth).__name__}")
    for key in ("symmetries", "adjacency"):
        if not isinstance(truth.get(key), list):
            raise GeometryError(f"its ground truth has no {key!r} list")
    groups = []
    for g, t in enumerate(truth["symmetries"]):
        if not isinstance(t, dict) or not isinstance(t.get("orbits"), list) or "kind" not in t:
            raise GeometryError(f"ground-truth symmetry {g} needs 'kind', 'vector' and 'orbits'")
        try:
            sym = _truth_symmetry(t)
        except (KeyError, TypeError, ValueError, OverflowError) as e:
            raise GeometryError(f"ground-truth symmetry {g}: {e}") from None
        groups.append((t["kind"], sym, [_index_list(o, n, f"ground-truth symmetry {g}'s orbit") for o in t["orbits"]]))
    edges = {tuple(_index_list(e, n, "a ground-truth adjacency")) for e in truth["adjacency"]}
    if any(len(e) != 2 for e in edges):
        raise GeometryError("a ground-truth adjacency must name two parts")
    found = s.metadata.get("symmetries", [])
    if not isinstance(found, list):
        raise GeometryError("its detected symmetries must be a list")
    detected = [DetectedSymmetry.from_json(d, n) for d in found]  # GeometryError: malformed, or a missing part
    found = s.metadata.get("adjacency", [])
    if not isinstance(found, list):
        raise GeometryError("its detected adjacency must be a list")
    det_edges = {tuple(_index_list(e, n, "a detected adjacency")) for e in found}
    return groups, edges, detected, det_edges


def _holds(d, boxes) -> set[int]:
    """The parts of detected group ``d`` whose images under it are the parts its orbits say (within
    1 % of their size): a member set with wrong parameters does not count as found."""
    ok = {p for o in d.orbits for p in o}
    for (r, t), m in zip(d.symmetry.transforms()[1:], d.part_maps()):
        for p, q in m.items():
            if not congruent_boxes_equal(boxes[p].transformed(r, t), boxes[q]):
                ok.discard(p)
                ok.discard(q)
    return ok


def evaluate_analysis(ds: DataSet, tolerance: float | None = None) -> dict:
    """Per category: symmetry precision / recall over orbits (a group's member sets: a mirrored
    pair, a rotation's ring, a row; a detected orbit counts when a ground-truth orbit has its
    kind and parts, and the detected group's parameters map its parts onto each other within 1 %
    of their size), adjacency precision / recall / F1, the fraction of congruent part pairs whose
    fitted boxes agree within 1 % of their size, and the fraction of stored hierarchies that
    expand back to their shape's parts (centres and sizes within ``tolerance``; default: the
    build's own check). A shape with malformed structure records (ground truth, detected groups, adjacency,
    parts) is a GrassFormatError naming it."""
    from ..errors import GrassFormatError, HierarchyError
    from .synthesis import validate_hierarchy

    if tolerance is None:  # what the build checks its hierarchies with
        from ..procedural.dataset import HIERARCHY_TOLERANCE as tolerance

    acc = defaultdict(lambda: defaultdict(int))
    invalid: dict[str, list[str]] = defaultdict(list)
    for si, s in enumerate(ds.shapes):
        if s.metadata.get("truth") is None:
            continue
        if s.parts is None or len(s.parts) == 0:
            raise GrassFormatError(f"shape {s.name} has ground truth but no parts to check it against", ds.source, si)
        boxes = boxes_from_array(s.parts)
        try:
            groups, ga, detected, da = _checked_records(s, len(boxes))
        except GeometryError as e:
            raise GrassFormatError(f"shape {s.name}: {e}", ds.source, si) from None
        c = acc[s.category or ""]
        c["shapes"] += 1
        gt = {(kind, frozenset(o)) for kind, _, orbits in groups for o in orbits}
        det = set()
        for d in detected:
            good = _holds(d, boxes)
            det |= {(d.kind, frozenset(o), set(o) <= good) for o in d.orbits}
        c["sym_tp"] += len({(k, o) for k, o, good in det if good} & gt)
        c["sym_gt"] += len(gt)
        c["sym_det"] += len({(k, o) for k, o, _ in det})
        c["adj_tp"] += len(ga & da)
        c["adj_gt"] += len(ga)
        c["adj_det"] += len(da)
        for _, sym, orbits in groups:
            r, tr = sym.step_transform()
            for o in orbits:
                for p, q in zip(o, o[1:]):
                    c["box_pairs"] += 1
                    c["box_equal"] += congruent_boxes_equal(boxes[p].transformed(r, tr), boxes[q])
        for k, h in enumerate(s.hierarchies):
            c["hierarchies"] += 1
            try:
                validate_hierarchy(h, boxes, tolerance)
                c["hierarchies_valid"] += 1
            except (HierarchyError, GeometryError) as e:
                invalid[s.category or ""].append(f"{s.name} hierarchy {k}: {e}")
    out = {}
    for cat, c in sorted(acc.items()):
        p = c["sym_tp"] / c["sym_det"] if c["sym_det"] else 1.0
        r = c["sym_tp"] / c["sym_gt"] if c["sym_gt"] else 1.0
        ap = c["adj_tp"] / c["adj_det"] if c["adj_det"] else 1.0
        ar = c["adj_tp"] / c["adj_gt"] if c["adj_gt"] else 1.0
        out[cat] = {
            "shapes": c["shapes"],
            "symmetry_precision": p, "symmetry_recall": r, "symmetry_orbits": c["sym_gt"],
            "adjacency_precision": ap, "adjacency_recall": ar,
            "adjacency_f1": 2 * ap * ar / (ap + ar) if ap + ar else 0.0,
            "congruent_boxes_equal": c["box_equal"] / c["box_pairs"] if c["box_pairs"] else 1.0,
            "congruent_pairs": c["box_pairs"],
            "hierarchies": c["hierarchies"],
            "hierarchies_valid": c["hierarchies_valid"] / c["hierarchies"] if c["hierarchies"] else 1.0,
            "hierarchies_invalid": len(invalid[cat]),
            "invalid_examples": invalid[cat][:5],  # the first few, with the reason
        }
    return out
