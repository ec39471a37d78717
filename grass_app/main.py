"""GRASS Studio main window (first version: open a data set, browse shapes, view their boxes).

Loading runs in a QThreadPool worker; errors from core come back as a dialog and never take
the window down.
"""
from __future__ import annotations

import argparse
import sys
import traceback
from pathlib import Path

from PySide6 import QtCore, QtWidgets

from core.dataset import DataSet
from core.errors import GrassError
from core.render import box_polydata, color


class _Signals(QtCore.QObject):
    finished = QtCore.Signal(object)
    failed = QtCore.Signal(str)


class LoadWorker(QtCore.QRunnable):
    """Loads a data set off the Qt thread; emits ``finished(DataSet)`` or ``failed(message)``."""

    def __init__(self, path: str):
        super().__init__()
        self.path = path
        self.signals = _Signals()

    def run(self) -> None:
        from core.formats import load_dataset

        try:
            ds = load_dataset(self.path)
        except GrassError as e:
            self.signals.failed.emit(str(e))
        except Exception as e:  # never let an exception escape into Qt
            self.signals.failed.emit(f"unexpected error while loading {self.path}: {e}\n\n{traceback.format_exc()}")
        else:
            self.signals.finished.emit(ds)


class MainWindow(QtWidgets.QMainWindow):
    dataset_loaded = QtCore.Signal(object)
    load_failed = QtCore.Signal(str)

    def __init__(self, parent=None):
        super().__init__(parent)
        from pyvistaqt import QtInteractor

        self.setWindowTitle("GRASS Studio")
        self.resize(1100, 700)
        self.dataset: DataSet | None = None
        self.error_dialog: QtWidgets.QMessageBox | None = None
        self._pool = QtCore.QThreadPool(self)

        splitter = QtWidgets.QSplitter(self)
        self.shape_list = QtWidgets.QListWidget(splitter)
        self.shape_list.currentRowChanged.connect(self.show_shape)
        self.plotter = QtInteractor(splitter)
        self.plotter.set_background("white")
        splitter.addWidget(self.shape_list)
        splitter.addWidget(self.plotter.interactor)
        splitter.setStretchFactor(1, 3)
        self.setCentralWidget(splitter)

        self.progress = QtWidgets.QProgressBar(self)
        self.progress.setRange(0, 0)
        self.progress.setMaximumWidth(160)
        self.progress.hide()
        self.statusBar().addPermanentWidget(self.progress)

        menu = self.menuBar().addMenu("&File")
        act = menu.addAction("Open GRASS &folder…")
        act.triggered.connect(self._ask_folder)
        act = menu.addAction("&Open data set file…")
        act.setShortcut("Ctrl+O")
        act.triggered.connect(self._ask_file)
        menu.addSeparator()
        act = menu.addAction("&Quit")
        act.setShortcut("Ctrl+Q")
        act.triggered.connect(self.close)

    # --- loading ---------------------------------------------------------------------------
    def _ask_folder(self) -> None:
        path = QtWidgets.QFileDialog.getExistingDirectory(self, "Open GRASS folder")
        if path:
            self.open_path(path)

    def _ask_file(self) -> None:
        path, _ = QtWidgets.QFileDialog.getOpenFileName(
            self, "Open data set", "", "Data sets (*.npz *.mat);;All files (*)")
        if path:
            self.open_path(path)

    def open_path(self, path: str | Path) -> None:
        """Load a data set in a worker; the window stays responsive."""
        worker = LoadWorker(str(path))
        worker.signals.finished.connect(self._on_loaded)
        worker.signals.failed.connect(self._on_failed)
        self.progress.show()
        self.statusBar().showMessage(f"Loading {path} …")
        self._pool.start(worker)

    def _on_loaded(self, ds: DataSet) -> None:
        self.progress.hide()
        self.set_dataset(ds)
        self.dataset_loaded.emit(ds)

    def _on_failed(self, message: str) -> None:
        self.progress.hide()
        self.statusBar().showMessage("Could not open the data set", 5000)
        self.show_error(message)
        self.load_failed.emit(message)

    def show_error(self, message: str) -> None:
        box = QtWidgets.QMessageBox(QtWidgets.QMessageBox.Icon.Warning, "GRASS Studio", message,
                                    QtWidgets.QMessageBox.StandardButton.Ok, self)
        box.setWindowModality(QtCore.Qt.WindowModality.WindowModal)
        box.open()  # not exec(): the event loop keeps running
        self.error_dialog = box

    def set_dataset(self, ds: DataSet) -> None:
        self.dataset = ds
        self.shape_list.clear()
        for s in ds.shapes:
            label = s.name if not s.subclass else f"{s.name}  ({s.subclass})"
            self.shape_list.addItem(label)
        self.statusBar().showMessage(f"{ds.name}: {len(ds)} shapes", 5000)
        if len(ds):
            self.shape_list.setCurrentRow(0)

    # --- viewing ---------------------------------------------------------------------------
    def show_shape(self, row: int) -> None:
        self.plotter.clear_actors()
        if self.dataset is None or not 0 <= row < len(self.dataset):
            self.plotter.render()
            return
        shape = self.dataset[row]
        if shape.hierarchy is None:
            boxes = [(b, i) for i, b in enumerate(shape.part_boxes())]
        else:
            boxes = [(e.box, e.leaf) for e in shape.hierarchy.expand()]
        for box, leaf in boxes:
            self.plotter.add_mesh(box_polydata(box), color=color(leaf), opacity=0.85,
                                  show_edges=True, edge_color="black", reset_camera=False)
        self.plotter.view_vector((1.0, 0.8, 1.6), viewup=(0.0, 1.0, 0.0))  # 3/4 view, +y up
        self.plotter.reset_camera()
        self.plotter.render()

    def box_actor_count(self) -> int:
        return len(self.plotter.actors)

    def closeEvent(self, event) -> None:
        self._pool.waitForDone(5000)
        self.plotter.close()
        super().closeEvent(event)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="grass-studio", description="GRASS Studio")
    parser.add_argument("path", nargs="?",
                        help="a GRASS folder, trainingData .mat or native .npz data set (default: the shipped one)")
    args = parser.parse_args(argv)
    app = QtWidgets.QApplication.instance() or QtWidgets.QApplication(sys.argv[:1])
    win = MainWindow()
    win.show()
    if args.path:
        win.open_path(args.path)
    else:
        from core.assets import DEFAULT_DATASET

        win.open_path(DEFAULT_DATASET)  # a missing file comes back as a dialog with the command to make it
    return app.exec()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
