import numpy as np

from core.box import OrientedBox
from core.thumbnail import thumbnail_polygons


def test_a_box_shows_three_faces_inside_the_image_back_to_front():
    b = OrientedBox.axis_aligned([0, 0, 0], [1, 1, 1])
    polys = thumbnail_polygons([b], np.array([[1.0, 0.0, 0.0]]), size=64)
    assert len(polys) == 3  # a cube seen from a general direction
    pts = np.concatenate([p.points for p in polys])
    assert pts.min() >= 0 and pts.max() <= 64
    assert all(p.box == 0 for p in polys)
    assert all(0 < p.rgb[0] <= 1 and p.rgb[1] == 0 for p in polys)


def test_nearer_boxes_are_painted_later_and_scaling_fits():
    far = OrientedBox.axis_aligned([-2, -1.6, -3.2], [0.5, 0.5, 0.5])  # along −VIEW
    near = OrientedBox.axis_aligned([2, 1.6, 3.2], [0.5, 0.5, 0.5])
    polys = thumbnail_polygons([near, far], np.ones((2, 3)), size=100)
    order = [p.box for p in polys]
    assert order.index(0) > max(i for i, b in enumerate(order) if b == 1)
    pts = np.concatenate([p.points for p in polys])
    assert pts.min() >= 7.9 - 1e-6 and pts.max() <= 92.1 + 1e-6
    assert thumbnail_polygons([], np.zeros((0, 3))) == []
