import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from core.formats import load_dataset
from core.model.config import TrainConfig
from core.model.train import CheckpointError, Split, load_checkpoint, load_model, save_checkpoint, train

REPO = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def chairs(grass_chairs):
    ds = load_dataset(grass_chairs)
    ds.shapes = ds.shapes[:60]
    return ds


def _cfg(epochs):
    return TrainConfig(epochs=epochs, batch_size=16, seed=3)


def test_checkpoint_layout_and_exact_resume(chairs, tmp_path):
    split = Split(list(range(40)), list(range(40, 60)))
    full = train(chairs, _cfg(4), tmp_path / "full", split=split, progress=False)
    train(chairs, _cfg(2), tmp_path / "half", split=split, progress=False)
    resumed = train(chairs, _cfg(4), tmp_path / "half", resume=True, split=split, progress=False)
    assert resumed["epoch"] == full["epoch"] == 4
    for k, v in full["model"].items():
        assert torch.allclose(v, resumed["model"][k], atol=1e-6), k
    assert [h["train_total"] for h in full["history"]] == pytest.approx([h["train_total"] for h in resumed["history"]])
    # a resume that would change the run's settings or shapes is refused (only --epochs may change)
    with pytest.raises(CheckpointError, match="lr, seed changed"):
        train(chairs, TrainConfig(epochs=5, batch_size=16, seed=4, lr=0.5), tmp_path / "half", resume=True,
              split=split, progress=False)
    with pytest.raises(CheckpointError, match="training / validation shapes changed"):
        train(chairs, _cfg(5), tmp_path / "half", resume=True, split=Split(list(range(30)), []), progress=False)
    import copy

    other_data = copy.copy(chairs)  # the same shape indices of another data set
    other_data.name = "another"
    with pytest.raises(CheckpointError, match="the data set .*changed"):
        train(other_data, _cfg(5), tmp_path / "half", resume=True, split=split, progress=False)
    # more epochs on resume: the learning rate follows the new count's schedule, as a fresh run's does
    longer = train(chairs, TrainConfig(epochs=6, batch_size=16, seed=3, lr_decay=0.5), tmp_path / "l6",
                   split=split, progress=False)
    train(chairs, TrainConfig(epochs=3, batch_size=16, seed=3, lr_decay=0.5), tmp_path / "l3", split=split, progress=False)
    grown = train(chairs, TrainConfig(epochs=6, batch_size=16, seed=3, lr_decay=0.5), tmp_path / "l3", resume=True,
                  split=split, progress=False)
    assert grown["optimizer"]["param_groups"][0]["lr"] == pytest.approx(longer["optimizer"]["param_groups"][0]["lr"])
    state = load_checkpoint(tmp_path / "full" / "last.pt")
    assert {"epoch", "model", "optimizer", "config", "history"} <= set(state)
    assert state["format_version"] == 1
    assert 0.9 < state["shape_extent"] < 1.1  # the real chairs' size, which inference searches at
    assert load_model(tmp_path / "full" / "last.pt")[0].shape_extent == state["shape_extent"]
    assert json.loads((tmp_path / "full" / "config.json").read_text())["batch_size"] == 16
    assert (tmp_path / "full" / "best.pt").is_file()
    model, cfg = load_model(tmp_path / "full" / "last.pt")
    assert cfg.epochs == 4 and not model.training
    # the run's split is recorded with the data set it indexes
    from core.model.train import recorded_split

    rec = recorded_split(state, chairs)
    assert rec.train == list(range(40)) and rec.validation == list(range(40, 60))
    other = load_dataset(chairs.source)  # another data set: 300 shapes, not these 60
    assert recorded_split(state, other) is None


def test_bad_checkpoints_raise_typed_errors(tmp_path, chairs):
    with pytest.raises(CheckpointError, match="not found"):
        load_model(tmp_path / "none.pt")
    (tmp_path / "junk.pt").write_bytes(b"garbage")
    with pytest.raises(CheckpointError, match="not a PyTorch zip archive"):
        load_model(tmp_path / "junk.pt")
    class Payload:  # a pickle that would run code when loaded is refused, not run
        def __reduce__(self):
            return (print, ("this ran on load",))

    torch.save({"format": "grass-studio-ae", "model": {}, "x": Payload()}, tmp_path / "evil.pt")
    with pytest.raises(CheckpointError, match="refused: loading them could run code") as e:
        load_model(tmp_path / "evil.pt")
    assert "weights_only" not in str(e.value)  # no advice to load it unsafely
    import zipfile

    good = tmp_path / "good.pt"
    torch.save({"format": "grass-studio-ae", "model": {}, "numbers": list(range(50))}, good)
    damaged = tmp_path / "damaged.pt"  # a zip as torch writes it, its pickle stream garbled
    with zipfile.ZipFile(good) as zin, zipfile.ZipFile(damaged, "w", zipfile.ZIP_STORED) as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename.endswith("data.pkl"):
                data = data[:2] + bytes([218]) * 20 + data[22:]
            zout.writestr(item, data)
    with pytest.raises(CheckpointError, match="damaged checkpoint") as e:
        load_model(damaged)
    assert "could run code" not in str(e.value)
    torch.save({"hello": 1}, tmp_path / "other.pt")
    with pytest.raises(CheckpointError, match="not a GRASS Studio"):
        load_model(tmp_path / "other.pt")
    train(chairs, _cfg(1), tmp_path / "run", split=Split(list(range(20)), []), progress=False)
    state = load_checkpoint(tmp_path / "run" / "last.pt")
    state["config"] = state["config"].replace('"feature_size": 80', '"feature_size": 64')
    torch.save(state, tmp_path / "mismatch.pt")
    with pytest.raises(CheckpointError, match=r"weights do not match its own config: .*\(feature size 64") as e:
        load_model(tmp_path / "mismatch.pt")
    assert "\n" not in str(e.value) and "size mismatch" not in str(e.value)  # one line, not torch's list
    state = load_checkpoint(tmp_path / "run" / "last.pt")
    cfg = json.loads(state["config"])
    cfg["loss"]["box_frame"] = "abc"
    state["config"] = json.dumps(cfg)
    torch.save(state, tmp_path / "frame.pt")
    with pytest.raises(CheckpointError, match="does not match"):
        load_model(tmp_path / "frame.pt")
    cfg["loss"]["box_frame"] = float("nan")  # a number, but no weight: the scores would all be NaN
    state["config"] = json.dumps(cfg)
    torch.save(state, tmp_path / "nan_frame.pt")
    with pytest.raises(CheckpointError, match="loss weights have box_frame nan"):
        load_model(tmp_path / "nan_frame.pt")
    # --resume from a last.pt another version wrote (here: without its scheduler): a typed error
    state = load_checkpoint(tmp_path / "run" / "last.pt")
    del state["scheduler"]
    torch.save(state, tmp_path / "run" / "last.pt")
    with pytest.raises(CheckpointError, match="cannot resume"):
        train(chairs, _cfg(2), tmp_path / "run", resume=True, split=Split(list(range(20)), []), progress=False)


def test_a_killed_write_never_leaves_a_half_checkpoint(tmp_path, monkeypatch):
    path = tmp_path / "last.pt"
    save_checkpoint(path, {"format": "grass-studio-ae", "model": {}, "epoch": 1})
    before = path.read_bytes()

    def killed_between_write_and_rename(src, dst):
        raise KeyboardInterrupt("killed")

    monkeypatch.setattr(os, "replace", killed_between_write_and_rename)
    with pytest.raises(KeyboardInterrupt):
        save_checkpoint(path, {"format": "grass-studio-ae", "model": {"w": torch.zeros(1000)}, "epoch": 2})
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["last.pt"]


def test_killed_training_resumes_from_the_last_checkpoint(chairs, tmp_path, grass_chairs):
    out = tmp_path / "run"
    code = ("import sys, os\n"
            "from core.formats import load_dataset\n"
            "from core.model.config import TrainConfig\n"
            "from core.model import train as T\n"
            "ds = load_dataset(sys.argv[1]); ds.shapes = ds.shapes[:60]\n"
            "orig = T.save_checkpoint\n"
            "def save(path, state):\n"
            "    orig(path, state)\n"
            "    if state['epoch'] == 2: os._exit(9)  # killed mid-run, right after epoch 2\n"
            "T.save_checkpoint = save\n"
            "T.train(ds, TrainConfig(epochs=5, batch_size=16, seed=3), sys.argv[2], split=T.Split(list(range(40)), []), progress=False)\n")
    r = subprocess.run([sys.executable, "-c", code, str(grass_chairs), str(out)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 9, r.stderr
    assert load_checkpoint(out / "last.pt")["epoch"] == 2
    state = train(chairs, _cfg(5), out, resume=True, split=Split(list(range(40)), []), progress=False)
    assert state["epoch"] == 5 and len(state["history"]) == 5


def test_torchrun_two_processes(tmp_path, grass_chairs):
    torchrun = shutil.which("torchrun") or str(Path(sys.executable).with_name("torchrun"))
    env = dict(os.environ, OMP_NUM_THREADS="1")
    r = subprocess.run([torchrun, "--standalone", "--nproc_per_node=2", "-m", "core", "train", "ae", "--data",
                        str(grass_chairs), "--out", str(tmp_path / "ddp"), "--epochs", "1", "--batch-size", "32",
                        "--indices", "0:64", "--quiet", "--threads", "1"],
                       capture_output=True, text=True, timeout=300, env=env, cwd=REPO)
    assert r.returncode == 0, r.stderr[-3000:]
    state = load_checkpoint(tmp_path / "ddp" / "last.pt")
    assert state["epoch"] == 1


def test_augment_tilts_on_the_command_line(tmp_path, grass_chairs, capsys):
    from core.cli import main

    base = ["train", "ae", "--data", str(grass_chairs), "--indices", "0:16", "--epochs", "1", "--quiet",
            "--threads", "1"]
    assert main(base + ["--out", str(tmp_path / "bad"), "--augment-tilts", "1.5"]) == 2
    assert "--augment-tilts" in capsys.readouterr().err and not (tmp_path / "bad" / "last.pt").exists()
    assert main(base + ["--out", str(tmp_path / "ok"), "--augment-tilts", "0.5"]) == 0
    cfg = json.loads(load_checkpoint(tmp_path / "ok" / "last.pt")["config"])
    assert cfg["augment_tilts"] == 0.5 and cfg["augment_turns"] is False


def test_checkpoint_format_versions(tmp_path):
    from core.assets import DEFAULT_MODEL
    from core.model.train import CHECKPOINT_VERSION

    shipped = load_checkpoint(DEFAULT_MODEL)  # written before versions were recorded: version 1
    assert "format_version" not in shipped
    newer = dict(shipped, format_version=CHECKPOINT_VERSION + 1)
    save_checkpoint(tmp_path / "newer.pt", newer)
    with pytest.raises(CheckpointError, match=r"newer GRASS Studio \(checkpoint format 2; this version reads up to 1\)"):
        load_model(tmp_path / "newer.pt")
    save_checkpoint(tmp_path / "bad.pt", dict(shipped, format_version="1"))
    with pytest.raises(CheckpointError, match="damaged checkpoint"):
        load_checkpoint(tmp_path / "bad.pt")
    save_checkpoint(tmp_path / "same.pt", dict(shipped, format_version=CHECKPOINT_VERSION))
    model, _ = load_model(tmp_path / "same.pt")
    ref, _ = load_model(DEFAULT_MODEL)  # the same weights as the checkpoint it was copied from
    a, b = model.state_dict(), ref.state_dict()
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_damaged_weights_and_configs_are_refused_by_name(tmp_path):
    from core.assets import DEFAULT_MODEL

    shipped = load_checkpoint(DEFAULT_MODEL)
    model = dict(shipped["model"])
    key = next(k for k in model if k.endswith("bias"))
    model[key] = model[key].clone()
    model[key][0] = float("nan")
    save_checkpoint(tmp_path / "nan.pt", dict(shipped, model=model))
    with pytest.raises(CheckpointError, match=f"damaged checkpoint: {key} hold NaN"):
        load_model(tmp_path / "nan.pt")
    cfg = json.loads(shipped["config"])
    cfg["model"]["max_nodes"] = -5
    save_checkpoint(tmp_path / "cfg.pt", dict(shipped, config=json.dumps(cfg)))
    with pytest.raises(CheckpointError, match="max_nodes -5"):
        load_model(tmp_path / "cfg.pt")


def test_training_that_diverges_stops_and_keeps_the_last_finite_checkpoint(chairs, tmp_path):
    from dataclasses import replace

    from core.model.train import TrainingDivergedError

    split = Split(list(range(16)), [])
    cfg = replace(_cfg(4), lr=1e30)  # steps so large that the loss is no number within an epoch or two
    with pytest.raises(TrainingDivergedError, match="diverged in epoch .*lower --lr") as e:
        train(chairs, cfg, tmp_path / "run", split=split, progress=False)
    last = tmp_path / "run" / "last.pt"
    if "is kept" in str(e.value):
        model, _ = load_model(last)  # what is kept loads: its weights are finite
        state = load_checkpoint(last)
        assert state["epoch"] < 4 and all(torch.isfinite(v).all() for v in state["model"].values())
    else:
        assert not last.exists()


def test_a_data_set_or_a_prior_given_as_a_checkpoint_says_what_it_is(tmp_path):
    from core.assets import DEFAULT_DATASET, DEFAULT_MODEL
    from core.model.prior import PriorError, load_prior, prior_path
    from core.model.train import CheckpointError, load_checkpoint

    with pytest.raises(CheckpointError, match=r"this is a data set \(pass it as --data\)"):
        load_checkpoint(DEFAULT_DATASET)
    with pytest.raises(CheckpointError, match=r"this is a node prior \(pass it as --prior\)"):
        load_checkpoint(prior_path(DEFAULT_MODEL))
    text = tmp_path / "notes.npz"
    text.write_text("not an archive")
    with pytest.raises(PriorError, match="not a numpy .npz archive") as e:
        load_prior(text)
    assert "allow_pickle" not in str(e.value)
