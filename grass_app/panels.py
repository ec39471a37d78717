"""Side and bottom panels: the hierarchy tree, display options, interpolation and sampling."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from PySide6 import QtCore, QtGui, QtWidgets

from core.studio import Structure

from .session import Session
from .thumbs import paint_boxes, paint_meshes, paint_structure, structure_colors
from .workers import TaskRunner

ROLE_NODE = QtCore.Qt.ItemDataRole.UserRole + 2


class HierarchyPanel(QtWidgets.QWidget):
    """A tree of BOX / ADJ / SYM nodes (symmetry kind and order shown) and display options."""

    def __init__(self, session: Session, parent=None):
        super().__init__(parent)
        self.session = session
        layout = QtWidgets.QVBoxLayout(self)
        layout.setContentsMargins(2, 2, 2, 2)
        self.title = QtWidgets.QLabel("no shape")
        self.title.setWordWrap(True)
        layout.addWidget(self.title)
        self.tree = QtWidgets.QTreeWidget()
        self.tree.setHeaderLabels(["node", "#"])
        self.tree.headerItem().setToolTip(1, "boxes under the node, symmetry copies included")
        header = self.tree.header()
        header.setStretchLastSection(False)
        header.setSectionResizeMode(0, QtWidgets.QHeaderView.ResizeMode.ResizeToContents)
        header.setSectionResizeMode(1, QtWidgets.QHeaderView.ResizeMode.ResizeToContents)
        self.tree.setMinimumWidth(260)
        layout.addWidget(self.tree)
        form = QtWidgets.QFormLayout()
        self.color_mode = QtWidgets.QComboBox()
        self.color_mode.addItems(["by part", "by semantic label"])
        self.depth = QtWidgets.QSpinBox()
        self.depth.setRange(0, 30)
        self.depth.setValue(session.group_depth)
        self.depth.setToolTip("boxes in the hierarchy view share a colour when they share an ancestor at this depth")
        form.addRow("Shape colours", self.color_mode)
        form.addRow("Group at depth", self.depth)
        layout.addLayout(form)
        self.items: dict[int, QtWidgets.QTreeWidgetItem] = {}
        self.tree.itemSelectionChanged.connect(self._on_tree_selection)
        self.color_mode.currentIndexChanged.connect(
            lambda i: session.set_color_mode("part" if i == 0 else "label"))
        self.depth.valueChanged.connect(session.set_group_depth)
        session.current_changed.connect(self.rebuild)
        session.node_selected.connect(self._on_node)

    def rebuild(self, s: Structure | None) -> None:
        self.tree.blockSignals(True)
        self.tree.clear()
        self.items = {}
        if s is None:
            self.title.setText("no shape")
            self.tree.blockSignals(False)
            return
        v = s.view
        self.title.setText(f"<b>{s.name}</b><br>{len(v)} boxes, {len(v.nodes)} nodes, depth {v.max_depth()}")
        counts: dict[int, int] = {}
        for p in v.paths:
            for k in p:
                counts[k] = counts.get(k, 0) + 1
        stack = [(v.root, None)]
        while stack:
            k, parent = stack.pop()
            info = v.nodes[k]
            text = info.label()
            if info.part is not None and s.labels and 0 <= info.part < len(s.labels):
                text = f"BOX  {s.labels[info.part]}  (part {info.part})"
            it = QtWidgets.QTreeWidgetItem([text, str(counts.get(k, 0))])
            it.setData(0, ROLE_NODE, k)
            if parent is None:
                self.tree.addTopLevelItem(it)
            else:
                parent.addChild(it)
            self.items[k] = it
            for c in reversed(info.children):
                stack.append((c, it))
        self.tree.expandAll()
        self.tree.blockSignals(False)

    def _on_tree_selection(self) -> None:
        sel = self.tree.selectedItems()
        self.session.select_node(int(sel[0].data(0, ROLE_NODE)) if sel else None)

    def _on_node(self, key) -> None:
        self.tree.blockSignals(True)
        self.tree.clearSelection()
        if key is not None and key in self.items:
            self.items[key].setSelected(True)
            self.tree.scrollToItem(self.items[key])
        self.tree.blockSignals(False)

    def select_key(self, key: int) -> None:
        self.tree.setCurrentItem(self.items[key])


class InterpolationPanel(QtWidgets.QWidget):
    """A and B end points, a slider over t, play / loop, and export of the in-between strip."""

    STEPS = 1000
    REST_MS = 300  # the slider still this long: the structure shown gets part geometry (in a worker)
    export_requested = QtCore.Signal()  # the window asks for a folder, then calls export_strip
    ready_changed = QtCore.Signal()  # whether the slider, Play and the strip can work (ready())

    def __init__(self, session: Session, runner: TaskRunner, parent=None):
        super().__init__(parent)
        self.session = session
        self.runner = runner
        grid = QtWidgets.QGridLayout(self)
        self.set_a_btn = QtWidgets.QPushButton("Set A ← current")
        self.set_b_btn = QtWidgets.QPushButton("Set B ← current")
        self.a_label = QtWidgets.QLabel("A: —")
        self.b_label = QtWidgets.QLabel("B: —")
        grid.addWidget(self.set_a_btn, 0, 0)
        grid.addWidget(self.a_label, 0, 1)
        grid.addWidget(self.set_b_btn, 1, 0)
        grid.addWidget(self.b_label, 1, 1)
        self.slider = QtWidgets.QSlider(QtCore.Qt.Orientation.Horizontal)
        self.slider.setRange(0, self.STEPS)
        self.slider.setEnabled(False)
        self.t_label = QtWidgets.QLabel("t = 0.00")
        grid.addWidget(self.slider, 2, 0, 1, 2)
        grid.addWidget(self.t_label, 2, 2)
        row = QtWidgets.QHBoxLayout()
        self.play_btn = QtWidgets.QPushButton("Play")
        self.play_btn.setCheckable(True)
        self.play_btn.setEnabled(False)
        self.loop = QtWidgets.QCheckBox("Loop")
        self.loop.setChecked(True)
        self.frames = QtWidgets.QSpinBox()
        self.frames.setRange(2, 200)
        self.frames.setValue(8)
        self.frames.setPrefix("frames: ")
        self.export_btn = QtWidgets.QPushButton("Export strip…")
        self.export_btn.setEnabled(False)
        self.geometry = QtWidgets.QCheckBox("part geometry at rest")
        self.geometry.setChecked(True)
        self.geometry.setEnabled(False)
        for w in (self.play_btn, self.loop, self.frames, self.export_btn, self.geometry):
            row.addWidget(w)
        row.addStretch(1)
        grid.addLayout(row, 3, 0, 1, 3)
        grid.setColumnStretch(1, 1)
        grid.setRowStretch(4, 1)  # keep the controls together at the top
        self.timer = QtCore.QTimer(self)
        self.timer.setInterval(33)
        self.timer.timeout.connect(self._tick)
        self._direction = 1
        # the slider decodes boxes live (a frame's work); once it rests, a worker synthesises the
        # structure's part geometry (tens of milliseconds) and it replaces the boxes on screen
        self._rest = QtCore.QTimer(self)
        self._rest.setSingleShot(True)
        self._rest.setInterval(self.REST_MS)
        self._rest.timeout.connect(self._synthesize_rest)
        self._geo_task = None
        self._closed = False
        self.geometry.toggled.connect(lambda _on: self._restart_rest())

        self.set_a_btn.clicked.connect(lambda: self._guard(lambda: self.set_end("a")))
        self.set_b_btn.clicked.connect(lambda: self._guard(lambda: self.set_end("b")))
        self.export_btn.clicked.connect(self.export_requested.emit)
        for b in (self.set_a_btn, self.set_b_btn):
            b.setEnabled(False)
            b.setToolTip("needs the model: it is loading")
        session.current_changed.connect(self._on_current)
        self.slider.valueChanged.connect(lambda v: self._guard(lambda: session.set_t(v / self.STEPS)))
        self.play_btn.toggled.connect(self.play)
        session.ab_changed.connect(self._on_ab)
        session.model_changed.connect(self._on_ab)
        session.t_changed.connect(self._on_t)
        session.t_changed.connect(lambda _t: self._restart_rest())
        self.error = None  # set by the window: a callable that shows a message
        self._fitting: set[tuple[int, int]] = set()  # (id(end point), id(studio)) fits in flight
        # "a" / "b" → (the structure whose code is on its way, the end's generation then, request token)
        self._encoding: dict[str, tuple[Structure, int, object]] = {}

    def set_end(self, which: str, st: Structure | None = None) -> None:
        """Set A or B (``which``) to ``st`` (default: the structure on screen). One that has no
        code yet is encoded in a worker (tens of milliseconds while other workers run: not on this
        thread) and becomes the end point when its code arrives; the label says so meanwhile. The
        newest request wins, whichever way the end point was set (Session.end_generation); a
        request whose shape's data set was replaced meanwhile is dropped; one overtaken by a new
        model is encoded again with it."""
        s = self.session
        st = st or s.current
        if st is None:
            return
        setter = s.set_a if which == "a" else s.set_b
        if st.code is not None or s.studio is None:  # nothing to compute (or no model: say why)
            self._encoding.pop(which, None)
            setter(st)
            return
        studio, ds, gen, token = s.studio, s.dataset, s.end_generation(which), object()
        self._encoding[which] = (st, gen, token)
        self._on_ab()

        def work(ctx):
            return studio.encode([st.hierarchy])[0]

        def mine() -> bool:
            e = self._encoding.get(which)
            if e is None or e[2] is not token:
                return False  # a newer request, or the end point was set another way
            del self._encoding[which]
            return True

        def done(z):
            if not mine():
                return
            if s.end_generation(which) != gen or (st.source == "dataset" and s.dataset is not ds):
                self._on_ab()  # set another way meanwhile, or its data set is gone
            elif s.studio is not studio:  # another model meanwhile: its codes are other codes
                if s.studio is not None:
                    self.set_end(which, st)
                else:
                    self._on_ab()
            else:
                if st.code is None:
                    st.code = z
                setter(st)

        def failed(message):
            if mine():
                self._on_ab()
                if self.error:
                    self.error(message)

        self.runner.start(work, f"Encoding {st.name}", on_done=done, on_error=failed, quick=True, quiet=True,
                          cancellable=False)

    def _guard(self, fn) -> None:
        try:
            fn()
        except Exception as e:  # e.g. the model is still loading, a code that cannot decode
            self.play(False)  # never one dialog per frame
            if self.error:
                self.error(str(e))

    def _on_current(self, s) -> None:
        if s is None or s.source != "decoded":
            self.play(False)  # the user picked something else: stop moving along A–B

    def _on_ab(self) -> None:
        s = self.session
        for b in (self.set_a_btn, self.set_b_btn):
            b.setEnabled(s.studio is not None)
            b.setToolTip("" if s.studio is not None else s.model_missing_text())
        for which, end, label in (("a", s.a, self.a_label), ("b", s.b, self.b_label)):
            pending = self._encoding.get(which)
            if pending is not None and pending[1] != s.end_generation(which):
                del self._encoding[which]  # set another way since (a sample's → A): that one wins
                pending = None
            text = f"{which.upper()}: {end.name}" if end else f"{which.upper()}: —"
            label.setText(f"{which.upper()}: {pending[0].name} (encoding…)" if pending is not None else text)
        ok = self.ready()
        for w in (self.slider, self.play_btn, self.export_btn):
            w.setEnabled(ok)
        geo = s.studio is not None and s.studio.geometry is not None
        self.geometry.setEnabled(geo)
        self.geometry.setToolTip("when the slider rests, give the structure on screen part meshes synthesised by "
                                 "the part geometry networks (§6); the exported strip's frames get them too"
                                 if geo else
                                 f"no part geometry for this model: {s.studio.geometry_error}"
                                 if s.studio is not None and s.studio.geometry_error else
                                 "no part geometry networks are loaded for this model")
        if not ok:
            self.play(False)
        self.ready_changed.emit()
        self._fit_ends()

    def ready(self) -> bool:
        """A and B are set and no new end point is on its way (not the old pair meanwhile)."""
        return self.session.can_interpolate() and not self._encoding

    def _fit_ends(self) -> None:
        """Data-set end points (and imported ones, after another model is loaded) start with the
        encoder's latent mean; fit their codes to their
        shapes (Studio.refined_codes, a few hundred ms) in a worker, so that t = 0 and t = 1 decode
        close to A and B. When a fit lands while the slider is in use, the strip is decoded again
        at the same t."""
        s = self.session
        studio = s.studio
        if studio is None:
            return
        for st in (s.a, s.b):
            key = (id(st), id(studio))
            if st is None or st.source not in ("dataset", "imported") or st.code_fitted or key in self._fitting:
                continue
            self._fitting.add(key)

            def work(ctx, st=st, studio=studio):
                return studio.refined_codes([st.hierarchy], check=ctx.check)[0]

            def done(z, st=st, studio=studio, key=key):
                self._fitting.discard(key)
                if self.session.studio is not studio:
                    return  # another model was loaded meanwhile: its codes are other codes
                st.code, st.code_fitted = z, True
                cur = self.session.current
                if (st is self.session.a or st is self.session.b) and cur is not None and cur.source == "decoded" \
                        and self.session.can_interpolate():
                    self.session.set_t(self.session.t)

            def failed(msg, key=key):
                self._fitting.discard(key)
                if self.error:
                    self.error(msg)

            self.runner.start(work, f"Fitting the code of {st.name}", on_done=done, on_error=failed,
                              on_cancel=lambda key=key: self._fitting.discard(key))

    def _restart_rest(self) -> None:
        """t moved (or the option changed): drop a synthesis on its way and wait for rest again."""
        if self._geo_task is not None:
            self._geo_task.cancel()
            self._geo_task = None
        self._rest.stop()
        if self.geometry.isEnabled() and self.geometry.isChecked() and not self._closed:
            self._rest.start()

    def shutdown(self) -> None:
        """The window closes: stop playing, and start no synthesis any more."""
        self._closed = True
        self.play(False)
        self._rest.stop()
        if self._geo_task is not None:
            self._geo_task.cancel()
            self._geo_task = None

    def _synthesize_rest(self) -> None:
        s, studio = self.session.current, self.session.studio
        if s is None or s.source != "decoded" or s.has_geometry or studio is None or studio.geometry is None \
                or self.timer.isActive() or not self.geometry.isChecked():
            return

        def work(ctx):
            return studio.with_geometry([s], check=ctx.check)[0]

        def done(g):
            if self._geo_task is task:
                self._geo_task = None
            if self.session.current is s:  # still the structure on screen: its parts replace its boxes
                self.session.replace_current(g)

        def failed(message):
            if self._geo_task is task:
                self._geo_task = None
            self.geometry.setChecked(False)  # said once, not again at every rest
            if self.error:
                self.error(f"part geometry at rest is off: {message}")

        # quiet: background work, no progress bar, and not what Cancel stops
        task = self._geo_task = self.runner.start(work, "Part geometry of the interpolated structure",
                                                  on_done=done, on_error=failed, quiet=True)

    def _on_t(self, t: float) -> None:
        self.t_label.setText(f"t = {t:.2f}")
        v = int(round(t * self.STEPS))
        if self.slider.value() != v:
            self.slider.blockSignals(True)
            self.slider.setValue(v)
            self.slider.blockSignals(False)

    def play(self, on: bool) -> None:
        on = bool(on) and self.ready()
        if self.play_btn.isChecked() != on:
            self.play_btn.setChecked(on)
            return
        self.play_btn.setText("Pause" if on else "Play")
        if on and self.ready():
            self.timer.start()
        elif self.timer.isActive():
            self.timer.stop()
            self._restart_rest()  # the frame it stopped on gets its geometry

    def _tick(self) -> None:
        step = 10 * self._direction
        v = self.slider.value() + step
        if v > self.STEPS or v < 0:
            if not self.loop.isChecked():
                self.play(False)
                return
            self._direction = -self._direction  # ping-pong A → B → A
            v = min(max(v, 0), self.STEPS)
        self.slider.setValue(v)

    def export_strip(self, folder: str | Path, on_done=None, on_error=None):
        """Write N frames (PNG) and an animated GIF of the strip A → B, in a worker, into a new
        subfolder of ``folder`` (``strip``, else ``strip-2``, ``strip-3``, …): nothing already in
        ``folder`` is touched. The subfolder is filled under a hidden name and renamed when
        complete, so a cancel or an error leaves no part of it. With "part geometry" ticked (and
        networks loaded) the frames draw part meshes synthesised for each structure, else boxes."""
        s = self.session
        za, zb = s.code_of(s.a), s.code_of(s.b)
        n = self.frames.value()
        studio = s.studio
        folder = Path(folder)
        meshes = self.geometry.isEnabled() and self.geometry.isChecked() and studio.geometry is not None

        def work(ctx):
            from PIL import Image

            from core.atomic import AtomicFolder
            from core.errors import GrassWriteError

            structs = studio.interpolate(za, zb, np.linspace(0.0, 1.0, n))
            with AtomicFolder(folder, ["strip"] + [f"strip-{k}" for k in range(2, 10_000)]) as f:
                names = []
                for i, st in enumerate(structs):
                    ctx.check()
                    img = paint_frame(st, studio if meshes else None, 320, ctx.check)
                    names.append(f"frame_{i:03d}.png")
                    data = QtCore.QByteArray()
                    buf = QtCore.QBuffer(data)
                    buf.open(QtCore.QIODevice.OpenModeFlag.WriteOnly)
                    if not img.save(buf, "PNG"):
                        raise GrassWriteError(f"frame {i + 1} of the strip could not be encoded as PNG")
                    buf.close()
                    try:  # (written by Python, so that a refusal says why: a full disk, a folder gone)
                        (f.stage / names[-1]).write_bytes(data.data())
                    except OSError as e:
                        raise GrassWriteError(f"{folder}: the strip could not be written ({e.strerror or e})") from None
                    ctx.progress(i + 1, n + 1, "frames")
                frames = [Image.open(f.stage / x).convert("P", palette=Image.Palette.ADAPTIVE) for x in names]
                try:
                    frames[0].save(f.stage / "strip.gif", save_all=True, append_images=frames[1:] + frames[-2:0:-1],
                                   duration=120, loop=0)
                finally:
                    for x in frames:
                        x.close()
                ctx.check()
            return [f.path / x for x in names] + [f.path / "strip.gif"]

        return self.runner.start(work, "Exporting the strip", on_done=on_done, on_error=on_error)


def paint_frame(st: Structure, studio=None, size: int = 320, check=None) -> QtGui.QImage:
    """One picture of a structure for a strip: its boxes, or, given a Studio with part geometry
    networks, the part meshes they synthesise for it, coloured as its boxes would be."""
    if studio is None:
        return paint_boxes(st.view.boxes, structure_colors(st), size)
    g = studio.with_geometry([st], check=check)[0]
    if g.parts is st.parts and st.parts is not None:  # meshes in part order: as any thumbnail
        return paint_structure(g, size)
    return paint_meshes(g.meshes, structure_colors(st), size)  # one per expanded box (decoded): its box's colour


class SamplingPanel(QtWidgets.QWidget):
    """Sample codes from the generative model (seed, spread, count) into a thumbnail gallery."""

    sampled = QtCore.Signal()
    export_requested = QtCore.Signal()  # the window asks for a folder, then calls export_samples

    def __init__(self, session: Session, runner: TaskRunner, parent=None):
        super().__init__(parent)
        self.session = session
        self.runner = runner
        layout = QtWidgets.QVBoxLayout(self)
        row = QtWidgets.QHBoxLayout()
        self.seed = QtWidgets.QSpinBox()
        self.seed.setRange(0, 2**31 - 1)
        self.seed.setPrefix("seed ")
        self.spread = QtWidgets.QDoubleSpinBox()
        self.spread.setRange(0.0, 5.0)
        self.spread.setSingleStep(0.1)
        self.spread.setValue(1.0)
        self.spread.setPrefix("spread ")
        self.spread.setToolTip("standard deviation of the latent codes: 1 is the VAE prior N(0, I); smaller "
                               "values stay nearer the mean structure, larger ones explore further")
        self.count = QtWidgets.QSpinBox()
        self.count.setRange(1, 200)
        self.count.setValue(16)
        self.count.setPrefix("count ")
        self.geometry = QtWidgets.QCheckBox("part geometry")
        self.geometry.setChecked(True)
        self.geometry.setEnabled(False)
        self.sample_btn = QtWidgets.QPushButton("Sample")
        self.sample_btn.setEnabled(False)
        self.to_a = QtWidgets.QPushButton("→ A")
        self.to_b = QtWidgets.QPushButton("→ B")
        for b in (self.to_a, self.to_b):
            b.setEnabled(False)  # until a sample is picked
            b.setToolTip("make the picked sample end point " + b.text()[-1] + " of the interpolation")
        self.export_btn = QtWidgets.QPushButton("Export all…")
        self.export_btn.setEnabled(False)  # until there are samples
        self.export_btn.setToolTip("write every sample into a new folder: its parts (GLB, one node per part), its "
                                   "hierarchy (JSON) and all their codes (codes.npy), as grass export samples does")
        self.export_btn.clicked.connect(self.export_requested.emit)
        for w in (self.seed, self.spread, self.count, self.geometry, self.sample_btn, self.to_a, self.to_b,
                  self.export_btn):
            row.addWidget(w)
        row.addStretch(1)
        layout.addLayout(row)
        self.gallery = QtWidgets.QListWidget()
        self.gallery.setViewMode(QtWidgets.QListView.ViewMode.IconMode)
        self.gallery.setIconSize(QtCore.QSize(80, 80))
        self.gallery.setFlow(QtWidgets.QListView.Flow.LeftToRight)
        self.gallery.setMovement(QtWidgets.QListView.Movement.Static)
        self.gallery.setResizeMode(QtWidgets.QListView.ResizeMode.Adjust)
        self.gallery.setMinimumHeight(110)
        layout.addWidget(self.gallery)
        self.sample_btn.clicked.connect(self.sample)
        self.gallery.currentRowChanged.connect(self._on_pick)
        self.gallery.currentRowChanged.connect(lambda _row: self._update_send())
        self.gallery.itemClicked.connect(lambda it: self._on_pick(self.gallery.row(it)))
        self.to_a.clicked.connect(lambda: self._send(session.set_a))
        self.to_b.clicked.connect(lambda: self._send(session.set_b))
        session.model_changed.connect(self._on_model)
        session.samples_changed.connect(self._on_samples)
        session.current_changed.connect(self._on_current)
        self._task = None
        self.error = None  # set by the window
        self._on_model()

    def _on_model(self) -> None:
        studio = self.session.studio
        ok = studio is not None
        self.sample_btn.setEnabled(ok)
        self.sample_btn.setToolTip("" if ok else self.session.model_missing_text())
        geo = ok and studio.geometry is not None
        self.geometry.setEnabled(geo)
        self.geometry.setToolTip(
            "give each sampled box a part mesh synthesised by the part geometry networks (§6) from its place "
            "in the hierarchy" if geo else
            f"no part geometry for this model: {studio.geometry_error}" if ok and studio.geometry_error else
            "no part geometry networks are loaded for this model (grass train geometry --model CKPT writes them "
            "beside it)")

    def with_geometry(self) -> bool:
        """Whether samples get synthesised part meshes: asked for, and networks are loaded."""
        studio = self.session.studio
        return self.geometry.isChecked() and studio is not None and studio.geometry is not None

    def sample(self) -> None:
        studio = self.session.studio
        if studio is None:
            return
        if self._task is not None:
            self._task.cancel()
        seed, spread, count = self.seed.value(), self.spread.value(), self.count.value()
        geometry = self.with_geometry()

        def work(ctx):
            structs = studio.sample(count, seed, spread)
            if geometry:
                ctx.progress(0, count, "part geometry")
                structs = studio.with_geometry(structs, check=ctx.check)
            images = []
            for i, s in enumerate(structs):
                ctx.check()
                images.append(paint_structure(s, 80))  # (part meshes: 20 ms a thumbnail)
                ctx.progress(i + 1, count, "samples")
            return structs, images

        def done(result, studio=studio):
            if studio is not self.session.studio:
                return  # drawn by a model that has been replaced meanwhile
            structs, images = result
            self._images = images
            self.session.set_samples(structs)
            self.sampled.emit()

        def failed(message):
            if self.error:
                self.error(message)

        self._task = self.runner.start(work, f"Sampling {count} structures", on_done=done, on_error=failed)

    def _on_samples(self) -> None:
        self.gallery.blockSignals(True)
        self.gallery.clear()
        for s, img in zip(self.session.samples, getattr(self, "_images", [])):
            it = QtWidgets.QListWidgetItem(QtGui.QIcon(QtGui.QPixmap.fromImage(img)), s.name.split()[-1])
            it.setToolTip(f"{s.name}: {len(s.view)} boxes")
            self.gallery.addItem(it)
        self.gallery.blockSignals(False)
        self._update_send()
        self.export_btn.setEnabled(bool(self.session.samples))

    def export_samples(self, folder: str | Path, on_done=None, on_error=None):
        """Write the samples shown (:func:`core.export.export_structures`: per sample its part meshes
        — or boxes — as GLB and its hierarchy as JSON, and codes.npy) into a new subfolder of
        ``folder`` (``samples``, else ``samples-2``, …), in a worker; written whole or not at all,
        so an error leaves ``folder`` as it was. A second or two: not stopped by Cancel, as the
        window's other short exports (a late cancel would say "cancelled" of a folder written)."""
        from core.errors import GrassError
        from core.export import export_structures

        structs = list(self.session.samples)
        if not structs:
            raise GrassError("no samples to export: press Sample first")
        folder = Path(folder)
        names = ["samples"] + [f"samples-{k}" for k in range(2, 10_000)]

        def work(ctx):
            ctx.progress(0, len(structs), "writing the samples")
            return export_structures(folder, names, structs, "glb",
                                     progress=lambda d, t: ctx.progress(d, t, "writing the samples"))

        return self.runner.start(work, f"Exporting {len(structs)} samples", on_done=on_done, on_error=on_error,
                                 cancellable=False)

    def _on_current(self, s) -> None:
        if s is None or s.source != "sample":
            self.gallery.blockSignals(True)
            self.gallery.setCurrentRow(-1)
            self.gallery.blockSignals(False)
        self._update_send()

    def _update_send(self) -> None:
        """→ A / → B send the picked sample: enabled while one is picked."""
        ok = 0 <= self.gallery.currentRow() < len(self.session.samples)
        for b in (self.to_a, self.to_b):
            b.setEnabled(ok)

    def _on_pick(self, row: int) -> None:
        if 0 <= row < len(self.session.samples):
            self.session.set_current(self.session.samples[row])

    def _send(self, setter) -> None:
        row = self.gallery.currentRow()
        if 0 <= row < len(self.session.samples):
            setter(self.session.samples[row])
