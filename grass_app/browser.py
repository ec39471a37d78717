"""The data-set browser: a thumbnail grid filtered by category and sub-class, with search.

Thumbnails are painted in a worker (see :mod:`grass_app.thumbs`) and arrive in batches; until
then an item shows its name only. Imported shapes join the grid under the category "imported".
"""
from __future__ import annotations

from PySide6 import QtCore, QtGui, QtWidgets

from core.errors import GrassError

from core.studio import shape_structure

from .session import Session
from .thumbs import paint_boxes, structure_colors
from .workers import TaskRunner

ROLE_KEY = QtCore.Qt.ItemDataRole.UserRole + 1  # ("dataset", index) or ("imported", i)
THUMB = 96
ALL = "All"


def key_of(item: QtWidgets.QListWidgetItem) -> tuple[str, int]:
    kind, i = str(item.data(ROLE_KEY)).split(":")
    return kind, int(i)


class Browser(QtWidgets.QWidget):
    def __init__(self, session: Session, runner: TaskRunner, parent=None):
        super().__init__(parent)
        self.session = session
        self.runner = runner
        self._thumb_task = None
        self._prefetch_task = None
        layout = QtWidgets.QVBoxLayout(self)
        layout.setContentsMargins(2, 2, 2, 2)
        row = QtWidgets.QHBoxLayout()
        self.category = QtWidgets.QComboBox()
        self.subclass = QtWidgets.QComboBox()
        row.addWidget(self.category)
        row.addWidget(self.subclass)
        layout.addLayout(row)
        self.search = QtWidgets.QLineEdit()
        self.search.setPlaceholderText("search by index or name")
        self.search.setClearButtonEnabled(True)
        layout.addWidget(self.search)
        self.grid = QtWidgets.QListWidget()
        self.grid.setViewMode(QtWidgets.QListView.ViewMode.IconMode)
        self.grid.setIconSize(QtCore.QSize(THUMB, THUMB))
        self.grid.setGridSize(QtCore.QSize(THUMB + 16, THUMB + 30))
        self.grid.setResizeMode(QtWidgets.QListView.ResizeMode.Adjust)
        self.grid.setMovement(QtWidgets.QListView.Movement.Static)
        self.grid.setUniformItemSizes(True)
        self.grid.setWordWrap(True)
        layout.addWidget(self.grid)
        self.count_label = QtWidgets.QLabel()
        layout.addWidget(self.count_label)

        self.category.currentTextChanged.connect(self._on_category)
        self.subclass.currentTextChanged.connect(lambda _t: self.apply_filter())
        self.search.textChanged.connect(lambda _t: self.apply_filter())
        self.grid.currentItemChanged.connect(self._on_item)
        self.grid.itemClicked.connect(lambda it: self._on_item(it, None))  # re-show after a decode
        session.current_changed.connect(self._follow)
        session.dataset_changed.connect(self.rebuild)
        session.imported_changed.connect(self._on_imported)

    # --- content -----------------------------------------------------------------------------
    def rebuild(self) -> None:
        if self._thumb_task is not None:
            self._thumb_task.cancel()
        self.grid.blockSignals(True)
        self.grid.clear()
        ds = self.session.dataset
        self.items: list[QtWidgets.QListWidgetItem] = []
        # every item starts with a blank icon of the final size: the grid's uniform item size is
        # measured once, and a text-only first item would clip the thumbnails that arrive later
        blank = QtGui.QPixmap(THUMB, THUMB)
        blank.fill(QtGui.QColor(245, 245, 245))
        self._blank = QtGui.QIcon(blank)
        for i, s in enumerate(ds or []):
            it = QtWidgets.QListWidgetItem(f"{i}  {s.name}" + ("" if s.hierarchy is not None else "\n(no hierarchy)"))
            it.setData(ROLE_KEY, f"dataset:{i}")
            it.setIcon(self._blank)
            it.setToolTip(f"{s.name}\n{s.category or ''} {s.subclass or ''}".strip())
            self.grid.addItem(it)
            self.items.append(it)
        for j, s in enumerate(self.session.imported):
            self._add_imported_item(j, s)
        self.grid.blockSignals(False)
        self._fill_filters()
        self.apply_filter()
        if ds is not None and len(ds):
            self._start_thumbnails()

    def _add_imported_item(self, j: int, s) -> None:
        it = QtWidgets.QListWidgetItem(f"imported  {s.name}")
        it.setData(ROLE_KEY, f"imported:{j}")
        it.setIcon(QtGui.QIcon(QtGui.QPixmap.fromImage(paint_boxes(s.view.boxes, structure_colors(s), THUMB))))
        self.grid.addItem(it)
        return it

    def _on_imported(self) -> None:
        j = len(self.session.imported) - 1
        it = self._add_imported_item(j, self.session.imported[j])
        self._fill_filters()
        if self.category.currentText() not in (ALL, "imported"):
            self.category.setCurrentText(ALL)  # show the new shape whatever the filter was
        self.search.clear()
        self.apply_filter()
        self.grid.blockSignals(True)
        self.grid.setCurrentItem(it)
        self.grid.blockSignals(False)

    def _start_thumbnails(self) -> None:
        ds = self.session.dataset

        def work(ctx):
            batch = []
            for i, shape in enumerate(ds):
                ctx.check()
                if shape.hierarchy is None:
                    continue
                try:
                    s = shape_structure(shape, meshes=False)
                    img = paint_boxes(s.view.boxes, structure_colors(s), THUMB)
                except GrassError:  # one shape that cannot be drawn keeps its blank icon, not the rest
                    continue
                batch.append((i, img))
                if len(batch) == 50:
                    ctx.partial((ds, batch))
                    ctx.progress(i + 1, len(ds), "")
                    batch = []
            if batch:
                ctx.partial((ds, batch))
            return len(ds)

        self._thumb_task = self.runner.start(work, "Drawing thumbnails", on_partial=self._on_thumbs, priority=-1)

    def _on_thumbs(self, payload) -> None:
        ds, batch = payload
        if ds is not self.session.dataset:
            return
        for i, img in batch:
            self.items[i].setIcon(QtGui.QIcon(QtGui.QPixmap.fromImage(img)))

    def thumbnails_done(self) -> int:
        return sum(1 for it in getattr(self, "items", []) if it.icon().cacheKey() != self._blank.cacheKey())

    # --- filters -----------------------------------------------------------------------------
    def _fill_filters(self) -> None:
        cats = sorted({s.category or "" for s in self.session.dataset or []} - {""})
        if self.session.imported:
            cats.append("imported")
        _refill(self.category, cats, self.category.currentText())
        self._on_category(self.category.currentText(), apply=False)

    def _on_category(self, cat: str, apply: bool = True) -> None:
        subs = sorted({s.subclass or "" for s in self.session.dataset or []
                       if cat == ALL or (s.category or "") == cat} - {""}) if cat != "imported" else []
        keep = self.subclass.currentText() if not apply else ALL  # a new category starts at All
        _refill(self.subclass, subs, keep)
        self.subclass.setEnabled(bool(subs))
        if apply:
            self.apply_filter()

    def apply_filter(self) -> None:
        cat, sub = self.category.currentText(), self.subclass.currentText()
        text = self.search.text().strip().lower()
        ds = self.session.dataset
        shown = 0
        for row in range(self.grid.count()):
            it = self.grid.item(row)
            kind, i = key_of(it)
            if kind == "dataset":
                s = ds[i]
                ok = (cat in (ALL, "") or s.category == cat) and (sub in (ALL, "") or s.subclass == sub)
                if text:
                    ok = ok and (text == str(i) or text in s.name.lower())
            else:
                s = self.session.imported[i]
                ok = cat in (ALL, "", "imported") and (not text or text in s.name.lower())
            it.setHidden(not ok)
            shown += ok
        self.count_label.setText(f"{shown} of {self.grid.count()} shapes")

    def visible_keys(self) -> list[tuple[str, int]]:
        return [key_of(self.grid.item(r)) for r in range(self.grid.count()) if not self.grid.item(r).isHidden()]

    # --- selection ---------------------------------------------------------------------------
    def _on_item(self, item, _prev) -> None:
        if item is None:
            return
        kind, i = key_of(item)
        cur = self.session.current
        if kind == "dataset":
            if cur is None or cur.source != "dataset" or cur.index != i:
                self.session.show_index(i)
            self._prefetch(self.grid.row(item))
        elif cur is not self.session.imported[i]:
            self.session.set_current(self.session.imported[i])

    PREFETCH = 2  # shapes on each side of the one shown whose meshes are built ahead, in a worker

    def _prefetch(self, row: int) -> None:
        """Build the part meshes and views of the neighbours in the grid (the next ones first) in
        a low-priority worker, so that stepping through the shapes draws them without building
        meshes on the GUI thread (15–25 ms a shape)."""
        ds = self.session.dataset
        rows = [row + d for k in range(1, self.PREFETCH + 1) for d in (k, -k)]
        want = []
        for r in rows:
            it = self.grid.item(r) if 0 <= r < self.grid.count() else None
            if it is None or it.isHidden():
                continue
            kind, i = key_of(it)
            if kind == "dataset" and not self.session.cached(i) and ds[i].hierarchy is not None:
                want.append(i)
        if not want:
            return

        def work(ctx):
            out = []
            for i in want:
                ctx.check()
                try:
                    s = shape_structure(ds[i], index=i)
                    s.view  # noqa: B018 (built here, not at the first draw)
                except GrassError:
                    continue  # shown with its error when the user gets there
                out.append((i, s))
            return out

        def done(out):
            for i, s in out:
                self.session.adopt(ds, i, s)

        if self._prefetch_task is not None:
            self._prefetch_task.cancel()
        self._prefetch_task = self.runner.start(work, "Preparing the next shapes", on_done=done, priority=-1,
                                                quiet=True)

    def _follow(self, s) -> None:
        """Keep the grid's selection on the shape shown (none for decoded or sampled ones)."""
        target = None
        if s is not None and s.source == "dataset" and s.index is not None and s.index < len(getattr(self, "items", [])):
            target = self.items[s.index]
        elif s is not None and s.source == "imported" and s in self.session.imported:
            key = f"imported:{self.session.imported.index(s)}"
            target = next((self.grid.item(r) for r in range(self.grid.count())
                           if self.grid.item(r).data(ROLE_KEY) == key), None)
        self.grid.blockSignals(True)
        if target is None:
            self.grid.setCurrentItem(None)
            self.grid.clearSelection()
        elif self.grid.currentItem() is not target:
            self.grid.setCurrentItem(target)
        self.grid.blockSignals(False)

    def select_index(self, index: int) -> None:
        """Select data-set shape ``index`` (shows it)."""
        for r in range(self.grid.count()):
            if key_of(self.grid.item(r)) == ("dataset", index):
                self.grid.setCurrentRow(r)
                return
        raise IndexError(index)


def _refill(combo: QtWidgets.QComboBox, items: list[str], keep: str) -> None:
    """Replace the combo's entries with All + ``items`` without signalling; ``keep`` stays
    selected when it is still there."""
    combo.blockSignals(True)
    combo.clear()
    combo.addItems([ALL] + items)
    if keep in items:
        combo.setCurrentText(keep)
    combo.blockSignals(False)
