"""Generation metrics: samples of the VAE prior against the training shapes, by box Chamfer.

* Each structure (a sample's expanded boxes, a training shape's parts) becomes one point cloud,
  ``points`` points by area on the union of its boxes (:func:`~core.model.metrics.sample_boxes`);
  the distance of two structures is the box Chamfer distance as ``grass eval recon`` defines it
  (the mean of the two directed mean nearest-neighbour distances, not squared). One fixed cloud
  per structure, seeded by its boxes, so d(x, x) = 0, a copy of a structure in the other set is
  at 0 too, and the figures do not depend on the order of either set. With the default 256
  points (``grass eval recon`` takes 2048) two clouds of one structure drawn with different seeds
  are about 0.034 apart on the default set's shapes: distances below that are sampling noise.
* ``coverage`` (Achlioptas et al.): the fraction of reference shapes that are the nearest
  reference of at least one sample. ``mmd`` (minimum matching distance): the mean over
  references of the distance to the nearest sample. ``one_nn_accuracy``: the leave-one-out
  1-nearest-neighbour classifier's accuracy on samples ∪ references labelled by origin
  (class-balanced: the mean of the two sets' accuracies, so that 0.5 stays the ideal when the
  sets differ in size; ``one_nn_accuracy_plain`` beside it is the accuracy over all the points,
  the same for sets of equal size, as the default 200 and 200); 0.5 is ideal, 1.0 means the sets
  are told apart, 0.0 means every sample has a copy in the references.
  A tie (the nearest distance in the own set equals that in the other set) counts as half right.
* ``connected_fraction``: samples whose boxes are one component under box contact (tolerance
  relative to the structure's extent, as the structure analysis uses) and no two boxes of which
  overlap with an intersection over union (exact, :func:`interpenetration`) above ``penetration`` (a leg sunk into a seat is
  normal and small; two boxes on top of each other are not). The same figure on the
  reference shapes is reported for scale.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import ConvexHull, QhullError, cKDTree

from ..box import CORNER_SIGNS, OrientedBox
from ..model.metrics import sample_boxes
from ..structure.adjacency import box_adjacency
from ..structure.synthesis import components
from .descriptors import EvaluationError

GEN_POINTS = 256
PENETRATION = 0.35
CONTACT_TOLERANCE = 0.03
_EDGES = [(i, j) for i in range(8) for j in range(i + 1, 8)
          if np.sum(CORNER_SIGNS[i] != CORNER_SIGNS[j]) == 1]  # the 12 edges of a box's corners
_EDGE_INDEX = np.array(_EDGES)
_FLAT = 1e-9  # a box whose shortest side is below this share of its longest is flat (a panel)


@dataclass
class GenerationResult:
    coverage: float
    mmd: float
    one_nn_accuracy: float
    connected_fraction: float
    reference_connected_fraction: float
    samples: int
    references: int
    points: int
    extras: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        return {"coverage": self.coverage, "mmd": self.mmd, "one_nn_accuracy": self.one_nn_accuracy,
                "connected_fraction": self.connected_fraction,
                "reference_connected_fraction": self.reference_connected_fraction,
                "samples": self.samples, "references": self.references, "points": self.points} | self.extras


# --- the metrics on distance matrices ----------------------------------------------------------
def coverage(d_sr: np.ndarray) -> float:
    """d_sr (S, R) sample–reference distances → fraction of references that are some sample's
    nearest reference (ties: the lowest reference index)."""
    d_sr = np.asarray(d_sr)
    return float(len(np.unique(np.argmin(d_sr, axis=1))) / d_sr.shape[1])


def mmd(d_sr: np.ndarray) -> float:
    """d_sr (S, R) → mean over references of the distance to the nearest sample."""
    return float(np.asarray(d_sr).min(axis=0).mean())


def one_nn_accuracy(d_ss: np.ndarray, d_rr: np.ndarray, d_sr: np.ndarray, balanced: bool = True) -> float:
    """Leave-one-out 1-NN accuracy over samples (S) ∪ references (R): d_ss (S, S), d_rr (R, R),
    d_sr (S, R). Each point is classified by its nearest other point; ties count 0.5. Balanced
    (default): the mean of the two sets' accuracies, so that 0.5 stays the ideal when S ≠ R;
    ``balanced=False``: the plain accuracy over the S + R points (the same for S = R)."""
    d_ss = np.array(d_ss, dtype=float)
    d_rr = np.array(d_rr, dtype=float)
    d_sr = np.asarray(d_sr, dtype=float)
    np.fill_diagonal(d_ss, np.inf)
    np.fill_diagonal(d_rr, np.inf)

    def score(own, other):
        a, b = own.min(axis=1), other.min(axis=1)
        return np.where(a < b, 1.0, np.where(a > b, 0.0, 0.5))

    s, r = score(d_ss, d_sr), score(d_rr, d_sr.T)
    return float(0.5 * (s.mean() + r.mean()) if balanced else np.concatenate([s, r]).mean())


# --- distances between structures ------------------------------------------------------------
def cloud_seed(boxes: list[OrientedBox], seed: int = 0) -> int:
    """The seed of a structure's point cloud: from its boxes (and ``seed``), not from where it
    stands in a list, so that the metrics do not depend on the order of the sets, and a sample
    that is a copy of a reference gets the reference's cloud (distance 0)."""
    vec = np.round(np.array([b.to_vector() for b in boxes], float).reshape(-1), 9) + 0.0  # (−0.0 → 0.0)
    h = hashlib.blake2b(vec.tobytes(), digest_size=8, key=(int(seed) % 2 ** 64).to_bytes(8, "little"))
    return int.from_bytes(h.digest(), "little") % (2 ** 63)


def point_clouds(box_lists: list[list[OrientedBox]], points: int = GEN_POINTS, seed: int = 0) -> list[np.ndarray]:
    """One (points, 3) cloud per structure, seeded by :func:`cloud_seed`."""
    return [sample_boxes(b, points, seed=cloud_seed(b, seed)) for b in box_lists]


def _directed(src: list[np.ndarray], dst: list[np.ndarray]) -> np.ndarray:
    """(A, B): mean distance from cloud src[i]'s points to their nearest points of dst[j] — one
    KD-tree per dst cloud, queried with all of src's points at once."""
    n = np.array([len(x) for x in src])
    off = np.concatenate([[0], np.cumsum(n)[:-1]])
    pts = np.concatenate(src)
    out = np.zeros((len(src), len(dst)))
    for j, y in enumerate(dst):
        d, _ = cKDTree(y).query(pts)
        out[:, j] = np.add.reduceat(d, off) / n
    return out


def chamfer_matrix(a: list[np.ndarray], b: list[np.ndarray]) -> np.ndarray:
    """(A, B) box Chamfer distances between point clouds (mean of the two directed means)."""
    return 0.5 * (_directed(a, b) + _directed(b, a).T)


def _planes(b: OrientedBox) -> tuple[np.ndarray, np.ndarray]:
    """The box's six faces as n·x ≤ d: normals (6, 3), offsets (6,)."""
    c = b.axes @ b.center
    return np.concatenate([b.axes, -b.axes]), np.concatenate([c + b.half_lengths, b.half_lengths - c])


def _crossings(corners: np.ndarray, n: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Where the 12 edges of a box (its corners) cross the planes n·x = d."""
    s, e = corners[_EDGE_INDEX[:, 0]], corners[_EDGE_INDEX[:, 1]]
    den = (e - s) @ n.T
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (d[None, :] - s @ n.T) / den
    i, j = np.nonzero((den != 0) & (t >= 0) & (t <= 1))
    return s[i] + t[i, j, None] * (e[i] - s[i])


def _hull_measure(points: np.ndarray) -> float:
    """Volume (3-D points) or area (2-D) of the points' convex hull; 0 when it is degenerate."""
    if len(points) <= points.shape[1]:
        return 0.0
    try:
        return float(ConvexHull(points).volume)
    except QhullError:  # every point on one plane (line): no volume (area)
        return 0.0


def _flat(b: OrientedBox) -> bool:
    return bool(b.lengths.min() <= _FLAT * b.lengths.max())


def interpenetration(a: OrientedBox, b: OrientedBox) -> float:
    """Intersection over union of two solid boxes' volumes, exact: the intersection is the convex
    hull of the corners of each box inside the other and of the points where the edges of each
    cross the faces of the other. 1 for coincident boxes, small for a leg sunk into a seat; a
    box's bounding box may hold a smaller part whole (a wheel's holds its spokes), which IoU keeps
    small too. Two flat boxes (zero thickness) in one plane: the same of their areas; a flat box and
    a solid one, or two flat boxes in different planes: 0 (nothing of one has the other's measure)."""
    fa, fb = _flat(a), _flat(b)
    if fa != fb:
        return 0.0
    scale = max(float(a.lengths.max()), float(b.lengths.max()), 1e-300)
    (na, da), (nb, db) = _planes(a), _planes(b)
    ca, cb = a.corners(), b.corners()
    pts = np.concatenate([ca, cb, _crossings(ca, nb, db), _crossings(cb, na, da)])
    tol = 1e-9 * scale
    pts = pts[np.all(pts @ na.T <= da + tol, axis=1) & np.all(pts @ nb.T <= db + tol, axis=1)]
    if not fa:
        inter = min(_hull_measure(pts), a.volume, b.volume)
        return inter / (a.volume + b.volume - inter)
    k = np.argsort(a.lengths)[::-1]  # a's two long axes span its plane, k[2] is its normal
    n, nb_ = a.axes[k[2]], b.axes[int(np.argmin(b.lengths))]
    if abs(abs(n @ nb_) - 1.0) > 1e-6 or abs(n @ (b.center - a.center)) > 1e-6 * scale:
        return 0.0
    area = lambda x: float(np.prod(np.sort(x.lengths)[1:]))  # noqa: E731
    inter = min(_hull_measure((pts - a.center) @ a.axes[k[:2]].T), area(a), area(b))
    union = area(a) + area(b) - inter
    return inter / union if union > 0 else 0.0


def structure_ok(boxes: list[OrientedBox], penetration: float = PENETRATION,
                 tolerance: float = CONTACT_TOLERANCE) -> tuple[bool, bool, float]:
    """(one connected component, no interpenetration beyond ``penetration``, the worst pair's)."""
    if not boxes:
        return False, False, 0.0
    adj = box_adjacency(boxes, tolerance)
    connected = len(components(len(boxes), adj, [])) == 1
    worst = max((interpenetration(boxes[i], boxes[j]) for i, j in adj), default=0.0)
    return connected, worst <= penetration, worst


def sample_structures(model, n: int, seed: int = 0, spread: float = 1.0):
    """``n`` hierarchies decoded from z ~ N(0, spread² I) (spread 1: the VAE prior), seeded; a
    generator of the adversarial stage maps each z through its sampler first."""
    import torch

    if not np.isfinite(spread) or spread < 0:
        raise EvaluationError(f"--spread must be a finite number ≥ 0, got {spread}")
    g = torch.Generator().manual_seed(seed)
    z = torch.randn(n, model.n, generator=g) * float(spread)
    return model.decode_samples(z)


def compare_sets(sboxes: list[list[OrientedBox]], references: list[list[OrientedBox]], points: int = GEN_POINTS,
                 seed: int = 0, penetration: float = PENETRATION) -> GenerationResult:
    """The metrics of structures ``sboxes`` (lists of boxes) against ``references``."""
    if len(sboxes) < 2 or len(references) < 2:
        raise EvaluationError("generation metrics need at least two samples and two reference shapes")
    empty = [i for i, b in enumerate(sboxes) if not b]
    if empty:
        raise EvaluationError(f"{len(empty)} structures have no boxes")
    cs = point_clouds(sboxes, points, seed=seed)
    cr = point_clouds(references, points, seed=seed)
    d_sr = chamfer_matrix(cs, cr)
    d_ss = chamfer_matrix(cs, cs)
    d_rr = chamfer_matrix(cr, cr)
    ok_s = [structure_ok(b, penetration) for b in sboxes]
    ok_r = [structure_ok(b, penetration) for b in references]
    frac = lambda oks: float(np.mean([c and p for c, p, _ in oks]))  # noqa: E731
    extras = {"sample_boxes_mean": float(np.mean([len(b) for b in sboxes])),
              "reference_boxes_mean": float(np.mean([len(b) for b in references])),
              "connected_only_fraction": float(np.mean([c for c, _, _ in ok_s])),
              "penetration_tolerance": penetration, "seed": seed,
              "one_nn_accuracy_plain": one_nn_accuracy(d_ss, d_rr, d_sr, balanced=False)}
    return GenerationResult(coverage(d_sr), mmd(d_sr), one_nn_accuracy(d_ss, d_rr, d_sr), frac(ok_s), frac(ok_r),
                            len(sboxes), len(references), points, extras)


def evaluate_generation(model, references: list[list[OrientedBox]], n: int = 200, seed: int = 0,
                        points: int = GEN_POINTS, penetration: float = PENETRATION,
                        spread: float = 1.0) -> tuple[GenerationResult, list]:
    """Sample ``n`` structures (z ~ N(0, spread² I)) and compare them with ``references`` (lists
    of boxes). Returns the result and the sampled hierarchies."""
    if n < 2:
        raise EvaluationError("generation metrics need at least two samples")
    samples = sample_structures(model, n, seed, spread)
    return compare_sets([h.expanded_boxes() for h in samples], references, points, seed, penetration), samples


def reconstructions(model, hierarchies) -> list[list[OrientedBox]]:
    """The expanded boxes of the free-decoded root means of ``hierarchies`` (the autoencoder's
    reconstructions: what a sampler that reproduced the training codes would give)."""
    from ..model.evaluate import reconstruct

    return [h.expanded_boxes() for h in reconstruct(model, hierarchies)]


def generation_figure(result: GenerationResult, samples, max_shapes: int = 8):
    """A matplotlib Figure: the first samples' boxes (front view, x–y) and the metrics."""
    from matplotlib.figure import Figure

    k = min(max_shapes, len(samples))
    fig = Figure(figsize=(2.0 * max(k, 1), 2.6))
    axes = fig.subplots(1, max(k, 1), squeeze=False)[0]
    for ax, h in zip(axes, samples[:k]):
        for b in h.expanded_boxes():
            c = b.corners()
            for i, j in _EDGES:
                ax.plot(c[[i, j], 0], c[[i, j], 1], lw=0.6, color="tab:blue")
        ax.set_aspect("equal")
        ax.axis("off")
    fig.suptitle(f"coverage {result.coverage:.2f}  MMD {result.mmd:.3f}  1-NNA {result.one_nn_accuracy:.2f}  "
                 f"connected {result.connected_fraction:.2f}", fontsize=9)
    return fig
