import numpy as np
import pytest

from core.procedural import SUBCLASSES, generate
from core.procedural.check import check_shape

LABELS = {"seat", "back", "leg", "arm", "base", "column", "wheel", "slat", "rail", "cushion", "stretcher"}


@pytest.mark.parametrize("index", range(25))
def test_chairs_pass_their_checks(index):
    s = generate("chair", index, seed=11)
    assert s.subclass == SUBCLASSES["chair"][index % 5]
    assert check_shape(s) == []
    assert set(s.labels) <= LABELS and "seat" in s.labels


def test_subclass_structure():
    by_sub = {}
    for i in range(20):
        s = generate("chair", i, seed=2)
        by_sub.setdefault(s.subclass, []).append(s)
    for s in by_sub["swivel"]:
        rot = [g for g in s.symmetries if g.kind == "rotation"]
        assert rot and 4 <= rot[0].symmetry.fold <= 6
        assert {s.labels[o[0]] for o in rot[0].orbits} == {"leg", "wheel"}
    for s in by_sub["sofa"]:
        assert any(g.kind == "translation" for g in s.symmetries) or len([l for l in s.labels if l == "seat"]) == 2
    for s in by_sub["four-leg"] + by_sub["armchair"]:
        assert s.labels.count("leg") == 4
        assert sum(g.kind == "reflection" for g in s.symmetries) == 2  # left–right and front–back
    for s in by_sub["folding"]:
        assert s.labels.count("leg") == 4 and s.labels.count("stretcher") == 2


def test_deterministic_and_seed_dependent():
    a, b = generate("chair", 7, seed=4), generate("chair", 7, seed=4)
    assert all(np.array_equal(x.mesh.vertices, y.mesh.vertices) for x, y in zip(a.parts, b.parts))
    c = generate("chair", 7, seed=5)
    assert len(c.parts) != len(a.parts) or not all(
        np.array_equal(x.mesh.vertices, y.mesh.vertices) for x, y in zip(a.parts, c.parts))


def test_category_mean_part_count():
    n = [len(generate("chair", i, seed=0).parts) for i in range(60)]
    assert 10 <= np.mean(n) <= 14
