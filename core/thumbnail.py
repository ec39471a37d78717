"""Thumbnails of box structures as flat-shaded 2-D polygons (no OpenGL, no Qt).

A thumbnail is the painter's-algorithm drawing of a shape's boxes seen from the project's 3/4
view (:data:`core.render.VIEW`): every visible box face becomes a quad in pixel coordinates with
a shaded colour, listed back to front. The app paints them onto a ``QImage`` in a worker thread
(VTK cannot render safely off the GUI thread), and the same polygons serve any other 2-D target.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .box import BOX_QUADS, OrientedBox, box_corners
from .render import VIEW  # the project's one 3/4 view direction (render.py imports VTK lazily)

UP = np.array([0.0, 1.0, 0.0])
_LIGHT = np.array([0.35, 0.8, 0.5])


@dataclass
class Polygon:
    points: np.ndarray  # (4, 2) pixel coordinates, y down
    rgb: np.ndarray  # (3,) in [0, 1], shaded
    depth: float
    box: int  # index of the box the face belongs to


def _camera(view=VIEW, up=UP) -> np.ndarray:
    """(3, 3) rows: screen x, screen y (up), towards the viewer."""
    w = np.asarray(view, float)
    w = w / np.linalg.norm(w)
    x = np.cross(up, w)
    x /= np.linalg.norm(x)
    y = np.cross(w, x)
    return np.stack([x, y, w])


def thumbnail_polygons(boxes: list[OrientedBox], colors: np.ndarray, size: int = 96,
                       margin: float = 0.08, view=VIEW) -> list[Polygon]:
    """Visible faces of ``boxes`` (colors: (E, 3) in [0, 1]) as quads in a ``size``² image,
    back to front; the structure is scaled to fit with ``margin`` (a fraction of the size)."""
    if not boxes:
        return []
    cam = _camera(view)
    light = _LIGHT / np.linalg.norm(_LIGHT)
    corners = box_corners(boxes)  # (E, 8, 3)
    proj = corners @ cam.T  # (E, 8, 3): x, y, depth (bigger = nearer)
    lo = proj[..., :2].reshape(-1, 2).min(0)
    hi = proj[..., :2].reshape(-1, 2).max(0)
    span = float(max((hi - lo).max(), 1e-9))
    scale = size * (1 - 2 * margin) / span
    offset = (size - (hi - lo) * scale) / 2
    polys = []
    for e in range(len(boxes)):
        center = corners[e].mean(0)
        for quad in BOX_QUADS:
            q = corners[e][quad]
            normal = np.cross(q[1] - q[0], q[3] - q[0])
            nrm = np.linalg.norm(normal)
            if nrm < 1e-12:
                continue
            normal /= nrm
            if np.dot(q.mean(0) - center, normal) < 0:  # make it point outwards
                normal = -normal
            if np.dot(normal, cam[2]) <= 1e-6:  # back face
                continue
            shade = 0.55 + 0.45 * max(float(np.dot(normal, light)), 0.0)
            p = proj[e][quad]
            xy = (p[:, :2] - lo) * scale + offset
            xy[:, 1] = size - xy[:, 1]
            polys.append(Polygon(xy, np.clip(np.asarray(colors[e], float) * shade, 0, 1),
                                 float(p[:, 2].mean()), e))
    polys.sort(key=lambda p: p.depth)
    return polys


def mesh_triangles(meshes, colors: np.ndarray, size: int = 96, margin: float = 0.08,
                   view=VIEW) -> tuple[np.ndarray, np.ndarray]:
    """The front-facing triangles of ``meshes`` (outward-wound trimeshes; colors: (M, 3) in
    [0, 1], one per mesh) as a ``size``² picture would draw them, back to front: (T, 3, 2) pixel
    coordinates (y down) and (T, 3) shaded colours. The meshes are scaled together to fit with
    ``margin``, seen from the same 3/4 view as :func:`thumbnail_polygons`."""
    xy, rgb, _owner = _triangles(meshes, colors, size, margin, view)
    return xy, rgb


def _triangles(meshes, colors, size, margin, view) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`mesh_triangles` and, third, the (T,) index of the mesh each triangle belongs to."""
    if len(colors) != len(meshes):
        raise ValueError(f"{len(colors)} colours for {len(meshes)} meshes: one colour per mesh is needed")
    tris = [np.asarray(m.vertices, float)[np.asarray(m.faces, np.int64)] for m in meshes]
    if not tris or not sum(len(t) for t in tris):
        return np.zeros((0, 3, 2)), np.zeros((0, 3)), np.zeros(0, np.int64)
    col = np.concatenate([np.repeat(np.asarray(c, float)[None], len(t), 0) for c, t in zip(colors, tris)])
    owner = np.repeat(np.arange(len(tris)), [len(t) for t in tris])
    tris = np.concatenate(tris)
    cam = _camera(view)
    light = _LIGHT / np.linalg.norm(_LIGHT)
    proj = tris @ cam.T  # (T, 3, 3): x, y, depth (bigger = nearer)
    lo = proj[..., :2].reshape(-1, 2).min(0)
    hi = proj[..., :2].reshape(-1, 2).max(0)
    scale = size * (1 - 2 * margin) / float(max((hi - lo).max(), 1e-9))
    offset = (size - (hi - lo) * scale) / 2
    normal = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    length = np.linalg.norm(normal, axis=1)
    keep = (length > 1e-15) & (normal @ cam[2] > 0)  # (degenerate and back faces dropped)
    normal = normal[keep] / length[keep, None]
    shade = 0.55 + 0.45 * np.maximum(normal @ light, 0.0)
    p, col, owner = proj[keep], col[keep] * shade[:, None], owner[keep]
    order = np.argsort(p[..., 2].mean(1), kind="stable")
    xy = (p[order][..., :2] - lo) * scale + offset
    xy[..., 1] = size - xy[..., 1]
    return xy, np.clip(col[order], 0, 1), owner[order]


def rasterize_meshes(meshes, colors: np.ndarray, size: int = 96, margin: float = 0.08, view=VIEW,
                     background=(255, 255, 255), supersample: int = 2, outline: np.ndarray | None = None,
                     outline_rgb=(220, 20, 20), outline_width: float = 1.5) -> np.ndarray:
    """A ``size``² RGB picture (uint8, (size, size, 3)) of part meshes, flat-shaded, seen as
    :func:`mesh_triangles` sees them: every pixel takes the nearest front-facing triangle whose
    projection covers its centre (a z-buffer over the triangles' back-to-front order), rendered
    at ``supersample``× the size and averaged down. Vectorised over triangles (grouped by the size
    of their pixel bounds), so a structure of tens of thousands of triangles takes milliseconds,
    not the per-triangle calls of a painter.

    ``outline`` ((M,) bool, one per mesh) draws a band ``outline_width`` pixels wide in
    ``outline_rgb`` just inside the visible silhouette of the marked meshes taken together: where
    they meet the background or an unmarked mesh in front of or behind them."""
    if outline is not None:
        outline = np.asarray(outline, bool)
        if outline.shape != (len(meshes),):
            raise ValueError(f"an outline flag for each of the {len(meshes)} meshes is needed, not {outline.shape}")
    n = int(size) * max(1, int(supersample))
    xy, rgb, owner = _triangles(meshes, colors, n, margin, view)
    best = np.full(n * n, -1, np.int64)
    if len(xy):
        lo = np.ceil(xy.min(1) - 0.5).astype(np.int64)  # first pixel centre (x + ½) inside the bounds
        hi = np.floor(xy.max(1) - 0.5).astype(np.int64)
        span = np.maximum(hi - lo + 1, 0).max(1)
        a, b, c = xy[:, 0], xy[:, 1], xy[:, 2]
        area = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
        side = 1
        while True:
            sel = np.nonzero((span > side // 2) & (span <= side) if side > 1 else span == 1)[0]
            if len(sel):
                d = np.arange(side)
                gx = lo[sel, 0, None, None] + d[None, None, :]
                gy = lo[sel, 1, None, None] + d[None, :, None]
                px, py = gx + 0.5, gy + 0.5

                def edge(p, q):
                    return (q[sel, 0, None, None] - p[sel, 0, None, None]) * (py - p[sel, 1, None, None]) - \
                        (q[sel, 1, None, None] - p[sel, 1, None, None]) * (px - p[sel, 0, None, None])

                e0, e1, e2 = edge(a, b), edge(b, c), edge(c, a)
                sign = np.sign(area[sel])[:, None, None]
                inside = (e0 * sign >= 0) & (e1 * sign >= 0) & (e2 * sign >= 0) & (sign != 0)
                inside &= (gx >= 0) & (gx < n) & (gy >= 0) & (gy < n)
                t, iy, ix = np.nonzero(inside)
                np.maximum.at(best, (lo[sel[t], 1] + iy) * n + lo[sel[t], 0] + ix, sel[t])
            if side >= span.max():
                break
            side *= 2
    img = np.empty((n * n, 3), np.float64)
    img[:] = np.asarray(background, float) / 255.0
    hit = best >= 0
    img[hit] = rgb[best[hit]]
    k = max(1, int(supersample))
    if outline is not None and outline.any() and hit.any():
        from scipy.ndimage import binary_erosion

        marked = np.zeros(n * n, bool)
        marked[hit] = outline[owner[best[hit]]]
        marked = marked.reshape(n, n)
        width = max(1, int(round(outline_width * k)))
        band = marked & ~binary_erosion(marked, np.ones((3, 3), bool), iterations=width, border_value=0)
        img[band.ravel()] = np.asarray(outline_rgb, float) / 255.0
    img = img.reshape(n, n, 3)
    if k > 1:
        img = img.reshape(size, k, size, k, 3).mean((1, 3))
    return np.clip(np.round(img * 255), 0, 255).astype(np.uint8)
