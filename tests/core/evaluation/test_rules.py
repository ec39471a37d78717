import numpy as np
import pytest

from core.evaluation.rules import PLANES, RULES, RuleCase, box, has_node, mirror_x, rule_cases, run_rules
from core.hierarchy import AdjNode, BoxNode, Hierarchy, NodeType, SymNode
from core.model.infer import InferredHierarchy
from core.structure.adjacency import box_adjacency


def inferred(root, parts):
    """An InferredHierarchy from a hand-built tree and {node: parts}."""
    return InferredHierarchy(Hierarchy(root), {id(n): frozenset(p) for n, p in parts.items()})


@pytest.mark.parametrize("plane", sorted(PLANES))
def test_every_rule_has_several_variants_and_consistent_geometry(plane):
    cases = rule_cases(plane=plane)
    for r in RULES:
        assert sum(c.rule == r for c in cases) >= 3, r
    for c in cases:
        assert sorted(box_adjacency(c.boxes)) == sorted(c.adjacency), (c.rule, c.variant)
        for s in c.symmetries:  # each orbit really is mapped member to member
            tr = s.symmetry.transforms()
            for o in s.orbits:
                for j in range(1, s.symmetry.fold):
                    img = c.boxes[o[0]].transformed(*tr[j])
                    assert img.same_geometry(c.boxes[o[j % len(o)]], 1e-6), (c.rule, c.variant)


def test_planes_lay_the_drawing_where_they_say():
    """front: thin along z; side: thin along x, the drawing's x along +z; top: thin along y, the
    drawing's y along +z. G1's translation follows the drawing's x."""
    front = rule_cases()
    thin = {"front": 2, "side": 0, "top": 1}
    for plane, axis in thin.items():
        cases = rule_cases(plane=plane)
        for f, c in zip(front, cases):
            assert (f.rule, f.variant) == (c.rule, c.variant)
            for bf, bc in zip(f.boxes, c.boxes):
                lo = bc.corners().min(0)
                hi = bc.corners().max(0)
                assert hi[axis] - lo[axis] == pytest.approx(0.08, abs=1e-9)  # THICKNESS
                assert np.allclose(bc.center, PLANES[plane] @ bf.center)
        g1 = next(c for c in cases if c.rule == "G1")
        step = next(s.symmetry for s in g1.symmetries if s.symmetry.kind.value == "translation").direction
        want = {"front": [1, 0, 0], "side": [0, 0, 1], "top": [1, 0, 0]}[plane]
        assert np.allclose(step / np.linalg.norm(step), want)
    with pytest.raises(ValueError, match="plane"):
        rule_cases(plane="diagonal")


def test_m1_check_tells_the_expected_order_from_the_other():
    case = next(c for c in rule_cases() if c.rule == "M1")
    b = [BoxNode(x, part=i) for i, x in enumerate(case.boxes)]
    sym = SymNode(b[1], case.symmetries[0].symmetry)
    good = AdjNode(b[0], sym)
    assert case.check(inferred(good, {b[0]: {0}, b[1]: {1}, sym: {1, 2}, good: {0, 1, 2}}))
    b = [BoxNode(x, part=i) for i, x in enumerate(case.boxes)]
    inner = AdjNode(b[0], b[1])
    bad = AdjNode(inner, b[2])
    assert not case.check(inferred(bad, {b[0]: {0}, b[1]: {1}, b[2]: {2}, inner: {0, 1}, bad: {0, 1, 2}}))


def _tree(case, spec):
    """An InferredHierarchy from a nested spec: a part index (leaf), ("ADJ", a, b), or
    ("SYM", child, k) grouping ``child`` by the case's k-th symmetry (its parts: every orbit
    member of the child's parts)."""
    parts = {}

    def build(x):
        if isinstance(x, int):
            n = BoxNode(case.boxes[x], part=x)
            parts[n] = {x}
        elif x[0] == "ADJ":
            a, b = build(x[1]), build(x[2])
            n = AdjNode(a, b)
            parts[n] = parts[a] | parts[b]
        else:
            c = build(x[1])
            det = case.symmetries[x[2]]
            n = SymNode(c, det.symmetry)
            parts[n] = set().union(*[set(o) for o in det.orbits if set(o) & parts[c]]) | parts[c]
        return n

    return inferred(build(spec), parts)


# per rule, on its first variant: the tree the rule expects, and one it does not
RULE_TREES = {
    "M1": (("ADJ", 0, ("SYM", 1, 0)), ("ADJ", ("ADJ", 0, 1), 2)),
    "M2": (("ADJ", 0, ("SYM", ("ADJ", 1, 3), 0)), ("ADJ", ("ADJ", 0, ("SYM", 1, 0)), ("SYM", 3, 0))),
    "G1": (("ADJ", 0, ("SYM", 1, 0)), ("ADJ", ("ADJ", 0, ("SYM", 1, 1)), 2)),  # translation / reflection pair
    "G2": (("ADJ", 0, ("SYM", 1, 1)), ("ADJ", 0, ("SYM", 1, 0))),  # reflection / translation
    "G3": (("SYM", ("SYM", 0, 0), 1), ("SYM", ("SYM", 0, 1), 0)),  # near pairs first / far pairs first
    "A1": (("ADJ", ("ADJ", 0, 1), 2), ("ADJ", ("ADJ", 0, 2), 1)),
    "A2": (("ADJ", ("ADJ", 0, 1), 2), ("ADJ", 0, ("ADJ", 1, 2))),
}


@pytest.mark.parametrize("rule", RULES)
def test_each_rule_check_tells_the_expected_order_from_another(rule):
    case = next(c for c in rule_cases() if c.rule == rule)
    good, bad = RULE_TREES[rule]
    assert case.check(_tree(case, good)), rule
    assert not case.check(_tree(case, bad)), rule


def test_a_forced_arrangement_passes_with_a_real_model(ae_model):
    # two mirrored boxes, not touching: the only merge there is, is the symmetry
    boxes = [box(-0.4, 0, 0.2, 0.5), box(0.4, 0, 0.2, 0.5)]
    forced = RuleCase("M1", "forced", boxes, [], [mirror_x([(0, 1)])], "SYM{0, 1}",
                      lambda inf: has_node(inf, {0, 1}, NodeType.SYM, kind="reflection"))
    res = run_rules(ae_model, [forced])
    assert res == {"passed": 1, "total": 1, "per_rule": res["per_rule"], "enforced": ["M1"], "learned_passed": 0,
                   "learned_total": 0, "search": {"beam": 1, "symmetric": True}}
    assert res["per_rule"]["M1"]["cases"][0]["tree"] in ("SYM-refl2(0)→[0, 1]", "SYM-refl2(1)→[0, 1]")


def test_m1_follows_when_unmerged_parts_score_nothing(ae_model):
    # the shipped model reconstructs the mirrored posts as one SYM node better than either
    # post assembled with the bar; the greedy search takes that merge once lone parts add nothing
    cases = [c for c in rule_cases() if c.rule == "M1"]
    res = run_rules(ae_model, cases, search={"beam": 1, "singletons": "zero", "symmetric": False})
    assert res["per_rule"]["M1"]["variants_passed"] == 3 and res["search"]["singletons"] == "zero"


def test_run_rules_reports_every_rule(ae_model):
    cases = [c for c in rule_cases() if c.variant in {"tall posts", "long legs", "3 posts", "close", "rows",
                                                      "narrow top", "weak right"}]
    res = run_rules(ae_model, cases)
    assert res["total"] == 7 and set(res["per_rule"]) == set(RULES)
    assert res["passed"] == sum(v["passed"] for v in res["per_rule"].values())
    assert all(v["passed"] == (v["variants_passed"] == v["variants"] == 1) for v in res["per_rule"].values())
    assert np.all([len(v["cases"]) == 1 for v in res["per_rule"].values()])


def test_diagnosis_compares_the_inferred_tree_with_expected_ones(ae_model):
    from core.evaluation.rules import diagnose
    from core.model.infer import infer_hierarchy

    case = next(c for c in rule_cases() if c.rule == "G2")
    inf = infer_hierarchy(ae_model, case.boxes, case.adjacency, case.symmetries)
    d = diagnose(ae_model, case, inf, trees=20)
    assert d["expected_trees_found"] > 0 and d["best_expected_error"] >= 0 and d["inferred_error"] >= 0


def _result(variants: dict) -> dict:
    """A run_rules-shaped result from {rule: variants passed (of 3)}."""
    per = {r: {"passed": n == 3, "variants_passed": n, "variants": 3} for r, n in variants.items()}
    return {"passed": sum(v["passed"] for v in per.values()), "total": len(per), "per_rule": per}


def test_agreement_tells_rules_every_model_follows_from_luck():
    from core.evaluation.rules import agreement

    a = _result({"M1": 3, "G2": 3, "A2": 0})
    b = _result({"M1": 3, "G2": 1, "A2": 0})
    c = _result({"M1": 3, "G2": 3, "A2": 2})
    ag = agreement([a, b, c], ["a", "b", "c"])
    assert ag["followed_by_all"] == ["M1"] and ag["followed_by_none"] == ["A2"]
    assert ag["per_rule"]["G2"] == {"models_passed": 2, "variants_passed": [3, 1, 3], "variants": 3}
    assert [m["passed"] for m in ag["models"]] == [2, 1, 2] and ag["models"][1]["model"] == "b"
    assert list(ag["per_rule"]) == ["M1", "G2", "A2"]  # RULES order
    with pytest.raises(ValueError):
        agreement([a, b], ["a"])
    with pytest.raises(ValueError):
        agreement([], [])


def test_the_front_view_plane_follows_the_shapes_mirror_planes():
    from types import SimpleNamespace

    from core.evaluation.rules import front_view_plane
    from core.formats import load_dataset
    from core.hierarchy import AdjNode, BoxNode, Hierarchy, SymNode
    from core.symmetry import Symmetry

    from core.assets import DEFAULT_DATASET

    assert front_view_plane(load_dataset(DEFAULT_DATASET, max_hierarchies=1).shapes) == "side"  # left–right is z

    def shape(normal):
        b = [BoxNode(box(0, 0, 1, 0.1)), BoxNode(box(0.3, 0.3, 0.1, 0.5))]
        return SimpleNamespace(hierarchies=[Hierarchy(AdjNode(b[0], SymNode(b[1], Symmetry.reflection(normal, [0, 0, 0]))))])

    assert front_view_plane([shape([1.0, 0, 0])] * 3 + [shape([0, 0, 1.0])]) == "front"
    assert front_view_plane([shape([1.0, 0, 0])] + [shape([0, 0, 1.0])] * 2) == "side"
    assert front_view_plane([]) == "front"  # nothing to go by: the drawing's own x–y plane
