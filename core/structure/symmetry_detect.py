"""Symmetry detection on a flat part list: reflective pairs, k-fold rotational groups and k-fold
translational groups, with their GRASS symmetry parameters.

Works on the parts' fitted boxes (so it also runs on box-only inputs such as the GRASS release's
flat boxes) and, when part surfaces are given, verifies every candidate on the surfaces.

Conventions (the ground truth of the procedural generators follows the same ones):

* a *group* is one transform group with one or more *orbits*: tuples of part indices in member
  order (member j is the generator moved by the group's step map j times);
* reflections are found for pairs; translations and rotations need k ≥ 3 members (a congruent
  pair is reported as a reflection);
* a reflective pair both of whose parts lie in one orbit of a rotation or translation is
  implied by that orbit and not reported (e.g. opposite legs of a swivel base, outer slats);
* nesting comes out by itself: a mirror that maps one rotational group onto another reports
  the member pairs between the two groups;
* the search is bounded: at most MAX_PARTS parts, classes of more than MAX_CLASS congruent
  parts are skipped (a pile of identical bricks has no meaningful groups to report).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from itertools import combinations

import numpy as np

from ..box import OrientedBox
from ..errors import GeometryError
from ..symmetry import Symmetry, SymmetryKind, reflection_matrix, rotation_matrix
from .surface import SampledParts

MAX_PARTS = 512
MAX_ROTATION_CLASS = 24  # congruence classes larger than this skip the O(n³) circle search
MAX_CLASS = 64  # larger classes of congruent parts (e.g. hundreds of equal bricks) are not searched
MAX_FOLD = 32


@dataclass(frozen=True)
class Tolerance:
    """Tolerances, relative to the shape's longest extent (center, mesh) or the part's size
    (length), and in degrees (angle)."""

    center: float = 0.006
    length: float = 0.03
    angle: float = 6.0
    mesh: float = 0.006
    # a mirror plane must map ≥ this many pairs, or one pair and a self-symmetric part, or one pair
    # that is the whole shape (two mirrored parts and nothing else)
    min_support: int = 2

    @classmethod
    def loose(cls) -> "Tolerance":
        """For hand-segmented or jittered data (e.g. the GRASS release's flat boxes)."""
        return cls(center=0.05, length=0.12, angle=15.0, mesh=0.03)


@dataclass
class DetectedSymmetry:
    symmetry: Symmetry
    orbits: list[tuple[int, ...]] = field(default_factory=list)

    @property
    def kind(self) -> str:
        return self.symmetry.kind.value

    def part_maps(self) -> list[dict[int, int]]:
        """For member j = 1 … k−1, the map generator-side part → its j-th image (translations:
        defined on first members only, as GRASS generators are the first member)."""
        k = self.symmetry.fold
        maps = []
        for j in range(1, k):
            m = {}
            for o in self.orbits:
                if self.symmetry.kind is SymmetryKind.TRANSLATION:
                    if len(o) == k:
                        m[o[0]] = o[j]
                else:
                    for a in range(len(o)):
                        m[o[a]] = o[(a + j) % len(o)]
            maps.append(m)
        return maps

    def to_json(self) -> dict:
        return {"kind": self.kind, "direction": self.symmetry.direction.tolist(),
                "point": self.symmetry.point.tolist(), "fold": self.symmetry.fold,
                "orbits": [list(o) for o in self.orbits]}

    @classmethod
    def from_json(cls, d: dict, parts: int | None = None) -> "DetectedSymmetry":
        """The group as :meth:`to_json` wrote it; GeometryError for a malformed record (or, given
        ``parts``, one whose orbits name parts the shape does not have)."""
        try:
            s = Symmetry(SymmetryKind(d["kind"]), np.asarray(d["direction"], float), np.asarray(d["point"], float),
                         int(d["fold"]))
            orbits = [tuple(int(x) for x in o) for o in d["orbits"]]
        except GeometryError:
            raise
        except (KeyError, TypeError, ValueError, AttributeError, OverflowError) as e:
            raise GeometryError(f"malformed symmetry record ({type(e).__name__}: {e})") from None
        if parts is not None and any(not 0 <= x < parts for o in orbits for x in o):
            raise GeometryError(f"a symmetry orbit names a part the shape does not have ({parts} parts)")
        return cls(s, orbits)


class _Matcher:
    def __init__(self, boxes: list[OrientedBox], tol: Tolerance, samples: SampledParts | None):
        self.boxes = boxes
        self.tol = tol
        self.samples = samples
        pts = np.concatenate([b.corners() for b in boxes])
        self.extent = float(np.ptp(pts, axis=0).max()) or 1.0
        self.centers = np.array([b.center for b in boxes])
        self.lengths = np.array([b.lengths for b in boxes])
        self.sorted_lengths = np.sort(self.lengths, axis=1)
        self.cos = np.cos(np.radians(tol.angle))
        self._sub = None
        if samples is not None:
            rng = np.random.default_rng(0)
            self._sub = [p[rng.choice(len(p), size=min(len(p), 160), replace=False)] for p in samples.points]

    def congruent(self, i: int, j: int) -> bool:
        a, b = self.sorted_lengths[i], self.sorted_lengths[j]
        return bool(np.all(np.abs(a - b) <= self.tol.length * max(a.max(), b.max()) + 1e-9))

    def classes(self) -> list[list[int]]:
        n = len(self.boxes)
        seen, out = set(), []
        for i in range(n):
            if i in seen:
                continue
            cls = [j for j in range(i, n) if j not in seen and self.congruent(i, j)]
            seen.update(cls)
            out.append(cls)
        return out

    def maps(self, i: int, j: int, r: np.ndarray, t: np.ndarray) -> bool:
        """Does x ↦ r x + t map part i onto part j?"""
        a, b = self.boxes[i], self.boxes[j]
        if np.linalg.norm(r @ a.center + t - b.center) > self.tol.center * self.extent:
            return False
        if not self.congruent(i, j):
            return False
        axes = a.axes @ r.T
        la = a.lengths
        scale = max(la.max(), 1e-12)
        for k in range(3):
            tied = any(abs(la[k] - la[m]) <= self.tol.length * scale for m in range(3) if m != k)
            if tied:
                continue
            dots = np.abs(b.axes @ axes[k])
            m = int(np.argmax(dots))
            if dots[m] < self.cos or abs(b.lengths[m] - la[k]) > self.tol.length * scale:
                return False
        if self._sub is not None:
            moved = self._sub[i] @ r.T + t
            d, _ = self.samples.trees[j].query(moved)
            if float(np.mean(d)) > self.tol.mesh * self.extent:
                return False
        return True


def detect_symmetries(boxes: list[OrientedBox], samples: SampledParts | None = None,
                      tol: Tolerance | None = None) -> list[DetectedSymmetry]:
    """All symmetry groups among the parts (see the module docstring)."""
    tol = tol or Tolerance()
    n = len(boxes)
    if n > MAX_PARTS:
        raise GeometryError(f"{n} parts: symmetry detection handles at most {MAX_PARTS}")
    if n < 2:
        return []
    m = _Matcher(boxes, tol, samples)
    classes = [c for c in m.classes() if 2 <= len(c) <= MAX_CLASS]
    translations = _translations(m, classes)
    rotations = _rotations(m, classes)
    reflections = _reflections(m, classes, rotations + translations)
    return reflections + rotations + translations


def canonical_groups(groups: list) -> list:
    """Apply the reporting conventions of this module to any groups with ``.symmetry`` and
    ``.orbits`` (used for generator ground truth too): translation/rotation orbits need ≥ 3
    members; reflective pairs implied by such an orbit are dropped; empty groups go."""
    out = []
    for g in groups:
        if g.symmetry.kind is not SymmetryKind.REFLECTION:
            g.orbits = [o for o in g.orbits if len(o) >= 3]
    implied = set()
    for g in groups:
        if g.symmetry.kind is not SymmetryKind.REFLECTION:
            for o in g.orbits:
                implied.update((min(a, b), max(a, b)) for a, b in combinations(o, 2))
    for g in groups:
        if g.symmetry.kind is SymmetryKind.REFLECTION:
            g.orbits = [o for o in g.orbits if (min(o), max(o)) not in implied]
        if g.orbits:
            out.append(g)
    return out


# --- reflections --------------------------------------------------------------------------------
def _reflections(m: _Matcher, classes, groups) -> list[DetectedSymmetry]:
    implied = set()
    for g in groups:
        for o in g.orbits:
            for a, b in combinations(o, 2):
                implied.add((min(a, b), max(a, b)))
    planes = []  # (normal, offset, (i, j))
    for cls in classes:
        for i, j in combinations(cls, 2):
            d = m.centers[j] - m.centers[i]
            dist = np.linalg.norm(d)
            if dist < 1e-9:
                continue
            nrm = d / dist
            p = 0.5 * (m.centers[i] + m.centers[j])
            r = reflection_matrix(nrm)
            t = p - r @ p
            if m.maps(i, j, r, t):
                planes.append((nrm, float(nrm @ p), (i, j)))
    # cluster planes (normal up to sign, offset)
    clusters: list[list[tuple]] = []
    tol_off = m.tol.center * m.extent
    for nrm, off, pair in planes:
        for c in clusters:
            n0, o0 = c[0][0], c[0][1]
            s = np.sign(nrm @ n0) or 1.0
            if abs(nrm @ n0) >= m.cos and abs(s * off - o0) <= tol_off:
                c.append((s * nrm, s * off, pair))
                break
        else:
            clusters.append([(nrm, off, pair)])
    out = []
    for c in clusters:
        nrm = np.mean([x[0] for x in c], axis=0)
        nrm /= np.linalg.norm(nrm)
        off = float(np.mean([x[1] for x in c]))
        point = nrm * off
        pairs = sorted({x[2] for x in c} - implied)
        # a part may pair with one partner only: keep the closest match
        used, kept = set(), []
        for pr in sorted(pairs, key=lambda q: _plane_residual(m, q, nrm, off)):
            if pr[0] in used or pr[1] in used:
                continue
            used.update(pr)
            kept.append(pr)
        r = reflection_matrix(nrm)
        t = point - r @ point
        kept = [pr for pr in kept if m.maps(pr[0], pr[1], r, t)]  # each pair under the plane kept
        if not kept:
            continue
        used = {p for pr in kept for p in pr}
        selfsym = sum(1 for i in range(len(m.boxes)) if i not in used and m.maps(i, i, r, t))
        whole = len(used) + selfsym == len(m.boxes)  # the plane maps the whole shape onto itself
        if len(kept) >= m.tol.min_support or (len(kept) >= 1 and (selfsym >= 1 or whole)):
            out.append(DetectedSymmetry(Symmetry.reflection(nrm, point), sorted(kept)))
    return out


def _plane_residual(m: _Matcher, pair, nrm, off) -> float:
    i, j = pair
    mid = 0.5 * (m.centers[i] + m.centers[j])
    return abs(float(nrm @ mid) - off)


# --- rotations ----------------------------------------------------------------------------------
def _rotations(m: _Matcher, classes) -> list[DetectedSymmetry]:
    found: dict[frozenset, tuple] = {}
    tol_c = m.tol.center * m.extent
    for cls in classes:
        if len(cls) < 3 or len(cls) > MAX_ROTATION_CLASS:
            continue
        x = m.centers[cls]
        for a, b, c in combinations(range(len(cls)), 3):
            circ = _circle(x[a], x[b], x[c])
            if circ is None:
                continue
            center, axis, radius = circ
            if radius < 2 * tol_c:
                continue
            rel = x - center
            on_plane = np.abs(rel @ axis) <= tol_c
            on_circle = np.abs(np.linalg.norm(rel - np.outer(rel @ axis, axis), axis=1) - radius) <= tol_c
            idx = np.nonzero(on_plane & on_circle)[0]
            k = len(idx)
            if k < 3 or k > MAX_FOLD:
                continue
            key = frozenset(cls[i] for i in idx)
            if key in found:
                continue
            # order by angle about the axis; members must be evenly spaced
            u = rel[idx[0]] - (rel[idx[0]] @ axis) * axis
            u /= np.linalg.norm(u)
            w = np.cross(axis, u)
            ang = np.mod(np.arctan2(rel[idx] @ w, rel[idx] @ u), 2 * np.pi)
            order = np.argsort(ang)
            steps = np.diff(np.r_[ang[order], ang[order][0] + 2 * np.pi])
            if np.max(np.abs(steps - 2 * np.pi / k)) * radius > 2 * tol_c:
                continue
            members = [cls[idx[o]] for o in order]
            r = rotation_matrix(axis, 2 * np.pi / k)
            t = center - r @ center
            if all(m.maps(members[q], members[(q + 1) % k], r, t) for q in range(k)):
                found[key] = (axis, center, k, tuple(members))
    # merge orbits that share one rotation (same axis line and k)
    groups: list[DetectedSymmetry] = []
    for axis, center, k, members in found.values():
        for g in groups:
            s = g.symmetry
            if s.fold == k and abs(abs(s.direction @ axis) - 1) < 1 - m.cos and \
                    np.linalg.norm(np.cross(center - s.point, s.direction)) <= tol_c:
                if s.direction @ axis < 0:
                    members = (members[0],) + tuple(reversed(members[1:]))
                g.orbits.append(members)
                break
        else:
            groups.append(DetectedSymmetry(Symmetry.rotation(axis, center, k), [members]))
    return groups


def _circle(p0, p1, p2):
    """Circumscribed circle of three points: (center (3,), unit normal (3,), radius) or None."""
    a, b = p1 - p0, p2 - p0
    n = np.cross(a, b)
    nn = float(n @ n)
    if nn < 1e-12 * max(float(a @ a) * float(b @ b), 1e-30):
        return None
    c = p0 + (np.cross(n, a) * float(b @ b) + np.cross(b, n) * float(a @ a)) / (2 * nn)
    return c, n / np.sqrt(nn), float(np.linalg.norm(c - p0))


# --- translations -------------------------------------------------------------------------------
def _translations(m: _Matcher, classes) -> list[DetectedSymmetry]:
    tol_c = m.tol.center * m.extent
    chains: list[tuple[np.ndarray, tuple[int, ...]]] = []
    too_long: list[set] = []  # rows longer than a group can hold: neither they nor parts of them are groups
    for cls in classes:
        if len(cls) < 3:
            continue
        x = m.centers[cls]
        for a, b in combinations(range(len(cls)), 2):
            for s_a, s_b in ((a, b), (b, a)):
                step = x[s_b] - x[s_a]
                if np.linalg.norm(step) < 2 * tol_c:
                    continue
                # s_a must be the first member: nothing one step before it
                if np.min(np.linalg.norm(x - (x[s_a] - step), axis=1)) <= tol_c:
                    continue
                chain = [s_a]
                while len(chain) <= len(cls):  # the whole row (more than MAX_FOLD is refused below)
                    # member k near x[s_a] + k·step: measured from the first, so that small
                    # differences in the gaps cannot add up along the row
                    d = np.linalg.norm(x - (x[s_a] + len(chain) * step), axis=1)
                    q = int(np.argmin(d))
                    if d[q] > tol_c:
                        break
                    chain.append(q)
                if len(chain) > MAX_FOLD:
                    too_long.append({cls[q] for q in chain})
                    continue
                if len(chain) < 3:
                    continue
                members = tuple(cls[q] for q in chain)
                r, t = np.eye(3), step
                if all(m.maps(members[q], members[q + 1], r, t) for q in range(len(members) - 1)):
                    chains.append((step, members))
    # keep maximal chains (drop sub-chains with multiple steps, and duplicates)
    chains.sort(key=lambda c: -len(c[1]))
    kept: list[tuple[np.ndarray, tuple[int, ...]]] = []
    for step, members in chains:
        ms = set(members)
        if any(ms <= set(k[1]) for k in kept) or any(ms <= t for t in too_long):
            continue
        kept.append((step, members))
    groups: list[DetectedSymmetry] = []
    for step, members in kept:
        k = len(members)
        for g in groups:
            s = g.symmetry
            if s.fold == k and np.linalg.norm(s.direction - step) <= tol_c:
                g.orbits.append(members)
                break
        else:
            groups.append(DetectedSymmetry(Symmetry.translation(step, k), [members]))
    return groups
