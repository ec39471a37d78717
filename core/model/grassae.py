"""GRASS's recursive autoencoder (§4) with the VAE sampler (§5), batched over nodes and trees.

Modules (plain ``nn.Module``s; n = feature size, h = hidden size, m = 8):

* ``box_enc`` 12 → h → n, ``box_dec`` n → h → 12;
* ``adj_enc`` 2n → h → n, ``adj_dec`` n → h → 2n;
* ``sym_enc`` (n + m) → h → n, ``sym_dec`` n → h → (n + m) (tanh on the code part);
* ``node_cls`` n → h → 3 (BOX / ADJ / SYM);
* the sampler ``f_mu``, ``f_logvar`` n → h → n (encoder side) and ``root_dec`` n → n, which maps a
  latent sample into the decoders' code space;
* only in a generator tuned by the adversarial stage (``ModelConfig.sampler`` = k ≥ 1): ``sampler``
  k → h → n, the paper's f_l, which maps a draw of the prior N(0, I) to a latent code — z plus
  the network's output when k = n, the network's output for the draw's first k coordinates when
  k < n (a k-dimensional manifold of codes): :meth:`GrassAE.sample_latent`.

Codes pass through tanh; box and symmetry outputs are linear.
"""
from __future__ import annotations

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from ..errors import GrassError
# MAX_EXPANDED_BOXES: free decoding's most boxes per tree (nested symmetry groups multiply boxes, not
# nodes: 96 nodes with folds up to 12 could make tens of thousands), the limit of files too
from ..hierarchy import MAX_EXPANDED_BOXES, AdjNode, BoxNode, Hierarchy, SymNode
from .config import LossWeights, ModelConfig
from .params import MAX_DECODED_FOLD, decoded_folds, param_to_box, param_to_symmetry
from .plan import ADJ, BOX, SYM, Batch


def _shape_matrix(v: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(Σ |l_i| e_i e_iᵀ (K, 3, 3), frame penalty (K,)) of 12-D box rows: e_0, e_1 the
    Gram–Schmidt frame of the two stored axes, e_2 their cross product. The matrix is the same for
    every axis order and sign; the penalty keeps the raw axes near unit length and orthogonal."""
    a0, a1 = v[:, 6:9], v[:, 9:12]
    e0 = F.normalize(a0, dim=1, eps=1e-6)
    e1 = F.normalize(a1 - (a1 * e0).sum(1, keepdim=True) * e0, dim=1, eps=1e-6)
    e2 = torch.cross(e0, e1, dim=1)
    frame = torch.stack([e0, e1, e2], dim=1)  # (K, 3, 3), rows are axes
    m = torch.einsum("ki,kia,kib->kab", v[:, 3:6].abs(), frame, frame)
    pen = (a0.norm(dim=1) - 1) ** 2 + (a1.norm(dim=1) - 1) ** 2 + (a0 * a1).sum(1) ** 2
    return m, pen


def box_error(pred: torch.Tensor, target: torch.Tensor, frame_weight: float = 0.0) -> torch.Tensor:
    """Per box (K,): the squared error of the 12-D vectors, mixed (``frame_weight`` in [0, 1])
    with a frame-free error: squared center error plus the squared Frobenius distance of the shape
    matrices (for axis-aligned boxes with the same axes, the squared length error), which does not
    penalise the sign and order ambiguity of near-equal box axes."""
    plain = ((pred - target) ** 2).sum(1)
    if frame_weight <= 0:
        return plain
    mp, pen = _shape_matrix(pred)
    mt, _ = _shape_matrix(target)
    free = ((pred[:, :3] - target[:, :3]) ** 2).sum(1) + ((mp - mt) ** 2).sum((1, 2)) + 0.1 * pen
    return (1 - frame_weight) * plain + frame_weight * free


def symmetry_score_error(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Per SYM node (S,): the squared error of the 8-D parameters that decoding uses. A
    translation's q = (k − 1)·step is redundant — :func:`~core.model.params.param_to_symmetry`
    builds the group from the step and k — so it is left out for translations (type code 0);
    otherwise a model would be judged on a value that changes nothing it reconstructs."""
    d2 = (pred - target) ** 2
    translation = target[:, 0] == 0.0
    d2[translation, 4:7] = 0.0
    return d2.sum(1)


#: the longest extent of the default data set's shapes (centred, 1.4): the shipped model's scale
DEFAULT_SHAPE_EXTENT = 1.4


class CodeError(GrassError, ValueError):
    """A code cannot be decoded (non-finite values or wrong size)."""


def _mlp(i: int, h: int, o: int, out_act: bool) -> nn.Sequential:
    layers = [nn.Linear(i, h), nn.Tanh(), nn.Linear(h, o)]
    if out_act:
        layers.append(nn.Tanh())
    return nn.Sequential(*layers)


class GrassAE(nn.Module):
    def __init__(self, config: ModelConfig | None = None):
        super().__init__()
        self.config = c = config or ModelConfig()
        n, h, m = c.feature_size, c.hidden_size, c.symmetry_size
        self.box_enc = _mlp(12, h, n, True)
        self.box_dec = _mlp(n, h, 12, False)
        self.adj_enc = _mlp(2 * n, h, n, True)
        self.adj_dec = _mlp(n, h, 2 * n, True)
        self.sym_enc = _mlp(n + m, h, n, True)
        self.sym_dec = _mlp(n, h, n + m, False)  # [tanh(code) | symmetry parameters]
        self.node_cls = _mlp(n, h, 3, False)
        self.f_mu = _mlp(n, h, n, False)
        self.f_logvar = _mlp(n, h, n, False)
        self.root_dec = nn.Sequential(nn.Linear(n, n), nn.Tanh())
        self.sampler = _mlp(int(c.sampler), h, n, False) if c.sampler else None
        # the box-error form hierarchy inference scores with: the training loss's (load_model sets it
        # from the checkpoint's LossWeights.box_frame), so that a model trained frame-free is not
        # judged on the axis order and signs it was never asked to reproduce
        self.score_box_frame = 0.0
        # the size of the shapes it was trained on (their median longest extent; a checkpoint that
        # does not record it was trained on the default data set's, 1.4): inference searches
        # layouts of another unit at this size
        self.shape_extent = DEFAULT_SHAPE_EXTENT

    @property
    def n(self) -> int:
        return self.config.feature_size

    def split_sym(self, out: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return torch.tanh(out[:, : self.n]), out[:, self.n:]

    # --- encoding ------------------------------------------------------------------------------
    def encode_nodes(self, b: Batch) -> torch.Tensor:
        """Codes (N, n) of every node of the batch, level by level (one product per level/type)."""
        codes = torch.zeros(len(b.types), self.n)
        boxes = torch.from_numpy(b.boxes)
        syms = torch.from_numpy(b.syms)
        codes[b.box_nodes] = self.box_enc(boxes[b.box_nodes])
        for adj, left, right, sym, child in b.enc_levels:
            if len(adj):
                codes[adj] = self.adj_enc(torch.cat([codes[left], codes[right]], dim=1))
            if len(sym):
                codes[sym] = self.sym_enc(torch.cat([codes[child], syms[sym]], dim=1))
        return codes

    def sample_latent(self, z: torch.Tensor) -> torch.Tensor:
        """The latent codes that draws ``z`` (B, n) of the prior N(0, I) stand for: z itself, or,
        in a generator with a sampler (f_l), z + sampler(z), or sampler(z[:, :k]) for a sampler of
        k < n inputs."""
        if self.sampler is None:
            return z
        k = self.sampler[0].in_features
        return z + self.sampler(z) if k == self.n else self.sampler(z[:, :k])

    @torch.no_grad()
    def decode_samples(self, z) -> list[Hierarchy]:
        """Free decoding of draws ``z`` (B, n) of the prior, through the sampler if there is one
        (what sampling the generative model means); CodeError as :meth:`decode`."""
        return self.decode(self.sample_latent(self._codes(z)))

    def _codes(self, z) -> torch.Tensor:
        """``z`` as a float tensor (B, n); CodeError for another shape or non-finite values."""
        z = torch.as_tensor(np.asarray(z, dtype=np.float32))
        if z.ndim == 1:
            z = z[None]
        if z.ndim != 2 or z.shape[1] != self.n:
            raise CodeError(f"codes must have shape (B, {self.n}), got {tuple(z.shape)}")
        if not torch.isfinite(z).all():
            raise CodeError("codes have non-finite values (NaN or inf)")
        return z

    def latent(self, root_codes: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.f_mu(root_codes), self.f_logvar(root_codes).clamp(-12.0, 6.0)

    # --- teacher-forced decoding and the loss -----------------------------------------------------
    def _decode_levels(self, b: Batch, icodes: torch.Tensor) -> torch.Tensor:
        """Fill ``icodes`` (I, n) level by level from its start rows; returns the symmetry
        parameters predicted at SYM instances, in the order of ``b.sym_inst_order``."""
        params = []
        for adj_par, lk, rk, sym_par, sk in b.dec_levels:
            if len(adj_par):
                out = self.adj_dec(icodes[adj_par])
                icodes[lk] = out[:, : self.n]
                icodes[rk] = out[:, self.n:]
            if len(sym_par):
                code, param = self.split_sym(self.sym_dec(icodes[sym_par]))
                icodes[sk] = code
                params.append(param)
        return torch.cat(params) if params else torch.zeros(0, self.config.symmetry_size)

    def forward(self, b: Batch, weights: LossWeights) -> dict[str, torch.Tensor]:
        """The training losses of a batch (what DistributedDataParallel calls)."""
        return self.loss(b, weights)

    def loss(self, b: Batch, weights: LossWeights, sample: bool = True) -> dict[str, torch.Tensor]:
        codes = self.encode_nodes(b)
        mu, logvar = self.latent(codes[b.roots])
        z = mu + torch.randn_like(mu) * torch.exp(0.5 * logvar) if sample else mu
        icodes = torch.zeros(len(b.inst_node), self.n)
        icodes[b.starts_root] = self.root_dec(z)
        if len(b.starts_sub):
            icodes[b.starts_sub] = codes[b.inst_node[b.starts_sub]]
        sym_pred = self._decode_levels(b, icodes)
        w_inst = torch.from_numpy(np.where(b.inst_root, 1.0, weights.subtree).astype(np.float32))
        boxes_t = torch.from_numpy(b.boxes[b.inst_node[b.box_inst]])
        box_err = box_error(self.box_dec(icodes[b.box_inst]), boxes_t, weights.box_frame)
        wb = w_inst[b.box_inst]
        out = {"box": (wb * box_err).sum() / wb.sum()}
        if len(b.sym_inst_order):
            sp = sym_pred
            st = torch.from_numpy(b.syms[b.inst_node[b.sym_inst_order]])
            ws = w_inst[b.sym_inst_order]
            out["symmetry"] = (ws * ((sp - st) ** 2).sum(1)).sum() / ws.sum()
        else:
            out["symmetry"] = torch.zeros(())
        target = torch.from_numpy(b.types[b.inst_node])
        ce = F.cross_entropy(self.node_cls(icodes), target, reduction="none")
        out["node_type"] = (w_inst * ce).sum() / w_inst.sum()
        out["kl"] = -0.5 * torch.mean(torch.sum(1 + logvar - mu**2 - logvar.exp(), dim=1))
        out["total"] = (weights.box * out["box"] + weights.symmetry * out["symmetry"]
                        + weights.node_type * out["node_type"] + weights.kl * out["kl"])
        return out

    # --- inference -------------------------------------------------------------------------------
    @torch.no_grad()
    def recon_errors(self, b: Batch, with_codes: bool = False):
        """Per tree (B,): mean squared error per leaf of the teacher-forced decode that starts from
        the tree's own root code (no sampling) — the score of hierarchy inference: leaf boxes in
        the training loss's form (``score_box_frame``), symmetry parameters as
        :func:`symmetry_score_error`. ``with_codes``: also return the root nodes' codes (B, n)."""
        codes = self.encode_nodes(b)
        icodes = torch.zeros(len(b.inst_node), self.n)
        icodes[b.starts_root] = codes[b.inst_node[b.starts_root]]
        err = torch.zeros(b.n_trees, dtype=torch.float64)
        cnt = torch.zeros(b.n_trees, dtype=torch.float64)
        tree = torch.from_numpy(b.inst_tree)
        params = self._decode_levels(b, icodes)
        if len(b.sym_inst_order):
            so = b.sym_inst_order
            e = symmetry_score_error(params, torch.from_numpy(b.syms[b.inst_node[so]])).double()
            err.index_add_(0, tree[so], e)
        bi = b.box_inst
        e = box_error(self.box_dec(icodes[bi]), torch.from_numpy(b.boxes[b.inst_node[bi]]), self.score_box_frame)
        err.index_add_(0, tree[bi], e.double())
        cnt.index_add_(0, tree[bi], torch.ones(len(bi), dtype=torch.float64))
        out = (err / cnt.clamp(min=1)).numpy()
        return (out, codes[b.roots].numpy()) if with_codes else out

    @torch.no_grad()
    def encode(self, b: Batch) -> tuple[np.ndarray, np.ndarray]:
        """(root means (B, n), node codes (N, n)) as numpy, no sampling."""
        codes = self.encode_nodes(b)
        mu, _ = self.latent(codes[b.roots])
        return mu.numpy(), codes.numpy()

    @torch.no_grad()
    def decode(self, z, start_from_latent: bool = True) -> list[Hierarchy]:
        """Free decoding of codes z (B, n): the node classifier picks each node's module; depth and
        node count are capped (ModelConfig.max_depth / max_nodes); non-finite codes raise CodeError.
        ``start_from_latent=False`` decodes internal node codes (skipping ``root_dec``)."""
        z = self._codes(z)
        c = self.config
        frontier = self.root_dec(z) if start_from_latent else z
        bsz = len(z)
        f_tree = np.arange(bsz)
        f_node = np.arange(bsz)  # node ids in the global record
        kinds = [None] * bsz
        kids: list[tuple] = [()] * bsz
        payload: list = [None] * bsz
        count = np.ones(bsz, np.int64)
        # expanded boxes: a node stands for ``mult`` boxes at least (the product of its SYM
        # ancestors' folds); ``floor`` per tree sums that over its open and finished nodes, and no
        # split may take it past MAX_EXPANDED_BOXES (nested groups multiply the boxes, not the nodes)
        mult = np.ones(bsz, np.int64)
        floor = np.ones(bsz, np.int64)
        depth = 0
        while len(f_node):
            logits = self.node_cls(frontier)
            t = logits.argmax(1).numpy()
            if depth >= c.max_depth - 1:
                t[:] = BOX
            add = np.where(t == ADJ, 2, np.where(t == SYM, 1, 0))
            # trees whose splits here could overrun the box budget are checked split by split, in
            # frontier order; for the others (nearly always all) the floor is updated at once
            bound = floor.copy()
            np.add.at(bound, f_tree, np.where(t == ADJ, mult, np.where(t == SYM, (MAX_DECODED_FOLD - 1) * mult, 0)))
            tight = bound > MAX_EXPANDED_BOXES
            for q in np.nonzero(add)[0]:  # node (and, for tight trees, box) budgets, in frontier order
                tq = f_tree[q]
                more = mult[q] if t[q] == ADJ and tight[tq] else 0
                if count[tq] + add[q] > c.max_nodes or floor[tq] + more > MAX_EXPANDED_BOXES:
                    t[q], add[q] = BOX, 0
                else:
                    count[tq] += add[q]
                    floor[tq] += more
            loose = (t == ADJ) & ~tight[f_tree]
            np.add.at(floor, f_tree[loose], mult[loose])
            sym_child = sym_params = folds = None
            if (t == SYM).any():  # a group whose fold would overrun the box budget is a box instead
                sq = np.nonzero(t == SYM)[0]
                sym_child, sym_params = self.split_sym(self.sym_dec(frontier[sq]))
                sym_params = sym_params.numpy().astype(float)
                folds = decoded_folds(sym_params)
                keep = np.ones(len(sq), bool)
                for j in np.nonzero(tight[f_tree[sq]])[0]:
                    q = sq[j]
                    more = (folds[j] - 1) * mult[q]
                    if floor[f_tree[q]] + more > MAX_EXPANDED_BOXES:
                        t[q], keep[j] = BOX, False
                        count[f_tree[q]] -= 1
                    else:
                        floor[f_tree[q]] += more
                free = ~tight[f_tree[sq]]
                np.add.at(floor, f_tree[sq[free]], (folds[free] - 1) * mult[sq[free]])
                if not keep.all():
                    sym_child, sym_params, folds = sym_child[torch.from_numpy(keep)], sym_params[keep], folds[keep]
            is_box, is_adj, is_sym = t == BOX, t == ADJ, t == SYM
            if is_box.any():
                bp = self.box_dec(frontier[is_box]).numpy().astype(float)
                for q, v in zip(np.nonzero(is_box)[0], bp):
                    kinds[f_node[q]], payload[f_node[q]] = BOX, v
            new_codes, new_tree, new_node = [], [], []
            if is_adj.any():
                out = self.adj_dec(frontier[is_adj])
                for q, (l_code, r_code) in zip(np.nonzero(is_adj)[0], zip(out[:, : self.n], out[:, self.n:])):
                    li, ri = len(kinds), len(kinds) + 1
                    kinds.extend([None, None]), kids.extend([(), ()]), payload.extend([None, None])
                    kinds[f_node[q]], kids[f_node[q]] = ADJ, (li, ri)
                    new_codes += [l_code, r_code]
                    new_tree += [f_tree[q], f_tree[q]]
                    new_node += [li, ri]
            if is_sym.any():
                for q, cc, p in zip(np.nonzero(is_sym)[0], sym_child, sym_params):
                    ci = len(kinds)
                    kinds.append(None), kids.append(()), payload.append(None)
                    kinds[f_node[q]], kids[f_node[q]], payload[f_node[q]] = SYM, (ci,), p
                    new_codes.append(cc)
                    new_tree.append(f_tree[q])
                    new_node.append(ci)
            if not new_codes:
                break
            frontier = torch.stack(new_codes)
            # children stand for their parent's boxes (ADJ: each; SYM: times its fold), in new_codes' order
            mult = np.concatenate([np.repeat(mult[is_adj], 2), mult[is_sym] * (folds if folds is not None else 1)])
            f_tree, f_node = np.array(new_tree), np.array(new_node)
            depth += 1
        return [Hierarchy(_build(r, kinds, kids, payload)) for r in range(bsz)]


def _build(root: int, kinds, kids, payload):
    """Turn the decoded node records into hierarchy nodes (iteratively, children first)."""
    order, stack = [], [root]
    while stack:
        i = stack.pop()
        order.append(i)
        stack.extend(kids[i])
    made = {}
    for i in reversed(order):
        if kinds[i] == BOX:
            made[i] = BoxNode(param_to_box(payload[i]))
        elif kinds[i] == ADJ:
            made[i] = AdjNode(made[kids[i][0]], made[kids[i][1]])
        else:
            made[i] = SymNode(made[kids[i][0]], param_to_symmetry(payload[i]))
    return made[root]
