"""The window's actions, requests and dialogs stay consistent with what the app can do."""
import time

from PySide6 import QtWidgets

from core.dataset import DataSet
from core.errors import GrassError
from core.formats import save_dataset


def _actions(w):
    return {a.text().replace("&", ""): a for a in w.findChildren(type(w.menuBar().actions()[0]))}


def test_actions_are_enabled_only_when_they_can_work(window, qtbot):
    from core.assets import DEFAULT_DATASET

    w = window
    acts = _actions(w)
    needs_shape = ["Export shape…", "Export hierarchy (JSON)…", "Screenshot of the shape view…", "Set A ← current"]
    needs_ends = ["Play / pause", "Export interpolation strip…"]
    assert w.session.current is None
    assert not any(acts[t].isEnabled() for t in needs_shape + needs_ends)
    assert acts["Sample"].isEnabled()  # the model is loaded
    assert not w.sampling.to_a.isEnabled() and not w.sampling.to_b.isEnabled()  # no sample picked
    with qtbot.waitSignal(w.dataset_loaded, timeout=60_000):
        w.open_path(DEFAULT_DATASET)
    qtbot.waitUntil(lambda: w.session.current is not None, timeout=30_000)
    assert all(acts[t].isEnabled() for t in needs_shape) and not any(acts[t].isEnabled() for t in needs_ends)
    w.session.set_a()
    w.browser.select_index(1)
    qtbot.waitUntil(lambda: w.session.current is not None and w.session.current.name != w.session.a.name,
                    timeout=30_000)
    w.session.set_b()
    assert all(acts[t].isEnabled() for t in needs_ends)
    # a sample as A survives opening another data set; a data-set shape as B does not
    with qtbot.waitSignal(w.sampling.sampled, timeout=60_000):
        w.sampling.sample()
    w.sampling.gallery.setCurrentRow(0)
    assert w.sampling.to_a.isEnabled()
    w.sampling.to_a.click()
    a = w.session.a
    assert a.source == "sample"
    w.browser.select_index(2)  # a data-set shape on screen: no sample picked, nothing to send
    qtbot.waitUntil(lambda: w.session.current is not None and w.session.current.source == "dataset", timeout=30_000)
    assert w.sampling.gallery.currentRow() == -1 and not w.sampling.to_a.isEnabled()
    with qtbot.waitSignal(w.dataset_loaded, timeout=60_000):
        w.open_path(DEFAULT_DATASET)
    assert w.session.a is a and w.session.b is None
    qtbot.waitUntil(lambda: not w.runner.busy(), timeout=60_000)


def test_a_failed_newer_model_request_keeps_the_older_one_that_loads(window, qtbot, tmp_path, monkeypatch):
    import core.studio

    w = window
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"garbage")
    real, delay = core.studio.Studio.load.__func__, {}

    def load(cls, path=None):
        time.sleep(delay.get(None if path is None else str(path), 0.0))
        return real(cls, path)

    monkeypatch.setattr(core.studio.Studio, "load", classmethod(load))
    # the older (good) request loads first, while the newer (bad) one is still pending, then fails
    # — and the other way round: in both orders the good model is taken
    for first_done in ("good", "bad"):
        delay.clear()
        delay[str(bad) if first_done == "good" else None] = 1.5
        before = w.session.studio
        w.load_model(None)
        with qtbot.waitSignal(w.load_failed, timeout=30_000):
            w.load_model(bad)
        qtbot.waitUntil(lambda: w.session.studio is not before and not w.runner.busy(), timeout=60_000)
        assert w.session.studio.path.name == "ae.pt", first_done
    # a newer good request still wins over an older one that loads later
    delay.clear()
    delay[None] = 1.5
    other = tmp_path / "other.pt"
    from core.assets import DEFAULT_MODEL

    other.write_bytes(DEFAULT_MODEL.read_bytes())
    w.load_model(None)
    w.load_model(other)
    qtbot.waitUntil(lambda: not w.runner.busy(), timeout=60_000)
    assert w.session.studio.path.name == "other.pt"


def test_an_empty_data_set_is_refused_and_the_open_one_stays(window, qtbot, tmp_path):
    from core.assets import DEFAULT_DATASET

    w = window
    with qtbot.waitSignal(w.dataset_loaded, timeout=60_000):
        w.open_path(DEFAULT_DATASET)
    ds = w.session.dataset
    empty = save_dataset(DataSet([]), tmp_path / "empty.npz")
    with qtbot.waitSignal(w.load_failed, timeout=30_000) as blocker:
        w.open_path(empty)
    assert "holds no shapes" in blocker.args[0] and w.session.dataset is ds
    # a second error while the first dialog is up is added to it, not lost behind it
    w.show_error("a second problem")
    assert "holds no shapes" in w.error_dialog.text() and "a second problem" in w.error_dialog.text()
    w.error_dialog.accept()
    qtbot.waitUntil(lambda: not w.runner.busy(), timeout=60_000)


def test_a_bare_name_asks_before_replacing_the_file_it_becomes(window, tmp_path, monkeypatch):
    w = window
    old = tmp_path / "shape.glb"
    old.write_bytes(b"precious")
    monkeypatch.setattr(QtWidgets.QFileDialog, "getSaveFileName",
                        lambda *a, **k: (str(tmp_path / "shape"), "GLB (*.glb)"))
    asked = []
    answer = QtWidgets.QMessageBox.StandardButton.No
    monkeypatch.setattr(QtWidgets.QMessageBox, "question", lambda *a, **k: asked.append(a[2]) or answer)
    assert w._save_name("Export shape", "shape.glb", "GLB (*.glb)") is None
    assert asked and "shape.glb already exists" in asked[0] and old.read_bytes() == b"precious"
    answer = QtWidgets.QMessageBox.StandardButton.Yes
    assert w._save_name("Export shape", "shape.glb", "GLB (*.glb)") == old
    monkeypatch.setattr(QtWidgets.QFileDialog, "getSaveFileName",
                        lambda *a, **k: (str(tmp_path / "fresh"), "GLB (*.glb)"))
    asked.clear()
    assert w._save_name("Export shape", "shape.glb", "GLB (*.glb)") == tmp_path / "fresh.glb" and not asked
    try:
        w.screenshot(tmp_path / "x.jpg")
    except GrassError as e:
        assert "written as PNG" in str(e)
    else:
        raise AssertionError("a .jpg screenshot should be refused")
    assert not (tmp_path / "x.jpg").exists()
