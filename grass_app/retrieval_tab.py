"""The Retrieval tab: precision–recall curves, a query shape's ranked neighbours, and partial
structure matching ("Find similar" for the subtree selected in the hierarchy panel).

The heavy step — inferring and encoding every shape of the data set — runs in a worker through
:func:`core.evaluation.retrieval.retrieval_results` — the §7 greedy, symmetry-preserving search
with the node prior beside the checkpoint, when it has one — cached per model, prior and data set (in memory and on
disk), so a second visit is instant.
"""
from __future__ import annotations

import os

import numpy as np
from PySide6 import QtCore, QtGui, QtWidgets

from .session import Session
from .thumbs import paint_structure
from .workers import TaskRunner

THUMB = 88


def _canvas(fig):
    os.environ.setdefault("QT_API", "pyside6")
    from matplotlib.backends.backend_qtagg import FigureCanvasQTAgg

    return FigureCanvasQTAgg(fig)


class RetrievalTab(QtWidgets.QWidget):
    computed = QtCore.Signal()
    queried = QtCore.Signal()
    matched = QtCore.Signal()

    def __init__(self, session: Session, runner: TaskRunner, cache_dir: str | None = None, parent=None):
        super().__init__(parent)
        self.session = session
        self.runner = runner
        self.cache_dir = cache_dir
        self.codes = None
        self.results = None
        self.neighbours = None
        self.matches: list = []
        self._shown_pos: int | None = None  # the indexed shape the neighbours and matches are for
        self.match_highlight: list[np.ndarray] = []
        self._task = None
        self._generation = 0  # bumped by every reset and start: callbacks of older tasks are ignored
        self._stale_query = False  # the shape changed while the tab was hidden
        self._indexed_text = ""  # the status line of the index shown
        self._gallery_gen: dict[int, int] = {}  # per gallery: bumped by every fill, older paint results are dropped
        self._gallery_tasks: dict = {}

        outer = QtWidgets.QHBoxLayout(self)
        left = QtWidgets.QVBoxLayout()
        row = QtWidgets.QHBoxLayout()
        self.per_category = QtWidgets.QSpinBox()
        self.per_category.setRange(0, 100000)
        self.per_category.setValue(0)
        self.per_category.setSpecialValueText("all shapes")
        self.per_category.setSuffix(" per category")
        self.per_category.setToolTip("index all shapes, or the first N of each category (faster)")
        self.compute_btn = QtWidgets.QPushButton("Index the data set")
        self.compute_btn.setEnabled(False)
        self.status = QtWidgets.QLabel("Index the data set to compare shapes by their codes.")
        self.status.setWordWrap(True)
        row.addWidget(self.per_category)
        row.addWidget(self.compute_btn)
        left.addLayout(row)
        left.addWidget(self.status)
        crow = QtWidgets.QHBoxLayout()
        crow.addWidget(QtWidgets.QLabel("Precision–recall of"))
        self.category = QtWidgets.QComboBox()
        self.category.setEnabled(False)
        crow.addWidget(self.category, 1)
        left.addLayout(crow)
        self.plot_holder = QtWidgets.QVBoxLayout()
        left.addLayout(self.plot_holder, 1)
        self.canvas = None
        outer.addLayout(left, 3)

        right = QtWidgets.QVBoxLayout()
        qrow = QtWidgets.QHBoxLayout()
        self.query_label = QtWidgets.QLabel("Query: the shape on screen")
        self.descriptor = QtWidgets.QComboBox()
        self.descriptor.addItems(["mean", "root"])
        self.descriptor.setToolTip("mean: the average of all node codes (the paper); root: the root code alone")
        qrow.addWidget(self.query_label, 1)
        qrow.addWidget(self.descriptor)
        right.addLayout(qrow)
        self.neighbour_list = self._gallery()
        right.addWidget(self.neighbour_list)
        prow = QtWidgets.QHBoxLayout()
        self.find_btn = QtWidgets.QPushButton("Find similar subtrees")
        self.find_btn.setToolTip("select a node in the hierarchy panel, then find subtrees like it in other shapes")
        self.find_btn.setEnabled(False)
        self.match_label = QtWidgets.QLabel("")
        prow.addWidget(self.find_btn)
        prow.addWidget(self.match_label, 1)
        right.addLayout(prow)
        self.match_list = self._gallery()
        right.addWidget(self.match_list)
        outer.addLayout(right, 4)

        self.compute_btn.clicked.connect(lambda: self._guarded(self.compute))
        self.category.currentTextChanged.connect(lambda _t: self._guarded(self.draw_curves))
        self.find_btn.clicked.connect(lambda: self._guarded(self.find_similar))
        self.descriptor.currentTextChanged.connect(lambda _t: self._guarded(self.query))
        self.neighbour_list.itemDoubleClicked.connect(lambda it: self._guarded(lambda: self._open_item(it)))
        self.match_list.itemDoubleClicked.connect(lambda it: self._guarded(lambda: self._open_item(it)))
        session.model_changed.connect(self._reset)
        session.dataset_changed.connect(self._reset)
        session.current_changed.connect(lambda _s: self._guarded(self.query))
        session.node_selected.connect(lambda _k: self._update_buttons())
        self.error = None  # set by the window

    def _guarded(self, fn) -> None:
        """Run a slot; an error becomes the window's dialog, never an exception inside Qt."""
        try:
            fn()
        except Exception as e:
            if self.error:
                self.error(str(e))

    @staticmethod
    def _thumb_image(ds, codes, index: int, parts=None, background=(255, 255, 255)):
        """(QImage, highlight mask over the expanded boxes or None) of shape ``index`` of ``ds`` as
        the galleries draw it — its part meshes where the data set can rebuild them (the default
        set's generator parameters: 7 ms to rebuild, 9 ms to rasterise), else its stored
        hierarchy's boxes, or for a shape stored as flat parts alone those of the hierarchy
        inferred when indexing (``codes``) — with ``parts`` highlighted. Safe in a worker (a numpy
        z-buffer or QPainter on a QImage, no GL), given the data set and codes of the request, not
        the tab's current ones."""
        from core.studio import shape_structure

        shape = ds[index]
        inferred = None if shape.hierarchy is not None else codes.hierarchies[codes.position(index)]
        st = shape_structure(shape, index=index, hierarchy=inferred)  # meshes where they can be rebuilt
        mask = None if parts is None else np.isin(st.view.box_part, list(parts))
        return paint_structure(st, THUMB, parts=parts, background=background), mask

    def _clear(self, gallery: QtWidgets.QListWidget) -> None:
        """Empty ``gallery``; thumbnails still being painted for it are dropped."""
        self._gallery_gen[id(gallery)] = self._gallery_gen.get(id(gallery), 0) + 1
        old = self._gallery_tasks.pop(id(gallery), None)
        if old is not None:
            old.cancel()
        gallery.clear()

    def _fill(self, gallery: QtWidgets.QListWidget, entries: list[dict], done) -> None:
        """Show ``entries`` (index, text, tooltip; optional parts to highlight, background) in
        ``gallery`` at once with blank icons, and paint their thumbnails in a worker; ``done(masks)``
        runs on this thread when all are drawn (a shape that cannot be drawn keeps its blank icon, its
        mask is None, and the error is shown). A newer fill of the same gallery drops this one's."""
        self._clear(gallery)
        gen = self._gallery_gen[id(gallery)]
        blank = QtGui.QPixmap(THUMB, THUMB)
        blank.fill(QtGui.QColor(245, 245, 245))
        for e in entries:
            it = QtWidgets.QListWidgetItem(QtGui.QIcon(blank), e["text"])
            it.setData(QtCore.Qt.ItemDataRole.UserRole, int(e["index"]))
            it.setToolTip(e["tooltip"])
            gallery.addItem(it)
        jobs = [(int(e["index"]), e.get("parts"), e.get("background", (255, 255, 255))) for e in entries]
        ds, codes = self.session.dataset, self.codes

        def work(ctx):
            out, failed = [], []
            for k, (index, parts, bg) in enumerate(jobs):
                ctx.check()
                try:
                    img, mask = self._thumb_image(ds, codes, index, parts, bg)
                except Exception as e:  # one shape that cannot be drawn keeps its blank icon; the rest go on
                    failed.append(f"{ds[index].name if 0 <= index < len(ds) else index}: {e}")
                    out.append(None)
                    continue
                ctx.partial((k, img))
                out.append(mask)
            return out, failed

        def current(fn):
            return lambda *a: fn(*a) if self._gallery_gen.get(id(gallery)) == gen else None

        def one(item):
            k, img = item
            if k < gallery.count():
                gallery.item(k).setIcon(QtGui.QIcon(QtGui.QPixmap.fromImage(img)))

        def finished(result):
            masks, failed = result
            self._gallery_tasks.pop(id(gallery), None)
            done(masks)
            if failed and self.error:
                self.error(f"{len(failed)} thumbnails could not be drawn ({failed[0]})")

        self._gallery_tasks[id(gallery)] = self.runner.start(
            work, "Drawing thumbnails", on_partial=current(one), on_done=current(finished), on_error=current(self._on_thumb_error),
            quiet=True)

    def _on_thumb_error(self, message: str) -> None:
        if self.error:
            self.error(message)

    def _gallery(self) -> QtWidgets.QListWidget:
        g = QtWidgets.QListWidget()
        g.setViewMode(QtWidgets.QListView.ViewMode.IconMode)
        g.setIconSize(QtCore.QSize(THUMB, THUMB))
        g.setGridSize(QtCore.QSize(THUMB + 18, THUMB + 34))
        g.setMovement(QtWidgets.QListView.Movement.Static)
        g.setResizeMode(QtWidgets.QListView.ResizeMode.Adjust)
        g.setWordWrap(True)
        return g

    # --- indexing ----------------------------------------------------------------------------
    def _reset(self) -> None:
        if self._task is not None:
            self._task.cancel()
        self._task = None
        self._generation += 1
        self.codes = self.results = self.neighbours = None
        self.matches, self.match_highlight = [], []
        self._clear(self.neighbour_list)
        self._clear(self.match_list)
        self.match_label.setText("")
        self.query_label.setText("")
        self._shown_pos = None
        if self.canvas is not None:
            self.plot_holder.removeWidget(self.canvas)
            self.canvas.deleteLater()
            self.canvas = None
        self.category.blockSignals(True)
        self.category.clear()
        self.category.setEnabled(False)
        self.category.blockSignals(False)
        ok = self.session.studio is not None and self.session.dataset is not None and bool(self.session.dataset.source)
        self.compute_btn.setEnabled(ok)
        self.status.setText("Index the data set to compare shapes by their codes." if ok
                            else "Needs a model and a data set opened from a file.")
        self._update_buttons()

    def compute(self) -> None:
        from core.evaluation.descriptors import select_indices

        s = self.session
        if s.studio is None or s.dataset is None or not s.dataset.source:
            return
        ds, studio = s.dataset, s.studio
        n = self.per_category.value()
        indices = select_indices(ds, per_category=n) if n else None
        if not any(ds[i].category and ds[i].subclass for i in (range(len(ds)) if indices is None else indices)):
            if self.error:  # found before, not after, inferring every shape
                self.error("Retrieval compares shapes by sub-class within a category, and no shape of this data set "
                           "has both. Open a data set with categories and sub-classes (the default set has them).")
            return
        cache_dir = self.cache_dir

        def work(ctx):
            import matplotlib.backends.backend_agg  # noqa: F401  (imported here, not on the GUI thread
            import matplotlib.figure  # noqa: F401  when the curves are drawn: a few hundred ms the first time)

            from core.evaluation.retrieval import retrieval_results
            from core.model.prior import PriorError

            def progress(done, total, stage):
                ctx.check()
                ctx.progress(done, total, stage)

            def run(search=None):
                return retrieval_results(studio.path, ds.source, indices, cache_dir=cache_dir, model=studio.model,
                                         ds=ds, progress=progress, model_digest=studio.digest, search=search)

            try:
                return ds, studio, run(), None
            except PriorError:  # a prior file that is stale or broken: index without it, and say so
                from core.model.prior import prior_path

                note = (f"indexed without the node prior: {prior_path(studio.path).name} could not be used "
                        "(rebuild it with grass train prior)")
                return ds, studio, run({"prior": None}), note

        self.compute_btn.setEnabled(False)
        self.status.setText("Indexing…")
        self._generation += 1
        gen = self._generation

        def current(fn):  # a callback of a task that a reset or a newer start has replaced does nothing
            return lambda *a: fn(*a) if gen == self._generation else None

        self._task = self.runner.start(work, "Indexing the data set for retrieval", on_done=current(self._on_computed),
                                       on_error=current(self._on_error), on_cancel=current(self._on_cancelled))

    def _settle_failed(self, what: str) -> None:
        """A re-index that was cancelled or failed leaves the index that was there (the data set and the
        model are the same: replacing either resets the tab)."""
        self._task = None
        self.compute_btn.setEnabled(True)
        if self.codes is None:
            self.status.setText(f"{what}. Index the data set to compare shapes by their codes.")
        else:
            self.status.setText(f"{what}; still showing the earlier index. {self._indexed_text}")

    def _on_cancelled(self) -> None:
        self._settle_failed("Indexing cancelled")

    def _on_error(self, message: str) -> None:
        self._settle_failed("Indexing failed")
        if self.error:
            self.error(message)

    def _on_computed(self, result) -> None:
        ds, studio, (codes, results), note = result
        if ds is not self.session.dataset or studio is not self.session.studio:
            return  # indexed for a data set or model that has been replaced meanwhile
        self._task = None
        self.codes, self.results = codes, results
        cats = sorted({c for r in results.values() for c in r.per_category})
        self.category.blockSignals(True)
        self.category.clear()
        self.category.addItems(cats)
        cur = self.session.current
        if cur is not None and cur.category in cats:
            self.category.setCurrentText(cur.category)
        self.category.setEnabled(True)
        self.category.blockSignals(False)
        self.draw_curves()
        mean = results["mean"]
        parts = [f"{len(codes)} shapes indexed",
                 f"nearest-neighbour sub-class accuracy {mean.accuracy:.1%}",
                 f"mAP {mean.mean_average_precision:.3f}"]
        if note:
            parts.append(note)
        if codes.failed:
            names = ", ".join(self.session.dataset[i].name for i, _ in codes.failed[:3])
            parts.append(f"{len(codes.failed)} shapes could not be inferred ({names}"
                         f"{', …' if len(codes.failed) > 3 else ''}: {codes.failed[0][1]})")
        self._indexed_text = "; ".join(parts)
        self.status.setText(self._indexed_text)
        self.compute_btn.setEnabled(True)
        self.computed.emit()
        self.query()

    def draw_curves(self) -> None:
        """The PR curves of the chosen category, one per descriptor (embedded matplotlib)."""
        from matplotlib.figure import Figure

        if self.results is None:
            return
        cat = self.category.currentText()
        names = {"mean": "mean of node codes", "root": "root code", "d2": "D2 (no structure)"}
        if self.canvas is None:  # one figure and canvas for the tab: a category change redraws them
            fig = Figure(figsize=(4.2, 3.0), layout="constrained")  # (tight layout warns in a small pane)
            self.canvas = _canvas(fig)
            self.plot_holder.addWidget(self.canvas)
        fig = self.canvas.figure
        fig.clear()
        ax = fig.add_subplot(1, 1, 1)
        for key, r in self.results.items():
            pc = r.per_category.get(cat)
            if pc is not None:
                ax.plot(pc.recall, pc.precision, label=f"{names.get(key, key)}: AP {pc.average_precision:.2f}, "
                                                      f"NN {pc.accuracy:.0%}")
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1.02)
        ax.set_xlabel("recall")
        ax.set_ylabel("precision")
        ax.set_title(f"{cat}: sub-class retrieval", fontsize=10)
        ax.legend(fontsize=8, loc="lower left")
        self.canvas.draw_idle()  # drawn with the next paint, once however many changes came before it

    # --- whole-shape query -------------------------------------------------------------------
    def _query_pos(self) -> int | None:
        cur = self.session.current
        if self.codes is None or cur is None or cur.source != "dataset" or cur.index is None:
            return None
        hit = np.nonzero(self.codes.indices == cur.index)[0]
        return int(hit[0]) if len(hit) else None

    def _update_buttons(self) -> None:
        self.find_btn.setEnabled(self._query_pos() is not None and self.session.selected_node is not None)

    def showEvent(self, event) -> None:
        super().showEvent(event)
        if self._stale_query:
            self._guarded(self.query)

    def query(self) -> None:
        self._update_buttons()
        if not self.isVisible():  # drawn when the tab is shown: no thumbnails for a hidden tab
            self._stale_query = True
            return
        self._stale_query = False
        pos = self._query_pos()
        opened = self.codes is not None and pos is not None and any(
            m.shape_index == int(self.codes.indices[pos]) for m in self.matches)  # a match opened from the list
        if pos != self._shown_pos and not opened:  # the matches belong to the shape they were found for
            self.matches, self.match_highlight = [], []
            self._clear(self.match_list)
            self.match_label.setText("")
        self._shown_pos = pos
        if pos is None:
            self.neighbours = None
            self._clear(self.neighbour_list)
            self.query_label.setText("Query: pick an indexed data-set shape" if self.codes is not None else "")
            return
        from core.evaluation.retrieval import query_shape  # loaded with the codes: no import cost here

        nb = query_shape(self.codes, pos, k=10, descriptor=self.descriptor.currentText())
        self.neighbours = nb
        self.query_label.setText(f"Query: {self.codes.names[pos]} ({self.codes.subclasses[pos] or '—'})")
        ds = self.session.dataset
        self._fill(self.neighbour_list, [
            {"index": int(idx), "text": f"{ds[int(idx)].name}\n{dist:.3f}",
             "tooltip": f"{ds[int(idx)].subclass}: {'same' if same else 'other'} sub-class",
             "background": (255, 255, 255) if same else (255, 236, 236)}
            for idx, dist, same in zip(nb.indices, nb.distances, nb.same_subclass)], lambda _m: self.queried.emit())

    # --- partial matching --------------------------------------------------------------------
    def find_similar(self) -> None:
        from core.evaluation.partial import similar_to_selection

        pos = self._query_pos()
        key = self.session.selected_node
        if pos is None or key is None:
            return
        cur = self.session.current
        parts = cur.view.parts_of(key).tolist()
        if not parts:
            if self.error:
                self.error("the selected node covers no parts of the shape")
            return
        row, matches = similar_to_selection(self.codes, pos, parts, k=10)
        if row == self.codes.root_row(pos):
            self.matches, self.match_highlight = [], []
            self._clear(self.match_list)
            whole = frozenset(parts) == self.codes.node_parts[row]
            self.match_label.setText(("The selection is the whole shape" if whole else
                                      "The inferred hierarchy's node nearest the selection is the whole shape")
                                     + ": its nearest shapes are listed above. Select a smaller subtree to find "
                                       "similar ones.")
            self.matched.emit()
            return
        leaf = int(self.codes.node_types[row]) == 0  # one part: matched with similar parts
        self.matches = matches
        self.match_highlight = []
        ds = self.session.dataset

        def drawn(masks):
            self.match_highlight = masks
            self.matched.emit()

        self._fill(self.match_list, [
            {"index": int(m.shape_index), "text": f"{ds[m.shape_index].name}\n{m.distance:.3f}",
             "tooltip": ", ".join(sorted(m.labels)) or "no labels", "parts": sorted(m.parts)} for m in matches], drawn)
        labels = sorted(self.codes.row_labels(row))
        text = (f"{len(matches)} {'parts' if leaf else 'subtrees'} like {{{', '.join(labels)}}}" if labels
                else f"{len(matches)} similar {'parts' if leaf else 'subtrees'}")
        used = self.codes.node_parts[row]
        if used != frozenset(parts):  # the inferred hierarchy groups the shape differently
            text += (f" (query: the inferred subtree nearest the selection, {len(used)} parts against "
                     f"{len(parts)} selected)")
        self.match_label.setText(text)  # (matched is emitted when the thumbnails are drawn)

    def _open_item(self, item) -> None:
        self.session.show_index(int(item.data(QtCore.Qt.ItemDataRole.UserRole)))
