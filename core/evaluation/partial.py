"""Partial structure matching (§7): subtree descriptors and "find similar subtrees".

A subtree's descriptor is the average of the codes of its nodes (``ShapeCodes.subtree_codes``).
Evaluation: every internal, non-root node of every labelled shape is a query; the candidates are
the internal, non-root nodes of the *other* shapes of the query's category, ranked by L2
distance; a retrieved subtree is a hit when the set of semantic labels of its parts equals the
query's. Leaves (a single part) and roots (the whole shape) are left out on both sides by default
— a leaf query is trivially matched by any leaf of the same label, a root by any root.
precision@k is averaged over a category's queries, then over categories (each weighs the same);
the mean over all queries is reported beside it (``micro``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.distance import cdist

from .descriptors import EvaluationError, ShapeCodes

QUERY_BLOCK = 1024


@dataclass
class SubtreeMatch:
    """One retrieved subtree: shape (data-set index and position in the ShapeCodes), its node
    ``row``, the parts it covers, their labels and the L2 distance to the query."""

    shape_index: int
    position: int
    row: int
    parts: frozenset
    labels: frozenset
    distance: float


@dataclass
class PartialResult:
    ks: tuple[int, ...]
    precision: dict[int, float]  # k → precision@k, mean over categories
    micro: dict[int, float]  # k → mean over all queries
    per_category: dict[str, dict] = field(default_factory=dict)
    queries: int = 0

    def to_json(self) -> dict:
        out = {f"precision_at_{k}": self.precision[k] for k in self.ks}
        out["micro"] = {f"precision_at_{k}": self.micro[k] for k in self.ks}
        out["per_category"] = self.per_category
        out["queries"] = self.queries
        return out


def subtree_rows(codes: ShapeCodes, include_leaves: bool = False, include_roots: bool = False) -> np.ndarray:
    """(M,) node rows eligible as queries / candidates."""
    keep = np.ones(len(codes.node_types), bool)
    if not include_leaves:
        keep &= codes.node_types != 0
    if not include_roots:
        keep[codes.node_offsets[1:] - 1] = False
    return np.nonzero(keep)[0]


def subtree_descriptor(model, node) -> np.ndarray:
    """(n,) the average code of any subtree (a node of any hierarchy, e.g. the data set's own
    hierarchy shown in the app), comparable with ``ShapeCodes.subtree_codes``."""
    from ..hierarchy import Hierarchy
    from .descriptors import encode_hierarchies

    h = node if isinstance(node, Hierarchy) else Hierarchy(node)
    _, _, _, subs, _, _ = encode_hierarchies(model, [h])
    return subs[0][-1]


def row_for_parts(codes: ShapeCodes, pos: int, parts) -> int:
    """The node of shape ``pos``'s inferred hierarchy whose parts best match ``parts`` (highest
    Jaccard overlap; ties: the smaller subtree) — maps a selection in the app to a query row."""
    want = frozenset(int(p) for p in parts)
    if not want:
        raise EvaluationError("select at least one part to find similar subtrees")
    best, best_key = None, None
    for r in codes.rows_of(pos):
        have = codes.node_parts[r]
        j = len(have & want) / len(have | want)
        key = (j, -len(have))
        if best_key is None or key > best_key:
            best, best_key = r, key
    return int(best)


def find_similar_subtrees(codes: ShapeCodes, query, k: int = 10, same_category: bool = True,
                          include_leaves: bool = False, query_shape: int | None = None,
                          only_leaves: bool = False) -> list[SubtreeMatch]:
    """The ``k`` subtrees of other shapes nearest to ``query``: a node row of ``codes`` or an
    (n,) descriptor (then ``query_shape``, a position, says which shape to exclude and whose
    category to search). Sorted by increasing distance. ``only_leaves``: single parts only."""
    if np.ndim(query) == 0:
        row = int(query)
        q = codes.subtree_codes[row]
        pos = int(codes.node_shape[row])
    else:
        q = np.asarray(query, dtype=np.float32).reshape(-1)
        pos = query_shape
    cand = subtree_rows(codes, include_leaves=include_leaves or only_leaves)
    if only_leaves:
        cand = cand[codes.node_types[cand] == 0]
    if pos is not None:
        cand = cand[codes.node_shape[cand] != pos]
        if same_category:
            cats = np.array(codes.categories)
            cand = cand[cats[codes.node_shape[cand]] == codes.categories[pos]]
    if not len(cand):
        return []
    d = cdist(q[None], codes.subtree_codes[cand])[0]
    order = np.argsort(d, kind="stable")[:k]
    out = []
    for o in order:
        r = int(cand[o])
        p = int(codes.node_shape[r])
        out.append(SubtreeMatch(int(codes.indices[p]), p, r, codes.node_parts[r], codes.row_labels(r), float(d[o])))
    return out


def similar_to_selection(codes: ShapeCodes, pos: int, parts, k: int = 10, same_category: bool = True,
                         include_leaves: bool | None = None) -> tuple[int, list[SubtreeMatch]]:
    """The app's "Find similar": parts selected in shape ``pos`` → (the inferred node row used as
    the query, its ``k`` nearest subtrees in other shapes). ``include_leaves`` None: a query that
    is a single part (a leaf) is matched with single parts, any other with subtrees of two or more
    parts. A
    selection that maps to the root (the whole shape) gets no matches: the whole shape's nearest
    shapes are :func:`~core.evaluation.retrieval.query_shape`'s."""
    row = row_for_parts(codes, pos, parts)
    if row == codes.root_row(pos):
        return row, []
    if include_leaves is None:
        leaf = int(codes.node_types[row]) == 0
        return row, find_similar_subtrees(codes, row, k, same_category=same_category, only_leaves=leaf)
    return row, find_similar_subtrees(codes, row, k, same_category=same_category, include_leaves=include_leaves)


def precision_at_k(hits: np.ndarray, ks=(1, 5, 10)) -> dict[int, float]:
    """hits (Q, K) bool, each row a query's ranked results → {k: mean fraction of hits in the top k}."""
    hits = np.asarray(hits, bool)
    return {k: float(hits[:, :k].mean()) if len(hits) else float("nan") for k in ks}


def evaluate_partial(codes: ShapeCodes, ks=(1, 5, 10), include_leaves: bool = False) -> PartialResult:
    """precision@k of label-set matches (see the module docstring)."""
    if all(lab is None for lab in codes.labels):
        raise EvaluationError("partial matching needs per-part semantic labels; this data set has none")
    rows = subtree_rows(codes, include_leaves=include_leaves)
    rows = rows[[codes.labels[int(codes.node_shape[r])] is not None for r in rows]]
    label_id: dict[frozenset, int] = {}
    lab = np.array([label_id.setdefault(codes.row_labels(r), len(label_id)) for r in rows])
    shape = codes.node_shape[rows]
    cats = np.array(codes.categories)[shape]
    kmax = max(ks)
    per, all_hits = {}, []
    for c in sorted(set(cats.tolist())):
        sel = np.nonzero(cats == c)[0]
        if len(set(shape[sel].tolist())) < 2:
            continue
        x = codes.subtree_codes[rows[sel]]
        hits = []
        for b in range(0, len(sel), QUERY_BLOCK):
            qb = np.arange(b, min(b + QUERY_BLOCK, len(sel)))
            d = cdist(x[qb], x)
            d[shape[sel][qb][:, None] == shape[sel][None, :]] = np.inf
            kk = min(kmax, len(sel) - 1)
            # a full stable sort, not a partition: at equal distances the lower row comes first, as
            # find_similar_subtrees ranks them, whatever the order the shapes came in
            top = np.argsort(d, axis=1, kind="stable")[:, :kk]
            valid = np.isfinite(np.take_along_axis(d, top, 1))
            h = (lab[sel][top] == lab[sel][qb][:, None]) & valid
            if h.shape[1] < kmax:  # fewer candidates than k: the missing ranks are misses
                h = np.hstack([h, np.zeros((len(h), kmax - h.shape[1]), bool)])
            hits.append(h)
        h = np.concatenate(hits)
        all_hits.append(h)
        per[c] = {f"precision_at_{k}": v for k, v in precision_at_k(h, ks).items()} | {"queries": int(len(h))}
    if not per:
        raise EvaluationError("partial matching needs at least two labelled shapes in a category")
    precision = {k: float(np.mean([p[f"precision_at_{k}"] for p in per.values()])) for k in ks}
    micro = precision_at_k(np.concatenate(all_hits), ks)
    return PartialResult(tuple(ks), precision, micro, per, int(sum(p["queries"] for p in per.values())))


def partial_figure(codes: ShapeCodes, result: PartialResult):
    """A matplotlib Figure: precision@k per category (bars)."""
    from matplotlib.figure import Figure

    cats = list(result.per_category)
    fig = Figure(figsize=(1.6 + 1.3 * len(cats), 3.2))
    ax = fig.subplots()
    w = 0.8 / len(result.ks)
    for j, k in enumerate(result.ks):
        ax.bar(np.arange(len(cats)) + j * w, [result.per_category[c][f"precision_at_{k}"] for c in cats], w,
               label=f"P@{k}")
    ax.set_xticks(np.arange(len(cats)) + w * (len(result.ks) - 1) / 2, cats)
    ax.set_ylim(0, 1)
    ax.set_ylabel("precision")
    ax.legend(fontsize=8)
    ax.set_title("Partial structure matching")
    fig.tight_layout()
    return fig
