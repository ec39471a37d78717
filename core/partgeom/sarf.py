"""Structure-aware recursive features (SARF, §6): a part's context in its hierarchy as one
fixed-length vector — the autoencoder's codes of the part's leaf, of the leaf's parent and of the
root, concatenated (3n).

The codes are the encoder's (bottom-up) codes of the hierarchy, so one function serves every
hierarchy alike: a data-set shape's, an imported shape's, a decoded or sampled structure's.
"""
from __future__ import annotations

import numpy as np

from ..hierarchy import Hierarchy
from ..model.plan import BOX, collate, plan_tree

BATCH = 256  # trees per encoder batch


def sarf_features(ae, hierarchies: list[Hierarchy]) -> list[np.ndarray]:
    """Per hierarchy (L, 3n) float32: one row per leaf, in ``Hierarchy.leaves()`` order (post-order),
    [leaf code | parent code | root code]; a one-leaf hierarchy is its own parent and root."""
    out: list[np.ndarray] = []
    for k in range(0, len(hierarchies), BATCH):
        plans = [plan_tree(h, subtrees=False) for h in hierarchies[k:k + BATCH]]
        _, codes = ae.encode(collate(plans))
        off = 0
        for p in plans:
            c = codes[off:off + p.n_nodes]
            off += p.n_nodes
            t = p.n_nodes
            parent = np.full(t, t - 1, np.int64)  # the root (last in post-order) is its own parent
            for i in range(t):
                for ch in (p.left[i], p.right[i]):
                    if ch >= 0:
                        parent[ch] = i
            leaves = np.nonzero(p.types == BOX)[0]  # in post-order
            out.append(np.concatenate([c[leaves], c[parent[leaves]], np.repeat(c[t - 1:t], len(leaves), 0)],
                                      axis=1).astype(np.float32))
    return out
