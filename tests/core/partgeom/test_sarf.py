"""SARF: the codes of a part's leaf, its parent and the root (core.partgeom.sarf)."""
import numpy as np

from core.box import OrientedBox
from core.hierarchy import AdjNode, BoxNode, Hierarchy
from core.model.plan import collate, plan_tree
from core.partgeom.sarf import sarf_features


def test_each_leaf_gets_its_own_its_parents_and_the_roots_code(shipped_ae, few_shapes):
    hs = [s.hierarchy for s in few_shapes.shapes[:5]]
    feats = sarf_features(shipped_ae, hs)
    n = shipped_ae.n
    for h, f in zip(hs, feats):
        plan = plan_tree(h, subtrees=False)
        _, codes = shipped_ae.encode(collate([plan]))
        nodes = h.post_order()
        index = {id(x): i for i, x in enumerate(nodes)}
        parent = {id(c): x for x in nodes for c in x.children}
        assert f.shape == (len(h.leaves()), 3 * n)
        for row, leaf in zip(f, h.leaves()):
            np.testing.assert_allclose(row[:n], codes[index[id(leaf)]], atol=1e-6)
            np.testing.assert_allclose(row[n:2 * n], codes[index[id(parent[id(leaf)])]], atol=1e-6)
            np.testing.assert_allclose(row[2 * n:], codes[len(nodes) - 1], atol=1e-6)
    # batched over trees, the same as one at a time
    one = sarf_features(shipped_ae, hs[2:3])[0]
    np.testing.assert_allclose(one, feats[2], atol=1e-5)


def test_context_changes_the_feature_of_the_same_box(shipped_ae):
    leg = OrientedBox.axis_aligned([0, -0.3, 0], [0.05, 0.6, 0.05])
    seat = OrientedBox.axis_aligned([0, 0.05, 0], [0.6, 0.1, 0.6])
    lamp = OrientedBox.axis_aligned([0, 0.3, 0], [0.3, 0.3, 0.3])
    a = Hierarchy(AdjNode(BoxNode(leg), BoxNode(seat)))
    b = Hierarchy(AdjNode(BoxNode(leg), BoxNode(lamp)))
    fa, fb = sarf_features(shipped_ae, [a, b])
    n = shipped_ae.n
    np.testing.assert_allclose(fa[0, :n], fb[0, :n], atol=1e-6)  # the leg's own code
    assert np.abs(fa[0, n:] - fb[0, n:]).max() > 1e-3  # its context differs
    single = sarf_features(shipped_ae, [Hierarchy(BoxNode(leg))])[0]
    assert single.shape == (1, 3 * n)
    np.testing.assert_allclose(single[0, :n], single[0, 2 * n:], atol=1e-6)  # a lone leaf is its own root
