"""One watertight mesh of a whole shape (§6, as the paper meshes it): the per-part volumes are
embedded into one global volume, and that volume is meshed.

Each part's occupancy grid lies in its leaf box's canonical frame (:mod:`.voxels`); a symmetry
member is its generator's grid carried by the member's transform, so a mirrored leg is a mirrored
grid, not a rotated one. Every global cell a part's box reaches is mapped back into that grid and
the grid read there by trilinear interpolation (zero outside the box, so a full grid's surface
lies on the box's faces); the global volume is the largest value over the parts (their union),
and marching cubes of it, zero-padded, is closed. A part thinner than :data:`MIN_THICKNESS` global
cells across is read as that thick — its grid stretched over a box grown to it — so that a rail or
a spoke finer than the global cells is not lost, at the price of being about a cell thick.

Per-part meshes (:mod:`.synthesize`) stay what the viewer shows: each part a mesh of its own
that can be coloured and picked. This is the export for printing or for tools that want one
solid.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..box import OrientedBox
from ..errors import GeometryError
from .voxels import _grid_coords, canonical_box

#: global cells along the shape's longest extent (default of :func:`whole_mesh`)
RESOLUTION = 128
MIN_RESOLUTION = 8
MAX_RESOLUTION = 384  # (a 384³ float volume is 0.2 GB; marching cubes needs a few times that)
CHUNK_POINTS = 1 << 21  # cells sampled at once (their float64 coordinates: tens of MB)
#: a part thinner than this many global cells across is read as this thick (see the module doc)
MIN_THICKNESS = 1.5


@dataclass
class PartVolumes:
    """What a whole-shape volume is made of. grids: per leaf, (R, R, R) occupancy (probabilities or
    bool) in its box's canonical frame; boxes: the leaf boxes; items: per expanded box, (leaf index,
    4 × 4 affine map from the leaf's geometry to the box's)."""

    grids: list[np.ndarray]
    boxes: list[OrientedBox]
    items: list[tuple[int, np.ndarray]]


def volumes_of_meshes(meshes, boxes: list[OrientedBox], resolution: int = 32) -> PartVolumes:
    """Part volumes of given part meshes (one per box; a data-set shape's own parts), each
    voxelized in its box (:func:`.voxels.voxelize_part`, at the networks' resolution by default:
    the grids they learn from). GeometryError for a mesh without faces."""
    from .voxels import voxelize_part

    if len(meshes) != len(boxes):
        raise GeometryError(f"{len(meshes)} part meshes for {len(boxes)} boxes: one mesh per box is needed")
    grids = [voxelize_part(m, b, resolution).astype(np.float32) for m, b in zip(meshes, boxes)]
    return PartVolumes(grids, list(boxes), [(i, np.eye(4)) for i in range(len(boxes))])


def _checked(v: PartVolumes) -> list[np.ndarray]:
    if not v.items:
        raise GeometryError("a shape without parts has no volume to mesh")
    grids = []
    for k, g in enumerate(v.grids):
        g = np.asarray(g, np.float32)
        if g.ndim != 3 or len(set(g.shape)) != 1:
            raise GeometryError(f"part {k}'s voxel grid must be (R, R, R), got {g.shape}")
        if not np.all(np.isfinite(g)):
            raise GeometryError(f"part {k}'s voxel grid has non-finite values (NaN or inf)")
        grids.append(g)
    if len(grids) != len(v.boxes):
        raise GeometryError(f"{len(grids)} part grids for {len(v.boxes)} leaf boxes")
    for leaf, a in v.items:
        if not 0 <= leaf < len(grids):
            raise GeometryError(f"an expanded box names leaf {leaf}, but there are {len(grids)}")
        a = np.asarray(a, float)
        if a.shape != (4, 4) or not np.all(np.isfinite(a)):
            raise GeometryError("an expanded box's transform must be a finite 4 × 4 matrix")
    return grids


def embed(volumes: PartVolumes, resolution: int = RESOLUTION) -> tuple[np.ndarray, np.ndarray, float]:
    """The global volume: (X, Y, Z) float32 occupancy, the world position of cell (0, 0, 0)'s centre,
    and the cell size (the shape's longest extent / ``resolution``), with at least one empty cell
    around the shape. GeometryError for bad input (see :func:`whole_mesh`)."""
    from scipy.ndimage import map_coordinates

    if not (isinstance(resolution, (int, np.integer)) and MIN_RESOLUTION <= resolution <= MAX_RESOLUTION):
        raise GeometryError(f"the global resolution must be a whole number of cells from {MIN_RESOLUTION} to "
                            f"{MAX_RESOLUTION}, got {resolution!r}")
    grids = _checked(volumes)
    leaves = [canonical_box(b) for b in volumes.boxes]
    mats = [np.asarray(a, float) for _, a in volumes.items]
    corners = np.concatenate([leaves[l].corners() @ a[:3, :3].T + a[:3, 3]
                              for (l, _), a in zip(volumes.items, mats)])
    lo, hi = corners.min(0), corners.max(0)
    extent = float((hi - lo).max())
    if not extent > 0:
        raise GeometryError("the shape's boxes have no extent: nothing to mesh")
    cell = extent / resolution
    # a rail finer than the cells is read as MIN_THICKNESS cells thick: its box grown along its own
    # axes, which may reach past the boxes' bounds, so the bounds are taken after
    boxes = [leaves[l] if float(np.min(leaves[l].lengths)) >= MIN_THICKNESS * cell else
             OrientedBox(leaves[l].center, np.maximum(leaves[l].lengths, MIN_THICKNESS * cell), leaves[l].axes)
             for l, _ in volumes.items]
    placed = [b.corners() @ a[:3, :3].T + a[:3, 3] for b, a in zip(boxes, mats)]
    lo, hi = np.min([c.min(0) for c in placed], 0), np.max([c.max(0) for c in placed], 0)
    origin = lo - 1.5 * cell
    dims = np.ceil((hi - origin) / cell).astype(int) + 2
    vol = np.zeros(tuple(dims), np.float32)
    padded = [np.pad(g, 1) for g in grids]
    for (leaf, _), a, box, c in zip(volumes.items, mats, boxes, placed):
        g, r = padded[leaf], grids[leaf].shape[0]
        inv = np.linalg.inv(a)
        i0 = np.maximum(np.floor((c.min(0) - origin) / cell).astype(int) - 1, 0)
        i1 = np.minimum(np.ceil((c.max(0) - origin) / cell).astype(int) + 2, dims)
        ys = origin[1] + cell * np.arange(i0[1], i1[1])
        zs = origin[2] + cell * np.arange(i0[2], i1[2])
        step = max(1, CHUNK_POINTS // max(len(ys) * len(zs), 1))  # slabs along x: bounded memory
        for x0 in range(i0[0], i1[0], step):
            x1 = min(x0 + step, i1[0])
            xs = origin[0] + cell * np.arange(x0, x1)
            pts = np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), -1).reshape(-1, 3)
            q = pts @ inv[:3, :3].T + inv[:3, 3]  # into the leaf's own space
            gc = _grid_coords(q, box, r) + 1.0  # (+ 1: the zero pad)
            vals = map_coordinates(g, gc.T, order=1, mode="constant", cval=0.0)
            sub = vol[x0:x1, i0[1]:i1[1], i0[2]:i1[2]]
            np.maximum(sub, vals.reshape(sub.shape), out=sub)
    return vol, origin, cell


def whole_mesh(volumes: PartVolumes, resolution: int = RESOLUTION, level: float = 0.5):
    """One closed trimesh of the union of the parts (see the module doc), in world coordinates, its
    faces wound outwards. GeometryError for a shape without parts, grids that are not (R, R, R) or
    hold NaN, a resolution out of range, or volumes with no cell above ``level``."""
    import trimesh
    from skimage.measure import marching_cubes

    vol, origin, cell = embed(volumes, resolution)
    if not (vol > level).any():
        raise GeometryError("the part volumes are empty: no cell reaches the occupancy level, nothing to mesh")
    try:  # (zero-padded: closed even where a part reaches the volume's edge)
        verts, faces, _, _ = marching_cubes(np.pad(vol, 1), level=level)
    except (RuntimeError, ValueError) as e:
        raise GeometryError(f"the global volume could not be meshed: {e}") from None
    # descending-gradient normals point into an occupancy volume: reversed, outwards. Its vertices
    # are unique already; merging the near-coincident ones (process=True) would pinch the surface
    return trimesh.Trimesh(origin + (verts - 1.0) * cell, faces[:, ::-1], process=False)
