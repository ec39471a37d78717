"""The Retrieval tab on a small native data set (6 shapes per category of the default set)."""
import numpy as np
import pytest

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
        assert len(ax.lines) == 3 and tab.category.currentText() in ax.get_title()
        for line in ax.lines:
            x, y = line.get_data()
            assert np.all((0 <= y) & (y <= 1)) and x[0] == 0 and x[-1] == 1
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
    for m, hl in zip(tab.matches, tab.match_highlight):
        assert 0 < hl.sum() < len(hl)  # the matching subtree is highlighted, not the whole shape
        assert hl.sum() == len(m.parts)
    # double-click opens the match
    item = tab.match_list.item(0)
    tab._open_item(item)
    assert w.session.current.index == tab.matches[0].shape_index
