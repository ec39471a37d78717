"""Part geometry as voxels in the part's own box (§6): a part mesh → an R³ occupancy grid that
spans its box, and a grid → a mesh inside a box.

The grid's frame is the box's canonical one (:func:`core.model.params.box_to_param`: axes by
decreasing length, each signed so that its largest component is positive), the frame the
autoencoder's box codes see, so that a part and a decoded box of the same solid give the same
grid whatever axis order and signs their sources used. Each axis is stretched to R cells, so a
grid holds the part's shape relative to its box, not its size (the box carries that).
"""
from __future__ import annotations

import numpy as np

from ..box import OrientedBox
from ..errors import GeometryError
from ..model.params import box_to_param, param_to_box

RESOLUTION = 32
#: surface samples per unit area of the mesh in grid cells (cells are 1 × 1 × 1): dense enough
#: that every cell the surface crosses gets a sample, so the shell is closed and fills
DENSITY = 40.0
MAX_SAMPLES = 400_000  # at R = RESOLUTION; finer grids get more, by area (R²)
MIN_LENGTH = 1e-6  # a flat box still spans the grid (its part is one cell thick)
MIN_CELLS = 6  # meshing at a coarser cell keeps at least this many across each axis
KEEP = 0.8  # ... and is used only where it keeps this much of the part's volume


def canonical_box(box: OrientedBox) -> OrientedBox:
    """The same solid in its canonical frame (the frame voxel grids are laid in)."""
    return param_to_box(box_to_param(box))


def _grid_coords(points: np.ndarray, box: OrientedBox, resolution: int) -> np.ndarray:
    """World points → grid coordinates: cell centres at 0, 1, …, R − 1; the box spans −½ … R − ½."""
    lengths = np.maximum(box.lengths, MIN_LENGTH)
    return box.to_local(points) / lengths * resolution + (resolution - 1) / 2.0


def voxelize_part(mesh, box: OrientedBox, resolution: int = RESOLUTION, seed: int = 0) -> np.ndarray:
    """(R, R, R) bool: the cells of ``box``'s canonical grid inside the closed mesh (a part, possibly
    several closed pieces that interpenetrate) or crossed by its surface — conservative, as binvox's
    voxelization is. The surface is sampled densely in grid units, the cells it crosses are marked
    and the enclosed cells filled (scipy's binary_fill_holes).
    GeometryError for a mesh without faces or with non-finite vertices."""
    import trimesh
    from scipy.ndimage import binary_fill_holes

    v = np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))), float)
    f = np.asarray(getattr(mesh, "faces", np.zeros((0, 3))), np.int64)
    if len(v) == 0 or len(f) == 0:
        raise GeometryError("a part mesh without faces has no geometry to voxelize")
    if not np.all(np.isfinite(v)):
        raise GeometryError("a part mesh has non-finite vertex coordinates")
    box = canonical_box(box)
    local = trimesh.Trimesh(_grid_coords(v, box, resolution), f, process=False)
    n = int(np.clip(local.area * DENSITY, 1000, MAX_SAMPLES * max(1.0, resolution / RESOLUTION) ** 2))
    points, _ = trimesh.sample.sample_surface(local, n, seed=seed)
    cells = np.clip(np.round(points).astype(np.int64), 0, resolution - 1)
    grid = np.zeros((resolution,) * 3, bool)
    grid[cells[:, 0], cells[:, 1], cells[:, 2]] = True
    return binary_fill_holes(grid)


def grid_mesh(grid: np.ndarray, box: OrientedBox, level: float = 0.5, cell: float | None = None,
              min_cells: int = MIN_CELLS):
    """The surface of an occupancy grid (probabilities or bool, (R, R, R)) laid in ``box``'s
    canonical frame, as a closed trimesh (marching cubes of the zero-padded grid, scikit-image),
    or None when no cell reaches ``level``.

    ``cell``: the size (world units) of the cells to mesh at: each axis is resampled (linearly) to
    about its length / ``cell`` cells, at most R and at least ``min_cells``, so that a thin or small
    part is not meshed as finely across as along (a chair seat stretched to R cells through its
    thickness would give as many triangles to its edges as to its faces). A part that resampling
    would thin — less than :data:`KEEP` of its cells above ``level``, by volume, left (a rail or
    a shell finer than the coarse cells) — is meshed from the grid as it is. None: the grid as it is."""
    import trimesh
    from scipy.ndimage import zoom
    from skimage.measure import marching_cubes

    g = np.asarray(grid, np.float32)
    if g.ndim != 3 or len(set(g.shape)) != 1:
        raise GeometryError(f"a voxel grid must be (R, R, R), got {g.shape}")
    if not np.all(np.isfinite(g)):
        raise GeometryError("a voxel grid has non-finite values")
    if not (g > level).any():  # (marching cubes finds no surface where nothing passes the level)
        return None
    r = g.shape[0]
    box = canonical_box(box)
    lengths = np.maximum(box.lengths, MIN_LENGTH)
    n = np.full(3, r)
    if cell is not None:
        if not (np.isfinite(cell) and cell > 0):
            raise GeometryError(f"the meshing cell size must be a positive number, got {cell!r}")
        n = np.clip(np.ceil(lengths / cell), min(min_cells, r), r).astype(int)
        if (n < r).any():  # (grid_mode: the R cells and the n cells both span the whole box)
            coarse = zoom(g, n / r, order=1, mode="nearest", grid_mode=True)
            if (coarse > level).sum() / coarse.size >= KEEP * (g > level).sum() / g.size:
                g = coarse
        n = np.array(g.shape)
    try:
        verts, faces, _, _ = marching_cubes(np.pad(g, 1), level=level)
    except RuntimeError:  # no surface after all (values at the level itself): nothing to draw
        return None
    local = ((verts - 1.0 + 0.5) / n - 0.5) * lengths
    # marching cubes winds its faces with the normals along the descending gradient, i.e. inwards
    # for an occupancy grid: reversed, they point out (the canonical frame is right-handed, so the
    # map to world coordinates keeps the orientation)
    return trimesh.Trimesh(box.center + local @ box.axes, faces[:, ::-1], process=False)
