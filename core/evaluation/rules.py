"""Learned grouping rules (§7 and the appendix): Wang et al.'s seven precedence rules as box
arrangements in a plane, each with the merge order the rule expects.

Each arrangement is flat (boxes in the x–y plane, thin in z, about the size of the data set's
shapes) and comes with its adjacency and symmetry groups written out by hand — the test is of
the order in which the model merges, not of the structure analysis. The inferred tree fixes the
order of dependent merges (a node is made before its ancestors), so every expectation is stated
as nodes that must (or must not) appear: e.g. M1 expects the symmetric pair to be one SYM node
below its assembly with the base, rather than each member assembled to the base on its own.
Every rule has several variants (sizes, spacing, counts, orientation); a rule passes only when
all its variants pass.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..box import OrientedBox
from ..hierarchy import NodeType
from ..model.infer import InferredHierarchy, infer_hierarchy
from .descriptors import SEARCH
from ..structure.symmetry_detect import DetectedSymmetry
from ..symmetry import Symmetry

RULES = ("M1", "M2", "G1", "G2", "G3", "A1", "A2")
RULE_TEXT = {
    "M1": "grouping by symmetry before assembly",
    "M2": "assembly before grouping when the assembled nodes belong to groups with the same symmetry",
    "G1": "higher-order symmetry groups before lower-order ones",
    "G2": "with only order-2 groups, reflection before rotation and translation",
    "G3": "otherwise, the group of members closer together first",
    "A1": "symmetry-preserving assembly before symmetry-breaking assembly",
    "A2": "otherwise, the stronger (closer, longer) contact first",
}
#: The rules the symmetry-preserving search (``infer_hierarchy(..., symmetric=True)``) imposes
#: itself: with it they pass whatever the model, so they say nothing of what it learned.
ENFORCED_BY_SYMMETRIC = ("M1", "M2")
THICKNESS = 0.08
SHAPE_EXTENT = 1.4  # the data set's shapes: centred, longest extent 1.4
_X = np.array([1.0, 0.0, 0.0])
_Y = np.array([0.0, 1.0, 0.0])


@dataclass
class RuleCase:
    """One arrangement: boxes, adjacency pairs, symmetry groups, what the rule expects (text) and
    ``check(inferred) → bool``."""

    rule: str
    variant: str
    boxes: list[OrientedBox]
    adjacency: list[tuple[int, int]]
    symmetries: list[DetectedSymmetry]
    expected: str
    check: Callable[[InferredHierarchy], bool] = field(repr=False)


@dataclass
class CaseResult:
    rule: str
    variant: str
    passed: bool
    expected: str
    tree: str


def box(cx: float, cy: float, w: float, h: float) -> OrientedBox:
    """An axis-aligned box centred at (cx, cy, 0), w × h in the plane."""
    return OrientedBox.axis_aligned([cx, cy, 0.0], [w, h, THICKNESS])


def mirror_x(orbits) -> DetectedSymmetry:
    """Reflection in the plane x = 0."""
    return DetectedSymmetry(Symmetry.reflection(_X, np.zeros(3)), [tuple(o) for o in orbits])


def mirror_y(y0: float, orbits) -> DetectedSymmetry:
    return DetectedSymmetry(Symmetry.reflection(_Y, [0.0, y0, 0.0]), [tuple(o) for o in orbits])


def translation(step, orbit) -> DetectedSymmetry:
    return DetectedSymmetry(Symmetry.translation(np.asarray(step, float), len(orbit)), [tuple(orbit)])


# --- expectations on the inferred tree ----------------------------------------------------------
def nodes_of(inf: InferredHierarchy) -> list[tuple[object, frozenset]]:
    return [(n, inf.parts_of(n)) for n in inf.hierarchy.post_order()]


def has_node(inf: InferredHierarchy, parts, node_type: NodeType | None = None, kind: str | None = None,
             fold: int | None = None, child_leaf: bool | None = None) -> bool:
    want = frozenset(parts)
    for n, p in nodes_of(inf):
        if p != want or (node_type is not None and n.type is not node_type):
            continue
        if kind is not None and (n.type is not NodeType.SYM or n.symmetry.kind.value != kind):
            continue
        if fold is not None and (n.type is not NodeType.SYM or n.symmetry.fold != fold):
            continue
        if child_leaf is not None and (n.type is not NodeType.SYM or (n.child.type is NodeType.BOX) != child_leaf):
            continue
        return True
    return False


def has_any(inf, alternatives, **kw) -> bool:
    return any(has_node(inf, a, **kw) for a in alternatives)


# --- the arrangements -----------------------------------------------------------------------------
def _m1(variant, post_w, post_h, gap, below):
    bar = box(0, 0, 1.2, 0.12)
    y = -(0.06 + post_h / 2) if below else 0.06 + post_h / 2
    boxes = [bar, box(-gap / 2, y, post_w, post_h), box(gap / 2, y, post_w, post_h)]
    return RuleCase("M1", variant, boxes, [(0, 1), (0, 2)], [mirror_x([(1, 2)])],
                    "the mirrored pair {1, 2} is one SYM node, assembled with the bar 0 afterwards",
                    lambda inf: has_node(inf, {1, 2}, NodeType.SYM))


def _m2(variant, leg_h, foot_w, span):
    top = box(0, 0, span + 0.1, 0.1)
    ly = -(0.05 + leg_h / 2)
    fy = -(0.05 + leg_h + 0.04)
    fx = span / 2 + foot_w / 2 - 0.05  # feet point outward from the legs' bottoms
    boxes = [top, box(-span / 2, ly, 0.1, leg_h), box(span / 2, ly, 0.1, leg_h),
             box(-fx, fy, foot_w, 0.08), box(fx, fy, foot_w, 0.08)]
    adj = [(0, 1), (0, 2), (1, 3), (2, 4)]
    sym = [mirror_x([(1, 2), (3, 4)])]

    def check(inf):
        return (has_any(inf, [{1, 3}, {2, 4}], node_type=NodeType.ADJ)
                and has_node(inf, {1, 2, 3, 4}, NodeType.SYM) and not has_node(inf, {1, 2})
                and not has_node(inf, {3, 4}))

    return RuleCase("M2", variant, boxes, adj, sym,
                    "leg+foot {1, 3} (or {2, 4}) assembled first, then one SYM over {1, 2, 3, 4}; "
                    "never the legs {1, 2} or feet {3, 4} grouped on their own", check)


def _posts(k, spacing, post_w, post_h):
    xs = (np.arange(k) - (k - 1) / 2) * spacing
    bar = box(0, 0, spacing * (k - 1) + post_w + 0.2, 0.12)
    posts = [box(float(x), 0.06 + post_h / 2, post_w, post_h) for x in xs]
    return [bar] + posts, [(0, i + 1) for i in range(k)], list(range(1, k + 1)), xs


def _g1(variant, k, spacing, post_w, post_h):
    boxes, adj, posts, _ = _posts(k, spacing, post_w, post_h)
    pairs = [(posts[i], posts[k - 1 - i]) for i in range(k // 2)]
    sym = [translation([spacing, 0, 0], posts), mirror_x(pairs)]
    return RuleCase("G1", variant, boxes, adj, sym,
                    f"the {k} posts grouped at once by the {k}-fold translation (one SYM over a single post)",
                    lambda inf: has_node(inf, posts, NodeType.SYM, kind="translation", fold=k, child_leaf=True))


def _g2(variant, spacing, post_w, post_h):
    boxes, adj, posts, _ = _posts(2, spacing, post_w, post_h)
    sym = [translation([spacing, 0, 0], posts), mirror_x([tuple(posts)])]
    return RuleCase("G2", variant, boxes, adj, sym,
                    "the two posts grouped by the reflection, not the 2-fold translation",
                    lambda inf: has_node(inf, posts, NodeType.SYM, kind="reflection"))


def _g3(variant, near, far, w, h, horizontal):
    # four congruent boxes at (±near/2, ±far/2) (or transposed): two mirror planes, both of order 2
    if horizontal:
        pos = [(-near / 2, far / 2), (near / 2, far / 2), (-near / 2, -far / 2), (near / 2, -far / 2)]
        size = (w, h)
    else:
        pos = [(-far / 2, near / 2), (-far / 2, -near / 2), (far / 2, near / 2), (far / 2, -near / 2)]
        size = (h, w)
    boxes = [box(x, y, *size) for x, y in pos]
    if horizontal:  # close pairs (0, 1), (2, 3) are mirrored in x = 0
        sym = [mirror_x([(0, 1), (2, 3)]), mirror_y(0.0, [(0, 2), (1, 3)])]
    else:  # close pairs (0, 1), (2, 3) are mirrored in y = 0
        sym = [mirror_y(0.0, [(0, 1), (2, 3)]), mirror_x([(0, 2), (1, 3)])]
    return RuleCase("G3", variant, boxes, [], sym,
                    "the close pairs {0, 1} / {2, 3} grouped first, then the far mirror over them",
                    lambda inf: has_any(inf, [{0, 1}, {2, 3}], node_type=NodeType.SYM)
                    and not has_any(inf, [{0, 2}, {1, 3}]))


def _a1(variant, bar_w, top_w, side_h):
    bar = box(0, 0, bar_w, 0.12)
    top_h = 0.3
    top = box(0, 0.06 + top_h / 2, top_w, top_h)  # centred: bar + top keeps the bar's mirror symmetry
    side = box(bar_w / 2 + top_w / 2, 0.06 - side_h / 2 + 0.06, top_w, side_h)  # one side only: breaks it
    boxes = [bar, top, side]
    return RuleCase("A1", variant, boxes, [(0, 1), (0, 2)], [],
                    "the centred box 1 assembled with the bar 0 (symmetry-preserving) before the side box 2",
                    lambda inf: has_node(inf, {0, 1}, NodeType.ADJ))


def _a2(variant, strong_left, a_w, b_w, c_h):
    # a chain: A sits on B along a whole edge (strong contact); C touches B's end face along a short
    # overlap (weak contact)
    b = box(0, 0, b_w, 0.14)
    a = box(0, 0.07 + 0.1, a_w, 0.2)
    cx = b_w / 2 + 0.1
    c = box(cx if strong_left else -cx, 0.07 - c_h / 2 + 0.03, 0.2, c_h)
    boxes = [a, b, c]
    return RuleCase("A2", variant, boxes, [(0, 1), (1, 2)], [],
                    "the boxes in long contact {0, 1} assembled before the short contact {1, 2}",
                    lambda inf: has_node(inf, {0, 1}, NodeType.ADJ))


def normalised(case: RuleCase, extent: float = SHAPE_EXTENT) -> RuleCase:
    """The arrangement moved and scaled as the data set's shapes are: bounding box centred at the
    origin, longest in-plane extent ``extent``; boxes stay THICKNESS thin; symmetries follow."""
    corners = np.concatenate([b.corners() for b in case.boxes])
    lo, hi = corners.min(0), corners.max(0)
    centre = 0.5 * (lo + hi)
    centre[2] = 0.0
    k = extent / float(max(hi[0] - lo[0], hi[1] - lo[1]))
    boxes = [OrientedBox.axis_aligned((b.center - centre) * k, [b.lengths[0] * k, b.lengths[1] * k, THICKNESS])
             for b in case.boxes]
    syms = _mapped(case.symmetries, lambda v: v * k, lambda d: d, lambda p: (p - centre) * k)
    return RuleCase(case.rule, case.variant, boxes, case.adjacency, syms, case.expected, case.check)


def _mapped(symmetries: list[DetectedSymmetry], step, direction, point) -> list[DetectedSymmetry]:
    """The groups carried along with their boxes: a translation's ``step`` vector, reflection
    normals and rotation axes (``direction``) and their points (``point``) mapped; orbits kept."""
    return [DetectedSymmetry(d.symmetry.mapped(step, direction, point), list(d.orbits)) for d in symmetries]


#: The planes an arrangement can be laid in: each turns the drawing's x (across) and y (up) onto
#: the shapes' axes. The data set's shapes stand upright (y up): "front" and "side" keep y up,
#: "top" lays the drawing flat, as a floor plan (its y becomes +z).
PLANES = {
    "front": np.eye(3),  # x–y: x across, y up
    "side": np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]),  # z–y: x → +z
    "top": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),  # x–z: y → +z
}


def front_view_plane(shapes, limit: int = 300) -> str:
    """The key of PLANES in which the data set's shapes are seen from the front: the arrangements
    are drawn as front views (up, and left–right across the mirror planes of Wang et al.'s
    figures), so they are laid in the plane of the up axis and the normal of the shapes' mirror
    planes. Counts the reflections of the first hierarchy of up to ``limit`` shapes: "side" (the
    z–y plane) when their normals run mostly along z, as in the default set and the GRASS chairs,
    else "front" (x–y)."""
    along = np.zeros(3)
    for shape in list(shapes)[:limit]:
        if not shape.hierarchies:
            continue
        for n in shape.hierarchies[0].post_order():
            if n.type is NodeType.SYM and n.symmetry.kind.value == "reflection":
                along[int(np.argmax(np.abs(n.symmetry.direction)))] += 1
    return "side" if along[2] > along[0] else "front"


PLANE_AXES = {"front": "x–y", "side": "z–y", "top": "x–z"}


def turned(case: RuleCase, plane: str) -> RuleCase:
    """The arrangement laid in ``plane`` (a key of PLANES): boxes and symmetries turned about the
    origin, adjacency and expectations unchanged."""
    if plane not in PLANES:
        raise ValueError(f"plane must be one of {sorted(PLANES)}, got {plane!r}")
    r = PLANES[plane]
    boxes = [b.transformed(r, np.zeros(3)) for b in case.boxes]
    syms = _mapped(case.symmetries, r.__matmul__, r.__matmul__, r.__matmul__)
    return RuleCase(case.rule, case.variant, boxes, case.adjacency, syms, case.expected, case.check)


def rule_cases(normalise: bool = True, plane: str = "front") -> list[RuleCase]:
    """Every variant of every rule, in RULES order (``normalise``: as the data set's shapes, see
    :func:`normalised`), laid in ``plane`` (see PLANES; default the x–y plane)."""
    cases = _raw_cases()
    cases = [normalised(c) for c in cases] if normalise else cases
    return cases if plane == "front" else [turned(c, plane) for c in cases]


def _raw_cases() -> list[RuleCase]:
    return [
        _m1("tall posts", 0.1, 0.6, 0.8, False), _m1("short wide posts", 0.3, 0.25, 0.7, False),
        _m1("legs below", 0.1, 0.5, 1.0, True),
        _m2("long legs", 0.6, 0.3, 0.9), _m2("short legs, long feet", 0.35, 0.45, 0.7),
        _m2("wide", 0.5, 0.25, 1.2),
        _g1("3 posts", 3, 0.45, 0.1, 0.5), _g1("4 posts", 4, 0.35, 0.1, 0.5), _g1("5 posts", 5, 0.28, 0.08, 0.4),
        _g2("close", 0.4, 0.1, 0.5), _g2("far", 1.0, 0.1, 0.5), _g2("wide posts", 0.6, 0.3, 0.3),
        _g3("rows", 0.35, 0.9, 0.25, 0.15, True), _g3("columns", 0.35, 0.9, 0.25, 0.15, False),
        _g3("tight rows", 0.3, 1.2, 0.2, 0.2, True),
        _a1("narrow top", 1.0, 0.2, 0.3), _a1("wide top", 1.0, 0.4, 0.3), _a1("long side", 0.8, 0.2, 0.5),
        _a2("weak right", True, 0.9, 1.0, 0.1), _a2("weak left", False, 0.9, 1.0, 0.1),
        _a2("longer chain", True, 0.6, 0.8, 0.06),
    ]


def _describe(inf: InferredHierarchy) -> str:
    def rec(n):
        p = sorted(inf.parts_of(n))
        if n.type is NodeType.BOX:
            return str(n.part)
        if n.type is NodeType.ADJ:
            return f"ADJ({rec(n.left)}, {rec(n.right)})"
        return f"SYM-{n.symmetry.kind.value[:4]}{n.symmetry.fold}({rec(n.child)})→{p}"

    return rec(inf.hierarchy.root)


def diagnose(model, case: RuleCase, inferred: InferredHierarchy, trees: int = 60) -> dict:
    """Is a miss the search's or the model's? The model's reconstruction error (mean per leaf, as
    inference scores finished trees) of the inferred tree beside the best of ``trees`` random
    hierarchies of the arrangement that meet the expectation (None when none of them does)."""
    from ..model.plan import collate, plan_tree
    from ..structure.synthesis import synthesize_hierarchies

    hs = synthesize_hierarchies(case.boxes, case.adjacency, case.symmetries, trees, seed=0)
    ok = []
    for h in hs:
        parts = {}
        for n in h.post_order():  # parts under each node: leaves' parts, images through the symmetry maps
            parts[id(n)] = _parts_of(n, parts, case)
        if case.check(InferredHierarchy(h, parts)):
            ok.append(h)
    errs = model.recon_errors(collate([plan_tree(h, subtrees=False) for h in [inferred.hierarchy] + ok]))
    return {"inferred_error": float(errs[0]), "best_expected_error": float(errs[1:].min()) if ok else None,
            "expected_trees_found": len(ok)}


def _parts_of(n, parts, case: RuleCase) -> frozenset:
    if n.type is NodeType.BOX:
        return frozenset([n.part])
    if n.type is NodeType.ADJ:
        return parts[id(n.left)] | parts[id(n.right)]
    child = parts[id(n.child)]
    for s in case.symmetries:  # the detected group this SYM node stands for
        if s.symmetry is n.symmetry:
            out = set(child)
            for m in s.part_maps():
                out |= {m[p] for p in child if p in m}
            return frozenset(out)
    return child


def run_rules(model, cases: list[RuleCase] | None = None, diagnostics: bool = False,
              search: dict | None = None) -> dict:
    """Infer every arrangement with ``model`` and check it. JSON-ready:
    {"passed": rules passed, "total": 7, "per_rule": {rule: {"passed", "variants": [...]}},
    "enforced": the rules the search imposes (ENFORCED_BY_SYMMETRIC with a symmetric search, else
    none), "learned_passed" / "learned_total": the others, which the model decides}.
    ``diagnostics``: add :func:`diagnose`'s errors to every case that fails. ``search``: keyword
    arguments of :func:`infer_hierarchy` (default: the evaluations' SEARCH)."""
    cases = rule_cases() if cases is None else cases
    search = SEARCH if search is None else search
    results = []
    diag = {}
    for c in cases:
        inf = infer_hierarchy(model, c.boxes, c.adjacency, c.symmetries, **search)
        results.append(CaseResult(c.rule, c.variant, bool(c.check(inf)), c.expected, _describe(inf)))
        if diagnostics and not results[-1].passed:
            diag[(c.rule, c.variant)] = diagnose(model, c, inf)
    per_rule = {}
    for r in RULES:
        rs = [x for x in results if x.rule == r]
        if not rs:
            continue
        per_rule[r] = {"passed": all(x.passed for x in rs), "rule": RULE_TEXT[r],
                       "variants_passed": sum(x.passed for x in rs), "variants": len(rs),
                       "cases": [{"variant": x.variant, "passed": x.passed, "expected": x.expected, "tree": x.tree}
                                 | diag.get((x.rule, x.variant), {}) for x in rs]}
    enforced = [r for r in ENFORCED_BY_SYMMETRIC if r in per_rule] if search.get("symmetric") else []
    for r in enforced:
        per_rule[r]["enforced"] = True
    learned = [r for r in per_rule if r not in enforced]
    out = {"passed": sum(v["passed"] for v in per_rule.values()), "total": len(per_rule), "per_rule": per_rule,
           "enforced": enforced, "learned_passed": sum(per_rule[r]["passed"] for r in learned),
           "learned_total": len(learned),
           "search": {k: v for k, v in search.items() if k != "prior"}}
    if search.get("prior") is not None:
        out["prior"] = search["prior"].describe()
    return out


def agreement(results: list[dict], names: list[str]) -> dict:
    """Which rules several models follow: ``results`` are :func:`run_rules` results (one per
    model, the same cases), ``names`` their labels. JSON-ready: {"models": [{"model", "passed",
    "prior" (the summary of its search's node prior, or None), "variants_passed": {rule: n}}], "per_rule": {rule: {"models_passed": n, "variants_passed":
    [n per model], "variants": n}}, "followed_by_all": [rules every model passes], "followed_by_none":
    [rules no model passes]}. A rule that only some models follow is decided by training luck
    (the seed, the code size), not learned from the data."""
    if len(results) != len(names) or not results:
        raise ValueError("agreement needs one name per result, and at least one result")
    rules = [r for r in RULES if all(r in res["per_rule"] for res in results)]
    per = {r: {"models_passed": sum(res["per_rule"][r]["passed"] for res in results),
               "variants_passed": [res["per_rule"][r]["variants_passed"] for res in results],
               "variants": results[0]["per_rule"][r]["variants"]} for r in rules}
    return {"models": [{"model": n, "passed": res["passed"], "prior": res.get("prior"),
                        "variants_passed": {r: res["per_rule"][r]["variants_passed"] for r in rules}}
                       for n, res in zip(names, results)],
            "per_rule": per,
            "followed_by_all": [r for r in rules if per[r]["models_passed"] == len(results)],
            "followed_by_none": [r for r in rules if per[r]["models_passed"] == 0]}


def rules_figure(cases: list[RuleCase], result: dict):
    """A matplotlib Figure: every arrangement (x–y outline, parts numbered), green when passed."""
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    cols = 3
    rows = len(RULES)
    fig = Figure(figsize=(3.0 * cols, 2.2 * rows))
    axes = fig.subplots(rows, cols, squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for i, r in enumerate(RULES):
        cs = [c for c in cases if c.rule == r]
        info = result["per_rule"].get(r, {}).get("cases", [])
        for j, c in enumerate(cs[:cols]):
            ax = axes[i, j]
            ok = info[j]["passed"] if j < len(info) else None
            color = "tab:green" if ok else "tab:red"
            for k, b in enumerate(c.boxes):
                x, y = b.center[0] - b.lengths[0] / 2, b.center[1] - b.lengths[1] / 2
                ax.add_patch(Rectangle((x, y), b.lengths[0], b.lengths[1], fill=False, color=color))
                ax.text(b.center[0], b.center[1], str(k), ha="center", va="center", fontsize=7)
            ax.set_xlim(-1.0, 1.0)
            ax.set_ylim(-1.0, 1.0)
            ax.set_aspect("equal")
            imposed = " (imposed)" if result["per_rule"].get(r, {}).get("enforced") else ""
            ax.set_title(f"{r} {c.variant}: {'pass' if ok else 'fail'}{imposed}", fontsize=8)
    plane = result.get("plane")
    if plane not in (None, "front"):  # the cases are drawn as designed, in the drawing's own x–y
        fig.suptitle(f"drawn as designed; inferred laid in the {plane} plane ({PLANE_AXES[plane]})", fontsize=9)
        fig.tight_layout(rect=(0, 0, 1, 0.985))
    else:
        fig.tight_layout()
    return fig
