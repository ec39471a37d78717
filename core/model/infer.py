"""Hierarchy inference for a flat, unlabelled part layout (§4 "Testing").

Greedy local search with a two-step lookahead: at each step, every mergeable subset (adjacent
pair or symmetry group, from the structure analysis) is a first candidate; each is followed by
every second merge that involves its result; all these one- and two-step subtrees are encoded
and decoded (teacher-forced, from their own root codes) in one batch, and the first merge whose
best continuation reconstructs its leaves best is kept. Repeat until one root remains.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..box import OrientedBox
from ..errors import HierarchyError
from ..hierarchy import AdjNode, BoxNode, Hierarchy, SymNode
from ..structure.symmetry_detect import DetectedSymmetry
from ..structure.synthesis import DisconnectedShapeError, adjacency_sets, components, merge_options
from .grassae import GrassAE
from .plan import collate, plan_tree


@dataclass
class _Item:
    node: object
    parts: frozenset


def _merge(items, opt, kind):
    if kind == "adj":
        a, b = opt
        return _Item(AdjNode(items[a].node, items[b].node), items[a].parts | items[b].parts), {a, b}
    s, idx, images = opt
    covered = items[idx].parts.union(*[items[o].parts for o in images])
    return _Item(SymNode(items[idx].node, s.symmetry), covered), {idx, *images}


@dataclass
class InferredHierarchy:
    hierarchy: Hierarchy
    node_parts: dict[int, frozenset]  # id(node) → the input parts its subtree covers

    def parts_of(self, node) -> frozenset:
        return self.node_parts[id(node)]


def infer_hierarchy(model: GrassAE, boxes: list[OrientedBox], adjacency,
                    symmetries: list[DetectedSymmetry]) -> InferredHierarchy:
    """The inferred hierarchy (leaves carry their part index) and the parts under each node."""
    n = len(boxes)
    if n == 0:
        raise HierarchyError("no parts to infer a hierarchy for")
    if len(components(n, adjacency, symmetries)) > 1:
        raise DisconnectedShapeError("parts are not one component under adjacency ∪ symmetry; "
                                     "no hierarchy joins them")
    adj = adjacency_sets(n, adjacency)
    maps = [(s, s.part_maps()) for s in symmetries]
    items = [_Item(BoxNode(boxes[i], part=i), frozenset([i])) for i in range(n)]
    plan_cache: dict[int, object] = {}

    def plan(node):
        key = id(node)
        if key not in plan_cache:
            plan_cache[key] = plan_tree(Hierarchy(node), subtrees=False)
        return plan_cache[key]

    keep: list = []  # keep candidate nodes alive so that id() keys stay unique
    node_parts = {id(it.node): it.parts for it in items}
    while len(items) > 1:
        adj_opts, sym_opts = merge_options(items, adj, maps)
        firsts = [("adj", o) for o in adj_opts] + [("sym", o) for o in sym_opts]
        if not firsts:
            maps = []  # a stranded symmetry: finish by adjacency (components() says it is connected)
            adj_opts, _ = merge_options(items, adj, maps)
            firsts = [("adj", o) for o in adj_opts]
            if not firsts:
                raise HierarchyError("hierarchy inference got stuck: no mergeable parts left")
        cand_trees, owner, second = [], [], []
        firsts_made = []
        for f, (kind, opt) in enumerate(firsts):
            new, drop = _merge(items, opt, kind)
            keep.append(new)
            firsts_made.append((new, drop))
            cand_trees.append(new.node)
            owner.append(f)
            second.append(False)
            rest = [it for k, it in enumerate(items) if k not in drop] + [new]
            a2, s2 = merge_options(rest, adj, maps)
            last = len(rest) - 1
            for o in a2:
                if last in o:
                    nn, _ = _merge(rest, o, "adj")
                    keep.append(nn)
                    cand_trees.append(nn.node)
                    owner.append(f)
                    second.append(True)
            for o in s2:
                if o[1] == last:
                    nn, _ = _merge(rest, o, "sym")
                    keep.append(nn)
                    cand_trees.append(nn.node)
                    owner.append(f)
                    second.append(True)
        errs = model.recon_errors(collate([plan(t) for t in cand_trees]))
        owner, second = np.array(owner), np.array(second)
        # a first merge scores by its best two-step continuation, or by itself if it has none
        score = np.full(len(firsts), np.inf)
        np.minimum.at(score, owner[second], errs[second])
        alone = ~np.isfinite(score)
        score[alone] = errs[~second][alone]
        best = int(np.argmin(score))
        new, drop = firsts_made[best]
        node_parts[id(new.node)] = new.parts
        items = [it for k, it in enumerate(items) if k not in drop] + [new]
    return InferredHierarchy(Hierarchy(items[0].node), node_parts)


def hierarchy_json(inferred: InferredHierarchy) -> dict:
    """Nested JSON: nodes have ``type`` and ``children``; BOX leaves ``part`` and ``box``; SYM
    nodes ``symmetry`` (kind), ``fold`` and ``members`` (every part the group covers)."""
    def build(node):
        if not node.children:
            return {"type": "BOX", "part": node.part, "box": node.box.to_vector().round(6).tolist()}
        out = {"type": node.type.name, "children": [build(c) for c in node.children]}
        if node.type.name == "SYM":
            out.update({"symmetry": node.symmetry.kind.value, "fold": node.symmetry.fold,
                        "members": sorted(inferred.node_parts[id(node)])})
        return out

    import sys

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10_000))
    return build(inferred.hierarchy.root)
