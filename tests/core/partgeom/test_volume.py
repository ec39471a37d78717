"""One closed mesh of a whole shape from its part volumes (core.partgeom.volume)."""
import numpy as np
import pytest

from core.box import OrientedBox, orthonormal_frame
from core.errors import GeometryError
from core.hierarchy import BoxNode, Hierarchy, SymNode
from core.partgeom.network import load_geometry
from core.partgeom.synthesize import part_volumes, synthesize
from core.partgeom.volume import PartVolumes, embed, volumes_of_meshes, whole_mesh
from core.partgeom.voxels import voxelize_part
from core.symmetry import Symmetry

FULL = np.ones((16, 16, 16), np.float32)


def _one(box, grid=FULL):
    return PartVolumes([grid], [box], [(0, np.eye(4))])


def _iou(a, b) -> float:
    return float((a & b).sum() / (a | b).sum())


def _occupancy(meshes, frame: OrientedBox, r: int = 48) -> np.ndarray:
    occ = np.zeros((r,) * 3, bool)
    for m in meshes:
        occ |= voxelize_part(m, frame, r)
    return occ


def test_a_full_grid_is_its_box_and_overlapping_parts_are_their_union():
    box = OrientedBox(np.array([0.2, 0.1, -0.3]), np.array([1.0, 0.5, 0.25]),
                      orthonormal_frame([1.0, 0.3, 0.0], [0.0, 0.2, 1.0]))  # tilted: no axis is the world's
    m = whole_mesh(_one(box), 128)
    assert m.is_watertight and m.is_winding_consistent and m.volume > 0  # closed, wound outwards
    assert m.volume == pytest.approx(box.volume, rel=0.06)
    cell = 1.0 / 128 * np.ptp(box.corners(), axis=0).max()
    assert np.all(np.abs(box.to_local(m.vertices)) <= box.half_lengths + cell)  # within a cell of its faces
    a = OrientedBox.axis_aligned([0.0, 0.0, 0.0], [1.0, 0.5, 0.25])
    b = OrientedBox.axis_aligned([0.4, 0.3, 0.0], [0.3, 0.3, 0.3])
    both = whole_mesh(PartVolumes([FULL, FULL], [a, b], [(0, np.eye(4)), (1, np.eye(4))]), 128)
    overlap = 0.25 * 0.1 * 0.25  # x 0.25–0.5, y 0.15–0.25, z −0.125–0.125 (all of a's) are in both
    union = a.volume + b.volume - overlap
    assert both.is_watertight and len(both.split(only_watertight=False)) == 1  # one body, not two
    assert both.volume == pytest.approx(union, rel=0.03) and both.volume < a.volume + b.volume - overlap / 2


def test_a_mirrored_member_is_its_generator_mirrored():
    """Half a grid filled (the outer half of the box along its longest axis): its reflection across
    x = 0 fills the outer half of the image too, not the inner one."""
    half = np.zeros((16, 16, 16), np.float32)
    half[8:] = 1.0
    box = OrientedBox.axis_aligned([1.0, 0.0, 0.0], [1.0, 0.5, 0.5])  # x 0.5 … 1.5; the grid's axis 0 is +x
    mirror = np.diag([-1.0, 1.0, 1.0, 1.0])
    v = PartVolumes([half], [box], [(0, np.eye(4)), (0, mirror)])
    vol, origin, cell = embed(v, 96)

    def at(x):
        i = np.round((np.array([x, 0.0, 0.0]) - origin) / cell).astype(int)
        return vol[tuple(i)]

    assert at(1.25) > 0.5 and at(-1.25) > 0.5  # the outer halves
    assert at(0.75) < 0.5 and at(-0.75) < 0.5  # the inner halves are empty
    m = whole_mesh(v, 96)
    assert m.is_watertight and len(m.split(only_watertight=False)) == 2
    assert m.volume == pytest.approx(2 * 0.5 * 0.5 * 0.5, rel=0.1)
    np.testing.assert_allclose(m.bounds[:, 0], [-1.5, 1.5], atol=cell)


def test_a_member_is_its_generator_carried_by_its_own_transform():
    """A turned and moved copy (not its own inverse, unlike a reflection through the origin): the
    grid's filled end lands where the transform takes it, not where its inverse would."""
    half = np.zeros((16, 16, 16), np.float32)
    half[8:] = 1.0  # the +x half of the box (its longest axis is x)
    box = OrientedBox.axis_aligned([0.5, 0.0, 0.0], [1.0, 0.2, 0.2])  # x 0 … 1: filled x 0.5 … 1
    turn = np.eye(4)
    turn[:3, :3] = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]  # 90° about z: +x → +y
    turn[:3, 3] = [0.0, 0.5, 0.0]
    vol, origin, cell = embed(PartVolumes([half], [box], [(0, np.eye(4)), (0, turn)]), 96)

    def at(p):
        i = np.round((np.asarray(p, float) - origin) / cell).astype(int)
        assert (i >= 0).all() and (i < vol.shape).all()
        return vol[tuple(i)]

    assert at([0.75, 0, 0]) > 0.5 and at([0.25, 0, 0]) < 0.5  # the generator
    assert at([0, 1.25, 0]) > 0.5 and at([0, 0.75, 0]) < 0.5  # its image: x 0.5 … 1 → y 1 … 1.5
    filled = origin + np.argwhere(vol > 0.5) * cell  # (the inverse map would put it at y −1 … −0.5)
    np.testing.assert_allclose(filled.min(0), [-0.1, -0.1, -0.1], atol=1.5 * cell)
    np.testing.assert_allclose(filled.max(0), [1.0, 1.5, 0.1], atol=1.5 * cell)


def test_a_thickened_part_at_the_edge_of_the_volume_still_closes():
    """A tiny part, tilted, on the top face of the shape: read 1.5 cells thick, it reaches past the
    boxes' bounds; the volume grows to hold it and the mesh stays closed at coarse resolutions."""
    from scipy.spatial.transform import Rotation

    axes = (Rotation.from_rotvec([0.6154797, 0, 0]).as_matrix() @ Rotation.from_rotvec([0, 0, np.pi / 4]).as_matrix()).T
    assert np.allclose(np.abs(axes[:, 1]), 3 ** -0.5, atol=1e-6)  # every axis at 54.7° to y
    for res in (8, 16, 32):
        h = 20.45 / 32
        big = OrientedBox(np.array([0.5, h / 2, 0.5]), np.array([1.0, h, 1.0]), np.eye(3))
        tiny = OrientedBox(np.array([0.5, h, 0.5]), np.full(3, 1e-4), axes)
        v = PartVolumes([FULL, FULL], [big, tiny], [(0, np.eye(4)), (1, np.eye(4))])
        vol, _, _ = embed(v, res)
        faces = [vol[0], vol[-1], vol[:, 0], vol[:, -1], vol[:, :, 0], vol[:, :, -1]]
        assert max(f.max() for f in faces) < 0.5
        assert whole_mesh(v, res).is_watertight


def test_a_part_thinner_than_the_cells_is_kept():
    rail = OrientedBox.axis_aligned([0.0, 0.0, 0.0], [1.0, 0.003, 0.003])  # 0.4 of a cell across
    seat = OrientedBox.axis_aligned([0.0, 0.3, 0.0], [1.0, 0.1, 1.0])
    m = whole_mesh(PartVolumes([FULL, FULL], [rail, seat], [(0, np.eye(4)), (1, np.eye(4))]), 128)
    bodies = m.split(only_watertight=False)
    assert m.is_watertight and len(bodies) == 2  # the rail is there, as its own body
    thin = min(bodies, key=lambda b: b.volume)
    assert np.ptp(thin.vertices[:, 0]) > 0.9  # along its whole length


def test_bad_volumes_are_refused_with_a_reason():
    box = OrientedBox.axis_aligned([0.0, 0.0, 0.0], [1.0, 1.0, 1.0])
    nan = FULL.copy()
    nan[3, 3, 3] = np.nan
    cases = [(_one(box, nan), "non-finite"), (_one(box, np.ones((4, 5, 6))), r"\(R, R, R\)"),
             (PartVolumes([], [], []), "without parts"), (_one(box, np.zeros((8, 8, 8))), "empty"),
             (PartVolumes([FULL], [box], [(2, np.eye(4))]), "leaf 2"),
             (PartVolumes([FULL], [box], [(0, np.full((4, 4), np.inf))]), "finite 4 × 4")]
    for v, why in cases:
        with pytest.raises(GeometryError, match=why):
            whole_mesh(v)
    for r in (4, 10_000, 64.5, 385):
        with pytest.raises(GeometryError, match="resolution"):
            whole_mesh(_one(box), r)
    with pytest.raises(GeometryError, match="one mesh per box"):
        volumes_of_meshes([box.to_trimesh()], [box, box])


def test_synthesised_volumes_make_one_closed_shape_like_its_part_meshes(small_geometry, shipped_ae, few_shapes):
    """The shape the per-part meshes draw and the one solid agree (IoU over a common grid), and a
    mirrored pair's solid is mirrored."""
    net, _ = load_geometry(small_geometry[0])
    chair = next(s for s in few_shapes.shapes if s.category == "chair").hierarchy
    (syn,) = synthesize(net, shipped_ae, [chair], cells_per_shape=None)
    (vols,) = part_volumes(net, shipped_ae, [chair])
    assert len(vols.items) == len(syn.meshes) and len(vols.grids) == len(chair.leaves())
    for g, empty in zip(vols.grids, [syn.box_fallback[[k for k, (lf, _) in enumerate(vols.items) if lf == leaf][0]]
                                     for leaf in range(len(vols.grids))]):
        assert (g > 0.5).any() and (not empty or (g == 1).all())  # a leaf predicted empty is its box
    m = whole_mesh(vols, 128)
    assert m.is_watertight and m.volume > 0
    lo, hi = m.bounds
    frame = OrientedBox((lo + hi) / 2, (hi - lo) * 1.02, np.eye(3))
    assert _iou(_occupancy([m], frame), _occupancy(syn.meshes, frame)) > 0.85
    # closed for every shape (not only for this chair): near-coincident vertices are not merged
    assert all(whole_mesh(v, 128).is_watertight
               for v in part_volumes(net, shipped_ae, [s.hierarchy for s in few_shapes.shapes]))
    post = OrientedBox.axis_aligned([0.3, 0, 0.1], [0.1, 0.5, 0.2])
    pair = Hierarchy(SymNode(BoxNode(post), Symmetry.reflection([1.0, 0.0, 0.0], [0.0, 0.0, 0.0])))
    solid = whole_mesh(part_volumes(net, shipped_ae, [pair])[0], 96)
    assert len(solid.split(only_watertight=False)) == 2
    np.testing.assert_allclose(solid.bounds[0, 0], -solid.bounds[1, 0], atol=0.02)


def test_own_part_meshes_make_one_solid(few_shapes):
    from core.studio import own_volumes, shape_structure

    shape = next(s for s in few_shapes.shapes if s.category == "chair")
    s = shape_structure(shape)
    assert s.meshes is not None and not s.synthesized
    m = whole_mesh(own_volumes(s), 128)
    assert m.is_watertight
    lo, hi = m.bounds
    frame = OrientedBox((lo + hi) / 2, (hi - lo) * 1.02, np.eye(3))
    assert _iou(_occupancy([m], frame), _occupancy(s.meshes, frame)) > 0.85
    s.meshes = None
    with pytest.raises(GeometryError, match="no part meshes"):
        own_volumes(s)
