import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from core.box import OrientedBox
from core.errors import GeometryError, HierarchyError
from core.hierarchy import AdjNode, BoxNode, Hierarchy, NodeType, SymNode
from core.symmetry import Symmetry


def box(x, y=0.0, z=0.0, s=0.1):
    return OrientedBox.axis_aligned([x, y, z], [s, s, s])


def swivel_like() -> Hierarchy:
    """seat ADJ (column ADJ rot-5 group of (spoke ADJ wheel)); back mirrored pair of arms."""
    spoke_wheel = AdjNode(BoxNode(box(0.3, -0.5), part=3), BoxNode(box(0.35, -0.6), part=4))
    base = SymNode(spoke_wheel, Symmetry.rotation([0, 1, 0], [0, 0, 0], 5))
    column = AdjNode(BoxNode(box(0, -0.3), part=2), base)
    arms = SymNode(BoxNode(box(0.25, 0.1), part=5), Symmetry.reflection([1, 0, 0], [0, 0, 0]))
    top = AdjNode(BoxNode(box(0, 0.3), part=1), arms)
    return Hierarchy(AdjNode(AdjNode(BoxNode(box(0, 0), part=0), column), top))


def test_traversals():
    h = swivel_like()
    post = h.post_order()
    assert [n.type for n in post][:3] == [NodeType.BOX, NodeType.BOX, NodeType.BOX]
    assert post[-1] is h.root
    assert [n.part for n in h.leaves()] == [0, 2, 3, 4, 1, 5]
    lv = h.levels()
    assert lv[0] == [h.root] and sum(len(x) for x in lv) == len(post) == len(h)
    for depth, nodes in enumerate(lv[1:], 1):
        parents = lv[depth - 1]
        assert all(any(n is c for p in parents for c in p.children) for n in nodes)
    subs = list(h.subtrees())
    assert len(subs) == len(post) and subs[-1].root is h.root
    assert h.count(NodeType.SYM) == 2 and h.count(NodeType.ADJ) == 5
    assert h.symmetry_counts() == {"reflection": 1, "rotation": 1, "translation": 0}


def test_expansion_with_provenance():
    h = swivel_like()
    ex = h.expand()
    assert len(ex) == h.expanded_count() == 1 + 1 + 5 * 2 + 1 + 2
    wheel = [e for e in ex if e.part == 4]
    assert len(wheel) == 5 and sorted(e.members for e in wheel) == [(j,) for j in range(5)]
    assert sum(e.is_generator for e in ex) == 6
    # rotated wheels all lie on one circle about the y axis
    r = [np.hypot(e.box.center[0], e.box.center[2]) for e in wheel]
    assert np.allclose(r, 0.35)


def test_nested_symmetry_composes():
    # a mirrored pair of 3-fold rotational groups: 6 boxes
    inner = SymNode(BoxNode(box(0.5, 0, 0.2)), Symmetry.rotation([0, 1, 0], [0.5, 0, 0], 3))
    outer = SymNode(inner, Symmetry.reflection([1, 0, 0], [0, 0, 0]))
    h = Hierarchy(outer)
    ex = h.expand()
    assert len(ex) == 6
    assert sorted(e.members for e in ex) == sorted((i, j) for i in range(2) for j in range(3))
    xs = sorted(round(e.box.center[0], 6) for e in ex)
    assert xs[:3] == sorted(-x for x in xs[3:])


def test_ops_round_trip():
    h = swivel_like()
    ops, boxes, syms = h.to_ops()
    assert ops.dtype == np.int16 and boxes.shape == (6, 12) and syms.shape == (2, 8)
    again = Hierarchy.from_ops(ops, boxes, syms)
    assert again == h
    assert "SYM rotation k=5" in again.describe()


def test_ops_stack_semantics():
    # BOX a, BOX b, ADJ → left = a (written first), right = b
    a, b = box(0), box(1)
    h = Hierarchy.from_ops([0, 0, 1], np.array([a.to_vector(), b.to_vector()]), np.zeros((0, 8)))
    assert h.root.left.box.allclose(a) and h.root.right.box.allclose(b)


def test_equality_detects_differences():
    h = swivel_like()
    other = swivel_like()
    assert h == other
    other.root.left.left.box = box(0.01, 0)
    assert h != other
    other2 = swivel_like()
    other2.root.right.right.symmetry = Symmetry.reflection([0, 0, 1], [0, 0, 0])
    assert h != other2
    other3 = swivel_like()
    other3.root = AdjNode(other3.root.right, other3.root.left)
    assert h != other3


@pytest.mark.parametrize("ops, nb, ns, msg", [
    ([], 0, 0, "empty"),
    ([1], 0, 0, "underflow"),
    ([0, 1], 1, 0, "underflow"),
    ([2], 0, 1, "underflow"),
    ([0, 0], 2, 0, "2 nodes"),
    ([0, 5], 1, 0, "unknown op"),
    ([0, 0, 1], 1, 0, "only 1 stored"),
    ([0, 2], 1, 0, "only 0 stored"),
])
def test_bad_ops(ops, nb, ns, msg):
    boxes = np.array([box(i).to_vector() for i in range(nb)]).reshape(-1, 12)
    syms = np.tile([1, 1, 0, 0, 0, 0, 0, 0.0], (ns, 1))
    with pytest.raises(HierarchyError, match=msg):
        Hierarchy.from_ops(ops, boxes, syms)


def test_bad_values_in_ops_trees():
    with pytest.raises(GeometryError, match="box 0"):
        Hierarchy.from_ops([0], np.full((1, 12), np.nan), np.zeros((0, 8)))
    with pytest.raises(GeometryError, match="symmetry 0"):
        Hierarchy.from_ops([0, 2], box(0).to_vector()[None], np.array([[0.5, 1, 0, 0, 0, 0, 0, 0]]))


@st.composite
def random_trees(draw, max_leaves=8):
    """Random valid ops sequences: shuffle BOX pushes with merges."""
    n = draw(st.integers(1, max_leaves))
    stack, ops, nsym = 0, [], 0
    pushed = 0
    while pushed < n or stack > 1:
        choices = []
        if pushed < n:
            choices.append(0)
        if stack >= 2:
            choices.append(1)
        if stack >= 1 and nsym < 3:
            choices.append(2)
        op = draw(st.sampled_from(choices))
        ops.append(op)
        if op == 0:
            pushed += 1
            stack += 1
        elif op == 1:
            stack -= 1
        else:
            nsym += 1
    rng = np.random.default_rng(draw(st.integers(0, 2**31)))
    boxes = [np.r_[rng.normal(size=3), rng.uniform(0.05, 1, 3), 1, 0, 0, 0, 1, 0] for _ in range(n)]
    syms = [[1, 0, 0, 1, 0, 0, rng.normal(), 0] if rng.random() < 0.5 else [-1, 0, 1, 0, 0, 0, 0, 1 / rng.integers(2, 7)]
            for _ in range(nsym)]
    return ops, np.array(boxes), np.array(syms).reshape(-1, 8)


@given(random_trees())
@settings(max_examples=60)
def test_random_trees_round_trip_and_count(tree):
    ops, boxes, syms = tree
    h = Hierarchy.from_ops(ops, boxes, syms)
    o2, b2, s2 = h.to_ops()
    assert o2.tolist() == list(ops)
    assert np.array_equal(b2, boxes) and np.array_equal(s2, syms)  # raw values written back exactly
    assert len(h.expand()) == h.expanded_count()
    assert len(h.leaves()) == len(boxes)
