"""How long the app's GUI thread stops answering during typical use (a real window; under Xvfb
when there is no display).

A 10 ms timer on the GUI thread records the gap between its firings while a script does what a
user does — open the default data set, step through shapes, set A and B, drag the slider, play,
sample, pick samples, select hierarchy nodes, import a box layout, take screenshots, index a few
shapes in the Retrieval tab, query and find similar subtrees, then open, show and select nodes of
two shapes of 1024 boxes (the most a structure may expand to). For each action it prints the
longest gap (a frame is 16 ms; the rule is that no work longer than one runs on this thread) and
how many gaps passed 50 and 200 ms. Part of every gap is rendering under the machine's OpenGL
(software GL under Xvfb), which has to run on this thread.

    python benchmarks/gui_stalls.py [--per-category 6] [--stacks]

``--stacks``: a thread samples the GUI thread's Python stack while a gap is open past 50 ms and
prints, per action, where it most often was (the project's own frames; none: Qt, GL or the GIL).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--per-category", type=int, default=6, help="shapes per category the Retrieval tab indexes")
    ap.add_argument("--stacks", action="store_true", help="say where the GUI thread was during the long gaps")
    args = ap.parse_args()
    if args.per_category < 1:
        raise SystemExit("--per-category must be at least 1")
    display = None
    if not os.environ.get("DISPLAY"):
        from pyvirtualdisplay import Display

        display = Display(visible=False, size=(1600, 1000), color_depth=24)
        display.start()
    try:
        run(args.per_category, args.stacks)
    finally:
        from PySide6 import QtWidgets

        app = QtWidgets.QApplication.instance()
        if app is not None:
            app.shutdown()  # (before its X server goes, not at exit: that reads as a broken connection)
        if display is not None:
            display.stop()


def run(per_category: int, stacks: bool = False) -> None:
    from PySide6 import QtCore, QtWidgets
    from PySide6.QtTest import QTest

    tmp = Path(tempfile.mkdtemp(prefix="grass-stalls-"))
    QtCore.QStandardPaths.setTestModeEnabled(True)  # settings and caches of this run only
    QtCore.QSettings.setPath(QtCore.QSettings.Format.IniFormat, QtCore.QSettings.Scope.UserScope, str(tmp))
    app = QtWidgets.QApplication.instance() or QtWidgets.QApplication(sys.argv[:1])

    from core.assets import DEFAULT_DATASET
    from core.hierarchy import NodeType
    from grass_app.main import MainWindow

    gaps: dict[str, list[float]] = {}
    state = {"label": "start", "last": time.perf_counter()}

    def beat():
        now = time.perf_counter()
        gaps.setdefault(state["label"], []).append(1e3 * (now - state["last"]))
        state["last"] = now

    where: dict[str, Counter] = {}
    gui = threading.get_ident()

    def sample():  # (a thread: it runs while the GUI thread is busy)
        while state.get("label") != "done":
            time.sleep(0.005)
            if time.perf_counter() - state["last"] > 0.05:
                frame = sys._current_frames().get(gui)
                chain = []
                while frame is not None and len(chain) < 3:
                    f = frame.f_code.co_filename
                    if f.startswith(str(ROOT)) and "/.venv/" not in f and not f.endswith("gui_stalls.py"):
                        chain.append(f"{Path(f).relative_to(ROOT)}:{frame.f_lineno} {frame.f_code.co_name}")
                    frame = frame.f_back
                where.setdefault(state["label"], Counter())[" ← ".join(chain) or "(Qt, GL or the GIL)"] += 1

    if stacks:
        threading.Thread(target=sample, daemon=True).start()
    timer = QtCore.QTimer()
    timer.setTimerType(QtCore.Qt.TimerType.PreciseTimer)
    timer.setInterval(10)
    timer.timeout.connect(beat)

    def until(cond, timeout=120.0):
        t = time.perf_counter()
        while not cond():
            if time.perf_counter() - t > timeout:
                err = win.error_dialog.text() if win.error_dialog is not None else "no error shown"
                raise RuntimeError(f"gave up waiting after {timeout:.0f} s ({state['label']}; {err})")
            QTest.qWait(10)

    def action(label, fn, settle_ms=300, cond=None):
        """Run ``fn`` as the user's action ``label``, then let the event loop run until ``cond``
        holds and the workers it started are done, and ``settle_ms`` more."""
        QTest.qWait(50)
        state["label"], state["last"] = label, time.perf_counter()
        fn()
        if cond is not None:
            until(cond)
        until(lambda: not win.runner.busy())
        QTest.qWait(settle_ms)
        state["label"] = "between"

    win = MainWindow()
    win.retrieval.cache_dir = str(tmp / "retrieval")  # indexed afresh, not read from an earlier run
    timer.start()
    action("start: window and model", lambda: win.show(), cond=lambda: win.session.studio is not None)
    action("open the default data set", lambda: win.open_path(DEFAULT_DATASET), cond=lambda: win.session.current)
    until(lambda: win.browser.thumbnails_done() == len(win.session.dataset))
    ds = win.session.dataset

    def step(indices, gap_ms):
        for i in indices:
            win.browser.select_index(i)
            QTest.qWait(gap_ms)

    action("browser: 12 neighbours, 150 ms apart", lambda: step(range(1, 13), 150))
    action("browser: 6 far shapes, 150 ms apart", lambda: step((180, 420, 610, 770, 905, 990), 150))
    a = next(i for i, s in enumerate(ds) if s.category == "chair" and len(s.parts) == 12)
    b = next(i for i, s in enumerate(ds) if s.category == "chair" and s.subclass != ds[a].subclass)

    def ends():  # (the buttons, as a user sets them: the code is computed in a worker)
        for do in (lambda: win.browser.select_index(a), win.interp.set_a_btn.click,
                   lambda: win.browser.select_index(b), win.interp.set_b_btn.click):
            do()
            QTest.qWait(150)

    action("interpolation: show A, set A, show B, set B, 150 ms apart", ends,
           cond=lambda: win.session.can_interpolate())

    def drag():
        for v in range(0, 1001, 20):
            win.interp.slider.setValue(v)
            QTest.qWait(20)

    action("interpolation: drag the slider, 51 values 20 ms apart", drag)
    action("interpolation: play for 3 s", lambda: (win.interp.play(True), QTest.qWait(3000), win.interp.play(False)))
    action("sampling: sample 16", lambda: win.sampling.sample(), cond=lambda: len(win.session.samples) == 16)

    def pick():
        for row in range(5):
            win.sampling.gallery.setCurrentRow(row)
            QTest.qWait(150)

    action("sampling: pick 5 samples, 150 ms apart", pick)
    win.browser.select_index(a)
    QTest.qWait(200)

    def nodes():
        keys = [k for k, n in win.session.current.view.nodes.items() if n.type is not NodeType.BOX][:8]
        for k in keys:
            win.hierarchy.select_key(k)
            QTest.qWait(100)

    action("hierarchy: select 8 nodes, 100 ms apart", nodes)
    layout = tmp / "layout.json"
    layout.write_text(json.dumps({"boxes": [[x, 0.5, 0, 0.1, 1.0, 0.1, 1, 0, 0, 0, 1, 0] for x in (-0.5, 0.5)]
                                  + [[0, 1.05, 0, 1.2, 0.1, 0.6, 1, 0, 0, 0, 1, 0]]}))
    done = []
    win.imported.connect(done.append)
    action("import a 3-box JSON layout", lambda: win.open_any(layout), cond=lambda: done)
    shots = []
    action("screenshots of both views", lambda: [win.screenshot(tmp / f"{w}.png", w, on_done=shots.append)
                                                  for w in ("shape", "hierarchy", "both")], cond=lambda: len(shots) == 3)
    tab = win.retrieval
    win.tabs.setCurrentWidget(tab)
    tab.per_category.setValue(per_category)
    indexed = []
    tab.computed.connect(lambda: indexed.append(1))
    action(f"retrieval: index {per_category} shapes per category", tab.compute, cond=lambda: indexed)
    first = int(tab.codes.indices[1])
    queried = []
    tab.queried.connect(lambda: queried.append(1))
    action("retrieval: query a shape (10 thumbnails)", lambda: win.browser.select_index(first), cond=lambda: queried)
    sym = next((k for k, n in win.session.current.view.nodes.items() if n.type is NodeType.SYM), None)
    if sym is not None:
        matched = []
        tab.matched.connect(lambda: matched.append(1))
        win.hierarchy.select_key(sym)
        action("retrieval: find similar subtrees", tab.find_similar, cond=lambda: matched)
    big = tmp / "big.npz"
    save_big_dataset(big)
    action("open a data set of two 1024-box shapes", lambda: win.open_path(big),
           cond=lambda: win.session.current is not None and len(win.session.current.view) == 1024)
    action("browser: the other 1024-box shape", lambda: win.browser.select_index(1),
           cond=lambda: win.session.current is not None and win.session.current.name == "chain")

    def big_nodes():
        keys = [k for k, n in win.session.current.view.nodes.items() if n.type is not NodeType.BOX][::97][:6]
        for k in keys:
            win.hierarchy.select_key(k)
            QTest.qWait(100)

    action("hierarchy: select 6 nodes of the 1024-box shape, 100 ms apart", big_nodes)
    timer.stop()
    state["label"] = "done"
    win.close()
    import shutil

    shutil.rmtree(tmp, ignore_errors=True)  # its settings, caches, layout and screenshots

    print(f"GUI-thread gaps between 10 ms heartbeats (platform {app.platformName()}):")
    print(f"{'action':<58}{'longest':>9}{'> 50 ms':>9}{'> 200 ms':>10}")
    for label, g in gaps.items():
        if label in ("start", "between"):
            continue
        print(f"{label:<58}{max(g):>7.0f} ms{sum(x > 50 for x in g):>9}{sum(x > 200 for x in g):>10}")
        for chain, n in where.get(label, Counter()).most_common(3):
            print(f"    {5 * n:>5} ms in  {chain}")


def save_big_dataset(path: Path) -> None:
    """Two shapes of 1024 boxes each (the most a structure may expand to): "rows", 32 boxes in
    adjacency each repeated 32 times by a translation, and "chain", 1024 distinct boxes merged in
    pairs."""
    import numpy as np

    from core.box import OrientedBox
    from core.dataset import DataSet, Shape
    from core.formats import save_dataset
    from core.hierarchy import AdjNode, BoxNode, Hierarchy, SymNode
    from core.symmetry import Symmetry

    def box(x, y, z, s=0.012):
        return BoxNode(OrientedBox.axis_aligned([x, y, z], [s, s, s]))

    def pairs(nodes):
        while len(nodes) > 1:
            nodes = [AdjNode(nodes[i], nodes[i + 1]) if i + 1 < len(nodes) else nodes[i]
                     for i in range(0, len(nodes), 2)]
        return nodes[0]

    rows = [SymNode(box(-0.5, -0.5 + j / 32, 0.0), Symmetry.translation(np.array([1 / 32, 0.0, 0.0]), 32))
            for j in range(32)]
    chain = [box(-0.5 + (i % 32) / 32, -0.5 + (i // 32) / 32, 0.02 * np.sin(i)) for i in range(1024)]
    save_dataset(DataSet([Shape(name="rows", hierarchies=[Hierarchy(pairs(rows))]),
                          Shape(name="chain", hierarchies=[Hierarchy(pairs(chain))])], name="big"), path)


if __name__ == "__main__":
    main()
