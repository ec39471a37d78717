import json
import os
import subprocess
import sys

import numpy as np
import pytest

from core.formats import load_dataset, save_dataset
from core.procedural import CATEGORIES, SUBCLASSES, generate
from core.procedural.dataset import GENERATOR_VERSION, build_shape, make_dataset, shape_meshes
from core.structure.evaluate import evaluate_analysis


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """Every sub-class twice, 4 hierarchies per shape, built with 2 worker processes."""
    counts = {c: 2 * len(SUBCLASSES[c]) for c in CATEGORIES}
    ds = make_dataset(per_category=counts, hierarchies=4, seed=0, workers=2)
    path = save_dataset(ds, tmp_path_factory.mktemp("ds") / "small.npz")
    return ds, path


def test_counts_subclasses_and_hierarchies(small):
    ds, _ = small
    cats = ds.categories()
    for c in CATEGORIES:
        assert cats[c] == {s: 2 for s in SUBCLASSES[c]}
    for s in ds:
        assert len(s.hierarchies) == 4
        assert len(s.labels) == len(s.parts)
        for h in s.hierarchies:
            assert h.expanded_count() == len(s.parts)
            assert all(leaf.part is not None for leaf in h.leaves())


def test_round_trip_and_info(small):
    ds, path = small
    back = load_dataset(path)
    assert [s.name for s in back] == [s.name for s in ds]
    for a, b in zip(ds, back):
        assert a.subclass == b.subclass and a.labels == b.labels and np.array_equal(a.parts, b.parts)
        assert all(x == y for x, y in zip(a.hierarchies, b.hierarchies))
        assert a.metadata == b.metadata
    r = subprocess.run([sys.executable, "-m", "core", "info", str(path), "--json"], capture_output=True, text=True)
    info = json.loads(r.stdout)
    assert info["shapes"] == len(ds)
    for c in CATEGORIES:
        assert info["categories"][c]["count"] == 2 * len(SUBCLASSES[c])
        assert info["categories"][c]["subclasses"] == {s: 2 for s in SUBCLASSES[c]}


def test_analysis_meets_ground_truth(small):
    ds, _ = small
    res = evaluate_analysis(ds)
    for cat, r in res.items():
        assert r["symmetry_precision"] >= 0.95 and r["symmetry_recall"] >= 0.95, (cat, r)
        assert r["adjacency_f1"] >= 0.95, (cat, r)
        assert r["congruent_boxes_equal"] >= 0.95, (cat, r)


def test_check_counts_wrong_parameters_and_broken_trees_and_names_malformed_records(small, tmp_path, capsys):
    import copy

    from core.errors import GrassFormatError
    from core.hierarchy import BoxNode, Hierarchy

    ds, _ = small
    base = evaluate_analysis(ds)
    assert all(r["hierarchies_valid"] == 1.0 and r["invalid_examples"] == [] for r in base.values())
    i = next(k for k, s in enumerate(ds.shapes) if s.category == "chair" and s.metadata["symmetries"])
    cat = ds[i].category

    def changed(**meta):
        out = copy.copy(ds)
        out.shapes = list(ds.shapes)
        s = copy.copy(ds[i])
        s.metadata = copy.deepcopy(s.metadata)
        for k, v in meta.items():
            v(s) if callable(v) else s.metadata.__setitem__(k, v)
        out.shapes[i] = s
        return out

    # a detected group with its member sets right but its plane (axis, step) moved is not found
    def moved(s):
        for d in s.metadata["symmetries"]:
            d["point"] = (np.asarray(d["point"]) + 0.3).tolist()
            if d["kind"] == "translation":
                d["direction"] = (np.asarray(d["direction"]) * 1.5).tolist()
    r = evaluate_analysis(changed(x=moved))[cat]
    assert r["symmetry_precision"] < base[cat]["symmetry_precision"] and r["symmetry_recall"] < 1.0
    # a hierarchy that no longer covers the shape's parts is counted, with its reason
    def one_leaf(s):
        s.hierarchies = [Hierarchy(BoxNode(s.hierarchies[0].leaves()[0].box, part=0))] + s.hierarchies[1:]
    r = evaluate_analysis(changed(x=one_leaf))[cat]
    assert r["hierarchies_invalid"] == 1 and ds[i].name in r["invalid_examples"][0]
    assert r["hierarchies_valid"] == pytest.approx(1 - 1 / r["hierarchies"])
    from core.cli import main

    broken = save_dataset(changed(x=one_leaf), tmp_path / "broken.npz")
    assert main(["dataset", "check", str(broken)]) == 1  # a broken data set fails the check
    assert "1 stored hierarchies do not expand" in capsys.readouterr().err
    # malformed records: a typed error naming the shape, not a traceback
    for bad in ({"truth": "none"}, {"truth": {"symmetries": []}},
                {"truth": dict(ds[i].metadata["truth"], adjacency=[[0, 999]])},
                {"symmetries": [dict(ds[i].metadata["symmetries"][0], orbits=[[0, 999]])]}):
        with pytest.raises(GrassFormatError, match=ds[i].name):
            evaluate_analysis(changed(**bad))


def test_meshes_rebuild_exactly_and_make_is_deterministic(small):
    ds, _ = small
    s = ds[3]
    g = generate(s.category, s.metadata["generator"]["index"], s.metadata["generator"]["seed"])
    assert all(np.array_equal(m.vertices, p.mesh.vertices) for m, p in zip(shape_meshes(s), g.parts))
    again = build_shape(s.category, s.metadata["generator"]["index"], 0, 4)
    assert np.array_equal(again.parts, s.parts) and all(x == y for x, y in zip(again.hierarchies, s.hierarchies))


def test_a_malformed_generator_record_is_a_typed_error(small):
    import copy

    from core.procedural.dataset import DatasetBuildError

    ds, _ = small
    for broken in ({"version": GENERATOR_VERSION}, {"version": GENERATOR_VERSION, "category": "chair",
                                                    "index": "x", "seed": 0},
                   {"version": GENERATOR_VERSION, "category": "boat", "index": 0, "seed": 0}, "not a record"):
        s = copy.copy(ds[3])
        s.metadata = dict(s.metadata, generator=broken)
        with pytest.raises(DatasetBuildError, match=s.name):
            shape_meshes(s)


def test_render_writes_a_picture(small, tmp_path):
    _, path = small
    out = tmp_path / "shape.png"
    r = subprocess.run([sys.executable, "-m", "core", "dataset", "render", str(path), "--index", "0",
                        "--out", str(out), "--size", "400", "200"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    from PIL import Image

    im = np.asarray(Image.open(out).convert("RGB"))
    assert im.shape == (200, 400, 3)
    assert (im < 200).any(axis=2).mean() > 0.02  # something was drawn on the white background
    bad = subprocess.run([sys.executable, "-m", "core", "dataset", "render", str(path), "--index", "9999",
                          "--out", str(out)], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "out of range" in bad.stderr and "Traceback" not in bad.stderr


def test_render_without_a_display_is_quiet(small, tmp_path):
    """No X server: the picture is drawn through EGL, without VTK's "bad X server" warning."""
    _, path = small
    out = tmp_path / "shape.png"
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "VTK_DEFAULT_OPENGL_WINDOW")}
    r = subprocess.run([sys.executable, "-m", "core", "dataset", "render", str(path), "--index", "0",
                        "--out", str(out), "--size", "200", "100"], capture_output=True, text=True, timeout=120,
                       env=env)
    assert r.returncode == 0, r.stderr
    assert "bad X server" not in r.stderr, r.stderr
    from PIL import Image

    assert (np.asarray(Image.open(out).convert("RGB")) < 200).any(axis=2).mean() > 0.02


def test_shipped_default_data_set_is_reproduced_by_the_make_command():
    from core.assets import DEFAULT_DATASET
    from core.procedural import DEFAULT_COUNTS
    from core.procedural.dataset import DEFAULT_HIERARCHIES

    ds = load_dataset(DEFAULT_DATASET)
    assert len(ds) == sum(DEFAULT_COUNTS.values())
    assert {c: sum(v.values()) for c, v in ds.categories().items()} == DEFAULT_COUNTS
    by_name = {s.name: s for s in ds}
    for cat, index in (("chair", 2), ("bike", 2), ("airplane", 7), ("excavator", 5), ("candelabra", 98)):
        shipped = by_name[f"{cat}_{index:04d}"]
        again = build_shape(cat, index, 0, DEFAULT_HIERARCHIES)
        assert np.array_equal(again.parts, shipped.parts) and again.labels == shipped.labels
        assert len(again.hierarchies) == len(shipped.hierarchies) == DEFAULT_HIERARCHIES
        assert all(x == y for x, y in zip(again.hierarchies, shipped.hierarchies))


def test_make_with_split_images_mirrors_more_assemblies(tmp_path):
    """``grass dataset make --split-images``: the same shapes and parts, valid hierarchies with
    more symmetry groups over assemblies, recorded in the metadata."""
    out = tmp_path / "split.npz"
    r = subprocess.run([sys.executable, "-m", "core", "dataset", "make", "--out", str(out), "--categories", "chair",
                        "--per-category", "10", "--hierarchies", "6", "--workers", "1", "--quiet", "--split-images"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    split = load_dataset(out)
    plain = make_dataset(["chair"], 10, hierarchies=6, workers=1)
    assert split.metadata["split_images"] is True and "split_images" not in plain.metadata

    def over_assemblies(ds):
        return sum(n.type.name == "SYM" and n.child.type.name == "ADJ"
                   for s in ds for h in s.hierarchies for n in h.post_order())

    for a, b in zip(split, plain):
        assert np.array_equal(a.parts, b.parts) and a.labels == b.labels
        assert all(h.expanded_count() == len(a.parts) for h in a.hierarchies)
    assert over_assemblies(split) > over_assemblies(plain)
