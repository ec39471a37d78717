"""Watertight part meshes for the procedural shape families.

Every builder returns a closed, consistently wound ``trimesh.Trimesh`` in a local frame (the
docstring says where); :func:`place` moves it. Lengths are in the generator's own units — the
shape is normalised (centered, longest extent 1.4) after it is built.
"""
from __future__ import annotations

import numpy as np
import trimesh
from trimesh import creation

from ..symmetry import rotation_matrix


def _round_sections(n: int) -> int:
    """Round parts use a multiple of 4 sections: the bounding square of a regular 4k-gon is the
    same at every tied orientation, so congruent round parts always get congruent boxes."""
    return max(4, 4 * int(np.ceil(n / 4)))


def _mesh(v, f) -> trimesh.Trimesh:
    return trimesh.Trimesh(vertices=np.asarray(v, float), faces=np.asarray(f, np.int64), process=False)


def place(mesh: trimesh.Trimesh, rotation=None, translation=(0.0, 0.0, 0.0)) -> trimesh.Trimesh:
    """A copy of ``mesh`` under ``x ↦ R x + t``; R: (3, 3) rotation (det +1), t: (3,)."""
    r = np.eye(3) if rotation is None else np.asarray(rotation, float)
    v = mesh.vertices @ r.T + np.asarray(translation, float)
    return _mesh(v, mesh.faces.copy())


def mirrored(mesh: trimesh.Trimesh, normal, point=(0.0, 0.0, 0.0)) -> trimesh.Trimesh:
    """Mirror image across the plane (normal (3,), point (3,)); faces are re-wound outward."""
    n = np.asarray(normal, float)
    n = n / np.linalg.norm(n)
    p = np.asarray(point, float)
    v = mesh.vertices - 2.0 * np.outer((mesh.vertices - p) @ n, n)
    return _mesh(v, mesh.faces[:, ::-1].copy())


def rot(axis, angle: float) -> np.ndarray:
    """(3, 3) rotation by ``angle`` radians about ``axis`` (3,)."""
    a = np.asarray(axis, float)
    return rotation_matrix(a / np.linalg.norm(a), angle)


def align(direction, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """(3, 3) rotation taking +y to ``direction`` (3,) with the least turn."""
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    u = np.asarray(up, float)
    c = float(np.dot(u, d))
    axis = np.cross(u, d)
    s = np.linalg.norm(axis)
    if s < 1e-12:
        return np.eye(3) if c > 0 else rot([1.0, 0, 0], np.pi)
    return rotation_matrix(axis / s, np.arctan2(s, c))


def box(lengths) -> trimesh.Trimesh:
    """Axis-aligned box centered at the origin; lengths (3,)."""
    return creation.box(extents=np.asarray(lengths, float))


def rod(p0, p1, radius: float, sections: int = 12) -> trimesh.Trimesh:
    """A round bar from p0 (3,) to p1 (3,)."""
    return frustum_between(p0, p1, radius, radius, sections)


def frustum(r0: float, r1: float, height: float, sections: int = 12) -> trimesh.Trimesh:
    """Cone frustum along +y from y = 0 (radius r0) to y = height (radius r1)."""
    return revolve([(0.0, 0.0), (r0, 0.0), (r1, height), (0.0, height)], sections)


def frustum_between(p0, p1, r0: float, r1: float, sections: int = 12) -> trimesh.Trimesh:
    """A tapered round bar from p0 (radius r0) to p1 (radius r1)."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    d = p1 - p0
    h = float(np.linalg.norm(d))
    return place(frustum(r0, r1, h, sections), align(d), p0)


def revolve(profile, sections: int = 16) -> trimesh.Trimesh:
    """Solid of revolution about +y. profile: [(radius, y), …] from the axis back to the axis."""
    pts = np.asarray(profile, float)
    m = creation.revolve(pts, sections=_round_sections(sections))
    # trimesh revolves about +z; turn z → y
    return place(m, rot([1.0, 0, 0], -np.pi / 2))


def torus(major: float, minor: float, major_sections: int = 24, minor_sections: int = 8) -> trimesh.Trimesh:
    """Torus in the xy-plane (axis +z) centered at the origin (a tyre)."""
    return creation.torus(major_radius=major, minor_radius=minor, major_sections=_round_sections(major_sections),
                          minor_sections=_round_sections(minor_sections))


def cylinder_z(radius: float, length: float, sections: int = 16) -> trimesh.Trimesh:
    """Cylinder along +z centered at the origin (axles, hubs, wheels)."""
    return creation.cylinder(radius=radius, height=length, sections=_round_sections(sections))


def hull(points) -> trimesh.Trimesh:
    """Convex hull of points (N, 3)."""
    m = trimesh.convex.convex_hull(np.asarray(points, float))
    return _mesh(m.vertices, m.faces)


def rounded_box(lengths, radius: float, sections: int = 4) -> trimesh.Trimesh:
    """A cushion: box with rounded edges and corners (convex hull of corner spheres)."""
    lengths = np.asarray(lengths, float)
    r = min(radius, 0.49 * lengths.min())
    inner = np.maximum(lengths / 2 - r, 1e-6)
    sphere = creation.icosphere(subdivisions=1, radius=r).vertices
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * inner
    return hull((corners[:, None, :] + sphere[None]).reshape(-1, 3))


def sweep_rect(path, width: float, thickness: float, normal=(0.0, 0.0, 1.0)) -> trimesh.Trimesh:
    """A rectangular bar swept along a polyline path (N, 3), N ≥ 2, closed with end caps.

    ``width`` is measured along ``normal`` (projected off the path tangent), ``thickness``
    across; use it for curved backs, bent tubes, frames and booms.
    """
    path = np.asarray(path, float)
    n = len(path)
    tang = np.gradient(path, axis=0)
    tang /= np.linalg.norm(tang, axis=1, keepdims=True)
    w_dir = np.asarray(normal, float) - (tang @ np.asarray(normal, float))[:, None] * tang
    w_dir /= np.linalg.norm(w_dir, axis=1, keepdims=True)
    t_dir = np.cross(tang, w_dir)
    hw, ht = width / 2, thickness / 2
    offs = [(-hw, -ht), (hw, -ht), (hw, ht), (-hw, ht)]
    v = np.concatenate([path + a * w_dir + b * t_dir for a, b in offs], axis=0)
    v = v.reshape(4, n, 3).transpose(1, 0, 2).reshape(-1, 3)  # ring i: vertices 4i … 4i+3
    faces = []
    for i in range(n - 1):
        for k in range(4):
            a, b = 4 * i + k, 4 * i + (k + 1) % 4
            c, d = a + 4, b + 4
            faces += [[a, b, d], [a, d, c]]
    faces += [[0, 2, 1], [0, 3, 2]]
    e = 4 * (n - 1)
    faces += [[e, e + 1, e + 2], [e, e + 2, e + 3]]
    m = _mesh(v, faces)
    if m.volume < 0:
        m.invert()
    return m


def wing(root_chord: float, tip_chord: float, span: float, sweep: float, thickness: float,
         dihedral: float = 0.0, tip_thickness: float | None = None) -> trimesh.Trimesh:
    """A tapered, swept wing (or tail plane) from the root at z = 0 out to z = ``span``.

    Chord along −x from the leading edge at x = 0 (root); ``sweep`` moves the tip's leading edge
    back by that much; airfoil-like lens section; ``dihedral`` raises the tip by that much in y.
    """
    tip_t = thickness * tip_chord / max(root_chord, 1e-9) if tip_thickness is None else tip_thickness

    def section(chord, t, x0, y0, z):
        xs = np.linspace(0.0, 1.0, 7)
        half = 0.5 * t * np.sin(np.pi * np.clip(xs, 0.02, 0.98)) ** 0.8
        top = np.stack([x0 - xs * chord, y0 + half, np.full_like(xs, z)], 1)
        bot = np.stack([x0 - xs * chord, y0 - half, np.full_like(xs, z)], 1)
        return np.concatenate([top, bot])

    return hull(np.concatenate([section(root_chord, thickness, 0.0, 0.0, 0.0),
                                section(tip_chord, tip_t, -sweep, dihedral, span)]))


def combine(meshes) -> trimesh.Trimesh:
    """Several closed meshes as one part mesh (they may interpenetrate)."""
    meshes = list(meshes)
    v, f, off = [], [], 0
    for m in meshes:
        v.append(m.vertices)
        f.append(m.faces + off)
        off += len(m.vertices)
    return _mesh(np.concatenate(v), np.concatenate(f))
