"""What a procedural generator produces, and the builder generators use to produce it.

A generator is a function ``(rng: np.random.Generator) -> ShapeBuilder`` registered for a
(category, sub-class). It adds part meshes with labels and declares, as it builds, its own
ground truth: which parts touch (adjacency) and which parts are images of each other under a
symmetry (orbits). :meth:`ShapeBuilder.finish` normalises the shape (upright along +y, centered
on its bounds, longest extent 1.4) and returns a :class:`GeneratedShape`.

Ground truth is for evaluation only: structure analysis never reads it.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh

from scipy.spatial import cKDTree

from ..structure.symmetry_detect import canonical_groups
from ..symmetry import Symmetry, SymmetryKind
from .primitives import mirrored, place, rot

#: Longest extent of every normalised shape (the GRASS chairs' scale).
TARGET_EXTENT = 1.4


@dataclass
class Part:
    mesh: trimesh.Trimesh
    label: str


@dataclass
class SymmetryTruth:
    """A symmetry the generator built in: the transform group and its orbits, each a tuple of
    part indices in member order (generator first). :meth:`ShapeBuilder.finish` completes the
    orbits: every part that the transform maps onto another part exactly is included, so a
    front–back mirror of a left leg also pairs the right legs."""

    symmetry: Symmetry
    orbits: list[tuple[int, ...]]

    @property
    def kind(self) -> str:
        return self.symmetry.kind.value

    def to_json(self) -> dict:
        return {"kind": self.kind, "vector": self.symmetry.to_vector(np.zeros(3)).tolist(),
                "fold": self.symmetry.fold, "orbits": [list(o) for o in self.orbits]}


@dataclass
class GeneratedShape:
    category: str
    subclass: str
    parts: list[Part]
    symmetries: list[SymmetryTruth]
    adjacency: list[tuple[int, int]]  # i < j, sorted
    params: dict = field(default_factory=dict)

    @property
    def labels(self) -> list[str]:
        return [p.label for p in self.parts]

    @property
    def meshes(self) -> list[trimesh.Trimesh]:
        return [p.mesh for p in self.parts]

    def truth_json(self) -> dict:
        return {"symmetries": [s.to_json() for s in self.symmetries],
                "adjacency": [list(e) for e in self.adjacency]}


class ShapeBuilder:
    """Collects parts, contacts and symmetry orbits while a generator builds a shape."""

    def __init__(self, category: str, subclass: str):
        self.category = category
        self.subclass = subclass
        self.parts: list[Part] = []
        self.edges: set[tuple[int, int]] = set()
        self.symmetries: list[SymmetryTruth] = []
        self.params: dict = {}

    # --- parts and contacts ----------------------------------------------------------------
    def add(self, mesh: trimesh.Trimesh, label: str, touches=()) -> int:
        """Add a part; ``touches`` lists earlier parts it is attached to. Returns its index."""
        i = len(self.parts)
        self.parts.append(Part(mesh, label))
        for j in touches:
            self.touch(i, j)
        return i

    def touch(self, i: int, j: int) -> None:
        if i == j:
            raise ValueError("a part cannot touch itself")
        self.edges.add((min(i, j), max(i, j)))

    # --- symmetric copies ------------------------------------------------------------------
    def _copy(self, indices, transform_mesh, external=None) -> list[int]:
        """Copy parts ``indices`` with ``transform_mesh``; contacts among the copied parts are
        copied; contacts to other parts map through ``external`` (default: unchanged, i.e. the
        other part is itself invariant under the symmetry)."""
        indices = list(indices)
        mapping = {}
        for i in indices:
            mapping[i] = len(self.parts)
            self.parts.append(Part(transform_mesh(self.parts[i].mesh), self.parts[i].label))
        ext = external or {}
        for a, b in sorted(self.edges):
            if a in mapping or b in mapping:
                na = mapping.get(a, ext.get(a, a))
                nb = mapping.get(b, ext.get(b, b))
                if na != nb:
                    self.edges.add((min(na, nb), max(na, nb)))
        return [mapping[i] for i in indices]

    def mirror(self, indices, normal=(0.0, 0.0, 1.0), point=(0.0, 0.0, 0.0), external=None) -> list[int]:
        """Mirror copies of ``indices``; records one reflection orbit per part. Returns the copies."""
        copies = self._copy(indices, lambda m: mirrored(m, normal, point), external)
        self.symmetries.append(SymmetryTruth(Symmetry.reflection(normal, point),
                                             [(i, c) for i, c in zip(indices, copies)]))
        return copies

    def rotate(self, indices, k: int, axis=(0.0, 1.0, 0.0), point=(0.0, 0.0, 0.0)) -> list[list[int]]:
        """k-fold rotational copies of ``indices`` (k − 1 new sets); one rotation orbit per part.
        Returns the member index lists, member 0 = ``indices``."""
        members = [list(indices)]
        p = np.asarray(point, float)
        for j in range(1, k):
            r = rot(axis, 2 * np.pi * j / k)
            members.append(self._copy(indices, lambda m, r=r: place(m, r, p - r @ p)))
        self.symmetries.append(SymmetryTruth(Symmetry.rotation(axis, point, k),
                                             [tuple(m[n] for m in members) for n in range(len(indices))]))
        return members

    def translate(self, indices, k: int, step) -> list[list[int]]:
        """k translated copies (members j·step, j = 0…k−1); one translation orbit per part."""
        members = [list(indices)]
        s = np.asarray(step, float)
        for j in range(1, k):
            members.append(self._copy(indices, lambda m, j=j: place(m, None, j * s)))
        self.symmetries.append(SymmetryTruth(Symmetry.translation(step, k),
                                             [tuple(m[n] for m in members) for n in range(len(indices))]))
        return members

    def declare(self, symmetry: Symmetry, orbits=()) -> None:
        """Declare a symmetry among parts built by hand; orbits are completed by :meth:`finish`."""
        self.symmetries.append(SymmetryTruth(symmetry, [tuple(o) for o in orbits]))

    # --- result ------------------------------------------------------------------------------
    def finish(self) -> GeneratedShape:
        """Normalise (center the bounds at the origin, longest extent 1.4) and freeze."""
        if not self.parts:
            raise ValueError("a shape needs at least one part")
        v = np.concatenate([p.mesh.vertices for p in self.parts])
        lo, hi = v.min(axis=0), v.max(axis=0)
        center = 0.5 * (lo + hi)
        scale = TARGET_EXTENT / float((hi - lo).max())
        parts = [Part(trimesh.Trimesh((p.mesh.vertices - center) * scale, p.mesh.faces, process=False), p.label)
                 for p in self.parts]
        truths = _complete_orbits(parts, [_normalised(t.symmetry, center, scale) for t in self.symmetries])
        truths = canonical_groups(truths)
        return GeneratedShape(self.category, self.subclass, parts, truths, sorted(self.edges), dict(self.params))


def _normalised(s: Symmetry, center, scale) -> Symmetry:
    if s.kind is SymmetryKind.TRANSLATION:
        return Symmetry.translation(s.direction * scale, s.fold)
    return Symmetry(s.kind, s.direction, (s.point - center) * scale, s.fold)


def _complete_orbits(parts: list[Part], symmetries: list[Symmetry]) -> list[SymmetryTruth]:
    """Orbits of each distinct symmetry over all parts whose image is exactly another part."""
    trees = [cKDTree(p.mesh.vertices) for p in parts]
    centers = np.array([p.mesh.vertices.mean(axis=0) for p in parts])
    sizes = np.array([np.ptp(p.mesh.vertices, axis=0).max() for p in parts])
    distinct: list[Symmetry] = []
    for s in symmetries:
        if not any(s.allclose(d, atol=1e-6) for d in distinct):
            distinct.append(s)
    out = []
    for s in distinct:
        r, t = s.step_transform()
        image = {}
        for i, p in enumerate(parts):
            v = p.mesh.vertices @ r.T + t
            c = v.mean(axis=0)
            for j in np.nonzero(np.linalg.norm(centers - c, axis=1) < 1e-6 * max(sizes[i], 1e-9) + 1e-9)[0]:
                if j != i and len(parts[j].mesh.vertices) == len(v) and trees[j].query(v)[0].max() < 1e-6:
                    image[i] = int(j)
                    break
        orbits = []
        if s.kind is SymmetryKind.REFLECTION:
            orbits = sorted({(min(i, j), max(i, j)) for i, j in image.items() if image.get(j) == i})
        elif s.kind is SymmetryKind.ROTATION:
            seen = set()
            for i in sorted(image):
                if i in seen:
                    continue
                cyc = [i]
                while image.get(cyc[-1]) is not None and image[cyc[-1]] != i and len(cyc) <= s.fold:
                    cyc.append(image[cyc[-1]])
                if len(cyc) == s.fold and image.get(cyc[-1]) == i:
                    orbits.append(tuple(cyc))
                    seen.update(cyc)
        else:
            targets = set(image.values())
            for i in sorted(image):
                if i in targets:
                    continue  # not the first of a chain
                chain = [i]
                while chain[-1] in image and len(chain) < 64:
                    chain.append(image[chain[-1]])
                if len(chain) >= 2:
                    orbits.append(tuple(chain))
        if orbits:
            if s.kind is SymmetryKind.TRANSLATION:
                s = Symmetry.translation(s.direction, max(len(o) for o in orbits))
            out.append(SymmetryTruth(s, orbits))
    return out
