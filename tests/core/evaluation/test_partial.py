import numpy as np
import pytest

from core.evaluation.descriptors import EvaluationError, ShapeCodes
from core.evaluation.partial import evaluate_partial, find_similar_subtrees, row_for_parts, subtree_rows

LABELS = ["seat", "leg", "leg", "back"]
# post-order of ADJ(ADJ(seat, SYM(leg)), back): parts and node types
PARTS = [{0}, {1}, {1, 2}, {0, 1, 2}, {3}, {0, 1, 2, 3}]
TYPES = [0, 0, 2, 1, 0, 1]
DEPTH = [2, 3, 2, 1, 1, 0]


def make_codes(legs_and_seat_codes, labels=LABELS, category="chair"):
    """One shape per (legs code, seat+legs code); leaves and roots get far-away codes. ``category``:
    one for every shape, or a list of one per shape."""
    s = len(legs_and_seat_codes)
    categories = [category] * s if isinstance(category, str) else list(category)
    rows = []
    for k, (legs, seat_legs) in enumerate(legs_and_seat_codes):
        rows += [[100.0 + k], [200.0 + k], [legs], [seat_legs], [300.0 + k], [400.0 + k]]
    sub = np.array(rows, np.float32)
    n = len(PARTS)
    return ShapeCodes(
        indices=np.arange(s), categories=categories, subclasses=["x"] * s, names=[f"s{k}" for k in range(s)],
        labels=[list(labels) for _ in range(s)], hierarchies=[None] * s, root_codes=np.zeros((s, 1)),
        root_means=np.zeros((s, 1)), mean_codes=np.zeros((s, 1)), node_offsets=np.arange(s + 1) * n,
        node_shape=np.repeat(np.arange(s), n), node_codes=sub, subtree_codes=sub,
        node_types=np.tile(TYPES, s), node_depth=np.tile(DEPTH, s),
        node_parts=[frozenset(p) for _ in range(s) for p in PARTS])


def test_precision_at_k_on_a_hand_made_set():
    # shape C's codes are swapped: its seat+legs sits next to the others' legs and vice versa
    codes = make_codes([(0.0, 5.0), (0.1, 5.1), (5.05, 0.05)])
    r = evaluate_partial(codes, ks=(1, 2, 4))
    # per query, hits in rank order: A-legs 0110, A-seat+legs 0101, B-legs 0101, B-seat+legs 0110,
    # C-legs 0011, C-seat+legs 0011
    assert r.precision[1] == 0.0
    assert r.precision[2] == pytest.approx(4 / 12)
    assert r.precision[4] == pytest.approx(0.5)
    assert r.queries == 6


def test_precision_is_averaged_over_categories_not_pooled():
    # category a: 3 shapes, codes perfect (P@1 = 1 for its 6 queries); category b: 2 shapes whose
    # codes are swapped (P@1 = 0 for its 4 queries). Mean over categories ½; pooled 6 / 10
    codes = make_codes([(0.0, 5.0), (0.1, 5.1), (0.05, 5.05), (0.0, 5.0), (5.0, 0.0)],
                       category=["a", "a", "a", "b", "b"])
    r = evaluate_partial(codes, ks=(1,))
    assert r.per_category["a"]["precision_at_1"] == 1.0 and r.per_category["b"]["precision_at_1"] == 0.0
    assert r.precision[1] == pytest.approx(0.5)
    assert r.micro[1] == pytest.approx(6 / 10)


def test_equally_near_subtrees_rank_by_row_whatever_the_order_of_the_shapes():
    # shape 0's legs (code 0) is as near shape 1's seat+legs (code 1, a miss, row 9) as shape 2's
    # legs (code −1, a hit, row 14): the lower row, the miss, comes first, as find_similar_subtrees has it
    codes = make_codes([(0.0, 50.0), (60.0, 1.0), (-1.0, 70.0)])
    assert [m.row for m in find_similar_subtrees(codes, 2, k=1)] == [9]
    # the legs queries: shape 0 → row 9 (miss); shape 1's legs (60) → shape 2's seat+legs (70), miss;
    # shape 2's legs (−1) → shape 0's legs (0), hit; seat+legs: 50 → 60 (miss), 1 → 0 (miss), 70 → 60 (miss)
    assert evaluate_partial(codes, ks=(1,)).precision[1] == pytest.approx(1 / 6)
    # many ties (codes 0, 1, 2 only): every query's first match is the lowest row at the least distance
    pairs = [(1, 1), (0, 0), (0, 0), (0, 0), (2, 1), (2, 1), (1, 2), (2, 1), (1, 1), (2, 0)]
    codes = make_codes([(float(a), float(b)) for a, b in pairs])
    rows = subtree_rows(codes)
    hits = []
    for q in rows:
        others = [r for r in rows if codes.node_shape[r] != codes.node_shape[q]]
        first = min(others, key=lambda r: (abs(codes.subtree_codes[r, 0] - codes.subtree_codes[q, 0]), r))
        hits.append(codes.row_labels(first) == codes.row_labels(q))
    assert evaluate_partial(codes, ks=(1,)).precision[1] == pytest.approx(np.mean(hits))


def test_a_perfect_code_gives_precision_one():
    codes = make_codes([(0.0, 5.0), (0.1, 5.1), (0.05, 5.05)])
    r = evaluate_partial(codes, ks=(1, 2))
    assert r.precision == {1: 1.0, 2: 1.0}


def test_find_similar_subtrees_excludes_the_query_shape_and_leaves():
    codes = make_codes([(0.0, 5.0), (0.1, 5.1), (5.05, 0.05)])
    assert subtree_rows(codes).tolist() == [2, 3, 8, 9, 14, 15]
    m = find_similar_subtrees(codes, 2, k=2)  # shape 0's legs
    assert [(x.position, x.row) for x in m] == [(2, 15), (1, 8)]
    assert m[1].labels == frozenset({"leg"}) and m[1].parts == frozenset({1, 2})
    assert m[0].distance == pytest.approx(0.05)
    # by descriptor, excluding shape 1
    m = find_similar_subtrees(codes, np.array([5.0]), k=1, query_shape=1)
    assert m[0].row == 3


def test_row_for_parts_picks_the_best_overlap():
    codes = make_codes([(0.0, 5.0)])
    assert row_for_parts(codes, 0, {1, 2}) == 2
    assert row_for_parts(codes, 0, {1}) == 1
    assert row_for_parts(codes, 0, {0, 1, 2, 3}) == 5
    with pytest.raises(EvaluationError):
        row_for_parts(codes, 0, [])


def test_partial_needs_labels():
    codes = make_codes([(0.0, 5.0), (0.1, 5.1)])
    codes.labels = [None, None]
    with pytest.raises(EvaluationError, match="labels"):
        evaluate_partial(codes)


def test_similar_to_selection():
    from core.evaluation.partial import similar_to_selection

    codes = make_codes([(0.0, 5.0), (0.1, 5.1), (5.05, 0.05)])
    row, matches = similar_to_selection(codes, 0, {1, 2}, k=1)
    assert row == 2 and matches[0].row == 15


def test_similar_to_selection_matches_a_part_with_parts_and_refuses_the_whole_shape():
    from core.evaluation.partial import similar_to_selection

    codes = make_codes([(0.0, 5.0), (0.1, 5.1), (5.05, 0.05)])
    row, matches = similar_to_selection(codes, 0, {0}, k=2)  # the seat alone: a leaf
    assert row == 0 and matches and all(int(codes.node_types[m.row]) == 0 for m in matches)
    assert [m.row for m in matches] == [6, 12]  # the other shapes' seats (codes 101, 102)
    row, matches = similar_to_selection(codes, 0, {0}, k=2, include_leaves=False)
    assert matches and all(int(codes.node_types[m.row]) != 0 for m in matches)
    row, matches = similar_to_selection(codes, 0, {0, 1, 2, 3})
    assert row == 5 and matches == []
