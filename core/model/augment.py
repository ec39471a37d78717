"""Training-time augmentation: a random whole-shape affine map per tree of a :class:`Batch`.

Each tree gets x ↦ S·x + t with S = diag(s), s drawn per axis from 1 ± ``scale`` and t per axis
from ± ``shift``. The map is applied consistently to every leaf box and every symmetry parameter
of the tree, and the results are put back into the canonical forms of :mod:`.params`:

* box: center ↦ S·c + t; each axis a_i ↦ S·a_i (its length scales by |S·a_i|), the frame is
  re-orthonormalised, sorted by decreasing length and sign-canonicalised (exact for boxes aligned
  with the coordinate axes, the usual case; a good approximation otherwise);
* reflection: the plane {d·x = c} maps to {(d/s)·y = c + (d/s)·t}, normalised;
* rotation: axis direction S·d normalised, axis point S·q + t moved to the point nearest the
  origin; a tree with a rotation group gets an isotropic scale so that the group stays exact;
* translation: step and whole offset both scale by S.

With ``turns``, each tree is then also turned about the up (y) axis by a random multiple of 90°
(:func:`turn_batch`), so that symmetry groups along one horizontal axis are also seen along the
other (the procedural shapes' rows of slats, candles and cushions all run along z). With ``tilt``
(a probability) a tree is first tilted by 90°, 180° or 270° about the front (x) axis, so that
mirror planes and rows also lie across the up axis (the procedural shapes have no horizontal
mirror plane and no vertical row).

Only the batch's arrays change; the index plan (the topology) is shared.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from .plan import BOX, SYM, Batch


def _canon(d: np.ndarray) -> np.ndarray:
    """Rows signed so that each row's largest-magnitude component is positive."""
    k = np.argmax(np.abs(d), axis=1)
    s = np.sign(d[np.arange(len(d)), k])
    s[s == 0] = 1.0
    return d * s[:, None]


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12)


def transform_boxes(p: np.ndarray, s: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Canonical 12-D box rows p (K, 12) under x ↦ s·x + t (s, t: (K, 3))."""
    c, lengths = p[:, 0:3], p[:, 3:6]
    a0, a1 = _unit(p[:, 6:9]), _unit(p[:, 9:12])
    axes = np.stack([a0, a1, np.cross(a0, a1)], axis=1) * s[:, None, :]  # (K, 3 axes, 3)
    f = np.linalg.norm(axes, axis=2)
    new_len = lengths * f
    order = np.argsort(-new_len, axis=1, kind="stable")
    rows = np.arange(len(p))[:, None]
    axes = axes[rows, order]
    new_len = new_len[rows, order]
    e0 = _unit(axes[:, 0])
    e1 = _unit(axes[:, 1] - np.sum(axes[:, 1] * e0, axis=1, keepdims=True) * e0)
    return np.concatenate([c * s + t, new_len, _canon(e0), _canon(e1)], axis=1).astype(p.dtype)


def transform_syms(p: np.ndarray, s: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Symmetry rows p (K, 8) (see :mod:`.params`) under x ↦ s·x + t."""
    out = p.copy()
    kind = p[:, 0]
    d, q = p[:, 1:4], p[:, 4:7]
    refl, rot, tr = kind > 0.5, kind < -0.5, np.abs(kind) <= 0.5
    if refl.any():
        dd, ss, tt = _unit(d[refl]), s[refl], t[refl]
        off = np.sum(q[refl] * dd, axis=1)
        n = dd / ss
        norm = np.linalg.norm(n, axis=1)
        c2 = (off + np.sum(n * tt, axis=1)) / norm
        d2 = _canon(n / norm[:, None])
        c2 = c2 * np.sign(np.sum(d2 * n, axis=1))  # the sign flip of canonicalisation moves to c
        out[refl, 1:4], out[refl, 4:7] = d2, c2[:, None] * d2
    if rot.any():
        d2 = _canon(_unit(d[rot] * s[rot]))
        pt = q[rot] * s[rot] + t[rot]
        out[rot, 1:4] = d2
        out[rot, 4:7] = pt - np.sum(pt * d2, axis=1, keepdims=True) * d2
    if tr.any():
        out[tr, 1:4], out[tr, 4:7] = d[tr] * s[tr], q[tr] * s[tr]
    return out.astype(p.dtype)


def node_trees(b: Batch) -> np.ndarray:
    """The tree of each node of a batch (nodes are stored tree after tree, each ending at its root)."""
    return np.searchsorted(b.roots, np.arange(len(b.types)))


def _quarter_rotations(k: np.ndarray, axis: int) -> np.ndarray:
    """Rotation matrices (K, 3, 3) about coordinate ``axis`` by k·90° (right-handed)."""
    i, j = (axis + 1) % 3, (axis + 2) % 3  # the plane turned: i → j by a quarter turn
    c = np.round(np.cos(k * np.pi / 2))
    sn = np.round(np.sin(k * np.pi / 2))
    r = np.zeros((len(k), 3, 3))
    r[:, axis, axis] = 1.0
    r[:, i, i], r[:, i, j], r[:, j, i], r[:, j, j] = c, -sn, sn, c
    return r


def quarter_turns(k: np.ndarray) -> np.ndarray:
    """Rotation matrices (K, 3, 3) about +y by k·90°."""
    return _quarter_rotations(k, 1)


def tilts(k: np.ndarray) -> np.ndarray:
    """Rotation matrices (K, 3, 3) about the front (+x) axis by k·90°: a quarter tilt maps up (y)
    onto the lateral axis (z) and back."""
    return _quarter_rotations(k, 0)


def turn_boxes(p: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Canonical box rows p (K, 12) rotated by r (K, 3, 3); lengths and their order stay."""
    rot = (lambda v: np.einsum("kij,kj->ki", r, v))
    return np.concatenate([rot(p[:, 0:3]), p[:, 3:6], _canon(rot(p[:, 6:9])), _canon(rot(p[:, 9:12]))],
                          axis=1).astype(p.dtype)


def turn_syms(p: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Symmetry rows p (K, 8) rotated by r (K, 3, 3): directions and points rotate (a plane's or
    axis' point nearest the origin stays nearest); unit directions of reflections and rotations
    are sign-canonicalised again, translation steps keep their sign."""
    out = p.copy()
    d = np.einsum("kij,kj->ki", r, p[:, 1:4])
    out[:, 4:7] = np.einsum("kij,kj->ki", r, p[:, 4:7])
    tr = np.abs(p[:, 0]) <= 0.5
    out[:, 1:4] = np.where(tr[:, None], d, _canon(d))
    return out.astype(p.dtype)


def turn_batch(b: Batch, rng: np.random.Generator, turns: bool = True, tilt: float = 0.0) -> Batch:
    """A copy of the batch with every tree turned about the up axis by its own random multiple of
    90° (``turns``) and, with probability ``tilt`` per tree, first tilted by 90°, 180° or 270°
    about the front axis (:func:`tilts`)."""
    r = quarter_turns(rng.integers(0, 4, size=b.n_trees) if turns else np.zeros(b.n_trees))
    if tilt > 0:
        k = rng.integers(1, 4, size=b.n_trees) * (rng.random(b.n_trees) < tilt)
        r = r @ tilts(k)
    tree = node_trees(b)
    boxes, syms = b.boxes.copy(), b.syms.copy()
    leaf, is_sym = b.types == BOX, b.types == SYM
    boxes[leaf] = turn_boxes(b.boxes[leaf].astype(np.float64), r[tree[leaf]])
    syms[is_sym] = turn_syms(b.syms[is_sym].astype(np.float64), r[tree[is_sym]])
    return replace(b, boxes=boxes.astype(np.float32), syms=syms.astype(np.float32))


def augment_batch(b: Batch, rng: np.random.Generator, scale: float, shift: float, turns: bool = False,
                  tilt: float = 0.0) -> Batch:
    """A copy of the batch with every tree moved by its own random x ↦ S·x + t and, with
    ``turns``, then turned by a random multiple of 90° about the up axis; ``tilt``: the
    probability that a tree is also tilted about the front axis (see :func:`turn_batch`)."""
    if turns or tilt > 0:
        b = augment_batch(b, rng, scale, shift)
        return turn_batch(b, rng, turns, tilt)
    if scale <= 0 and shift <= 0:
        return b
    s = rng.uniform(1.0 - scale, 1.0 + scale, size=(b.n_trees, 3))
    t = rng.uniform(-shift, shift, size=(b.n_trees, 3))
    tree = node_trees(b)
    is_sym = b.types == SYM
    has_rot = np.zeros(b.n_trees, bool)
    has_rot[tree[is_sym & (b.syms[:, 0] < -0.5)]] = True
    s[has_rot] = s[has_rot].mean(axis=1, keepdims=True)
    boxes, syms = b.boxes.copy(), b.syms.copy()
    leaf = b.types == BOX
    boxes[leaf] = transform_boxes(b.boxes[leaf].astype(np.float64), s[tree[leaf]], t[tree[leaf]])
    syms[is_sym] = transform_syms(b.syms[is_sym].astype(np.float64), s[tree[is_sym]], t[tree[is_sym]])
    return replace(b, boxes=boxes.astype(np.float32), syms=syms.astype(np.float32))
