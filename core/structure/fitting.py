"""Oriented boxes fitted to part meshes, with canonical axis order and signs.

The fit is intrinsic to the part's geometry, so congruent parts (rotated, translated or mirrored
copies) get congruent boxes:

1. axes: the principal axes of the solid's inertia (exact, from the watertight mesh; area-based
   for open meshes); where two principal moments tie (a round leg, a square cushion) the axes in
   that plane are turned to the minimum-area bounding rectangle of the projected vertices; where
   all three tie, the minimum-volume box of trimesh is used;
2. lengths and center: the extents of the vertices along those axes;
3. order: axes by decreasing length; signs: each axis points towards the side where the solid's
   centroid lies off the box center (the thick end of a tapered leg), else towards +y, +x, +z.
"""
from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import ConvexHull, QhullError

from ..box import OrientedBox, orthonormal_frame
from ..errors import GeometryError

TIE = 2e-3  # relative difference of principal moments treated as a tie
_WORLD = (np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]))


def validate_mesh(mesh: trimesh.Trimesh, what: str = "part") -> None:
    v = np.asarray(mesh.vertices)
    f = np.asarray(mesh.faces)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0 or f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
        raise GeometryError(f"{what}: empty mesh (needs vertices and triangles)")
    if not np.all(np.isfinite(v)):
        raise GeometryError(f"{what}: mesh has non-finite (NaN or inf) vertices")
    if np.abs(v).max() > 1e12:  # squared in the moments, such coordinates overflow float64
        raise GeometryError(f"{what}: vertex coordinates beyond ±1e12; scale the model down")
    if f.min() < 0 or f.max() >= len(v):
        raise GeometryError(f"{what}: mesh faces refer to missing vertices")
    used = v[np.unique(f)]  # vertices no face uses are no part of the surface
    ext = np.ptp(used, axis=0)
    if ext.max() <= 0:
        raise GeometryError(f"{what}: mesh is a single point")
    tri = v[f]
    if not np.any(np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1) > 0):
        raise GeometryError(f"{what}: mesh has no area (every triangle is degenerate)")


def surface_only(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """The mesh without the vertices no face uses (the mesh itself when there are none): a part
    given with a whole shape's vertex buffer, or with stray points, is its faces alone."""
    f = np.asarray(mesh.faces, np.int64)
    used = np.unique(f)
    if len(used) == len(mesh.vertices):
        return mesh
    index = np.full(len(mesh.vertices), -1, np.int64)
    index[used] = np.arange(len(used))
    return trimesh.Trimesh(np.asarray(mesh.vertices)[used], index[f], process=False)


def _second_moment(mesh: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray]:
    """(centroid (3,), covariance (3, 3)) of the solid, or of the surface if not closed."""
    if mesh.is_watertight and abs(mesh.volume) > 1e-12:
        c = np.asarray(mesh.center_mass)
        inertia = np.asarray(mesh.moment_inertia)  # about the centroid
        cov = np.trace(inertia) / 2 * np.eye(3) - inertia
        return c, cov
    v = np.asarray(mesh.vertices)[np.asarray(mesh.faces)]
    a = 0.5 * np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1)
    if a.sum() <= 0:
        pts = np.asarray(mesh.vertices)
        c = pts.mean(axis=0)
        return c, np.cov((pts - c).T) + 1e-12 * np.eye(3)
    cent = v.mean(axis=1)
    c = (a[:, None] * cent).sum(0) / a.sum()
    d = v - c
    # exact area second moment of each triangle: (Σ_ij d_i d_j^T + Σ_i d_i d_i^T) / 12 · 2a
    s = d.sum(axis=1)
    m = np.einsum("ni,nj->nij", s, s) + np.einsum("nki,nkj->nij", d, d)
    cov = (a[:, None, None] * m).sum(0) / (12.0 * a.sum())
    return c, cov


def _min_area_rotation(p2: np.ndarray, u: np.ndarray, v: np.ndarray) -> float:
    """Angle that turns the in-plane axes (u, v) to the minimum-area bounding rectangle of the
    2-D points p2 (N, 2). Ties (a round part's rectangles are equal at every edge angle) go to
    the rectangle best aligned with the world's up, then x, then z axis, so that symmetric copies
    of round parts (mirrored across vertical planes, rotated about vertical axes) agree."""
    try:
        hull = p2[ConvexHull(p2).vertices]
    except (QhullError, ValueError):
        return 0.0
    e = np.diff(np.vstack([hull, hull[:1]]), axis=0)
    angles = np.unique(np.round(np.mod(np.arctan2(e[:, 1], e[:, 0]), np.pi / 2), 9))
    areas = []
    for t in angles:
        c, s = np.cos(t), np.sin(t)
        areas.append(np.prod(np.ptp(hull @ np.array([[c, -s], [s, c]]), axis=0)))
    areas = np.array(areas)
    tied = angles[areas <= areas.min() * (1 + 1e-6)]
    if len(tied) == 1:
        return float(tied[0])
    for ref in _WORLD:
        pu, pv = float(u @ ref), float(v @ ref)
        if np.hypot(pu, pv) > 1e-3:
            # the angle of ref in the plane, folded to a quarter turn: align an axis with it
            target = np.mod(np.arctan2(pv, pu), np.pi / 2)
            d = np.abs(np.mod(tied - target + np.pi / 4, np.pi / 2) - np.pi / 4)
            return float(tied[int(np.argmin(d))])
    return float(tied[0])


#: the most convex-hull vertices the minimum-volume search looks at (its time grows with hull faces ×
#: vertices: a 655k-vertex sphere took a minute); beyond, an even sample of them chooses the axes
#: (the extents are still measured on every vertex)
HULL_SAMPLE = 4096


def _hull_sample(verts: np.ndarray) -> np.ndarray:
    if len(verts) <= HULL_SAMPLE:
        return verts
    from scipy.spatial import ConvexHull

    hull = ConvexHull(verts).vertices
    if len(hull) <= HULL_SAMPLE:
        return verts[hull]
    return verts[hull[np.linspace(0, len(hull) - 1, HULL_SAMPLE).astype(int)]]


def fit_box(mesh: trimesh.Trimesh) -> OrientedBox:
    """The canonical oriented box of a part mesh (see the module docstring)."""
    validate_mesh(mesh)
    verts = np.asarray(mesh.vertices, float)
    used = np.unique(np.asarray(mesh.faces))
    if len(used) < len(verts):  # a vertex no face uses is not part of the surface: it sizes no box
        verts = verts[used]
    c, cov = _second_moment(mesh)
    w, vecs = np.linalg.eigh(cov)
    axes = vecs.T  # rows, ascending moments
    scale = max(abs(w).max(), 1e-30)
    tie01 = abs(w[1] - w[0]) <= TIE * scale
    tie12 = abs(w[2] - w[1]) <= TIE * scale
    if tie01 and tie12:
        try:
            t, _ = trimesh.bounds.oriented_bounds(_hull_sample(verts))
            axes = np.asarray(t)[:3, :3]
        except Exception:
            axes = np.eye(3)
    elif tie01 or tie12:
        pair = (0, 1) if tie01 else (1, 2)
        u, v = axes[pair[0]], axes[pair[1]]
        p2 = np.stack([(verts - c) @ u, (verts - c) @ v], axis=1)
        t = _min_area_rotation(p2, u, v)
        cs, sn = np.cos(t), np.sin(t)
        axes = axes.copy()
        axes[pair[0]], axes[pair[1]] = cs * u + sn * v, -sn * u + cs * v
    local = verts @ axes.T
    lo, hi = local.min(axis=0), local.max(axis=0)
    lengths = hi - lo
    mid = 0.5 * (lo + hi)
    center = mid @ axes
    order = np.argsort(-lengths, kind="stable")
    axes, lengths = axes[order], lengths[order]
    off = (c - center) @ axes.T
    signed = []
    for k in range(3):
        a = axes[k]
        if abs(off[k]) > 1e-3 * max(lengths.max(), 1e-12):
            s = np.sign(off[k])
        else:
            s = 1.0
            for ref in _WORLD:
                d = float(a @ ref)
                if abs(d) > 1e-3:
                    s = np.sign(d)
                    break
        signed.append(s * a)
    frame = orthonormal_frame(signed[0], signed[1])
    return OrientedBox(center, lengths, frame)


def fit_boxes(meshes) -> list[OrientedBox]:
    out = []
    for i, m in enumerate(meshes):
        try:
            out.append(fit_box(m))
        except GeometryError as e:
            raise GeometryError(f"part {i}: {e}") from None
    return out
