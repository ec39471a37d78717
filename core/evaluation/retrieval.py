"""Fine-grained classification and retrieval (§7), and the queries the app's Retrieval tab makes.

Protocol (the paper's): within each category, hold out one shape in turn, rank the other shapes
of its category by increasing L2 distance between descriptors; shapes of the query's sub-class
are the relevant ones. Sweeping a distance limit gives the precision–recall curve; the nearest
neighbour's sub-class gives the classification. Reported per category and averaged over the
categories (each category weighs the same, as the paper's "average over all four classes").

Descriptors: ``mean`` — the average of all node codes of the inferred hierarchy (the paper's);
baselines ``root`` — the root node's code alone, and ``d2`` — the D2 shape distribution of points
on the parts (:mod:`.d2`, no structure).

For the app (all Qt-free, arrays in, dataclasses out): :func:`descriptor_matrix`,
:func:`query_shape` (ranked neighbours of one shape), :func:`evaluate_descriptor` (PR curves per
category), :func:`pr_figure` (a matplotlib Figure, no pyplot).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from scipy.spatial.distance import cdist
from sklearn.metrics import average_precision_score, precision_recall_curve

from .descriptors import EvaluationError, ShapeCodes

RECALL_GRID = np.linspace(0.0, 1.0, 101)


@dataclass
class PRCurve:
    """One category's leave-one-out retrieval: recall (R,) = RECALL_GRID, precision (R,) the
    interpolated precision (max precision at recall ≥ r) averaged over queries; average_precision
    the mean of the queries' AP; accuracy the nearest neighbour's sub-class accuracy over all
    ``queries``; ``ranked``: the queries with a match (another shape of their sub-class), which AP
    and the curve average over."""

    category: str
    recall: np.ndarray
    precision: np.ndarray
    average_precision: float
    accuracy: float
    queries: int
    ranked: int = 0


@dataclass
class RetrievalResult:
    """``accuracy`` and ``mean_average_precision``: means over the categories in ``per_category``."""

    descriptor: str
    accuracy: float
    mean_average_precision: float
    per_category: dict[str, PRCurve] = field(default_factory=dict)

    def to_json(self) -> dict:
        return {"accuracy": self.accuracy, "mean_average_precision": self.mean_average_precision,
                "per_category": {c: {"accuracy": r.accuracy, "average_precision": r.average_precision,
                                     "queries": r.queries, "queries_with_matches": r.ranked,
                                     "pr_curve": {"recall": [round(float(x), 4) for x in r.recall],
                                                  "precision": [round(float(x), 4) for x in r.precision]}}
                                 for c, r in self.per_category.items()}}


@dataclass
class Neighbours:
    """A query's ranked neighbours: positions (K,) into the ShapeCodes / descriptor rows, indices
    (K,) data-set indices, distances (K,) increasing, same_subclass (K,) bool."""

    query: int
    positions: np.ndarray
    indices: np.ndarray
    distances: np.ndarray
    same_subclass: np.ndarray


def descriptor_matrix(codes: ShapeCodes, kind: str = "mean") -> np.ndarray:
    """(S, n) shape descriptors: ``mean`` (average node code) or ``root`` (root node code)."""
    if kind == "mean":
        return codes.mean_codes
    if kind == "root":
        return codes.root_codes
    raise EvaluationError(f"unknown descriptor {kind!r}: use 'mean' or 'root' (or d2_descriptors)")


def rank(desc: np.ndarray, query: int, candidates: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """desc (S, d); the other rows (or ``candidates`` (C,), minus the query) sorted by L2 distance
    to row ``query``: (positions (K,), distances (K,)); ties keep the lower position first."""
    cand = np.arange(len(desc)) if candidates is None else np.asarray(candidates)
    cand = cand[cand != query]
    d = cdist(desc[query:query + 1], desc[cand])[0]
    order = np.argsort(d, kind="stable")
    return cand[order], d[order]


def query_shape(codes: ShapeCodes, pos: int, k: int | None = 10, descriptor: str | np.ndarray = "mean",
                same_category: bool = True) -> Neighbours:
    """The ``k`` nearest shapes (all when None) to shape ``pos`` by ``descriptor`` ("mean",
    "root" or an (S, d) array aligned with ``codes``), within its category by default."""
    desc = descriptor_matrix(codes, descriptor) if isinstance(descriptor, str) else np.asarray(descriptor)
    cats = np.array(codes.categories)
    cand = np.nonzero(cats == cats[pos])[0] if same_category else None
    p, d = rank(desc, pos, cand)
    if k is not None:
        p, d = p[:k], d[:k]
    subs = np.array(codes.subclasses)
    return Neighbours(pos, p, codes.indices[p], d, subs[p] == subs[pos])


def _interpolated_precision(relevant: np.ndarray, scores: np.ndarray) -> np.ndarray:
    """(R,) the best precision at any recall ≥ r, for r on RECALL_GRID."""
    prec, rec, _ = precision_recall_curve(relevant, scores)
    prec, rec = prec[:-1], rec[:-1]  # sklearn's closing point (recall 0, precision 1) is no real cut-off
    ok = rec[None, :] >= RECALL_GRID[:, None] - 1e-12
    return np.where(ok, prec[None, :], 0.0).max(axis=1)


def evaluate_descriptor(desc: np.ndarray, categories: list[str], subclasses: list[str],
                        name: str = "mean", progress: Callable[[int, int], None] | None = None) -> RetrievalResult:
    """Leave-one-out retrieval within each category. desc (S, d); categories, subclasses (S,).

    A query whose sub-class has no other member in its category has no relevant shape: it counts
    for accuracy (it cannot be right) but not for AP / PR. Categories with one sub-class or one
    shape are left out, and so are shapes without a sub-class (""). ``progress(done, total)``:
    the queries ranked so far (it may raise to stop).
    """
    desc = np.asarray(desc, dtype=float)
    if desc.ndim != 2 or len(desc) != len(categories) or len(desc) != len(subclasses):
        raise EvaluationError(f"{name}: descriptors {desc.shape} do not match {len(categories)} shapes")
    bad = ~np.isfinite(desc).all(axis=1)
    if bad.any():
        raise EvaluationError(f"{name}: {int(bad.sum())} shapes have descriptors that are not finite "
                              f"(NaN or infinite; the first at row {int(np.argmax(bad))}); the model or the "
                              "shapes' boxes give no usable codes for them")
    cats = np.array(categories)
    subs = np.array(subclasses)
    per = {}
    done = 0
    for c in sorted(set(categories)):
        rows = np.nonzero(cats == c)[0]
        start, done = done, done + len(rows)
        rows = rows[subs[rows] != ""]  # a shape without a sub-class is no one's match, nor a query
        if len(rows) < 2 or len(set(subs[rows])) < 2:
            continue
        d = cdist(desc[rows], desc[rows])
        np.fill_diagonal(d, np.inf)
        # nearest neighbour; several equally near: the share of them of the query's sub-class (as
        # AP ranks a tie as one cut-off), not whichever comes first in the data set
        near = d == d.min(axis=1, keepdims=True)
        same = subs[rows][None, :] == subs[rows][:, None]
        acc = float(np.mean((near & same).sum(axis=1) / near.sum(axis=1)))
        aps, curves = [], []
        for qi in range(len(rows)):
            others = np.arange(len(rows)) != qi
            rel = subs[rows][others] == subs[rows][qi]
            if not rel.any():
                continue
            score = -d[qi, others]
            aps.append(average_precision_score(rel, score))
            curves.append(_interpolated_precision(rel, score))
            if progress and qi % 50 == 49:
                progress(start + qi + 1, len(desc))
        if progress:
            progress(done, len(desc))
        if not curves:
            continue
        per[c] = PRCurve(c, RECALL_GRID.copy(), np.mean(curves, axis=0), float(np.mean(aps)), acc, len(rows), len(aps))
    if progress:
        progress(len(desc), len(desc))
    if not per:
        raise EvaluationError("no category has two sub-classes with shapes to retrieve: "
                              "retrieval needs shapes with categories and sub-classes")
    return RetrievalResult(name, float(np.mean([r.accuracy for r in per.values()])),
                           float(np.mean([r.average_precision for r in per.values()])), per)


def run_retrieval(codes: ShapeCodes, d2: np.ndarray | None = None,
                  progress: Callable[[int, int, str], None] | None = None) -> dict[str, RetrievalResult]:
    """The averaged codes and the baselines: {"mean", "root", "d2" (when given)} → result.
    d2: (S, bins) aligned with ``codes``. ``progress(done, total, stage)`` while ranking."""
    descs = {k: descriptor_matrix(codes, k) for k in ("mean", "root")} | ({} if d2 is None else {"d2": d2})
    out = {}
    for k, desc in descs.items():
        step = (lambda d, t, k=k: progress(d, t, f"ranking by the {k} descriptor")) if progress else None
        out[k] = evaluate_descriptor(desc, codes.categories, codes.subclasses, k, progress=step)
    return out


def retrieval_json(results: dict[str, RetrievalResult], shapes: int) -> dict:
    main = results["mean"]
    out = {"descriptor": "mean of all node codes of the inferred hierarchy", "shapes": shapes}
    out.update(main.to_json())
    out["baselines"] = {k: r.to_json() for k, r in results.items() if k != "mean"}
    return out


def pr_figure(results: dict[str, RetrievalResult], title: str = "Fine-grained retrieval"):
    """A matplotlib Figure (no pyplot, no backend choice): one panel per category, one PR curve
    per descriptor. The app embeds it; :func:`save_figure` writes it as PNG."""
    from matplotlib.figure import Figure

    cats = sorted({c for r in results.values() for c in r.per_category})
    fig = Figure(figsize=(3.2 * max(len(cats), 1), 3.4))
    axes = fig.subplots(1, max(len(cats), 1), squeeze=False)[0]
    for ax, c in zip(axes, cats):
        for name, r in results.items():
            if c in r.per_category:
                pc = r.per_category[c]
                ax.plot(pc.recall, pc.precision, label=f"{name} (AP {pc.average_precision:.2f})")
        ax.set_title(c)
        ax.set_xlabel("recall")
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1.02)
        ax.legend(fontsize=7, loc="lower left")
    axes[0].set_ylabel("precision")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def save_figure(fig, path) -> None:
    """Write a Figure as PNG atomically (Agg canvas, independent of any GUI backend)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from ..atomic import atomic_path

    FigureCanvasAgg(fig)
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110, format="png")


def retrieval_results(model_path, data_path, indices: list[int] | None = None, cache_dir=None, model=None,
                      ds=None, progress: Callable[[int, int, str], None] | None = None,
                      model_digest: str | None = None,
                      search: dict | None = None) -> tuple["ShapeCodes", dict[str, RetrievalResult]]:
    """For the app's worker thread: the shapes' codes and the leave-one-out results of the three
    descriptors ("mean", "root", "d2"), cached per model and data-set content and selection.
    ``progress(done, total, stage)`` through every stage (inference, D2, ranking; it may raise to
    stop); ``model_digest``: the digest of ``model`` as loaded (see
    :func:`~core.evaluation.descriptors.cache_key`); ``search``: settings of the search (default: the
    evaluations', with the node prior beside the checkpoint; ``{"prior": None}``: without it)."""
    from .descriptors import cache_key, cached, resolved_search, shape_codes

    if ds is None:
        from ..formats import load_dataset

        ds = load_dataset(data_path)
    search = resolved_search(search, model_path, model_digest)
    infer = (lambda d, t: progress(d, t, "inferring hierarchies")) if progress else None
    codes = shape_codes(model_path, data_path, indices, cache_dir=cache_dir, model=model, ds=ds, progress=infer,
                        search=search, model_digest=model_digest)

    def compute():
        from .d2 import d2_descriptors

        d2 = d2_descriptors(ds, list(codes.indices),
                            progress=(lambda d, t: progress(d, t, "D2 descriptors")) if progress else None)
        return run_retrieval(codes, d2, progress)

    key = cache_key(model_path, data_path, indices, "retrieval", search=search, model_digest=model_digest,
                    data_digest=ds.digest)
    return codes, cached(key, compute, cache_dir, expect=dict)
