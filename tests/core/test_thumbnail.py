import numpy as np

from core.box import OrientedBox
from core.thumbnail import mesh_triangles, rasterize_meshes, thumbnail_polygons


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


def test_mesh_triangles_show_the_front_faces_back_to_front_and_fit():
    import trimesh

    cube = trimesh.creation.box((1.0, 1.0, 1.0))  # 12 triangles, wound outwards
    near = cube.copy()
    near.apply_translation(2.0 * np.array([0.6, 0.4, 1.0]))  # towards the viewer (render.VIEW's side)
    xy, rgb = mesh_triangles([cube], np.array([[1.0, 0.0, 0.0]]), size=100)
    assert xy.shape == (6, 3, 2) and rgb.shape == (6, 3)  # three faces of two triangles: the back ones culled
    assert xy.min() >= 0 and xy.max() <= 100 and np.ptp(xy.reshape(-1, 2), axis=0).max() > 80
    assert np.allclose(rgb[:, 1:], 0) and (rgb[:, 0] > 0.5).all() and len(np.unique(rgb[:, 0].round(6))) == 3
    inside_out = cube.copy()
    inside_out.invert()
    assert len(mesh_triangles([inside_out], np.ones((1, 3)), size=100)[0]) == 6  # the other three
    xy, rgb = mesh_triangles([near, cube], np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]), size=100)
    assert len(xy) == 12 and (rgb[-6:, 2] > 0).all() and (rgb[:6, 0] > 0).all()  # the nearer one last
    empty = mesh_triangles([], np.zeros((0, 3)))
    assert empty[0].shape == (0, 3, 2)


def test_rasterized_meshes_show_the_nearer_mesh_and_the_background_elsewhere():
    import trimesh

    cube = trimesh.creation.box((1.0, 1.0, 1.0))
    img = rasterize_meshes([cube], np.array([[1.0, 0.0, 0.0]]), size=64)
    assert img.shape == (64, 64, 3) and img.dtype == np.uint8
    red = (img[..., 0] > 100) & (img[..., 1] < 60) & (img[..., 2] < 60)
    white = (img == 255).all(-1)
    assert 0.3 < red.mean() < 0.8 and white[0, 0] and white[-1, -1] and red[32, 32]
    assert len({tuple(p) for p in img[red]}) >= 3  # three faces, three shades (and their blended edges)
    near = cube.copy()
    near.apply_translation(2.0 * np.array([0.6, 0.4, 1.0]))  # towards the viewer
    both = rasterize_meshes([cube, near], np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]), size=64)
    again = rasterize_meshes([near, cube], np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]), size=64)
    np.testing.assert_array_equal(both, again)  # depth decides, not the order of the meshes
    blue = (both[..., 2] > 100) & (both[..., 0] < 60)
    assert blue.sum() > (red.sum() / 4) and ((both[..., 0] > 100) & (both[..., 2] < 60)).any()
    assert (rasterize_meshes([], np.zeros((0, 3)), size=8) == 255).all()


def test_an_outline_marks_the_silhouette_of_the_marked_meshes_only():
    import pytest
    import trimesh

    left = trimesh.creation.box((1.0, 1.0, 1.0))
    right = left.copy()
    right.apply_translation([3.0, 0.0, 0.0])
    colors = np.array([[0.0, 0.0, 1.0], [0.0, 0.8, 0.0]])
    plain = rasterize_meshes([left, right], colors, size=96)
    marked = rasterize_meshes([left, right], colors, size=96, outline=np.array([True, False]))
    red = (marked[..., 0] > 150) & (marked[..., 1] < 90) & (marked[..., 2] < 90)
    assert red.sum() > 40  # a band round the left cube …
    changed = (marked != plain).any(-1)
    assert not ((plain[..., 0] > 150) & (plain[..., 1] < 90)).any()
    # … inside its silhouette (where it was blue), none on the right cube or the background far off
    blueish = (plain[..., 2] > 100) & (plain[..., 1] < 60)
    assert (blueish | ~((plain == 255).all(-1)))[changed].all()
    green = (plain[..., 1] > 100) & (plain[..., 0] < 60) & (plain[..., 2] < 60)
    assert not (changed & green).any()
    ys, xs = np.nonzero(blueish)
    centre = (int(ys.mean()), int(xs.mean()))
    assert not red[centre] and blueish[centre]  # the band is a band, not a fill
    np.testing.assert_array_equal(rasterize_meshes([left, right], colors, size=96, outline=np.zeros(2, bool)), plain)
    with pytest.raises(ValueError, match="outline flag"):
        rasterize_meshes([left, right], colors, size=96, outline=np.array([True]))
