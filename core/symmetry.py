"""Symmetry groups: reflection, k-fold rotation, k-fold translation, and the GRASS 8-D vector.

GRASS 8-D symmetry vector ``p``
-------------------------------
``p[0]`` is the type, read with a tolerance of 0.15:

* ``1``  reflection: ``p[1:4]`` the mirror plane's normal, ``p[4:7]`` a point on the plane,
  ``p[7] = 0``; two members (the generator and its mirror image).
* ``-1`` rotation: ``p[1:4]`` the axis direction, ``p[4:7]`` a point on the axis,
  ``p[7] = 1/k``; k members, the generator rotated by ``2π j / k`` for ``j = 0 … k−1``
  (right-handed about the axis).
* ``0``  translation: ``p[1:4]`` the step between consecutive members, ``p[4:7]`` the center of
  the *last* member, ``p[7] = 0``; members ``j = 0 … k−1`` are the generator moved by ``j·step``.
  The vector does not hold k: it is ``round(|last − first| / |step|) + 1`` where ``first`` is the
  center of the generator (:func:`generator_center`), which is why decoding a translation needs
  the generator.

Member ``j`` of a group is the rigid map ``x ↦ R_j x + t_j`` of :meth:`Symmetry.transforms`;
member 0 is always the identity (the generator itself).
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np

from .box import OrientedBox
from .errors import GeometryError

TYPE_TOLERANCE = 0.15
#: Largest group order accepted anywhere (files, decoders); guards against runaway expansion.
MAX_FOLD = 64


class SymmetryKind(str, Enum):
    REFLECTION = "reflection"
    ROTATION = "rotation"
    TRANSLATION = "translation"

    @property
    def code(self) -> int:
        """The value of entry 0 of the GRASS 8-D vector."""
        return {"reflection": 1, "rotation": -1, "translation": 0}[self.value]


def kind_from_code(t: float) -> SymmetryKind:
    """Entry 0 of an 8-D vector → kind (tolerance 0.15); raises GeometryError otherwise."""
    t = float(t)
    if not np.isfinite(t):
        raise GeometryError(f"symmetry type is not finite ({t})")
    for kind in SymmetryKind:
        if abs(t - kind.code) < TYPE_TOLERANCE:
            return kind
    raise GeometryError(f"unknown symmetry type {t:g} (expected 1 reflection, -1 rotation, 0 translation)")


def rotation_matrix(axis, angle: float) -> np.ndarray:
    """(3, 3) right-handed rotation by ``angle`` (radians) about the unit ``axis`` (3,)."""
    x, y, z = np.asarray(axis, dtype=float)
    c, s = np.cos(angle), np.sin(angle)
    k = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    return np.eye(3) * c + s * k + (1 - c) * np.outer([x, y, z], [x, y, z])


def reflection_matrix(normal) -> np.ndarray:
    """(3, 3) Householder reflection across the plane through the origin with unit ``normal``."""
    n = np.asarray(normal, dtype=float)
    return np.eye(3) - 2.0 * np.outer(n, n)


def generator_center(boxes) -> np.ndarray:
    """The center used for a group's generator: the first box's center for one box, else the
    center of the axis-aligned bounds of all the generator's box corners. (3,)"""
    boxes = list(boxes)
    if not boxes:
        raise GeometryError("a symmetry generator needs at least one box")
    if len(boxes) == 1:
        return boxes[0].center.copy()
    pts = np.concatenate([b.corners() for b in boxes])
    return 0.5 * (pts.min(axis=0) + pts.max(axis=0))


@dataclass(frozen=True, eq=False)
class Symmetry:
    """A symmetry group acting on a generator.

    kind: the type; direction: (3,) unit normal (reflection) or unit axis (rotation), or the step
    vector (translation, any non-zero length); point: (3,) a point on the plane or axis (unused
    for translation, kept as zeros); fold: number of members including the generator
    (2 for a reflection, k ≥ 2 otherwise).
    """

    kind: SymmetryKind
    direction: np.ndarray
    point: np.ndarray
    fold: int

    def __post_init__(self):
        kind = SymmetryKind(self.kind)
        d = np.asarray(self.direction, dtype=float)
        p = np.asarray(self.point, dtype=float)
        if d.shape != (3,) or p.shape != (3,):
            raise GeometryError("symmetry direction and point must have shape (3,)")
        if not (np.all(np.isfinite(d)) and np.all(np.isfinite(p))):
            raise GeometryError(f"symmetry parameters are not finite: {d.tolist()}, {p.tolist()}")
        fold = int(self.fold)
        if fold != self.fold or fold < 2:
            raise GeometryError(f"a symmetry group needs k ≥ 2 members, got {self.fold}")
        if fold > MAX_FOLD:
            raise GeometryError(f"symmetry order {fold} exceeds the limit of {MAX_FOLD}")
        norm = np.linalg.norm(d)
        if kind is SymmetryKind.REFLECTION and fold != 2:
            raise GeometryError("a reflection has exactly 2 members")
        if kind is SymmetryKind.TRANSLATION:
            if norm < 1e-9:
                raise GeometryError("translation step is zero")
        elif abs(norm - 1.0) > 1e-6:
            raise GeometryError(f"{kind.value} {'normal' if kind is SymmetryKind.REFLECTION else 'axis'} "
                                f"must be a unit vector, has length {norm:g}")
        for name, v in (("direction", d), ("point", p)):
            v = v.copy()
            v.setflags(write=False)
            object.__setattr__(self, name, v)
        object.__setattr__(self, "kind", kind)
        object.__setattr__(self, "fold", fold)

    # --- constructors ----------------------------------------------------------------------
    @classmethod
    def reflection(cls, normal, point) -> "Symmetry":
        return cls(SymmetryKind.REFLECTION, _unit(normal, "mirror normal"), point, 2)

    @classmethod
    def rotation(cls, axis, point, fold: int) -> "Symmetry":
        return cls(SymmetryKind.ROTATION, _unit(axis, "rotation axis"), point, fold)

    @classmethod
    def translation(cls, step, fold: int) -> "Symmetry":
        return cls(SymmetryKind.TRANSLATION, step, np.zeros(3), fold)

    @classmethod
    def from_vector(cls, v, generator_center=None) -> "Symmetry":
        """From a GRASS 8-D vector (8,). ``generator_center`` (3,) is required for translations."""
        v = np.asarray(v, dtype=float)
        if v.shape != (8,):
            raise GeometryError(f"symmetry vector must have shape (8,), got {v.shape}")
        if not np.all(np.isfinite(v)):
            raise GeometryError(f"symmetry vector has non-finite values: {v.tolist()}")
        kind = kind_from_code(v[0])
        if kind is SymmetryKind.REFLECTION:
            return cls.reflection(v[1:4], v[4:7])
        if kind is SymmetryKind.ROTATION:
            inv_k = v[7]
            if not inv_k > 0:
                raise GeometryError(f"rotation entry 7 must be 1/k > 0, got {inv_k:g}")
            if inv_k < 1.0 / (MAX_FOLD + 0.5):  # (1 / inv_k could overflow: 1 / 5e-324)
                raise GeometryError(f"rotation entry 7 = {inv_k:g} gives an order beyond the limit of {MAX_FOLD}")
            k = int(round(1.0 / inv_k))
            if k < 2:
                raise GeometryError(f"rotation entry 7 = {inv_k:g} gives k = {k}; need k ≥ 2")
            return cls.rotation(v[1:4], v[4:7], k)
        if generator_center is None:
            raise GeometryError("decoding a translation needs the generator's center")
        step = v[1:4]
        n = float(np.hypot(np.hypot(step[0], step[1]), step[2]))  # (hypot: no overflow for huge values)
        if n < 1e-9:
            raise GeometryError("translation step is zero")
        offset = v[4:7] - np.asarray(generator_center, dtype=float)
        span = float(np.hypot(np.hypot(offset[0], offset[1]), offset[2]))
        if not span <= MAX_FOLD * n:
            raise GeometryError(f"translation with step length {n:.4g} and last member {span:.4g} from the "
                                f"generator has more than {MAX_FOLD} members")
        copies = int(round(span / n))
        if copies < 1:
            raise GeometryError(
                f"translation with step length {n:.4g} and last member {span:.4g} from the "
                "generator has no copies (k < 2)"
            )
        return cls.translation(step, copies + 1)

    def to_vector(self, generator_center=None) -> np.ndarray:
        """The GRASS 8-D vector (8,); translations need ``generator_center`` (3,)."""
        out = np.zeros(8)
        out[0] = self.kind.code
        out[1:4] = self.direction
        if self.kind is SymmetryKind.REFLECTION:
            out[4:7] = self.point
        elif self.kind is SymmetryKind.ROTATION:
            out[4:7] = self.point
            out[7] = 1.0 / self.fold
        else:
            if generator_center is None:
                raise GeometryError("encoding a translation needs the generator's center")
            out[4:7] = np.asarray(generator_center, dtype=float) + (self.fold - 1) * self.direction
        return out

    # --- group action ----------------------------------------------------------------------
    def transforms(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The ``fold`` maps ``(R_j (3, 3), t_j (3,))``, member j: ``x ↦ R_j x + t_j``; j = 0 is identity."""
        out = [(np.eye(3), np.zeros(3))]
        for j in range(1, self.fold):
            if self.kind is SymmetryKind.REFLECTION:
                r = reflection_matrix(self.direction)
                out.append((r, self.point - r @ self.point))
            elif self.kind is SymmetryKind.ROTATION:
                r = rotation_matrix(self.direction, 2.0 * np.pi * j / self.fold)
                out.append((r, self.point - r @ self.point))
            else:
                out.append((np.eye(3), j * self.direction))
        return out

    def step_transform(self) -> tuple[np.ndarray, np.ndarray]:
        """The generating map of the group (member 1): applying it j times gives member j
        (for translations: until the last member)."""
        return self.transforms()[1]

    def member_boxes(self, generator: OrientedBox) -> list[OrientedBox]:
        """The ``fold`` boxes of the group generated by ``generator`` (member 0 first)."""
        return [generator.transformed(r, t) for r, t in self.transforms()]

    def mapped(self, step, direction, point) -> "Symmetry":
        """The same group carried along with the shape by a map: ``step`` maps a translation's
        step vector, ``direction`` a reflection's normal or a rotation's axis, ``point`` their
        point (functions of a (3,) vector); the fold is kept."""
        if self.kind is SymmetryKind.TRANSLATION:
            return Symmetry.translation(step(self.direction), self.fold)
        if self.kind is SymmetryKind.REFLECTION:
            return Symmetry.reflection(direction(self.direction), point(self.point))
        return Symmetry.rotation(direction(self.direction), point(self.point), self.fold)

    def allclose(self, other: "Symmetry", atol: float = 1e-9) -> bool:
        if self.kind is not other.kind or self.fold != other.fold:
            return False
        if not np.allclose(self.direction, other.direction, rtol=0, atol=atol):
            return False
        if self.kind is SymmetryKind.TRANSLATION:
            return True
        return bool(np.allclose(self.point, other.point, rtol=0, atol=atol))

    def __repr__(self) -> str:
        d = np.array2string(self.direction, precision=3)
        return f"Symmetry({self.kind.value}, k={self.fold}, direction={d})"


def _unit(v, what: str) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise GeometryError(f"{what} must be a finite 3-vector")
    n = np.linalg.norm(v)
    if n < 1e-9:
        raise GeometryError(f"{what} is zero")
    return v / n
