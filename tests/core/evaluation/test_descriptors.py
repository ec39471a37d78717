import numpy as np
import pytest

from core.evaluation import descriptors as D
from core.formats import load_dataset


@pytest.fixture(scope="module")
def small(small_data):
    return load_dataset(small_data)


def test_codes_of_every_node_and_their_averages(ae_model, small):
    idx = D.select_indices(small, per_category=2)
    assert len(idx) == 10
    c = D.compute_codes(ae_model, small, idx)
    assert len(c) == 10 and not c.failed
    for pos in range(len(c)):
        rows = c.rows_of(pos)
        assert np.allclose(c.mean_codes[pos], c.node_codes[rows.start:rows.stop].mean(0), atol=1e-6)
        assert np.allclose(c.subtree_codes[c.root_row(pos)], c.mean_codes[pos], atol=1e-6)
        assert np.allclose(c.root_codes[pos], c.node_codes[c.root_row(pos)])
        assert c.node_parts[c.root_row(pos)] == frozenset(range(len(small[int(c.indices[pos])].parts)))
        assert c.node_depth[c.root_row(pos)] == 0
        inf = c.inferred(pos)
        assert inf.parts_of(inf.hierarchy.root) == c.node_parts[c.root_row(pos)]
    # the evaluations infer with the greedy, symmetric search (SEARCH), not infer_hierarchy's default beam
    from core.model.evaluate import layout_of
    from core.model.infer import infer_hierarchy

    assert D.SEARCH == {"beam": 1, "symmetric": True}
    for pos in range(len(c)):
        layout = layout_of(small[int(c.indices[pos])])
        assert c.hierarchies[pos].equals(infer_hierarchy(ae_model, *layout, beam=1, symmetric=True).hierarchy)
    # batched encoding equals encoding one tree at a time
    one = D.encode_hierarchies(ae_model, [c.hierarchies[3]])
    assert np.allclose(one[2][0], c.node_codes[c.rows_of(3).start:c.rows_of(3).stop], atol=1e-5)


def test_cache_in_memory_and_on_disk(ae_model, small, small_data, tmp_path):
    from core.assets import DEFAULT_MODEL

    idx = [0, 3]
    a = D.shape_codes(DEFAULT_MODEL, small_data, idx, cache_dir=tmp_path, model=ae_model, ds=small)
    assert D.shape_codes(DEFAULT_MODEL, small_data, idx, cache_dir=tmp_path) is a
    assert len(list(tmp_path.glob("*.pkl"))) == 1
    D.clear_memory_cache()
    b = D.shape_codes(DEFAULT_MODEL, small_data, idx, cache_dir=tmp_path)
    assert b is not a and np.array_equal(a.node_codes, b.node_codes)
    assert b.inferred(1).hierarchy.describe() == a.inferred(1).hierarchy.describe()
    assert D.cache_key(DEFAULT_MODEL, small_data, idx) != D.cache_key(DEFAULT_MODEL, small_data, [0])


class _RunsCode:
    def __reduce__(self):
        import os

        return (os.system, ("echo pwned > pwned.txt",))


def test_a_cache_file_that_would_run_code_is_recomputed_not_loaded(tmp_path, monkeypatch):
    import pickle

    monkeypatch.chdir(tmp_path)
    (tmp_path / "k1.pkl").write_bytes(pickle.dumps({"x": _RunsCode()}))
    (tmp_path / "k2.pkl").write_bytes(pickle.dumps(D.cache_key))  # a core function, not a class: refused too

    def call(module, name):  # protocol 4: push module.name (the name may be dotted), call it with ()
        text = lambda x: b"\x8c" + bytes([len(x)]) + x.encode()  # noqa: E731
        return b"\x80\x04" + text(module) + text(name) + b"\x93)R."

    # classes reached through a core module's attributes or imports: not GRASS Studio's own
    (tmp_path / "k3.pkl").write_bytes(call("core.evaluation.descriptors", "threading.Thread"))
    (tmp_path / "k4.pkl").write_bytes(call("core.evaluation.descriptors", "Path"))
    assert type(pickle.loads(call("core.evaluation.descriptors", "threading.Thread"))).__name__ == "Thread"
    for key in ("k1", "k2", "k3", "k4"):
        assert D.cached(key, lambda: {"ok": np.arange(3)}, tmp_path)["ok"].tolist() == [0, 1, 2]
    assert not (tmp_path / "pwned.txt").exists()
    D.clear_memory_cache()
    assert D.cached("k1", lambda: None, tmp_path)["ok"].tolist() == [0, 1, 2]  # the file was replaced
    D.clear_memory_cache()


def test_a_cache_that_cannot_be_written_keeps_the_result(tmp_path):
    blocked = tmp_path / "a-file"  # the cache folder's path is taken by a file: no folder can be made
    blocked.write_text("")
    calls = []
    try:
        with pytest.warns(RuntimeWarning, match="could not write the cache file"):
            v = D.cached("unwritable-key", lambda: calls.append(1) or {"x": 1}, blocked)
        assert v == {"x": 1} and blocked.read_text() == ""
        assert D.cached("unwritable-key", lambda: calls.append(1) or {"x": 2}, blocked) is v  # from memory
        assert calls == [1]
    finally:
        D.clear_memory_cache()


def test_folder_data_sets_are_keyed_by_their_files(tmp_path):
    from core.assets import DEFAULT_MODEL
    from core.digest import path_digest

    folder = tmp_path / "grass"
    folder.mkdir()
    (folder / "box_data.mat").write_bytes(b"one")
    k1, d1 = D.cache_key(DEFAULT_MODEL, folder, None), path_digest(folder)
    (folder / "box_data.mat").write_bytes(b"two")  # edited in place: same path, new content
    assert D.cache_key(DEFAULT_MODEL, folder, None) != k1 and path_digest(folder) != d1
    # the model as loaded: its digest, not the file's now, keys the result
    assert D.cache_key(DEFAULT_MODEL, folder, None, model_digest="abc") != D.cache_key(DEFAULT_MODEL, folder, None)


def test_selection_errors(small):
    with pytest.raises(D.EvaluationError, match="categories"):
        D.select_indices(small, categories=["teapot"])
    assert D.select_indices(small, categories=["bike"], per_category=1) == [6]


def test_search_settings_key_the_cache_and_reach_the_search(ae_model, small, small_data, tmp_path):
    from core.assets import DEFAULT_MODEL
    from core.model.evaluate import layout_of
    from core.model.infer import infer_hierarchy
    from core.model.prior import default_prior

    assert D.search_settings({"singletons": "zero"}) == {"beam": 1, "symmetric": True, "singletons": "zero"}
    with pytest.raises(D.EvaluationError, match="unknown search settings"):
        D.search_settings({"width": 3})
    idx = list(range(6))  # the chairs
    zero = {"singletons": "zero"}
    assert D.cache_key(DEFAULT_MODEL, small_data, idx, search=zero) != D.cache_key(DEFAULT_MODEL, small_data, idx)
    a = D.shape_codes(DEFAULT_MODEL, small_data, idx, cache_dir=tmp_path, model=ae_model, ds=small)
    b = D.shape_codes(DEFAULT_MODEL, small_data, idx, cache_dir=tmp_path, model=ae_model, ds=small, search=zero)
    assert b is not a and len(list(tmp_path.glob("*.pkl"))) == 2
    shipped = default_prior(DEFAULT_MODEL)  # shape_codes searches with the node prior beside the checkpoint
    assert shipped is not None
    for pos in range(len(b)):
        want = infer_hierarchy(ae_model, *layout_of(small[int(b.indices[pos])]), beam=1, singletons="zero",
                               prior=shipped, symmetric=True).hierarchy
        assert b.hierarchies[pos].equals(want)
    # the two searches really differ on some chair, so the test above could fail
    assert any(not x.equals(y) for x, y in zip(a.hierarchies, b.hierarchies))


def test_a_scorer_infers_and_the_model_encodes(ae_model, small, small_data, small_scorer, tmp_path):
    """With a scorer, the hierarchies are the scorer's own inferences and the codes are the model's
    encoding of them; the scorer keys the cache."""
    from core.assets import DEFAULT_MODEL
    from core.model.train import load_model

    scorer, _ = load_model(small_scorer)
    idx = list(range(6))
    own = D.compute_codes(ae_model, small, idx)
    by_scorer = D.compute_codes(scorer, small, idx)
    mixed = D.shape_codes(DEFAULT_MODEL, small_data, idx, cache_dir=tmp_path, model=ae_model, ds=small,
                          scorer_path=small_scorer)
    assert all(a.equals(b) for a, b in zip(mixed.hierarchies, by_scorer.hierarchies))
    assert any(not a.equals(b) for a, b in zip(mixed.hierarchies, own.hierarchies))  # so the above could fail
    assert mixed.node_codes.shape[1] == ae_model.n == 80  # encoded by the model, not the 16-D scorer
    _, _, codes, *_ = D.encode_hierarchies(ae_model, mixed.hierarchies)
    assert np.allclose(mixed.node_codes, np.concatenate(codes), atol=1e-6)
    assert D.cache_key(DEFAULT_MODEL, small_data, idx, scorer_path=small_scorer) != D.cache_key(
        DEFAULT_MODEL, small_data, idx)
    assert len(list(tmp_path.glob("*.pkl"))) == 1


def test_a_data_set_is_keyed_as_it_was_loaded_not_as_its_file_is_now(ae_model, small_data, tmp_path):
    import shutil

    from core.assets import DEFAULT_MODEL
    from core.digest import path_digest
    from core.formats import save_dataset

    f = tmp_path / "d.npz"
    shutil.copy(small_data, f)
    ds = load_dataset(f)
    assert ds.digest == path_digest(f)
    other = load_dataset(small_data)
    other.shapes = other.shapes[6:9]  # the file is replaced by another data set while ds is open
    save_dataset(other, f)
    idx = [0, 3]
    a = D.shape_codes(DEFAULT_MODEL, f, idx, cache_dir=tmp_path / "c", model=ae_model, ds=ds)
    assert a.names == [ds[0].name, ds[3].name]
    fresh = load_dataset(f)  # the new file opened: another key, so the old data set's codes are not its
    assert fresh.digest != ds.digest
    b = D.shape_codes(DEFAULT_MODEL, f, [0, 2], cache_dir=tmp_path / "c", model=ae_model, ds=fresh)
    assert b.names == [fresh[0].name, fresh[2].name] and b.names[0] != a.names[0]
    # the file removed: the data set in memory is still keyed (here read back from the disk cache)
    f.unlink()
    D.clear_memory_cache()
    c = D.shape_codes(DEFAULT_MODEL, f, idx, cache_dir=tmp_path / "c", model=ae_model, ds=ds)
    assert np.array_equal(c.node_codes, a.node_codes)
    with pytest.raises(D.EvaluationError, match="cannot be read"):  # nothing loaded: a typed error
        D.cache_key(DEFAULT_MODEL, f, idx)


def test_a_file_that_changes_while_it_is_read_is_refused(small_data, tmp_path, monkeypatch):
    import shutil

    import core.formats as F
    from core.errors import GrassFormatError

    f = tmp_path / "d.npz"
    shutil.copy(small_data, f)
    real = F._load

    def written_meanwhile(p, m):
        out = real(p, m)
        with open(p, "ab") as fh:  # another program appends to the file while it is being read
            fh.write(b"\0")
        return out

    monkeypatch.setattr(F, "_load", written_meanwhile)
    with pytest.raises(GrassFormatError, match="changed while it was being read"):
        F.load_dataset(f)
