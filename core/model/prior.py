"""Node-code prior for hierarchy inference: merge into substructures the training shapes share.

The greedy search scores a merge by how well the model reconstructs the result, and on a data set
of many similar shapes the winning merge often differs between shapes by near-ties. A
:class:`NodePrior` is the bank of internal-node codes of the hierarchies inferred for the
checkpoint's training shapes. During inference a candidate merge also pays ``weight`` times the
mean L2 distance of its node's code to its ``neighbours`` nearest codes in the bank, so that, among
merges that reconstruct about as well, the search takes the one that forms a substructure common
in the training shapes. No label is used: the bank is only the model's own codes.

:func:`build_prior` co-infers: round 1 infers the training shapes without a prior, each further
round with the prior of the round before; the last round's nodes are the bank. ``grass train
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

PRIOR_FORMAT = "grass-node-prior/1"


class PriorError(GrassError, ValueError):
    """A node-prior file is missing, malformed, or was built for another checkpoint."""


@dataclass(repr=False)
class NodePrior:
    """``codes`` (N, n): the bank of internal-node codes; ``neighbours``: k of the k-NN distance;
    ``weight``: what one unit of that distance adds to a forest's score (summed reconstruction
    error); ``model_digest``: SHA-1 of the checkpoint the codes come from; ``info``: how it was
    built (rounds, shapes, data set)."""

    codes: np.ndarray
    neighbours: int = 10
    weight: float = 1.0
    model_digest: str = ""
    info: dict | None = None

    def __post_init__(self):
        c = np.asarray(self.codes, dtype=np.float32)
        if c.ndim != 2 or len(c) == 0:
            raise PriorError(f"a node prior needs a non-empty (N, n) array of codes, got shape {c.shape}")
        if not np.isfinite(c).all():
            raise PriorError("the node prior's codes have non-finite values (NaN or inf); rebuild it")
        if int(self.neighbours) < 1:
            raise PriorError(f"neighbours must be at least 1, got {self.neighbours}")
        if not np.isfinite(self.weight) or self.weight < 0:
            raise PriorError(f"weight must be a finite number ≥ 0, got {self.weight}")
        self.codes = c
        self.neighbours = int(min(int(self.neighbours), len(c)))
        self.weight = float(self.weight)
        self._index = None
        h = hashlib.sha1(self.codes.tobytes())  # once: the codes and settings do not change afterwards
        h.update(f"{self.neighbours}/{self.weight!r}/{self.model_digest}".encode())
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
        return {**(self.info or {}), "nodes": int(len(self.codes)), "neighbours": self.neighbours,
                "weight": self.weight, "digest": self.digest}

    def distance(self, codes: np.ndarray) -> np.ndarray:
        """(M,) mean L2 distance of each code (M, n) to its ``neighbours`` nearest bank codes."""
        codes = np.asarray(codes, dtype=np.float32)
        if codes.ndim != 2 or codes.shape[1] != self.code_size:
            raise PriorError(f"codes of size {codes.shape[-1]} do not match the prior's {self.code_size}")
        import torch

        if self._index is None:  # brute force in torch (the search's own thread pool), once per search step
            bank = torch.from_numpy(self.codes).double()
            self._index = (bank, (bank * bank).sum(1))
        bank, sq = self._index
        c = torch.from_numpy(codes).double()
        d2 = ((c * c).sum(1)[:, None] + sq[None, :] - 2.0 * (c @ bank.T)).clamp_(min=0.0)
        near = torch.topk(d2, self.neighbours, dim=1, largest=False).values
        return near.sqrt().mean(1).numpy()

    def penalty(self, codes: np.ndarray) -> np.ndarray:
        """(M,) what forming nodes with these codes adds to a forest's score."""
        return self.weight * self.distance(codes)


def prior_path(model_path: str | Path) -> Path:
    """Where a checkpoint's node prior lives: beside it, ``X.pt`` → ``X.prior.npz``."""
    p = Path(model_path)
    return p.with_name(p.stem + ".prior.npz")


def save_prior(prior: NodePrior, path: str | Path) -> None:
    """Write atomically (temp file, then rename)."""
    meta = {"format": PRIOR_FORMAT, "neighbours": prior.neighbours, "weight": prior.weight,
            "model_digest": prior.model_digest, "info": prior.info or {}}
    try:
        text = json.dumps(meta)
    except (TypeError, ValueError) as e:
        raise PriorError(f"the node prior's info cannot be stored as JSON ({e})") from None
    with atomic_path(path, suffix=".npz") as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, codes=prior.codes, meta=np.array(text))


def load_prior(path: str | Path, model_path: str | Path | None = None, code_size: int | None = None) -> NodePrior:
    """The prior stored at ``path``; PriorError when it is missing or malformed, when
    ``model_path`` is given and the prior was built from another checkpoint, or when its codes do
    not have ``code_size`` entries."""
    path = Path(path)
    if not path.is_file():
        raise PriorError(f"{path}: node prior not found (build one with: grass train prior --model CKPT)")
    try:
        with np.load(path, allow_pickle=False) as z:
            codes = np.array(z["codes"])
            meta = json.loads(str(z["meta"]))
    except Exception as e:
        raise PriorError(f"{path}: not a node-prior file ({type(e).__name__}: {e})") from None
    if not isinstance(meta, dict) or meta.get("format") != PRIOR_FORMAT:
        raise PriorError(f"{path}: not a node-prior file (format {meta.get('format') if isinstance(meta, dict) else None!r}, "
                         f"expected {PRIOR_FORMAT!r})")
    try:
        prior = NodePrior(codes, int(meta["neighbours"]), float(meta["weight"]), str(meta["model_digest"]),
                          dict(meta.get("info") or {}))
    except PriorError as e:
        raise PriorError(f"{path}: {e}") from None
    except Exception as e:  # missing keys, wrong types, values out of range
        raise PriorError(f"{path}: malformed node-prior metadata ({type(e).__name__}: {e})") from None
    if model_path is not None and prior.model_digest != file_digest(model_path):
        raise PriorError(f"{path}: this node prior was built for another checkpoint than {model_path}; "
                         f"rebuild it with: grass train prior --model {model_path}, or pass --prior none")
    if code_size is not None and prior.code_size != code_size:
        raise PriorError(f"{path}: the prior's codes have {prior.code_size} entries, the model's {code_size}")
    return prior


def default_prior(model_path: str | Path | None) -> NodePrior | None:
    """The prior beside the checkpoint (:func:`prior_path`) when there is one, else None.
    A prior file that is there but does not load (or belongs to another checkpoint) raises."""
    if model_path is None:
        return None
    p = prior_path(model_path)
    return load_prior(p, model_path) if p.is_file() else None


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


def build_prior(model, layouts: list, model_path: str | Path, rounds: int = 2, neighbours: int = 10,
                weight: float = 1.0, search: dict | None = None, info: dict | None = None,
                progress: Callable[[int, int, int], None] | None = None) -> NodePrior:
    """Co-infer the hierarchies of ``layouts`` (``(boxes, adjacency, symmetries)`` per training
    shape) for ``rounds`` rounds (the first without a prior, each next one with the prior of the
    round before) and return the prior of the last round's nodes. ``search``: further keyword
    arguments of :func:`~core.model.infer.infer_hierarchy` (default: the greedy search). Shapes
    whose inference fails are skipped; PriorError when none is left. ``progress(round, done, total)``."""
    from .infer import infer_hierarchy

    if rounds < 1:
        raise PriorError(f"rounds must be at least 1, got {rounds}")
    if not layouts:
        raise PriorError("no shapes to build a node prior from")
    search = {"beam": 1} | dict(search or {})
    digest = file_digest(model_path)
    prior = None
    for r in range(1, rounds + 1):
        trees = []
        for k, (boxes, adj, syms) in enumerate(layouts):
            try:
                trees.append(infer_hierarchy(model, boxes, adj, syms, prior=prior, **search).hierarchy)
            except GrassError:
                pass
            if progress:
                progress(r, k + 1, len(layouts))
        codes = _internal_codes(model, trees)
        if not len(codes):
            raise PriorError("no training shape could be inferred into a hierarchy with internal nodes")
        prior = NodePrior(codes, neighbours, weight, digest,
                          (info or {}) | {"rounds": r, "shapes": len(trees)})
    return prior
