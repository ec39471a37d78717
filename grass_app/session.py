"""The app's state: one QObject that holds the data set, the model, what is shown, the selected
hierarchy node, the interpolation end points A and B and t, and the samples and imports.

Views take the session in their constructor, subscribe to its signals and change it only through
its methods (napari's model/view split). Work here is short (one decode, one mesh rebuild);
everything longer runs in the window's workers and hands its result to a method here.
"""
from __future__ import annotations

from collections import OrderedDict

import numpy as np
from PySide6 import QtCore

from core.dataset import DataSet
from core.errors import GrassError, ModelNotReadyError
from core.studio import Structure, Studio, shape_structure


class Session(QtCore.QObject):
    model_changed = QtCore.Signal()
    dataset_changed = QtCore.Signal()
    current_changed = QtCore.Signal(object)  # Structure or None
    node_selected = QtCore.Signal(object)  # node key (int) or None
    ab_changed = QtCore.Signal()
    t_changed = QtCore.Signal(float)
    samples_changed = QtCore.Signal()
    imported_changed = QtCore.Signal()
    display_changed = QtCore.Signal()  # color mode or grouping depth
    error = QtCore.Signal(str)  # a problem the user should see (the window shows a dialog)

    CACHE = 64

    def __init__(self, parent=None):
        super().__init__(parent)
        self.studio: Studio | None = None
        self.dataset: DataSet | None = None
        self.current: Structure | None = None
        self.selected_node: int | None = None
        self.a: Structure | None = None
        self.b: Structure | None = None
        self.t = 0.0
        self.samples: list[Structure] = []
        self.imported: list[Structure] = []
        self.color_mode = "part"  # or "label"
        self.group_depth = 1
        self._cache: OrderedDict[int, Structure] = OrderedDict()
        #: why there is no model, once every request to load one has failed (None: loading, or loaded)
        self.model_error: str | None = None
        self._end_generation = {"a": 0, "b": 0}  # counts the times A and B were set

    # --- model and data set ------------------------------------------------------------------
    def model_missing_text(self) -> str:
        """What a control that needs the model says while there is none."""
        if self.model_error is not None:
            return "needs a model: none could be loaded; load one with File → Load model… (Ctrl+M)"
        return "needs the model: it is loading"

    def set_model_error(self, message: str) -> None:
        """Every request to load a model failed and none is loaded: say so instead of "loading"."""
        if self.studio is None:
            self.model_error = message
            self.model_changed.emit()
            self.ab_changed.emit()

    def clear_model_error(self) -> None:
        if self.model_error is not None:
            self.model_error = None
            self.model_changed.emit()
            self.ab_changed.emit()

    def set_studio(self, studio: Studio) -> None:
        """A new model: codes of shapes are re-encoded on demand; samples and decoded structures
        belong to the old model and are dropped."""
        self.studio = studio
        self.model_error = None
        self._cache.clear()
        for s in [self.a, self.b, self.current, *self.imported]:
            if s is not None and s.source in ("dataset", "imported"):
                s.code, s.code_fitted = None, False  # codes belong to the model that made them
        if self.a is not None and self.a.source in ("sample", "decoded"):
            self.a = None
        if self.b is not None and self.b.source in ("sample", "decoded"):
            self.b = None
        self.set_samples([])
        self.model_changed.emit()
        self.ab_changed.emit()
        if self.current is not None and self.current.source in ("sample", "decoded"):
            self.set_current(None)

    def set_dataset(self, ds: DataSet) -> None:
        """A new data set: its shapes replace the old ones'; an end point A or B that was one of
        them goes, a sample or an imported shape stays (it is no shape of either data set)."""
        self.dataset = ds
        self._cache.clear()
        if self.a is not None and self.a.source == "dataset":
            self.a = None
        if self.b is not None and self.b.source == "dataset":
            self.b = None
        self.ab_changed.emit()
        self.dataset_changed.emit()
        self.set_current(None)

    # --- what is shown -----------------------------------------------------------------------
    def structure_at(self, index: int) -> Structure:
        """The data set's shape ``index`` as a Structure (cached; meshes rebuilt on first use)."""
        if index in self._cache:
            self._cache.move_to_end(index)
            return self._cache[index]
        s = shape_structure(self.dataset[index], index=index)
        self._cache[index] = s
        while len(self._cache) > self.CACHE:
            self._cache.popitem(last=False)
        return s

    def cached(self, index: int) -> bool:
        return index in self._cache

    def adopt(self, ds: DataSet, index: int, s: Structure) -> None:
        """Keep a structure built off the GUI thread (the browser's prefetch) for ``ds``'s shape
        ``index``, unless that data set has been replaced meanwhile or the shape is cached."""
        if ds is not self.dataset or index in self._cache:
            return
        self._cache[index] = s
        self._cache.move_to_end(index, last=False)  # a guess: the first to go when room is needed
        while len(self._cache) > self.CACHE:
            self._cache.popitem(last=False)

    def show_index(self, index: int) -> None:
        if self.dataset is None or not 0 <= index < len(self.dataset):
            self.set_current(None)
            return
        try:
            s = self.structure_at(index)
        except GrassError as e:  # e.g. a shape stored without a hierarchy
            self.set_current(None)
            self.error.emit(str(e))
            return
        self.set_current(s)

    def set_current(self, s: Structure | None) -> None:
        self.current = s
        self.selected_node = None
        self.current_changed.emit(s)
        self.node_selected.emit(None)

    def replace_current(self, s: Structure) -> None:
        """Show ``s`` in place of the structure on screen: a copy of it with more to show (part
        meshes synthesised for it) keeps the node selected, when the hierarchy is the same."""
        key = self.selected_node if self.current is not None and s.hierarchy is self.current.hierarchy else None
        self.set_current(s)
        if key is not None:
            self.select_node(key)

    def select_node(self, key: int | None) -> None:
        if self.current is None or (key is not None and key not in self.current.view.nodes):
            key = None
        if key == self.selected_node:
            return
        self.selected_node = key
        self.node_selected.emit(key)

    def set_color_mode(self, mode: str) -> None:
        if mode not in ("part", "label"):
            raise ValueError(mode)
        self.color_mode = mode
        self.display_changed.emit()

    def set_group_depth(self, depth: int) -> None:
        self.group_depth = max(0, int(depth))
        self.display_changed.emit()

    # --- codes, interpolation ----------------------------------------------------------------
    def code_of(self, s: Structure) -> np.ndarray:
        """The structure's root code, encoding it now if needed (a few milliseconds)."""
        if s.code is None:
            if self.studio is None:
                if self.model_error is not None:
                    raise ModelNotReadyError("no model is loaded (the last one could not be loaded): load one with "
                                             "File → Load model… (Ctrl+M)")
                raise ModelNotReadyError("the model is still loading; try again in a moment")
            s.code = self.studio.encode([s.hierarchy])[0]
        return s.code

    def set_a(self, s: Structure | None = None) -> None:
        """Make ``s`` (default: the structure on screen) end point A."""
        self._set_end("a", s)

    def set_b(self, s: Structure | None = None) -> None:
        """Make ``s`` (default: the structure on screen) end point B."""
        self._set_end("b", s)

    def end_generation(self, which: str) -> int:
        """How many times end point ``which`` ("a" or "b") has been set: a request that started
        before the last change of it is stale."""
        return self._end_generation[which]

    def _set_end(self, which: str, s: Structure | None) -> None:
        s = s or self.current
        if s is None:
            return
        self.code_of(s)
        self._end_generation[which] += 1
        setattr(self, which, s)
        self.t = 0.0  # a new end point: the slider starts again at A
        self.ab_changed.emit()
        self.t_changed.emit(self.t)

    def can_interpolate(self) -> bool:
        return self.studio is not None and self.a is not None and self.b is not None

    def set_t(self, t: float) -> None:
        """Move along the A–B line: decode (1 − t)·z_A + t·z_B and show it."""
        self.t = float(min(max(t, 0.0), 1.0))
        self.t_changed.emit(self.t)
        if not self.can_interpolate():
            return
        s = self.studio.interpolate(self.code_of(self.a), self.code_of(self.b), [self.t])[0]
        s.name = f"{self.a.name} to {self.b.name}, t = {self.t:.2f}"
        self.set_current(s)

    # --- samples and imports -----------------------------------------------------------------
    def set_samples(self, samples: list[Structure]) -> None:
        self.samples = list(samples)
        self.samples_changed.emit()

    def add_imported(self, s: Structure) -> None:
        self.imported.append(s)
        self.imported_changed.emit()
        self.set_current(s)
