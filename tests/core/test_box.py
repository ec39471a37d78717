import numpy as np
import pytest
import trimesh
from hypothesis import given, settings, strategies as st

from core.box import CORNER_SIGNS, OrientedBox, box_distance, boxes_from_array, boxes_to_array
from core.errors import GeometryError
from core.symmetry import reflection_matrix

from .strategies import boxes, rotations, vec3


def _same_point_sets(a, b, atol=1e-9):
    d = np.linalg.norm(a[:, None] - b[None], axis=2)
    return np.all(d.min(1) < atol) and np.all(d.min(0) < atol)


@given(boxes())
def test_vector_round_trip_is_exact(box):
    v = box.to_vector()
    again = OrientedBox.from_vector(v)
    assert np.allclose(again.to_vector(), v, atol=1e-12, rtol=0)
    assert np.allclose(again.axes, box.axes, atol=1e-12)


def test_from_vector_normalises_non_unit_axes():
    b = OrientedBox.from_vector([0, 0, 0, 1, 2, 3, 0, 2, 0, 0, 0, 0.5])
    assert np.allclose(b.axes, [[0, 1, 0], [0, 0, 1], [1, 0, 0]])


def test_corner_order_follows_documented_signs():
    b = OrientedBox.from_vector([1, 2, 3, 2, 4, 6, 1, 0, 0, 0, 1, 0])
    c = b.corners()
    assert np.allclose(c[0], [0, 0, 0]) and np.allclose(c[7], [2, 4, 6])
    assert np.allclose(c[1], [2, 0, 0]) and np.allclose(c[2], [0, 4, 0]) and np.allclose(c[4], [0, 0, 6])
    assert np.allclose(b.to_local(c), CORNER_SIGNS * b.half_lengths)


@given(boxes(), rotations(), vec3, st.booleans())
def test_corner_sets_preserved_under_rigid_maps_and_reflections(box, r, t, reflect):
    if reflect:
        r = reflection_matrix(np.array([0.0, 0.0, 1.0])) @ r
    moved = box.transformed(r, t)
    assert _same_point_sets(moved.corners(), box.corners() @ r.T + t, atol=1e-9)
    assert np.isclose(moved.volume, box.volume)
    assert np.linalg.det(moved.axes) > 0


@given(boxes())
@settings(max_examples=30)
def test_mesh_is_closed_and_outward(box):
    m = trimesh.Trimesh(*box.mesh(), process=False)
    assert m.is_watertight and m.is_winding_consistent
    assert np.isclose(m.volume, box.volume, rtol=1e-9)


@given(boxes(), st.integers(0, 10_000))
@settings(max_examples=30)
def test_surface_samples_lie_on_the_surface(box, seed):
    pts = box.sample_surface(500, seed)
    local = np.abs(box.to_local(pts)) / box.half_lengths
    assert pts.shape == (500, 3)
    assert np.all(local <= 1 + 1e-9)
    assert np.allclose(local.max(axis=1), 1.0)


def test_surface_samples_are_area_weighted():
    b = OrientedBox.axis_aligned([0, 0, 0], [10, 1, 1])
    pts = b.sample_surface(20_000, 0)
    on_end_caps = np.isclose(np.abs(pts[:, 0]), 5.0)
    assert abs(on_end_caps.mean() - 2 / 42) < 0.01  # caps: 2 of area 42


def test_box_distance_known_values():
    a = OrientedBox.axis_aligned([0, 0, 0], [2, 2, 2])
    b = OrientedBox.axis_aligned([4, 0, 0], [2, 2, 2])
    c = OrientedBox.axis_aligned([3, 3, 0], [2, 2, 2])
    assert box_distance(a, b) == pytest.approx(2.0)
    assert box_distance(a, c) == pytest.approx(np.sqrt(2.0))
    assert box_distance(a, OrientedBox.axis_aligned([0.5, 0, 0], [1, 1, 1])) == pytest.approx(0.0, abs=1e-9)
    # a 45°-rotated cube whose corner points at a
    r = np.array([[np.cos(np.pi / 4), -np.sin(np.pi / 4), 0], [np.sin(np.pi / 4), np.cos(np.pi / 4), 0], [0, 0, 1]])
    d = OrientedBox(np.array([3.0, 0, 0]), np.array([2.0, 2, 2]), r.T)
    assert box_distance(a, d) == pytest.approx(2.0 - np.sqrt(2.0), abs=1e-7)


@given(boxes(), boxes())
@settings(max_examples=40)
def test_box_distance_is_symmetric_and_a_lower_bound(a, b):
    d = box_distance(a, b)
    assert d == pytest.approx(box_distance(b, a), abs=1e-7)
    pa, pb = a.sample_surface(300, 1), b.sample_surface(300, 2)
    sampled = np.linalg.norm(pa[:, None] - pb[None], axis=2).min()
    assert d <= sampled + 1e-7


@pytest.mark.parametrize("vec, msg", [
    ([np.nan] + [0] * 11, "non-finite"),
    ([0, 0, 0, -1, 1, 1, 1, 0, 0, 0, 1, 0], "≥ 0"),
    ([0, 0, 0, 1, 1, 1, 0, 0, 0, 0, 1, 0], "axis is zero"),
    ([0, 0, 0, 1, 1, 1, 1, 0, 0, 2, 0, 0], "parallel"),
    ([0] * 11, "shape"),
])
def test_invalid_boxes_raise_geometry_error(vec, msg):
    with pytest.raises(GeometryError, match=msg):
        OrientedBox.from_vector(vec)


def test_array_helpers_round_trip():
    arr = np.array([[0, 0, 0, 1, 2, 3, 1, 0, 0, 0, 1, 0], [1, 1, 1, 1, 1, 1, 0, 1, 0, 0, 0, 1]], float)
    assert np.allclose(boxes_to_array(boxes_from_array(arr)), arr)
    with pytest.raises(GeometryError):
        boxes_from_array(np.zeros((2, 11)))


def test_same_geometry_ignores_axis_order_but_not_position():
    b = OrientedBox.from_vector(np.r_[0, 0, 0, 1, 2, 3, 1, 0, 0, 0, 1, 0])
    permuted = OrientedBox.from_vector(np.r_[0, 0, 0, 2, 3, 1, 0, 1, 0, 0, 0, 1])
    assert b.same_geometry(permuted) and not b.allclose(permuted)
    shifted = OrientedBox.from_vector(np.r_[0.01, 0, 0, 1, 2, 3, 1, 0, 0, 0, 1, 0])
    assert not b.same_geometry(shifted, atol=1e-3)


@settings(max_examples=30, deadline=None)
@given(st.lists(boxes(), min_size=1, max_size=6), rotations(), vec3, st.booleans())
def test_transformed_boxes_are_each_box_transformed(bs, r, t, mirror):
    """The batched images of symmetry expansion are the per-box ones (reflections included)."""
    from core.box import transformed_boxes

    r = np.asarray(r) @ (reflection_matrix(np.array([0.3, 0.5, 0.8]) / np.linalg.norm([0.3, 0.5, 0.8])) if mirror else np.eye(3))
    maps = [(np.eye(3), np.zeros(3)), (r, np.asarray(t)), (r @ r, np.asarray(t) * 2)]
    got = transformed_boxes(bs, maps)
    want = [b.transformed(m, v) for m, v in maps for b in bs]
    assert len(got) == len(want) == 3 * len(bs)
    for g, w in zip(got, want):
        np.testing.assert_allclose(g.center, w.center, atol=1e-9)
        np.testing.assert_allclose(g.lengths, w.lengths, atol=0)
        np.testing.assert_allclose(g.axes, w.axes, atol=1e-9)
        assert not g.center.flags.writeable and not g.axes.flags.writeable
    assert transformed_boxes([], maps) == [] and transformed_boxes(bs, []) == []
    with pytest.raises(GeometryError, match="orthogonal"):
        transformed_boxes(bs, [(2 * np.eye(3), np.zeros(3))])


@settings(max_examples=20, deadline=None)
@given(st.lists(boxes(), min_size=0, max_size=5))
def test_box_corners_are_each_boxs_corners(bs):
    from core.box import box_corners

    got = box_corners(bs)
    assert got.shape == (len(bs), 8, 3)
    for g, b in zip(got, bs):
        np.testing.assert_allclose(g, b.corners(), atol=1e-12)


def test_huge_axis_vectors_are_directions_without_overflow():
    import warnings

    a = np.zeros((2, 12))
    a[:, 3:6] = 1.0
    a[0, 6:12] = [1e300, 0, 0, 1e300, 1e300, 0]  # huge but valid directions
    a[1, 6:12] = [0, 0, 2.0, 1.0, 0, 0]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow warning either
        boxes = boxes_from_array(a)
        one = OrientedBox.from_vector(a[0])
    np.testing.assert_allclose(boxes[0].axes, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(one.axes, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(boxes[1].axes, [[0, 0, 1], [1, 0, 0], [0, 1, 0]], atol=1e-12)
