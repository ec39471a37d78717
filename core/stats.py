"""Summary statistics of a data set (what ``grass info`` prints)."""
from __future__ import annotations

from typing import Any

import numpy as np

from .dataset import DataSet
from .hierarchy import NodeType


def _summary(values: list[int]) -> dict[str, float]:
    if not values:
        return {"min": 0, "mean": 0.0, "max": 0}
    a = np.asarray(values)
    return {"min": int(a.min()), "mean": float(a.mean()), "max": int(a.max())}


def dataset_info(ds: DataSet) -> dict[str, Any]:
    """Counts over the data set.

    Box counts are per shape, from its primary hierarchy (leaf boxes, and boxes after symmetry
    expansion). Node counts (``adjacency_nodes``, ``symmetry_nodes``) are totals over *all*
    hierarchies of all shapes; ``hierarchies`` says how many that is.
    """
    leaf, expanded, parts = [], [], []
    adj = 0
    sym = {"reflection": 0, "rotation": 0, "translation": 0}
    n_hier = 0
    for s in ds.shapes:
        if s.parts is not None:
            parts.append(len(s.parts))
        if s.hierarchy is not None:
            leaf.append(len(s.hierarchy.leaves()))
            expanded.append(s.hierarchy.expanded_count())
        for h in s.hierarchies:
            n_hier += 1
            for n in h.post_order():
                if n.type is NodeType.ADJ:
                    adj += 1
                elif n.type is NodeType.SYM:
                    sym[n.symmetry.kind.value] += 1
    ls, es = _summary(leaf), _summary(expanded)
    info: dict[str, Any] = {
        "name": ds.name,
        "source": ds.source,
        "format": ds.metadata.get("format", "native"),
        "shapes": len(ds.shapes),
        "hierarchies": n_hier,
        "leaf_boxes_min": ls["min"], "leaf_boxes_mean": ls["mean"], "leaf_boxes_max": ls["max"],
        "expanded_boxes_min": es["min"], "expanded_boxes_mean": es["mean"], "expanded_boxes_max": es["max"],
        "adjacency_nodes": adj,
        "symmetry_nodes": sym,
        "shapes_with_parts": len(parts),
    }
    if parts:
        ps = _summary(parts)
        info.update({"parts_min": ps["min"], "parts_mean": ps["mean"], "parts_max": ps["max"]})
    cats = ds.categories()
    if any(c for c in cats if c):
        info["categories"] = {
            c: {"count": sum(sub.values()), "subclasses": {k: v for k, v in sub.items() if k}}
            for c, sub in cats.items()
        }
    notes = [v for k, v in ds.metadata.items() if k.endswith("_note")]
    if notes:
        info["notes"] = notes
    return info


def format_info(info: dict[str, Any]) -> str:
    """Human-readable text of :func:`dataset_info`."""
    sym = info["symmetry_nodes"]
    lines = [
        f"{info['name']}  ({info['format']}, {info['source']})",
        f"shapes            {info['shapes']}  ({info['hierarchies']} hierarchies)",
        f"leaf boxes        min {info['leaf_boxes_min']}  mean {info['leaf_boxes_mean']:.2f}  max {info['leaf_boxes_max']}",
        f"expanded boxes    min {info['expanded_boxes_min']}  mean {info['expanded_boxes_mean']:.2f}  max {info['expanded_boxes_max']}",
    ]
    if "parts_mean" in info:
        lines.append(f"flat parts        min {info['parts_min']}  mean {info['parts_mean']:.2f}  max {info['parts_max']}"
                     f"  ({info['shapes_with_parts']} shapes)")
    lines += [
        f"ADJ nodes         {info['adjacency_nodes']}",
        f"SYM nodes         reflection {sym['reflection']}  rotation {sym['rotation']}  translation {sym['translation']}",
    ]
    for cat, c in info.get("categories", {}).items():
        subs = ", ".join(f"{k} {v}" for k, v in c["subclasses"].items())
        lines.append(f"category {cat or '(none)':<11}{c['count']:<6}" + (f"({subs})" if subs else ""))
    for note in info.get("notes", []):
        lines.append(f"note: {note}")
    return "\n".join(lines)
