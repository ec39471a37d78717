import json

import pytest

from core.cli import main
from core.dataset import DataSet
from core.formats import load_dataset, save_dataset


def run_json(capsys, *args):
    assert main(["eval", *map(str, args), "--json", "--threads", "1"]) == 0
    return json.loads(capsys.readouterr().out)


def test_rules_json_and_plots(capsys, tmp_path):
    r = run_json(capsys, "rules", "--plots", tmp_path)
    assert r["total"] == 7 and set(r["per_rule"]) == {"M1", "M2", "G1", "G2", "G3", "A1", "A2"}
    # the shipped model and prior, the default search, the data's front view: what the README reports
    got = {k: v["variants_passed"] for k, v in r["per_rule"].items()}
    assert got == {"M1": 3, "M2": 3, "G1": 3, "G2": 3, "G3": 2, "A1": 3, "A2": 3}
    assert [c["variant"] for c in r["per_rule"]["G3"]["cases"] if not c["passed"]] == ["columns"]
    assert (r["passed"], r["learned_passed"], r["learned_total"]) == (6, 4, 5)
    assert (tmp_path / "rules.png").read_bytes()[:4] == b"\x89PNG"


def test_consistency_json(capsys, small_data):
    r = run_json(capsys, "consistency", "--data", small_data, "--test-per-category", 1,
                 "--categories", "chair,candelabra")
    assert 0 <= r["train"] <= 1 and 0 <= r["test"] <= 1
    assert set(r["per_category"]) == {"chair", "candelabra"} and "fresh procedural" in r["split"]
    assert set(r["paper_categories"]) == {"categories", "train", "test"}
    nt = r["without_ties"]  # the diagnostic beside C: ties count against C but not against it
    assert 0 <= nt["train"] <= 1 and 0 <= nt["test"] <= 1 and "not C" in nt["note"]
    assert all(v["train"]["c_without_ties"] is None or v["train"]["c_without_ties"] >= 0 for v in r["per_category"].values())
    assert r["failed_shapes"] == {"train": [], "test": []}


def test_retrieval_json(capsys, small_data, tmp_path):
    r = run_json(capsys, "retrieval", "--data", small_data, "--plots", tmp_path)
    assert r["shapes"] == 30 and 0 <= r["accuracy"] <= 1 and 0 <= r["mean_average_precision"] <= 1
    assert set(r["baselines"]) == {"root", "d2"} and set(r["per_category"]) == {
        "chair", "bike", "airplane", "excavator", "candelabra"}
    assert (tmp_path / "retrieval_pr.png").is_file()
    curve = r["per_category"]["chair"]["pr_curve"]  # the PR curves themselves, not only the PNG
    assert len(curve["recall"]) == len(curve["precision"]) == 101 and curve["recall"][-1] == 1.0
    assert all(0 <= p <= 1 for p in curve["precision"]) and r["failed_shapes"] == []


def test_partial_json(capsys, small_data):
    r = run_json(capsys, "partial", "--data", small_data, "--per-category", 2)
    for k in (1, 5, 10):
        assert 0 <= r[f"precision_at_{k}"] <= 1
    assert r["failed_shapes"] == []


def test_generation_json(capsys, small_data):
    r = run_json(capsys, "generation", "--data", small_data, "--samples", 6, "--references", 6, "--baselines")
    for k in ("coverage", "mmd", "one_nn_accuracy", "connected_fraction"):
        assert k in r and k in r["baselines"]["training_shapes"] and k in r["baselines"]["reconstructions"]
    assert r["samples"] == 6 and r["references"] == 6 and 0 < r["coverage"] <= 1


def test_bad_inputs_exit_2_with_a_message(capsys, small_data, tmp_path):
    assert main(["eval", "retrieval", "--model", str(tmp_path / "none.pt"), "--data", str(small_data)]) == 2
    assert "not found" in capsys.readouterr().err
    ds = load_dataset(small_data)
    for s in ds.shapes:
        s.labels = None
    save_dataset(ds, tmp_path / "nolabels.npz")
    assert main(["eval", "partial", "--data", str(tmp_path / "nolabels.npz")]) == 2
    assert "labels" in capsys.readouterr().err
    assert main(["eval", "retrieval", "--data", str(small_data), "--categories", "teapot"]) == 2
    assert "teapot" in capsys.readouterr().err
    # a --plots path that cannot be a folder is refused before any work: nothing on stdout
    blocker = tmp_path / "afile"
    blocker.write_text("")
    for plots in (blocker, blocker / "sub"):
        assert main(["eval", "rules", "--json", "--plots", str(plots)]) == 2
        out = capsys.readouterr()
        assert out.out == "" and "is a file, not a folder" in out.err
    # so is a --cache folder, before any shape is inferred
    assert main(["eval", "consistency", "--json", "--data", str(small_data), "--cache", str(blocker / "c")]) == 2
    out = capsys.readouterr()
    assert out.out == "" and "--cache" in out.err and "is a file, not a folder" in out.err
    for args, what in ((["--seed", "-1"], "--seed -1"), (["--points", "-3"], "--points -3"),
                       (["--samples", "1"], "--samples 1")):
        assert main(["eval", "generation", "--data", str(small_data)] + args) == 2
        assert what in capsys.readouterr().err
    # one shape of each sub-class: no query has a match, said before any inference
    one = DataSet([s for k, s in enumerate(ds.shapes) if s.subclass and
                   all(t.subclass != s.subclass or t.category != s.category for t in ds.shapes[:k])])
    save_dataset(one, tmp_path / "one.npz")
    assert main(["eval", "retrieval", "--data", str(tmp_path / "one.npz")]) == 2
    assert "two shapes of one sub-class" in capsys.readouterr().err


@pytest.mark.parametrize("cmd", ["rules", "consistency", "retrieval", "partial", "generation"])
def test_help_lists_the_common_options(cmd, capsys):
    with pytest.raises(SystemExit):
        main(["eval", cmd, "--help"])
    out = capsys.readouterr().out
    for opt in ("--model", "--data", "--json", "--plots"):
        assert opt in out


def test_consistency_uses_a_split_recorded_in_the_checkpoint(capsys, small_data, tmp_path):
    import torch

    from core.assets import DEFAULT_MODEL

    state = torch.load(DEFAULT_MODEL, map_location="cpu", weights_only=False)
    state["split"] = {"train": list(range(0, 30, 2)), "validation": list(range(1, 30, 2))}
    ckpt = tmp_path / "split.pt"
    torch.save(state, ckpt)
    r = run_json(capsys, "consistency", "--model", ckpt, "--data", small_data, "--categories", "chair,bike")
    assert r["split"] == "the split recorded in the checkpoint"
    assert set(r["per_category"]) == {"chair", "bike"}
    state["split"]["data"] = {"name": "some other data set", "shapes": 1000}  # not this data set: ignored
    torch.save(state, ckpt)
    r = run_json(capsys, "consistency", "--model", ckpt, "--data", small_data, "--categories", "chair,bike",
                 "--test-per-category", 1)
    assert r["split"] != "the split recorded in the checkpoint" and "fresh procedural" in r["split"]


def test_consistency_with_held_out_data(capsys, small_data, tmp_path):
    r = run_json(capsys, "consistency", "--data", small_data, "--test-data", small_data, "--categories", "candelabra")
    assert r["train"] == pytest.approx(r["test"])  # the same shapes on both sides
    assert r["split"].startswith("held-out shapes from")
    # two different sets of candelabra: each one's C is the same as training shapes and as held-out ones
    ds = load_dataset(small_data)
    cand = [s for s in ds.shapes if s.category == "candelabra"]
    for name, part in (("a", cand[:3]), ("b", cand[3:])):
        save_dataset(DataSet(shapes=part, name=name, metadata=ds.metadata), tmp_path / f"{name}.npz")
    ab = run_json(capsys, "consistency", "--data", tmp_path / "a.npz", "--test-data", tmp_path / "b.npz")
    ba = run_json(capsys, "consistency", "--data", tmp_path / "b.npz", "--test-data", tmp_path / "a.npz")
    assert ab["test"] == pytest.approx(ba["train"]) and ab["train"] == pytest.approx(ba["test"])
    assert ab["train"] != pytest.approx(ab["test"])  # two sets, two figures


def test_rules_in_another_plane(capsys):
    auto = run_json(capsys, "rules")
    front = run_json(capsys, "rules", "--plane", "front")
    side = run_json(capsys, "rules", "--plane", "side")
    # the default set's mirror planes face z: its front view, where auto lays them, is the z–y plane
    assert (auto["plane"], front["plane"], side["plane"]) == ("side", "front", "side")
    assert auto["plane_from"].endswith("default_dataset.npz") and front["plane_from"] is None
    assert side["total"] == 7
    trees = lambda r: [c["tree"] for v in r["per_rule"].values() for c in v["cases"]]
    assert len(trees(side)) == len(trees(front)) and trees(side) != trees(front)  # the turn reaches inference
    assert trees(auto) == trees(side)
    with pytest.raises(SystemExit) as e:  # argparse: unknown choice
        main(["eval", "rules", "--plane", "diagonal"])
    assert e.value.code == 2 and "--plane" in capsys.readouterr().err


def test_symmetric_search_is_the_default_and_says_what_it_imposes(capsys):
    on = run_json(capsys, "rules", "--prior", "none")
    off = run_json(capsys, "rules", "--prior", "none", "--no-symmetric")
    assert on["search"] == {"beam": 1, "symmetric": True} and off["search"] == {"beam": 1, "symmetric": False}
    assert on["enforced"] == ["M1", "M2"] and off["enforced"] == []
    assert on["per_rule"]["M1"]["passed"] and on["per_rule"]["M2"]["passed"]
    assert on["learned_total"] == 5 and on["learned_passed"] == on["passed"] - 2
    assert off["learned_total"] == 7 and off["learned_passed"] == off["passed"]


def test_a_prior_built_for_the_other_search_is_flagged(capsys, tmp_path):
    from core.assets import DEFAULT_MODEL
    from core.model.prior import load_prior, save_prior

    shipped = load_prior(DEFAULT_MODEL.with_suffix(".prior.npz"), DEFAULT_MODEL)
    assert shipped.info["search"]["symmetric"] is True  # built by grass train prior with the default search
    old = tmp_path / "old.prior.npz"
    shipped.info = {k: v for k, v in shipped.info.items() if k != "search"}  # as built before the setting
    save_prior(shipped, old)
    assert main(["eval", "rules", "--prior", str(old), "--json"]) == 0
    err = capsys.readouterr().err
    assert "co-inferred without the symmetric search" in err and "--no-symmetric" in err
    assert main(["eval", "rules", "--prior", str(old), "--no-symmetric", "--json"]) == 0
    assert "warning" not in capsys.readouterr().err


def test_scorer_option(capsys, small_data, small_scorer):
    plain = run_json(capsys, "rules")
    scored = run_json(capsys, "rules", "--scorer", small_scorer)
    assert plain["scorer"] is None and scored["scorer"] == str(small_scorer)
    trees = lambda r: [c["tree"] for v in r["per_rule"].values() for c in v["cases"]]
    assert trees(scored) != trees(plain)  # the scorer's search, not the model's
    r = run_json(capsys, "partial", "--data", small_data, "--per-category", 2, "--scorer", small_scorer)
    assert r["scorer"] == str(small_scorer)
    assert main(["eval", "rules", "--scorer", str(small_scorer) + ".missing"]) == 2
    assert "scorer checkpoint" in capsys.readouterr().err


def test_search_options_reach_every_inferring_command(capsys, small_data):
    r = run_json(capsys, "rules", "--singletons", "zero", "--prior", "none")
    assert r["search"] == {"beam": 1, "symmetric": True, "singletons": "zero"} and r["prior"] is None
    assert r["per_rule"]["M1"]["passed"]
    r = run_json(capsys, "partial", "--data", small_data, "--per-category", 2, "--beam", 2, "--pick", "recon")
    assert r["search"] == {"beam": 2, "symmetric": True, "pick": "recon"}
    r = run_json(capsys, "retrieval", "--data", small_data, "--lookahead")
    assert r["search"] == {"beam": 1, "symmetric": True, "lookahead": True}
    assert main(["eval", "rules", "--beam", "0"]) == 2
    assert "--beam" in capsys.readouterr().err


def test_consistency_reports_the_rule_reference(capsys, small_data):
    from core.evaluation.consistency import consistency_of, rule_trees

    r = run_json(capsys, "consistency", "--data", small_data, "--test-data", small_data,
                 "--categories", "chair,candelabra", "--singletons", "zero")
    assert r["search"]["singletons"] == "zero" and set(r["rule_hierarchies"]) == {"smallest_first", "grow_largest"}
    ds = load_dataset(small_data)
    for name, grow in (("smallest_first", False), ("grow_largest", True)):
        ref = r["rule_hierarchies"][name]
        assert set(ref["per_category"]) == {"chair", "candelabra"} and ref["train"] == pytest.approx(ref["test"])
        want = consistency_of(rule_trees(ds, grow=grow), ["chair", "candelabra"])
        assert ref["train"] == pytest.approx(want["c"]) and ref["train"] != pytest.approx(r["random_hierarchies"]["c"])


def test_rules_compare_reports_agreement_across_checkpoints(capsys, small_scorer):
    from core.assets import DEFAULT_MODEL

    alone = run_json(capsys, "rules", "--singletons", "zero", "--prior", "none")
    other = run_json(capsys, "rules", "--singletons", "zero", "--prior", "none", "--model", small_scorer)
    r = run_json(capsys, "rules", "--singletons", "zero", "--prior", "none", "--compare", small_scorer)
    assert r["per_rule"] == alone["per_rule"]  # the top level is still --model's own result
    ag = r["agreement"]
    assert [m["model"] for m in ag["models"]] == [str(DEFAULT_MODEL), str(small_scorer)]
    for rule, v in ag["per_rule"].items():
        assert v["variants_passed"] == [alone["per_rule"][rule]["variants_passed"],
                                        other["per_rule"][rule]["variants_passed"]]
        assert v["models_passed"] == alone["per_rule"][rule]["passed"] + other["per_rule"][rule]["passed"]
    both = {k for k in alone["per_rule"] if alone["per_rule"][k]["passed"] and other["per_rule"][k]["passed"]}
    assert set(ag["followed_by_all"]) == both and "M1" in alone["per_rule"] and alone["per_rule"]["M1"]["passed"]
    assert main(["eval", "rules", "--compare", str(small_scorer) + ".missing"]) == 2
    assert "not found" in capsys.readouterr().err
    assert main(["eval", "rules", "--compare", str(small_scorer), "--scorer", str(small_scorer)]) == 2
    assert "--compare" in capsys.readouterr().err
    assert all(m["prior"] is None for m in ag["models"])
    assert main(["eval", "rules", "--compare", str(small_scorer), "--threads", "1"]) == 0
    out = capsys.readouterr().out
    assert "across 2 checkpoints" in out and "followed by all:" in out
    # each checkpoint searches with its own node prior: the shipped one has one beside it, the other none
    ag = run_json(capsys, "rules", "--compare", small_scorer)["agreement"]
    assert ag["models"][0]["prior"]["shapes"] == 900 and ag["models"][1]["prior"] is None
