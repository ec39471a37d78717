"""The adversarial stage (core.model.gan) on a small slice of the default data set and the shipped model."""
import copy
import json
from dataclasses import replace

import numpy as np
import pytest
import torch

from core.assets import DEFAULT_DATASET, DEFAULT_MODEL
from core.cli import main
from core.errors import GrassError
from core.evaluation.generation import sample_structures
from core.formats import load_dataset
from core.model.gan import (Discriminator, GanConfig, _candidates, _pool, box_features, decode_along, gan_shapes,
                            train_gan, whiten_latent)
from core.model.grassae import box_error
from core.model.plan import collate, plan_tree
from core.model.train import CheckpointError, load_checkpoint, load_model


@pytest.fixture(scope="module")
def small():
    torch.set_num_threads(1)
    ds = load_dataset(DEFAULT_DATASET, max_hierarchies=2)
    ds.shapes = ds.shapes[::25]  # 40 shapes, every category
    return ds


@pytest.fixture(scope="module")
def shipped():
    return load_model(DEFAULT_MODEL)


def _cfg(**kw):
    base = dict(steps=6, batch_size=8, candidates=3, save_every=3, seed=1)
    return GanConfig(**(base | kw))


def test_the_discriminator_reuses_the_encoder_and_sees_boxes_frame_free(shipped):
    ae, _ = shipped
    d = Discriminator.from_autoencoder(ae)
    for name in ("adj_enc", "sym_enc"):
        for a, b in zip(getattr(d, name).state_dict().values(), getattr(ae, name).state_dict().values()):
            assert torch.equal(a, b)
    assert d.box_enc[0].in_features == 9
    # one box, its axes in another order and with other signs: the same features; another box: not
    v = torch.tensor([[0.1, 0.2, 0.3, 0.5, 0.3, 0.2, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]])
    w = torch.tensor([[0.1, 0.2, 0.3, 0.3, 0.5, 0.2, 0.0, -1.0, 0.0, -1.0, 0.0, 0.0]])
    assert torch.allclose(box_features(v), box_features(w), atol=1e-6)
    u = v.clone()
    u[0, 3] = 0.6
    assert not torch.allclose(box_features(v), box_features(u), atol=1e-3)


def test_decoding_along_a_shapes_own_hierarchy_from_its_code_reconstructs_it(small, shipped):
    ae, _ = shipped
    plans = [plan_tree(s.hierarchies[0], subtrees=False) for s in small.shapes[:12]]
    b = collate(plans)
    with torch.no_grad():
        mu, _ = ae.encode(b)
        boxes, syms, logits = decode_along(ae, b, torch.from_numpy(mu))
        leaves = torch.from_numpy(b.box_nodes)
        err = box_error(boxes[leaves], torch.from_numpy(b.boxes[b.box_nodes]), 1.0)
        # the same codes along other shapes' hierarchies (rolled by one) reconstruct far worse
        other = collate(plans[1:] + plans[:1])
        ob, _, _ = decode_along(ae, other, torch.from_numpy(mu))
        oerr = box_error(ob[torch.from_numpy(other.box_nodes)], torch.from_numpy(other.boxes[other.box_nodes]), 1.0)
    assert float(err.mean()) < 0.2 and float(oerr.mean()) > 4 * float(err.mean())
    # the node classifier reads each node's own type off its decoded code, SYM rows carry parameters
    assert (logits.argmax(1).numpy() == b.types).mean() > 0.95
    sym_rows = b.types == 2
    assert sym_rows.any() and torch.all(syms[torch.from_numpy(~sym_rows)] == 0)
    assert float(((syms[torch.from_numpy(sym_rows)] - torch.from_numpy(b.syms[sym_rows])) ** 2).sum(1).mean()) < 0.05


def test_candidates_are_the_hierarchies_whose_codes_are_nearest_each_code(small, shipped):
    ae, _ = shipped
    ae = copy.deepcopy(ae)
    shapes = list(range(len(small)))
    pool = _pool(ae, small, shapes, 4, whiten=True)
    n_plans = sum(len(small[i].hierarchies) for i in shapes)
    assert len(pool.plans) == n_plans == 80 and pool.coords.shape == (n_plans, 4)
    assert pool.latents.shape == (n_plans, ae.n) and np.array_equal(pool.coords, pool.latents[:, :4])
    assert np.allclose(pool.coords.mean(0), 0, atol=1e-5) and np.allclose(pool.coords.std(0, ddof=1), 1, atol=1e-4)
    # each hierarchy has a code of its own: a shape's two hierarchies are two trees, two codes
    assert np.abs(pool.latents[0] - pool.latents[1]).max() > 0.1
    z = np.zeros((3, ae.n), np.float32)
    z[:, :4] = pool.coords[[5, 17, 30]]  # codes placed on three hierarchies' coordinates
    cand = _candidates(pool, z, 1, np.random.default_rng(0), extra=2)
    assert cand.shape == (3, 3) and list(cand[:, 0]) == [5, 17, 30]
    assert ((0 <= cand) & (cand < n_plans)).all()


def test_the_discriminator_learns_to_tell_and_the_generator_to_fool(small, tmp_path):
    # the generator held still (a negligible learning rate): D comes to tell real from generated
    tell = train_gan(small, DEFAULT_MODEL, tmp_path / "d", _cfg(steps=120, save_every=40, lr_d=3e-3, lr_g=1e-12,
                                                              recon=0.0, structure=0.0), progress=False)
    h = tell["gan"]["history"]
    assert h[-1]["d_real"] > 0.6 and h[-1]["d_fake"] < 0.4 and h[-1]["d_loss"] < h[0]["d_loss"]
    # then that discriminator held still: the generator learns to fool it
    disc_state = tell["gan"]["discriminator"]
    d = Discriminator(load_model(tmp_path / "d" / "last.pt")[0].config)
    d.load_state_dict(disc_state)
    fool = train_gan(small, tmp_path / "d" / "last.pt", tmp_path / "g",
                     _cfg(steps=40, save_every=20, lr_d=1e-12, lr_g=2e-3, recon=0.0, structure=0.0),
                     progress=False, discriminator=d)
    g = fool["gan"]["history"]
    assert g[-1]["g_adv"] < g[0]["g_adv"] and g[-1]["d_fake"] > g[0]["d_fake"]


def test_a_generator_checkpoint_is_a_model_and_a_resume_is_exact(small, tmp_path):
    full = train_gan(small, DEFAULT_MODEL, tmp_path / "full", _cfg(), progress=False)
    train_gan(small, DEFAULT_MODEL, tmp_path / "half", _cfg(steps=3), progress=False)
    resumed = train_gan(small, DEFAULT_MODEL, tmp_path / "half", _cfg(), resume=True, progress=False)
    assert resumed["gan"]["step"] == full["gan"]["step"] == 6
    for k, v in full["model"].items():
        assert torch.allclose(v, resumed["model"][k], atol=1e-6), k
    for k, v in full["gan"]["discriminator"].items():
        assert torch.allclose(v, resumed["gan"]["discriminator"][k], atol=1e-6), k
    ae0, _ = load_model(DEFAULT_MODEL)
    ae, cfg = load_model(tmp_path / "full" / "last.pt")
    assert any(not torch.equal(a, b) for a, b in zip(ae.state_dict().values(), ae0.state_dict().values()))
    cfg0 = load_model(DEFAULT_MODEL)[1]
    assert ae.sampler is not None and cfg.model.sampler and ae0.sampler is None
    assert cfg.model.sampler == ae.n and replace(cfg.model, sampler=0) == cfg0.model and cfg.loss == cfg0.loss
    assert ae.shape_extent == ae0.shape_extent
    state = load_checkpoint(tmp_path / "full" / "last.pt")
    assert state["split"] == load_checkpoint(DEFAULT_MODEL)["split"]
    assert json.loads(state["gan"]["config"])["candidates"] == 3
    # sampling goes through f_l, which the run moved off the identity it started as
    z = torch.randn(4, ae.n, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        lat = ae.sample_latent(z)
    assert not torch.allclose(lat, z)
    samples = sample_structures(ae, 4, seed=0)
    assert [len(h.expanded_boxes()) for h in samples] == [len(h.expanded_boxes()) for h in ae.decode(lat)]
    assert all(len(h.expanded_boxes()) >= 1 for h in samples)
    # a resume that would change the run's settings is refused
    other = copy.copy(small)  # the same number of shapes, another data set
    other.name = "another"
    with pytest.raises(CheckpointError, match="resume it with that data set"):
        train_gan(other, DEFAULT_MODEL, tmp_path / "half", _cfg(steps=9), resume=True, progress=False)
    with pytest.raises(CheckpointError, match="candidates changed"):
        train_gan(small, DEFAULT_MODEL, tmp_path / "half", _cfg(steps=9, candidates=2), resume=True, progress=False)
    with pytest.raises(CheckpointError, match="not an adversarial run"):
        import shutil

        (tmp_path / "ae").mkdir()
        shutil.copy(DEFAULT_MODEL, tmp_path / "ae" / "last.pt")
        train_gan(small, DEFAULT_MODEL, tmp_path / "ae", _cfg(), resume=True, progress=False)


def test_held_out_shapes_stay_out_and_categories_select(shipped):
    full = load_dataset(DEFAULT_DATASET, max_hierarchies=1)
    state = load_checkpoint(DEFAULT_MODEL)
    train = set(state["split"]["train"])
    picked = gan_shapes(full, state, None, DEFAULT_MODEL)
    assert set(picked) == train and len(picked) == 900
    bikes = gan_shapes(full, state, ["bike"], DEFAULT_MODEL)
    assert bikes and all(full[i].category == "bike" and i in train for i in bikes)
    with pytest.raises(GrassError, match=r"no shape of the categories \['boat'\]"):
        gan_shapes(full, state, ["boat"], DEFAULT_MODEL)
    bare = copy.copy(full)
    bare.shapes = [copy.copy(s) for s in full.shapes[:5]]
    for s in bare.shapes:
        s.hierarchies = []
    with pytest.raises(GrassError, match="at least two training shapes with hierarchies"):
        gan_shapes(bare, state, None, DEFAULT_MODEL)


def test_bad_settings_and_runs_are_refused_with_a_message(small, tmp_path, capsys):
    with pytest.raises(GrassError, match="steps 0.*batch_size 1"):
        GanConfig(steps=0, batch_size=1).check()
    with pytest.raises(GrassError, match="lr_g nan"):
        GanConfig(lr_g=float("nan")).check()
    with pytest.raises(GrassError, match="around -1"):
        GanConfig(around=-1.0).check()
    with pytest.raises(GrassError, match="around 0.5 with sampler_dims 8"):
        GanConfig(around=0.5, sampler_dims=8).check()
    with pytest.raises(CheckpointError, match="not found"):
        train_gan(small, tmp_path / "missing.pt", tmp_path / "x", _cfg(), progress=False)
    assert main(["train", "gan", "--out", str(tmp_path / "r"), "--steps", "0"]) == 2
    assert "steps 0" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()
    assert main(["train", "gan", "--out", str(tmp_path / "r"), "--resume"]) == 2
    assert "holds no run to continue" in capsys.readouterr().err


def test_the_command_trains_a_generator_that_grass_eval_generation_samples(tmp_path, capsys):
    small_set = load_dataset(DEFAULT_DATASET, max_hierarchies=1)
    small_set.shapes = small_set.shapes[::50]
    from core.formats import save_dataset

    data = tmp_path / "small.npz"
    save_dataset(small_set, data)
    run = tmp_path / "run"
    assert main(["train", "gan", "--data", str(data), "--out", str(run), "--steps", "4", "--batch-size", "4",
                 "--save-every", "2", "--quiet", "--threads", "1"]) == 0
    assert (run / "last.pt").is_file() and (run / "gan_config.json").is_file()
    assert main(["train", "gan", "--data", str(data), "--out", str(run), "--steps", "4"]) == 2
    assert "holds a run already" in capsys.readouterr().err
    assert main(["eval", "generation", "--model", str(run / "last.pt"), "--data", str(data), "--samples", "6",
                 "--json", "--threads", "1"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["samples"] == 6 and 0.0 <= out["coverage"] <= 1.0


def test_whitening_the_latent_space_changes_no_decoded_code_and_fills_the_prior(small):
    ae, _ = load_model(DEFAULT_MODEL)
    before = copy.deepcopy(ae)
    b = collate([plan_tree(s.hierarchies[0], subtrees=False) for s in small.shapes])
    mu, _ = ae.encode(b)
    new = whiten_latent(ae, mu)
    mu2, _ = ae.encode(b)
    assert np.allclose(mu2, new, atol=1e-3)
    assert np.allclose(mu2.mean(0)[:20], 0, atol=1e-3)
    cov = np.cov(mu2[:, :20].T)  # principal directions first, each of unit variance (40 shapes: 39 of them)
    assert np.allclose(cov, np.eye(20), atol=2e-3)
    assert np.abs(mu).max() < 1.5 < np.abs(mu2).max()  # the latents did move
    with torch.no_grad():  # but every shape's root code, and so what it decodes to, is as it was
        assert torch.allclose(ae.root_dec(torch.from_numpy(mu2)), before.root_dec(torch.from_numpy(mu)), atol=1e-4)
    h0, h1 = before.decode(mu, start_from_latent=True), ae.decode(mu2)
    assert [len(h.expanded_boxes()) for h in h0] == [len(h.expanded_boxes()) for h in h1]
    with pytest.raises(GrassError, match="finite latent means"):
        whiten_latent(ae, np.full((3, ae.n), np.nan))


def test_the_app_layers_studio_samples_a_generator_through_its_sampler(small, tmp_path):
    from core.studio import Studio

    train_gan(small, DEFAULT_MODEL, tmp_path / "g", _cfg(steps=2, save_every=2), progress=False)
    studio = Studio.load(tmp_path / "g" / "last.pt")
    got = studio.sample(3, seed=5)
    z = np.random.default_rng(5).standard_normal((3, studio.feature_size)).astype(np.float32)
    with torch.no_grad():
        want = studio.model.sample_latent(torch.from_numpy(z)).numpy()
    assert np.allclose(np.stack([s.code for s in got]), want, atol=1e-5) and not np.allclose(want, z)
    plain = Studio.load(DEFAULT_MODEL).sample(3, seed=5)  # a plain autoencoder's codes are the draws
    assert np.allclose(np.stack([s.code for s in plain]), z)


def test_whitening_fewer_shapes_than_latent_coordinates_keeps_other_codes_in_scale(small):
    ae, _ = load_model(DEFAULT_MODEL)
    b = collate([plan_tree(s.hierarchies[0], subtrees=False) for s in small.shapes])
    mu, _ = ae.encode(b)
    whiten_latent(ae, mu[:10])  # 10 shapes: their means span 9 of the 80 directions
    mu2, _ = ae.encode(b)
    # the other 30 shapes' means land at the training shapes' scale, not thousands of units out
    assert np.abs(mu2[10:]).max() < 30
    with pytest.raises(GrassError, match="no spread to whiten"):
        whiten_latent(load_model(DEFAULT_MODEL)[0], np.repeat(mu[:1], 5, axis=0))


def test_a_diverging_run_stops_with_a_message_and_keeps_no_broken_checkpoint(small, tmp_path):
    from core.model.train import TrainingDivergedError

    with pytest.raises(TrainingDivergedError, match="diverged"):
        train_gan(small, DEFAULT_MODEL, tmp_path / "x", _cfg(steps=30, save_every=1, lr_g=1e12, lr_d=1e12),
                  progress=False)
    if (tmp_path / "x" / "last.pt").is_file():  # what was written before is a loadable model
        load_model(tmp_path / "x" / "last.pt")


def test_a_generator_is_not_an_autoencoder_to_fine_tune(small, tmp_path):
    from core.model.config import TrainConfig
    from core.model.train import train

    train_gan(small, DEFAULT_MODEL, tmp_path / "g", _cfg(steps=1, save_every=1), progress=False)
    cfg = TrainConfig(epochs=1, batch_size=16, **{k: v for k, v in vars(load_model(DEFAULT_MODEL)[1]).items()
                                                  if k in ("model",)})
    with pytest.raises(CheckpointError, match="a generator of the adversarial stage"):
        train(small, cfg, tmp_path / "ae", init=tmp_path / "g" / "last.pt", progress=False)


def test_a_low_dimensional_sampler_reads_only_the_first_coordinates(small, tmp_path):
    state = train_gan(small, DEFAULT_MODEL, tmp_path / "k", _cfg(steps=2, save_every=2, sampler_dims=4, cover=1.0),
                      progress=False)
    ae, cfg = load_model(tmp_path / "k" / "last.pt")
    assert cfg.model.sampler == 4 and ae.sampler[0].in_features == 4 and "cover" in state["gan"]["history"][-1]
    z = torch.randn(5, ae.n)
    w = z.clone()
    w[:, 4:] = torch.randn(5, ae.n - 4)  # other trailing coordinates: the same latent codes
    with torch.no_grad():
        assert torch.equal(ae.sample_latent(z), ae.sample_latent(w))
        assert not torch.allclose(ae.sample_latent(z), ae.sample_latent(z.roll(1, 0)))
    with pytest.raises(GrassError, match="--sampler-dims 81"):
        train_gan(small, DEFAULT_MODEL, tmp_path / "bad", _cfg(sampler_dims=81), progress=False)


def test_draws_around_the_training_codes_keep_the_kept_hierarchies_near_their_own(small, tmp_path):
    # around the shapes' own codes, the node classifier already knows the hierarchies it is asked for:
    # the structure loss starts far below that of draws of N(0, I)
    near = train_gan(small, DEFAULT_MODEL, tmp_path / "a", _cfg(steps=1, save_every=1, around=0.05), progress=False)
    far = train_gan(small, DEFAULT_MODEL, tmp_path / "b", _cfg(steps=1, save_every=1), progress=False)
    assert near["gan"]["history"][0]["g_structure"] < 0.5 * far["gan"]["history"][0]["g_structure"]
