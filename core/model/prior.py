"""Node-code prior for hierarchy inference: merge into substructures the training shapes share.

The greedy search scores a merge by how well the model reconstructs the result, and on a data set
of many similar shapes the winning merge often differs between shapes by near-ties. A
:class:`NodePrior` is the bank of internal-node codes of the hierarchies inferred for the
checkpoint's training shapes, read as a density: a Gaussian kernel density estimate with bandwidth
σ. During inference a candidate merge also pays ``weight`` times its node code's negative log
density under the bank (``-log mean_j exp(-|c - b_j|² / 2σ²)``, ≥ 0), so that, among merges that
reconstruct about as well, the search takes the one that forms a substructure *frequent* in the
training shapes. No label is used: the bank is only the model's own codes.

:func:`build_prior` co-infers: round 1 infers the training shapes without a prior, each further
round with the prior of the round before. Because the density rewards what is frequent, the
rounds drift towards one way of grouping per kind of substructure (rich get richer). The bandwidth
is annealed: it starts wide (4 × the median distance of a round-1 node code to its 10 nearest), so
that near-equal alternatives fall into one mode, and narrows by 0.5 of that unit per round. After
the rounds (4 by default), sequential sweeps re-infer one shape at a time against the other
shapes' current nodes (at 2 ×), each next shape seeing the changes made before it, until a sweep
changes nothing: a fixed point of the co-inference, which the synchronous rounds, pulling every
shape back to its own last hierarchy, swing around. The nodes left are the bank. ``grass train
prior`` runs it and writes the bank beside the checkpoint (:func:`prior_path`), which the §7
evaluations and the app's Retrieval tab then use by default.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from ..atomic import atomic_path
from ..digest import file_digest
from ..errors import GrassError

PRIOR_FORMAT = "grass-node-prior/2"  # /1: the k-nearest-neighbour prior of an earlier build
#: build_prior's defaults (``grass train prior``'s): synchronous rounds, then at most SWEEPS
#: sequential sweeps, each nat of negative log density weighted WEIGHT.
ROUNDS, SWEEPS, WEIGHT = 4, 8, 0.5


class PriorError(GrassError, ValueError):
    """A node-prior file is missing, malformed, or was built for another checkpoint."""


@dataclass(repr=False)
class NodePrior:
    """``codes`` (N, n): the bank of internal-node codes; ``bandwidth``: σ of the Gaussian kernel,
    in code units; ``weight``: what one nat of negative log density adds to a forest's score
    (summed reconstruction error); ``model_digest``: SHA-1 of the checkpoint the codes come from;
    ``info``: how it was built (rounds, shapes, data set, bandwidth schedule)."""

    codes: np.ndarray
    bandwidth: float = 0.2
    weight: float = 0.5
    model_digest: str = ""
    info: dict | None = None

    def __post_init__(self):
        c = np.asarray(self.codes, dtype=np.float32)
        if c.ndim != 2 or len(c) == 0:
            raise PriorError(f"a node prior needs a non-empty (N, n) array of codes, got shape {c.shape}")
        if not np.isfinite(c).all():
            raise PriorError("the node prior's codes have non-finite values (NaN or inf); rebuild it")
        if not (np.isfinite(self.bandwidth) and self.bandwidth > 0):
            raise PriorError(f"bandwidth must be a finite number > 0, got {self.bandwidth}")
        if not np.isfinite(self.weight) or self.weight < 0:
            raise PriorError(f"weight must be a finite number ≥ 0, got {self.weight}")
        self.codes = c
        self.bandwidth = float(self.bandwidth)
        self.weight = float(self.weight)
        self._index = None
        self.source: str | None = None  # the file it was read from, named in its errors (load_prior)
        h = hashlib.sha1(self.codes.tobytes())  # once: the codes and settings do not change afterwards
        h.update(f"{self.bandwidth!r}/{self.weight!r}/{self.model_digest}".encode())
        self._digest = h.hexdigest()[:16]

    @property
    def code_size(self) -> int:
        return int(self.codes.shape[1])

    @property
    def digest(self) -> str:
        """Content digest (codes and settings): what caches key a search with this prior by."""
        return self._digest

    def __repr__(self) -> str:  # stable, short: search settings are keyed by their repr
        return f"NodePrior({self.digest})"

    def describe(self) -> dict:
        """JSON-able summary (what the evaluations report as their search's prior)."""
        return {**(self.info or {}), "nodes": int(len(self.codes)), "bandwidth": self.bandwidth,
                "weight": self.weight, "digest": self.digest}

    def _squared_distances(self, codes: np.ndarray):
        codes = np.asarray(codes, dtype=np.float32)
        if codes.ndim != 2 or codes.shape[1] != self.code_size:
            where = f"{self.source}: " if self.source else ""
            raise PriorError(f"{where}codes of shape {codes.shape} do not match the prior's (M, {self.code_size}): "
                             "the prior was built for a model of another code size; rebuild it with: "
                             "grass train prior --model CKPT, or pass --prior none")
        if self._index is None:  # brute force in torch (the search's own thread pool), once per search step
            self._index = _bank_index(self.codes)
        return _squared_distances(codes, *self._index)

    def nll(self, codes: np.ndarray, exclude: tuple[int, int] | None = None) -> np.ndarray:
        """(M,) negative log kernel density of each code (M, n) under the bank, in nats (≥ 0);
        ``exclude`` (lo, hi): under the bank less its rows lo:hi (at least one row must be left)."""
        import torch

        n = len(self.codes)
        if exclude is not None:
            lo, hi = (int(x) for x in exclude)
            if not 0 <= lo <= hi <= n or hi - lo >= n:
                raise PriorError(f"cannot leave out rows {lo}:{hi} of a bank of {n} codes (at least one must stay)")
        logits = -self._squared_distances(codes) / (2.0 * self.bandwidth ** 2)
        if exclude is not None:
            logits[:, lo:hi] = -np.inf
            n -= hi - lo
        log_mean = torch.logsumexp(logits, dim=1) - np.log(n)
        return (-log_mean).clamp_(min=0.0).numpy()

    def penalty(self, codes: np.ndarray, exclude: tuple[int, int] | None = None) -> np.ndarray:
        """(M,) what forming nodes with these codes adds to a forest's score (``exclude``: as for
        :meth:`nll`)."""
        return self.weight * self.nll(codes, exclude)


def _bank_index(bank: np.ndarray):
    import torch

    b = torch.from_numpy(np.asarray(bank, dtype=np.float32)).double()
    return b, (b * b).sum(1)


def _squared_distances(codes: np.ndarray, bank, sq):
    """(M, N) squared L2 distances of codes (M, n) to an indexed bank (:func:`_bank_index`)."""
    import torch

    c = torch.from_numpy(np.asarray(codes, dtype=np.float32)).double()
    return ((c * c).sum(1)[:, None] + sq[None, :] - 2.0 * (c @ bank.T)).clamp_(min=0.0)


def median_knn_distance(codes: np.ndarray, k: int = 10, rows: int = 1000) -> float:
    """The median, over at most ``rows`` evenly spaced codes of the bank, of a code's mean
    distance to its ``k`` nearest bank codes (itself included): the bandwidth's unit."""
    import torch

    codes = np.asarray(codes, dtype=np.float32)
    step = max(1, -(-len(codes) // rows))
    d2 = _squared_distances(codes[::step], *_bank_index(codes))
    near = torch.topk(d2, min(k, len(codes)), dim=1, largest=False).values
    return float(np.median(near.sqrt().mean(1).numpy()))


def prior_path(model_path: str | Path) -> Path:
    """Where a checkpoint's node prior lives: beside it, ``X.pt`` → ``X.prior.npz``."""
    p = Path(model_path)
    return p.with_name(p.stem + ".prior.npz")


def save_prior(prior: NodePrior, path: str | Path) -> None:
    """Write atomically (temp file, then rename)."""
    meta = {"format": PRIOR_FORMAT, "bandwidth": prior.bandwidth, "weight": prior.weight,
            "model_digest": prior.model_digest, "info": prior.info or {}}
    try:
        text = json.dumps(meta)
    except (TypeError, ValueError) as e:
        raise PriorError(f"the node prior's info cannot be stored as JSON ({e})") from None
    with atomic_path(path, suffix=".npz") as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, codes=prior.codes, meta=np.array(text))


def load_prior(path: str | Path, model_path: str | Path | None = None, code_size: int | None = None,
               model_digest: str | None = None) -> NodePrior:
    """The prior stored at ``path``; PriorError when it is missing or malformed, when
    ``model_path`` is given and the prior was built from another checkpoint (``model_digest``: the
    checkpoint's digest as it was loaded; default: the file's now), or when its codes do not have
    ``code_size`` entries."""
    path = Path(path)
    if not path.is_file():
        raise PriorError(f"{path}: node prior not found (build one with: grass train prior --model CKPT)")
    try:
        with np.load(path, allow_pickle=False) as z:
            codes = np.array(z["codes"])
            meta = json.loads(str(z["meta"]))
    except Exception as e:
        import zipfile

        if isinstance(e, ValueError) and "pickle" in str(e):  # numpy's advice to load it unsafely: never
            why = ("it holds Python objects, not a node prior's arrays (refused: loading them could run code)"
                   if zipfile.is_zipfile(path) else "not a numpy .npz archive")
        else:
            why = f"{type(e).__name__}: {e}"
        raise PriorError(f"{path}: not a node-prior file ({why}; grass train prior --model CKPT builds one)") from None
    if isinstance(meta, dict) and meta.get("format") == "grass-node-prior/1":
        raise PriorError(f"{path}: a k-nearest-neighbour node prior from an earlier build; rebuild it with: "
                         f"grass train prior --model CKPT, or pass --prior none")
    if not isinstance(meta, dict) or meta.get("format") != PRIOR_FORMAT:
        raise PriorError(f"{path}: not a node-prior file (format {meta.get('format') if isinstance(meta, dict) else None!r}, "
                         f"expected {PRIOR_FORMAT!r})")
    try:
        prior = NodePrior(codes, float(meta["bandwidth"]), float(meta["weight"]), str(meta["model_digest"]),
                          dict(meta.get("info") or {}))
    except PriorError as e:
        raise PriorError(f"{path}: {e}") from None
    except Exception as e:  # missing keys, wrong types, values out of range
        raise PriorError(f"{path}: malformed node-prior metadata ({type(e).__name__}: {e})") from None
    if model_path is not None and prior.model_digest != (model_digest or _digest_now(model_path, path)):
        raise PriorError(f"{path}: this node prior was built for another checkpoint than {model_path}; "
                         f"rebuild it with: grass train prior --model {model_path}, or pass --prior none")
    if code_size is not None and prior.code_size != code_size:
        raise PriorError(f"{path}: the prior's codes have {prior.code_size} entries, the model's {code_size}")
    prior.source = str(path)
    return prior


def default_prior(model_path: str | Path | None, model_digest: str | None = None) -> NodePrior | None:
    """The prior beside the checkpoint (:func:`prior_path`) when there is one, else None.
    A prior file that is there but does not load (or belongs to another checkpoint: ``model_digest``
    as for :func:`load_prior`) raises."""
    if model_path is None:
        return None
    p = prior_path(model_path)
    return load_prior(p, model_path, model_digest=model_digest) if p.is_file() else None


def _digest_now(model_path, prior_file) -> str:
    try:
        return file_digest(model_path)
    except OSError as e:
        raise PriorError(f"{prior_file}: cannot tell which checkpoint it belongs to: {model_path} cannot be read "
                         f"({e.strerror or e})") from None


def _internal_codes(model, hierarchies) -> np.ndarray:
    """The encoder codes of the internal (ADJ and SYM) nodes of the trees, batched."""
    from .plan import BOX, collate, plan_tree

    out = []
    for k in range(0, len(hierarchies), 256):
        plans = [plan_tree(h, subtrees=False) for h in hierarchies[k:k + 256]]
        _, codes = model.encode(collate(plans))
        types = np.concatenate([p.types for p in plans])
        out.append(codes[types != BOX])
    return np.concatenate(out) if out else np.zeros((0, model.n), np.float32)


def bandwidth_schedule(rounds: int, scales: tuple[float, float] = (4.0, 2.0), step: float = 0.5) -> list[float]:
    """The bandwidth, in units of :func:`median_knn_distance` of round 1's bank, of the prior made
    after each of the ``rounds`` rounds (the one after round r is what round r + 1 searches with;
    the last is the one kept): from ``scales[0]`` down (or up) by ``step`` per round to
    ``scales[1]``, then held."""
    a, b = float(scales[0]), float(scales[1])
    out = []
    for r in range(rounds):
        out.append(max(b, a - step * r) if a >= b else min(b, a + step * r))
    return out


def build_prior(model, layouts: list, model_path: str | Path, rounds: int = ROUNDS, weight: float = WEIGHT,
                scales: tuple[float, float] = (4.0, 2.0), search: dict | None = None, info: dict | None = None,
                progress: Callable[[int, int, int], None] | None = None, sweeps: int = SWEEPS,
                seed: int = 0) -> NodePrior:
    """Co-infer the hierarchies of ``layouts`` (``(boxes, adjacency, symmetries)`` per training
    shape) for ``rounds`` rounds (the first without a prior, each next one with the prior of the
    round before, its bandwidth by :func:`bandwidth_schedule`), then for at most ``sweeps``
    sequential sweeps (:func:`_sweep`: each shape in turn, in an order drawn with ``seed``,
    re-inferred against the other shapes' current nodes, with the bandwidth ``scales[1]``; they
    stop early once a sweep changes no hierarchy), and return the prior of the nodes that are left,
    with the last bandwidth searched with (the schedule's last without sweeps). ``search``: further
    keyword arguments of :func:`~core.model.infer.infer_hierarchy` (default: the greedy search).
    Shapes whose inference fails are skipped; PriorError when none is left. ``progress(step, done,
    total)``, step counting the rounds and then the sweeps."""
    from .infer import infer_hierarchy

    if rounds < 1:
        raise PriorError(f"rounds must be at least 1, got {rounds}")
    if sweeps < 0:
        raise PriorError(f"sweeps must be 0 or more, got {sweeps}")
    if not layouts:
        raise PriorError("no shapes to build a node prior from")
    if not all(np.isfinite(s) and s > 0 for s in scales):
        raise PriorError(f"bandwidth scales must be finite numbers > 0, got {scales}")
    search = {"beam": 1} | dict(search or {})
    digest = file_digest(model_path)
    sched = bandwidth_schedule(rounds, scales)
    prior, unit = None, None
    for r in range(1, rounds + 1):
        trees = []
        kept = []
        for k, (boxes, adj, syms) in enumerate(layouts):
            try:
                trees.append(infer_hierarchy(model, boxes, adj, syms, prior=prior, **search).hierarchy)
                kept.append(k)
            except GrassError:
                pass
            if progress:
                progress(r, k + 1, len(layouts))
        last = r == rounds
        if last and sweeps:  # the sweeps revise each shape's nodes on their own
            own = [_internal_codes(model, [t]) for t in trees]
            codes = np.concatenate(own) if own else np.zeros((0, model.n), np.float32)
        else:
            codes = _internal_codes(model, trees)
        if not len(codes):
            raise PriorError("no training shape could be inferred into a hierarchy with internal nodes")
        if unit is None:
            unit = median_knn_distance(codes)
            if not unit > 0:
                raise PriorError("the first round's node codes are all alike; no bandwidth can be set from them")
        if not last:
            prior = NodePrior(codes, sched[r - 1] * unit, weight)  # what round r + 1 searches with
    changed = []
    end = float(scales[1]) if sweeps else sched[-1]  # the sweeps search with the schedule's END
    if sweeps:
        rng = np.random.default_rng(seed)
        for s in range(sweeps):
            n = _sweep(model, [layouts[k] for k in kept], own, end * unit, weight, search, rng,
                       (lambda k, total, s=s: progress(rounds + s + 1, k, total)) if progress else None)
            changed.append(n)
            if n == 0:
                break
        codes = np.concatenate(own)
    # the prior kept: the last nodes, with the last bandwidth searched with
    return NodePrior(codes, end * unit, weight, digest,
                     (info or {}) | {"rounds": rounds, "shapes": len(trees), "bandwidth_unit": unit,
                                     "search": {k: v for k, v in search.items() if k != "prior"},
                                     "bandwidth_scales": [float(x) for x in scales],
                                     **({"sweeps": len(changed), "sweeps_changed": changed} if sweeps else {})})


def _sweep(model, layouts, own: list, bandwidth: float, weight: float, search: dict, rng,
           progress=None) -> int:
    """One sequential co-inference sweep: every shape, in a random order, re-inferred with the
    prior of the *other* shapes' current internal-node codes (``own``, one array per shape,
    updated in place), so that a shape is drawn to what the rest share, not to its own last
    hierarchy, and each next shape sees the changes made before it. How many hierarchies changed."""
    from .infer import infer_hierarchy

    changed = 0
    bank = _SweepBank(own, bandwidth, weight)
    order = rng.permutation(len(layouts))
    for done, k in enumerate(order, 1):
        others = bank.without(k)
        if others is not None:
            try:
                h = infer_hierarchy(model, *layouts[k], prior=others, **search).hierarchy
            except GrassError:
                h = None
            if h is not None:
                new = _internal_codes(model, [h])
                if new.shape != own[k].shape or not np.allclose(new, own[k], atol=1e-6):
                    changed += 1
                    bank.replace(k, new)
        if progress:
            progress(done, len(layouts))
    return changed


class _SweepBank:
    """The sweeps' bank: every shape's current nodes (``own``, one array per shape) as one
    :class:`NodePrior`; :meth:`without` gives shape k's prior, the density of the other shapes'
    nodes, by leaving k's rows out instead of copying the rest for every shape; :meth:`replace`
    swaps a shape's nodes (in ``own`` too), and the bank is rebuilt only then."""

    def __init__(self, own: list, bandwidth: float, weight: float):
        self.own, self.bandwidth, self.weight = own, float(bandwidth), float(weight)
        self._prior, self._stale = None, True

    def replace(self, k: int, codes: np.ndarray) -> None:
        self.own[k] = codes
        self._stale = True

    def without(self, k: int) -> "_LeaveOut | None":
        """The prior of every shape's nodes but k's; None when no other shape has any."""
        if self._stale:
            self._offsets = np.concatenate([[0], np.cumsum([len(c) for c in self.own])]).astype(int)
            rows = [c for c in self.own if len(c)]
            self._prior = NodePrior(np.concatenate(rows), self.bandwidth, self.weight) if rows else None
            self._stale = False
        lo, hi = int(self._offsets[k]), int(self._offsets[k + 1])
        if self._prior is None or len(self._prior.codes) == hi - lo:
            return None
        return _LeaveOut(self._prior, (lo, hi))


@dataclass(repr=False)
class _LeaveOut:
    """What the search asks of a prior (:meth:`penalty`): ``prior`` less its rows ``rows`` (lo, hi)."""

    prior: NodePrior
    rows: tuple[int, int]

    def penalty(self, codes: np.ndarray) -> np.ndarray:
        return self.prior.penalty(codes, self.rows)
