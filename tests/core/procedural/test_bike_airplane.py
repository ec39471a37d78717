"""Bike and airplane generators: checks, labels, built-in symmetries, determinism, part counts."""

import numpy as np
import pytest

from core.procedural import SUBCLASSES, generate
from core.procedural.check import check_shape

from .helpers import indices_of, shape_of

BIKE_LABELS = {"wheel", "spoke", "frame", "fork", "seat", "handlebar", "pedal", "crank", "engine", "tank",
               "fender", "exhaust", "basket"}
AIRPLANE_LABELS = {"fuselage", "wing", "engine", "fin", "tailplane", "propeller", "cockpit"}
LABELS = {"bike": BIKE_LABELS, "airplane": AIRPLANE_LABELS}
#: Part-count range of each sub-class (what the generators are written to produce).
COUNTS = {"motorcycle": (9, 11), "bicycle": (9, 12), "tricycle": (15, 19), "mountain-bike": (9, 9),
          "jet": (8, 10), "straight-wing": (7, 10), "fighter": (6, 10), "delta-wing": (5, 6), "swept-wing": (8, 10)}
CASES = [(cat, sub, i) for cat in ("bike", "airplane") for sub in SUBCLASSES[cat] for i in range(3)]
Z = np.array([0.0, 0.0, 1.0])


def _shape(cat, sub, i, seed=7):
    return shape_of(cat, sub, i, seed)


_idx = indices_of


def _groups(s, kind):
    return [g for g in s.symmetries if g.kind == kind]


def _pairs(s):
    """Reflection pairs across the left–right mirror plane (normal z)."""
    out = set()
    for g in _groups(s, "reflection"):
        if abs(abs(np.asarray(g.symmetry.direction) @ Z) - 1) < 1e-6:
            out.update(tuple(sorted(o)) for o in g.orbits)
    return out


def _paired(s, label):
    """Does every part with this label have a mirror partner with the same label?"""
    pairs = _pairs(s)
    idx = _idx(s, label)
    return bool(idx) and all(any(i in p and all(s.labels[j] == label for j in p) for p in pairs) for i in idx)


def _self_mirror(mesh) -> bool:
    from scipy.spatial import cKDTree
    v = mesh.vertices
    return cKDTree(v).query(v * [1, 1, -1])[0].max() < 1e-6


@pytest.mark.parametrize("cat,sub,i", CASES)
def test_shapes_pass_their_checks(cat, sub, i):
    s = _shape(cat, sub, i)
    assert check_shape(s) == []
    assert set(s.labels) <= LABELS[cat]
    lo, hi = COUNTS[sub]
    assert lo <= len(s.parts) <= hi
    # parts on the mirror plane are themselves mirror-symmetric
    for lab in ("frame", "fuselage", "tank", "seat", "handlebar"):
        for j in _idx(s, lab):
            assert _self_mirror(s.parts[j].mesh), (sub, lab)


@pytest.mark.parametrize("i", range(3))
def test_pedal_bikes(i):
    for sub in ("bicycle", "mountain-bike", "tricycle"):
        s = _shape("bike", sub, i, seed=11)
        assert len(_idx(s, "wheel")) == (3 if sub == "tricycle" else 2)
        assert _paired(s, "pedal") and len(_idx(s, "pedal")) == 2
        for lab in ("frame", "fork", "handlebar", "seat"):
            assert len(_idx(s, lab)) == 1
    s = _shape("bike", "mountain-bike", i)
    assert not _groups(s, "rotation")


@pytest.mark.parametrize("i", range(4))
def test_tricycle_nested_symmetry(i):
    s = _shape("bike", "tricycle", i, seed=13)
    spokes = set(_idx(s, "spoke"))
    rot = _groups(s, "rotation")
    assert len(rot) == 1 and abs(abs(np.asarray(rot[0].symmetry.direction) @ Z) - 1) < 1e-6
    orbits = rot[0].orbits
    k = rot[0].symmetry.fold
    assert 3 <= k <= 5 and len(orbits) == 2 and all(len(o) == k for o in orbits)
    assert set(orbits[0]) | set(orbits[1]) == spokes and len(spokes) == 2 * k
    # the mirror maps one wheel's spoke orbit onto the other's, and the rear wheels onto each other
    pairs = _pairs(s)
    a, b = set(orbits[0]), set(orbits[1])
    spoke_pairs = [p for p in pairs if p[0] in spokes]
    assert len(spoke_pairs) == k and all((p[0] in a) != (p[1] in a) and (p[0] in b) != (p[1] in b)
                                         for p in spoke_pairs)
    rear = [p for p in pairs if all(s.labels[j] == "wheel" for j in p)]
    assert len(rear) == 1
    # every spoke touches its rear wheel and the frame (its hub), and no other spoke
    frame = _idx(s, "frame")[0]
    adj = set(s.adjacency)
    for j in spokes:
        assert (min(j, frame), max(j, frame)) in adj
        assert not any(e[0] in spokes and e[1] in spokes for e in adj)


@pytest.mark.parametrize("i", range(3))
def test_motorcycle(i):
    s = _shape("bike", "motorcycle", i, seed=17)
    for lab in ("engine", "tank", "frame", "fork", "handlebar", "seat"):
        assert len(_idx(s, lab)) == 1
    assert len(_idx(s, "wheel")) == 2 and 1 <= len(_idx(s, "exhaust")) <= 2
    if len(_idx(s, "exhaust")) == 2:
        assert _paired(s, "exhaust")
    assert not _groups(s, "rotation")


@pytest.mark.parametrize("sub", SUBCLASSES["airplane"])
def test_airplane_structure(sub):
    for i in range(3):
        s = _shape("airplane", sub, i, seed=19)
        assert len(_idx(s, "fuselage")) == 1 and len(_idx(s, "fin")) in (1, 2)
        assert len(_idx(s, "wing")) == 2 and _paired(s, "wing")
        tp = _idx(s, "tailplane")
        if sub == "delta-wing":
            assert not tp
        elif sub != "fighter":
            assert len(tp) == 2 and _paired(s, "tailplane")
        eng = _idx(s, "engine")
        if sub in ("jet", "swept-wing"):
            assert len(eng) in (2, 4) and _paired(s, "engine")
        if sub == "straight-wing":
            props = _idx(s, "propeller")
            assert len(props) in (1, 2) and len(eng) == (0 if len(props) == 1 else 2)
            if len(props) == 2:
                assert _paired(s, "propeller") and _paired(s, "engine")
        if sub == "fighter":
            assert len(_idx(s, "cockpit")) == 1 and len(eng) in (1, 2)
        if len(_idx(s, "fin")) == 2:
            assert _paired(s, "fin")
        # wings and engines hang on the fuselage or the wings
        f = _idx(s, "fuselage")[0]
        for w in _idx(s, "wing"):
            assert (min(f, w), max(f, w)) in set(s.adjacency)


def test_four_engines_are_translated_then_mirrored():
    from core.procedural import _GENERATORS, shape_rng
    for i in range(40):  # find a four-engined jet and look at what the builder declared
        builder = _GENERATORS[("airplane", "jet")](shape_rng("airplane", i, 0))
        if sum(p.label == "engine" for p in builder.parts) == 4:
            break
    else:
        pytest.fail("no four-engined jet in 40 tries")
    kinds = [t.kind for t in builder.symmetries]
    assert kinds.count("translation") == 2
    s = builder.finish()
    assert check_shape(s) == []
    assert sum(1 for p in _pairs(s) if s.labels[p[0]] == "engine") == 2


@pytest.mark.parametrize("cat", ["bike", "airplane"])
def test_deterministic(cat):
    for index in range(len(SUBCLASSES[cat])):
        a, b = generate(cat, index, 5), generate(cat, index, 5)
        assert a.labels == b.labels and a.adjacency == b.adjacency
        for pa, pb in zip(a.parts, b.parts):
            assert np.array_equal(pa.mesh.vertices, pb.mesh.vertices)
            assert np.array_equal(pa.mesh.faces, pb.mesh.faces)
        assert [t.to_json() for t in a.symmetries] == [t.to_json() for t in b.symmetries]
        c = generate(cat, index, 6)
        assert not (len(c.parts) == len(a.parts)
                    and all(np.array_equal(p.mesh.vertices, q.mesh.vertices) for p, q in zip(a.parts, c.parts)))


@pytest.mark.parametrize("cat,lo,hi", [("bike", 8.0, 12.0), ("airplane", 5.5, 9.0)])
def test_mean_part_count(cat, lo, hi):
    counts = [len(generate(cat, i, 1).parts) for i in range(40)]  # speed: benchmarks/dataset_make.py
    assert lo <= np.mean(counts) <= hi


@pytest.mark.parametrize("cat", ["bike", "airplane"])
def test_symmetric_copies_get_congruent_boxes(cat):
    """The box fitter must give exact copies congruent boxes (e.g. a thin bar's cross-section
    must not be a hexagon, whose two equal-area bounding rectangles make the fit ambiguous)."""
    from core.structure.evaluate import congruent_boxes_equal
    from core.structure.fitting import fit_boxes
    for index in range(2 * len(SUBCLASSES[cat])):
        s = generate(cat, index, 2)
        boxes = fit_boxes(s.meshes)
        for t in s.symmetries:
            r, tr = t.symmetry.step_transform()
            for o in t.orbits:
                for p, q in zip(o, o[1:]):
                    assert congruent_boxes_equal(boxes[p].transformed(r, tr), boxes[q]), (s.subclass, s.labels[p])
