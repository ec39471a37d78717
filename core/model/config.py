"""Typed configuration of the autoencoder and its training, saved as JSON beside checkpoints."""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, fields


@dataclass
class ModelConfig:
    feature_size: int = 80  # n, the code size (§4)
    hidden_size: int = 100  # the hidden layer of every two-layer module (§4)
    symmetry_size: int = 8  # m (§4)
    max_depth: int = 16  # free decoding: deepest node
    max_nodes: int = 96  # free decoding: nodes per tree
    # the adversarial stage's f_l (§5): a network that maps the prior's draws to latent codes
    # (GrassAE.sampler). 0: none (a plain autoencoder, whose samples are the draws themselves);
    # the feature size: z + f(z) over every coordinate; k between: f reads a draw's first k
    # coordinates, so that the samples lie on a k-dimensional manifold of latent codes
    sampler: int = 0


@dataclass
class LossWeights:
    """Defaults: boxes and symmetry parameters are in shape units (extent 1.4), so their squared
    errors are small numbers; node types are a 3-way cross entropy of order 1, weighted lower
    (0.2) so that geometry is not drowned but the classifier still learns fast enough for free
    decoding; KL is weighted low (β-VAE style) so that codes stay informative
    while the prior becomes usable for sampling. Subtree reconstructions count as much as the whole
    tree's, per node, which keeps local reconstructions good for hierarchy inference.

    The shipped checkpoint (README, "The default data set") is trained with ``kl=1e-5`` and
    ``box_frame=1``: at 1e-4 and above the posterior noise (σ ≈ 0.27) exceeded the spread of the
    codes of one chair's variants and the decoder could only learn their average; the frame-free
    box error stops near-equal box axes (legs, square seats), whose canonical order and sign flip
    from shape to shape, from dominating the box loss. The defaults here stay as they were for
    short runs and tests."""

    box: float = 1.0
    symmetry: float = 0.5
    node_type: float = 0.2
    kl: float = 0.002
    subtree: float = 1.0  # weight of the decodes that start from internal nodes' codes
    # box error in a frame-free form: center plus the box's shape matrix Σ l_i a_i a_iᵀ, which
    # does not change when axes are permuted or flipped (0 = the plain 12-D squared error)
    box_frame: float = 0.0


@dataclass
class TrainConfig:
    model: ModelConfig = field(default_factory=ModelConfig)
    loss: LossWeights = field(default_factory=LossWeights)
    epochs: int = 150
    batch_size: int = 64
    lr: float = 1e-3
    weight_decay: float = 1e-5
    lr_decay_every: int = 0  # 0: a third of the epochs
    lr_decay: float = 0.5
    seed: int = 0
    validation_fraction: float = 0.0
    hierarchies_per_shape: int = 0  # 0: all of each shape's hierarchies every epoch; else sample this many
    augment_scale: float = 0.0  # per tree and axis, scale by 1 ± this (see augment.py)
    augment_shift: float = 0.0  # per tree and axis, shift by ± this
    augment_turns: bool = False  # per tree, turn by a random multiple of 90° about the up (y) axis
    augment_tilts: float = 0.0  # per tree, the probability of a tilt by 90°, 180° or 270° about the front (x) axis

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=2)

    @classmethod
    def from_dict(cls, d: dict) -> "TrainConfig":
        d = dict(d)
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown config keys: {sorted(unknown)}")
        model = ModelConfig(**d.pop("model", {}))
        loss = LossWeights(**d.pop("loss", {}))
        return cls(model=model, loss=loss, **d)
