import json
import subprocess
import sys

import numpy as np
import scipy.io as sio

from core.cli import main
from core.formats import load_dataset, save_dataset


def run_grass(*args):
    return subprocess.run([sys.executable, "-m", "core", *map(str, args)], capture_output=True, text=True, timeout=120)


def test_info_json_on_shared_chairs(grass_chairs):
    r = run_grass("info", grass_chairs, "--json")
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert info["shapes"] == 300
    ops = sio.loadmat(grass_chairs / "op_data.mat")["ops"]
    syms = sio.loadmat(grass_chairs / "sym_data.mat")["syms"]
    counts = {"reflection": 0, "rotation": 0, "translation": 0}
    leaves = []
    for i in range(ops.shape[1]):
        leaves.append(int((ops[:, i] == 0).sum()))
        for j in range(int((ops[:, i] == 2).sum())):
            t = syms[0, 10 * i + j]
            counts["reflection" if t > 0.85 else "rotation" if t < -0.85 else "translation"] += 1
    assert info["symmetry_nodes"] == counts
    assert info["adjacency_nodes"] == int((ops == 1).sum())
    assert info["leaf_boxes_mean"] == np.mean(leaves)
    assert info["expanded_boxes_mean"] > info["leaf_boxes_mean"]
    for key in ("leaf_boxes_min", "leaf_boxes_max", "expanded_boxes_min", "expanded_boxes_max"):
        assert key in info


def test_info_text_and_other_formats(grass_chairs, tmp_path, capsys):
    assert main(["info", str(grass_chairs / "trainingData_chair.mat")]) == 0
    out = capsys.readouterr().out
    assert "shapes            300" in out and "SYM nodes" in out
    native = save_dataset(load_dataset(grass_chairs), tmp_path / "chairs.npz")
    assert main(["info", str(native), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["shapes"] == 300


def test_bad_paths_exit_non_zero_without_traceback(tmp_path):
    bad = tmp_path / "box_data.mat"
    bad.write_text("nope")
    for path in (tmp_path / "missing", bad, tmp_path):
        r = run_grass("info", path, "--json")
        assert r.returncode != 0
        assert "Traceback" not in r.stderr and "error:" in r.stderr
        assert r.stdout == ""


def test_training_settings_out_of_range_and_misplaced_outputs_exit_2(grass_chairs, tmp_path, capsys):
    base = ["train", "ae", "--data", str(grass_chairs), "--indices", "0:8", "--out", str(tmp_path / "run")]
    for extra, what in ((["--batch-size", "0"], "--batch-size 0"), (["--lr", "-1"], "--lr -1.0"),
                        (["--epochs", "0"], "--epochs 0"), (["--val-fraction", "1.5"], "--val-fraction 1.5"),
                        (["--feature-size", "0"], "--feature-size 0"), (["--kl-weight", "nan"], "--kl-weight nan"),
                        (["--box-frame", "5"], "--box-frame 5.0"), (["--weight-decay", "-1"], "--weight-decay -1.0"),
                        (["--augment-shift", "inf"], "--augment-shift inf"),
                        (["--augment-scale", "-3"], "--augment-scale -3.0"),
                        (["--val-indices", "5"], "--val-indices takes A:B"),
                        (["--val-indices", "5:5"], "--val-indices 5:5 selects no shape"),
                        (["--val-indices", "250:400"], "--val-indices 250:400 is outside 0:300"),
                        (["--resume"], "holds no run to continue")):
        assert main(base + extra) == 2
        assert what in capsys.readouterr().err
    assert not (tmp_path / "run").exists()  # refused before anything was written
    blocker = tmp_path / "afile"
    blocker.write_text("")
    assert main(["train", "ae", "--data", str(grass_chairs), "--indices", "0:8", "--out", str(blocker)]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err
    assert main(["dataset", "make", "--out", str(tmp_path), "--per-category", "1"]) == 2
    assert "is a folder" in capsys.readouterr().err and not (tmp_path.parent / f"{tmp_path.name}.npz").exists()
    (tmp_path / "d.npz").mkdir()  # --out d, where d.npz (what it writes) is a folder: refused before the build
    assert main(["dataset", "make", "--out", str(tmp_path / "d"), "--per-category", "1", "--quiet"]) == 2
    assert "d.npz is a folder" in capsys.readouterr().err


def test_a_prior_for_a_checkpoint_trained_on_other_data_is_refused(grass_chairs, tmp_path, capsys):
    assert main(["train", "ae", "--data", str(grass_chairs), "--indices", "0:8", "--epochs", "1",
                 "--out", str(tmp_path / "run"), "--quiet"]) == 0
    capsys.readouterr()
    # no --data: the default set, which this checkpoint's shapes are not in
    assert main(["train", "prior", "--model", str(tmp_path / "run" / "last.pt"), "--quiet"]) == 2
    assert "trained on another data set" in capsys.readouterr().err
    assert not (tmp_path / "run" / "last.prior.npz").exists()
    # the prior is never written over its checkpoint, nor into a place it cannot go, and that is said first
    ckpt = tmp_path / "run" / "last.pt"
    before = ckpt.read_bytes()
    for out, what in ((ckpt, "the checkpoint itself"), (tmp_path / "run", "is a folder")):
        assert main(["train", "prior", "--model", str(ckpt), "--data", str(grass_chairs), "--indices", "0:8",
                     "--quiet", "--out", str(out)]) == 2
        assert what in capsys.readouterr().err
    assert ckpt.read_bytes() == before
    # a second run into the same folder without --resume would mix two runs' checkpoints: refused
    assert main(["train", "ae", "--data", str(grass_chairs), "--indices", "0:8", "--epochs", "1",
                 "--feature-size", "16", "--out", str(tmp_path / "run"), "--quiet"]) == 2
    assert "holds a run already" in capsys.readouterr().err and ckpt.read_bytes() == before


def _small_default_set(tmp_path, per_category=2):
    from core.assets import DEFAULT_DATASET
    from core.dataset import DataSet

    ds = load_dataset(DEFAULT_DATASET)
    seen: dict[str, int] = {}
    keep = []
    for s in ds.shapes:
        if seen.get(s.category, 0) < per_category:
            seen[s.category] = seen.get(s.category, 0) + 1
            keep.append(s)
    return save_dataset(DataSet(keep, name="small default"), tmp_path / "small.npz")


def test_extra_training_shapes_are_recorded_apart_from_the_data_sets_split(grass_chairs, tmp_path, capsys):
    from core.model.train import load_checkpoint, recorded_split, records_other_data

    extra = _small_default_set(tmp_path)
    run = tmp_path / "run"
    head = ["train", "ae", "--data", str(grass_chairs), "--indices", "0:6", "--extra-data", str(extra),
            "--quiet", "--threads", "1"]
    base = head + ["--extra-categories", "chair", "--out", str(run)]
    assert main(base + ["--epochs", "1"]) == 0
    state = load_checkpoint(run / "last.pt")
    chairs = load_dataset(grass_chairs)
    # the record indexes the real chairs (300 shapes), not the 302 the run trained over
    assert state["split"]["data"]["shapes"] == 300 and state["split"]["extra_train"] == 2
    assert not records_other_data(state, chairs)
    assert recorded_split(state, chairs).train == list(range(6))
    assert main(base + ["--epochs", "2", "--resume"]) == 0  # the same run, its record unchanged
    assert load_checkpoint(run / "last.pt")["epoch"] == 2
    capsys.readouterr()
    # another selection of added shapes is another run, even of as many shapes
    for cats in ("chair,bike", "bike"):
        assert main(head + ["--extra-categories", cats, "--out", str(run), "--epochs", "3", "--resume"]) == 2
        assert "training / validation shapes" in capsys.readouterr().err
    assert state["split"]["extra"]["categories"] == ["chair"]
    # a category the extra set does not have adds nothing: refused, naming what it has
    assert main(head + ["--extra-categories", "sofa", "--out", str(tmp_path / "none"), "--epochs", "1"]) == 2
    err = capsys.readouterr().err
    assert "no shape of the categories ['sofa']" in err and "airplane" in err
    assert not (tmp_path / "none").exists()


def test_extra_data_keeps_the_validation_fraction(grass_chairs, tmp_path):
    from core.model.train import load_checkpoint

    extra = _small_default_set(tmp_path, per_category=1)
    assert main(["train", "ae", "--data", str(grass_chairs), "--val-fraction", "0.02", "--extra-data", str(extra),
                 "--epochs", "1", "--out", str(tmp_path / "run"), "--quiet", "--threads", "1",
                 "--hierarchies-per-shape", "1", "--batch-size", "128"]) == 0
    rec = load_checkpoint(tmp_path / "run" / "last.pt")["split"]
    assert len(rec["validation"]) == 6 and len(rec["train"]) == 294 and rec["extra_train"] == 5


def test_conflicting_validation_settings_exit_2(grass_chairs, tmp_path, capsys):
    base = ["train", "ae", "--data", str(grass_chairs), "--out", str(tmp_path / "run"), "--epochs", "1"]
    for extra, what in ((["--val-indices", "0:5", "--val-fraction", "0.1"], "leave out --val-fraction"),
                        (["--indices", "0:8", "--val-rest", "--val-indices", "8:10"], "leave out --val-rest"),
                        (["--val-rest"], "give --indices"),
                        (["--extra-categories", "chair"], "give --extra-data")):
        assert main(base + extra) == 2
        assert what in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_export_shape_samples_and_data_sets(grass_chairs, tmp_path, capsys):
    from core.assets import DEFAULT_DATASET
    from core.segmented import load_parts

    ds = load_dataset(DEFAULT_DATASET)
    assert main(["export", "shape", str(DEFAULT_DATASET), "--index", "3", "--out", str(tmp_path / "c.glb")]) == 0
    meshes, names = load_parts(tmp_path / "c.glb")
    assert len(meshes) == len(ds[3].parts) and names[0].startswith(ds[3].labels[0])  # part meshes, labelled
    assert main(["export", "shape", str(DEFAULT_DATASET), "--index", "3", "--out", str(tmp_path / "b.obj"),
                 "--boxes"]) == 0
    boxes, box_names = load_parts(tmp_path / "b.obj")
    assert len(boxes) == ds[3].hierarchy.expanded_count()  # one box per expanded box, named by its part's label
    assert {n.rsplit("_", 1)[0] for n in box_names} == set(ds[3].labels)
    assert main(["export", "shape", str(DEFAULT_DATASET), "--index", "3", "--out", str(tmp_path / "c.json")]) == 0
    tree = json.loads((tmp_path / "c.json").read_text())
    assert tree["type"] in ("ADJ", "SYM")
    assert main(["infer", str(tmp_path / "c.json"), "--json"]) == 0  # the hierarchy file reads back as a layout
    again = json.loads(capsys.readouterr().out)
    leaves = lambda t: 1 if t["type"] == "BOX" else sum(leaves(c) for c in t["children"])  # noqa: E731
    assert again["type"] in ("ADJ", "SYM") and leaves(again) <= ds[3].hierarchy.expanded_count()
    # a shape whose meshes cannot be rebuilt is written as its boxes, and the command says why
    odd = load_dataset(DEFAULT_DATASET, max_hierarchies=1)
    odd.shapes = odd.shapes[3:4]
    odd.shapes[0].metadata["generator"]["version"] = -1
    save_dataset(odd, tmp_path / "odd.npz")
    assert main(["export", "shape", str(tmp_path / "odd.npz"), "--index", "0", "--out", str(tmp_path / "o.glb")]) == 0
    assert "generator version -1" in capsys.readouterr().err
    assert len(load_parts(tmp_path / "o.glb")[0]) == ds[3].hierarchy.expanded_count()
    for bad, what in ((["--index", "5000", "--out", str(tmp_path / "x.glb")], "out of range"),
                      (["--index", "3", "--out", str(tmp_path / "x.txt")], "write .json")):
        assert main(["export", "shape", str(DEFAULT_DATASET)] + bad) == 2
        assert what in capsys.readouterr().err
    out = tmp_path / "samples"
    assert main(["export", "samples", "--out", str(out), "--count", "3", "--seed", "7", "--threads", "1"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["codes.npy"] + [f"sample_{i}.{e}" for i in range(3)
                                                                     for e in ("glb", "json")]
    assert np.load(out / "codes.npy").shape == (3, 80)
    from core.assets import DEFAULT_MODEL
    from core.segmented import load_boxes_json
    from core.studio import Studio

    want = Studio.load(DEFAULT_MODEL).sample(3, 7)  # the seed reaches the sampler; each file is its own sample
    assert np.allclose(np.load(out / "codes.npy"), np.stack([s.code for s in want]), atol=1e-6)
    for i, s in enumerate(want):
        got = load_boxes_json(out / f"sample_{i}.json")
        assert len(got) == len(s.view.boxes)
        assert np.allclose([b.center for b in got], [b.center for b in s.view.boxes], atol=1e-5)
    assert main(["export", "samples", "--out", str(out), "--count", "3"]) == 2  # never into an existing folder
    assert "exists" in capsys.readouterr().err
    assert main(["export", "samples", "--out", str(tmp_path / "none"), "--count", "0"]) == 2
    assert not (tmp_path / "none").exists() and [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []
    # conversions: GRASS folder → .npz, and .npz → GRASS folder, read back alike
    assert main(["export", "dataset", str(grass_chairs), "--out", str(tmp_path / "chairs.npz"), "--indices", "0:10"]) == 0
    chairs, back = load_dataset(grass_chairs), load_dataset(tmp_path / "chairs.npz")
    assert len(back) == 10 and all(a.hierarchy == b.hierarchy for a, b in zip(chairs.shapes[:10], back.shapes))
    assert "format" not in back.metadata and back.metadata["converted_from"] == "grass-folder"
    assert back.metadata["selected"]["indices"] == "0:10" and back.name != chairs.name
    assert main(["export", "dataset", str(DEFAULT_DATASET), "--out", str(tmp_path / "d.npz"), "--indices", "0:3"]) == 0
    assert load_dataset(tmp_path / "d.npz").metadata["counts"] == {"chair": 3}  # the selection's own counts
    assert main(["export", "dataset", str(grass_chairs), "--out", str(tmp_path / "c.npz"), "--indices", "3"]) == 2
    assert "A:B" in capsys.readouterr().err  # "3" is neither "3:" nor shape 3 alone
    assert main(["export", "dataset", str(DEFAULT_DATASET), "--out", str(tmp_path / "folder"), "--indices", "0:20"]) == 0
    folder = load_dataset(tmp_path / "folder")
    assert len(folder) == 20 and all(a.hierarchy.equals(b.hierarchy, atol=1e-6) for a, b in zip(ds.shapes[:20], folder))
    before = sorted((p.name, p.stat().st_mtime_ns) for p in (tmp_path / "folder").iterdir())
    assert main(["export", "dataset", str(DEFAULT_DATASET), "--out", str(tmp_path / "folder"), "--indices", "0:2"]) == 2
    assert "exists" in capsys.readouterr().err  # another data set's folder is left as it was
    assert sorted((p.name, p.stat().st_mtime_ns) for p in (tmp_path / "folder").iterdir()) == before


def test_dataset_make_refuses_bad_settings_before_building(tmp_path, capsys):
    blocker = tmp_path / "afile"
    blocker.write_text("")
    base = ["dataset", "make", "--quiet", "--workers", "1"]
    for extra, what in ((["--seed", "-1"], "seed"), (["--per-category", "0"], "at least one shape"),
                        (["--categories", "chair,chair"], "more than once"),
                        (["--out", str(blocker / "x.npz")], "is a file, not a folder")):
        out = [] if "--out" in extra else ["--out", str(tmp_path / "m.npz")]
        assert main(base + out + ["--categories", "chair", "--per-category", "1"] + extra) == 2
        assert what in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


def test_eval_recon_on_named_shapes_with_its_threads_and_no_clash(capsys, tmp_path):
    from core.assets import DEFAULT_DATASET

    assert main(["eval", "recon", "--data", str(DEFAULT_DATASET), "--indices", "0:2", "--refine", "0",
                 "--threads", "1", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["shapes"] == 2 and r["refine_steps"] == 0 and 0 < r["box_chamfer"]["inferred"] < 0.2
    try:  # --indices and --held-out name the shapes two ways: argparse refuses the pair
        code = main(["eval", "recon", "--data", str(DEFAULT_DATASET), "--indices", "0:2", "--held-out"])
    except SystemExit as e:
        code = e.code
    assert code == 2 and "not allowed with" in capsys.readouterr().err
    assert main(["eval", "recon", "--data", str(DEFAULT_DATASET), "--refine", "-1"]) == 2
    assert "--refine" in capsys.readouterr().err
    flat = load_dataset(DEFAULT_DATASET, max_hierarchies=1)
    flat.shapes = flat.shapes[:2]
    for sh in flat.shapes:
        sh.hierarchies = []
    path = save_dataset(flat, tmp_path / "flat.npz")
    assert main(["eval", "recon", "--data", str(path), "--refine", "0"]) == 2  # a message, not a traceback
    assert "no shape of the selection has a hierarchy" in capsys.readouterr().err


def test_a_reader_that_stops_reading_ends_the_command_quietly(tmp_path):
    from core.assets import DEFAULT_DATASET

    import os

    # the pipe's reading end is closed before the command writes (as `grass info … | true` does), with
    # the output buffered (written at the end) and unbuffered (written as it goes)
    for unbuffered in ("", "1"):
        env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}
        if unbuffered:
            env["PYTHONUNBUFFERED"] = unbuffered
        p = subprocess.Popen([sys.executable, "-m", "core", "info", str(DEFAULT_DATASET)], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, env=env)
        p.stdout.close()
        err = p.stderr.read().decode()
        assert p.wait(timeout=120) == 141 and err == "", (unbuffered, err)


def test_a_terminated_export_leaves_nothing_half_written(tmp_path):
    """SIGTERM (a kill, a scheduler's stop) cleans up as Ctrl-C does: no hidden staging folder."""
    import signal
    import time

    p = subprocess.Popen([sys.executable, "-m", "core", "export", "samples", "--out", str(tmp_path / "s"),
                          "--count", "2000"],
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 300
        # the hidden staging folder with a first sample in it: the samples are being written
        def writing():  # the hidden staging folder, a first sample in it (it may vanish as it is looked at)
            try:
                return any(d.name.startswith(".") and any(d.iterdir()) for d in tmp_path.iterdir() if d.is_dir())
            except FileNotFoundError:
                return False

        while not writing():
            assert p.poll() is None and time.monotonic() < deadline, p.stderr.read().decode()
            time.sleep(0.01)
        p.send_signal(signal.SIGTERM)
        assert p.wait(timeout=60) == 143
    finally:
        p.kill()
    assert "terminated" in p.stderr.read().decode()
    assert list(tmp_path.iterdir()) == []


def test_a_folder_missing_one_grass_file_names_it(grass_chairs, tmp_path, capsys):
    import shutil

    for name in ("box_data.mat", "op_data.mat"):
        shutil.copy(grass_chairs / name, tmp_path / name)  # (a scratch folder, removed after the test)
    assert main(["info", str(tmp_path)]) == 2
    assert "sym_data.mat missing" in capsys.readouterr().err


def test_a_sigterm_whose_exception_a_library_swallowed_still_stops(monkeypatch):
    import os

    import pytest

    from core import cli

    monkeypatch.setattr(cli, "_MAIN_PID", os.getpid())
    monkeypatch.setattr(cli, "_TERMINATED", [])
    try:  # as trimesh does in places: except BaseException, pass
        cli._on_sigterm(15, None)
    except BaseException:
        pass
    with pytest.raises(cli._Terminated):  # the next check in a long loop stops
        cli._stop_if_terminated()
