"""``grass eval recon``: encode, free-decode and compare, with given and with inferred hierarchies.

Encoding is the encoder's latent mean, refined (by default) with a few gradient steps on the code
alone (:mod:`.refine`); ``refine=None`` or zero steps reports the encoder's mean as it is."""
from __future__ import annotations

import numpy as np

from ..box import boxes_from_array
from ..dataset import DataSet, Shape
from ..errors import GeometryError, HierarchyError
from ..structure.analyze import analyze_boxes
from ..structure.symmetry_detect import DetectedSymmetry
from .grassae import GrassAE
from .infer import infer_hierarchy
from .metrics import box_chamfer, center_error, topology_equal
from .plan import collate, plan_tree
from .refine import RefineSettings, refine_codes


def layout_of(shape: Shape):
    """(boxes, adjacency, symmetries) of a shape's flat parts: the stored analysis of a procedural
    shape, else the box-only analysis of its parts."""
    boxes = boxes_from_array(shape.parts)
    meta = shape.metadata
    if "adjacency" in meta and "symmetries" in meta:
        n = len(boxes)
        try:
            adj = [(int(a), int(b)) for a, b in meta["adjacency"]]
        except (TypeError, ValueError) as e:
            raise GeometryError(f"{shape.name}: malformed adjacency record ({e})") from None
        if any(not (0 <= a < n and 0 <= b < n) for a, b in adj):
            raise GeometryError(f"{shape.name}: an adjacency record names a part the shape does not have ({n} parts)")
        try:
            syms = [DetectedSymmetry.from_json(d, n) for d in meta["symmetries"]]
        except GeometryError as e:
            raise GeometryError(f"{shape.name}: {e}") from None
        return boxes, adj, syms
    a = analyze_boxes(boxes)
    return boxes, a.adjacency, a.symmetries


def reconstruct(model: GrassAE, hierarchies, refine: RefineSettings | None = None, weights=None):
    """Free decodes of the hierarchies' codes: the encoder's means, refined when ``refine`` is
    given (``weights``: the model's training loss weights, for the box-error form)."""
    if refine is not None and refine.steps > 0:
        return model.decode(refine_codes(model, hierarchies, refine, weights))
    mu, _ = model.encode(collate([plan_tree(h, subtrees=False) for h in hierarchies]))
    return model.decode(mu)


def eval_recon(model: GrassAE, ds: DataSet, indices: list[int], refine: RefineSettings | None = None,
               weights=None) -> dict:
    shapes = [ds[i] for i in indices if ds[i].hierarchy is not None]
    if not shapes:
        raise HierarchyError("no shape of the selection has a hierarchy to reconstruct (infer them first, "
                             "e.g. grass eval consistency, or select other shapes)")
    out = {}
    given = [s.hierarchy for s in shapes]
    dec = reconstruct(model, given, refine, weights)
    out["given"] = _scores(given, dec, [h.expanded_boxes() for h in given])
    with_parts = [s for s in shapes if s.parts is not None]
    if with_parts:
        inferred = []
        for s in with_parts:
            boxes, adj, syms = layout_of(s)
            inferred.append(infer_hierarchy(model, boxes, adj, syms).hierarchy)
        dec = reconstruct(model, inferred, refine, weights)
        out["inferred"] = _scores(inferred, dec, [boxes_from_array(s.parts) for s in with_parts])
    keys = ("topology_exact", "box_count_exact", "center_error", "box_chamfer")
    steps = refine.steps if refine is not None else 0
    return {k: {route: out[route][k] for route in out} for k in keys} | {"shapes": len(shapes), "refine_steps": steps}


def _scores(inputs, decoded, targets) -> dict:
    topo = [topology_equal(a, b) for a, b in zip(inputs, decoded)]
    count = [len(t) == b.expanded_count() for t, b in zip(targets, decoded)]
    dboxes = [b.expanded_boxes() for b in decoded]
    cerr = [center_error(t, d) for t, d in zip(targets, dboxes)]
    cham = [box_chamfer(t, d, seed=i) for i, (t, d) in enumerate(zip(targets, dboxes))]
    return {"topology_exact": float(np.mean(topo)), "box_count_exact": float(np.mean(count)),
            "center_error": float(np.mean(cerr)), "box_chamfer": float(np.mean(cham))}
