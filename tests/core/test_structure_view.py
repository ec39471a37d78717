import numpy as np

from core.box import OrientedBox
from core.hierarchy import AdjNode, BoxNode, Hierarchy, NodeType, SymNode
from core.structure_view import match_parts, structure_view
from core.symmetry import Symmetry


def _chair_like():
    seat = BoxNode(OrientedBox.axis_aligned([0, 0.5, 0], [1, 0.1, 1]), part=0)
    leg = BoxNode(OrientedBox.axis_aligned([0.4, 0.2, 0.4], [0.1, 0.5, 0.1]), part=1)
    refl = SymNode(leg, Symmetry.reflection([1, 0, 0], [0, 0, 0]))
    return Hierarchy(AdjNode(seat, refl))


def test_provenance_generators_copies_and_node_boxes():
    h = _chair_like()
    v = structure_view(h)
    assert len(v) == 3 == h.expanded_count()
    assert v.generator.tolist() == [True, True, False]
    root = v.nodes[v.root]
    assert root.type is NodeType.ADJ and root.depth == 0 and len(root.children) == 2
    sym_key = [k for k, n in v.nodes.items() if n.type is NodeType.SYM][0]
    assert v.nodes[sym_key].label() == "SYM  reflection ×2"
    assert v.boxes_of(sym_key).tolist() == [1, 2]
    assert v.boxes_of(v.root).tolist() == [0, 1, 2]
    leaf = v.node_of_box(2)
    assert v.nodes[leaf].type is NodeType.BOX and v.nodes[leaf].part == 1
    assert v.max_depth() == 2
    assert v.groups_at_depth(0).tolist() == [0, 0, 0]
    assert v.groups_at_depth(1).tolist() == [0, 1, 1]
    assert v.groups_at_depth(5).tolist() == [0, 1, 1]  # leaves, shared by the mirrored copy
    np.testing.assert_allclose(v.boxes[2].center, [-0.4, 0.2, 0.4])


def test_parts_are_matched_to_expanded_boxes():
    h = _chair_like()
    parts = np.array([b.to_vector() for b in h.expanded_boxes()])[[2, 0, 1]]  # shuffled
    v = structure_view(h, parts)
    assert v.box_part.tolist() == [1, 2, 0]
    sym_key = [k for k, n in v.nodes.items() if n.type is NodeType.SYM][0]
    assert v.parts_of(sym_key).tolist() == [0, 2]
    # more boxes than parts: the leftover gets −1
    assert sorted(match_parts(h.expanded_boxes(), parts[:2]).tolist()) == [-1, 0, 1]


def test_default_shapes_match_all_their_parts():
    from core.formats import load_dataset
    from core.assets import DEFAULT_DATASET

    ds = load_dataset(DEFAULT_DATASET, max_hierarchies=1)
    assert all(len(s.hierarchies) == 1 for s in ds)
    for i in (0, 120, 520, 740, 910):
        s = ds[i]
        v = structure_view(s.hierarchy, s.parts)
        assert sorted(v.box_part.tolist()) == list(range(len(s.parts)))
        got = np.array([v.boxes[k].center for k in range(len(v))])
        want = s.parts[v.box_part, :3]
        assert np.abs(got - want).max() < 0.05


def test_paths_of_a_deep_chain_run_from_the_root_to_each_leaf():
    from core.box import OrientedBox
    from core.hierarchy import AdjNode, BoxNode, Hierarchy

    n = BoxNode(OrientedBox.axis_aligned([0, 0, 0], [0.1, 0.1, 0.1]))
    for i in range(1, 300):  # ((((b0, b1), b2), …), b299): depth 299
        n = AdjNode(n, BoxNode(OrientedBox.axis_aligned([0.1 * i, 0, 0], [0.1, 0.1, 0.1])))
    v = structure_view(Hierarchy(n))
    assert v.max_depth() == 299
    for i, p in enumerate(v.paths):
        assert p[0] == v.root and v.nodes[p[-1]].type.name == "BOX"
        assert all(p[j + 1] in v.nodes[p[j]].children for j in range(len(p) - 1))  # each step a child
        assert len(p) == (301 - i if i else 300)  # b0 sits deepest, beside b1 (depth 299)
