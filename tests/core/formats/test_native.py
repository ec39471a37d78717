import json
import zipfile

import numpy as np
import pytest

from core.box import OrientedBox
from core.dataset import DataSet, Shape
from core.errors import GrassFormatError, GrassWriteError
from core.formats import load_dataset, save_dataset
from core.formats import native
from core.hierarchy import AdjNode, BoxNode, Hierarchy, SymNode
from core.symmetry import Symmetry


def _toy() -> DataSet:
    b = [OrientedBox.axis_aligned([x, 0, 0], [0.2, 0.2, 0.2]) for x in (0.0, 0.3, -0.3)]
    parts = np.array([x.to_vector() for x in b])
    h1 = Hierarchy(AdjNode(BoxNode(b[0], part=0), SymNode(BoxNode(b[1], part=1), Symmetry.reflection([1, 0, 0], [0, 0, 0]))))
    h2 = Hierarchy(AdjNode(AdjNode(BoxNode(b[0], part=0), BoxNode(b[1], part=1)), BoxNode(b[2], part=2)))
    t = Hierarchy(SymNode(BoxNode(b[0]), Symmetry.translation([0, 0, 0.25], 4)))
    shapes = [
        Shape("a", [h1, h2], parts, ["seat", "leg", "leg"], "chair", "four-leg", {"seed": 3}),
        Shape("b", [t], None, None, "bike", None),
        Shape("c", [], parts[:1], ["seat"], "chair", "sofa"),
    ]
    return DataSet(shapes, name="toy", metadata={"generator": "test"}, extras={"codes": np.arange(6.0).reshape(3, 2)})


def test_round_trip(tmp_path):
    ds = _toy()
    path = save_dataset(ds, tmp_path / "toy")
    assert path.name == "toy.npz" and not list(tmp_path.glob("*.tmp"))
    back = load_dataset(path)
    assert back.name == "toy" and back.metadata == {"generator": "test"}
    assert [s.name for s in back] == ["a", "b", "c"]
    a, b, c = back.shapes
    assert a.labels == ["seat", "leg", "leg"] and a.category == "chair" and a.subclass == "four-leg"
    assert a.metadata == {"seed": 3} and np.allclose(a.parts, ds[0].parts)
    assert len(a.hierarchies) == 2 and all(x == y for x, y in zip(a.hierarchies, ds[0].hierarchies))
    assert [n.part for n in a.hierarchies[1].leaves()] == [0, 1, 2]
    assert b.parts is None and b.labels is None and b.hierarchy.expanded_count() == 4
    assert c.hierarchies == [] and c.subclass == "sofa"
    assert np.array_equal(back.extras["codes"], ds.extras["codes"])
    assert back.categories() == {"chair": {"four-leg": 1, "sofa": 1}, "bike": {"": 1}}


def test_chairs_round_trip(grass_chairs, tmp_path):
    ds = load_dataset(grass_chairs)
    back = load_dataset(save_dataset(ds, tmp_path / "chairs.npz"))
    assert len(back) == 300
    assert all(x.hierarchy == y.hierarchy and np.array_equal(x.parts, y.parts) for x, y in zip(ds, back))


def _rewrite(path, **changes):
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    arrays.update(changes)
    for k in [k for k, v in changes.items() if v is None]:
        del arrays[k]
    with open(path, "wb") as f:
        np.savez(f, **arrays)


def _schema(path):
    with np.load(path) as z:
        return json.loads(str(z["schema"][()]))


@pytest.mark.parametrize("corrupt, msg", [
    (lambda p: p.write_bytes(b"garbage"), "not a GRASS Studio data set .*not a zip archive"),
    (lambda p: _rewrite(p, schema=np.array([{"x": 1}], dtype=object)), "holds Python objects.*could run code"),
    (lambda p: _rewrite(p, schema=None), "missing array"),
    (lambda p: _rewrite(p, schema=np.array("{not json")), "not valid JSON"),
    (lambda p: _rewrite(p, schema=np.array(json.dumps({**_schema(p), "format": "other"}))), "not a grass-studio-dataset"),
    (lambda p: _rewrite(p, schema=np.array(json.dumps({**_schema(p), "version": 99}))), "newer"),
    (lambda p: _rewrite(p, parts_count=np.array([3, -1], dtype=np.int64)), "parts_count"),
    (lambda p: _rewrite(p, hier_ops=np.array([0, 0, 1, 0, 2, 1, 0, 1, 1, 0, 0, 1], dtype=np.int8)), "hierarchy"),
    (lambda p: _rewrite(p, hier_shape=np.array([0, 0, 7], dtype=np.int64)), "shape that does not exist"),
    (lambda p: _rewrite(p, box_table=np.full((5, 12), np.nan)), "non-finite"),
    (lambda p: _rewrite(p, hier_boxes=np.array([0, 1, 2, 3, 4, 99])), "missing from its table"),
    (lambda p: _rewrite(p, hier_leaf_parts=np.array([0, 9, 0, 1, 2, -1], dtype=np.int64)), "part 9"),
    (lambda p: _rewrite(p, parts=np.zeros((4, 11))), "'parts'"),
    (lambda p: _rewrite(p, schema=np.array(json.dumps({**_schema(p), "metadata": [1]}))), "metadata must be an object"),
    (lambda p: _rewrite(p, schema=np.array(json.dumps(
        {**_schema(p), "shapes": [{**_schema(p)["shapes"][0], "labels": 5}] + _schema(p)["shapes"][1:]}))),
     "malformed labels"),
    (lambda p: _rewrite(p, schema=np.array(json.dumps(
        {**_schema(p), "shapes": [{**_schema(p)["shapes"][0], "category": [1]}] + _schema(p)["shapes"][1:]}))),
     "malformed category"),
    (lambda p: _rewrite(p, schema=np.array(json.dumps(
        {**_schema(p), "shapes": [{**_schema(p)["shapes"][0], "metadata": "x"}] + _schema(p)["shapes"][1:]}))),
     "malformed metadata"),
])
def test_corrupt_native_files(tmp_path, corrupt, msg):
    path = save_dataset(_toy(), tmp_path / "toy.npz")
    corrupt(path)
    with pytest.raises(GrassFormatError, match=msg):
        load_dataset(path)


def test_failed_write_leaves_existing_file_intact(tmp_path, monkeypatch):
    path = save_dataset(_toy(), tmp_path / "toy.npz")
    before = path.read_bytes()

    def explode(f, **arrays):
        f.write(b"partial")
        raise OSError("disk full")

    monkeypatch.setattr(native.np, "savez_compressed", explode)
    with pytest.raises(OSError, match="disk full"):
        save_dataset(_toy(), path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["toy.npz"]


def test_unwritable_content_is_refused_before_writing(tmp_path):
    ds = _toy()
    ds.metadata["bad"] = object()
    with pytest.raises(GrassWriteError, match="JSON"):
        save_dataset(ds, tmp_path / "x.npz")
    ds = _toy()
    ds.extras["obj"] = np.array([object()], dtype=object)
    with pytest.raises(GrassWriteError, match="dtype"):
        save_dataset(ds, tmp_path / "x.npz")
    assert not list(tmp_path.iterdir())


def test_a_shape_changed_into_what_loading_refuses_is_not_saved(tmp_path):
    path = save_dataset(_toy(), tmp_path / "toy.npz")
    before = path.read_bytes()
    ds = _toy()
    ds.shapes[0].parts[0, 0] = np.nan  # changed after the shape was made
    with pytest.raises(GrassWriteError, match="non-finite"):
        save_dataset(ds, path)
    ds = _toy()
    ds.shapes[0].hierarchies[0].leaves()[0].part = 99
    with pytest.raises(GrassWriteError, match="part it does not have"):
        save_dataset(ds, path)
    assert path.read_bytes() == before and load_dataset(path).shapes[0].parts is not None


def test_file_is_a_plain_zip_without_pickles(tmp_path):
    path = save_dataset(_toy(), tmp_path / "toy.npz")
    with zipfile.ZipFile(path) as z:
        assert "schema.npy" in z.namelist() and "extra/codes.npy" in z.namelist()
    with np.load(path, allow_pickle=False) as z:
        assert all(z[k].dtype != object for k in z.files)
