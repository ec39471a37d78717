"""Reading users' files and writing ours: malformed inputs give typed errors, writes are whole."""
import json
import os
import stat

import numpy as np
import pytest
import trimesh

from core.atomic import atomic_paths, atomic_write_text
from core.cli import main
from core.dataset import DataSet, Shape
from core.errors import GeometryError, GrassError, GrassFormatError, GrassWriteError
from core.formats import load_dataset, read_grass_folder, save_dataset, write_grass_folder
from core.hierarchy import NodeType
from core.segmented import load_boxes_json, load_parts

CUBE = trimesh.creation.box([0.1, 0.1, 0.1])


def _box(x):
    return [x, 0, 0, 0.1, 0.1, 0.1, 1, 0, 0, 0, 1, 0]


def test_json_nested_too_deeply_is_refused_even_on_a_small_thread_stack(tmp_path):
    """The recursion limit is raised for the deepest legitimate hierarchy (2049 levels), not so far
    that the parser's C recursion overflows a 512 KiB thread stack (some platforms' default for
    worker threads) before it gives up: a typed error, not a crash (in a child process: a crash
    would take pytest with it)."""
    import subprocess
    import sys

    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100000 + "]" * 100000)
    code = f"""
import threading
from core.errors import GrassFormatError
from core.segmented import load_boxes_json
out = []
def read():
    try:
        load_boxes_json({str(deep)!r})
    except GrassFormatError as e:
        out.append(str(e))
threading.stack_size(512 * 1024)
t = threading.Thread(target=read)
t.start()
t.join()
print(out[0])
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "nested too deeply" in r.stdout


def test_malformed_json_layouts_are_typed_errors(tmp_path):
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100000 + "]" * 100000)
    with pytest.raises(GrassFormatError, match="nested too deeply"):
        load_boxes_json(deep)
    big = tmp_path / "big.json"
    big.write_text(json.dumps({"boxes": [[10 ** 400] + _box(0)[1:]]}))
    with pytest.raises(GrassFormatError, match="box 0"):
        load_boxes_json(big)
    huge = tmp_path / "huge.json"
    huge.write_text(json.dumps({"boxes": [_box(1e300), _box(-1e300)]}))
    with pytest.raises(GrassFormatError, match="scale the layout down"):
        load_boxes_json(huge)
    fifo = tmp_path / "pipe.json"
    os.mkfifo(fifo)
    with pytest.raises(GrassFormatError, match="not a regular file"):  # no blocking read of a pipe
        load_boxes_json(fifo)
    with pytest.raises(GrassFormatError, match="file not found"):
        load_boxes_json(tmp_path / "missing.json")


def test_hierarchy_json_reads_back_as_its_expanded_boxes_and_bad_trees_are_named(tmp_path):
    from core.assets import DEFAULT_DATASET
    from core.export import export_hierarchy_json

    shape = next(s for s in load_dataset(DEFAULT_DATASET, max_hierarchies=1) if s.hierarchy.count(NodeType.SYM) >= 2)
    path = export_hierarchy_json(tmp_path / "h.json", shape.hierarchy)
    got = np.array([b.to_vector() for b in load_boxes_json(path)])
    assert np.allclose(got, [b.to_vector() for b in shape.hierarchy.expanded_boxes()], atol=1e-5)
    tree = json.loads(path.read_text())

    def first(t, kind):
        stack = [t]
        while stack:
            n = stack.pop()
            if n["type"] == kind:
                return n
            stack.extend(n.get("children", []))

    for damage, what in ((lambda t: first(t, "SYM").pop("parameters"), "'parameters'"),
                         (lambda t: first(t, "ADJ")["children"].pop(), "an ADJ node must have 2 children, this one has 1"),
                         (lambda t: first(t, "BOX").update(box=[1, 2]), "'box', 12 finite numbers"),
                         (lambda t: first(t, "BOX").update(type="LEAF"), "type BOX, ADJ or SYM"),
                         (lambda t: first(t, "BOX").update(box=[0] * 12), "box")):
        bad = json.loads(json.dumps(tree))
        damage(bad)
        (tmp_path / "bad.json").write_text(json.dumps(bad))
        with pytest.raises(GrassFormatError, match=what):
            load_boxes_json(tmp_path / "bad.json")


def test_malformed_meshes_are_typed_errors(tmp_path):
    ply = tmp_path / "bad.ply"
    ply.write_text("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
                   "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n")
    with pytest.raises(GrassFormatError, match="vertex that does not exist"):
        load_parts(ply)
    a, b = CUBE.copy(), CUBE.copy()
    b.apply_translation([0.3, 0, 0])
    big = tmp_path / "huge.obj"
    with open(big, "w") as f:
        for i, m in enumerate((a, b)):
            f.write(f"g p{i}\n")
            f.writelines(f"v {x * 1e300} {y * 1e300} {z * 1e300}\n" for x, y, z in m.vertices)
            f.writelines(f"f {p + 1 + 8 * i} {q + 1 + 8 * i} {r + 1 + 8 * i}\n" for p, q, r in m.faces)
    assert main(["infer", str(big)]) == 2  # a typed error, not LinAlgError


def test_obj_groups_named_again_are_one_part_and_glb_parts_keep_the_file_order(tmp_path):
    obj = tmp_path / "g.obj"
    lines = []
    for k, name in enumerate(("a", "b", "a")):
        m = CUBE.copy()
        m.apply_translation([0.5 * k, 0, 0])
        lines.append(f"g {name}")
        lines += [f"v {x} {y} {z}" for x, y, z in m.vertices]
        lines += [f"f {p + 1 + 8 * k} {q + 1 + 8 * k} {r + 1 + 8 * k}" for p, q, r in m.faces]
    obj.write_text("\n".join(lines) + "\n")
    meshes, names = load_parts(obj)
    assert names == ["a", "b"] and [len(m.faces) for m in meshes] == [24, 12]
    scene = trimesh.Scene()
    for i, n in enumerate("edcba"):  # names out of alphabetical order, to tell file order from sorting
        m = CUBE.copy()
        m.apply_translation([0.5 * i, 0, 0])
        scene.add_geometry(m, node_name=f"{n}_{i}", geom_name=f"g{i}")
    glb = tmp_path / "s.glb"
    scene.export(glb)
    meshes, names = load_parts(glb)
    assert names == ["e_0", "d_1", "c_2", "b_3", "a_4"]
    assert [round(float(m.bounds[0][0]), 2) for m in meshes] == [-0.05, 0.45, 0.95, 1.45, 1.95]


def test_writes_keep_permissions_follow_links_and_fit_long_names(tmp_path):
    private = tmp_path / "private.json"
    private.write_text("{}")
    private.chmod(0o600)
    atomic_write_text(private, '{"a": 1}')
    assert stat.S_IMODE(private.stat().st_mode) == 0o600 and private.read_text() == '{"a": 1}'
    real = tmp_path / "real.json"
    real.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(real)
    atomic_write_text(link, "new")
    assert link.is_symlink() and real.read_text() == "new"
    longs = [tmp_path / ("n" * 240 + ".json"), tmp_path / ("ж" * 120 + ".json"), tmp_path / ("椅" * 80 + ".json")]
    for long in longs:  # up to 245 bytes, in letters of one, two and three bytes
        atomic_write_text(long, "x")
        assert long.read_text() == "x"
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["private.json", "real.json", "link.json"]
                                                                 + [p.name for p in longs])


def _renames_fail(monkeypatch, first: int, last: int | None = None):
    """os.replace fails from its ``first``-th call (to its ``last``-th; default: that one only)."""
    real, calls = os.replace, []

    def replace(src, dst):
        calls.append(dst)
        if first <= len(calls) <= (last or first):
            raise OSError(28, "No space left on device")
        return real(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    return lambda: monkeypatch.setattr(os, "replace", real)


def test_a_set_of_files_is_replaced_all_or_nothing(tmp_path, monkeypatch):
    names = ["a.txt", "b.txt", "c.txt"]
    for n in names:
        (tmp_path / n).write_text("old")
    restore = _renames_fail(monkeypatch, 3)
    with pytest.raises(GrassWriteError, match="the files are as they were"):
        with atomic_paths([tmp_path / n for n in names]) as temps:
            for t in temps:
                t.write_text("new")
    restore()
    assert [(tmp_path / n).read_text() for n in names] == ["old"] * 3
    assert sorted(p.name for p in tmp_path.iterdir()) == names  # no temporary or backup file left
    # when the undo fails too, the message says which files hold the new content
    restore = _renames_fail(monkeypatch, 3, 10)
    with pytest.raises(GrassWriteError, match=r"a.txt could not be restored \(its old content is in \.a\.txt\.") as e:
        with atomic_paths([tmp_path / n for n in names]) as temps:
            for t in temps:
                t.write_text("new")
    restore()
    kept = [p for p in tmp_path.iterdir() if p.name.endswith(".old")]
    assert len(kept) == 2 and all(p.read_text() == "old" for p in kept) and kept[0].name in str(e.value)


def test_grass_folder_rewrite_is_all_or_nothing(chair_trees, tmp_path, monkeypatch):
    write_grass_folder(chair_trees[:10], tmp_path / "f")
    before = {p.name: p.read_bytes() for p in (tmp_path / "f").iterdir()}
    restore = _renames_fail(monkeypatch, 3)
    with pytest.raises(GrassWriteError):
        write_grass_folder(chair_trees[:20], tmp_path / "f")
    restore()
    assert {p.name: p.read_bytes() for p in (tmp_path / "f").iterdir()} == before
    assert len(read_grass_folder(tmp_path / "f")) == 10
    blocker = tmp_path / "file"
    blocker.write_text("")
    for where in (blocker, blocker / "sub"):
        with pytest.raises(GrassWriteError, match="cannot make the GRASS folder"):
            write_grass_folder(chair_trees[:2], where)


def test_saving_refuses_shapes_that_loading_would(tmp_path):
    good = Shape(name="ok", parts=np.array([_box(0)], float))
    path = save_dataset(DataSet([good]), tmp_path / "d.npz")
    before = path.read_bytes()
    for attr, value, what in (("name", None, "name must be text"), ("category", 3, "category must be text")):
        bad = Shape(name="bad", parts=np.array([_box(0)], float))
        setattr(bad, attr, value)
        with pytest.raises(GrassWriteError, match=what):
            save_dataset(DataSet([bad]), path)
        assert path.read_bytes() == before
    with pytest.raises(GeometryError, match="part box 0: box lengths must be ≥ 0"):
        Shape(name="neg", parts=np.array([_box(0)[:3] + [-1, 1, 1] + _box(0)[6:]], float))
    assert save_dataset(DataSet([good]), tmp_path / "upper.NPZ").name == "upper.NPZ"
    assert len(load_dataset(tmp_path / "upper.NPZ")) == 1


def test_render_and_make_refuse_bad_settings(tmp_path, capsys):
    data = save_dataset(DataSet([Shape(name="s", parts=np.array([_box(0), _box(0.2)], float))]), tmp_path / "s.npz")
    for args, what in ((["--size", "-5", "-5"], "16 to 8192 pixels"), (["--size", "0", "0"], "16 to 8192 pixels")):
        assert main(["dataset", "render", str(data), "--index", "0", "--out", str(tmp_path / "r.png")] + args) == 2
        assert what in capsys.readouterr().err
    assert main(["dataset", "render", str(data), "--index", "0", "--out", str(tmp_path / "r.xyz")]) == 2
    assert "name the file .png" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.npz"]  # nothing written, no temporary left
    assert main(["dataset", "make", "--out", str(tmp_path / "m.npz"), "--per-category", "chiar=1", "--quiet"]) == 2
    assert "'chiar'" in capsys.readouterr().err and not (tmp_path / "m.npz").exists()
    assert main(["dataset", "make", "--out", str(tmp_path / "m.npz"), "--categories", ",", "--quiet"]) == 2
    assert "names separated by commas" in capsys.readouterr().err


def test_errors_are_grass_errors():
    assert issubclass(GrassWriteError, GrassError) and issubclass(GrassFormatError, GrassError)


def test_messages_say_what_to_do(tmp_path, grass_chairs):
    with pytest.raises(GrassFormatError, match="one file of a GRASS folder: open the folder"):
        load_dataset(grass_chairs / "box_data.mat")
    folder = tmp_path / "x.obj"
    folder.mkdir()
    with pytest.raises(GrassFormatError, match="not a regular file"):
        load_parts(folder)
    nan = tmp_path / "nan.obj"
    nan.write_text("v 0 0 0\nv 1 0 nan\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(GrassFormatError, match="line 2: a vertex coordinate is not a finite number"):
        load_parts(nan)


def test_a_folder_is_written_whole_under_the_first_free_name(tmp_path):
    from core.atomic import AtomicFolder

    (tmp_path / "out").mkdir()
    with AtomicFolder(tmp_path, ["out", "out-2"]) as f:
        (f.stage / "a.txt").write_text("a")
    assert f.path == tmp_path / "out-2" and (f.path / "a.txt").read_text() == "a"
    with pytest.raises(RuntimeError):
        with AtomicFolder(tmp_path, ["new"]) as g:
            (g.stage / "half.txt").write_text("x")
            raise RuntimeError("stopped half-way")
    with pytest.raises(GrassWriteError, match="already exist") as e:
        with AtomicFolder(tmp_path, ["out", "out-2"]):
            pass
    assert "could not be written" not in str(e.value)  # said once, not wrapped in a second message
    with pytest.raises(GrassWriteError) as e:  # a write into the staging folder fails (a full disk)
        with AtomicFolder(tmp_path, ["samples"]) as g:
            raise GrassWriteError(f"{g.stage / 'sample_0.glb'}: could not be written (No space left on device)")
    assert str(e.value) == f"{tmp_path / 'samples' / 'sample_0.glb'}: could not be written (No space left on device)"
    with pytest.raises(GrassWriteError) as e:  # … named as the folder it would have become, the first free name
        with AtomicFolder(tmp_path, ["out", "out-2", "out-3"]) as g:
            raise OSError(28, "No space left on device", str(g.stage / "a.glb"))
    assert str(tmp_path / "out-3" / "a.glb") in str(e.value) and str(g.stage) not in str(e.value)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "out-2"]  # nothing half-written, no stage left


def test_symmetry_vectors_beyond_any_order_are_typed_errors(tmp_path):
    """A rotation's 1/k or a translation's span so small or large that k overflows is refused as
    a bad symmetry, in a hierarchy file as anywhere."""
    from core.symmetry import Symmetry

    for v, centre in (([-1, 0, 1, 0, 0, 0, 0, 5e-324], None), ([0, 2e-9, 0, 0, 1e300, 0, 0, 0], [0, 0, 0]),
                      ([-1, 0, 1, 0, 0, 0, 0, 1 / 65], None)):
        with pytest.raises(GeometryError, match="limit|more than"):
            Symmetry.from_vector(v, centre)
    tree = {"type": "SYM", "parameters": [-1, 0, 1, 0, 0, 0, 0, 5e-324], "children": [{"type": "BOX", "box": _box(0)}]}
    (tmp_path / "h.json").write_text(json.dumps(tree))
    with pytest.raises(GrassFormatError, match="limit"):
        load_boxes_json(tmp_path / "h.json")


def test_outputs_never_replace_their_inputs(tmp_path, capsys):
    import shutil

    from core.assets import DEFAULT_DATASET, DEFAULT_MODEL

    data = tmp_path / "d.npz"
    shutil.copy(DEFAULT_DATASET, data)
    before = data.read_bytes()
    assert main(["train", "prior", "--model", str(DEFAULT_MODEL), "--data", str(data), "--indices", "0:2",
                 "--rounds", "1", "--sweeps", "0", "--quiet", "--out", str(data)]) == 2
    assert "is the data set itself" in capsys.readouterr().err
    assert main(["export", "dataset", str(data), "--out", str(data), "--indices", "0:2"]) == 2
    assert "is the data set being exported" in capsys.readouterr().err
    assert data.read_bytes() == before


def test_a_json_number_too_long_to_read_is_a_typed_error(tmp_path):
    p = tmp_path / "huge.json"
    p.write_text('{"boxes": [[' + "9" * 5000 + ", 0, 0, 1, 1, 1, 1, 0, 0, 0, 1, 0]]}")
    with pytest.raises(GrassFormatError, match="thousands of digits"):
        load_boxes_json(p)


def test_a_checkpoint_that_cannot_be_written_is_a_typed_error(tmp_path, monkeypatch):
    import torch

    from core.model.train import save_checkpoint

    def full(obj, f, *a, **k):  # torch reports a full disk as a RuntimeError from its zip writer
        raise RuntimeError("[enforce fail at inline_container.cc:672] . unexpected pos 64 vs 0")

    monkeypatch.setattr(torch, "save", full)
    (tmp_path / "last.pt").write_bytes(b"the earlier checkpoint")
    with pytest.raises(GrassWriteError, match="could not be written"):
        save_checkpoint(tmp_path / "last.pt", {"x": 1})
    assert (tmp_path / "last.pt").read_bytes() == b"the earlier checkpoint"
    assert [p.name for p in tmp_path.iterdir()] == ["last.pt"]


def test_a_recorded_split_outside_the_data_set_is_a_typed_error(tmp_path, capsys):
    from core.assets import DEFAULT_DATASET, DEFAULT_MODEL
    from core.model.train import CheckpointError, load_checkpoint, recorded_split, save_checkpoint

    ds = load_dataset(DEFAULT_DATASET, max_hierarchies=1)
    state = load_checkpoint(DEFAULT_MODEL)
    state["split"] = {"train": [0, 10 ** 9], "validation": [-5],
                      "data": {"name": ds.name, "shapes": len(ds)}}
    with pytest.raises(CheckpointError, match="names shape 1000000000"):
        recorded_split(state, ds)
    legacy = {"train": [0, 10 ** 9], "validation": [-5]}  # from before records named their data set:
    assert recorded_split(dict(state, split=legacy), ds) is None  # read as another data set's, not damaged
    save_checkpoint(tmp_path / "bad.pt", state)
    assert main(["eval", "recon", "--model", str(tmp_path / "bad.pt"), "--data", str(DEFAULT_DATASET),
                 "--held-out", "--refine", "0"]) == 2
    err = capsys.readouterr().err
    assert "bad.pt" in err and "recorded split" in err and "Traceback" not in err


def test_a_cache_file_of_another_kind_is_recomputed(tmp_path):
    import pickle

    from core.evaluation import descriptors as D

    calls = []
    (tmp_path / "k.pkl").write_bytes(pickle.dumps([1, 2]))  # a list where ShapeCodes belong
    D.clear_memory_cache()
    out = D.cached("k", lambda: calls.append(1) or {"fresh": 1}, tmp_path, expect=dict)
    assert out == {"fresh": 1} and calls == [1]
    D.clear_memory_cache()
    assert D.cached("k", lambda: calls.append(1) or {}, tmp_path, expect=dict) == {"fresh": 1}  # rewritten
    assert calls == [1]


def test_counts_and_sizes_out_of_range_are_refused_before_any_work(tmp_path, capsys):
    from core.assets import DEFAULT_DATASET

    for argv, what in ((["infer", "x.json", "--threads", "0"], "--threads: 1 to 1024"),
                       (["eval", "rules", "--threads", "-3"], "--threads: 1 to 1024"),
                       (["dataset", "make", "--out", str(tmp_path / "d"), "--workers", "0"], "--workers: at least 1"),
                       (["train", "ae", "--data", str(DEFAULT_DATASET), "--out", str(tmp_path / "r"),
                         "--val-group", "-3"], "--val-group: at least 1")):
        with pytest.raises(SystemExit) as e:  # argparse: exit 2 with the option named
            main(argv)
        assert e.value.code == 2 and what in capsys.readouterr().err
    for argv, what in ((["train", "ae", "--data", str(DEFAULT_DATASET), "--out", str(tmp_path / "r"),
                         "--feature-size", str(10 ** 8)], "--feature-size 100000000"),
                       (["eval", "generation", "--samples", str(10 ** 8)], "--samples 100000000"),
                       (["eval", "generation", "--points", str(10 ** 9)], "--points 1000000000"),
                       (["eval", "recon", "--data", str(DEFAULT_DATASET), "--refine", str(10 ** 11)], "--refine")):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert what in err and "Traceback" not in err
    assert not (tmp_path / "r").exists()


def test_running_out_of_memory_is_a_message_not_a_traceback(tmp_path, capsys, monkeypatch):
    import core.model.train as T
    from core.assets import DEFAULT_DATASET

    def no_memory(*a, **k):
        raise RuntimeError("[enforce fail at alloc_cpu.cpp:117] DefaultCPUAllocator: can't allocate memory: "
                           "you tried to allocate 40000000000 bytes.")

    monkeypatch.setattr(T, "train", no_memory)
    assert main(["train", "ae", "--data", str(DEFAULT_DATASET), "--out", str(tmp_path / "r"), "--epochs", "1",
                 "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "not enough memory for this run" in err and "Traceback" not in err


def test_a_structure_of_too_many_boxes_is_refused_when_read(tmp_path):
    """A few bytes of nested symmetry groups can describe millions of boxes: files are refused past
    MAX_EXPANDED_BOXES (the app would freeze drawing them), whatever the format."""
    from core.box import OrientedBox
    from core.hierarchy import MAX_EXPANDED_BOXES, BoxNode, Hierarchy, SymNode
    from core.symmetry import Symmetry

    node = BoxNode(OrientedBox.axis_aligned([0, 0, 0], [0.01, 0.01, 0.01]))
    for axis, k in ((0, 64), (1, 64), (2, 8)):  # 64 × 64 × 8 = 32768 boxes
        step = np.zeros(3)
        step[axis] = 0.02
        node = SymNode(node, Symmetry.translation(step, k))
    big = Hierarchy(node)
    assert big.expanded_count() == 32768 > MAX_EXPANDED_BOXES
    save_dataset(DataSet([Shape(name="big", hierarchies=[big])], name="big"), tmp_path / "big.npz")
    with pytest.raises(GrassFormatError, match="expands to 32768 boxes"):
        load_dataset(tmp_path / "big.npz")
    write_grass_folder([big], tmp_path / "grass")
    with pytest.raises(GrassFormatError, match="expands to 32768 boxes"):
        load_dataset(tmp_path / "grass")
    from core.export import export_hierarchy_json

    export_hierarchy_json(tmp_path / "big.json", big)
    with pytest.raises(GrassFormatError, match="expands to 32768 boxes"):
        load_boxes_json(tmp_path / "big.json")


def test_a_mesh_with_nan_vertices_is_refused_quietly_and_infer_names_the_file(tmp_path, capsys):
    import warnings

    m = trimesh.creation.box()
    v = m.vertices.copy()
    v[0, 0] = np.nan
    trimesh.Trimesh(v, m.faces, process=False).export(tmp_path / "nan.stl")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with pytest.raises(GrassFormatError, match="non-finite"):
            load_parts(tmp_path / "nan.stl")
    assert not [w for w in caught if issubclass(w.category, RuntimeWarning)]
    apart = tmp_path / "apart.json"  # two boxes far apart: no hierarchy joins them
    apart.write_text(json.dumps({"boxes": [[0, 0, 0, .1, .1, .1, 1, 0, 0, 0, 1, 0], [5, 0, 0, .1, .1, .2, 1, 0, 0, 0, 1, 0]]}))
    assert main(["infer", str(apart), "--threads", "1"]) == 2
    err = capsys.readouterr().err
    assert str(apart) in err and "not one component" in err


def test_a_prior_is_matched_to_the_checkpoint_as_it_was_loaded(tmp_path):
    """The app loads a checkpoint, then the file is replaced or removed: the prior beside it is
    still matched to the weights in memory, not to whatever the file holds now."""
    import shutil

    from core.assets import DEFAULT_MODEL
    from core.digest import file_digest
    from core.model.prior import PriorError, default_prior, prior_path

    m = tmp_path / "m.pt"
    shutil.copy(DEFAULT_MODEL, m)
    shutil.copy(prior_path(DEFAULT_MODEL), prior_path(m))
    loaded = file_digest(m)
    m.write_bytes(b"retrained since")  # replaced
    assert default_prior(m, loaded) is not None
    with pytest.raises(PriorError, match="another checkpoint"):  # without the digest: the file as it is now
        default_prior(m)
    m.unlink()  # removed
    assert default_prior(m, loaded) is not None
    with pytest.raises(PriorError, match="cannot be read"):
        default_prior(m)


def test_an_empty_data_set_is_named_as_such(tmp_path, capsys):
    from core.assets import DEFAULT_DATASET

    empty = save_dataset(DataSet([], name="empty"), tmp_path / "empty.npz")
    for argv in (["train", "ae", "--data", str(empty), "--out", str(tmp_path / "r"), "--quiet"],
                 ["eval", "consistency", "--data", str(empty)],
                 ["eval", "consistency", "--data", str(DEFAULT_DATASET), "--test-data", str(empty)],
                 ["eval", "recon", "--data", str(empty)]):
        assert main(argv) == 2
        assert "holds no shapes" in capsys.readouterr().err, argv
