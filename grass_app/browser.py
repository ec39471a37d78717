"""The data-set browser: a thumbnail grid filtered by category and sub-class, with search.

Thumbnails are painted in a worker (see :mod:`grass_app.thumbs`) and arrive in batches; until
then an item shows its name only. One worker draws every shape's boxes (5 ms a shape); beside
it, with "part meshes" ticked, a quiet one redraws the shapes in view whose meshes the data set
can rebuild with them (16 ms a shape), as the grid scrolls or the filter changes. Imported shapes
join the grid under the category "imported".
"""
from __future__ import annotations

from PySide6 import QtCore, QtGui, QtWidgets

from core.errors import GrassError

from core.studio import shape_structure

from .session import Session
from .thumbs import paint_boxes, paint_structure, structure_colors
from .workers import TaskRunner

ROLE_KEY = QtCore.Qt.ItemDataRole.UserRole + 1  # ("dataset", index) or ("imported", i)
THUMB = 96
ALL = "All"
MESHES_TIP = "Thumbnails show the shapes' part meshes where there are any; untick for their boxes"
NO_MESHES_TIP = "No shape here has part meshes (this data set stores none): the thumbnails show their boxes"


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
        self._mesh_task = None
        self._mesh_wanted: frozenset[int] = frozenset()  # what the running mesh task draws
        self._box_icons: dict[int, QtGui.QIcon] = {}  # data-set index → its boxes' icon
        self._mesh_icons: dict[int, QtGui.QIcon] = {}  # … its part meshes' icon, once drawn
        self._mesh_failed: set[int] = set()  # shapes whose meshes could not be rebuilt: boxes stay
        # id(imported Structure) → [the Structure, its boxes' icon, its part meshes' icon or None]
        self._imported_icons: dict[int, list] = {}
        self.items: list[QtWidgets.QListWidgetItem] = []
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
        bottom = QtWidgets.QHBoxLayout()
        self.count_label = QtWidgets.QLabel()
        bottom.addWidget(self.count_label, 1)
        self.meshes = QtWidgets.QCheckBox("part meshes")
        self.meshes.setChecked(True)
        bottom.addWidget(self.meshes)
        layout.addLayout(bottom)
        # the shapes in view get mesh thumbnails shortly after the grid settles (scroll, resize, filter)
        self._mesh_timer = QtCore.QTimer(self)
        self._mesh_timer.setSingleShot(True)
        self._mesh_timer.setInterval(120)
        self._mesh_timer.timeout.connect(self._draw_meshes_in_view)
        self.grid.verticalScrollBar().valueChanged.connect(lambda _v: self._mesh_timer.start())
        self.grid.viewport().installEventFilter(self)
        self.meshes.toggled.connect(self._on_meshes_toggled)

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
        for task in (self._thumb_task, self._mesh_task):
            if task is not None:
                task.cancel()
        self._mesh_task, self._mesh_wanted = None, frozenset()
        self._box_icons, self._mesh_icons, self._mesh_failed = {}, {}, set()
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
        self._enable_meshes()
        if ds is not None and len(ds):
            self._start_thumbnails()

    def _enable_meshes(self) -> None:
        """The "part meshes" box is on offer when some shape in the grid has part meshes to draw."""
        ds = self.session.dataset
        can = any(sh.metadata.get("generator") for sh in ds or []) or any(s.has_geometry for s in self.session.imported)
        self.meshes.setEnabled(can)
        self.meshes.setToolTip(MESHES_TIP if can else NO_MESHES_TIP)

    def _add_imported_item(self, j: int, s) -> None:
        """An imported shape's item: its boxes' icon drawn now (few boxes), its part meshes' in a
        quiet worker (an imported mesh may have hundreds of thousands of triangles: 0.3 s); both
        are kept for the shape, so opening another data set does not draw them again."""
        it = QtWidgets.QListWidgetItem(f"imported  {s.name}")
        it.setData(ROLE_KEY, f"imported:{j}")
        icons = self._imported_icons.get(id(s))
        if icons is None or icons[0] is not s:
            boxes = QtGui.QIcon(QtGui.QPixmap.fromImage(paint_boxes(s.view.boxes, structure_colors(s), THUMB)))
            icons = self._imported_icons[id(s)] = [s, boxes, None]
            if s.has_geometry:
                self._draw_imported_meshes(s)
        it.setIcon(icons[2] if icons[2] is not None and self.meshes.isChecked() else icons[1])
        self.grid.addItem(it)
        return it

    def _draw_imported_meshes(self, s) -> None:
        def work(ctx):
            return paint_structure(s, THUMB)

        def done(img):
            icons = self._imported_icons.get(id(s))
            if icons is None or icons[0] is not s:
                return
            icons[2] = QtGui.QIcon(QtGui.QPixmap.fromImage(img))
            if self.meshes.isChecked():
                it = self._imported_item(s)
                if it is not None:
                    it.setIcon(icons[2])

        # (an error keeps the boxes' icon: the shape itself shows and exports as it is)
        self.runner.start(work, "Drawing a thumbnail", on_done=done, on_error=lambda _m: None, priority=-1, quiet=True)

    def _imported_item(self, s) -> QtWidgets.QListWidgetItem | None:
        if s not in self.session.imported:
            return None
        key = f"imported:{self.session.imported.index(s)}"
        return next((self.grid.item(r) for r in range(len(self.items), self.grid.count())
                     if self.grid.item(r).data(ROLE_KEY) == key), None)

    def imported_icons(self, s) -> tuple:
        """(boxes, part meshes or None) icons of an imported shape, as drawn so far."""
        icons = self._imported_icons.get(id(s))
        return (icons[1], icons[2]) if icons is not None and icons[0] is s else (None, None)

    def _on_imported(self) -> None:
        j = len(self.session.imported) - 1
        it = self._add_imported_item(j, self.session.imported[j])
        self._enable_meshes()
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
            icon = QtGui.QIcon(QtGui.QPixmap.fromImage(img))
            self._box_icons[i] = icon
            if not (self.meshes.isChecked() and i in self._mesh_icons):  # (a mesh thumbnail drawn first stays)
                self.items[i].setIcon(icon)

    def thumbnails_done(self) -> int:
        return sum(1 for it in self.items if it.icon().cacheKey() != self._blank.cacheKey())

    def mesh_thumbnails(self) -> set[int]:
        """The data-set indices whose items show their part meshes now."""
        if not self.meshes.isChecked():
            return set()
        return {i for i, icon in self._mesh_icons.items() if self.items[i].icon().cacheKey() == icon.cacheKey()}

    # --- mesh thumbnails of the shapes in view ----------------------------------------------
    def eventFilter(self, obj, event) -> bool:
        if obj is self.grid.viewport() and event.type() in (QtCore.QEvent.Type.Resize, QtCore.QEvent.Type.Show):
            self._mesh_timer.start()
        return super().eventFilter(obj, event)

    def in_view(self) -> list[int]:
        """The data-set indices of the items the grid shows now (not hidden, inside its viewport)."""
        area = self.grid.viewport().rect()
        if not self.grid.isVisible() or area.isEmpty():
            return []
        # probes every half grid cell across the viewport and along its last row and column (under a
        # hundred calls, not one per item: asking all 1,000 items their rects took 30 ms)
        cell = self.grid.gridSize()
        out = set()
        ys = [*range(0, area.height(), max(1, cell.height() // 2)), area.height() - 1]
        xs = [*range(cell.width() // 2, area.width(), max(1, cell.width() // 2)), area.width() - 1]
        for y in ys:
            for x in xs:
                it = self.grid.itemAt(QtCore.QPoint(x, y))
                if it is not None and not it.isHidden():
                    kind, i = key_of(it)
                    if kind == "dataset":
                        out.add(i)
        return sorted(out, key=lambda i: self.grid.row(self.items[i]))

    def _on_meshes_toggled(self, on: bool) -> None:
        for i, it in enumerate(self.items):  # (a mesh icon drawn before the box pass got there: blank until it does)
            it.setIcon((self._mesh_icons.get(i) if on else None) or self._box_icons.get(i) or self._blank)
        for s in self.session.imported:  # the imported shapes, after the data set's
            it = self._imported_item(s)
            boxes, meshes = self.imported_icons(s)
            if it is not None and boxes is not None:
                it.setIcon(meshes if on and meshes is not None else boxes)
        if on:
            self._mesh_timer.start()
        elif self._mesh_task is not None:
            self._mesh_task.cancel()
            self._mesh_task, self._mesh_wanted = None, frozenset()

    def _draw_meshes_in_view(self) -> None:
        """Draw, in a quiet low-priority worker, the part-mesh thumbnails of the shapes in view that
        have none yet; a newer view with other shapes replaces a task still drawing."""
        ds = self.session.dataset
        if ds is None or not self.meshes.isChecked() or not self.meshes.isEnabled():
            return
        want = [i for i in self.in_view() if i not in self._mesh_icons and i not in self._mesh_failed
                and ds[i].hierarchy is not None and ds[i].metadata.get("generator")]
        if not want or (self._mesh_task is not None and set(want) <= self._mesh_wanted):
            return
        if self._mesh_task is not None:
            self._mesh_task.cancel()

        def work(ctx):
            for i in want:
                ctx.check()
                try:
                    st = shape_structure(ds[i], index=i)
                    img = paint_structure(st, THUMB) if st.has_geometry else None  # None: keeps its boxes
                except Exception:  # (its own error is shown when the shape is opened; not retried here)
                    img = None
                ctx.partial((ds, i, img))  # one at a time: a scroll that cancels loses none drawn
            return None

        def got(payload):
            got_ds, i, img = payload
            if got_ds is not self.session.dataset:
                return
            if img is None:
                self._mesh_failed.add(i)
                return
            icon = QtGui.QIcon(QtGui.QPixmap.fromImage(img))
            self._mesh_icons[i] = icon
            if self.meshes.isChecked():
                self.items[i].setIcon(icon)

        mine = []  # this task, once started: the callbacks below are passed to start, not connected after

        def ended(*_):
            if mine and self._mesh_task is mine[0]:
                self._mesh_task, self._mesh_wanted = None, frozenset()
                self._mesh_timer.start()  # the view may have moved on meanwhile

        def cancelled():  # replaced by a newer view's task, or the window closing: nothing to start again
            if mine and self._mesh_task is mine[0]:
                self._mesh_task, self._mesh_wanted = None, frozenset()

        def failed(_message):  # not a shape's error (each is caught): boxes stay for these, never retried
            self._mesh_failed.update(i for i in want if i not in self._mesh_icons)
            ended()

        task = self.runner.start(work, "Drawing mesh thumbnails", on_partial=got, on_done=ended, on_error=failed,
                                 on_cancel=cancelled, priority=-1, quiet=True)
        mine.append(task)
        self._mesh_task, self._mesh_wanted = task, frozenset(want)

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
        self._mesh_timer.start()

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
        if s is not None and s.source == "dataset" and s.index is not None and s.index < len(self.items):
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
