import math

import pytest

from core.evaluation.consistency import LabelledTree, consistency, label_distances
from core.evaluation.descriptors import EvaluationError


def tree(labels, nodes):
    """nodes: (parts, depth) pairs."""
    return LabelledTree(labels, [frozenset(p) for p, _ in nodes], [d for _, d in nodes])


# ((a, b), c) over parts 0 = a, 1 = b, 2 = c
AB_C = [({0}, 2), ({1}, 2), ({0, 1}, 1), ({2}, 1), ({0, 1, 2}, 0)]
# ((a, c), b)
AC_B = [({0}, 2), ({2}, 2), ({0, 2}, 1), ({1}, 1), ({0, 1, 2}, 0)]


def test_h_is_the_distance_to_the_first_shared_ancestor():
    h = label_distances(tree(["a", "b", "c"], AB_C))
    assert h[0] == {"a": 0, "b": 1, "c": 2}
    assert h[2] == {"a": 1, "b": 1, "c": 0}


def test_perfectly_consistent_hierarchies_give_one():
    trees = [tree(["a", "b", "c"], AB_C) for _ in range(5)]
    r = consistency(trees)
    assert r.c == pytest.approx(1.0)
    assert r.triplets == 3  # centre a, b and c, each with the other two


def test_half_and_half_orders_give_a_known_value():
    # centre a: P(b≺c) = ½ → entropy 1; centre b: ½ first, ½ tie → ½; centre c: likewise ½
    trees = [tree(["a", "b", "c"], AB_C), tree(["a", "b", "c"], AC_B)]
    r = consistency(trees)
    assert r.c == pytest.approx(1 - (1 + 0.5 + 0.5) / 3)
    assert r.c < 1


def test_ties_count_against_c_but_not_in_its_diagnostic_without_ties():
    # centre a: b first once, c first once → 1 either way; centres b and c: one order, once a tie → ½
    # in C (the probabilities ½ and 0), 0 among the parts that do not tie
    r = consistency([tree(["a", "b", "c"], AB_C), tree(["a", "b", "c"], AC_B)])
    assert r.c == pytest.approx(1 / 3)
    assert r.c_without_ties == pytest.approx(1 - 1 / 3)
    assert consistency([tree(["a", "b", "c"], AB_C)] * 3).c_without_ties == pytest.approx(1.0)
    # every part ties (three leaves under one root): C = 1, nothing left for the diagnostic
    flat = consistency([tree(["a", "b", "c"], [({0}, 1), ({1}, 1), ({2}, 1), ({0, 1, 2}, 0)])] * 2)
    assert flat.c == pytest.approx(1.0) and flat.tie_fraction == 1.0 and flat.c_without_ties is None


def test_symmetry_images_hang_below_their_sym_node():
    # parts 0, 1 = leg (1 is the image of 0 under a SYM over leaf 0), 2 = seat; SYM{0,1} joined with seat
    t = tree(["leg", "leg", "seat"], [({0}, 2), ({0, 1}, 1), ({2}, 1), ({0, 1, 2}, 0)])
    h = label_distances(t)
    assert h[0]["seat"] == 2 and h[1]["seat"] == 2  # the image sits at the generator's depth


def test_triplets_need_all_three_labels_in_a_shape():
    trees = [tree(["a", "b", "c"], AB_C), tree(["a", "b", "d"], AB_C)]
    r = consistency(trees)
    assert {tuple([t["label"], *t["pair"]]) for t in r.per_triplet} == {
        ("a", "b", "c"), ("b", "a", "c"), ("c", "a", "b"), ("a", "b", "d"), ("b", "a", "d"), ("d", "a", "b")}
    with pytest.raises(EvaluationError):
        consistency([tree(["a", "b"], [({0}, 1), ({1}, 1), ({0, 1}, 0)])])


def test_entropy_is_binary_in_bits():
    # four shapes: three ((a,b),c), one ((a,c),b): centre a has P = ¾ / ¼
    trees = [tree(["a", "b", "c"], AB_C)] * 3 + [tree(["a", "b", "c"], AC_B)]
    r = consistency(trees)
    ea = next(t for t in r.per_triplet if t["label"] == "a")["entropy"]
    assert ea == pytest.approx(-(0.75 * math.log2(0.75) + 0.25 * math.log2(0.25)))


def test_given_trees_recover_the_parts_under_each_node(small_data):
    from core.evaluation.consistency import given_trees
    from core.formats import load_dataset

    ds = load_dataset(small_data)
    by = given_trees(ds, range(len(ds)))
    assert sum(len(v) for v in by.values()) == len(ds)
    for trees in by.values():
        for t in trees:
            root = t.node_parts[t.node_depth.index(0)]
            assert root == frozenset(range(len(t.labels)))  # the root covers every part


def test_c_can_fall_below_zero_with_ties():
    # ((a,b),c), ((a,c),b), ((b,c),a): every centre is first with each other label once and ties once
    bc_a = [({1}, 2), ({2}, 2), ({1, 2}, 1), ({0}, 1), ({0, 1, 2}, 0)]
    r = consistency([tree(["a", "b", "c"], AB_C), tree(["a", "b", "c"], AC_B), tree(["a", "b", "c"], bc_a)])
    # each triplet: ⅓ one order, ⅓ the other, ⅓ tie → entropy 2 · ⅓ log2 3 > 1
    assert r.c == pytest.approx(1 - 2 / 3 * math.log2(3))
    assert r.c < 0


def test_a_category_whose_labels_never_meet_in_one_shape_is_left_out():
    from core.evaluation.consistency import consistency_by_category
    from tests.core.evaluation.test_partial import make_codes

    # category "chair": seat, leg, back in every shape (measured); category "odd": two labels per
    # shape, three in all — no triplet occurs in a shape, so it has no C and is left out
    codes = make_codes([(0.0, 5.0), (0.1, 5.1), (0.2, 5.2), (0.3, 5.3)], category=["chair", "chair", "odd", "odd"])
    codes.labels[2] = ["x", "y", "y", "x"]
    codes.labels[3] = ["x", "z", "z", "x"]
    out = consistency_by_category(codes)
    assert list(out) == ["chair"] and out["chair"].c == pytest.approx(1.0)
