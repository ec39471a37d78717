"""Oriented boxes: the one written-down box convention of the project.

GRASS 12-D box vector
---------------------
``[cx, cy, cz, l0, l1, l2, a0x, a0y, a0z, a1x, a1y, a1z]``: the center, the *full* edge lengths
along the three box axes, the first axis and the second axis. The third axis is
``a2 = a0 × a1``, so the frame ``(a0, a1, a2)`` is right-handed.

Corner order
------------
Corner ``i`` (0…7) takes, along axis ``k``, the sign ``s_k = +1`` if bit ``k`` of ``i`` is set
and ``-1`` otherwise::

    corner_i = center + Σ_k  s_k(i) · ½ l_k · a_k

               2 ─────────── 3         a1
              ╱│            ╱│         │
             6 ─────────── 7 │         o──── a0
             │ │           │ │        ╱
             │ 0 ──────────│ 1      a2  (towards the viewer)
             │╱            │╱
             4 ─────────── 5

    0 = (−,−,−)  1 = (+,−,−)  2 = (−,+,−)  3 = (+,+,−)
    4 = (−,−,+)  5 = (+,−,+)  6 = (−,+,+)  7 = (+,+,+)      (signs along a0, a1, a2)

Faces of :meth:`OrientedBox.mesh` are wound counter-clockwise seen from outside.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import GeometryError

#: Corner sign table, shape (8, 3): ``CORNER_SIGNS[i, k]`` is the sign of corner i along axis k.
CORNER_SIGNS = np.array([[1 if (i >> k) & 1 else -1 for k in range(3)] for i in range(8)], dtype=float)

#: Triangles of the box mesh over the corner order above, outward facing, shape (12, 3).
BOX_FACES = np.array(
    [
        [0, 2, 3], [0, 3, 1],  # −a2 face
        [4, 5, 7], [4, 7, 6],  # +a2 face
        [0, 1, 5], [0, 5, 4],  # −a1 face
        [2, 6, 7], [2, 7, 3],  # +a1 face
        [0, 4, 6], [0, 6, 2],  # −a0 face
        [1, 3, 7], [1, 7, 5],  # +a0 face
    ],
    dtype=np.int64,
)

#: The six faces as quads (corner indices, outward), for drawing box outlines.
BOX_QUADS = np.array([[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]],
                     dtype=np.int64)

_AXIS_EPS = 1e-9


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of two (3,) vectors (np.cross has a large per-call overhead)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _as_vec(x, n: int, what: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape != (n,):
        raise GeometryError(f"{what} must have shape ({n},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise GeometryError(f"{what} has non-finite values: {a.tolist()}")
    return a


def _directions(a: np.ndarray) -> np.ndarray:
    """Axis vectors ((3,) or (N, 3)) scaled down where they are so large that their squares would
    overflow: only their directions matter (axes of 1e308 are directions too)."""
    m = np.abs(a).max(-1, keepdims=True)
    return np.where(m > 1e150, a / np.maximum(m, 1e-300), a)


def orthonormal_frame(a0, a1) -> np.ndarray:
    """Gram–Schmidt frame from two axis directions.

    a0, a1: (3,) — need not be unit or exactly orthogonal, but must be non-zero and not parallel.
    Returns (3, 3) rows ``a0, a1, a0 × a1``, orthonormal and right-handed.
    """
    a0 = _directions(_as_vec(a0, 3, "first axis"))
    a1 = _directions(_as_vec(a1, 3, "second axis"))
    n0 = np.linalg.norm(a0)
    if n0 < _AXIS_EPS:
        raise GeometryError("first box axis is zero")
    e0 = a0 / n0
    a1 = a1 - np.dot(a1, e0) * e0
    n1 = np.linalg.norm(a1)
    if n1 < 1e-6 * max(1.0, np.linalg.norm(a1)) or n1 < _AXIS_EPS:
        raise GeometryError("second box axis is zero or parallel to the first")
    e1 = a1 / n1
    return np.stack([e0, e1, _cross(e0, e1)])


@dataclass(frozen=True, eq=False)
class OrientedBox:
    """A solid oriented box.

    center: (3,); lengths: (3,) full edge lengths, ≥ 0; axes: (3, 3) orthonormal rows, right-handed.
    Use :meth:`from_vector` / :meth:`to_vector` for the GRASS 12-D vector.
    """

    center: np.ndarray
    lengths: np.ndarray
    axes: np.ndarray

    def __post_init__(self):
        c = _as_vec(self.center, 3, "box center")
        lengths = _as_vec(self.lengths, 3, "box lengths")
        if np.any(lengths < 0):
            raise GeometryError(f"box lengths must be ≥ 0, got {lengths.tolist()}")
        axes = np.asarray(self.axes, dtype=float)
        if axes.shape != (3, 3) or not np.all(np.isfinite(axes)):
            raise GeometryError(f"box axes must be a finite (3, 3) array, got shape {axes.shape}")
        if np.abs(axes @ axes.T - np.eye(3)).max() > 1e-6 or _cross(axes[0], axes[1]) @ axes[2] < 0:
            raise GeometryError("box axes must be orthonormal and right-handed (use orthonormal_frame)")
        for name, v in (("center", c), ("lengths", lengths), ("axes", axes)):
            v = v.copy()
            v.setflags(write=False)
            object.__setattr__(self, name, v)

    # --- the 12-D vector -------------------------------------------------------------------
    @classmethod
    def from_vector(cls, v) -> "OrientedBox":
        """Box from a GRASS 12-D vector (12,); the two axes are orthonormalised."""
        v = _as_vec(v, 12, "box vector")
        return cls(v[0:3], v[3:6], orthonormal_frame(v[6:9], v[9:12]))

    def to_vector(self) -> np.ndarray:
        """The GRASS 12-D vector (12,)."""
        return np.concatenate([self.center, self.lengths, self.axes[0], self.axes[1]])

    @classmethod
    def axis_aligned(cls, center, lengths) -> "OrientedBox":
        return cls(center, lengths, np.eye(3))

    # --- geometry --------------------------------------------------------------------------
    @property
    def half_lengths(self) -> np.ndarray:
        return 0.5 * self.lengths

    @property
    def volume(self) -> float:
        return float(np.prod(self.lengths))

    @property
    def surface_area(self) -> float:
        a, b, c = self.lengths
        return float(2.0 * (a * b + b * c + a * c))

    def corners(self) -> np.ndarray:
        """(8, 3) corners in the order documented at the top of this module."""
        return self.center + (CORNER_SIGNS * self.half_lengths) @ self.axes

    def to_local(self, points) -> np.ndarray:
        """points: (N, 3) world → (N, 3) coordinates along (a0, a1, a2) about the center."""
        return (np.asarray(points, dtype=float) - self.center) @ self.axes.T

    def contains(self, points, tol: float = 1e-9) -> np.ndarray:
        """points: (N, 3) → (N,) bool, inside the solid box (with tolerance)."""
        return np.all(np.abs(self.to_local(points)) <= self.half_lengths + tol, axis=1)

    def transformed(self, rotation, translation) -> "OrientedBox":
        """Image under ``x ↦ R x + t``; R: (3, 3) orthogonal (det ±1, reflections allowed), t: (3,).

        A reflection maps the right-handed frame to a left-handed one; the box is re-expressed
        with ``a2 = a0' × a1'``, which describes the same solid (a box is symmetric under the
        sign of an axis), so the corner *set* is preserved exactly.
        """
        r = np.asarray(rotation, dtype=float)
        t = _as_vec(translation, 3, "translation")
        if r.shape != (3, 3) or not np.allclose(r @ r.T, np.eye(3), atol=1e-6):
            raise GeometryError("transform must be an orthogonal (3, 3) matrix")
        a0 = r @ self.axes[0]
        a1 = r @ self.axes[1]
        return OrientedBox(r @ self.center + t, self.lengths, orthonormal_frame(a0, a1))

    @classmethod
    def _checked(cls, center: np.ndarray, lengths: np.ndarray, axes: np.ndarray) -> "OrientedBox":
        """A box from parts already checked and made read-only (see :func:`transformed_boxes`)."""
        box = object.__new__(cls)
        object.__setattr__(box, "center", center)
        object.__setattr__(box, "lengths", lengths)
        object.__setattr__(box, "axes", axes)
        return box

    def mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """Triangle mesh: vertices (8, 3) = :meth:`corners`, faces (12, 3) = :data:`BOX_FACES`."""
        return self.corners(), BOX_FACES.copy()

    def to_trimesh(self):
        import trimesh

        v, f = self.mesh()
        return trimesh.Trimesh(vertices=v, faces=f, process=False)

    def sample_surface(self, n: int, rng: np.random.Generator | int | None = None) -> np.ndarray:
        """(n, 3) points uniformly distributed (by area) on the box surface."""
        rng = np.random.default_rng(rng)
        n = int(n)
        if n < 0:
            raise GeometryError("number of samples must be ≥ 0")
        l0, l1, l2 = self.lengths
        areas = np.array([l1 * l2, l1 * l2, l0 * l2, l0 * l2, l0 * l1, l0 * l1])
        total = areas.sum()
        if total <= 0:  # a point-like box: every sample is its center
            return np.repeat(self.center[None, :], n, axis=0)
        face = rng.choice(6, size=n, p=areas / total)
        u = rng.uniform(-1.0, 1.0, size=(n, 3))
        axis = face // 2  # the axis the face is normal to
        u[np.arange(n), axis] = np.where(face % 2 == 0, -1.0, 1.0)
        return self.center + (u * self.half_lengths) @ self.axes

    def same_geometry(self, other: "OrientedBox", atol: float = 1e-6) -> bool:
        """True if both boxes occupy the same solid (same corner sets), whatever their axis order."""
        a = self.corners()
        b = other.corners()
        d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
        return bool(np.all(d.min(axis=1) <= atol) and np.all(d.min(axis=0) <= atol))

    def allclose(self, other: "OrientedBox", atol: float = 1e-9) -> bool:
        """True if the two 12-D vectors agree within ``atol``."""
        return bool(np.allclose(self.to_vector(), other.to_vector(), rtol=0.0, atol=atol))

    def __repr__(self) -> str:
        c = np.array2string(self.center, precision=3)
        s = np.array2string(self.lengths, precision=3)
        return f"OrientedBox(center={c}, lengths={s})"


def box_distance(a: OrientedBox, b: OrientedBox) -> float:
    """Euclidean distance between the two *solid* boxes (0 when they touch or overlap).

    Solves the convex problem min ‖x − y‖ over x ∈ a, y ∈ b as a bounded linear least-squares
    problem in the boxes' local coordinates (scipy's ``lsq_linear``).
    """
    ma = a.axes.T * a.half_lengths  # (3, 3): columns are half-extent vectors
    mb = b.axes.T * b.half_lengths
    m = np.hstack([ma, -mb])  # x − y = (ca − cb) + m @ [u; v], u, v ∈ [−1, 1]^3
    rhs = b.center - a.center
    from scipy.optimize import lsq_linear

    res = lsq_linear(m, rhs, bounds=(-1.0, 1.0), method="bvls")
    d = m @ res.x - rhs
    return float(np.linalg.norm(d))


def boxes_from_array(arr) -> list[OrientedBox]:
    """(N, 12) array → list of boxes, as :meth:`OrientedBox.from_vector` row by row, but
    validated and orthonormalised in one vectorised pass (data sets hold thousands)."""
    a = np.asarray(arr, dtype=float)
    if a.ndim != 2 or a.shape[1] != 12:
        raise GeometryError(f"box array must have shape (N, 12), got {a.shape}")
    if len(a) == 0:
        return []

    def fail(mask, what):
        i = int(np.nonzero(mask)[0][0])
        raise GeometryError(f"box {i}: {what}: {a[i].tolist()}")

    if not np.isfinite(a).all():
        fail(~np.isfinite(a).all(1), "box vector has non-finite values")
    if (a[:, 3:6] < 0).any():
        fail((a[:, 3:6] < 0).any(1), "box lengths must be ≥ 0")
    a0, a1 = _directions(a[:, 6:9]), _directions(a[:, 9:12])
    n0 = np.linalg.norm(a0, axis=1)
    if (n0 < _AXIS_EPS).any():
        fail(n0 < _AXIS_EPS, "first box axis is zero")
    e0 = a0 / n0[:, None]
    r1 = a1 - np.einsum("ij,ij->i", a1, e0)[:, None] * e0
    n1 = np.linalg.norm(r1, axis=1)
    bad = (n1 < 1e-6 * np.maximum(1.0, n1)) | (n1 < _AXIS_EPS)
    if bad.any():
        fail(bad, "second box axis is zero or parallel to the first")
    e1 = r1 / n1[:, None]
    axes = np.stack([e0, e1, np.cross(e0, e1)], axis=1)  # (N, 3, 3)
    out = []
    new = object.__new__
    for i in range(len(a)):  # already validated: set the frozen fields directly
        b = new(OrientedBox)
        for name, v in (("center", a[i, 0:3].copy()), ("lengths", a[i, 3:6].copy()), ("axes", axes[i].copy())):
            v.setflags(write=False)
            object.__setattr__(b, name, v)
        out.append(b)
    return out


def box_corners(boxes: list[OrientedBox]) -> np.ndarray:
    """(E, 8, 3): :meth:`OrientedBox.corners` of every box, computed at once."""
    if not len(boxes):
        return np.zeros((0, 8, 3))
    c = np.array([b.center for b in boxes])
    h = 0.5 * np.array([b.lengths for b in boxes])
    a = np.array([b.axes for b in boxes])
    return c[:, None, :] + np.einsum("eki,eij->ekj", CORNER_SIGNS[None] * h[:, None, :], a)


def boxes_to_array(boxes) -> np.ndarray:
    """Sequence of boxes → (N, 12) array."""
    return np.array([b.to_vector() for b in boxes], dtype=float).reshape(-1, 12)


def transformed_boxes(boxes: list[OrientedBox], transforms) -> list[OrientedBox]:
    """``[b.transformed(r, t) for r, t in transforms for b in boxes]`` computed for all of them at
    once (the same boxes up to rounding: each image's frame is re-orthonormalised the same way),
    for expanding symmetry groups of many boxes. ``transforms``: (R (3, 3) orthogonal, t (3,)) pairs."""
    if not boxes or not len(transforms):
        return []
    r = [np.asarray(m, dtype=float) for m, _ in transforms]
    t = np.array([_as_vec(v, 3, "translation") for _, v in transforms])
    if any(m.shape != (3, 3) for m in r):
        raise GeometryError("transform must be an orthogonal (3, 3) matrix")
    r = np.array(r)
    if not np.allclose(r @ r.transpose(0, 2, 1), np.eye(3), atol=1e-6):
        raise GeometryError("transform must be an orthogonal (3, 3) matrix")
    axes = np.array([b.axes for b in boxes])  # (n, 3, 3)
    centers = np.einsum("jab,nb->jna", r, np.array([b.center for b in boxes])) + t[:, None]  # (J, n, 3)
    a0 = np.einsum("jab,nb->jna", r, axes[:, 0])
    a1 = np.einsum("jab,nb->jna", r, axes[:, 1])
    e0 = a0 / np.linalg.norm(a0, axis=2, keepdims=True)  # (unit rows of a valid box: never zero)
    a1 = a1 - np.sum(a1 * e0, axis=2, keepdims=True) * e0
    e1 = a1 / np.linalg.norm(a1, axis=2, keepdims=True)
    frames = np.stack([e0, e1, np.cross(e0, e1)], axis=2)  # (J, n, 3, 3)
    if not (np.isfinite(centers).all() and np.isfinite(frames).all()):
        raise GeometryError("a transformed box has non-finite values (coordinates beyond the float range)")
    centers.setflags(write=False)
    frames.setflags(write=False)
    return [OrientedBox._checked(centers[j, i], b.lengths, frames[j, i])
            for j in range(len(r)) for i, b in enumerate(boxes)]
