import json

import numpy as np
import pytest
import trimesh

from core.box import OrientedBox
from core.errors import GeometryError, GrassWriteError
from core.export import boxes_as_meshes, export_hierarchy_json, export_meshes, hierarchy_dict, part_names
from core.hierarchy import AdjNode, BoxNode, Hierarchy, SymNode
from core.segmented import load_parts
from core.structure_view import structure_view
from core.symmetry import Symmetry


def _h():
    seat = BoxNode(OrientedBox.axis_aligned([0, 0.5, 0], [1, 0.1, 1]), part=0)
    leg = BoxNode(OrientedBox.axis_aligned([0.4, 0.2, 0.4], [0.1, 0.5, 0.1]), part=1)
    return Hierarchy(AdjNode(seat, SymNode(leg, Symmetry.reflection([1, 0, 0], [0, 0, 0]))))


@pytest.mark.parametrize("suffix", [".glb", ".obj", ".ply", ".stl"])
def test_meshes_round_trip(tmp_path, suffix):
    boxes = _h().expanded_boxes()
    path = export_meshes(tmp_path / f"shape{suffix}", boxes_as_meshes(boxes), part_names(3, ["seat", "leg", "leg"]))
    meshes, names = load_parts(path)
    assert len(meshes) == 3  # nodes / groups, or connected components for PLY and STL
    if suffix in (".glb", ".obj"):
        assert names == ["seat_0", "leg_1", "leg_2"]  # in the parts' order
    vol = sorted(round(abs(m.volume), 6) for m in meshes)
    assert vol == sorted(round(b.volume, 6) for b in boxes)
    assert [p.name for p in tmp_path.iterdir()] == [f"shape{suffix}"]  # no temp file left


def test_bad_exports_raise_and_write_nothing(tmp_path):
    with pytest.raises(GrassWriteError, match="unknown mesh format"):
        export_meshes(tmp_path / "x.fbx", boxes_as_meshes(_h().expanded_boxes()))
    with pytest.raises(GeometryError, match="no parts"):
        export_meshes(tmp_path / "x.glb", [])
    with pytest.raises(GeometryError, match="empty mesh"):
        export_meshes(tmp_path / "x.glb", [trimesh.Trimesh()])
    bad = trimesh.Trimesh(np.array([[0, 0, 0], [1, 0, 0], [np.nan, 1, 0]]), [[0, 1, 2]], process=False)
    with pytest.raises(GeometryError, match="non-finite"):
        export_meshes(tmp_path / "x.glb", [bad])
    assert list(tmp_path.iterdir()) == []


def test_hierarchy_json(tmp_path):
    h = _h()
    parts = np.array([b.to_vector() for b in h.expanded_boxes()])
    v = structure_view(h, parts)
    path = export_hierarchy_json(tmp_path / "h.json", h, v.box_part)
    d = json.loads(path.read_text())
    assert d["type"] == "ADJ" and [c["type"] for c in d["children"]] == ["BOX", "SYM"]
    sym = d["children"][1]
    assert sym["symmetry"] == "reflection" and sym["fold"] == 2 and sym["members"] == [1, 2]
    assert len(sym["parameters"]) == 8 and sym["children"][0]["part"] == 1
    assert "members" not in hierarchy_dict(h)["children"][1]


def test_unwritable_target_is_a_typed_error(tmp_path):
    import os

    ro = tmp_path / "ro"
    ro.mkdir()
    os.chmod(ro, 0o500)
    try:
        if os.access(ro, os.W_OK):  # running as root: a path under a file cannot be written either
            target = tmp_path / "afile" / "x.glb"
            (tmp_path / "afile").write_text("")
        else:
            target = ro / "x.glb"
        with pytest.raises(GrassWriteError, match="x.glb"):
            export_meshes(target, boxes_as_meshes(_h().expanded_boxes()))
        with pytest.raises(GrassWriteError, match="x.json"):  # (an OSError too, for callers that catch those)
            export_hierarchy_json(target.with_suffix(".json"), _h())
    finally:
        os.chmod(ro, 0o700)


def test_an_obj_export_of_textured_parts_refers_to_no_missing_file(tmp_path):
    from PIL import Image

    m = trimesh.creation.box([0.2, 0.2, 0.2])
    uv = np.random.default_rng(0).random((len(m.vertices), 2))
    m.visual = trimesh.visual.TextureVisuals(uv=uv, image=Image.new("RGB", (4, 4), "red"))
    other = m.copy()
    other.apply_translation([0.5, 0, 0])
    path = export_meshes(tmp_path / "tex.obj", [m, other], ["a", "b"])
    assert "mtllib" not in path.read_text() and [p.name for p in tmp_path.iterdir()] == ["tex.obj"]
    meshes, names = load_parts(path)
    assert names == ["a", "b"] and [len(x.faces) for x in meshes] == [12, 12]


def test_the_deepest_hierarchy_a_structure_may_have_round_trips_through_json(tmp_path):
    """A chain of MAX_EXPANDED_BOXES leaves (1023 ADJ levels): written, and read back by the app's
    import, though json's default recursion limit (1000) is below its nesting."""
    from core.hierarchy import MAX_EXPANDED_BOXES
    from core.segmented import load_boxes_json

    node = BoxNode(OrientedBox.axis_aligned([0, 0, 0], [0.01] * 3), part=0)
    for i in range(1, MAX_EXPANDED_BOXES):
        node = AdjNode(node, BoxNode(OrientedBox.axis_aligned([0.02 * i, 0, 0], [0.01] * 3), part=i))
    h = Hierarchy(node)
    assert h.depth == MAX_EXPANDED_BOXES  # (levels, counting the leaf)
    path = export_hierarchy_json(tmp_path / "deep.json", h)
    d = json.loads(path.read_text())
    for _ in range(MAX_EXPANDED_BOXES - 1):  # the left spine: ADJ all the way down to part 0
        assert d["type"] == "ADJ" and d["children"][1]["type"] == "BOX"
        d = d["children"][0]
    assert d == {"type": "BOX", "box": [0, 0, 0, 0.01, 0.01, 0.01, 1, 0, 0, 0, 1, 0], "part": 0}
    back = load_boxes_json(path)
    assert len(back) == MAX_EXPANDED_BOXES
    np.testing.assert_allclose([b.center[0] for b in back], 0.02 * np.arange(MAX_EXPANDED_BOXES), atol=1e-9)


def test_structures_export_into_a_new_folder_whole_or_not_at_all(tmp_path):
    from core.export import export_structures
    from core.formats import load_dataset
    from core.assets import DEFAULT_DATASET
    from core.studio import shape_structure

    ds = load_dataset(DEFAULT_DATASET, max_hierarchies=1)
    structs = [shape_structure(ds[i], index=i) for i in (0, 300)]
    for k, s in enumerate(structs):
        s.code = np.full(4, float(k), np.float32)
    (tmp_path / "samples").mkdir()  # taken: the next name is used, and this one left alone
    out = export_structures(tmp_path, ["samples", "samples-2"], structs, "glb")
    assert out == tmp_path / "samples-2" and not list((tmp_path / "samples").iterdir())
    assert sorted(p.name for p in out.iterdir()) == ["codes.npy", "sample_0.glb", "sample_0.json", "sample_1.glb",
                                                    "sample_1.json"]
    np.testing.assert_array_equal(np.load(out / "codes.npy"), [[0.0] * 4, [1.0] * 4])
    scene = trimesh.load(out / "sample_1.glb", force="scene")
    assert len(scene.geometry) == len(structs[1].meshes)  # one node per part
    tree = json.loads((out / "sample_0.json").read_text())
    assert tree == hierarchy_dict(structs[0].hierarchy, structs[0].view.box_part)
    solid = trimesh.creation.box((1.0, 1.0, 1.0))
    out = export_structures(tmp_path, ["solids"], structs, "stl", solids=[solid, solid])
    assert len(trimesh.load(out / "sample_0.stl").faces) == 12
    structs[1].code = None  # not every one has a code: no codes.npy
    assert not (export_structures(tmp_path, ["plain"], structs, "ply") / "codes.npy").exists()
    before = sorted(p.name for p in tmp_path.iterdir())
    calls, done = [], []

    def stop_at_the_second():  # the first structure's files are written by then
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        export_structures(tmp_path, ["stopped"], structs, "glb", check=stop_at_the_second,
                          progress=lambda d, t: done.append((d, t)))
    assert done == [(1, 2)]
    with pytest.raises(GrassWriteError, match="unknown mesh format"):
        export_structures(tmp_path, ["bad"], structs, "off")
    with pytest.raises(GeometryError):
        export_structures(tmp_path, ["none"], [], "glb")
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing left of them, not even hidden
