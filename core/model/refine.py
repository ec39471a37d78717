"""Test-time refinement of root codes: fit the code to the shape it encodes.

The encoder maps a hierarchy to its latent mean in one pass; for a shape unlike the training set
that mean is only approximately the code whose decoding reproduces the shape. Refinement keeps the
trained networks fixed and runs a few gradient steps on the codes alone, minimising the same
losses training minimises for the whole tree (leaf boxes, symmetry parameters — less a translation's
offset q, which decoding does not use — and node types of the teacher-forced decode along the
encoded hierarchy), starting from the encoder's mean. Every tree of
a batch is refined at once, and the node-type term keeps the free decode on the hierarchy's
topology. A small pull towards the starting code keeps codes from drifting where no loss looks.
"""
from __future__ import annotations

import contextlib
from dataclasses import dataclass
from typing import Callable

import numpy as np
import torch
from torch.nn import functional as F

from ..hierarchy import Hierarchy
from .config import LossWeights
from .grassae import GrassAE, box_error
from .plan import collate, plan_tree


@dataclass
class RefineSettings:
    steps: int = 100
    lr: float = 0.02
    anchor: float = 1e-3  # weight of ‖z − μ‖² per tree
    node_type: float = 0.05  # weight of the node-type cross entropy (mean per node)
    symmetry: float = 0.5
    box_frame: float = 1.0  # as the shipped models' box loss (LossWeights.box_frame)
    fold: float = 30.0  # extra weight of the 1/k entry: a fold off by one is a small squared error but a missing part


class _Adam:
    """Adam (Kingma & Ba; torch.optim.Adam's defaults: betas 0.9 / 0.999, eps 1e-8, no weight
    decay) on one tensor, the codes. Not torch.optim.Adam itself: the first optimizer a process
    makes imports torch._dynamo (about 1 s, holding the GIL for up to a quarter of a second at a
    time), which froze the app's window at its first fit of an end code. The test checks that the
    steps are torch.optim.Adam's."""

    def __init__(self, z: torch.Tensor, lr: float, betas=(0.9, 0.999), eps: float = 1e-8):
        self.z, self.lr, (self.b1, self.b2), self.eps = z, lr, betas, eps
        self.m = torch.zeros_like(z)
        self.v = torch.zeros_like(z)
        self.t = 0

    @torch.no_grad()
    def step(self) -> None:
        g = self.z.grad
        self.t += 1
        self.m.mul_(self.b1).add_(g, alpha=1 - self.b1)
        self.v.mul_(self.b2).addcmul_(g, g, value=1 - self.b2)
        m_hat = self.m / (1 - self.b1 ** self.t)
        v_hat = self.v / (1 - self.b2 ** self.t)
        self.z.sub_(self.lr * m_hat / (v_hat.sqrt() + self.eps))


def refine_codes(model: GrassAE, hierarchies: list[Hierarchy], settings: RefineSettings | None = None,
                 weights: LossWeights | None = None, lock=None,
                 check: Callable[[], None] | None = None) -> np.ndarray:
    """Refined root codes (B, n), one per hierarchy, as numpy. ``weights`` (the model's training
    loss weights) sets the box-error form when given. The model is not changed (gradients reach
    the codes only, and an evaluation-mode model stays as it is), so other threads may use it
    meanwhile: ``lock`` (a context manager, e.g. a threading.Lock) is held for each step alone,
    not for the whole fit; ``check()`` is called before every step (it may raise to stop)."""
    s = settings or RefineSettings()
    b = collate([plan_tree(h, subtrees=False) for h in hierarchies])
    frame = weights.box_frame if weights is not None else s.box_frame
    lock = contextlib.nullcontext() if lock is None else lock
    was_training = model.training
    if was_training:
        model.eval()
    try:
        with lock, torch.no_grad():
            codes = model.encode_nodes(b)
            mu, _ = model.latent(codes[b.roots])
        if s.steps <= 0:
            return mu.numpy()
        z = mu.clone().requires_grad_(True)
        opt = _Adam(z, s.lr)
        tree = torch.from_numpy(b.inst_tree)
        boxes_t = torch.from_numpy(b.boxes[b.inst_node[b.box_inst]])
        sym_t = torch.from_numpy(b.syms[b.inst_node[b.sym_inst_order]]) if len(b.sym_inst_order) else None
        if sym_t is not None:
            q_mask = torch.zeros_like(sym_t, dtype=torch.bool)
            q_mask[sym_t[:, 0] == 0.0, 4:7] = True
        types_t = torch.from_numpy(b.types[b.inst_node])
        n_leaf = torch.zeros(b.n_trees).index_add_(0, tree[b.box_inst], torch.ones(len(b.box_inst)))
        n_inst = torch.zeros(b.n_trees).index_add_(0, tree, torch.ones(len(tree)))
        best = z.detach().clone()
        best_loss = torch.full((b.n_trees,), np.inf)
        for step in range(s.steps + 1):
            if check is not None:
                check()
            with lock, torch.enable_grad():
                icodes = torch.zeros(len(b.inst_node), model.n)
                icodes[b.starts_root] = model.root_dec(z)
                sym_pred = model._decode_levels(b, icodes)
                per = torch.zeros(b.n_trees).index_add(
                    0, tree[b.box_inst], box_error(model.box_dec(icodes[b.box_inst]), boxes_t, frame))
                if sym_t is not None:
                    d2 = (sym_pred - sym_t) ** 2
                    d2 = d2.masked_fill(q_mask, 0.0)  # a translation's q: decoding ignores it (symmetry_score_error)
                    d2 = d2.sum(1) + s.fold * d2[:, 7]
                    per = per.index_add(0, tree[b.sym_inst_order], s.symmetry * d2)
                per = per / n_leaf.clamp(min=1)
                ce = F.cross_entropy(model.node_cls(icodes), types_t, reduction="none")
                per = per + s.node_type * torch.zeros(b.n_trees).index_add(0, tree, ce) / n_inst
                with torch.no_grad():  # keep each tree's best code so far (the loss is per tree)
                    better = per < best_loss
                    best[better] = z.detach()[better]
                    best_loss = torch.where(better, per.detach(), best_loss)
                if step == s.steps:
                    break
                loss = per.sum() + s.anchor * ((z - mu) ** 2).sum()
                z.grad = None
                loss.backward(inputs=[z])  # the codes' gradient only: no parameter's .grad is touched
                opt.step()
        return best.numpy()
    finally:
        if was_training:
            model.train(True)
