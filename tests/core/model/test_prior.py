import json

import numpy as np
import pytest

from core.assets import DEFAULT_DATASET, DEFAULT_MODEL
from core.cli import main
from core.formats import load_dataset
from core.model.evaluate import layout_of
from core.model.infer import infer_hierarchy
from core.model.plan import BOX, collate, plan_tree
from core.model.prior import (NodePrior, PriorError, _sweep, _SweepBank, bandwidth_schedule, build_prior, default_prior,
                              load_prior, median_knn_distance, prior_path, save_prior)
from core.model.train import load_model
from core.structure.synthesis import synthesize_one


@pytest.fixture(scope="module")
def shipped():
    import torch

    torch.set_num_threads(1)
    return load_model(DEFAULT_MODEL)[0], load_dataset(DEFAULT_DATASET, max_hierarchies=1)


def internal_codes(model, hierarchy):
    plan = plan_tree(hierarchy, subtrees=False)
    _, codes = model.encode(collate([plan]))
    return codes[plan.types != BOX]


def internal_part_sets(inferred):
    return {p for n in inferred.hierarchy.post_order() if n.children for p in [inferred.node_parts[id(n)]]}


def _sym_over_leaves_only(h) -> bool:
    return all(len(n.children) != 1 or not n.children[0].children for n in h.post_order())


def test_a_prior_of_one_hierarchy_steers_inference_to_it(shipped):
    """With a bank holding only the internal nodes of one hierarchy H (a narrow kernel), every merge
    that forms a node of H costs the least (log of the bank's size) and every other merge far more, so
    the greedy search must rebuild H's groups — which it does not without the prior. (H's symmetry
    nodes are over single parts, so that no image assembly outside the bank is ever needed.)"""
    model, ds = shipped
    for i in (0, 1, 2, 3, 500, 501, 600, 601, 700, 701):
        boxes, adj, syms = layout_of(ds[i])
        plain = infer_hierarchy(model, boxes, adj, syms, beam=1)
        for seed in range(10):  # a target hierarchy the plain search does not find
            target = synthesize_one(boxes, adj, syms, np.random.default_rng(seed))
            if target is None:
                continue
            target_inf = infer_hierarchy(model, boxes, adj, syms, beam=1,
                                         prior=NodePrior(internal_codes(model, target), 0.01, 1.0))
            if (internal_part_sets(target_inf) != internal_part_sets(plain)
                    and _sym_over_leaves_only(target_inf.hierarchy)):
                break
        else:
            continue
        break
    else:
        pytest.fail("no shape had a target hierarchy unlike the plain search's with symmetries over single parts")
    want = NodePrior(internal_codes(model, target_inf.hierarchy), bandwidth=0.01, weight=1.0)
    again = infer_hierarchy(model, boxes, adj, syms, beam=1, prior=want)
    assert internal_part_sets(again) == internal_part_sets(target_inf)
    got = internal_codes(model, again.hierarchy)
    nearest = np.linalg.norm(got[:, None] - want.codes[None], axis=2).min(1)
    assert np.median(nearest) < 1e-3  # its nodes are the bank's
    # weight 0 is the plain search
    zero = infer_hierarchy(model, boxes, adj, syms, beam=1, prior=NodePrior(want.codes, 0.01, 0.0))
    assert internal_part_sets(zero) == internal_part_sets(plain)


def test_build_prior_banks_the_internal_nodes_of_the_co_inferred_trees(shipped, tmp_path):
    model, ds = shipped
    layouts = [layout_of(ds[i]) for i in (0, 1, 500, 700)]
    one = build_prior(model, layouts, DEFAULT_MODEL, rounds=1, weight=0.7, scales=(3.0, 2.0), sweeps=0)
    want = np.concatenate([internal_codes(model, infer_hierarchy(model, *lay, beam=1).hierarchy) for lay in layouts])
    assert one.codes.shape == want.shape and np.allclose(one.codes, want, atol=1e-5)
    unit = median_knn_distance(want)
    assert one.info == {"rounds": 1, "shapes": 4, "bandwidth_unit": pytest.approx(unit, rel=1e-5),
                        "bandwidth_scales": [3.0, 2.0], "search": {"beam": 1}}
    assert one.weight == 0.7 and one.bandwidth == pytest.approx(3.0 * unit, rel=1e-5)
    two = build_prior(model, layouts, DEFAULT_MODEL, rounds=2, weight=0.7, scales=(3.0, 2.0), sweeps=0)
    again = np.concatenate([internal_codes(model, infer_hierarchy(model, *lay, beam=1, prior=one).hierarchy)
                            for lay in layouts])
    assert np.allclose(two.codes, again, atol=1e-5) and two.info["rounds"] == 2
    assert two.bandwidth == pytest.approx(2.5 * unit, rel=1e-5)  # annealed, in round 1's unit
    sym = build_prior(model, layouts, DEFAULT_MODEL, rounds=1, search={"symmetric": True}, sweeps=0)
    want = np.concatenate([internal_codes(model, infer_hierarchy(model, *lay, beam=1, symmetric=True).hierarchy)
                           for lay in layouts])
    assert np.allclose(sym.codes, want, atol=1e-5) and sym.info["search"] == {"beam": 1, "symmetric": True}
    assert sym.codes.shape != one.codes.shape or not np.allclose(sym.codes, one.codes)  # the search it was built with
    with pytest.raises(PriorError, match="scales"):
        build_prior(model, layouts, DEFAULT_MODEL, scales=(4.0, 0.0))
    with pytest.raises(PriorError, match="rounds"):
        build_prior(model, layouts, DEFAULT_MODEL, rounds=0)
    with pytest.raises(PriorError, match="no shapes"):
        build_prior(model, [], DEFAULT_MODEL)
    with pytest.raises(PriorError, match="sweeps"):
        build_prior(model, layouts, DEFAULT_MODEL, sweeps=-1)


def test_sequential_sweeps_reach_a_fixed_point_against_the_other_shapes(shipped):
    """A sweep re-infers each shape against the bank of the *other* shapes' current nodes and
    replaces its own; once a sweep changes nothing, every shape's hierarchy is what the search
    makes of it against the rest: a fixed point."""
    model, ds = shipped
    search = {"beam": 1, "symmetric": True}
    layouts = [layout_of(ds[i]) for i in (0, 1, 2, 3, 4, 5)]  # chairs: they share substructures
    start = [infer_hierarchy(model, *lay, **search).hierarchy for lay in layouts]
    own = [internal_codes(model, h) for h in start]
    bw = 2.0 * median_knn_distance(np.concatenate(own))
    rng = np.random.default_rng(0)
    changed = [_sweep(model, layouts, own, bw, 0.5, search, rng) for _ in range(6)]
    assert changed[0] > 0 and changed[-1] == 0, changed  # the sweeps did change hierarchies, then converged
    for k, lay in enumerate(layouts):
        others = NodePrior(np.concatenate([c for j, c in enumerate(own) if j != k]), bw, 0.5)
        again = internal_codes(model, infer_hierarchy(model, *lay, prior=others, **search).hierarchy)
        assert again.shape == own[k].shape and np.allclose(again, own[k], atol=1e-5)
    # build_prior: its rounds, then the same sweeps (same order: seed 0), stopping at the first that changes nothing
    p = build_prior(model, layouts, DEFAULT_MODEL, rounds=1, weight=0.5, scales=(2.0, 2.0), search=search, sweeps=6)
    assert p.info["sweeps"] == changed.index(0) + 1 and p.info["sweeps_changed"] == changed[:changed.index(0) + 1]
    assert p.codes.shape == np.concatenate(own).shape and np.allclose(p.codes, np.concatenate(own), atol=1e-5)
    assert p.bandwidth == pytest.approx(bw, rel=1e-5)
    assert build_prior(model, layouts, DEFAULT_MODEL, rounds=1, search=search, sweeps=0).info.get("sweeps") is None


def test_prior_files_round_trip_and_refuse_what_does_not_fit(tmp_path):
    codes = np.random.default_rng(0).normal(size=(50, 80)).astype(np.float32)
    p = NodePrior(codes, 9.0, 2.0, "abc", {"rounds": 2})
    f = tmp_path / "p.prior.npz"
    save_prior(p, f)
    q = load_prior(f)
    assert np.array_equal(q.codes, codes) and q.digest == p.digest and q.info == {"rounds": 2}
    assert repr(q) == repr(p) and repr(NodePrior(codes, 9.5, 2.0, "abc")) != repr(p)  # search cache keys
    d2 = ((codes[:3, None].astype(np.float64) - codes[None]) ** 2).sum(2)
    assert np.allclose(q.nll(codes[:3]), -np.log(np.exp(-d2 / (2 * 9.0 ** 2)).mean(1)), rtol=1e-6)
    assert np.allclose(q.penalty(codes[:3]), 2.0 * q.nll(codes[:3]))
    with pytest.raises(PriorError, match="another checkpoint"):
        load_prior(f, DEFAULT_MODEL)
    with pytest.raises(PriorError, match="entries"):
        load_prior(f, code_size=16)
    with pytest.raises(PriorError, match="do not match") as caught:  # (names the file and says what to do)
        q.nll(codes[:2, :16])
    assert str(caught.value).startswith(f"{f}: ") and "grass train prior" in str(caught.value)
    with pytest.raises(PriorError, match=r"^codes of shape \(2, 16\) do not match"):  # a prior made in memory
        p.nll(codes[:2, :16])
    with pytest.raises(PriorError, match="not found"):
        load_prior(tmp_path / "none.npz")
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(PriorError, match="not a node-prior file"):
        load_prior(tmp_path / "bad.npz")
    np.savez(tmp_path / "other.npz", codes=codes, meta=np.array(json.dumps({"format": "x"})))
    with pytest.raises(PriorError, match="not a node-prior file"):
        load_prior(tmp_path / "other.npz")
    lacking = json.dumps({"format": "grass-node-prior/2", "weight": 1, "model_digest": ""})
    np.savez(tmp_path / "lacking.npz", codes=codes, meta=np.array(lacking))
    with pytest.raises(PriorError, match="malformed"):
        load_prior(tmp_path / "lacking.npz")
    huge = json.dumps({"format": "grass-node-prior/2", "bandwidth": 1e400, "weight": 1, "model_digest": ""})
    np.savez(tmp_path / "huge.npz", codes=codes, meta=np.array(huge))
    with pytest.raises(PriorError, match="bandwidth"):
        load_prior(tmp_path / "huge.npz")
    old = json.dumps({"format": "grass-node-prior/1", "neighbours": 10, "weight": 1, "model_digest": ""})
    np.savez(tmp_path / "old.npz", codes=codes, meta=np.array(old))
    with pytest.raises(PriorError, match="earlier build.*grass train prior"):
        load_prior(tmp_path / "old.npz")
    with pytest.raises(PriorError, match="bandwidth"):
        NodePrior(codes, 0.0)
    bad = codes.copy()
    bad[3, 5] = np.nan
    with pytest.raises(PriorError, match="non-finite"):
        NodePrior(bad)
    with pytest.raises(PriorError, match="non-empty"):
        NodePrior(np.zeros((0, 80)))
    with pytest.raises(PriorError, match="JSON"):
        save_prior(NodePrior(codes, info={"when": object()}), tmp_path / "q.prior.npz")
    assert sorted(x.name for x in tmp_path.iterdir()) == ["bad.npz", "huge.npz", "lacking.npz", "old.npz", "other.npz",
                                                           "p.prior.npz"]  # no temp files


def test_the_density_rewards_what_is_frequent():
    """Unlike a distance to the nearest few, the kernel density tells a substructure that 30 training
    shapes share from one that 10 share, even when both have more than a few close codes."""
    rng = np.random.default_rng(1)
    a, b, far = np.zeros(8), np.full(8, 3.0), np.full(8, -3.0)
    bank = np.concatenate([a + 0.05 * rng.normal(size=(30, 8)), b + 0.05 * rng.normal(size=(10, 8))])
    p = NodePrior(bank, bandwidth=0.5, weight=1.0)
    na, nb, nf = p.nll(np.stack([a, b, far]).astype(np.float32))
    assert 0 <= na < nb < nf
    assert nb - na == pytest.approx(np.log(3.0), abs=0.05)  # the log of the frequencies' ratio
    assert median_knn_distance(bank, k=1) < 1e-4 < median_knn_distance(bank, k=5) < 1.0  # itself, then its cluster


def test_the_sweeps_bank_reads_the_other_shapes_nodes_as_a_prior_of_them_would():
    """A sweep gives shape k the density of every other shape's nodes by masking k's rows of one
    indexed bank: the same penalties as a NodePrior of the others, before and after a shape's
    nodes are replaced (also by nodes of another count), and no prior where no other shape has any."""
    rng = np.random.default_rng(3)
    own = [rng.normal(size=(n, 8)).astype(np.float32) for n in (3, 0, 5, 2)]
    bank = _SweepBank(own, bandwidth=0.7, weight=0.5)
    queries = rng.normal(size=(6, 8)).astype(np.float32)

    def check():
        for k in range(len(own)):
            ref = NodePrior(np.concatenate([c for j, c in enumerate(own) if j != k and len(c)]), 0.7, 0.5)
            assert np.allclose(bank.without(k).penalty(queries), ref.penalty(queries), rtol=1e-6, atol=1e-9)

    check()
    bank.replace(2, rng.normal(size=(1, 8)).astype(np.float32))
    assert own[2].shape == (1, 8)  # the sweep's arrays are updated in place
    check()
    lone = _SweepBank([np.zeros((2, 8), np.float32), np.zeros((0, 8), np.float32)], 0.7, 0.5)
    assert lone.without(0) is None and lone.without(1) is not None


def test_the_bandwidth_is_annealed_then_held():
    assert bandwidth_schedule(6, (4.0, 2.0)) == [4.0, 3.5, 3.0, 2.5, 2.0, 2.0]
    assert bandwidth_schedule(3, (2.0, 2.0)) == [2.0, 2.0, 2.0]
    assert bandwidth_schedule(3, (1.0, 2.0)) == [1.0, 1.5, 2.0]


def test_the_shipped_prior_belongs_to_the_shipped_model():
    assert prior_path(DEFAULT_MODEL).name == "ae.prior.npz"
    p = default_prior(DEFAULT_MODEL)
    assert p is not None and p.code_size == 80
    assert p.weight == 0.5 and p.info["rounds"] == 4 and p.info["shapes"] == 900
    assert 1 <= p.info["sweeps"] <= 8 and p.info["sweeps_changed"][-1] == 0  # the sweeps converged
    assert p.info["bandwidth_scales"] == [4.0, 2.0] and p.bandwidth == pytest.approx(2.0 * p.info["bandwidth_unit"])
    assert "training shapes" in p.info["selection"]


def test_train_prior_and_the_evaluations_prior_option(tmp_path, capsys):
    out = tmp_path / "p.prior.npz"
    assert main(["train", "prior", "--indices", "0:8", "--rounds", "1", "--sweeps", "2", "--out", str(out), "--quiet",
                 "--threads", "1"]) == 0
    p = load_prior(out, DEFAULT_MODEL)
    assert p.info["shapes"] == 8 and p.info["selection"] == "shapes 0:8" and 1 <= p.info["sweeps"] <= 2
    capsys.readouterr()

    def partial(*extra):
        assert main(["eval", "partial", "--indices", "0:8", "--json", "--threads", "1", *extra]) == 0
        return json.loads(capsys.readouterr().out)

    assert partial("--prior", str(out))["prior"]["nodes"] == len(p.codes)
    assert partial("--prior", "none")["prior"] is None
    shipped = partial()["prior"]
    assert shipped["path"].endswith("ae.prior.npz") and shipped["shapes"] == 900
    # a prior made for another checkpoint, a bad setting: exit 2 with a message, nothing written
    with np.load(out) as z:
        meta = json.loads(str(z["meta"]))
        meta["model_digest"] = "0" * 40
        np.savez(tmp_path / "other.prior.npz", codes=z["codes"], meta=np.array(json.dumps(meta)))
    assert main(["eval", "partial", "--indices", "0:8", "--prior", str(tmp_path / "other.prior.npz")]) == 2
    assert "another checkpoint" in capsys.readouterr().err
    assert main(["train", "prior", "--rounds", "0", "--out", str(tmp_path / "x.npz")]) == 2
    assert "--rounds" in capsys.readouterr().err and not (tmp_path / "x.npz").exists()
    assert main(["train", "prior", "--sweeps", "-1", "--out", str(tmp_path / "x.npz")]) == 2
    assert "--sweeps" in capsys.readouterr().err and not (tmp_path / "x.npz").exists()
    assert main(["train", "prior", "--weight", "inf", "--out", str(tmp_path / "x.npz")]) == 2
    assert "--weight" in capsys.readouterr().err and not (tmp_path / "x.npz").exists()
    for bad in ("0:2", "4:x", "nan"):
        assert main(["train", "prior", "--bandwidth", bad, "--out", str(tmp_path / "x.npz")]) == 2
        assert "--bandwidth" in capsys.readouterr().err and not (tmp_path / "x.npz").exists()


def test_a_prior_beside_any_checkpoint_is_found_and_keys_the_caches(tmp_path):
    import shutil

    from core.evaluation.descriptors import cache_key, resolved_search

    ckpt = tmp_path / "mine.pt"
    shutil.copy(DEFAULT_MODEL, ckpt)
    assert resolved_search(None, ckpt)["prior"] is None
    key = lambda what: cache_key(ckpt, DEFAULT_DATASET, [0, 1], what, search=resolved_search(None, ckpt))
    before = key("codes"), key("retrieval")
    assert main(["train", "prior", "--model", str(ckpt), "--indices", "0:6", "--rounds", "1", "--quiet",
                 "--threads", "1"]) == 0
    assert (tmp_path / "mine.prior.npz").is_file()
    found = resolved_search(None, ckpt)["prior"]
    assert found is not None and found.info["shapes"] == 6
    after = key("codes"), key("retrieval")
    assert before[0] != after[0] and before[1] != after[1]  # cached codes and retrieval results go with the prior
    assert resolved_search({"prior": None}, ckpt)["prior"] is None


class _Constant(NodePrior):
    """Every node costs the same: a finished tree's score is its error plus c per internal node."""

    def penalty(self, codes):
        return np.full(len(codes), self.weight)


@pytest.mark.parametrize("search", [{"beam": 1}, {"beam": 1, "symmetric": True},
                                    {"beam": 4, "lookahead": True, "pick": "recon"}])
def test_a_finished_tree_pays_for_exactly_its_own_nodes(shipped, search):
    """Whatever path the search took — symmetry merges that absorb assembled images included — the
    score of the tree it returns is that tree's reconstruction error plus the penalties of the
    internal nodes it has, no more."""
    model, ds = shipped
    c = 0.05
    prior = _Constant(np.zeros((1, 80), np.float32), 1, c)
    for i in list(range(0, 500, 25)) + [500 + 17 * k for k in range(12)]:
        boxes, adj, syms = layout_of(ds[i])
        inf = infer_hierarchy(model, boxes, adj, syms, prior=prior, **search)
        plan = plan_tree(inf.hierarchy, subtrees=False)
        err = float(model.recon_errors(collate([plan]))[0]) * int((plan.types == BOX).sum())
        internal = [n for n in inf.hierarchy.post_order() if n.children]
        assert inf.score == pytest.approx(err + c * len(internal), rel=1e-6, abs=1e-9), ds[i].name


def test_training_over_a_checkpoint_warns_about_its_stale_prior(tmp_path, capsys):
    import shutil

    from core.cli import _warn_stale_priors

    shutil.copy(DEFAULT_MODEL, tmp_path / "last.pt")
    good = NodePrior(np.zeros((2, 80), np.float32), 1, 1.0, load_prior(prior_path(DEFAULT_MODEL)).model_digest)
    save_prior(good, tmp_path / "last.prior.npz")
    _warn_stale_priors(tmp_path)
    assert capsys.readouterr().err == ""  # it fits the checkpoint
    save_prior(NodePrior(good.codes, 1, 1.0, "0" * 40), tmp_path / "last.prior.npz")
    _warn_stale_priors(tmp_path)
    err = capsys.readouterr().err
    assert "warning" in err and "grass train prior --model" in err and (tmp_path / "last.prior.npz").is_file()


def test_leaving_rows_out_of_the_bank_checks_the_range():
    from core.model.prior import NodePrior, PriorError

    bank = NodePrior(np.random.default_rng(0).normal(size=(5, 4)), bandwidth=1.0)
    q = np.zeros((2, 4))
    assert np.all(np.isfinite(bank.nll(q, exclude=(1, 3))))
    for bad in ((0, 5), (4, 9), (3, 1), (-1, 2)):
        with pytest.raises(PriorError, match="cannot leave out rows"):
            bank.nll(q, exclude=bad)
    with pytest.raises(PriorError, match=r"shape \(4,\)"):
        bank.nll(np.zeros(4))
