"""What a viewer needs to draw one hierarchy: its expanded boxes with provenance.

For each expanded box (in :meth:`Hierarchy.expand` order) this records which hierarchy nodes
contain it, whether it is a symmetry generator or a copy, and — when the shape has flat parts —
which part it stands for. Nodes are named by their **post-order index** (``Hierarchy.post_order``),
the key the app's hierarchy panel and viewports share. Qt-free and VTK-free.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from .box import OrientedBox, box_corners, transformed_boxes
from .hierarchy import Hierarchy, NodeType


@dataclass
class NodeInfo:
    """One hierarchy node: ``key`` its post-order index, ``depth`` from the root (0),
    ``children`` their keys; ``fold`` and ``kind`` for SYM nodes; ``part`` for BOX leaves."""

    key: int
    type: NodeType
    depth: int
    children: tuple[int, ...]
    kind: str | None = None
    fold: int | None = None
    part: int | None = None

    def label(self) -> str:
        if self.type is NodeType.BOX:
            return "BOX" if self.part is None else f"BOX  part {self.part}"
        if self.type is NodeType.SYM:
            return f"SYM  {self.kind} ×{self.fold}"
        return "ADJ"


@dataclass
class StructureView:
    """boxes: E expanded boxes; generator: (E,) bool, False for symmetry copies;
    paths: per box the node keys from the root down to its leaf; nodes: key → NodeInfo;
    root: the root's key; box_part: (E,) part index per box, −1 where unknown."""

    hierarchy: Hierarchy
    boxes: list[OrientedBox]
    generator: np.ndarray
    paths: list[tuple[int, ...]]
    nodes: dict[int, NodeInfo]
    root: int
    box_part: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    _corners: np.ndarray | None = field(default=None, repr=False, compare=False)

    def __len__(self) -> int:
        return len(self.boxes)

    def corners(self) -> np.ndarray:
        """(E, 8, 3) corners of the expanded boxes (computed once, read-only)."""
        if self._corners is None or len(self._corners) != len(self.boxes):
            c = box_corners(self.boxes)
            c.setflags(write=False)
            self._corners = c
        return self._corners

    def boxes_of(self, key: int) -> np.ndarray:
        """Indices (sorted) of the expanded boxes under node ``key`` (every symmetric instance)."""
        return np.array([i for i, p in enumerate(self.paths) if key in p], dtype=np.int64)

    def parts_of(self, key: int) -> np.ndarray:
        """Part indices under node ``key`` (empty when parts are unknown)."""
        p = self.box_part[self.boxes_of(key)] if len(self.box_part) else np.zeros(0, np.int64)
        return np.unique(p[p >= 0])

    def node_of_box(self, i: int) -> int:
        """The leaf node key of expanded box ``i``."""
        return self.paths[i][-1]

    def max_depth(self) -> int:
        return max(len(p) for p in self.paths) - 1

    def groups_at_depth(self, depth: int) -> np.ndarray:
        """(E,) group id per box: the index (0, 1, …, in order of first appearance) of its
        ancestor at ``depth`` (its leaf where the branch is shallower)."""
        anc = [p[min(depth, len(p) - 1)] for p in self.paths]
        ids: dict[int, int] = {}
        return np.array([ids.setdefault(a, len(ids)) for a in anc], dtype=np.int64)


def structure_view(h: Hierarchy, parts: np.ndarray | list[OrientedBox] | None = None) -> StructureView:
    """Expand ``h`` with provenance; ``parts`` (P, 12 or boxes) matches boxes to flat parts."""
    order = h.post_order()
    key = {id(n): i for i, n in enumerate(order)}
    nodes: dict[int, NodeInfo] = {}
    depth = {id(h.root): 0}
    for n in reversed(order):  # parents before children
        for c in n.children:
            depth[id(c)] = depth[id(n)] + 1
    for n in order:
        info = NodeInfo(key[id(n)], n.type, depth[id(n)], tuple(key[id(c)] for c in n.children))
        if n.type is NodeType.SYM:
            info.kind, info.fold = n.symmetry.kind.value, n.symmetry.fold
        elif n.type is NodeType.BOX:
            info.part = n.part
        nodes[info.key] = info
    # each node's path from the root, built once top-down: a box's path is its leaf's (copies made
    # by a symmetry share their generator's), so deep trees cost no copy of a path per box and level
    node_path: dict[int, tuple[int, ...]] = {key[id(h.root)]: (key[id(h.root)],)}
    for n in reversed(order):  # parents before children
        for c in n.children:
            node_path[key[id(c)]] = node_path[key[id(n)]] + (key[id(c)],)
    # expansion carrying (box, generator?, leaf key)
    result: dict[int, list[tuple[OrientedBox, bool, int]]] = {}
    for n in order:
        k = key[id(n)]
        if n.type is NodeType.BOX:
            result[k] = [(n.box, True, k)]
        elif n.type is NodeType.ADJ:
            result[k] = result.pop(key[id(n.left)]) + result.pop(key[id(n.right)])
        else:
            inner = result.pop(key[id(n.child)])
            images = transformed_boxes([b for b, _, _ in inner], n.symmetry.transforms()[1:])  # (all at once)
            result[k] = inner + [(b, False, leaf) for b, (_, _, leaf) in zip(images, inner * (n.symmetry.fold - 1))]
    items = result[key[id(h.root)]]
    view = StructureView(h, [b for b, _, _ in items], np.array([g for _, g, _ in items], bool),
                         [node_path[leaf] for _, _, leaf in items], nodes, key[id(h.root)])
    if parts is not None:
        view.box_part = match_parts(view.boxes, parts)
    else:
        view.box_part = np.full(len(items), -1, np.int64)
    return view


def match_parts(boxes: list[OrientedBox], parts) -> np.ndarray:
    """(E,) the flat part each box stands for (Hungarian on center distance plus sorted-size
    difference); −1 for boxes left over when there are more boxes than parts."""
    if parts is None or len(parts) == 0 or not boxes:
        return np.full(len(boxes), -1, np.int64)
    if not isinstance(parts[0], OrientedBox):
        parts = [OrientedBox.from_vector(p) for p in np.asarray(parts, float)]
    c1 = np.array([b.center for b in boxes])
    c2 = np.array([b.center for b in parts])
    s1 = np.sort(np.array([b.lengths for b in boxes]), axis=1)
    s2 = np.sort(np.array([b.lengths for b in parts]), axis=1)
    cost = np.linalg.norm(c1[:, None] - c2[None], axis=2) + np.abs(s1[:, None] - s2[None]).sum(2)
    nearest = cost.argmin(1)
    if len(boxes) == len(parts) and len(np.unique(nearest)) == len(parts):
        return nearest.astype(np.int64)  # the usual case: each box's nearest part is its own
    from scipy.optimize import linear_sum_assignment

    rows, cols = linear_sum_assignment(cost)
    out = np.full(len(boxes), -1, np.int64)
    out[rows] = cols
    return out
