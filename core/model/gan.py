"""The adversarial stage (§5): fine-tune a trained autoencoder into a generator of plausible structures.

``grass train gan`` starts from an autoencoder checkpoint and trains, as the paper's VAE-GAN does:

* **Whitening** (``whiten``): first the latent space is reparametrised so that the latent means
  of the training shapes' hierarchies (each hierarchy encodes to a code of its own) have mean 0
  and unit covariance (:func:`whiten_latent`; every code still decodes exactly as before), so that
  the prior N(0, I) the samples are drawn from is where the training codes lie — the paper's "Gaussians around the training samples, whose mixture
  approximates the standard normal distribution". (The shipped autoencoder, trained with a KL
  weight of 1e-5, has latent means with a standard deviation of about 0.24 per coordinate.)
* **G**, the generator, is f_l — a new network, :attr:`GrassAE.sampler`, that maps a draw z of
  N(0, I) to a latent code (z plus its output, starting as the identity; with ``sampler_dims`` = k,
  its output for the draw's first k coordinates alone, a k-dimensional manifold of codes) —
  followed by the autoencoder's decoder (``root_dec``, ``adj_dec``, ``sym_dec``, ``box_dec``,
  ``node_cls``).
* **D**, the discriminator, is a copy of the encoder (``adj_enc`` and ``sym_enc`` start from the
  autoencoder's weights) with a fully connected head that reads the root code as the logit of
  "real". It sees boxes frame-free — centre and the shape matrix Σ |l_i| e_i e_iᵀ, as the shipped
  box loss does — so that the order and signs of near-equal box axes, which the decoder was never
  asked to reproduce, do not tell a generated box from a real one.
* **The structure prior.** Free decoding picks each node's type by argmax, which passes no
  gradient, so G is trained along plausible hierarchies instead: for each draw, ``candidates``
  training hierarchies whose own latent means are nearest its latent code, and
  ``random_candidates`` hierarchies drawn at random, are decoded from it teacher-forced (G's
  geometry along their topology); the one kept scores best by D's logit less ``agree`` times the
  node classifier's cross entropy along it (the plausible hierarchy that best fools D among those
  G already leans towards). With ``around`` = s > 0, G's draws during training — the inputs of
  f_l — are instead training hierarchies' latent means plus s times N(0, I) (the paper's "constrained random code
  sampling"); sampling afterwards draws N(0, I) all the same.
* **Separate geometric and structural training.** The adversarial loss −log D(G(z)) reaches f_l
  and G's geometry through the kept hierarchy; the node classifier learns that hierarchy's node
  types, its cross entropy weighted by D(G(z)) so that hierarchies that fool D better count more.
* **The VAE terms.** The autoencoder's own training loss on real shapes (reconstruction and KL,
  with the checkpoint's weights), times ``recon``, keeps the encoder and decoder an autoencoder.
  ``cover`` adds an implicit-maximum-likelihood term for f_l alone (each real hierarchy's latent mean
  to the nearest of ``cover_samples`` mapped draws); off by default, it lowered coverage in the
  runs the README reports.

The result is an autoencoder checkpoint with a sampler (``load_model`` reads it; ``grass eval
generation``, ``grass export samples`` and the app's sampling draw through f_l, see
:meth:`GrassAE.decode_samples`), with the adversarial run recorded beside the weights under
``"gan"``: its settings, step, history, the discriminator, both optimizers and the matched latent
means, so that ``--resume`` continues exactly.
"""
from __future__ import annotations

import copy
import json
import time
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Callable

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from ..atomic import atomic_write_text
from ..dataset import DataSet
from ..errors import GrassError
from .config import ModelConfig
from .grassae import GrassAE, _mlp, _shape_matrix
from .plan import Batch, TreePlan, collate, plan_tree
from .train import (CHECKPOINT_FORMAT, CHECKPOINT_VERSION, CheckpointError, Split, TrainingDivergedError,
                    load_checkpoint, load_model, recorded_split, save_checkpoint)

BOX_FEATURES = 9  # centre (3) + the shape matrix's upper triangle (6)
_TRIU = torch.triu_indices(3, 3)


@dataclass
class GanConfig:
    steps: int = 1000
    batch_size: int = 32
    candidates: int = 4  # hierarchies tried per draw: those whose codes are nearest its code (the structure prior)
    random_candidates: int = 4  # and hierarchies drawn at random
    agree: float = 1.0  # choosing among them: D's logit minus this times the node classifier's cross entropy
    match_dims: int = 0  # leading latent coordinates the matching compares (0: all)
    lr_g: float = 1e-4
    lr_d: float = 1e-3
    adversarial: float = 1.0  # weight of −log D(G(z)) in G's loss (0: a control run without it)
    recon: float = 1.0  # weight of the autoencoder's loss on real shapes (the paper's α1, relative)
    kl: float | None = None  # the VAE term's KL weight (None: the checkpoint's own)
    structure: float = 1.0  # weight of the node classifier's cross entropy on the kept hierarchies
    noise: float = 0.01  # instance noise: std of the Gaussian added to every input D sees
    cover: float = 0.0  # weight of f_l's coverage loss: each real hierarchy's code to its nearest mapped draw
    cover_samples: int = 256  # draws per step for it
    around: float = 0.0  # > 0: f_l's inputs during training are hierarchies' latent means plus this times N(0, I)
    sampler_dims: int = 0  # f_l's inputs: 0 all coordinates (z + f(z), starting as the identity); k: the first k
    tune_decoder: bool = True  # False: only f_l (and D) learn; the autoencoder stays as it was
    whiten: bool = True  # first reparametrise the latent space so that the training codes fill N(0, I)
    seed: int = 0
    categories: list[str] | None = None  # train on these categories' shapes only (None: all)
    save_every: int = 200  # steps between checkpoints (and one at the end)

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=2)

    @classmethod
    def from_dict(cls, d: dict) -> "GanConfig":
        unknown = set(d) - {f.name for f in fields(cls)}
        if unknown:
            raise ValueError(f"unknown GAN config keys: {sorted(unknown)}")
        return cls(**d)

    def check(self) -> None:
        """GrassError naming every setting out of range."""
        fin = lambda v: isinstance(v, (int, float)) and np.isfinite(v)  # noqa: E731
        bad = [f"{k} {v!r}" for k, v, ok in (
            ("steps", self.steps, isinstance(self.steps, int) and self.steps >= 1),
            ("batch_size", self.batch_size, isinstance(self.batch_size, int) and self.batch_size >= 2),
            ("candidates", self.candidates, isinstance(self.candidates, int) and self.candidates >= 1),
            ("random_candidates", self.random_candidates,
             isinstance(self.random_candidates, int) and self.random_candidates >= 0),
            ("agree", self.agree, fin(self.agree) and self.agree >= 0),
            ("match_dims", self.match_dims, isinstance(self.match_dims, int) and self.match_dims >= 0),
            ("cover", self.cover, fin(self.cover) and self.cover >= 0),
            ("around", self.around, fin(self.around) and self.around >= 0),
            ("sampler_dims", self.sampler_dims, isinstance(self.sampler_dims, int) and self.sampler_dims >= 0),
            ("cover_samples", self.cover_samples, isinstance(self.cover_samples, int) and self.cover_samples >= 1),
            ("lr_g", self.lr_g, fin(self.lr_g) and self.lr_g > 0), ("lr_d", self.lr_d, fin(self.lr_d) and self.lr_d > 0),
            ("adversarial", self.adversarial, fin(self.adversarial) and self.adversarial >= 0),
            ("recon", self.recon, fin(self.recon) and self.recon >= 0),
            ("structure", self.structure, fin(self.structure) and self.structure >= 0),
            ("noise", self.noise, fin(self.noise) and self.noise >= 0),
            ("kl", self.kl, self.kl is None or (fin(self.kl) and self.kl >= 0)),
            ("save_every", self.save_every, isinstance(self.save_every, int) and self.save_every >= 1)) if not ok]
        if self.around > 0 and self.sampler_dims:
            bad.append(f"around {self.around!r} with sampler_dims {self.sampler_dims!r} (draws around codes "
                       "need an f_l that reads every coordinate)")
        if bad:
            raise GrassError(f"out of range: {', '.join(bad)} (steps, candidates and save interval at "
                             "least 1, match dims 0 (all) or more, random candidates 0 or more, a batch of at least 2, learning rates > 0, weights and noise finite and ≥ 0)")


def box_features(v: torch.Tensor) -> torch.Tensor:
    """(K, 9) frame-free features of 12-D box rows: centre and the upper triangle of Σ |l_i| e_i e_iᵀ."""
    m, _ = _shape_matrix(v)
    return torch.cat([v[:, :3], m[:, _TRIU[0], _TRIU[1]]], dim=1)


class Discriminator(nn.Module):
    """The recursive encoder's architecture with a head: logits (B,) that a structure is real."""

    def __init__(self, config: ModelConfig):
        super().__init__()
        n, h, m = config.feature_size, config.hidden_size, config.symmetry_size
        self.n = n
        self.box_enc = _mlp(BOX_FEATURES, h, n, True)
        self.adj_enc = _mlp(2 * n, h, n, True)
        self.sym_enc = _mlp(n + m, h, n, True)
        self.head = nn.Sequential(nn.Linear(n, h), nn.Tanh(), nn.Linear(h, 1))

    @classmethod
    def from_autoencoder(cls, ae: GrassAE) -> "Discriminator":
        """A discriminator whose assembly and symmetry encoders (and the box encoder's second layer)
        start as the autoencoder's (the paper's "directly reuse ... the autoencoder modules")."""
        d = cls(ae.config)
        d.adj_enc.load_state_dict(ae.adj_enc.state_dict())
        d.sym_enc.load_state_dict(ae.sym_enc.state_dict())
        d.box_enc[2].load_state_dict(ae.box_enc[2].state_dict())
        return d

    def forward(self, b: Batch, boxes: torch.Tensor, syms: torch.Tensor) -> torch.Tensor:
        """``boxes`` (N, 12) and ``syms`` (N, 8) per node of ``b`` (rows off leaves / SYM nodes unused)."""
        codes = torch.zeros(len(b.types), self.n)
        codes[b.box_nodes] = self.box_enc(box_features(boxes[b.box_nodes]))
        for adj, left, right, sym, child in b.enc_levels:
            if len(adj):
                codes[adj] = self.adj_enc(torch.cat([codes[left], codes[right]], dim=1))
            if len(sym):
                codes[sym] = self.sym_enc(torch.cat([codes[child], syms[sym]], dim=1))
        return self.head(codes[b.roots])[:, 0]


@torch.no_grad()
def whiten_latent(ae: GrassAE, mu: np.ndarray, floor: float = 1e-3) -> np.ndarray:
    """Reparametrise ``ae``'s latent space in place, so that the latent means ``mu`` (S, n) of its
    training shapes have mean 0 and unit covariance, principal directions first: the training
    shapes' mixture then fills N(0, I), the prior that sampling draws from (the paper's "Gaussians
    around the training samples, whose mixture approximates the standard normal distribution").
    With x = c + A x', the map is folded into the weights: ``root_dec``'s linear layer takes
    W A and W c + b, the last layers of ``f_mu`` A⁻¹ applied to theirs, and of ``f_logvar`` a bias
    shift (the posterior variances' diagonal in the new axes, for an isotropic posterior: an
    approximation), so that every shape's latent mean decodes exactly as before. Principal scales
    below ``floor`` times the largest are raised to it; directions past the means' rank (fewer
    shapes than latent coordinates) take the smallest kept scale. GrassError when the means do not
    spread at all. Returns the new latent means (S, n)."""
    mu = np.asarray(mu, np.float64)
    if mu.ndim != 2 or len(mu) < 2 or mu.shape[1] != ae.n or not np.isfinite(mu).all():
        raise GrassError(f"whitening needs finite latent means of at least two shapes, shape (S, {ae.n}); "
                         f"got {mu.shape}")
    c = mu.mean(0)
    _, sv, vt = np.linalg.svd(mu - c, full_matrices=False)
    if sv.max() <= 1e-9 * max(float(np.abs(mu).max()), 1.0):
        raise GrassError("the training shapes' latent means are all the same: there is no spread to whiten "
                         "(train the adversarial stage with --no-whiten)")
    rank = int((sv > 1e-6 * sv.max()).sum())
    scale = sv[:rank] / np.sqrt(len(mu) - 1)
    scale = np.maximum(scale, floor * scale[0])
    full = np.full(ae.n, scale[-1])
    full[:rank] = scale
    v = vt[:rank].T if rank == ae.n else np.linalg.qr(np.concatenate([vt[:rank].T, np.eye(ae.n)], 1))[0][:, :ae.n]
    a = v * full  # x = c + A x'
    a_inv = (v / full).T
    lin = ae.root_dec[0]
    w, b = lin.weight.double().numpy(), lin.bias.double().numpy()
    lin.weight.copy_(torch.from_numpy(w @ a))
    lin.bias.copy_(torch.from_numpy(w @ c + b))
    last = ae.f_mu[2]
    lw, lb = last.weight.double().numpy(), last.bias.double().numpy()
    last.weight.copy_(torch.from_numpy(a_inv @ lw))
    last.bias.copy_(torch.from_numpy(a_inv @ (lb - c)))
    lv = ae.f_logvar[2]
    shift = np.log((a_inv ** 2).sum(1))  # var'_i = Σ_j (A⁻¹)_ij² σ² for a posterior of variance σ² on every axis
    lv.bias.add_(torch.from_numpy(shift).float())
    return (mu - c) @ a_inv.T


def decode_along(ae: GrassAE, b: Batch, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """G's geometry for codes z (B, n) along the topologies of ``b`` (plans made with
    ``subtrees=False``: one decode instance per node): (boxes (N, 12), symmetry parameters (N, 8),
    node-type logits (N, 3)), rows in ``b``'s node order."""
    icodes = torch.zeros(len(b.inst_node), ae.n)
    icodes[b.starts_root] = ae.root_dec(z)
    sym_pred = ae._decode_levels(b, icodes)
    boxes = torch.zeros(len(b.types), 12)
    boxes = boxes.index_put((torch.from_numpy(b.inst_node[b.box_inst]),), ae.box_dec(icodes[b.box_inst]))
    syms = torch.zeros(len(b.types), 8)
    if len(b.sym_inst_order):
        syms = syms.index_put((torch.from_numpy(b.inst_node[b.sym_inst_order]),), sym_pred)
    logits = torch.zeros(len(b.types), 3).index_put((torch.from_numpy(b.inst_node),), ae.node_cls(icodes))
    return boxes, syms, logits


def _noisy(x: torch.Tensor, std: float, g: torch.Generator) -> torch.Tensor:
    return x + std * torch.randn(x.shape, generator=g) if std > 0 else x


@dataclass
class _Pool:
    """The plausible hierarchies: every hierarchy of the training shapes, each with its own code
    (a shape's hierarchies are different trees, and each encodes to a code of its own)."""
    plans: list[TreePlan]  # subtrees=False, for G and D
    sub_plans: list[TreePlan]  # subtrees=True, the autoencoder's loss
    shape_of: np.ndarray  # (P,) position of each plan's shape in ``shapes``
    by_shape: list[np.ndarray]  # plan indices of each shape
    coords: np.ndarray  # (P, d) the coordinates the matching compares: the leading ones of ``latents``
    latents: np.ndarray  # (P, n) each hierarchy's latent mean (whitened, when the run whitens)


def _pool(ae: GrassAE, ds: DataSet, shapes: list[int], dims: int, whiten: bool = False,
          latents: np.ndarray | None = None) -> _Pool:
    """The plausible hierarchies of ``shapes`` and their latent means; ``whiten``: first
    reparametrise ``ae``'s latent space by :func:`whiten_latent` (in place) over them.
    ``latents``: the means a run matched with (its first encoder's, stored for a resume), used as
    they are instead of encoding; ValueError when their count is not the hierarchies'."""
    plans, sub, owner = [], [], []
    for k, i in enumerate(shapes):
        for h in ds[i].hierarchies:
            plans.append(plan_tree(h, subtrees=False))
            sub.append(plan_tree(h, subtrees=True))
            owner.append(k)
    owner = np.array(owner, np.int64)
    by_shape = [np.nonzero(owner == k)[0] for k in range(len(shapes))]
    if latents is not None:
        if len(latents) != len(plans):
            raise ValueError(f"{len(latents)} stored codes for {len(plans)} hierarchies")
        mu = np.asarray(latents, np.float32)
        return _Pool(plans, sub, owner, by_shape, mu[:, :dims] if dims else mu, mu)
    with torch.no_grad():
        mus = [ae.encode(collate(plans[a:a + 512]))[0] for a in range(0, len(plans), 512)]
    mu = np.concatenate(mus).astype(np.float64)
    if whiten:
        mu = whiten_latent(ae, mu)
    mu = mu.astype(np.float32)
    return _Pool(plans, sub, owner, by_shape, mu[:, :dims] if dims else mu, mu)


def _candidates(pool: _Pool, z: np.ndarray, k: int, rng: np.random.Generator, extra: int = 0) -> np.ndarray:
    """(B, k + extra) plan indices: the k hierarchies whose codes are nearest each code, then
    ``extra`` hierarchies drawn at random."""
    # in torch, not numpy: numpy's BLAS threads spin after a product and took the cores from
    # torch's, which made every step 2.5 times as slow (benchmarks/gan_step.py)
    d = pool.coords.shape[1]
    zd = torch.as_tensor(np.asarray(z[:, :d], np.float32))
    c = torch.from_numpy(pool.coords)
    dist = (zd ** 2).sum(1, keepdim=True) - 2 * zd @ c.T + (c ** 2).sum(1)[None]
    k = min(k, len(pool.plans))
    near = torch.topk(dist, k, dim=1, largest=False).indices.numpy()
    if extra:
        near = np.concatenate([near, rng.integers(len(pool.plans), size=(len(z), extra))], axis=1)
    return near.astype(np.int64)


def gan_shapes(ds: DataSet, state: dict, categories: list[str] | None, where) -> list[int]:
    """The shapes the adversarial stage trains on: the autoencoder run's training shapes (its
    held-out ones stay held out) with at least one hierarchy, of ``categories`` if given."""
    split = recorded_split(state, ds, where) or Split(list(range(len(ds))), [])
    have = {str(s.category) for s in ds.shapes}
    if categories:
        missing = sorted(set(categories) - have)
        if missing:
            raise GrassError(f"no shape of the categories {missing} in the data set (its categories: "
                             f"{', '.join(sorted(have)) or 'none'})")
    out = [i for i in split.train if ds[i].hierarchies and (not categories or ds[i].category in categories)]
    if len(out) < 2:
        raise GrassError("the adversarial stage needs at least two training shapes with hierarchies; "
                         f"{len(out)} of the data set's {len(ds)} shapes qualify")
    return out


def train_gan(ds: DataSet, init: str | Path, out_dir: str | Path, cfg: GanConfig, resume: bool = False,
              log: Callable[[str], None] | None = None, progress: bool = True,
              discriminator: Discriminator | None = None) -> dict:
    """Run the adversarial stage; returns the final checkpoint state (also ``OUT/last.pt``).
    ``discriminator``: start from this one (a copy) rather than from the autoencoder's encoder;
    ignored when resuming."""
    cfg.check()
    out = Path(out_dir)
    last = out / "last.pt"
    start, history = 0, []
    if resume:
        state = load_checkpoint(last)
        gan = state.get("gan")
        if not isinstance(gan, dict):
            raise CheckpointError(f"{last}: not an adversarial run (no 'gan' record); leave out --resume")
        try:
            saved = GanConfig.from_dict(json.loads(gan["config"]))
        except (ValueError, TypeError, KeyError) as e:
            raise CheckpointError(f"{last}: its GAN settings cannot be read ({e})") from None
        changed = [k for k in asdict(cfg) if k != "steps" and asdict(saved)[k] != asdict(cfg)[k]]
        if changed:
            raise CheckpointError(f"{last}: --resume continues the run as it was started, but {', '.join(changed)} "
                                  "changed; only --steps may")
        init = gan.get("init", init)
        data = gan.get("data")
        if isinstance(data, dict) and (data.get("name") != ds.name or data.get("shapes") != len(ds)):
            raise CheckpointError(f"{last}: the run trained on the data set {data.get('name')!r} "
                                  f"({data.get('shapes')} shapes); resume it with that data set")
        ae, tcfg = load_model(last)
        base = state
    else:
        base = load_checkpoint(init)
        ae, tcfg = load_model(init)
        if ae.sampler is None:  # f_l: over all coordinates it starts as the identity, the autoencoder's own samples
            k = cfg.sampler_dims or ae.n
            if k > ae.n:
                raise GrassError(f"--sampler-dims {k}: the model's codes have {ae.n} coordinates")
            torch.manual_seed(cfg.seed)  # (its layers' draw)
            tcfg = replace(tcfg, model=replace(tcfg.model, sampler=k))
            gen = GrassAE(tcfg.model)
            gen.load_state_dict(ae.state_dict(), strict=False)
            if k == ae.n:
                nn.init.zeros_(gen.sampler[2].weight)
                nn.init.zeros_(gen.sampler[2].bias)
            gen.score_box_frame, gen.shape_extent = ae.score_box_frame, ae.shape_extent
            ae = gen
    weights = tcfg.loss if cfg.kl is None else replace(tcfg.loss, kl=float(cfg.kl))
    shapes = gan_shapes(ds, base, cfg.categories, last if resume else init)
    torch.manual_seed(cfg.seed)
    disc = Discriminator.from_autoencoder(ae) if discriminator is None else copy.deepcopy(discriminator)
    if not cfg.tune_decoder:  # only f_l learns: the autoencoder's weights take no gradient at all
        for name, p in ae.named_parameters():
            p.requires_grad_(name.startswith("sampler."))
    opt_g = torch.optim.Adam(ae.parameters() if cfg.tune_decoder else ae.sampler.parameters(), lr=cfg.lr_g,
                             betas=(0.5, 0.999))
    opt_d = torch.optim.Adam(disc.parameters(), lr=cfg.lr_d, betas=(0.5, 0.999))
    if resume:
        try:
            disc.load_state_dict(gan["discriminator"])
            opt_g.load_state_dict(gan["optimizer_g"])
            opt_d.load_state_dict(gan["optimizer_d"])
            start, history = int(gan["step"]), list(gan["history"])
            pool_latents = np.asarray(gan["latents"], np.float32)
        except (ValueError, TypeError, KeyError, RuntimeError) as e:
            raise CheckpointError(f"{last}: cannot resume from it ({type(e).__name__}: {e})") from None
    ae.eval()
    try:  # a resume matches with the run's first encoder's codes, stored, not the tuned one's
        pool = _pool(ae, ds, shapes, cfg.match_dims, whiten=cfg.whiten and not resume,
                     latents=pool_latents if resume else None)
    except ValueError as e:
        raise CheckpointError(f"{last}: the run matched another number of hierarchy codes ({e}): resume with the "
                              "data set it was started on (a run of a build that matched one code per shape cannot "
                              "be resumed by this one)") from None
    record = {k: v for k, v in base.items() if k in ("epoch", "split", "shape_extent", "best")}
    record["config"] = tcfg.to_json()  # (with the sampler)
    record.setdefault("epoch", 0)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=cfg.steps, initial=start, desc="GAN", leave=False, unit="step")
    sums: dict[str, float] = {}
    t0 = time.perf_counter()
    state, saved_step = None, start
    for step in range(start, cfg.steps):
        rng = np.random.default_rng([cfg.seed, step])
        g = torch.Generator().manual_seed(int(rng.integers(2 ** 62)))
        torch.manual_seed(int(rng.integers(2 ** 62)))  # the VAE term's posterior samples, so that a resume is exact
        bsz = cfg.batch_size
        z = torch.randn(bsz, ae.n, generator=g)
        shape_idx = rng.integers(len(pool.by_shape), size=bsz)
        if cfg.around > 0:  # the paper's constrained sampling: Gaussians around the training hierarchies' codes
            z = torch.from_numpy(pool.latents[rng.integers(len(pool.plans), size=bsz)]).float() + cfg.around * z
        real_idx = [int(pool.by_shape[s][rng.integers(len(pool.by_shape[s]))])
                    for s in shape_idx]
        # the structure prior: of each code's candidate hierarchies keep the one D finds most real
        ae.train()
        lat = ae.sample_latent(z)  # f_l: the latent codes the draws stand for
        cand = _candidates(pool, lat.detach().numpy(), cfg.candidates, rng, cfg.random_candidates)
        ae.eval()
        if cand.shape[1] > 1:
            with torch.no_grad():
                bc = collate([pool.plans[j] for j in cand.reshape(-1)])
                cb, cs, cl = decode_along(ae, bc, lat.detach().repeat_interleave(cand.shape[1], 0))
                score = disc(bc, cb, cs)
                if cfg.agree > 0:  # the hierarchies G already leans towards: its node types' cross entropy
                    score = score - cfg.agree * _type_entropy(cl, bc)
                score = score.reshape(bsz, -1)
            keep = cand[np.arange(bsz), score.argmax(1).numpy()]
        else:
            keep = cand[:, 0]
        ae.train()
        bf = collate([pool.plans[j] for j in keep])
        br = collate([pool.plans[j] for j in real_idx])
        fb, fs, fl = decode_along(ae, bf, lat)
        rb, rs = torch.from_numpy(br.boxes), torch.from_numpy(br.syms)
        # D: real 1, generated 0
        d_real = disc(br, _noisy(rb, cfg.noise, g), _noisy(rs, cfg.noise, g))
        d_fake = disc(bf, _noisy(fb.detach(), cfg.noise, g), _noisy(fs.detach(), cfg.noise, g))
        loss_d = 0.5 * (F.binary_cross_entropy_with_logits(d_real, torch.ones_like(d_real))
                        + F.binary_cross_entropy_with_logits(d_fake, torch.zeros_like(d_fake)))
        opt_d.zero_grad(set_to_none=True)
        loss_d.backward()
        opt_d.step()
        # G: fool D along the kept hierarchies; learn their node types, weighted by D(G(z)); stay an autoencoder
        for p in disc.parameters():
            p.requires_grad_(False)
        d_gen = disc(bf, _noisy(fb, cfg.noise, g), _noisy(fs, cfg.noise, g))
        loss_adv = F.binary_cross_entropy_with_logits(d_gen, torch.ones_like(d_gen))
        w = torch.sigmoid(d_gen).detach()
        loss_struct = (w * _type_entropy(fl, bf)).sum() / w.sum().clamp(min=1e-6)
        rec = ae.loss(collate([pool.sub_plans[j] for j in real_idx]), weights) \
            if cfg.recon > 0 and cfg.tune_decoder else None
        # coverage (f_l only): every real shape's latent near some mapped draw (implicit maximum likelihood)
        loss_cover = torch.zeros(())
        if cfg.cover > 0:
            zc = torch.randn(cfg.cover_samples, ae.n, generator=g)
            target = torch.from_numpy(pool.latents[real_idx]).float()
            loss_cover = torch.cdist(target, ae.sample_latent(zc)).pow(2).min(1).values.mean() / ae.n
        loss_g = (cfg.adversarial * loss_adv + cfg.structure * loss_struct + cfg.cover * loss_cover
                  + (cfg.recon * rec["total"] if rec is not None else 0.0))
        opt_g.zero_grad(set_to_none=True)
        loss_g.backward()
        opt_g.step()
        for p in disc.parameters():
            p.requires_grad_(True)
        vals = {"d_loss": float(loss_d.detach()), "g_adv": float(loss_adv.detach()), "g_structure": float(loss_struct.detach()),
                "d_real": float(torch.sigmoid(d_real.detach()).mean()), "d_fake": float(torch.sigmoid(d_fake.detach()).mean())}
        if rec is not None:
            vals["recon"] = float(rec["total"].detach())
        if cfg.cover > 0:
            vals["cover"] = float(loss_cover.detach())
        weights_ok = lambda: all(bool(torch.isfinite(p).all()) for p in list(ae.parameters()) + list(disc.parameters()))  # noqa: E731
        done = step + 1
        saving = done % cfg.save_every == 0 or done == cfg.steps
        if not all(np.isfinite(v) for v in vals.values()) or (saving and not weights_ok()):
            kept = f"{last} (step {saved_step}) is kept as it was" if last.is_file() else "no checkpoint was written"
            raise TrainingDivergedError(f"the adversarial stage diverged at step {step + 1}: its losses stopped "
                                        f"being finite numbers; {kept}. Train again with lower --lr-g / --lr-d")
        for k, v in vals.items():
            sums[k] = sums.get(k, 0.0) + v
        if bar is not None:
            bar.set_postfix({k: f"{v:.3f}" for k, v in vals.items()}, refresh=False)
            bar.update(1)
        if saving:
            n_sum = done - (history[-1]["step"] if history else start)
            entry = {"step": done, "seconds": time.perf_counter() - t0} | {k: v / max(n_sum, 1) for k, v in sums.items()}
            history.append(entry)
            sums, t0 = {}, time.perf_counter()
            state = dict(record) | {
                "format": CHECKPOINT_FORMAT, "format_version": CHECKPOINT_VERSION, "model": ae.state_dict(),
                "history": base.get("history", []),
                "gan": {"config": cfg.to_json(), "step": done, "history": history, "init": str(init),
                        "data": {"name": ds.name, "shapes": len(ds)},
                        "discriminator": disc.state_dict(), "optimizer_g": opt_g.state_dict(),
                        "optimizer_d": opt_d.state_dict(), "latents": torch.from_numpy(pool.latents)}}
            out.mkdir(parents=True, exist_ok=True)
            save_checkpoint(last, state)
            saved_step = done
            atomic_write_text(out / "gan_config.json", cfg.to_json())
            if log:
                log(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in entry.items()))
    if bar is not None:
        bar.close()
    ae.eval()
    if state is None:  # nothing left to train
        state = load_checkpoint(last)
    return state


def _type_entropy(logits: torch.Tensor, b: Batch) -> torch.Tensor:
    """(B,) the node classifier's mean cross entropy per node of each tree of ``b``, against its node types."""
    ce = F.cross_entropy(logits, torch.from_numpy(b.types), reduction="none")
    tree = _node_tree(b)
    return torch.zeros(b.n_trees).index_add(0, tree, ce) / torch.bincount(tree, minlength=b.n_trees)


def _node_tree(b: Batch) -> torch.Tensor:
    """(N,) the tree of each node of a batch (nodes are stored tree by tree, each ending at its root)."""
    sizes = np.diff(np.concatenate([[-1], b.roots]))
    return torch.from_numpy(np.repeat(np.arange(b.n_trees), sizes))
