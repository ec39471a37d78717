"""Part geometry for any hierarchy (§6): each leaf box gets a mesh synthesised from its SARF
(GeoMap → GeoDec → marching cubes in the box's canonical grid), and every symmetry member the
mesh of its generator carried over by the symmetry's own transforms — a mirrored member is
mirrored, not merely rotated into its box.

Parts are meshed one by one: each stays a separate mesh that the viewer colours and selects and
that exports name by part, meshed at cells of the shape's scale (:data:`CELLS_PER_SHAPE`; a part
too thin for them keeps its own grid's cells). A leaf whose grid predicts nothing (no cell
reaches the level) is drawn as its box, and is counted as such. :func:`part_volumes` gives the
same grids for the paper's own meshing, one global volume per shape (:mod:`.volume`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..hierarchy import Hierarchy
from ..box import OrientedBox
from ..structure.adjacency import shape_extent
from .network import PartGeometryNet
from .sarf import sarf_features
from .train import predict
from .volume import PartVolumes
from .voxels import grid_mesh


@dataclass
class SynthesizedShape:
    """meshes: one trimesh per expanded box, in :meth:`Hierarchy.expand` order (the order of the
    structure view's boxes); boxes: those boxes; box_fallback: (E,) True where the part is its box
    because the networks predicted no cell in it."""

    meshes: list
    boxes: list[OrientedBox]
    box_fallback: np.ndarray

    @property
    def fallback_count(self) -> int:
        return int(self.box_fallback.sum())


def expanded_transforms(h: Hierarchy) -> list[tuple[int, np.ndarray]]:
    """Per expanded box (in :meth:`Hierarchy.expand` order): its leaf (index into
    ``h.leaves()``) and the 4 × 4 affine map that takes the leaf's own geometry to it (the
    identity for generators; products of the SYM ancestors' transforms for copies)."""
    def member(item, j, r, t):
        if j == 0:
            return item
        m = np.eye(4)
        m[:3, :3], m[:3, 3] = r, t
        return item[0], m @ item[1]

    return h.expand_with(lambda i, n: (i, np.eye(4)), member)


#: parts are meshed at cells of the shape's longest extent / this (at most the grid's own cells, at
#: least MIN_CELLS across): a seat or a leg gets its grid's detail along its length, not through
#: its thickness, and small parts fewer triangles — about 5 times fewer in all than meshing every
#: grid as it is, which software-rendered views feel
CELLS_PER_SHAPE = 64


def _grids(net, ae, hierarchies, features):
    import torch

    if features is None:
        with torch.no_grad():
            features = sarf_features(ae, hierarchies)
    counts = np.cumsum([0] + [len(f) for f in features])
    grids = predict(net, sarf=np.concatenate(features))
    return [grids[a:b] for a, b in zip(counts[:-1], counts[1:])]


def part_volumes(net: PartGeometryNet, ae, hierarchies: list[Hierarchy], level: float = 0.5,
                 features: list[np.ndarray] | None = None) -> list[PartVolumes]:
    """The synthesised grids of every hierarchy's leaves with the transforms of its expanded boxes,
    for :func:`.volume.whole_mesh`; a leaf whose grid has no cell above ``level`` is its full box,
    as :func:`synthesize` draws it. ``features`` / ``ae``: as :func:`synthesize`."""
    if not hierarchies:
        return []
    out = []
    for h, g in zip(hierarchies, _grids(net, ae, hierarchies, features)):
        g = [x if (x > level).any() else np.ones_like(x) for x in g]
        out.append(PartVolumes(g, [leaf.box for leaf in h.leaves()], expanded_transforms(h)))
    return out


def synthesize(net: PartGeometryNet, ae, hierarchies: list[Hierarchy], level: float = 0.5,
               check=None, features: list[np.ndarray] | None = None,
               cells_per_shape: int | None = CELLS_PER_SHAPE) -> list[SynthesizedShape]:
    """Part meshes for every hierarchy (all leaves of all hierarchies in batches). The caller
    checks the pair (:func:`core.partgeom.network.check_pair`). ``check()``, called between
    hierarchies' meshing, may raise to stop. ``cells_per_shape``: see :data:`CELLS_PER_SHAPE`
    (None: every grid meshed at full resolution). ``features``: the hierarchies' SARF, when the caller
    computed them already (under its model lock); ``ae`` is then not used."""
    import trimesh

    if not hierarchies:
        return []
    out = []
    for h, hg in zip(hierarchies, _grids(net, ae, hierarchies, features)):
        if check is not None:
            check()
        leaves = h.leaves()
        items = expanded_transforms(h)
        boxes = [leaves[leaf].box.transformed(a[:3, :3], a[:3, 3]) for leaf, a in items]
        cell = None
        if cells_per_shape:
            extent = shape_extent(boxes)
            cell = extent / cells_per_shape if extent > 0 else None
        leaf_mesh, leaf_empty = [], []
        for leaf, g in zip(leaves, hg):
            m = grid_mesh(g, leaf.box, level, cell=cell)
            leaf_empty.append(m is None)
            leaf_mesh.append(leaf.box.to_trimesh() if m is None else m)
        meshes, fallback = [], []
        for leaf, a in items:
            m = leaf_mesh[leaf]
            if not np.allclose(a, np.eye(4)):  # (a new mesh: cheaper than trimesh's copy and transform)
                r = a[:3, :3]
                f = m.faces if np.linalg.det(r) > 0 else m.faces[:, ::-1]  # a reflection turns the winding
                m = trimesh.Trimesh(np.asarray(m.vertices) @ r.T + a[:3, 3], f, process=False)
            meshes.append(m)
            fallback.append(leaf_empty[leaf])
        out.append(SynthesizedShape(meshes, boxes, np.array(fallback, bool)))
    return out
