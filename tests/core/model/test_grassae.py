import numpy as np
import pytest
import torch

from core.formats import read_grass_folder
from core.model.config import LossWeights, ModelConfig
from core.model.grassae import CodeError, GrassAE, symmetry_score_error
from core.model.params import param_to_box, param_to_symmetry, symmetry_to_param
from core.model.plan import collate, plan_tree
from core.model.reference import reference_loss
from core.symmetry import Symmetry


@pytest.fixture(scope="module")
def trees(grass_chairs):
    return read_grass_folder(grass_chairs)[::7]


def test_batched_losses_equal_per_node_recursion(trees):
    torch.manual_seed(0)
    model = GrassAE()
    w = LossWeights(subtree=0.7)
    batched = model.loss(collate([plan_tree(h) for h in trees]), w, sample=False)
    ref = reference_loss(model, trees, w)
    for k in ("box", "symmetry", "node_type", "kl", "total"):
        assert float(batched[k].detach()) == pytest.approx(float(ref[k].detach()), rel=1e-4, abs=1e-6), k
    batched["total"].backward()
    g_batched = [p.grad.clone() for p in model.parameters()]
    model.zero_grad()
    ref["total"].backward()
    for a, b in zip(g_batched, [p.grad for p in model.parameters()]):
        assert torch.allclose(a, b, rtol=1e-3, atol=1e-6)


def test_free_decoding_respects_caps_and_rejects_bad_codes():
    torch.manual_seed(1)
    model = GrassAE(ModelConfig(max_depth=6, max_nodes=20))
    z = np.concatenate([np.random.default_rng(0).normal(size=(500, 80)), np.full((3, 80), 100.0),
                        -np.full((3, 80), 100.0), np.zeros((3, 80))])
    hs = model.decode(z)
    assert len(hs) == len(z)
    for h in hs:
        assert h.depth <= 6 and len(h) <= 20
        assert len(h.expand()) >= 1
    with pytest.raises(CodeError, match="non-finite"):
        model.decode(np.full((2, 80), np.nan))
    with pytest.raises(CodeError, match="shape"):
        model.decode(np.zeros((2, 7)))


def test_parameter_encodings_round_trip():
    for s in (Symmetry.reflection([0, 0, -1], [0.3, 0.1, 0.05]), Symmetry.rotation([0, 1, 0], [0.1, -0.4, 0.2], 5),
              Symmetry.translation([0, 0, 0.07], 6)):
        back = param_to_symmetry(symmetry_to_param(s))
        assert back.kind is s.kind and back.fold == s.fold
        x = np.array([0.3, 0.2, -0.1])
        images = lambda sym: sorted(tuple(np.round(r @ x + t, 9)) for r, t in sym.transforms())
        assert images(back) == images(s)  # the same group (members may come in another order)
    # anything finite decodes to valid geometry
    rng = np.random.default_rng(0)
    for v in rng.normal(size=(200, 12)) * 3:
        b = param_to_box(v)
        assert np.all(b.lengths >= 0)
    for v in rng.normal(size=(200, 8)) * 3:
        s = param_to_symmetry(v)
        assert 2 <= s.fold <= 12


def test_symmetry_score_leaves_out_what_decoding_ignores():
    """A translation's q = (k − 1)·step does not enter the decoded group, so the inference score
    does not count it; every other entry, and q of reflections and rotations, counts."""
    t = symmetry_to_param(Symmetry.translation([0.5, 0.0, 0.0], 3))
    r = symmetry_to_param(Symmetry.reflection([1, 0, 0], [0.2, 0, 0]))
    target = torch.tensor(np.stack([t, r]), dtype=torch.float32)
    off_q = target.clone()
    off_q[:, 4:7] += 0.7  # q wrong by 0.7 in each coordinate
    err = symmetry_score_error(off_q, target)
    assert float(err[0]) == 0.0
    assert float(err[1]) == pytest.approx(3 * 0.49, rel=1e-5)
    # … and indeed the translation decodes to the same group with or without the error in q
    images = lambda sym: sorted(tuple(np.round(m @ np.ones(3) + v, 6)) for m, v in sym.transforms())
    assert images(param_to_symmetry(off_q[0].numpy())) == images(param_to_symmetry(t))
    off_step = target.clone()
    off_step[0, 1] += 0.1
    assert float(symmetry_score_error(off_step, target)[0]) == pytest.approx(0.01, rel=1e-4)


def test_training_reduces_the_loss(trees):
    torch.manual_seed(0)
    model = GrassAE()
    opt = torch.optim.Adam(model.parameters(), 3e-3)
    b = collate([plan_tree(h) for h in trees])
    w = LossWeights()
    first = float(model.loss(b, w, sample=False)["total"].detach())
    for _ in range(30):
        loss = model.loss(b, w)["total"]
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert float(model.loss(b, w, sample=False)["total"].detach()) < 0.5 * first


def test_free_decoding_caps_the_expanded_boxes(monkeypatch):
    """Nested symmetry groups multiply boxes, not nodes: the decode keeps every tree within
    MAX_EXPANDED_BOXES by making a split that would overrun it a box."""
    import core.model.grassae as G
    from core.assets import DEFAULT_MODEL
    from core.model.train import load_model

    model, _ = load_model(DEFAULT_MODEL)
    z = np.random.default_rng(4).normal(size=(300, model.n)) * 5.0  # wide: many nested groups
    free = [len(h.expand()) for h in model.decode(z)]
    assert max(free) > 40  # some trees do expand to many boxes
    monkeypatch.setattr(G, "MAX_EXPANDED_BOXES", 40)
    capped = model.decode(z)
    sizes = [len(h.expand()) for h in capped]
    assert max(sizes) <= 40 and min(sizes) >= 1
    # trees within the budget decode exactly as before
    monkeypatch.setattr(G, "MAX_EXPANDED_BOXES", 10 ** 9)
    again = model.decode(z)
    small = [k for k, n in enumerate(free) if n <= 20]
    assert small and all(capped[k].equals(again[k], atol=1e-6) for k in small)
