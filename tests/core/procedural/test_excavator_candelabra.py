"""Excavator and candelabra generators: checks, labels, built-in symmetries, determinism, counts."""
import numpy as np
import pytest

from core.procedural import SUBCLASSES, generate
from core.procedural.check import check_shape

from .helpers import indices_of, shape_of

EXCAVATOR_LABELS = {"track", "wheel", "chassis", "cab", "counterweight", "boom", "stick", "bucket", "arm", "blade"}
CANDELABRA_LABELS = {"base", "stem", "arm", "candle", "drip_pan", "finial"}  # a candle part holds its cup
LABELS = {"excavator": EXCAVATOR_LABELS, "candelabra": CANDELABRA_LABELS}
#: Part-count range of each sub-class (what the generators are written to produce).
COUNTS = {"tracked": (6, 8), "wheeled": (6, 8), "backhoe": (8, 8),
          "with-arms": (6, 11), "without-arms": (3, 8), "two-level": (9, 13)}
CASES = [(cat, sub, i) for cat in ("excavator", "candelabra") for sub in SUBCLASSES[cat] for i in range(4)]


def _shape(cat, sub, i, seed=3):
    return shape_of(cat, sub, i, seed)


_idx = indices_of


def _orbits(s, kind):
    return [set(o) for g in s.symmetries if g.kind == kind for o in g.orbits]


def _groups(s, kind):
    return [g for g in s.symmetries if g.kind == kind]


def _axis_is(g, axis):
    d = np.asarray(g.symmetry.direction, float)
    return abs(abs(d @ axis) / np.linalg.norm(d) - 1) < 1e-6


@pytest.mark.parametrize("cat,sub,i", CASES)
def test_shapes_pass_their_checks(cat, sub, i):
    s = _shape(cat, sub, i)
    assert check_shape(s) == []
    assert set(s.labels) <= LABELS[cat]
    lo, hi = COUNTS[sub]
    assert lo <= len(s.parts) <= hi


def _touching(s, a, labels):
    return any(s.labels[j] in labels for e in s.adjacency for j in e if a in e and j != a)


def _tyres(mesh):
    """The number of tyres in a wheel part: each tyre is three closed pieces (tread, rim, hub)."""
    n = len(mesh.split(only_watertight=False))
    assert n % 3 == 0
    return n // 3


@pytest.mark.parametrize("i", range(6))
def test_excavator_structure(i):
    z = np.array([0.0, 0.0, 1.0])
    for sub in SUBCLASSES["excavator"]:
        s = _shape("excavator", sub, i, seed=5)
        for lab in ("boom", "stick"):
            assert s.labels.count(lab) == 1
        buckets = _idx(s, "bucket")
        assert all(_touching(s, b, {"stick", "arm"}) for b in buckets)
        pairs = {frozenset(o) for g in _groups(s, "reflection") if _axis_is(g, z) for o in g.orbits}
        wheels = _idx(s, "wheel")
        # the running gear: one part per side, a left–right mirror pair touching the body
        gear = _idx(s, "track") if sub == "tracked" else wheels
        assert len(gear) == 2 and frozenset(gear) in pairs
        body = "cab" if sub == "tracked" else "chassis"
        assert s.labels.count(body) == 1 and all(_touching(s, g, {body}) for g in gear)
        assert not any(g.kind in ("rotation", "translation") for g in s.symmetries)
        if sub == "tracked":
            assert not wheels and "chassis" not in s.labels  # road wheels belong to the tracks
            assert any(e == tuple(gear) for e in s.adjacency)  # the car body halves meet
        elif sub == "wheeled":
            assert "cab" not in s.labels  # the upper body is part of the chassis
            assert all(_tyres(s.parts[w].mesh) in (2, 3) for w in wheels)
        else:  # backhoe
            assert len(buckets) == 2 and "cab" not in s.labels and s.labels.count("arm") == 1
            loader = _idx(s, "arm")[0]
            assert _touching(s, loader, {"chassis"}) and _touching(s, loader, {"bucket"})
            for w in wheels:  # big rear (−x), small front tyre
                v = s.parts[w].mesh.vertices
                assert _tyres(s.parts[w].mesh) == 2
                mid = 0.5 * (v[:, 0].min() + v[:, 0].max())
                rear, front = v[v[:, 0] < mid], v[v[:, 0] > mid]
                assert np.ptp(rear[:, 1]) > 1.2 * np.ptp(front[:, 1])


@pytest.mark.parametrize("i", range(6))
def test_candelabra_structure(i):
    y = np.array([0.0, 1.0, 0.0])
    for sub in SUBCLASSES["candelabra"]:
        s = _shape("candelabra", sub, i, seed=5)
        arms, candles = _idx(s, "arm"), _idx(s, "candle")
        assert s.labels.count("stem") <= 1 and candles
        assert all(_touching(s, c, {"arm", "stem", "drip_pan"}) for c in candles)  # every candle is held
        rot = {frozenset(o): g.symmetry.fold for g in _groups(s, "rotation") if _axis_is(g, y) for o in g.orbits}
        ref = {frozenset(o) for o in _orbits(s, "reflection")}
        if sub in ("with-arms", "two-level"):
            # every arm, and the candle it carries, lies in a ring: a rotation orbit of k about
            # the stem, or for k = 2 a mirror pair; a two-level's upper ring may stand on a disc
            ring_of = {}
            for o, k in rot.items():
                assert len(o) == k and 3 <= k <= 4
                for m in o:
                    ring_of[m] = o
            for o in ref:
                for m in o:
                    ring_of.setdefault(m, o)
            assert all(a in ring_of for a in arms)
            arm_rings = {ring_of[a] for a in arms}
            candle_rings = {ring_of[c] for c in candles if c in ring_of}
            assert sum(len(r) for r in arm_rings) == len(arms)
            assert all(2 <= len(r) <= 4 for r in arm_rings | candle_rings)
            assert len(candles) - sum(len(r) for r in candle_rings) <= 1  # the top candle
            assert {"base", "stem"} <= set(s.labels)
            stem = _idx(s, "stem")[0]
            if sub == "with-arms":
                assert len(arm_rings) == len(candle_rings) == 1
                assert len(arms) == sum(len(r) for r in candle_rings)
            else:
                assert len(candle_rings) == 2 and len(arm_rings) in (1, 2)
                if len(arm_rings) == 1:  # the upper candles stand on the stem's disc, k2 = 3 or 4
                    (upper,) = [r for r in candle_rings if all(_touching(s, c, {"stem"}) for c in r)]
                    assert len(upper) in (3, 4) and all((min(c, stem), max(c, stem)) in s.adjacency for c in upper)
        else:
            if "arm" in s.labels:  # a row of candles on a bar
                rows = [o for o in _orbits(s, "translation")]
                n = len(candles)
                assert 3 <= n <= 5 and len(rows) == 1 and len(rows[0]) == n
                assert set(rows[0]) == set(candles)
                if "stem" not in s.labels:  # two mirrored feet
                    assert frozenset(_idx(s, "base")) in ref
            else:  # a single candlestick
                assert len(candles) == 1 and not s.symmetries
                assert {"base", "stem"} <= set(s.labels)


def test_with_arms_rotation_group_has_two_orbits():
    seen = set()
    for index in range(0, 3 * 40, 3):
        s = generate("candelabra", index, seed=1)
        k = s.labels.count("arm")
        seen.add(k)
        if k >= 3:
            g = [g for g in s.symmetries if g.kind == "rotation"]
            assert len(g) == 1 and g[0].symmetry.fold == k
            assert sorted({s.labels[o[0]] for o in g[0].orbits}) == ["arm", "candle"]
            assert len(g[0].orbits) == 2 and all(len(o) == k for o in g[0].orbits)
        else:
            g = [g for g in s.symmetries if g.kind == "reflection"]
            assert len(g) == 1 and len(g[0].orbits) == 2
    assert seen == {2, 3, 4}


def test_two_level_has_both_upper_levels():
    kinds = set()
    for index in range(2, 3 * 30, 3):
        s = generate("candelabra", index, seed=2)
        kinds.add((s.labels.count("arm"), len(s.parts)))
    arms = {a for a, _ in kinds}
    assert arms & {2, 3} and arms & {4, 5}  # the lower ring only (a disc above) and two rings of arms
    assert len({n for _, n in kinds}) >= 4


@pytest.mark.parametrize("cat", ["excavator", "candelabra"])
def test_deterministic_and_seed_dependent(cat):
    for index in range(3):
        a, b = generate(cat, index, seed=9), generate(cat, index, seed=9)
        assert a.labels == b.labels and a.adjacency == b.adjacency
        assert all(np.array_equal(x.mesh.vertices, y.mesh.vertices) and np.array_equal(x.mesh.faces, y.mesh.faces)
                   for x, y in zip(a.parts, b.parts))
        assert [(g.kind, g.orbits) for g in a.symmetries] == [(g.kind, g.orbits) for g in b.symmetries]
        c = generate(cat, index, seed=10)
        assert len(c.parts) != len(a.parts) or not all(
            np.array_equal(x.mesh.vertices, y.mesh.vertices) for x, y in zip(a.parts, c.parts))


# The spec (the GRASS paper, §7): about 6 parts per excavator and 8 per candelabra, symmetric
# copies counted. The generators average about 7.0 and 8.4.
@pytest.mark.parametrize("cat,lo,hi", [("excavator", 5.5, 7.5), ("candelabra", 7.0, 9.5)])
def test_category_mean_part_count(cat, lo, hi):
    n = [len(generate(cat, i, seed=0).parts) for i in range(45)]
    assert lo <= np.mean(n) <= hi
