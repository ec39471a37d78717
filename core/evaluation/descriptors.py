"""Inferred hierarchies and node codes of many shapes at once, and their cache.

Every §7 experiment starts the same way: infer each shape's hierarchy from its flat parts (as a
user's segmented mesh would be), then encode every node of every inferred tree. Encoding is one
batched pass (:func:`~core.model.plan.collate` over many trees); inference is per shape (it is a
search). :class:`ShapeCodes` holds the results as flat arrays over all nodes of all shapes, so
retrieval, partial matching and consistency are array operations.

:func:`shape_codes` caches results per (model checkpoint content, data set content, selection)
in memory and, when a cache folder is given, on disk — safe to call from a worker thread.
"""
from __future__ import annotations

import hashlib
import pickle
import threading
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from ..atomic import atomic_path
from ..dataset import DataSet, Shape
from ..digest import file_digest, path_digest
from ..errors import GrassError
from ..hierarchy import Hierarchy
from ..model.evaluate import layout_of
from ..model.infer import InferredHierarchy, infer_hierarchy
from ..model.plan import collate, plan_tree

CACHE_VERSION = 1
ENCODE_BATCH = 256


class EvaluationError(GrassError, ValueError):
    """An evaluation cannot run on the given model / data (says what to change)."""


@dataclass
class ShapeCodes:
    """Inferred hierarchies and encoder codes of S shapes with N nodes in all (n = code size).

    Per shape (position ``pos`` in 0 … S−1):
      indices (S,) int — the shape's index in the data set; categories, subclasses, names: (S,)
      lists of str ("" when missing); labels: per shape the part labels or None;
      hierarchies: the inferred trees (leaves carry ``part``); root_codes (S, n) — the encoder's
      code of the root node; root_means (S, n) — the VAE mean of the root code;
      mean_codes (S, n) — the average of all node codes of the tree (the paper's descriptor).
    Per node (row ``r`` in 0 … N−1, each shape's nodes contiguous, in post-order, so a shape's
    root is its last row): node_offsets (S+1,); node_shape (N,) position of the node's shape;
      node_codes (N, n); subtree_codes (N, n) — the average code of the node's subtree;
      node_types (N,) 0 BOX / 1 ADJ / 2 SYM; node_depth (N,) root 0; node_parts: N frozensets of
      the input parts the node's subtree covers (a SYM node covers its images too).
    failed: (data-set index, reason) of shapes that could not be inferred (left out above).
    """

    indices: np.ndarray
    categories: list[str]
    subclasses: list[str]
    names: list[str]
    labels: list[list[str] | None]
    hierarchies: list[Hierarchy]
    root_codes: np.ndarray
    root_means: np.ndarray
    mean_codes: np.ndarray
    node_offsets: np.ndarray
    node_shape: np.ndarray
    node_codes: np.ndarray
    subtree_codes: np.ndarray
    node_types: np.ndarray
    node_depth: np.ndarray
    node_parts: list[frozenset]
    failed: list[tuple[int, str]] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.indices)

    def rows_of(self, pos: int) -> range:
        """The node rows of the shape at position ``pos`` (post-order; the last is the root)."""
        return range(int(self.node_offsets[pos]), int(self.node_offsets[pos + 1]))

    def root_row(self, pos: int) -> int:
        return int(self.node_offsets[pos + 1]) - 1

    def position(self, index: int) -> int:
        """Position of data-set shape ``index``; EvaluationError when it is not in the selection."""
        hit = np.nonzero(self.indices == index)[0]
        if not len(hit):
            raise EvaluationError(f"shape {index} is not among the {len(self)} shapes evaluated")
        return int(hit[0])

    def nodes(self, pos: int) -> list:
        """The hierarchy nodes of shape ``pos``, aligned with :meth:`rows_of`."""
        return self.hierarchies[pos].post_order()

    def node_row(self, pos: int, node) -> int:
        """The row of a node object of ``hierarchies[pos]``."""
        for r, n in zip(self.rows_of(pos), self.nodes(pos)):
            if n is node:
                return r
        raise EvaluationError("the node is not part of that shape's inferred hierarchy")

    def inferred(self, pos: int) -> InferredHierarchy:
        """The shape's hierarchy as :class:`~core.model.infer.InferredHierarchy`."""
        parts = {id(n): self.node_parts[r] for r, n in zip(self.rows_of(pos), self.nodes(pos))}
        return InferredHierarchy(self.hierarchies[pos], parts)

    def row_labels(self, r: int) -> frozenset:
        """The set of semantic labels of the parts under node row ``r`` (empty without labels)."""
        labels = self.labels[int(self.node_shape[r])]
        if labels is None:
            return frozenset()
        return frozenset(labels[p] for p in self.node_parts[r])


#: How the §7 evaluations (and the app's Retrieval tab) infer hierarchies: the paper's greedy
#: search, one forest kept and each merge scored by the forest's total reconstruction error. It
#: gives the most consistent hierarchies across shapes; the beam search that is
#: :func:`infer_hierarchy`'s default picks, per shape, the tree that reconstructs best, at the cost
#: of consistency (shipped model, default set: consistency 0.56 → 0.62, sub-class accuracy
#: 95.0% → 97.6% going from beam 8 to greedy; the two-step lookahead lowered consistency to 0.39).
#: ``symmetric``: Wang et al.'s M1 and M2 constrain the merges (a symmetric part is grouped with its
#: images, or assembled with another member of its group, before anything else; see the README's
#: "The symmetry-preserving search"), so that the hierarchies are symmetry hierarchies.
SEARCH = {"beam": 1, "symmetric": True}


def infer_shape(model, shape: Shape, search: dict | None = None) -> InferredHierarchy:
    """The inferred hierarchy of one shape's flat parts (its stored adjacency and symmetries),
    searched with ``search`` (keyword arguments of :func:`infer_hierarchy` over SEARCH's)."""
    if shape.parts is None:
        raise EvaluationError(f"shape {shape.name} has no flat parts to infer a hierarchy from")
    boxes, adj, syms = layout_of(shape)
    return infer_hierarchy(model, boxes, adj, syms, **search_settings(search))


def _tree_arrays(plan):
    """(T,) the depth of every node of one plan (post-order; the root, last, has depth 0)."""
    t = plan.n_nodes
    depth = np.zeros(t, np.int64)
    for i in range(t - 1, -1, -1):
        for c in (plan.left[i], plan.right[i]):
            if c >= 0:
                depth[c] = depth[i] + 1
    return depth


def encode_hierarchies(model, hierarchies: list[Hierarchy], batch_size: int = ENCODE_BATCH):
    """Batched encoding of whole trees.

    Returns (root_means (B, n), root_codes (B, n), node_codes list of (T_b, n) in post-order,
    subtree_codes list of (T_b, n), node_types list of (T_b,), node_depth list of (T_b,)).
    """
    plans = [plan_tree(h, subtrees=False) for h in hierarchies]
    means, roots, codes, subs, types, depths = [], [], [], [], [], []
    for k in range(0, len(plans), batch_size):
        chunk = plans[k:k + batch_size]
        b = collate(chunk)
        mu, c = model.encode(b)
        means.append(mu)
        roots.append(c[b.roots])
        off = 0
        for p in chunk:
            cc = c[off:off + p.n_nodes]
            off += p.n_nodes
            s = cc.astype(np.float64).copy()
            cnt = np.ones(p.n_nodes)
            for i in range(p.n_nodes):  # post-order: children are already summed
                for ch in (p.left[i], p.right[i]):
                    if ch >= 0:
                        s[i] += s[ch]
                        cnt[i] += cnt[ch]
            codes.append(cc)
            subs.append((s / cnt[:, None]).astype(np.float32))
            types.append(p.types.copy())
            depths.append(_tree_arrays(p))
    n = model.n
    cat = (lambda xs: np.concatenate(xs) if xs else np.zeros((0, n), np.float32))
    return cat(means), cat(roots), codes, subs, types, depths


def compute_codes(model, ds: DataSet, indices: list[int] | None = None,
                  progress: Callable[[int, int], None] | None = None, search: dict | None = None,
                  scorer=None) -> ShapeCodes:
    """Infer and encode the shapes ``indices`` of ``ds`` (default: all), searching with
    ``search`` (default SEARCH: no node prior, since a loaded model has no checkpoint file to find
    one beside; :func:`shape_codes` adds it) scored by ``scorer``'s reconstruction error (default: ``model``'s),
    encoding with ``model``. Shapes whose inference fails (no parts, disconnected parts) are
    listed in ``failed`` and left out."""
    idx = list(range(len(ds))) if indices is None else [int(i) for i in indices]
    kept, hs, parts_rows, failed = [], [], [], []
    for k, i in enumerate(idx):
        s = ds[i]
        try:
            inf = infer_shape(model if scorer is None else scorer, s, search)
        except GrassError as e:
            failed.append((i, str(e)))
        else:
            kept.append(i)
            hs.append(inf.hierarchy)
            parts_rows.append([inf.node_parts[id(n)] for n in inf.hierarchy.post_order()])
        if progress:
            progress(k + 1, len(idx))
    if not kept:
        raise EvaluationError("no shape of the selection could be inferred"
                              + (f" (first failure: shape {failed[0][0]}: {failed[0][1]})" if failed else ""))
    means, roots, codes, subs, types, depths = encode_hierarchies(model, hs)
    sizes = np.array([len(c) for c in codes])
    shapes = [ds[i] for i in kept]
    return ShapeCodes(
        indices=np.array(kept, np.int64),
        categories=[s.category or "" for s in shapes], subclasses=[s.subclass or "" for s in shapes],
        names=[s.name for s in shapes], labels=[list(s.labels) if s.labels is not None else None for s in shapes],
        hierarchies=hs, root_codes=roots, root_means=means,
        mean_codes=np.array([c.mean(0) for c in codes], np.float32),
        node_offsets=np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64),
        node_shape=np.repeat(np.arange(len(kept)), sizes),
        node_codes=np.concatenate(codes), subtree_codes=np.concatenate(subs),
        node_types=np.concatenate(types), node_depth=np.concatenate(depths),
        node_parts=[p for rows in parts_rows for p in rows], failed=failed)


# --- selection --------------------------------------------------------------------------------
def select_indices(ds: DataSet, per_category: int | None = None, categories: list[str] | None = None,
                   indices: list[int] | None = None) -> list[int]:
    """Shape indices: ``indices`` (default all), only ``categories`` if given, at most the first
    ``per_category`` of each category (the default data set cycles through sub-classes, so the
    first N are balanced)."""
    idx = list(range(len(ds))) if indices is None else list(indices)
    if categories:
        known = {s.category for s in ds}
        missing = [c for c in categories if c not in known]
        if missing:
            raise EvaluationError(f"no shapes of categories {missing} in the data set "
                                  f"(it has {sorted(c for c in known if c)})")
        idx = [i for i in idx if ds[i].category in set(categories)]
    if per_category is not None:
        if per_category < 1:
            raise EvaluationError("--per-category must be at least 1")
        seen: dict[str, int] = {}
        out = []
        for i in idx:
            c = ds[i].category or ""
            if seen.get(c, 0) < per_category:
                seen[c] = seen.get(c, 0) + 1
                out.append(i)
        idx = out
    if not idx:
        raise EvaluationError("the selection of shapes is empty")
    return idx


# --- cache ------------------------------------------------------------------------------------
def _code_version() -> str:
    """Digest of the code that produces cached values (inference, encoding, hierarchies, the
    retrieval results and this module), so that changed code never serves stale results from a
    disk cache."""
    from .. import hierarchy
    from ..model import grassae, infer, params, plan, prior, train
    from ..structure import synthesis  # the merge options inference searches
    from . import d2, retrieval  # the cached retrieval results

    mods = (infer, grassae, plan, params, prior, train, hierarchy, synthesis, retrieval, d2)
    return "".join(file_digest(m.__file__) for m in mods) + file_digest(__file__)


def search_settings(search: dict | None = None) -> dict:
    """``search`` (keyword arguments of :func:`infer_hierarchy`) completed with SEARCH; raises
    EvaluationError for an unknown keyword."""
    known = {"score", "beam", "lookahead", "pick", "singletons", "prior", "symmetric"}
    out = dict(SEARCH) | dict(search or {})
    bad = sorted(set(out) - known)
    if bad:
        raise EvaluationError(f"unknown search settings {bad}; known: {sorted(known)}")
    return out


def resolved_search(search: dict | None, checkpoint: str | Path, model_digest: str | None = None) -> dict:
    """:func:`search_settings`, with the node prior beside ``checkpoint`` (the one that scores the
    search; :func:`~core.model.prior.default_prior`, ``model_digest``: the checkpoint's as it was
    loaded) unless ``search`` says ``"prior"``."""
    search = dict(search or {})
    if "prior" not in search:
        from ..model.prior import default_prior

        search["prior"] = default_prior(checkpoint, model_digest)
    return search_settings(search)


def cache_key(model_path: str | Path, data_path: str | Path, indices: list[int] | None, what: str = "codes",
              search: dict | None = None, scorer_path: str | Path | None = None,
              model_digest: str | None = None, data_digest: str | None = None) -> str:
    """The key of a cached result: what it is, the code version, the search settings, the
    scorer's and the model's content (``model_digest``: the digest of the checkpoint as it was
    loaded, when the caller computes with an already loaded model; default: the file's now) and
    the data set's (``data_digest``: as it was loaded, :attr:`DataSet.digest`; default: the file's or
    folder's now, see :func:`~core.digest.path_digest`) and the selection."""
    h = hashlib.sha1()
    h.update(f"{what}/{CACHE_VERSION}/{_code_version()}/".encode())
    h.update(repr(sorted(search_settings(search).items())).encode())
    if scorer_path is not None:
        h.update(f"scorer/{file_digest(scorer_path)}/".encode())
    h.update((model_digest or file_digest(model_path)).encode())
    if data_digest is None:
        try:
            data_digest = path_digest(data_path)
        except OSError as e:
            raise EvaluationError(f"{data_path}: the data set cannot be read ({e.strerror or e}); "
                                  "open it again") from None
    h.update(data_digest.encode())
    h.update(repr(None if indices is None else list(map(int, indices))).encode())
    return h.hexdigest()[:20]


class _CacheUnpickler(pickle.Unpickler):
    """Reads a cache file, refusing any global but numpy arrays, plain containers and GRASS
    Studio's own classes (classes only, never its functions): a cache folder handed on by someone
    else can then rebuild data but not run code."""

    _BUILTINS = frozenset({"set", "frozenset", "dict", "list", "tuple", "int", "float", "complex", "str", "bytes",
                           "bytearray", "bool", "slice", "range", "object"})
    _NUMPY = frozenset({("numpy", "ndarray"), ("numpy", "dtype"), ("numpy.core.multiarray", "_reconstruct"),
                        ("numpy._core.multiarray", "_reconstruct"), ("numpy.core.multiarray", "scalar"),
                        ("numpy._core.multiarray", "scalar"), ("numpy.core.numeric", "_frombuffer"),
                        ("numpy._core.numeric", "_frombuffer")})

    def find_class(self, module: str, name: str):
        if "." in name:  # a dotted name walks attributes: core.x's "np.ctypeslib.ctypes.CDLL"
            raise pickle.UnpicklingError(f"a cache file may not hold {module}.{name}")
        if module == "builtins" and name in self._BUILTINS or (module, name) in self._NUMPY:
            return super().find_class(module, name)
        own = module == "core" or module.startswith("core.")
        if own or module == "numpy.dtypes":
            obj = super().find_class(module, name)
            # a class defined there, not one it imports (core modules import threading, pathlib, …)
            if isinstance(obj, type) and obj.__module__ == module:
                return obj
        raise pickle.UnpicklingError(f"a cache file may not hold {module}.{name}")


def _read_cache(path: Path):
    with open(path, "rb") as f:
        return _CacheUnpickler(f).load()


_memory: dict[str, object] = {}
_lock = threading.Lock()
_key_locks: dict[str, threading.Lock] = {}


def cached(key: str, compute: Callable[[], object], cache_dir: str | Path | None = None,
           expect: type | tuple[type, ...] = object):
    """The value for ``key`` from memory, else from ``cache_dir/key.pkl``, else ``compute()``
    (stored in both). One computation per key at a time across threads. A file that holds no
    ``expect`` (another kind of object under the key's name) is recomputed too."""
    with _lock:
        if key in _memory:
            return _memory[key]
        klock = _key_locks.setdefault(key, threading.Lock())
    with klock:
        with _lock:
            if key in _memory:
                return _memory[key]
        value = None
        path = Path(cache_dir) / f"{key}.pkl" if cache_dir else None
        if path is not None and path.is_file():
            try:
                value = _read_cache(path)
            except Exception:  # a stale, truncated or foreign cache file is recomputed (and replaced)
                value = None
            if not isinstance(value, expect):
                value = None
        if value is None:
            value = compute()
            if path is not None:
                try:
                    with atomic_path(path, suffix=".pkl") as tmp:
                        with open(tmp, "wb") as f:
                            pickle.dump(value, f, protocol=pickle.HIGHEST_PROTOCOL)
                except OSError as e:  # GrassWriteError: a read-only folder, a full disk: keep the result
                    warnings.warn(f"could not write the cache file {path} ({e}); the result is kept "
                                  "in memory for this session only", RuntimeWarning, stacklevel=2)
        with _lock:
            _memory[key] = value
        return value


def clear_memory_cache() -> None:
    with _lock:
        _memory.clear()


def shape_codes(model_path: str | Path, data_path: str | Path, indices: list[int] | None = None,
                cache_dir: str | Path | None = None, model=None, ds: DataSet | None = None,
                progress: Callable[[int, int], None] | None = None, search: dict | None = None,
                scorer_path: str | Path | None = None, scorer=None, model_digest: str | None = None) -> ShapeCodes:
    """:func:`compute_codes` for a checkpoint and a data-set file, cached per their contents, the
    selection, the search settings and the scorer checkpoint (``scorer_path``; default: the model
    scores its own search). ``model`` / ``ds`` / ``scorer``: already loaded objects for those
    paths (saves loading; ``model_digest``: the digest of ``model`` as loaded, see
    :func:`cache_key`). Unless ``search`` says ``"prior"`` (a NodePrior or None), the search
    uses the node prior beside the scoring checkpoint when there is one
    (:func:`~core.model.prior.default_prior`)."""
    search = resolved_search(search, scorer_path if scorer_path is not None else model_path,
                             None if scorer_path is not None else model_digest)
    key = cache_key(model_path, data_path, indices, search=search, scorer_path=scorer_path, model_digest=model_digest,
                    data_digest=None if ds is None else ds.digest)

    def compute():
        m = model
        if m is None:
            from ..model.train import load_model

            m, _ = load_model(model_path)
        d = ds
        if d is None:
            from ..formats import load_dataset

            d = load_dataset(data_path)
        sc = scorer
        if sc is None and scorer_path is not None:
            from ..model.train import load_model

            sc, _ = load_model(scorer_path)
        return compute_codes(m, d, indices, progress, search, sc)

    return cached(key, compute, cache_dir, expect=ShapeCodes)
