"""Generation metrics: samples of the VAE prior against the training shapes, by box Chamfer.

* Each structure (a sample's expanded boxes, a training shape's parts) becomes one point cloud,
  ``points`` points by area on the union of its boxes (:func:`~core.model.metrics.sample_boxes`);
  the distance of two structures is the box Chamfer distance as ``grass eval recon`` defines it
  (the mean of the two directed mean nearest-neighbour distances, not squared). One fixed cloud
  per structure, so d(x, x) = 0.
* ``coverage`` (Achlioptas et al.): the fraction of reference shapes that are the nearest
  reference of at least one sample. ``mmd`` (minimum matching distance): the mean over
  references of the distance to the nearest sample. ``one_nn_accuracy``: the leave-one-out
  1-nearest-neighbour classifier's accuracy on samples ∪ references labelled by origin
  (class-balanced: the mean of the two sets' accuracies, the plain accuracy for equal sets); 0.5 is
  ideal, 1.0 means the sets are told apart, 0.0 means every sample has a copy in the references.
  A tie (the nearest distance in the own set equals that in the other set) counts as half right.
* ``connected_fraction``: samples whose boxes are one component under box contact (tolerance
  relative to the structure's extent, as the structure analysis uses) and no two boxes of which
  overlap with an intersection over union above ``penetration`` (a leg sunk into a seat is
  normal and small; two boxes on top of each other are not). The same figure on the
  reference shapes is reported for scale.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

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
_LATTICE = (np.stack(np.meshgrid(*[np.linspace(-0.8, 0.8, 5)] * 3, indexing="ij"), -1).reshape(-1, 3))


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


def one_nn_accuracy(d_ss: np.ndarray, d_rr: np.ndarray, d_sr: np.ndarray) -> float:
    """Leave-one-out 1-NN accuracy over samples (S) ∪ references (R): d_ss (S, S), d_rr (R, R),
    d_sr (S, R). Each point is classified by its nearest other point; ties count 0.5. The mean of
    the two sets' accuracies (class-balanced), so that 0.5 stays the ideal when S ≠ R (with S = R,
    the plain accuracy)."""
    d_ss = np.array(d_ss, dtype=float)
    d_rr = np.array(d_rr, dtype=float)
    d_sr = np.asarray(d_sr, dtype=float)
    np.fill_diagonal(d_ss, np.inf)
    np.fill_diagonal(d_rr, np.inf)

    def score(own, other):
        a, b = own.min(axis=1), other.min(axis=1)
        return np.where(a < b, 1.0, np.where(a > b, 0.0, 0.5))

    return float(0.5 * (score(d_ss, d_sr).mean() + score(d_rr, d_sr.T).mean()))


# --- distances between structures ------------------------------------------------------------
def point_clouds(box_lists: list[list[OrientedBox]], points: int = GEN_POINTS, seed: int = 0) -> list[np.ndarray]:
    """One (points, 3) cloud per structure (seeded by seed and position)."""
    return [sample_boxes(b, points, seed=seed + i) for i, b in enumerate(box_lists)]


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


def interpenetration(a: OrientedBox, b: OrientedBox) -> float:
    """Intersection over union of two solid boxes' volumes (the intersection estimated on a 5³
    lattice in the smaller box): 1 for coincident boxes, small for a leg sunk into a seat."""
    if a.volume + b.volume <= 0:  # two flat boxes: the share of the smaller's area inside the other
        area = lambda x: float(np.prod(np.sort(x.lengths)[1:]))  # noqa: E731
        small, big = (a, b) if area(a) <= area(b) else (b, a)
        pts = small.center + (_LATTICE * small.half_lengths) @ small.axes
        scale = max(float(big.lengths.max()), 1e-12)
        return float(big.contains(pts, tol=1e-9 * scale).mean())  # coincident: 1, side by side: 0
    small, big = (a, b) if a.volume <= b.volume else (b, a)
    pts = small.center + (_LATTICE * small.half_lengths) @ small.axes
    inter = float(big.contains(pts, tol=0.0).mean()) * small.volume
    return inter / (a.volume + b.volume - inter)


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
    """``n`` hierarchies decoded from z ~ N(0, spread² I) (spread 1: the VAE prior), seeded."""
    import torch

    if not np.isfinite(spread) or spread < 0:
        raise EvaluationError(f"--spread must be a finite number ≥ 0, got {spread}")
    g = torch.Generator().manual_seed(seed)
    z = torch.randn(n, model.n, generator=g) * float(spread)
    return model.decode(z)


def compare_sets(sboxes: list[list[OrientedBox]], references: list[list[OrientedBox]], points: int = GEN_POINTS,
                 seed: int = 0, penetration: float = PENETRATION) -> GenerationResult:
    """The metrics of structures ``sboxes`` (lists of boxes) against ``references``."""
    if len(sboxes) < 2 or len(references) < 2:
        raise EvaluationError("generation metrics need at least two samples and two reference shapes")
    empty = [i for i, b in enumerate(sboxes) if not b]
    if empty:
        raise EvaluationError(f"{len(empty)} structures have no boxes")
    cs = point_clouds(sboxes, points, seed=10_000 + seed)
    cr = point_clouds(references, points, seed=20_000 + seed)
    d_sr = chamfer_matrix(cs, cr)
    d_ss = chamfer_matrix(cs, cs)
    d_rr = chamfer_matrix(cr, cr)
    ok_s = [structure_ok(b, penetration) for b in sboxes]
    ok_r = [structure_ok(b, penetration) for b in references]
    frac = lambda oks: float(np.mean([c and p for c, p, _ in oks]))  # noqa: E731
    extras = {"sample_boxes_mean": float(np.mean([len(b) for b in sboxes])),
              "reference_boxes_mean": float(np.mean([len(b) for b in references])),
              "connected_only_fraction": float(np.mean([c for c, _, _ in ok_s])),
              "penetration_tolerance": penetration, "seed": seed}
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
