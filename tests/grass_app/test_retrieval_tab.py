"""The Retrieval tab on a small native data set (6 shapes per category of the default set)."""
import numpy as np
import pytest
from PySide6 import QtCore, QtGui

from core.hierarchy import NodeType


@pytest.fixture(scope="module")
def small_dataset(tmp_path_factory):
    from core.assets import DEFAULT_DATASET
    from core.dataset import DataSet
    from core.formats import load_dataset, save_dataset

    ds = load_dataset(DEFAULT_DATASET, max_hierarchies=1)
    keep, seen = [], {}
    for s in ds:
        if seen.get(s.category, 0) < 6:
            seen[s.category] = seen.get(s.category, 0) + 1
            keep.append(s)
    path = tmp_path_factory.mktemp("small") / "small.npz"
    save_dataset(DataSet(shapes=keep, name="small", metadata=ds.metadata), path)
    return path


def test_pr_curves_query_and_partial_matching(window, qtbot, small_dataset, tmp_path):
    w = window
    tab = w.retrieval
    tab.cache_dir = str(tmp_path / "cache")
    with qtbot.waitSignal(w.dataset_loaded, timeout=60_000):
        w.open_path(small_dataset)
    w.tabs.setCurrentWidget(tab)
    assert tab.compute_btn.isEnabled()
    with qtbot.waitSignal(tab.computed, timeout=240_000):
        tab.compute_btn.click()
    # the PR plot: per category (a chooser), one curve per descriptor
    assert tab.category.count() == 5
    for c in range(5):
        tab.category.setCurrentIndex(c)
        (ax,) = tab.canvas.figure.axes
        cat = tab.category.currentText()
        assert len(ax.lines) == 3 and cat in ax.get_title()
        for line, (key, r) in zip(ax.lines, tab.results.items()):  # each descriptor's own curve
            x, y = line.get_data()
            pc = r.per_category[cat]
            assert np.array_equal(x, pc.recall) and np.array_equal(y, pc.precision)
            assert f"AP {pc.average_precision:.2f}" in line.get_label()
            assert np.all((0 <= y) & (y <= 1)) and x[0] == 0 and x[-1] == 1
        assert [line.get_label().split(":")[0] for line in ax.lines] == ["mean of node codes", "root code",
                                                                          "D2 (no structure)"]
    assert "accuracy" in tab.status.text()
    # a query: the shape on screen gets its ranked neighbours of the same category
    chair = next(i for i, s in enumerate(w.session.dataset) if s.category == "chair")
    with qtbot.waitSignal(tab.queried, timeout=10_000):
        w.browser.select_index(chair + 1)
    nb = tab.neighbours
    assert len(nb.indices) == 5 == tab.neighbour_list.count()  # the other chairs
    assert chair + 1 not in nb.indices.tolist()
    assert np.all(np.diff(nb.distances) >= 0)
    assert all(w.session.dataset[int(i)].category == "chair" for i in nb.indices)
    ds = w.session.dataset
    blank = QtGui.QColor(245, 245, 245).rgb()
    for k in range(tab.neighbour_list.count()):  # each item shows its own shape, distance and thumbnail
        it = tab.neighbour_list.item(k)
        assert it.text() == f"{ds[int(nb.indices[k])].name}\n{nb.distances[k]:.3f}"
        assert it.data(QtCore.Qt.ItemDataRole.UserRole) == int(nb.indices[k])
        img = it.icon().pixmap(88, 88).toImage()
        assert any(img.pixel(x, y) != blank for x in range(0, 88, 4) for y in range(0, 88, 4))
    # partial matching: select a SYM subtree, find similar ones, see them highlighted
    v = w.session.current.view
    sym = next(k for k, n in v.nodes.items() if n.type is NodeType.SYM)
    assert not tab.find_btn.isEnabled() or w.session.selected_node is not None
    w.hierarchy.select_key(sym)
    assert tab.find_btn.isEnabled()
    with qtbot.waitSignal(tab.matched, timeout=10_000):
        tab.find_btn.click()
    assert tab.match_list.count() == len(tab.matches) > 0
    assert all(m.shape_index != chair + 1 for m in tab.matches)
    assert all(m.distance <= n.distance for m, n in zip(tab.matches, tab.matches[1:]))
    from core.studio import shape_structure
    from grass_app.retrieval_tab import THUMB
    from grass_app.thumbs import paint_structure

    def pixels(img):
        img = img.convertToFormat(QtGui.QImage.Format.Format_RGB888)
        rows = np.frombuffer(bytes(img.constBits()), np.uint8).reshape(img.height(), img.bytesPerLine())
        return rows[:, :3 * img.width()].reshape(img.height(), img.width(), 3).astype(int)  # R, G, B

    for k, (m, hl) in enumerate(zip(tab.matches, tab.match_highlight)):
        assert 0 < hl.sum() < len(hl)  # the matching subtree is highlighted, not the whole shape
        assert hl.sum() == len(m.parts)
        st = shape_structure(ds[m.shape_index], index=m.shape_index)
        assert sorted(set(st.view.box_part[hl].tolist())) == sorted(m.parts)  # the match's own parts
        assert tab.match_list.item(k).text() == f"{ds[m.shape_index].name}\n{m.distance:.3f}"
        # drawn as its part meshes, the match's parts outlined in red and the others faded
        shown = pixels(tab.match_list.item(k).icon().pixmap(THUMB, THUMB).toImage())
        assert st.has_geometry
        assert np.abs(shown - pixels(paint_structure(st, THUMB, parts=m.parts))).max() <= 8  # (16-bit X screen)
        assert np.abs(shown - pixels(paint_structure(st, THUMB))).max() > 60
        # the same picture without the outline: where they differ is the red band, and there is one
        from core.render import PALETTE
        from core.thumbnail import rasterize_meshes

        mark = np.isin(np.arange(len(st.meshes)), list(m.parts))
        cols = PALETTE[np.arange(len(st.meshes)) % len(PALETTE)]
        bare = rasterize_meshes(st.meshes, np.where(mark[:, None], cols, 0.25 * cols + 0.75), size=THUMB).astype(int)
        band = np.abs(shown - bare).max(-1) > 8
        reddish = shown[band][:, 0] > shown[band][:, 1:].max(-1) + 60  # (edge pixels are blended by the supersampling)
        assert reddish.sum() >= 4 and reddish.mean() >= 0.5
    # double-click opens the match; the matches stay, to open the next
    item = tab.match_list.item(0)
    first = tab.matches[0].shape_index
    tab._open_item(item)
    assert w.session.current.index == first and tab.matches and tab.match_list.count() == len(tab.matches)
    # another shape, not among the matches: its neighbours replace the old ones and the matches go
    other = next(i for i, s in enumerate(w.session.dataset) if s.category != "chair")
    with qtbot.waitSignal(tab.queried, timeout=10_000):
        w.browser.select_index(other)
    assert tab.matches == [] and tab.match_list.count() == 0 and tab.match_label.text() == ""
    assert all(w.session.dataset[int(i)].category != "chair" for i in tab.neighbours.indices)


def test_a_stale_task_does_not_cancel_the_next_one_and_parts_match_parts(window, qtbot, small_dataset, tmp_path):
    from core.evaluation.descriptors import clear_memory_cache

    w = window
    tab = w.retrieval
    tab.cache_dir = str(tmp_path / "cache")
    clear_memory_cache()  # so that indexing takes a while and the first run is cancelled mid-way
    with qtbot.waitSignal(w.dataset_loaded, timeout=60_000):
        w.open_path(small_dataset)
    w.tabs.setCurrentWidget(tab)
    tab.compute()
    first = tab._task
    tab._reset()  # as a change of model or data set does: the first run is cancelled …
    assert first._cancel.is_set() and tab._task is None
    with qtbot.waitSignal(tab.computed, timeout=240_000):
        tab.compute()  # … and its late "cancelled" must not reset this one
    assert tab.codes is not None and tab.results is not None and tab._task is None
    # a re-index the user cancels (the progress bar's Cancel) leaves the index that was shown
    codes, canvas = tab.codes, tab.canvas
    tab.compute()
    with qtbot.waitSignal(tab._task.signals.cancelled, timeout=60_000):
        assert w.runner.cancel_current() is tab._task
    assert tab.codes is codes and tab.results is not None and tab.canvas is canvas and tab._task is None
    assert tab.compute_btn.isEnabled() and "cancelled" in tab.status.text()
    assert "earlier index" in tab.status.text() and "accuracy" in tab.status.text()
    # a single part selected: matched with single parts of other shapes
    chair = next(i for i, s in enumerate(w.session.dataset) if s.category == "chair")
    with qtbot.waitSignal(tab.queried, timeout=10_000):
        w.browser.select_index(chair + 1)
    v = w.session.current.view
    leaf = next(k for k, n in v.nodes.items() if n.type is NodeType.BOX)
    w.hierarchy.select_key(leaf)
    with qtbot.waitSignal(tab.matched, timeout=10_000):
        tab.find_btn.click()
    assert tab.matches and all(int(tab.codes.node_types[m.row]) == 0 for m in tab.matches)
    assert all(len(m.parts) == 1 for m in tab.matches) and "parts like" in tab.match_label.text()
    # the whole shape selected: no subtree search, a pointer to the ranked shapes instead
    w.hierarchy.select_key(v.root)
    with qtbot.waitSignal(tab.matched, timeout=10_000):
        tab.find_btn.click()
    assert tab.matches == [] and tab.match_list.count() == 0 and "whole shape" in tab.match_label.text()


def test_a_data_set_without_subclasses_gets_a_dialog_before_any_work(window, qtbot, small_dataset, tmp_path):
    from core.formats import load_dataset, save_dataset

    ds = load_dataset(small_dataset)
    for s in ds.shapes:
        s.subclass = None
    save_dataset(ds, tmp_path / "nosub.npz")
    w = window
    with qtbot.waitSignal(w.dataset_loaded, timeout=60_000):
        w.open_path(tmp_path / "nosub.npz")
    w.tabs.setCurrentWidget(w.retrieval)
    with qtbot.waitSignal(w.error_shown, timeout=5_000) as err:
        w.retrieval.compute_btn.click()
    assert "sub-class" in err.args[0] and w.retrieval._task is None  # no indexing started


def test_a_prior_that_cannot_be_used_is_left_out_and_the_tab_says_so(window, qtbot, small_dataset, tmp_path):
    import shutil

    from core.assets import DEFAULT_MODEL

    w = window
    model = tmp_path / "m.pt"
    shutil.copy(DEFAULT_MODEL, model)
    (tmp_path / "m.prior.npz").write_bytes(b"not a prior")  # beside the checkpoint, but broken
    with qtbot.waitSignal(w.model_loaded, timeout=60_000):
        w.load_model(model)
    tab = w.retrieval
    tab.cache_dir = str(tmp_path / "cache")
    with qtbot.waitSignal(w.dataset_loaded, timeout=60_000):
        w.open_path(small_dataset)
    w.tabs.setCurrentWidget(tab)
    with qtbot.waitSignal(tab.computed, timeout=240_000):
        tab.compute_btn.click()
    assert tab.results is not None and len(tab.codes) == 30
    assert "without the node prior" in tab.status.text() and "grass train prior" in tab.status.text()
    assert w.error_dialog is None or not w.error_dialog.isVisible()
