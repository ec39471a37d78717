"""A plain per-node recursive evaluation of the same model and losses.

The correctness reference for the batched engine (tests compare the two) and the baseline of
``benchmarks/ae_bench.py``. Never used for training.
"""
from __future__ import annotations

import numpy as np
import torch
from torch.nn import functional as F

from ..hierarchy import Hierarchy, NodeType
from .config import LossWeights
from .grassae import GrassAE
from .params import box_to_param, symmetry_to_param


def _encode(model: GrassAE, node, codes: dict):
    if node.type is NodeType.BOX:
        c = model.box_enc(torch.tensor(box_to_param(node.box), dtype=torch.float32)[None])
    elif node.type is NodeType.ADJ:
        c = model.adj_enc(torch.cat([_encode(model, node.left, codes), _encode(model, node.right, codes)], 1))
    else:
        p = torch.tensor(symmetry_to_param(node.symmetry), dtype=torch.float32)[None]
        c = model.sym_enc(torch.cat([_encode(model, node.child, codes), p], 1))
    codes[id(node)] = c
    return c


def _decode(model: GrassAE, node, code, w: float, acc: dict):
    t = torch.tensor([int(node.type)])
    acc["ce"].append(w * F.cross_entropy(model.node_cls(code), t))
    acc["ce_w"] += w
    if node.type is NodeType.BOX:
        target = torch.tensor(box_to_param(node.box), dtype=torch.float32)[None]
        acc["box"].append(w * ((model.box_dec(code) - target) ** 2).sum())
        acc["box_w"] += w
    elif node.type is NodeType.ADJ:
        out = model.adj_dec(code)
        _decode(model, node.left, out[:, : model.n], w, acc)
        _decode(model, node.right, out[:, model.n:], w, acc)
    else:
        child, param = model.split_sym(model.sym_dec(code))
        target = torch.tensor(symmetry_to_param(node.symmetry), dtype=torch.float32)[None]
        acc["sym"].append(w * ((param - target) ** 2).sum())
        acc["sym_w"] += w
        _decode(model, node.child, child, w, acc)


def reference_loss(model: GrassAE, trees: list[Hierarchy], weights: LossWeights, subtrees: bool = True) -> dict:
    """The batched ``GrassAE.loss(..., sample=False)``, one node at a time."""
    acc = {"box": [], "sym": [], "ce": [], "box_w": 0.0, "sym_w": 0.0, "ce_w": 0.0}
    kls = []
    for h in trees:
        codes: dict = {}
        root_code = _encode(model, h.root, codes)
        mu, logvar = model.latent(root_code)
        kls.append(-0.5 * torch.sum(1 + logvar - mu**2 - logvar.exp()))
        _decode(model, h.root, model.root_dec(mu), 1.0, acc)
        if subtrees:
            for n in h.post_order()[:-1]:
                if n.type is not NodeType.BOX:
                    _decode(model, n, codes[id(n)], weights.subtree, acc)
    out = {"box": torch.stack(acc["box"]).sum() / acc["box_w"],
           "symmetry": torch.stack(acc["sym"]).sum() / acc["sym_w"] if acc["sym"] else torch.zeros(()),
           "node_type": torch.stack(acc["ce"]).sum() / acc["ce_w"],
           "kl": torch.stack(kls).mean()}
    out["total"] = (weights.box * out["box"] + weights.symmetry * out["symmetry"]
                    + weights.node_type * out["node_type"] + weights.kl * out["kl"])
    return out


def reference_epoch(model: GrassAE, trees: list[Hierarchy], weights: LossWeights, opt, batch_size: int,
                    rng: np.random.Generator) -> None:
    """One training epoch with the per-node implementation (for timing)."""
    order = rng.permutation(len(trees))
    for k in range(0, len(order), batch_size):
        loss = reference_loss(model, [trees[i] for i in order[k:k + batch_size]], weights)["total"]
        opt.zero_grad()
        loss.backward()
        opt.step()
