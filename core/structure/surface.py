"""Dense surface samples of part meshes and distances between them."""
from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from ..errors import GeometryError

#: Target spacing of surface samples (normalised shapes have extent 1.4).
DEFAULT_SPACING = 0.008
MAX_SAMPLES = 6000


def surface_samples(mesh: trimesh.Trimesh, spacing: float = DEFAULT_SPACING, seed: int = 0) -> np.ndarray:
    """(N, 3) points on the mesh surface: its vertices plus area-weighted samples about
    ``spacing`` apart (at most MAX_SAMPLES). Deterministic for a seed."""
    v = np.asarray(mesh.vertices, float)
    f = np.asarray(mesh.faces, np.int64)
    if len(v) == 0 or len(f) == 0:
        raise GeometryError("empty mesh: a part needs vertices and faces")
    if not np.all(np.isfinite(v)):
        raise GeometryError("mesh has non-finite vertices")
    tri = v[f]
    areas = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    total = float(areas.sum())
    n = int(min(MAX_SAMPLES, np.ceil(total / spacing**2)))
    if total <= 0 or n <= 0:
        return v.copy()
    rng = np.random.default_rng(seed)
    face = rng.choice(len(f), size=n, p=areas / total)
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    a, b, c = tri[face, 0], tri[face, 1], tri[face, 2]
    pts = (1 - s)[:, None] * a + (s * (1 - r2))[:, None] * b + (s * r2)[:, None] * c
    return np.concatenate([v, pts])


class SampledParts:
    """Surface samples and KD-trees for a list of part meshes, built once per shape."""

    def __init__(self, meshes, spacing: float = DEFAULT_SPACING):
        self.points = [surface_samples(m, spacing, seed=i) for i, m in enumerate(meshes)]
        self.trees = [cKDTree(p) for p in self.points]
        self.lo = np.array([p.min(axis=0) for p in self.points])
        self.hi = np.array([p.max(axis=0) for p in self.points])

    def __len__(self) -> int:
        return len(self.points)

    def distance(self, i: int, j: int, upper: float = np.inf) -> float:
        """Approximate surface distance between parts i and j (exact up to the sampling); only
        distances below ``upper`` are exact, larger ones come back as ``inf``."""
        a, b = (i, j) if len(self.points[i]) <= len(self.points[j]) else (j, i)
        pts = self.points[a]
        if np.isfinite(upper):  # only points near b's bounds can be within ``upper`` of b
            inside = np.all((pts >= self.lo[b] - upper) & (pts <= self.hi[b] + upper), axis=1)
            pts = pts[inside]
            if len(pts) == 0:
                return float("inf")
        d, _ = self.trees[b].query(pts, k=1, distance_upper_bound=upper)
        return float(d.min())

    def candidate_pairs(self, margin: float) -> list[tuple[int, int]]:
        """Pairs whose sample bounds come within ``margin``."""
        lo, hi = self.lo - margin / 2, self.hi + margin / 2
        overlap = np.all((lo[:, None, :] <= hi[None, :, :]) & (lo[None, :, :] <= hi[:, None, :]), axis=2)
        i, j = np.nonzero(np.triu(overlap, 1))
        return list(zip(i.tolist(), j.tolist()))
