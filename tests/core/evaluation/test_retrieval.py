import numpy as np
import pytest

from core.evaluation.descriptors import EvaluationError
from core.evaluation.retrieval import RECALL_GRID, evaluate_descriptor, pr_figure, rank, save_figure


def test_a_perfect_ranking_has_precision_one_everywhere():
    # two tight, far-apart clusters = two sub-classes of one category
    desc = np.array([[0.0, 0], [0.1, 0], [0, 0.1], [10, 10], [10.1, 10], [10, 10.1]])
    r = evaluate_descriptor(desc, ["c"] * 6, ["x"] * 3 + ["y"] * 3)
    pc = r.per_category["c"]
    assert r.accuracy == 1.0 and r.mean_average_precision == pytest.approx(1.0)
    assert np.allclose(pc.precision, 1.0) and np.array_equal(pc.recall, RECALL_GRID)


def test_a_known_imperfect_ranking():
    # query 0 (x): ranked 1 (y), 2 (x) → AP ½; the other queries are checked through the mean
    desc = np.array([[0.0], [1.0], [3.0], [100.0]])
    r = evaluate_descriptor(desc, ["c"] * 4, ["x", "y", "x", "y"])
    # nearest neighbours: 0→1 (wrong), 1→0 (wrong), 2→1 (wrong), 3→2 (wrong)
    assert r.per_category["c"].accuracy == 0.0
    # AP per query: 0: rel 2 at rank 2 → ½; 1: rel 3 at rank 3 → ⅓; 2: rel 0 at rank 2 → ½; 3: rel 1 at rank 2 → ½
    assert r.per_category["c"].average_precision == pytest.approx((0.5 + 1 / 3 + 0.5 + 0.5) / 4)


def test_the_pr_curve_starts_at_the_best_real_precision():
    # query 0 (x): ranked 1 (y), 2 (x): its best precision at any recall is ½, also at recall 0
    # (sklearn's closing point, precision 1 at recall 0, is not a cut-off of the ranking)
    desc = np.array([[0.0], [1.0], [3.0], [100.0]])
    r = evaluate_descriptor(desc, ["c"] * 4, ["x", "y", "x", "y"])
    # per query, the precision interpolated at recall 0: 0: ½ (rank 2); 1: ⅓ (rank 3); 2: ½; 3: ½
    assert r.per_category["c"].precision[0] == pytest.approx((0.5 + 1 / 3 + 0.5 + 0.5) / 4)


def test_retrieval_stays_within_a_category_and_averages_categories():
    desc = np.array([[0.0], [0.1], [5.0], [5.1], [0.0], [5.0], [0.05], [5.05]])
    cats = ["a"] * 4 + ["b"] * 4
    subs = ["x", "x", "y", "y", "u", "v", "v", "u"]  # b's sub-classes are crossed: all wrong
    r = evaluate_descriptor(desc, cats, subs)
    assert r.per_category["a"].accuracy == 1.0 and r.per_category["b"].accuracy == 0.0
    assert r.accuracy == 0.5


def test_rank_sorts_by_distance_without_the_query():
    desc = np.array([[0.0], [3.0], [1.0], [2.0]])
    pos, d = rank(desc, 0)
    assert pos.tolist() == [2, 3, 1] and d.tolist() == [1.0, 2.0, 3.0]


def test_no_subclasses_is_an_error():
    with pytest.raises(EvaluationError):
        evaluate_descriptor(np.zeros((3, 2)), ["a"] * 3, ["x"] * 3)


def test_pr_figure_writes_a_png(tmp_path):
    desc = np.array([[0.0], [0.1], [5.0], [5.1]])
    r = evaluate_descriptor(desc, ["c"] * 4, ["x", "x", "y", "y"])
    save_figure(pr_figure({"mean": r}), tmp_path / "pr.png")
    assert (tmp_path / "pr.png").read_bytes()[:4] == b"\x89PNG"


def test_d2_is_a_normalised_scale_free_histogram():
    from core.evaluation.d2 import d2_histogram

    pts = np.random.default_rng(0).uniform(size=(200, 3))
    h = d2_histogram(pts)
    assert h.sum() == pytest.approx(1.0)
    assert np.allclose(d2_histogram(pts * 7.0), h)


def test_retrieval_results_for_the_app_are_cached(ae_model, small_data, tmp_path):
    from core.assets import DEFAULT_MODEL
    from core.evaluation.descriptors import clear_memory_cache
    from core.evaluation.retrieval import query_shape, retrieval_results

    clear_memory_cache()  # every stage runs (an earlier test may have cached these codes)
    seen = []
    codes, res = retrieval_results(DEFAULT_MODEL, small_data, [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11],
                                   cache_dir=tmp_path, model=ae_model,
                                   progress=lambda d, t, stage: seen.append((stage, d, t)))
    assert set(res) == {"mean", "root", "d2"}
    # every stage reports progress, up to its total
    stages = [s for s, _, _ in seen]
    assert {"inferring hierarchies", "D2 descriptors", "ranking by the mean descriptor",
            "ranking by the d2 descriptor"} <= set(stages)
    for stage in set(stages):
        last = [(d, t) for s, d, t in seen if s == stage][-1]
        assert last[0] == last[1] == 12
    assert retrieval_results(DEFAULT_MODEL, small_data, [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11])[1] is res
    clear_memory_cache()  # read back from the cache files: nothing is computed again
    seen.clear()
    again = retrieval_results(DEFAULT_MODEL, small_data, [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11], cache_dir=tmp_path,
                              model=ae_model, progress=lambda d, t, stage: seen.append(stage))[1]
    assert seen == [] and again is not res
    assert again["mean"].to_json() == res["mean"].to_json()
    n = query_shape(codes, 0, k=3)
    assert len(n.positions) == 3 and 0 not in n.positions.tolist()
    assert np.all(np.diff(n.distances) >= 0)
    assert all(codes.categories[p] == codes.categories[0] for p in n.positions)


def test_shapes_without_a_subclass_are_left_out():
    desc = np.array([[0.0], [0.1], [5.0], [5.1], [0.05], [5.05]])
    subs = ["x", "x", "y", "y", "", ""]  # the last two have no sub-class: neither queries nor matches
    r = evaluate_descriptor(desc, ["c"] * 6, subs)
    assert r.per_category["c"].queries == 4 and r.accuracy == 1.0
    assert r.mean_average_precision == pytest.approx(1.0)
    assert r.to_json()["per_category"]["c"]["pr_curve"]["precision"][0] == 1.0


def test_queries_without_a_match_count_for_accuracy_only_and_are_told_apart():
    desc = np.array([[0.0], [0.1], [5.0], [9.0]])
    subs = ["x", "x", "y", "z"]  # y and z have one shape each: no match to rank
    r = evaluate_descriptor(desc, ["c"] * 4, subs)
    c = r.to_json()["per_category"]["c"]
    assert c["queries"] == 4 and c["queries_with_matches"] == 2
    assert r.accuracy == pytest.approx(0.5) and r.mean_average_precision == pytest.approx(1.0)


def test_equally_near_neighbours_share_the_credit_whatever_their_order():
    # query 0 (x) has shapes 1 (x) and 2 (y) at the same distance: ½ right, in either order
    desc = np.array([[0.0], [1.0], [-1.0], [10.0], [10.5]])
    subs = ["x", "x", "y", "y", "x"]
    a = evaluate_descriptor(desc, ["c"] * 5, subs).per_category["c"].accuracy
    perm = [0, 2, 1, 3, 4]
    b = evaluate_descriptor(desc[perm], ["c"] * 5, [subs[i] for i in perm]).per_category["c"].accuracy
    # queries: 0 → {1, 2} tie: ½; 1 → 0: right; 2 → 0: wrong; 3 → 4: wrong; 4 → 3: wrong
    assert a == b == pytest.approx((0.5 + 1 + 0 + 0 + 0) / 5)


def test_descriptors_that_are_not_finite_are_an_error():
    desc = np.array([[0.0], [np.nan], [5.0], [5.1]])
    with pytest.raises(EvaluationError, match="not finite"):
        evaluate_descriptor(desc, ["c"] * 4, ["x", "x", "y", "y"])
    with pytest.raises(EvaluationError, match="do not match"):
        evaluate_descriptor(np.zeros((3, 1)), ["c"] * 4, ["x", "x", "y", "y"])
