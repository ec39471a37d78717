import time

import numpy as np
import pytest
import trimesh

from core.box import OrientedBox, boxes_from_array
from core.errors import GeometryError, HierarchyError
from core.formats import read_training_data
from core.hierarchy import Hierarchy, NodeType
from core.procedural import generate
from core.procedural import primitives as P
from core.procedural.base import ShapeBuilder
from core.structure.analyze import analyze_boxes, analyze_meshes
from core.structure.symmetry_detect import Tolerance
from core.structure.synthesis import (DisconnectedShapeError, rule_hierarchy, synthesize_hierarchies,
                                     validate_hierarchy)
from core.symmetry import SymmetryKind


def _orbits(analysis, kind):
    return {frozenset(o) for s in analysis.symmetries if s.kind == kind for o in s.orbits}


def _truth(shape, kind):
    return {frozenset(o) for s in shape.symmetries if s.kind == kind for o in s.orbits}


@pytest.mark.parametrize("index", range(10))
def test_chairs_analysis_matches_ground_truth(index):
    g = generate("chair", index, seed=3)
    a = analyze_meshes(g.meshes)
    assert set(a.adjacency) == set(g.adjacency)
    for kind in ("reflection", "rotation", "translation"):
        assert _orbits(a, kind) == _truth(g, kind), (g.subclass, kind)


def _two_wheels() -> ShapeBuilder:
    """A frame with two mirrored wheels of 6 spokes each: a mirrored pair of rotational groups."""
    b = ShapeBuilder("bike", "tricycle")
    frame = b.add(P.box([0.05, 0.05, 0.82]), "frame")
    hub = b.add(P.place(P.cylinder_z(0.06, 0.1), None, [0, 0, 0.45]), "hub", touches=[frame])
    spoke = b.add(P.rod([0, 0.05, 0.45], [0, 0.4, 0.45], 0.012, 8), "spoke", touches=[hub])
    b.rotate([spoke], 6, axis=[0, 0, 1], point=[0, 0, 0.45])
    b.mirror([hub] + list(range(spoke, spoke + 6)), normal=[0, 0, 1])
    return b


def test_nested_mirrored_rotational_groups():
    g = _two_wheels().finish()
    a = analyze_meshes(g.meshes)
    rot = _orbits(a, "rotation")
    refl = _orbits(a, "reflection")
    assert len(rot) == 2 and all(len(o) == 6 for o in rot)
    assert rot == _truth(g, "rotation")
    assert refl == _truth(g, "reflection") and len(refl) == 7  # hub pair + 6 spoke pairs across wheels
    assert set(a.adjacency) == set(g.adjacency)
    hs = synthesize_hierarchies(a.boxes, a.adjacency, a.symmetries, 30, seed=1)
    nested = 0
    for h in hs:
        validate_hierarchy(h, a.boxes, 1e-3)
        for n in h.post_order():
            if n.type is NodeType.SYM and n.symmetry.kind is SymmetryKind.REFLECTION:
                inner = [m for m in Hierarchy(n.child).post_order() if m.type is NodeType.SYM]
                nested += any(m.symmetry.kind is SymmetryKind.ROTATION for m in inner)
    assert nested > 0  # some hierarchies mirror a whole rotational group


def test_an_assembly_is_mirrored_whole_before_its_image_is_assembled():
    """Legs with feet, mirrored: with ``split_images``, once one leg and its foot are assembled
    the reflection can group that assembly at once, absorbing the other leg and foot while they
    are still apart; without it the other side has to be assembled the same way first."""
    from core.structure.symmetry_detect import DetectedSymmetry
    from core.structure.synthesis import adjacency_sets, merge_options
    from core.symmetry import Symmetry

    boxes = [OrientedBox.axis_aligned([0, 0, 0], [1.0, 0.1, 0.1]),  # a top
             OrientedBox.axis_aligned([-0.45, -0.35, 0], [0.1, 0.6, 0.1]),  # legs 1, 2
             OrientedBox.axis_aligned([0.45, -0.35, 0], [0.1, 0.6, 0.1]),
             OrientedBox.axis_aligned([-0.55, -0.69, 0], [0.3, 0.08, 0.1]),  # feet 3, 4
             OrientedBox.axis_aligned([0.55, -0.69, 0], [0.3, 0.08, 0.1])]
    links = [(0, 1), (0, 2), (1, 3), (2, 4)]
    mirror = DetectedSymmetry(Symmetry.reflection([1, 0, 0], [0, 0, 0]), [(1, 2), (3, 4)])
    adj, maps = adjacency_sets(5, links), [(mirror, mirror.part_maps())]

    class It:
        def __init__(self, *parts):
            self.parts = frozenset(parts)

    items = [It(0), It(2), It(4), It(1, 3)]  # leg 1 and foot 3 assembled; 2 and 4 still apart
    _, sym = merge_options(items, adj, maps, split_images=True)
    assert [(i, sorted(im)) for _, i, im in sym] == [(3, [1, 2])]  # the assembly, absorbing 2 and 4
    assert merge_options(items, adj, maps)[1] == []
    items = [It(0), It(2, 4), It(1, 3)]  # both sides assembled: the old option, either way
    for split in (False, True):
        assert sorted((i, tuple(im)) for _, i, im in merge_options(items, adj, maps, split)[1]) == [(1, (2,)), (2, (1,))]
    items = [It(0, 2), It(4), It(1, 3)]  # a node that holds parts outside the image blocks it
    assert merge_options(items, adj, maps, split_images=True)[1] == []

    def whole(split):
        hs = synthesize_hierarchies(boxes, links, [mirror], 60, seed=0, split_images=split)
        for h in hs:
            validate_hierarchy(h, boxes, 1e-6)
        return sum(any(n.type is NodeType.SYM and n.child.type is NodeType.ADJ for n in h.post_order()) for h in hs)

    assert whole(True) >= 2 * max(whole(False), 1)  # mirrored leg + foot assemblies: far more common


def test_synthesis_is_valid_seeded_and_varied():
    g = generate("chair", 8, seed=0)
    a = analyze_meshes(g.meshes)
    hs = synthesize_hierarchies(a.boxes, a.adjacency, a.symmetries, 20, seed=5)
    assert len(hs) == 20
    for h in hs:
        validate_hierarchy(h, a.boxes, 1e-3)
        assert len(h.expand()) == len(g.parts)
    again = synthesize_hierarchies(a.boxes, a.adjacency, a.symmetries, 20, seed=5)
    assert all(x == y for x, y in zip(hs, again))
    assert len({h.describe() for h in hs}) > 5
    assert any(h.count(NodeType.SYM) for h in hs)


def test_rule_hierarchy_takes_symmetry_first_then_the_smallest_merge():
    from core.structure.symmetry_detect import DetectedSymmetry
    from core.symmetry import Symmetry

    boxes = [OrientedBox.axis_aligned([0, 0, 0], [1.2, 0.12, 0.1]),  # a bar
             OrientedBox.axis_aligned([-0.4, 0.2, 0], [0.1, 0.3, 0.1]),  # two mirrored posts on it
             OrientedBox.axis_aligned([0.4, 0.2, 0], [0.1, 0.3, 0.1]),
             OrientedBox.axis_aligned([0, -0.56, 0], [1.0, 1.0, 0.1])]  # a big block under it
    mirror = DetectedSymmetry(Symmetry.reflection([1, 0, 0], [0, 0, 0]), [(1, 2)])
    h = rule_hierarchy(boxes, [(0, 1), (0, 2), (0, 3)], [mirror])
    validate_hierarchy(h, boxes, 1e-6)
    root = h.root
    assert root.type is NodeType.ADJ  # the big block comes last …
    inner = next(c for c in root.children if c.type is not NodeType.BOX)
    assert {c.part for c in root.children if c.type is NodeType.BOX} == {3}
    sym = next(c for c in inner.children if c.type is NodeType.SYM)  # … after the bar met the mirrored pair,
    assert sym.child.type is NodeType.BOX  # which was one SYM over a single post
    # a chain of four equal boxes: smallest first pairs them up, ((0, 1), (2, 3)); grow makes a
    # caterpillar, each merge adding one box to the group
    chain = [OrientedBox.axis_aligned([0.2 * i, 0, 0], [0.2, 0.2, 0.1]) for i in range(4)]
    links = [(0, 1), (1, 2), (2, 3)]
    small = rule_hierarchy(chain, links, []).root
    assert all(c.type is NodeType.ADJ for c in small.children)
    assert {frozenset(x.part for x in c.children) for c in small.children} == {frozenset({0, 1}), frozenset({2, 3})}
    grown = rule_hierarchy(chain, links, [], grow=True)
    adj = [n for n in grown.post_order() if n.type is NodeType.ADJ]
    assert len(adj) == 3 and all(any(c.type is NodeType.BOX for c in n.children) for n in adj)
    # deterministic, and valid on a real shape
    g = generate("chair", 8, seed=0)
    a = analyze_meshes(g.meshes)
    r = rule_hierarchy(a.boxes, a.adjacency, a.symmetries)
    validate_hierarchy(r, a.boxes, 1e-3)
    assert r == rule_hierarchy(a.boxes, a.adjacency, a.symmetries)
    with pytest.raises(DisconnectedShapeError):
        rule_hierarchy(boxes, [(0, 1), (0, 2)], [])


def test_validation_catches_a_wrong_hierarchy():
    g = generate("chair", 3, seed=0)
    a = analyze_meshes(g.meshes)
    h = synthesize_hierarchies(a.boxes, a.adjacency, a.symmetries, 1, seed=0)[0]
    with pytest.raises(HierarchyError, match="expands to"):
        validate_hierarchy(h, a.boxes[:-1], 1e-3)
    validate_hierarchy(h, a.boxes, 1e-3)  # the right parts pass


def test_validation_checks_place_size_and_parts():
    from core.hierarchy import AdjNode, BoxNode

    B = OrientedBox.axis_aligned
    boxes = [B([0, 0, 0], [1.0, 0.2, 0.2]), B([0, 0.3, 0], [0.2, 0.4, 0.2]), B([0.5, 0.3, 0], [0.2, 0.4, 0.3])]

    def tree(bs, parts=(0, 1, 2)):
        leaves = [BoxNode(b, part=p) for b, p in zip(bs, parts)]
        return Hierarchy(AdjNode(AdjNode(leaves[0], leaves[1]), leaves[2]))

    validate_hierarchy(tree(boxes), boxes, 1e-3)
    moved = boxes[:2] + [B([0.5 + 2e-3, 0.3, 0], [0.2, 0.4, 0.3])]  # one part 2 × the tolerance away
    with pytest.raises(HierarchyError, match="lies 0.0020 from its part"):
        validate_hierarchy(tree(moved), boxes, 1e-3)
    validate_hierarchy(tree(moved), boxes, 3e-3)  # within a looser tolerance
    grown = boxes[:2] + [B([0.5, 0.3, 0], [0.2, 0.4, 0.35])]
    with pytest.raises(HierarchyError, match="differs in size"):
        validate_hierarchy(tree(grown), boxes, 1e-3)
    twins = [boxes[0], boxes[0], boxes[2]]  # two equal parts, but the tree names the first twice
    validate_hierarchy(tree(twins), twins, 1e-3)
    with pytest.raises(HierarchyError, match="a part is a leaf twice"):
        validate_hierarchy(tree(twins, (0, 0, 2)), twins, 1e-3)


def test_disconnected_parts_are_reported():
    meshes = [P.box([0.1, 0.1, 0.1]), P.place(P.box([0.1, 0.2, 0.3]), None, [2, 0, 0])]
    a = analyze_meshes(meshes)
    assert a.adjacency == [] and a.symmetries == []
    with pytest.raises(DisconnectedShapeError, match="2 separate components"):
        synthesize_hierarchies(a.boxes, a.adjacency, a.symmetries, 3)


def test_single_part_is_a_valid_result():
    a = analyze_meshes([P.frustum(0.05, 0.02, 0.4)])
    hs = synthesize_hierarchies(a.boxes, a.adjacency, a.symmetries, 2)
    assert len(hs) == 2 and hs[0].root.type is NodeType.BOX


def test_bad_inputs_give_typed_errors():
    with pytest.raises(GeometryError, match="no parts"):
        analyze_meshes([])
    nan = trimesh.Trimesh([[0, 0, np.nan], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]], process=False)
    with pytest.raises(GeometryError, match="part 1: .*non-finite"):
        analyze_meshes([P.box([1, 1, 1]), nan])
    empty = trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), int), process=False)
    with pytest.raises(GeometryError, match="part 0: empty"):
        analyze_meshes([empty])
    with pytest.raises(GeometryError, match="at most"):
        analyze_boxes([OrientedBox.axis_aligned([i, 0, 0], [0.5, 0.5, 0.5]) for i in range(600)])


def test_five_hundred_parts_finish_quickly():
    cube = P.box([0.104, 0.104, 0.104])
    meshes = [P.place(cube, None, [0.1 * (i % 10), 0.1 * ((i // 10) % 10), 0.1 * (i // 100)]) for i in range(500)]
    t = time.perf_counter()
    a = analyze_meshes(meshes)
    hs = synthesize_hierarchies(a.boxes, a.adjacency, a.symmetries, 1)
    assert time.perf_counter() - t < 60  # bounded, no hang (typically a few seconds)
    assert len(a.adjacency) > 0 and hs[0].expanded_count() == 500


def test_reflective_pairs_of_real_chairs_are_recovered(grass_chairs):
    records = read_training_data(grass_chairs / "trainingData_chair.mat")
    total = found = 0
    for parts, h in records[::3]:
        boxes = boxes_from_array(parts)
        centers = np.array([b.center for b in boxes])
        truth = set()
        for n in h.post_order():
            if n.type is NodeType.SYM and n.symmetry.kind is SymmetryKind.REFLECTION:
                ex = Hierarchy(n).expand()
                for g, m in zip([e for e in ex if e.members[0] == 0], [e for e in ex if e.members[0] == 1]):
                    p = int(np.argmin(np.linalg.norm(centers - g.box.center, axis=1)))
                    q = int(np.argmin(np.linalg.norm(centers - m.box.center, axis=1)))
                    if p != q:
                        truth.add(frozenset((p, q)))
        a = analyze_boxes(boxes, Tolerance.loose())  # the flat boxes only: no hierarchy read
        total += len(truth)
        found += len(truth & _orbits(a, "reflection"))
    assert total > 100
    assert found / total >= 0.9


@pytest.mark.parametrize("scale", [0.01, 0.3, 100.0])
def test_a_shape_analyses_the_same_at_any_scale(scale):
    g = generate("chair", 0, seed=3)
    ref = analyze_meshes(g.meshes)
    a = analyze_meshes([m.copy().apply_scale(scale) for m in g.meshes])
    assert set(a.adjacency) == set(ref.adjacency)
    for kind in ("reflection", "rotation", "translation"):
        assert _orbits(a, kind) == _orbits(ref, kind), kind


def test_translation_rows_neither_drift_nor_overflow():
    from core.structure.symmetry_detect import MAX_FOLD
    from core.structure.synthesis import validate_hierarchy

    slat = P.box([0.05, 0.5, 0.05])
    # gaps 0.2, then 0.204: each neighbour pair matches one step, the row as a whole does not
    xs = np.concatenate([[0.0], 0.2 + 0.204 * np.arange(7)])
    a = analyze_meshes([P.place(slat, None, [x - 0.7, 0, 0]) for x in xs])
    for s in a.symmetries:
        if s.kind == "translation":
            for o in s.orbits:  # every member near first + k·step
                c = np.array([a.boxes[i].center for i in o])
                want = c[0] + np.arange(len(o))[:, None] * s.symmetry.direction
                assert np.abs(c - want).max() < 0.01, o
    for h in synthesize_hierarchies(a.boxes, a.adjacency, a.symmetries, 10, seed=0):
        validate_hierarchy(h, a.boxes, 0.014)
    # a row longer than a group can hold is not split into overlapping groups
    n = MAX_FOLD + 8
    row = analyze_meshes([P.place(P.box([0.01, 0.3, 0.01]), None, [0.035 * i - 0.7, 0, 0]) for i in range(n)])
    assert not [s for s in row.symmetries if s.kind == "translation"]  # not one group of it, nor pieces
    short = analyze_meshes([P.place(P.box([0.01, 0.3, 0.01]), None, [0.035 * i - 0.7, 0, 0]) for i in range(12)])
    assert [(s.symmetry.fold, len(s.orbits)) for s in short.symmetries if s.kind == "translation"] == [(12, 1)]


def test_reflection_pairs_hold_under_the_plane_reported():
    # two mirrored pairs whose planes differ by 5°: within the detection's tolerance one plane may
    # serve both, but every pair it names must hold under the plane it reports (not a mean of the two)
    cube = P.box([0.1, 0.1, 0.1])
    meshes = [P.place(cube, None, [-0.4, 0.0, 0.0]), P.place(cube, None, [0.4, 0.0, 0.0])]
    t = np.radians(5.0)
    d = np.array([np.cos(t), np.sin(t), 0.0])
    meshes += [P.place(cube, None, list(-0.4 * d + [0, 0, 0.5])), P.place(cube, None, list(0.4 * d + [0, 0, 0.5]))]
    a = analyze_boxes([fit for fit in analyze_meshes(meshes).boxes])
    refl = [s for s in a.symmetries if s.kind == "reflection"]
    assert refl and {p for s in refl for o in s.orbits for p in o} == {0, 1, 2, 3}
    assert any((0, 1) in s.orbits for s in refl) and any((2, 3) in s.orbits for s in refl)
    for s in a.symmetries:
        if s.kind == "reflection":
            r, tr = s.symmetry.transforms()[1]
            for i, j in s.orbits:  # every reported pair maps onto itself under the reported plane
                assert np.linalg.norm(r @ a.boxes[i].center + tr - a.boxes[j].center) < 0.05 * 1.4


def test_stray_vertices_size_no_box_and_bad_symmetry_records_are_typed():
    from core.structure.fitting import fit_box
    from core.structure.symmetry_detect import DetectedSymmetry

    cube = P.box([0.2, 0.2, 0.2])
    stray = trimesh.Trimesh(np.vstack([cube.vertices, [[1.3, 0, 0]]]), cube.faces, process=False)
    assert np.allclose(sorted(fit_box(stray).lengths), [0.2, 0.2, 0.2])
    good = {"kind": "reflection", "direction": [1, 0, 0], "point": [0, 0, 0], "fold": 2, "orbits": [[0, 1]]}
    assert DetectedSymmetry.from_json(good, 2).orbits == [(0, 1)]
    for bad in ({**good, "kind": "glide"}, {k: v for k, v in good.items() if k != "orbits"},
                {**good, "fold": "two"}, {**good, "orbits": [[0, 5]]}):
        with pytest.raises(GeometryError):
            DetectedSymmetry.from_json(bad, 2)


def test_two_mirrored_parts_alone_are_a_reflection():
    wedge = P.frustum(0.05, 0.02, 0.4)
    left = P.place(wedge, None, [-0.3, 0.0, 0.0])
    right = P.place(wedge, None, [0.3, 0.0, 0.0])
    a = analyze_meshes([left, right])
    assert [(s.kind, [tuple(o) for o in s.orbits]) for s in a.symmetries] == [("reflection", [(0, 1)])]
    assert abs(abs(a.symmetries[0].symmetry.direction[0]) - 1.0) < 1e-6
    hs = synthesize_hierarchies(a.boxes, a.adjacency, a.symmetries, 2)
    assert hs[0].root.type is NodeType.SYM
    # one mirrored pair beside a part the plane does not map is no symmetry of the shape: not reported
    other = P.place(P.box([0.1, 0.2, 0.3]), None, [0.5, 0.6, 0.0])
    b = analyze_meshes([left, right, other])
    assert not [s for s in b.symmetries if s.kind == "reflection"]


def test_vertices_no_face_uses_are_no_part_of_the_surface():
    g = generate("chair", 3, seed=0)
    plain = analyze_meshes(g.meshes)
    # every part carries the whole shape's vertex buffer (as some exporters write parts), and a
    # stray point far away
    allv = np.concatenate([np.asarray(m.vertices) for m in g.meshes] + [np.array([[100.0, 0, 0]])])
    offsets = np.cumsum([0] + [len(m.vertices) for m in g.meshes])
    shared = [trimesh.Trimesh(allv, np.asarray(m.faces) + offsets[i], process=False) for i, m in enumerate(g.meshes)]
    a = analyze_meshes(shared)
    assert sorted(a.adjacency) == sorted(plain.adjacency)
    assert _orbits(a, "reflection") == _orbits(plain, "reflection")
    assert all(x.allclose(y, 1e-9) for x, y in zip(a.boxes, plain.boxes))
    point = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 0, 0]], process=False)
    with pytest.raises(GeometryError, match="part 1: mesh is a single point"):
        analyze_meshes([g.meshes[0], point])
    line = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [[0, 1, 2]], process=False)
    with pytest.raises(GeometryError, match="part 1: mesh has no area"):
        analyze_meshes([g.meshes[0], line])
