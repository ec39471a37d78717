"""GRASS Studio's main window.

Layout: the data-set browser (left dock), the two linked viewports (centre), the hierarchy panel
(right dock), and Interpolation / Sampling tabs (bottom dock). One :class:`Session` holds the
state; every panel takes it in its constructor. Loading, import, sampling, thumbnails and
exports run in workers (:mod:`grass_app.workers`) with a progress bar and a Cancel button; errors
come back as a dialog with core's message, and a bad file never takes the window down.
"""
from __future__ import annotations

import argparse
import sys
import time
import traceback
from pathlib import Path

from PySide6 import QtCore, QtGui, QtWidgets

from core.errors import GrassError

from .browser import Browser
from .panels import HierarchyPanel, InterpolationPanel, SamplingPanel
from .retrieval_tab import RetrievalTab
from .session import Session
from .viewports import Viewports
from .workers import Requests, TaskRunner

ORG, APP = "GRASS Studio", "grass-studio"
DATASET_FILTER = "Data sets (*.npz *.mat);;All files (*)"
MESH_FILTER = "Segmented meshes and box layouts (*.obj *.glb *.gltf *.ply *.stl *.off *.json);;All files (*)"
EXPORT_FILTER = "GLB (*.glb);;OBJ (*.obj);;PLY (*.ply);;STL (*.stl)"
SOLID_FILTER = "STL (*.stl);;PLY (*.ply);;OBJ (*.obj);;GLB (*.glb)"  # one closed mesh: printing first
MAX_RECENT = 8


def settings() -> QtCore.QSettings:
    return QtCore.QSettings(QtCore.QSettings.Format.IniFormat, QtCore.QSettings.Scope.UserScope, ORG, APP)


def is_dataset_path(p: Path) -> bool:
    return p.is_dir() or p.suffix.lower() in (".npz", ".mat")


class MainWindow(QtWidgets.QMainWindow):
    dataset_loaded = QtCore.Signal(object)
    model_loaded = QtCore.Signal(object)
    load_failed = QtCore.Signal(str)
    imported = QtCore.Signal(object)
    error_shown = QtCore.Signal(str)

    def __init__(self, model_path: str | Path | None = None, path: str | Path | None = None, parent=None):
        """``path``: a data set to open; its loading starts first, while the window is built."""
        super().__init__(parent)
        # workers are Python loops (thumbnails, prefetch) and torch calls that take and give back the
        # GIL many times; at the default 5 ms a short model call on this thread (encoding an end
        # point, a slider decode) could wait that long at each hand-over
        sys.setswitchinterval(min(sys.getswitchinterval(), 0.001))
        self.setWindowTitle("GRASS Studio")
        self.setAcceptDrops(True)
        self.session = Session(self)
        self._closing = False
        self.runner = TaskRunner(self, guard=self._safe)  # callbacks' errors become dialogs
        self._pending_imports: list[Path] = []
        # the newest request of each kind that succeeds wins (workers.Requests)
        self._requests = {"model": Requests(), "dataset": Requests()}
        if path is not None:
            self.open_path(path)  # its result arrives through the event loop, after __init__
        self.error_dialog: QtWidgets.QMessageBox | None = None
        self.settings = settings()

        self.viewports = Viewports(self.session, self)
        self.setCentralWidget(self.viewports)
        self.browser = Browser(self.session, self.runner, self)
        self.hierarchy = HierarchyPanel(self.session, self)
        self.interp = InterpolationPanel(self.session, self.runner, self)
        self.interp.error = self.show_error
        self.interp.export_requested.connect(lambda: self._safe(self._ask_strip))
        self.sampling = SamplingPanel(self.session, self.runner, self)
        self.sampling.error = self.show_error
        self.sampling.export_requested.connect(lambda: self._safe(self._ask_samples))
        self.session.error.connect(self.show_error)
        left = self._dock("Shapes", self.browser, QtCore.Qt.DockWidgetArea.LeftDockWidgetArea)

        right = self._dock("Hierarchy", self.hierarchy, QtCore.Qt.DockWidgetArea.RightDockWidgetArea)

        self.tabs = QtWidgets.QTabWidget()
        self.tabs.addTab(self.interp, "Interpolation")
        self.tabs.addTab(self.sampling, "Sampling")
        cache = QtCore.QStandardPaths.writableLocation(QtCore.QStandardPaths.StandardLocation.CacheLocation)
        self.retrieval = RetrievalTab(self.session, self.runner, cache_dir=str(Path(cache) / "retrieval"), parent=self)
        self.retrieval.error = self.show_error
        self.tabs.addTab(self.retrieval, "Retrieval")
        explore = self._dock("Explore", self.tabs, QtCore.Qt.DockWidgetArea.BottomDockWidgetArea)


        self.progress = QtWidgets.QProgressBar(self)
        self.progress.setMaximumWidth(200)
        self.progress.setTextVisible(True)
        self.progress.hide()
        self.cancel_btn = QtWidgets.QToolButton(self)
        self.cancel_btn.setText("Cancel")
        self.cancel_btn.hide()
        self.cancel_btn.clicked.connect(lambda: self.runner.cancel_current())
        self.statusBar().addPermanentWidget(self.progress)
        self.statusBar().addPermanentWidget(self.cancel_btn)
        self.runner.changed.connect(self._on_tasks)
        self.runner.progress.connect(self._on_progress)
        self._build_menus()
        self._restore()
        # The model (and torch) load after the first data set is on screen, so that launching
        # shows a shape sooner; a timer starts it anyway when no data set is being opened.
        self.model_path = model_path
        self._model_started = False
        QtCore.QTimer.singleShot(3000, self._start_model)
        # once the window is whole: an exception in any slot not wrapped in _safe becomes a dialog
        # too (then goes on to the hook before, which prints it, or under pytest-qt fails the test)
        self._previous_excepthook = sys.excepthook
        sys.excepthook = self._slot_exception

    def _start_model(self) -> None:
        if not self._model_started and not self._closing:
            self._model_started = True
            self.load_model(self.model_path)

    def _dock(self, title: str, widget, area) -> QtWidgets.QDockWidget:
        d = QtWidgets.QDockWidget(title, self)
        d.setObjectName(title)
        d.setWidget(widget)
        self.addDockWidget(area, d)
        return d

    # --- menus, shortcuts, settings --------------------------------------------------------------
    def _action(self, menu, text: str, slot, shortcut=None) -> QtGui.QAction:
        act = menu.addAction(text)
        act.triggered.connect(lambda _checked=False: self._safe(slot))
        if shortcut:
            act.setShortcut(QtGui.QKeySequence(shortcut))
        self.addAction(act)  # shortcuts work while a dock has focus
        return act

    def _build_menus(self) -> None:
        f = self.menuBar().addMenu("&File")
        self._action(f, "&Open data set file…", self._ask_file, QtGui.QKeySequence.StandardKey.Open)
        self._action(f, "Open GRASS &folder…", self._ask_folder, "Ctrl+Shift+O")
        self.recent_menu = f.addMenu("Open &recent")
        self._action(f, "&Import segmented mesh…", self._ask_import, "Ctrl+I")
        self._action(f, "Load &model…", self._ask_model, "Ctrl+M")
        f.addSeparator()
        shown = [self._action(f, "&Export shape…", self._ask_export, "Ctrl+E"),
                 self._action(f, "Export shape as &boxes…", lambda: self._ask_export(what="boxes"), "Ctrl+Alt+E")]
        solid = [self._action(f, "Export shape as one so&lid mesh…", self._ask_export_solid, "Ctrl+Alt+S")]
        shown += [self._action(f, "Export &hierarchy (JSON)…", self._ask_export_json, "Ctrl+Shift+E"),
                  self._action(f, "&Screenshot of the shape view…", lambda: self._ask_screenshot("shape"),
                               "Ctrl+Shift+S"),
                  self._action(f, "Screenshot of the hie&rarchy view…", lambda: self._ask_screenshot("hierarchy"),
                               "Ctrl+Shift+H")]
        ends = [self._action(f, "Export interpolation s&trip…", self._ask_strip, "Ctrl+Shift+T")]
        f.addSeparator()
        self._action(f, "&Quit", self.close, QtGui.QKeySequence.StandardKey.Quit)
        v = self.menuBar().addMenu("&View")
        self._action(v, "&Reset camera", self.viewports.reset_camera, "Ctrl+0")
        self._action(v, "&Fit to view", self.viewports.fit, "Ctrl+F")
        g = self.menuBar().addMenu("&Explore")
        coded = [self._action(g, "Set &A ← current", lambda: self.interp.set_end("a"), "Ctrl+1"),
                 self._action(g, "Set &B ← current", lambda: self.interp.set_end("b"), "Ctrl+2")]
        ends.append(self._action(g, "&Play / pause", lambda: self.interp.play(not self.interp.play_btn.isChecked()),
                                 "Ctrl+P"))
        model = [self._action(g, "&Sample", self.sampling.sample, "Ctrl+G")]
        geometry = [self._action(g, "Synthesise part &geometry", self.synthesize_current, "Ctrl+Shift+G")]
        # what each needs: a shape on screen; one with a model to code it; A and B; the model; a
        # shape on screen and part geometry networks for the model; either those or part meshes
        self._needs = {"shown": shown, "coded": coded, "ends": ends, "model": model, "geometry": geometry,
                       "solid": solid}
        for sig in (self.session.model_changed, self.session.current_changed, self.session.ab_changed,
                    self.session.dataset_changed, self.interp.ready_changed):
            sig.connect(lambda *_: self._update_actions())
        self._update_actions()
        self._refresh_recent()

    def _update_actions(self) -> None:
        """Menu and keyboard actions are enabled only when they can work (a disabled action
        says so by itself; an enabled one that did nothing would not)."""
        if not hasattr(self, "_needs"):
            return
        s = self.session
        ok = {"shown": s.current is not None, "coded": s.current is not None and s.studio is not None,
              "ends": self.interp.ready(), "model": s.studio is not None,
              "geometry": s.current is not None and s.studio is not None and s.studio.geometry is not None}
        # one solid: of the shape's own part meshes, or of what the part geometry networks make
        ok["solid"] = ok["geometry"] or (s.current is not None and s.current.meshes is not None
                                         and not s.current.synthesized)
        for need, actions in self._needs.items():
            for act in actions:
                act.setEnabled(ok[need])

    def _restore(self) -> None:
        size = self.settings.value("window/size")
        self.resize(size if isinstance(size, QtCore.QSize) and size.isValid() else QtCore.QSize(1400, 860))
        pos = self.settings.value("window/pos")
        if isinstance(pos, QtCore.QPoint):
            # only where a screen still shows the window's top-left corner (a monitor unplugged since,
            # a damaged setting): elsewhere the window manager places it
            screens = [s.availableGeometry() for s in QtGui.QGuiApplication.screens()]
            corner = QtCore.QRect(pos, QtCore.QSize(120, 60))  # the title bar's grip
            if any(g.intersects(corner) for g in screens):
                self.move(pos)
        state = self.settings.value("window/state")
        if state is not None:
            self.restoreState(state)
        else:  # first start: docks sized once the window has its size
            QtCore.QTimer.singleShot(0, self._default_layout)

    def _default_layout(self) -> None:
        docks = {d.objectName(): d for d in self.findChildren(QtWidgets.QDockWidget)}
        self.resizeDocks([docks["Shapes"], docks["Hierarchy"]], [260, 320], QtCore.Qt.Orientation.Horizontal)
        self.resizeDocks([docks["Explore"]], [250], QtCore.Qt.Orientation.Vertical)

    def last_folder(self) -> str:
        return str(self.settings.value("paths/last_folder", str(Path.home())))

    def _remember(self, path: Path, recent: bool) -> None:
        self.settings.setValue("paths/last_folder", str(path if path.is_dir() else path.parent))
        if recent:
            items = [p for p in self.recent_files() if p != str(path)]
            self.settings.setValue("paths/recent", [str(path)] + items[: MAX_RECENT - 1])
            self._refresh_recent()

    def recent_files(self) -> list[str]:
        v = self.settings.value("paths/recent", [])
        if isinstance(v, str):
            v = [v]
        return [str(x) for x in (v or [])]

    def _refresh_recent(self) -> None:
        self.recent_menu.clear()
        for p in self.recent_files():
            act = self.recent_menu.addAction(p)
            act.triggered.connect(lambda _c=False, p=p: self.open_path(p))
        self.recent_menu.setEnabled(bool(self.recent_files()))

    # --- errors ------------------------------------------------------------------------------
    def _slot_exception(self, etype, value, tb) -> None:
        try:
            if not self._closing and issubclass(etype, Exception):
                text = str(value) if issubclass(etype, GrassError) else (
                    f"unexpected error: {etype.__name__}: {value}\n\n{''.join(traceback.format_exception(etype, value, tb))}")
                self.show_error(text)
        except Exception:  # the dialog itself failed: the hook before still reports the error
            pass
        finally:
            self._previous_excepthook(etype, value, tb)

    def _safe(self, fn) -> None:
        if self._closing:  # a late callback after the window closed: nothing left to update
            return
        try:
            fn()
        except GrassError as e:
            self.show_error(str(e))
        except Exception as e:  # a slot's exception must not reach Qt
            self.show_error(f"unexpected error: {type(e).__name__}: {e}\n\n{traceback.format_exc()}")

    def show_error(self, message: str, warning: bool = False) -> None:
        """A message box (non-blocking). ``warning``: something worked, with a caveat the user should
        know (a folder opened without its parts): the same box, but not an error (``error_shown``
        is not emitted, so ``--check`` still passes)."""
        if self.error_dialog is not None and self.error_dialog.isVisible():
            # another error while one is shown (several bad files dropped at once): add it, so
            # that none is lost behind the next
            self.error_dialog.setText(f"{self.error_dialog.text()}\n\n{message}")
            self.statusBar().showMessage(message.splitlines()[0][:120], 8000)
            if not warning:
                self.error_shown.emit(message)
            return
        box = QtWidgets.QMessageBox(QtWidgets.QMessageBox.Icon.Warning, "GRASS Studio", message,
                                    QtWidgets.QMessageBox.StandardButton.Ok, self)
        box.setAttribute(QtCore.Qt.WidgetAttribute.WA_DeleteOnClose)
        box.finished.connect(lambda _r, box=box: setattr(self, "error_dialog", None)
                             if self.error_dialog is box else None)
        box.setWindowModality(QtCore.Qt.WindowModality.WindowModal)
        box.open()  # not exec(): the event loop keeps running
        self.error_dialog = box
        self.statusBar().showMessage(message.splitlines()[0][:120], 8000)
        if not warning:
            self.error_shown.emit(message)

    # --- work indicator ----------------------------------------------------------------------
    def _on_tasks(self) -> None:
        busy = self.runner.busy()
        self.progress.setVisible(busy)
        self.cancel_btn.setVisible(self.runner.can_cancel())
        title = self.runner.current_title()
        self.cancel_btn.setToolTip(f"Cancel: {title}" if title else "")
        if not busy and self.statusBar().currentMessage() == getattr(self, "_progress_text", None):
            self.statusBar().clearMessage()

    def _on_progress(self, text: str, done: int, total: int) -> None:
        self.progress.setRange(0, max(total, 0))
        self.progress.setValue(done)
        self.progress.setFormat(f"{text} %p%" if total else text)
        self._progress_text = text
        self.statusBar().showMessage(text)

    # --- model -------------------------------------------------------------------------------
    def _next(self, kind: str) -> int:
        return self._requests[kind].start()

    def load_model(self, path: str | Path | None) -> None:
        """Load a checkpoint in a worker. The newest request that loads wins: a model that
        loads while a newer request is pending waits for it, and is taken if that one fails."""
        self._model_started = True
        gen = self._next("model")
        self.session.clear_model_error()  # loading again: the controls say "loading", not "none could be"

        def work(ctx):
            import torch

            from core.studio import Studio

            torch.set_num_threads(1)
            studio = Studio.load(path)
            try:  # the part geometry networks beside it, if there are (studio.geometry_error says why not)
                studio.load_geometry()
            except Exception as e:  # noqa: BLE001 — whatever is wrong with them, the model itself loads
                studio.geometry_error = str(e) if isinstance(e, GrassError) else f"{type(e).__name__}: {e}"
            return studio

        requests = self._requests["model"]

        def done(studio):
            self._take_model(requests.succeeded(gen, studio))

        def failed(message):
            newest = gen == requests.latest
            self._take_model(requests.failed(gen))
            if self.session.studio is None and not requests.pending():
                self.session.set_model_error(message)  # nothing left loading: the controls say so
            if not newest:
                return
            waiting = len(self._pending_imports)
            if waiting:  # they stay queued for the next model that loads; say so
                message += (f"\n\n{waiting} import{'s wait' if waiting > 1 else ' waits'} for a model: "
                            "load one with File → Load model… (Ctrl+M).")
            self._on_failed(message)

        # not stopped by Cancel (a second or two; the app needs its model); a newer request
        # does not stop it either, it only makes its result wait on that one
        self.runner.start(work, "Loading the model", on_done=done, on_error=failed, cancellable=False)

    def synthesize_current(self) -> None:
        """Replace the shape on screen by a copy whose parts are meshes synthesised by the part
        geometry networks (§6) for its boxes — decoded and sampled structures, and shapes stored as
        boxes only, get geometry; in a worker (tens of milliseconds a structure)."""
        s, studio = self.session.current, self.session.studio
        if s is None or studio is None or studio.geometry is None:
            return

        def work(ctx):
            return studio.with_geometry([s], check=ctx.check)[0]

        def done(g):
            if self.session.current is s and self.session.studio is studio:  # nothing else shown meanwhile
                self.session.replace_current(g)

        self.runner.start(work, f"Synthesising part geometry for {s.name}", on_done=done, on_error=self._on_failed)

    def _warn_geometry(self, studio) -> None:
        """A part geometry file beside the model that would not load (damaged, or made for another
        autoencoder) is said in a dialog: the user put it there. None there at all is normal for a
        checkpoint of one's own, and only the part geometry boxes' tooltips say so."""
        from core.partgeom.network import geometry_path

        if studio.geometry is not None or not studio.geometry_error or studio.path is None:
            return
        p = geometry_path(studio.path)
        if p.exists():
            self.show_error(f"The model {studio.path.name} loaded, but its part geometry networks did not:\n\n"
                            f"{studio.geometry_error}\n\nSampling and the slider draw boxes until networks made "
                            f"for this model are in {p.name} (grass train geometry --model {studio.path} "
                            "--overwrite trains them).", warning=True)

    def _take_model(self, studio) -> None:
        """Use the model that won (:class:`~grass_app.workers.Requests`; None: none yet)."""
        if studio is None:
            return
        self.session.set_studio(studio)
        self.statusBar().showMessage(f"model {studio.path.name} loaded", 4000)
        self._warn_geometry(studio)
        self.model_loaded.emit(studio)
        pending, self._pending_imports = self._pending_imports, []
        for p in pending:
            self.import_path(p)

    def _ask_model(self) -> None:
        path, _ = QtWidgets.QFileDialog.getOpenFileName(self, "Load model", self.last_folder(),
                                                        "Checkpoints (*.pt);;All files (*)")
        if path:
            self._remember(Path(path), recent=False)
            self.load_model(path)

    # --- opening data sets -------------------------------------------------------------------
    def _ask_folder(self) -> None:
        path = QtWidgets.QFileDialog.getExistingDirectory(self, "Open GRASS folder", self.last_folder())
        if path:
            self.open_path(path)

    def _ask_file(self) -> None:
        path, _ = QtWidgets.QFileDialog.getOpenFileName(self, "Open data set", self.last_folder(), DATASET_FILTER)
        if path:
            self.open_path(path)

    def open_path(self, path: str | Path) -> None:
        """Load a data set (GRASS folder, trainingData .mat, native .npz) in a worker."""
        path = Path(path)
        gen = self._next("dataset")

        def work(ctx):
            from core.formats import load_dataset

            ctx.progress(0, 0, path.name)
            ds = load_dataset(path, max_hierarchies=1)  # the app shows the primary hierarchy
            if not len(ds):
                raise GrassError(f"{path}: the data set holds no shapes; the one open stays")
            # import here, off the GUI thread, what showing the first shape needs (trimesh, the
            # generators): the GUI thread then only builds and draws
            import core.procedural.dataset  # noqa: F401
            import core.structure_view  # noqa: F401

            return ds

        requests = self._requests["dataset"]

        def done(ds):  # (two files dropped at once, the second broken: the first is shown)
            self._show_dataset(requests.succeeded(gen, (path, ds)))

        def failed(message):
            self._on_failed(message)
            self._show_dataset(requests.failed(gen))
            QtCore.QTimer.singleShot(0, self._start_model)

        self.runner.start(work, f"Opening {path.name}", on_done=done, on_error=failed)

    def _show_dataset(self, got) -> None:
        """Show the data set that won (:class:`~grass_app.workers.Requests`; None: none yet)."""
        if got is None:
            return
        path, ds = got
        self._remember(path, recent=True)
        self.session.set_dataset(ds)
        self.statusBar().showMessage(f"{ds.name}: {len(ds)} shapes", 5000)
        if len(ds):
            self.browser.select_index(0)
        self.dataset_loaded.emit(ds)
        note = ds.metadata.get("parts_note")
        if note:  # opened, but without something the folder seemed to offer
            self.show_error(f"{path}: opened without the flat part boxes ({note}). The shapes show their "
                            "hierarchies' boxes; inferring new hierarchies needs the parts.", warning=True)
        QtCore.QTimer.singleShot(0, self._start_model)

    def _on_failed(self, message: str) -> None:
        self.show_error(message)
        self.load_failed.emit(message)

    # --- import ------------------------------------------------------------------------------
    def _ask_import(self) -> None:
        path, _ = QtWidgets.QFileDialog.getOpenFileName(self, "Import a segmented mesh", self.last_folder(), MESH_FILTER)
        if path:
            self.import_path(path)

    def import_path(self, path: str | Path) -> None:
        """Segmented mesh or JSON boxes → inferred hierarchy → code, in a worker."""
        path = Path(path)
        studio = self.session.studio
        if studio is None:  # imported as soon as the model is there
            self._pending_imports.append(path)
            self.statusBar().showMessage(f"{path.name} will be imported once the model has loaded", 5000)
            return

        def work(ctx):
            return studio.import_file(path, progress=lambda d, t, s: ctx.progress(d, t, s), check=ctx.check)

        def done(s):
            if self.session.studio is not studio:  # another model was loaded meanwhile: its code is
                self.import_path(path)             # another model's, so import again with the new one
                return
            self._remember(path, recent=False)
            self.session.add_imported(s)
            self.statusBar().showMessage(f"imported {path.name}: {len(s.view)} boxes", 5000)
            self.imported.emit(s)

        def failed(message):  # several files dropped at once: each message says which file it is about
            self._on_failed(message if path.name in message else f"{path}: {message}")

        self.runner.start(work, f"Importing {path.name}", on_done=done, on_error=failed)

    # --- drag and drop -------------------------------------------------------------------------
    def dragEnterEvent(self, event) -> None:
        if any(u.isLocalFile() for u in event.mimeData().urls()):
            event.acceptProposedAction()

    def dropEvent(self, event) -> None:
        urls = [u for u in event.mimeData().urls() if u.isLocalFile()]
        for url in urls:
            self._safe(lambda url=url: self.open_any(url.toLocalFile()))
        if urls:
            event.acceptProposedAction()

    def open_any(self, path: str | Path) -> None:
        """A data set opens; a mesh or JSON layout is imported; anything else is refused."""
        from core.segmented import MESH_SUFFIXES

        p = Path(path)
        if is_dataset_path(p):
            self.open_path(p)
        elif p.suffix.lower() in MESH_SUFFIXES | {".json"}:
            self.import_path(p)
        else:
            self.show_error(f"{p}: not a data set or a segmented mesh (expected a folder, .npz, .mat, "
                            f"or {', '.join(sorted(MESH_SUFFIXES | {'.json'}))})")

    # --- export ------------------------------------------------------------------------------
    def _save_name(self, title: str, default: str, filters: str) -> Path | None:
        path, chosen = QtWidgets.QFileDialog.getSaveFileName(self, title, str(Path(self.last_folder()) / default), filters)
        if not path:
            return None
        path = Path(path)
        if not path.suffix and "*." in chosen:  # the user typed a bare name: use the chosen filter's
            ext = chosen.split("*.")[1].split(")")[0].split()[0]  # "GLB (*.glb)" → "glb"
            path = path.with_suffix("." + ext)
            if path.exists():  # the dialog asked about the bare name, not this one: ask now
                yes, no = QtWidgets.QMessageBox.StandardButton.Yes, QtWidgets.QMessageBox.StandardButton.No
                if QtWidgets.QMessageBox.question(self, title, f"{path.name} already exists. Replace it?",
                                                  yes | no, no) != yes:
                    return None
        self._remember(path, recent=False)
        return path

    def _default_name(self) -> str:
        s = self.session.current
        return "".join(c if c.isalnum() or c in "-_" else "_" for c in (s.name if s else "shape"))[:60]

    def _ask_export(self, what: str = "auto") -> None:
        s = self.session.current
        if s is None:
            return
        p = self._save_name("Export shape", f"{self._default_name()}.glb", EXPORT_FILTER)
        if p is not None:
            self.export_shape(p, what=what)

    def export_shape(self, path: str | Path, what: str = "auto", on_done=None):
        """Write the current shape: part meshes (or its boxes when it has none, or when
        ``what == "boxes"``), one node per part in GLB / OBJ; in a worker."""
        from core.export import export_meshes

        s = self.session.current
        if s is None:
            raise GrassError("no shape to export")
        meshes, names = s.export_meshes(boxes=what == "boxes")
        path = Path(path)
        def done(p):
            self.statusBar().showMessage(f"wrote {p}", 5000)
            if on_done:
                on_done(p)

        # one short write, not stopped by Cancel: a late cancel would say "cancelled" of a file written
        return self.runner.start(lambda ctx: export_meshes(path, meshes, names), f"Exporting {path.name}",
                                 on_done=done, on_error=self.show_error, cancellable=False)

    def _ask_export_solid(self) -> None:
        s = self.session.current
        if s is None:
            return
        p = self._save_name("Export shape as one solid mesh", f"{self._default_name()}_solid.stl", SOLID_FILTER)
        if p is not None:
            self.export_solid(p)

    def export_solid(self, path: str | Path, on_done=None):
        """Write the current shape as one closed mesh: its parts' volumes embedded into one global
        volume and meshed, as the paper meshes shapes (§6). Its own part meshes where it has them,
        else the part geometry networks' (decoded, sampled and box-only shapes); made in a worker
        that Cancel stops, then written by one that it does not (a late cancel would say
        "cancelled" of a file written)."""
        from core.export import export_meshes
        from core.partgeom.volume import whole_mesh
        from core.studio import own_volumes

        s, studio = self.session.current, self.session.studio
        if s is None:
            raise GrassError("no shape to export")
        own = s.meshes is not None and not s.synthesized
        if not own and (studio is None or studio.geometry is None):
            raise GrassError(f"{s.name} has no part meshes of its own ({s.note or 'none stored'}), and no part "
                             "geometry networks are loaded to synthesise them: load a model that has them "
                             "(File → Load model…; grass train geometry trains them)")
        path = Path(path)

        def work(ctx):
            ctx.progress(0, 0, "embedding the parts in one volume")
            return whole_mesh(own_volumes(s)) if own else studio.whole_meshes([s], check=ctx.check)[0]

        def write(mesh):
            def done(p):
                self.statusBar().showMessage(f"wrote {p} (one closed mesh, {len(mesh.faces)} triangles)", 5000)
                if on_done:
                    on_done(p)

            self.runner.start(lambda ctx: export_meshes(path, [mesh], ["shape"]), f"Writing {path.name}",
                              on_done=done, on_error=self.show_error, cancellable=False)

        return self.runner.start(work, f"Making one solid of {s.name}", on_done=write, on_error=self.show_error)

    def _ask_export_json(self) -> None:
        s = self.session.current
        if s is None:
            return
        p = self._save_name("Export hierarchy", f"{self._default_name()}_hierarchy.json", "JSON (*.json)")
        if p is not None:
            self.export_hierarchy(p)

    def export_hierarchy(self, path: str | Path) -> Path:
        from core.export import export_hierarchy_json

        s = self.session.current
        if s is None:
            raise GrassError("no shape to export")
        v = s.view
        out = export_hierarchy_json(path, s.hierarchy, v.box_part if (v.box_part >= 0).any() else None)
        self.statusBar().showMessage(f"wrote {out}", 5000)
        return out

    def _ask_screenshot(self, which: str) -> None:
        p = self._save_name("Screenshot", f"{which}.png", "PNG (*.png)")
        if p is not None:
            self.screenshot(p, which)

    def screenshot(self, path: str | Path, which: str = "both", on_done=None):
        """PNG of the shape view, the hierarchy view or both (written atomically): the picture is
        read back here (VTK belongs to this thread), encoded and written in a worker; returns the task."""
        from core.atomic import atomic_path

        path = Path(path)
        if path.suffix.lower() != ".png":
            raise GrassError(f"{path.name}: screenshots are written as PNG; name the file .png")
        img = self.viewports.screenshot(which)

        def write(ctx):
            from PIL import Image

            with atomic_path(path, suffix=".png") as tmp:
                Image.fromarray(img).save(tmp, format="PNG")
            return path

        def done(p):
            self.statusBar().showMessage(f"wrote {p}", 5000)
            if on_done:
                on_done(p)

        # one short write, not stopped by Cancel (as the exports)
        return self.runner.start(write, f"Saving {path.name}", on_done=done, on_error=self.show_error,
                                 cancellable=False)

    def _ask_strip(self) -> None:
        if not self.interp.ready():
            self.show_error("set A and B first (Explore ▸ Set A / Set B), and let them be encoded")
            return
        folder = QtWidgets.QFileDialog.getExistingDirectory(
            self, "Folder for the strip (a new subfolder is made in it)", self.last_folder())
        if folder:
            self.interp.export_strip(folder, on_done=lambda ps: self.statusBar().showMessage(
                f"wrote {len(ps) - 1} frames and {ps[-1].name} in {ps[-1].parent}", 8000), on_error=self.show_error)

    def _ask_samples(self) -> None:
        if not self.session.samples:
            return
        folder = QtWidgets.QFileDialog.getExistingDirectory(
            self, "Folder for the samples (a new subfolder is made in it)", self.last_folder())
        if folder:
            n = len(self.session.samples)
            self.sampling.export_samples(folder, on_done=lambda p: self.statusBar().showMessage(
                f"wrote {n} samples in {p}", 8000), on_error=self.show_error)

    # --- life cycle --------------------------------------------------------------------------
    def closeEvent(self, event) -> None:
        self._closing = True
        self.interp.shutdown()
        self.settings.setValue("window/size", self.size())
        self.settings.setValue("window/pos", self.pos())
        self.settings.setValue("window/state", self.saveState())
        self.settings.sync()
        self.runner.shutdown()
        self.viewports.close()
        if sys.excepthook == self._slot_exception:
            sys.excepthook = self._previous_excepthook
        super().closeEvent(event)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="grass-studio", description="GRASS Studio")
    parser.add_argument("path", nargs="?",
                        help="a GRASS folder, trainingData .mat or native .npz data set (default: the shipped one)")
    parser.add_argument("--model", help="autoencoder checkpoint (default: the shipped assets/ae.pt)")
    parser.add_argument("--check", action="store_true",
                        help="start-up check: open the data set and model, draw the first shape, print one "
                             "line (seconds since launch, shapes, model) and exit; status 1 on an error")
    args = parser.parse_args(argv)
    t0 = time.time()
    app = QtWidgets.QApplication.instance() or QtWidgets.QApplication(sys.argv[:1])
    app.setOrganizationName(ORG)
    app.setApplicationName(APP)
    if args.path:
        path = args.path
    else:
        from core.assets import DEFAULT_DATASET

        path = DEFAULT_DATASET  # a missing file comes back as a dialog with the command to make it
    win = MainWindow(model_path=args.model, path=path)
    status = {"rc": 0}
    if args.check:
        def ready():
            s = win.session
            if s.current is not None and s.studio is not None and not win._closing:
                win.viewports.plotter.render()
                print(f"shown {time.time() - t0:.3f} s after launch: {len(s.dataset)} shapes, "
                      f"{s.current.name}, model {s.studio.path}", flush=True)
                win.close()

        def failed(message):
            print(f"error: {message}", file=sys.stderr, flush=True)
            status["rc"] = 1
            win.close()

        win.session.current_changed.connect(lambda _s: ready())
        win.model_loaded.connect(lambda _s: ready())
        win.runner.changed.connect(ready)
        win.error_shown.connect(failed)
    win.show()
    rc = app.exec()
    return status["rc"] or rc


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
