import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from core.errors import GeometryError
from core.symmetry import MAX_FOLD, Symmetry, SymmetryKind, kind_from_code

from .strategies import boxes, unit_vectors, vec3


def _apply(rt, box):
    r, t = rt
    return box.transformed(r, t)


@given(boxes(), unit_vectors(), vec3)
def test_reflection_twice_is_identity(box, n, p):
    s = Symmetry.reflection(n, p)
    twice = _apply(s.step_transform(), _apply(s.step_transform(), box))
    assert twice.same_geometry(box, atol=1e-9)
    r, t = s.step_transform()
    assert np.allclose(r @ r, np.eye(3)) and np.isclose(np.linalg.det(r), -1)
    # points of the plane are fixed
    assert np.allclose(r @ p + t, p)


@given(boxes(), unit_vectors(), vec3, st.integers(2, 12))
@settings(max_examples=60)
def test_rotation_has_k_distinct_members_and_k_steps_return(box, axis, point, k):
    s = Symmetry.rotation(axis, point, k)
    members = s.member_boxes(box)
    assert len(members) == k
    assert members[0].same_geometry(box, atol=1e-12)
    step = s.step_transform()
    b = box
    for j in range(1, k + 1):
        b = _apply(step, b)
        if j < k:
            assert b.same_geometry(members[j], atol=1e-8)
    assert b.same_geometry(box, atol=1e-8)
    # distinct unless the box sits on the axis; move it off the axis to be sure
    off = box.transformed(np.eye(3), _perpendicular(axis) * 3.0)
    ms = s.member_boxes(off)
    centers = np.array([m.center for m in ms])
    d = np.linalg.norm(centers[:, None] - centers[None], axis=2) + np.eye(k) * 99
    assert d.min() > 1e-3


def _perpendicular(a):
    v = np.cross(a, [1.0, 0, 0]) if abs(a[0]) < 0.9 else np.cross(a, [0, 1.0, 0])
    return v / np.linalg.norm(v)


def test_translation_members_are_steps():
    from core.box import OrientedBox

    b = OrientedBox.axis_aligned([0, 0, 0], [1, 1, 1])
    s = Symmetry.translation([0, 0, 0.5], 4)
    cs = [m.center for m in s.member_boxes(b)]
    assert np.allclose(cs, [[0, 0, 0], [0, 0, 0.5], [0, 0, 1.0], [0, 0, 1.5]])


@given(unit_vectors(), vec3, st.integers(2, 12), vec3)
def test_vector_round_trip_each_kind(u, p, k, gen_center):
    for s in (Symmetry.reflection(u, p), Symmetry.rotation(u, p, k), Symmetry.translation(u * 0.3, k)):
        v = s.to_vector(gen_center)
        again = Symmetry.from_vector(v, gen_center)
        assert again.allclose(s, atol=1e-9), (s, again)
        assert kind_from_code(v[0]) is s.kind


def test_vector_layout_matches_the_grass_convention():
    v = Symmetry.rotation([0, 2, 0], [0, -0.4, 0], 5).to_vector()
    assert np.allclose(v, [-1, 0, 1, 0, 0, -0.4, 0, 0.2])
    t = Symmetry.translation([0, 0, 0.1], 3).to_vector([1, 0, 0])
    assert np.allclose(t, [0, 0, 0, 0.1, 1, 0, 0.2, 0])
    r = Symmetry.reflection([0, 0, 1], [0, 0, 0.25]).to_vector()
    assert np.allclose(r, [1, 0, 0, 1, 0, 0, 0.25, 0])


def test_type_tolerance():
    assert kind_from_code(0.9) is SymmetryKind.REFLECTION
    assert kind_from_code(-1.1) is SymmetryKind.ROTATION
    assert kind_from_code(0.1) is SymmetryKind.TRANSLATION
    with pytest.raises(GeometryError, match="unknown symmetry type"):
        kind_from_code(0.5)


@pytest.mark.parametrize("make, msg", [
    (lambda: Symmetry.rotation([0, 1, 0], [0, 0, 0], 1), "k ≥ 2"),
    (lambda: Symmetry.rotation([0, 1, 0], [0, 0, 0], MAX_FOLD + 1), "exceeds"),
    (lambda: Symmetry.reflection([0, 0, 0], [0, 0, 0]), "zero"),
    (lambda: Symmetry.reflection([np.nan, 0, 1], [0, 0, 0]), "finite"),
    (lambda: Symmetry(SymmetryKind.ROTATION, np.array([0, 2.0, 0]), np.zeros(3), 3), "unit"),
    (lambda: Symmetry(SymmetryKind.REFLECTION, np.array([0, 1.0, 0]), np.zeros(3), 3), "exactly 2"),
    (lambda: Symmetry.translation([0, 0, 0], 3), "step is zero"),
    (lambda: Symmetry.from_vector([-1, 0, 1, 0, 0, 0, 0, 0]), "1/k > 0"),
    (lambda: Symmetry.from_vector([-1, 0, 1, 0, 0, 0, 0, 0.9]), "k ≥ 2"),
    (lambda: Symmetry.from_vector([0, 0, 0, 1, 0, 0, 0.1, 0]), "generator"),
    (lambda: Symmetry.from_vector([0, 0, 0, 1, 0, 0, 0.1, 0], [0, 0, 0]), "no copies"),
    (lambda: Symmetry.from_vector([1, 0, 0, np.inf, 0, 0, 0, 0]), "non-finite"),
    (lambda: Symmetry.from_vector([1, 0, 0]), "shape"),
])
def test_validation(make, msg):
    with pytest.raises(GeometryError, match=msg):
        make()
