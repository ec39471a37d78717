"""grass train geometry, grass eval geometry, and --geometry on the export commands."""
import json

import numpy as np
import trimesh

from core.assets import DEFAULT_MODEL
from core.cli import main


def test_train_geometry_writes_a_checkpoint_and_its_figures(few_shapes_path, tmp_path, capsys):
    out = tmp_path / "g.pt"
    args = ["train", "geometry", "--data", str(few_shapes_path), "--out", str(out), "--epochs", "1",
            "--resolution", "16", "--workers", "1", "--threads", "1", "--quiet", "--json"]
    assert main(args) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["training_parts"] > 0 and 0 <= res["iou_synthesized"] <= 1
    assert out.is_file() and not any(p.name.startswith(".g.pt") for p in tmp_path.iterdir())
    before = out.read_bytes()
    assert main(args) == 2  # it exists: refused, kept
    assert "--overwrite" in capsys.readouterr().err and out.read_bytes() == before
    assert main(args[:-2] + ["--epochs", "0", "--overwrite"]) == 2
    assert "bad part geometry training settings" in capsys.readouterr().err and out.read_bytes() == before
    data_before = few_shapes_path.read_bytes()
    for own in (few_shapes_path, DEFAULT_MODEL):  # --out that is the run's own input: refused, even with --overwrite
        assert main(["train", "geometry", "--data", str(few_shapes_path), "--out", str(own), "--overwrite",
                     "--epochs", "1", "--quiet"]) == 2
        assert "itself: --overwrite would destroy it" in capsys.readouterr().err
    assert few_shapes_path.read_bytes() == data_before
    assert main(["train", "geometry", "--data", str(few_shapes_path), "--out", str(tmp_path / "g.npz"), "--quiet"]) == 2
    assert "name a .pt file" in capsys.readouterr().err and not (tmp_path / "g.npz").exists()
    assert main(["eval", "geometry", "--geometry-model", str(out), "--data", str(few_shapes_path), "--json",
                 "--workers", "1", "--threads", "1"]) == 0
    ev = json.loads(capsys.readouterr().out)
    assert ev["parts"] > 0 and {"iou_synthesized", "iou_autoencoded", "iou_full_box"} <= set(ev)
    assert main(["eval", "geometry", "--geometry-model", str(tmp_path / "none.pt")]) == 2
    assert "not found" in capsys.readouterr().err


def test_exported_samples_carry_synthesised_part_meshes(tmp_path, capsys):
    out = tmp_path / "samples"
    assert main(["export", "samples", "--out", str(out), "--count", "2", "--seed", "3", "--geometry",
                 "--format", "ply"]) == 0
    boxes = tmp_path / "boxes"
    assert main(["export", "samples", "--out", str(boxes), "--count", "2", "--seed", "3", "--format", "ply"]) == 0
    for name in ("sample_0.ply", "sample_1.ply"):
        synth, plain = trimesh.load(out / name), trimesh.load(boxes / name)
        assert len(plain.vertices) % 8 == 0 and len(synth.vertices) > len(plain.vertices)
        lo, hi = plain.bounds
        assert np.all(synth.bounds[0] >= lo - 0.05) and np.all(synth.bounds[1] <= hi + 0.05)  # inside the boxes


def test_a_grass_chair_stored_as_boxes_gets_part_meshes(grass_chairs, tmp_path, capsys):
    out = tmp_path / "chair.glb"
    assert main(["export", "shape", str(grass_chairs), "--index", "0", "--out", str(out), "--geometry"]) == 0
    assert main(["export", "shape", str(grass_chairs), "--index", "0", "--out", str(tmp_path / "x.glb"), "--geometry",
                 "--boxes"]) == 2
    assert "not with --boxes" in capsys.readouterr().err and not (tmp_path / "x.glb").exists()
    scene = trimesh.load(out, force="scene")
    assert len(scene.geometry) >= 4  # one mesh per part
    assert sum(len(g.vertices) for g in scene.geometry.values()) > 8 * len(scene.geometry)  # not just boxes


def test_whole_writes_one_closed_mesh_of_a_shape_or_of_each_sample(grass_chairs, tmp_path, capsys):
    from core.assets import DEFAULT_DATASET

    own = tmp_path / "own.stl"  # a procedural shape: its own part meshes, as one solid
    assert main(["export", "shape", str(DEFAULT_DATASET), "--index", "0", "--whole", "--out", str(own)]) == 0
    parts = tmp_path / "parts.glb"
    assert main(["export", "shape", str(DEFAULT_DATASET), "--index", "0", "--out", str(parts)]) == 0
    solid = trimesh.load(own, force="mesh")
    scene = trimesh.load(parts, force="scene")
    assert solid.is_watertight and len(scene.geometry) > 1
    np.testing.assert_allclose(solid.bounds, scene.bounds, atol=0.03)
    # a GRASS chair stores boxes: --whole alone has nothing to make a solid of, --geometry has
    out = tmp_path / "chair.ply"
    assert main(["export", "shape", str(grass_chairs), "--index", "0", "--whole", "--out", str(out)]) == 2
    assert "add --geometry" in capsys.readouterr().err and not out.exists()
    assert main(["export", "shape", str(grass_chairs), "--index", "0", "--whole", "--geometry", "--resolution", "64",
                 "--out", str(out)]) == 0
    assert trimesh.load(out, force="mesh").is_watertight
    for bad, why in ((["--out", str(tmp_path / "h.json")], "not h.json"), (["--out", str(tmp_path / "x.off")], "not x.off"),
                     (["--boxes", "--out", str(out)], "--boxes"), (["--resolution", "3", "--out", str(out)], "--resolution")):
        assert main(["export", "shape", str(DEFAULT_DATASET), "--index", "0", "--whole"] + bad) == 2
        assert why in capsys.readouterr().err
    assert main(["export", "shape", str(DEFAULT_DATASET), "--index", "0", "--resolution", "64", "--out", str(out)]) == 2
    assert "give --whole too" in capsys.readouterr().err
    samples = tmp_path / "samples"
    assert main(["export", "samples", "--out", str(samples), "--count", "2", "--whole"]) == 2
    assert "needs --geometry" in capsys.readouterr().err and not samples.exists()
    assert main(["export", "samples", "--out", str(samples), "--count", "2", "--whole", "--geometry",
                 "--format", "stl", "--resolution", "64"]) == 0
    for i in range(2):
        m = trimesh.load(samples / f"sample_{i}.stl", force="mesh")
        assert m.is_watertight and m.volume > 0 and (samples / f"sample_{i}.json").is_file()
