"""Symmetry hierarchies: binary trees of BOX / ADJ / SYM nodes over oriented boxes.

Conventions
-----------
* ``NodeType`` values are the GRASS ops codes: 0 = BOX (leaf), 1 = ADJ, 2 = SYM.
* An :class:`AdjNode` has children ``(left, right)``. In a GRASS ops sequence (post-order) the
  left subtree is written first, then the right one, then the ADJ; a stack machine therefore pops
  the *right* child first. In ``trainingData`` ``treekids`` rows the left child is column 1.
* A :class:`SymNode` has one child, the generator subtree, and a :class:`~core.symmetry.Symmetry`
  that applies to every box below it (nested symmetries compose: inner first, then outer).
* ``leaves`` are in post-order, which is the column order of a tree's boxes in ``box_data``.
* :meth:`Hierarchy.expand` lists every box of the shape with its provenance: the leaf it comes
  from and the member index chosen at each SYM ancestor (outermost first).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum
from typing import Iterator, Union

import numpy as np

from .box import OrientedBox
from .errors import GeometryError, HierarchyError
from .symmetry import Symmetry, SymmetryKind, generator_center



#: the most boxes a structure may expand to, read from a file or decoded (nested symmetry groups
#: multiply boxes, not nodes); the default data set's shapes have at most 21, the GRASS chairs 28
MAX_EXPANDED_BOXES = 1024


#: The deepest nesting of a hierarchy's JSON: a chain of MAX_EXPANDED_BOXES leaves, an object
#: and a children list per level.
MAX_JSON_NESTING = 2 * MAX_EXPANDED_BOXES + 8


def allow_json_nesting() -> None:
    """Raise Python's recursion limit (never lower it) so that :mod:`json`, which checks its
    nesting against that limit, can write and read MAX_JSON_NESTING levels. Not much more: JSON
    nested deeper still fails with RecursionError, which readers turn into a format error, before
    the parser's C recursion could overflow a thread's stack (a 512 KiB one holds 3000 levels)."""
    import sys

    sys.setrecursionlimit(max(sys.getrecursionlimit(), MAX_JSON_NESTING + 600))


class NodeType(IntEnum):
    BOX = 0
    ADJ = 1
    SYM = 2


@dataclass(eq=False)
class BoxNode:
    """A leaf: one part box. ``part`` optionally names the flat part it stands for; ``raw`` is
    the 12-D vector exactly as a file stored it (kept so that writing unchanged data back
    reproduces the file's numbers; ignored once ``box`` no longer matches it)."""

    box: OrientedBox
    part: int | None = None
    raw: np.ndarray | None = field(default=None, repr=False)
    type = NodeType.BOX

    def vector(self) -> np.ndarray:
        """The 12-D vector to write: ``raw`` if it still describes ``box``, else ``box``'s own."""
        if self.raw is not None and OrientedBox.from_vector(self.raw).allclose(self.box, 1e-12):
            return np.array(self.raw, dtype=float)
        return self.box.to_vector()

    @property
    def children(self) -> tuple:
        return ()


@dataclass(eq=False)
class AdjNode:
    """An adjacency merge of two subtrees."""

    left: "Node"
    right: "Node"
    type = NodeType.ADJ

    @property
    def children(self) -> tuple:
        return (self.left, self.right)


@dataclass(eq=False)
class SymNode:
    """A symmetry group over one generator subtree; ``raw`` as for :class:`BoxNode`."""

    child: "Node"
    symmetry: Symmetry
    raw: np.ndarray | None = field(default=None, repr=False)
    type = NodeType.SYM

    def vector(self) -> np.ndarray:
        """The 8-D vector to write: ``raw`` if it still describes ``symmetry``, else computed."""
        center = subtree_center(self.child) if self.symmetry.kind is SymmetryKind.TRANSLATION else None
        if self.raw is not None:
            try:
                if Symmetry.from_vector(self.raw, center).allclose(self.symmetry, 1e-12):
                    return np.array(self.raw, dtype=float)
            except GeometryError:
                pass
        return self.symmetry.to_vector(center)

    @property
    def children(self) -> tuple:
        return (self.child,)


Node = Union[BoxNode, AdjNode, SymNode]


@dataclass(frozen=True)
class ExpandedBox:
    """One box of the expanded shape: ``leaf`` indexes :meth:`Hierarchy.leaves` (post-order),
    ``members`` holds the member index taken at each SYM ancestor, outermost first (all zeros
    for the generator's own box), ``part`` is the leaf's part index if it has one."""

    box: OrientedBox
    leaf: int
    members: tuple[int, ...]
    part: int | None = None

    @property
    def is_generator(self) -> bool:
        return all(m == 0 for m in self.members)


def _post_order(root: Node) -> list[Node]:
    out: list[Node] = []
    stack: list[tuple[Node, bool]] = [(root, False)]
    while stack:
        node, seen = stack.pop()
        if seen or not node.children:
            out.append(node)
            continue
        stack.append((node, True))
        for c in reversed(node.children):
            stack.append((c, False))
    return out


@dataclass(eq=False)
class Hierarchy:
    """A symmetry hierarchy with root ``root``."""

    root: Node
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    # --- traversals --------------------------------------------------------------------------
    def post_order(self) -> list[Node]:
        """All nodes, children before parents, left before right."""
        if "post" not in self._cache:
            self._cache["post"] = _post_order(self.root)
        return list(self._cache["post"])

    def levels(self) -> list[list[Node]]:
        """Nodes by depth: ``levels()[0] == [root]``, then its children, left to right."""
        out = [[self.root]]
        while True:
            nxt = [c for n in out[-1] for c in n.children]
            if not nxt:
                return out
            out.append(nxt)

    def leaves(self) -> list[BoxNode]:
        return [n for n in self.post_order() if n.type is NodeType.BOX]

    def subtrees(self) -> Iterator["Hierarchy"]:
        """A hierarchy rooted at every node, in post-order (the last is the whole tree)."""
        for n in self.post_order():
            yield Hierarchy(n)

    @property
    def depth(self) -> int:
        return len(self.levels())

    def count(self, node_type: NodeType) -> int:
        return sum(1 for n in self.post_order() if n.type is node_type)

    def symmetry_counts(self) -> dict[str, int]:
        out = {k.value: 0 for k in SymmetryKind}
        for n in self.post_order():
            if n.type is NodeType.SYM:
                out[n.symmetry.kind.value] += 1
        return out

    def __len__(self) -> int:
        return len(self.post_order())

    # --- expansion ---------------------------------------------------------------------------
    def expand(self) -> list[ExpandedBox]:
        """Every box of the shape with provenance, generators' boxes in leaf order first within
        each group."""
        return self.expand_with(
            lambda i, n: ExpandedBox(n.box, i, (), n.part),
            lambda e, j, r, t: ExpandedBox(e.box if j == 0 else e.box.transformed(r, t), e.leaf, (j,) + e.members,
                                           e.part))

    def expand_with(self, leaf, member) -> list:
        """The expansion's order with items of the caller's own: ``leaf(i, node)`` is the item of
        leaf ``i`` (of :meth:`leaves`) and ``member(item, j, r, t)`` that item's image as member
        ``j`` of a SYM node whose j-th transform is ``x ↦ r x + t`` (j = 0: the identity)."""
        leaf_index = {id(n): i for i, n in enumerate(self.leaves())}
        result: dict[int, list] = {}
        for n in self.post_order():
            if n.type is NodeType.BOX:
                result[id(n)] = [leaf(leaf_index[id(n)], n)]
            elif n.type is NodeType.ADJ:
                result[id(n)] = result.pop(id(n.left)) + result.pop(id(n.right))
            else:
                inner = result.pop(id(n.child))
                result[id(n)] = [member(e, j, r, t) for j, (r, t) in enumerate(n.symmetry.transforms()) for e in inner]
        return result[id(self.root)]

    def expanded_boxes(self) -> list[OrientedBox]:
        return [e.box for e in self.expand()]

    def expanded_count(self) -> int:
        """Number of boxes after expansion, without building them."""
        counts: dict[int, int] = {}
        for n in self.post_order():
            if n.type is NodeType.BOX:
                counts[id(n)] = 1
            elif n.type is NodeType.ADJ:
                counts[id(n)] = counts[id(n.left)] + counts[id(n.right)]
            else:
                counts[id(n)] = counts[id(n.child)] * n.symmetry.fold
        return counts[id(self.root)]

    # --- GRASS ops ---------------------------------------------------------------------------
    @classmethod
    def from_ops(cls, ops, boxes, syms, box_objects=None) -> "Hierarchy":
        """Rebuild from a post-order ops sequence.

        ops: (T,) ints in {0, 1, 2} (no padding); boxes: (L, 12) leaf boxes in consumption order;
        syms: (S, 8) symmetry vectors in consumption order; box_objects: optionally the boxes of
        ``boxes`` already built (loaders that share boxes between trees pass them). Raises
        HierarchyError (bad sequence, wrong counts) or GeometryError (bad values); callers add
        file and tree context.
        """
        ops = np.asarray(ops).reshape(-1)
        boxes = np.asarray(boxes, dtype=float).reshape(-1, 12) if len(boxes) else np.zeros((0, 12))
        syms = np.asarray(syms, dtype=float).reshape(-1, 8) if len(syms) else np.zeros((0, 8))
        if ops.size == 0:
            raise HierarchyError("empty ops sequence")
        stack: list[Node] = []
        nb = ns = 0
        for pos, op in enumerate(ops.tolist()):
            if op == NodeType.BOX:
                if nb >= len(boxes):
                    raise HierarchyError(f"op {pos}: BOX consumes box {nb}, only {len(boxes)} stored")
                try:
                    box = box_objects[nb] if box_objects is not None else OrientedBox.from_vector(boxes[nb])
                except GeometryError as e:
                    raise GeometryError(f"box {nb}: {e}") from None
                stack.append(BoxNode(box, raw=boxes[nb].copy()))
                nb += 1
            elif op == NodeType.ADJ:
                if len(stack) < 2:
                    raise HierarchyError(f"op {pos}: ADJ needs two nodes, stack has {len(stack)} (underflow)")
                right = stack.pop()
                left = stack.pop()
                stack.append(AdjNode(left, right))
            elif op == NodeType.SYM:
                if not stack:
                    raise HierarchyError(f"op {pos}: SYM on an empty stack (underflow)")
                if ns >= len(syms):
                    raise HierarchyError(f"op {pos}: SYM consumes symmetry {ns}, only {len(syms)} stored")
                child = stack.pop()
                try:
                    # only a translation's vector depends on its generator's center
                    center = subtree_center(child) if abs(float(syms[ns][0])) < 0.15 else None
                    sym = Symmetry.from_vector(syms[ns], center)
                except GeometryError as e:
                    raise GeometryError(f"symmetry {ns}: {e}") from None
                stack.append(SymNode(child, sym, raw=syms[ns].copy()))
                ns += 1
            else:
                raise HierarchyError(f"op {pos}: unknown op code {op} (expected 0 BOX, 1 ADJ, 2 SYM)")
        if len(stack) != 1:
            raise HierarchyError(f"ops leave {len(stack)} nodes on the stack; a tree has exactly one root")
        h = cls(stack[0])
        h.check_size()
        return h

    def check_size(self) -> None:
        """HierarchyError when the tree expands to more than MAX_EXPANDED_BOXES boxes (nested
        symmetry groups multiply: a few bytes of file can describe millions)."""
        n = self.expanded_count()
        if n > MAX_EXPANDED_BOXES:
            raise HierarchyError(f"the hierarchy expands to {n} boxes (nested symmetry groups multiply them); "
                                 f"GRASS Studio takes structures of up to {MAX_EXPANDED_BOXES} boxes")

    def to_ops(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(ops (T,) int16, leaf boxes (L, 12), symmetry vectors (S, 8)) in post-order."""
        ops, boxes, syms = [], [], []
        for n in self.post_order():
            ops.append(int(n.type))
            if n.type is NodeType.BOX:
                boxes.append(n.vector())
            elif n.type is NodeType.SYM:
                syms.append(n.vector())
        return (
            np.array(ops, dtype=np.int16),
            np.array(boxes, dtype=float).reshape(-1, 12),
            np.array(syms, dtype=float).reshape(-1, 8),
        )

    # --- comparison ----------------------------------------------------------------------------
    def equals(self, other: "Hierarchy", atol: float = 1e-9, geometric: bool = False) -> bool:
        """Same topology, same symmetries and same leaf boxes within ``atol``. With
        ``geometric=True`` boxes compare as solids (corner sets), ignoring their axis order."""
        a, b = self.post_order(), other.post_order()
        if len(a) != len(b):
            return False
        for x, y in zip(a, b):
            if x.type is not y.type:
                return False
            if x.type is NodeType.BOX:
                same = x.box.same_geometry(y.box, atol) if geometric else x.box.allclose(y.box, atol)
                if not same:
                    return False
            elif x.type is NodeType.SYM and not x.symmetry.allclose(y.symmetry, max(atol, 1e-9)):
                return False
        return True

    def __eq__(self, other) -> bool:
        if not isinstance(other, Hierarchy):
            return NotImplemented
        return self.equals(other, atol=1e-9)

    __hash__ = None  # mutable tree

    def describe(self) -> str:
        """An indented text outline of the tree."""
        lines: list[str] = []
        leaf_index = {id(n): i for i, n in enumerate(self.leaves())}
        stack: list[tuple[Node, int]] = [(self.root, 0)]
        while stack:
            n, d = stack.pop()
            pad = "  " * d
            if n.type is NodeType.BOX:
                part = "" if n.part is None else f" part {n.part}"
                lines.append(f"{pad}BOX {leaf_index[id(n)]}{part}")
            elif n.type is NodeType.ADJ:
                lines.append(f"{pad}ADJ")
            else:
                lines.append(f"{pad}SYM {n.symmetry.kind.value} k={n.symmetry.fold}")
            for c in reversed(n.children):
                stack.append((c, d + 1))
        return "\n".join(lines)


def subtree_center(node: Node) -> np.ndarray:
    """(3,) center of a subtree's expanded boxes (:func:`~core.symmetry.generator_center`): what a
    translation's 8-D vector is measured from when the subtree is its generator."""
    return generator_center(Hierarchy(node).expanded_boxes())
