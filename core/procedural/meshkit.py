"""Small, fast helpers for generators that build part meshes as raw (vertices, faces) pairs."""
from __future__ import annotations

import numpy as np
import trimesh


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of (…, 3) arrays (np.cross is slow on small inputs)."""
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    c = np.empty(np.broadcast_shapes(a.shape, b.shape))
    c[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    c[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    c[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return c


def join(pieces) -> tuple[np.ndarray, np.ndarray]:
    """Concatenate (vertices (V, 3), faces (F, 3)) pairs — nested lists are flattened."""
    flat = []
    for x in pieces:
        if isinstance(x, list):
            flat.extend(x)
        else:
            flat.append(x)
    vs, fs, off = [], [], 0
    for v, f in flat:
        vs.append(v)
        fs.append(np.asarray(f) + off)
        off += len(v)
    return np.concatenate(vs), np.concatenate(fs)


def part(*pieces) -> trimesh.Trimesh:
    """One part mesh from one or more closed (vertices, faces) pieces (they may interpenetrate)."""
    v, f = join(pieces)
    return trimesh.Trimesh(vertices=v, faces=f, process=False)
