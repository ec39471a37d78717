"""What the networks see of boxes and symmetries, and how decoded vectors become geometry.

Box: the GRASS 12-D vector (center, full lengths, first axis, second axis), canonical: axes by
decreasing length and signed (see :func:`box_to_param`).

Symmetry (8-D, GRASS's layout with a canonical, generator-independent content):
``[type, d, q, 1/k]`` with type 1 reflection / −1 rotation / 0 translation and

* reflection: d the unit plane normal, q the point of the plane nearest the origin, 1/k = ½;
* rotation: d the unit axis, q the point of the axis nearest the origin, 1/k;
* translation: d the step, q the whole offset (k − 1)·step, 1/k.

Unit directions are signed so that their largest component is positive. Decoding is total: any
finite vector gives a valid box or symmetry (lengths made non-negative, degenerate axes replaced,
k clamped to 2 … MAX_DECODED_FOLD), so free decoding never fails on odd codes.
"""
from __future__ import annotations

import numpy as np

from ..box import OrientedBox, orthonormal_frame
from ..errors import GeometryError
from ..symmetry import Symmetry, SymmetryKind

MAX_DECODED_FOLD = 12
_CODES = np.array([1.0, -1.0, 0.0])
_KINDS = (SymmetryKind.REFLECTION, SymmetryKind.ROTATION, SymmetryKind.TRANSLATION)


def _canonical_sign(d: np.ndarray) -> np.ndarray:
    return d if d[np.argmax(np.abs(d))] >= 0 else -d


def symmetry_to_param(s: Symmetry) -> np.ndarray:
    out = np.zeros(8)
    out[0] = s.kind.code
    out[7] = 1.0 / s.fold
    if s.kind is SymmetryKind.TRANSLATION:
        out[1:4] = s.direction
        out[4:7] = (s.fold - 1) * s.direction
    elif s.kind is SymmetryKind.REFLECTION:
        d = _canonical_sign(s.direction)
        out[1:4] = d
        out[4:7] = (s.point @ d) * d  # the plane's point nearest the origin
    else:
        d = _canonical_sign(s.direction)
        out[1:4] = d
        out[4:7] = s.point - (s.point @ d) * d  # the axis' point nearest the origin
    return out


def decoded_folds(p) -> np.ndarray:
    """(M,) the number of members of each group decoded from ``p`` (M, 8), as
    :func:`param_to_symmetry` reads it (2 for a reflection; 2 for parameters that are not finite,
    which it refuses anyway)."""
    p = np.asarray(p, dtype=float).reshape(-1, 8)
    inv_k = p[:, 7]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        k = np.where(inv_k > 1.0 / (MAX_DECODED_FOLD + 0.5),
                     np.clip(np.round(1.0 / np.where(inv_k > 0, inv_k, 1.0)), 2, MAX_DECODED_FOLD), MAX_DECODED_FOLD)
    kind = np.argmin(np.abs(_CODES[None, :] - p[:, :1]), axis=1)
    reflection = np.array([_KINDS[j] is SymmetryKind.REFLECTION for j in range(len(_KINDS))])[kind]
    k = np.where(reflection | ~np.isfinite(p).all(1), 2, k)
    return k.astype(np.int64)


def decoded_fold(p) -> int:
    """:func:`decoded_folds` of one parameter vector (8,)."""
    return int(decoded_folds(p)[0])


def param_to_symmetry(p) -> Symmetry:
    p = np.asarray(p, dtype=float)
    if p.shape != (8,) or not np.all(np.isfinite(p)):
        raise GeometryError("symmetry parameters must be 8 finite numbers")
    kind = _KINDS[int(np.argmin(np.abs(_CODES - p[0])))]
    k = decoded_fold(p)
    d = p[1:4]
    if kind is SymmetryKind.TRANSLATION:
        step = d if np.linalg.norm(d) > 1e-6 else p[4:7] / max(k - 1, 1)
        if np.linalg.norm(step) < 1e-6:
            step = np.array([0.0, 0.0, 1e-3])
        return Symmetry.translation(step, k)
    if np.linalg.norm(d) < 1e-6:
        d = np.array([0.0, 0.0, 1.0])
    if kind is SymmetryKind.REFLECTION:
        return Symmetry.reflection(d, p[4:7])
    return Symmetry.rotation(d, p[4:7], k)


def box_to_param(b: OrientedBox) -> np.ndarray:
    """The box's 12-D vector in canonical form: axes by decreasing length, each of the two
    stored axes signed so that its largest component is positive. The same solid always gets
    the same vector, whatever axis order and signs its source used."""
    order = np.argsort(-b.lengths, kind="stable")
    a0 = _canonical_sign(b.axes[order[0]])
    a1 = _canonical_sign(b.axes[order[1]])
    return np.concatenate([b.center, b.lengths[order], a0, a1])


def param_to_box(v) -> OrientedBox:
    v = np.asarray(v, dtype=float)
    if v.shape != (12,) or not np.all(np.isfinite(v)):
        raise GeometryError("box parameters must be 12 finite numbers")
    try:
        axes = orthonormal_frame(v[6:9], v[9:12])
    except GeometryError:
        try:
            axes = orthonormal_frame(v[6:9], [0.0, 1.0, 0.0] if abs(v[7]) < 0.9 * np.linalg.norm(v[6:9]) else [1.0, 0, 0])
        except GeometryError:
            axes = np.eye(3)
    return OrientedBox(v[0:3], np.abs(v[3:6]), axes)
