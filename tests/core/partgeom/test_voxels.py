"""Voxel grids of parts in their boxes, and meshes of grids (core.partgeom.voxels)."""
import numpy as np
import pytest
import trimesh

from core.box import OrientedBox, orthonormal_frame
from core.errors import GeometryError
from core.partgeom.voxels import canonical_box, grid_mesh, voxelize_part

R = 16


def _tilted_box(lengths=(0.8, 0.3, 0.1)):
    axes = orthonormal_frame([1.0, 0.4, 0.2], [-0.3, 1.0, 0.1])
    return OrientedBox([0.2, -0.1, 0.3], lengths, axes)


def test_a_box_part_fills_its_whole_grid():
    b = _tilted_box()
    g = voxelize_part(b.to_trimesh(), b, R)
    assert g.shape == (R, R, R) and g.all()


def test_a_cylinder_fills_a_disc_along_the_long_axis():
    b = OrientedBox.axis_aligned([0, 0, 0], [1.0, 0.2, 0.2])
    cyl = trimesh.creation.cylinder(radius=0.1, height=1.0, sections=48)
    cyl.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))  # along x
    g = voxelize_part(cyl, b, R)
    # a disc in a square, with the ring of cells its surface crosses (voxelization is conservative,
    # as binvox's is: every cell the surface touches is in)
    assert np.pi / 4 <= g.mean() <= np.pi / 4 + np.pi / R
    assert g[:, R // 2, R // 2].all() and not g[:, 0, 0].any()  # the axis is full, the box's edges empty
    assert np.array_equal(g[0], g[R // 2])  # the same disc all along


def test_the_grid_does_not_depend_on_the_axis_order_or_signs_of_the_box():
    b = _tilted_box()
    a = b.axes
    other = OrientedBox(b.center, b.lengths[[1, 0, 2]], np.stack([-a[1], a[0], a[2]]))  # the same solid
    wedge = trimesh.Trimesh(b.corners()[[0, 1, 2, 4]], [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    wedge.fix_normals()
    assert np.array_equal(voxelize_part(wedge, b, R), voxelize_part(wedge, other, R))
    assert canonical_box(other).allclose(canonical_box(b), 1e-9)


def test_a_grid_meshes_back_to_the_part_inside_its_box():
    b = _tilted_box()
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    sphere.apply_transform(np.diag([0.4, 0.15, 0.05, 1.0]))
    sphere.apply_transform(np.vstack([np.column_stack([b.axes.T, b.center]), [0, 0, 0, 1]]))
    g = voxelize_part(sphere, b, 32)
    m = grid_mesh(g, b)
    assert m.is_watertight and m.volume > 0  # closed, normals out
    assert abs(m.volume - sphere.volume) / sphere.volume < 0.15
    local = np.abs(b.to_local(m.vertices))
    assert np.all(local <= b.half_lengths + b.lengths / 32 + 1e-9)


def test_a_mirrored_box_frame_still_gives_outward_normals():
    b = _tilted_box()
    m = grid_mesh(np.ones((R, R, R)), b)
    m.apply_transform(np.diag([-1.0, 1.0, 1.0, 1.0]))  # trimesh re-winds a reflected mesh
    assert m.volume > 0


def test_empty_grids_have_no_mesh_and_bad_input_is_refused():
    b = _tilted_box()
    assert grid_mesh(np.zeros((R, R, R)), b) is None
    assert grid_mesh(np.full((R, R, R), 0.4), b) is None  # nothing reaches the level
    with pytest.raises(GeometryError, match="without faces"):
        voxelize_part(trimesh.Trimesh(), b, R)
    bad = b.to_trimesh()
    bad.vertices[0, 0] = np.nan
    with pytest.raises(GeometryError, match="non-finite"):
        voxelize_part(bad, b, R)
    with pytest.raises(GeometryError, match=r"\(R, R, R\)"):
        grid_mesh(np.ones((4, 4, 5)), b)
    g = np.ones((R, R, R))
    g[0, 0, 0] = np.inf
    with pytest.raises(GeometryError, match="non-finite"):
        grid_mesh(g, b)


def test_meshing_at_a_coarser_cell_keeps_the_part_with_fewer_triangles():
    b = OrientedBox.axis_aligned([0.1, 0.2, 0.0], [0.9, 0.7, 0.06])  # a seat: thin through z
    g = np.zeros((32, 32, 32))
    g[2:30, 2:30, :] = 1.0
    full = grid_mesh(g, b)
    coarse = grid_mesh(g, b, cell=1.4 / 64)
    assert coarse.is_watertight and coarse.volume > 0
    assert len(coarse.faces) < len(full.faces) / 2
    assert abs(coarse.volume - full.volume) / full.volume < 0.1
    local = np.abs(b.to_local(coarse.vertices))
    assert np.all(local <= b.half_lengths + b.lengths / 6 + 1e-9)  # at least MIN_CELLS across z
    tiny = np.zeros((32, 32, 32))
    tiny[15:17, 15:17, 15:17] = 1.0  # a speck, resampled away at that cell: no mesh, not an error
    speck = grid_mesh(tiny, OrientedBox.axis_aligned([0, 0, 0], [0.05, 0.05, 0.05]), cell=0.02)
    assert speck is None or (speck.is_watertight and speck.volume > 0)
    with pytest.raises(GeometryError, match="cell size"):
        grid_mesh(g, b, cell=float("nan"))


def test_thin_parts_survive_meshing_at_a_coarse_cell():
    rail = np.zeros((32, 32, 32))
    rail[:, 14:16, 14:16] = 1.0  # two cells across: resampling to 6 would lose it
    b = OrientedBox.axis_aligned([0, 0, 0], [1.0, 0.12, 0.12])
    m = grid_mesh(rail, b, cell=1.4 / 64)
    assert m is not None and m.is_watertight and m.volume > 0
    assert abs(m.volume - grid_mesh(rail, b).volume) < 1e-9  # kept at its own grid's cells
    rod = np.zeros((32, 32, 32))
    rod[14:18, 14:18, 14:18] = 1.0  # resampled, its values sit at the level itself: no surface error
    small = OrientedBox.axis_aligned([0, 0, 0], [0.12, 0.10, 0.09])
    m = grid_mesh(rod, small, cell=1 / 64)
    assert m is None or (m.is_watertight and m.volume > 0)
    assert grid_mesh(np.full((8, 8, 8), 0.5), small) is None  # exactly at the level: nothing
