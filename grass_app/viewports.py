"""The two linked 3-D viewports: the shape (left) and its OBB hierarchy (right).

One ``QtInteractor(shape=(1, 2))`` with one shared camera. Each kind of scene item has a small
adapter that owns its actors and updates them in place:

* :class:`BoxPool` — all boxes of a view in a few actors (opaque faces, translucent faces, edges
  per line width and pass), each one PolyData rebuilt in place with per-cell colours, so that drawing a
  structure costs the same few actors whatever its number of boxes, which keeps interpolation live;
* :class:`PartMeshes` — one actor per part mesh of the current shape.

Left: part meshes coloured by part or by semantic label; for structures without part geometry
(decoded ones) the boxes are drawn as solid parts and a note says so. Right: boxes coloured by
their group at the chosen hierarchy depth; symmetry copies are drawn translucent and lighter than
their generators. A selected node is highlighted in both views; clicking a box or part selects
its leaf node.
"""
from __future__ import annotations

import traceback

import numpy as np
from PySide6 import QtCore, QtWidgets

from core.box import BOX_QUADS
from core.render import PALETTE, VIEW
from core.studio import Structure

from .session import Session

_GREY = np.array([0.75, 0.75, 0.75])
_HIGHLIGHT_EDGE = np.array([0.9, 0.1, 0.1])


def palette(i: int) -> np.ndarray:
    return PALETTE[int(i) % len(PALETTE)]


def _box_edges() -> np.ndarray:
    """(12, 2) corner indices of a box's edges, from its quads."""
    pairs = {tuple(sorted((int(q[i]), int(q[(i + 1) % 4])))) for q in BOX_QUADS for i in range(4)}
    return np.array(sorted(pairs), np.int64)


_EDGES = _box_edges()


def _rgba(colors: np.ndarray, opacity: np.ndarray, per: int) -> np.ndarray:
    """(E·per, 4) uint8 cell colours: each box's colour and opacity repeated for its ``per`` cells."""
    c = np.clip(np.hstack([np.asarray(colors, float).reshape(-1, 3), np.asarray(opacity, float).reshape(-1, 1)]), 0, 1)
    return np.repeat(np.round(255 * c).astype(np.uint8), per, axis=0)


class _Cells:
    """One actor drawing many boxes' faces (quads) or edges (lines) from one PolyData, coloured per
    cell (RGBA, so each box keeps its own colour and opacity)."""

    def __init__(self, plotter, col: int, lines: bool, width: float = 1.0):
        import pyvista as pv
        import vtk

        self.lines = lines
        self.per = 12 if lines else 6  # cells per box
        self.pd = pv.PolyData()
        mapper = vtk.vtkPolyDataMapper()
        mapper.SetInputData(self.pd)
        mapper.SetScalarModeToUseCellData()
        mapper.SetColorModeToDirectScalars()
        mapper.ScalarVisibilityOn()
        self.actor = vtk.vtkActor()
        self.actor.SetMapper(mapper)
        self.actor.GetProperty().SetLineWidth(width)
        self.actor.SetPickable(not lines)  # a click picks a box's face, never its edge
        self.actor.SetVisibility(False)
        plotter.subplot(0, col)
        plotter.renderer.AddActor(self.actor)
        self.boxes = np.zeros(0, np.int64)  # which box each group of ``per`` cells draws
        self._n = 0  # how many boxes the cells are for

    def set(self, corners: np.ndarray, rgba: np.ndarray, boxes: np.ndarray) -> None:
        """corners (n, 8, 3) and (n·per, 4) colours of boxes ``boxes`` (their indices in the pool)."""
        import vtk
        from vtk.util.numpy_support import numpy_to_vtk

        n = len(corners)
        self.boxes = np.asarray(boxes, np.int64)
        if n == 0:
            self.actor.SetVisibility(False)
            return
        self.pd.points = np.asarray(corners, float).reshape(-1, 3)
        if n != self._n:  # the cells depend on the number of boxes only
            first = (8 * np.arange(n, dtype=np.int64))[:, None, None]
            conn = first + (_EDGES if self.lines else BOX_QUADS)[None]  # (n, per, 2 or 4)
            width = conn.shape[2]
            cells = np.hstack([np.full((n * self.per, 1), width, np.int64), conn.reshape(-1, width)]).ravel()
            arr = vtk.vtkCellArray()
            arr.ImportLegacyFormat(numpy_to_vtk(cells, deep=True, array_type=vtk.VTK_ID_TYPE))
            if self.lines:
                self.pd.SetLines(arr)
            else:
                self.pd.SetPolys(arr)
            self._n = n
        colors = numpy_to_vtk(np.ascontiguousarray(rgba), deep=True)
        colors.SetName("rgba")
        self.pd.GetCellData().SetScalars(colors)
        self.pd.Modified()
        self.actor.SetVisibility(True)

    def hide(self) -> None:
        self.actor.SetVisibility(False)
        self.boxes = np.zeros(0, np.int64)

    def count(self) -> int:
        return len(self.boxes) if self.actor.GetVisibility() else 0


class BoxPool:
    """Boxes in one renderer as a few actors whatever their number: opaque faces, translucent faces,
    and edges (one actor per line width and pass), each one PolyData coloured per cell, rebuilt in place by
    ``show(boxes, colors, opacity, edges)`` — a 1024-box structure is drawn and recoloured as
    quickly as a 10-box one. ``actors()`` are the face actors a click can pick;
    :meth:`box_at` maps a picked (actor, cell) back to the box."""

    def __init__(self, plotter, col: int):
        self.plotter = plotter
        self.col = col
        self.opaque = _Cells(plotter, col, lines=False)
        self.clear = _Cells(plotter, col, lines=False)
        self.edges: dict[tuple[float, bool], _Cells] = {}  # (line width, opaque?) → its edges

    def show(self, corners: np.ndarray, colors: np.ndarray, opacity: np.ndarray,
             edge_colors: np.ndarray | None = None, edge_width: np.ndarray | None = None) -> None:
        """corners (E, 8, 3); colors (E, 3); opacity (E,); edge colours (E, 3), widths (E,)."""
        corners = np.asarray(corners, float).reshape(-1, 8, 3)
        n = len(corners)
        opacity = np.asarray(opacity, float).reshape(n)
        colors = np.asarray(colors, float).reshape(n, 3)
        edge_colors = np.zeros((n, 3)) if edge_colors is None else np.asarray(edge_colors, float).reshape(n, 3)
        edge_width = np.ones(n) if edge_width is None else np.asarray(edge_width, float).reshape(n)
        solid = opacity >= 1.0
        for cells, keep in ((self.opaque, solid), (self.clear, ~solid)):
            idx = np.nonzero(keep)[0]
            cells.set(corners[idx], _rgba(colors[idx], opacity[idx], 6), idx)
        # edges: one actor per line width and pass (VTK draws an actor with any translucent cell
        # wholly in the translucent pass: the opaque boxes' edges keep to the opaque one)
        for w, o in {(float(w), bool(o)) for w, o in zip(edge_width, solid)}:
            if (w, o) not in self.edges:
                self.edges[(w, o)] = _Cells(self.plotter, self.col, lines=True, width=w)
        for (w, o), cells in self.edges.items():
            idx = np.nonzero((edge_width == w) & (solid == o))[0]
            cells.set(corners[idx], _rgba(edge_colors[idx], opacity[idx], 12), idx)

    def hide(self) -> None:
        for cells in (self.opaque, self.clear, *self.edges.values()):
            cells.hide()

    def actors(self) -> list:
        return [self.opaque.actor, self.clear.actor]

    def box_at(self, actor, cell: int) -> int | None:
        """The box drawn by face ``cell`` of ``actor`` (one of :meth:`actors`), or None."""
        for cells in (self.opaque, self.clear):
            if actor is cells.actor and cells.count() and 0 <= cell < cells.per * len(cells.boxes):
                return int(cells.boxes[cell // cells.per])
        return None

    def drawn(self, i: int) -> dict:
        """What box ``i`` is drawn as, read back from the actors' geometry: its corners (8, 3),
        face colour (3,) and opacity, edge colour and edge width."""
        out = {}
        for cells in (self.opaque, self.clear, *self.edges.values()):
            if not cells.count():
                continue
            hit = np.nonzero(cells.boxes == i)[0]
            if not len(hit):
                continue
            j = int(hit[0])
            from vtk.util.numpy_support import vtk_to_numpy

            rgba = vtk_to_numpy(cells.pd.GetCellData().GetScalars())[j * cells.per] / 255.0
            key = "edge" if cells.lines else "face"
            out[f"{key}_color"], out[f"{key}_opacity"] = rgba[:3], float(rgba[3])
            if cells.lines:
                out["edge_width"] = cells.actor.GetProperty().GetLineWidth()
            else:
                out["corners"] = np.asarray(cells.pd.points)[8 * j: 8 * j + 8]
        if not out:
            raise IndexError(f"box {i} is not drawn")
        return out

    def visible(self) -> int:
        """How many boxes are drawn (faces)."""
        return self.opaque.count() + self.clear.count()


class PartMeshes:
    """One actor per part mesh, from a pool: a new shape gives the actors it needs new geometry
    (a mapper input) and hides the rest, instead of removing and adding actors; recoloured in place.
    ``actors``: the shown ones, in part order."""

    def __init__(self, plotter, col: int):
        self.plotter = plotter
        self.col = col
        self.actors: list = []
        self._pool: list = []
        self._meshes = None

    def set_meshes(self, meshes) -> None:
        if meshes is self._meshes:
            return
        import pyvista as pv

        self.plotter.subplot(0, self.col)
        for i, m in enumerate(meshes):
            f = np.hstack([np.full((len(m.faces), 1), 3), np.asarray(m.faces)]).ravel()
            pd = pv.PolyData(np.asarray(m.vertices, float), f)
            if i < len(self._pool):
                self._pool[i].mapper.SetInputData(pd)
                self._pool[i].SetVisibility(True)
            else:
                self._pool.append(self.plotter.add_mesh(pd, color="white", reset_camera=False, render=False,
                                                        pickable=True))
        for a in self._pool[len(meshes):len(self.actors)]:  # newly hidden: their geometry is let go
            a.SetVisibility(False)
            a.mapper.SetInputData(pv.PolyData())
        self.actors = self._pool[:len(meshes)]
        self._meshes = meshes

    def color(self, colors: np.ndarray, opacity: np.ndarray) -> None:
        for a, c, o in zip(self.actors, colors, opacity):
            a.prop.color = tuple(c)
            a.prop.opacity = float(o)

    def clear(self) -> None:
        import pyvista as pv

        for a in self.actors:
            a.SetVisibility(False)
            a.mapper.SetInputData(pv.PolyData())
        self.actors = []
        self._meshes = None

    def index_of(self, actor) -> int | None:
        for i, a in enumerate(self.actors):
            if a is actor:
                return i
        return None

    def visible(self) -> int:
        return sum(1 for a in self._pool if a.GetVisibility())


class Viewports(QtWidgets.QWidget):
    """Shape view (left) and hierarchy view (right) of the session's current structure."""

    picked = QtCore.Signal(object)  # node key or None, after a click-pick

    def __init__(self, session: Session, parent=None):
        super().__init__(parent)
        from pyvistaqt import QtInteractor

        self.session = session
        layout = QtWidgets.QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        # multi_samples=1: MSAA multiplies the fill cost of software GL several times (60 → 9 ms
        # per frame here); auto_update=False: we render once per change, not on a timer.
        self.plotter = QtInteractor(self, shape=(1, 2), border=True, border_color="lightgrey",
                                    multi_samples=1, auto_update=False)
        layout.addWidget(self.plotter.interactor)
        for col in (0, 1):
            self.plotter.subplot(0, col)
            self.plotter.set_background("white")
        self.plotter.link_views()
        import vtk

        # Box edges are line actors over the faces' own edges: polygon offset keeps them in front
        # (the one setting is VTK's, for every mapper; it only shifts faces behind coincident lines).
        vtk.vtkMapper.SetResolveCoincidentTopologyToPolygonOffset()
        self.parts = PartMeshes(self.plotter, 0)
        self.solid_boxes = BoxPool(self.plotter, 0)  # boxes as solid parts, no part geometry
        self.boxes = BoxPool(self.plotter, 1)
        self._notes = {0: "", 1: ""}
        self._note_actors: dict = {}
        self._press = None
        iren = self.plotter.iren
        iren.add_observer("LeftButtonPressEvent", self._on_press)
        iren.add_observer("LeftButtonReleaseEvent", self._on_release)
        session.current_changed.connect(self._on_current)
        session.node_selected.connect(self._on_node)
        self._drawn_selection = None
        session.display_changed.connect(self.refresh_colors)
        self._label_index: dict[str, int] = {}
        session.dataset_changed.connect(self._on_dataset)

    # --- scene -------------------------------------------------------------------------------
    def _on_dataset(self) -> None:
        labels = set()
        for s in self.session.dataset or []:
            labels.update(s.labels or [])
        self._label_index = {lab: i for i, lab in enumerate(sorted(labels))}

    def _note(self, col: int, text: str) -> None:
        if self._notes[col] == text:
            return
        self._notes[col] = text
        self.plotter.subplot(0, col)
        name = f"note{col}"
        actor = self._note_actors.get(col)
        if text and actor is not None:  # (the slider changes it every frame: no new actor each time)
            actor.SetText(2, text)  # vtkCornerAnnotation's upper left
            actor.SetVisibility(True)
        elif text:
            self._note_actors[col] = self.plotter.add_text(text, position="upper_left", font_size=9, color="black",
                                                           name=name, render=False)
        elif actor is not None:
            actor.SetVisibility(False)

    def _on_current(self, s: Structure | None) -> None:
        if s is None:
            self.parts.clear()
            self.solid_boxes.hide()
            self.boxes.hide()
            self._note(0, "")
            self._note(1, "")
            self.plotter.render()
            return
        title = s.name if s.scale == 1.0 else f"{s.name}\nscaled ×{s.scale:.3g} to the model's size"
        if s.has_geometry:
            self.solid_boxes.hide()
            self.parts.set_meshes(s.meshes)
            self._note(0, f"{title}\n{s.note}" if s.synthesized else title)
        else:
            self.parts.clear()
            st = self.session.studio
            hint = ("Explore → Synthesise part geometry (Ctrl+Shift+G) gives them meshes"
                    if st is not None and st.geometry is not None else "no part geometry")
            why = (f"decoded structure: boxes shown as solid parts ({hint})"
                   if s.source in ("decoded", "sample") else f"{s.note or 'no part meshes'}: boxes shown as solid parts")
            self._note(0, f"{title}\n{why}")
        v = s.view
        self._note(1, f"hierarchy: {len(v.nodes)} nodes, {len(v)} boxes, depth {v.max_depth()}")
        self.refresh_colors(render=False)
        if s.source != "decoded":
            self.reset_camera(render=False)
        self.plotter.render()

    def _part_colors(self, s: Structure, n: int, box_level: bool) -> np.ndarray:
        """Colours of the left view's items: parts (or boxes drawn as parts)."""
        v = s.view
        if box_level:  # one item per expanded box: its part where known, else its leaf
            part = v.box_part.copy()
            leaf = np.array([v.node_of_box(i) for i in range(n)], np.int64)
        else:
            part = np.arange(n)
            leaf = part
        known = part >= 0
        idx = np.where(known, part, leaf)
        if self.session.color_mode == "label" and s.labels:
            idx = np.array([self._label_index.get(s.labels[p], p) if k and p < len(s.labels) else q
                            for p, k, q in zip(part, known, idx)], np.int64)
        return np.array([palette(i) for i in idx])

    def _on_node(self, key) -> None:
        if key != self._drawn_selection:
            self.refresh_colors()

    def refresh_colors(self, render: bool = True) -> None:
        s = self.session.current
        if s is None:
            return
        v = s.view
        e = len(v)
        sel = self.session.selected_node
        self._drawn_selection = sel
        sel_boxes = np.zeros(e, bool)
        if sel is not None:
            sel_boxes[v.boxes_of(sel)] = True
        # right: grouping at the chosen depth; copies lighter and translucent
        groups = v.groups_at_depth(self.session.group_depth)
        colors = np.array([palette(g) for g in groups])
        colors = np.where(v.generator[:, None], colors, 0.55 * colors + 0.45)
        opacity = np.where(v.generator, 1.0, 0.35)  # opaque generators also render faster
        edge = np.tile(np.array([0.0, 0.0, 0.0]), (e, 1))
        edge[~v.generator] = 0.45
        width = np.ones(e)
        if sel is not None:
            opacity = np.where(sel_boxes, 1.0, 0.06)
            edge[sel_boxes] = _HIGHLIGHT_EDGE
            width[sel_boxes] = 3.0
        corners = v.corners()
        self.boxes.show(corners, colors, opacity, edge, width)
        # left: parts (or boxes as solid parts)
        if s.has_geometry:
            n = len(s.meshes)
            pc = self._part_colors(s, n, box_level=False)
            po = np.ones(n)
            if sel is not None:
                on = np.zeros(n, bool)
                on[v.parts_of(sel)] = True
                pc = np.where(on[:, None], pc, _GREY)
                po = np.where(on, 1.0, 0.15)
            self.parts.color(pc, po)
        else:
            pc = self._part_colors(s, e, box_level=True)
            po = np.ones(e)
            if sel is not None:
                pc = np.where(sel_boxes[:, None], pc, _GREY)
                po = np.where(sel_boxes, 1.0, 0.15)
            self.solid_boxes.show(corners, pc, po, np.zeros((e, 3)), np.ones(e) * 0.5)
        if render:
            self.plotter.render()

    def reset_camera(self, render: bool = True) -> None:
        """Three-quarter view from the front, +y up, fitted to the boxes."""
        self.plotter.subplot(0, 1)
        # (the renderer's own calls: the plotter's reset_camera renders whatever render= says, and
        # view_vector renders by default — two software-GL frames nobody sees)
        self.plotter.renderer.view_vector(VIEW, viewup=(0.0, 1.0, 0.0), render=False)
        self.plotter.renderer.reset_camera(render=False)
        if render:
            self.plotter.render()

    def fit(self) -> None:
        """Fit the shape into the views, keeping the viewing direction."""
        self.plotter.subplot(0, 1)
        self.plotter.renderer.reset_camera(render=False)
        self.plotter.render()

    # --- picking -----------------------------------------------------------------------------
    def _on_press(self, _obj, _event) -> None:
        try:  # (mouse events reach the interactor style; the position is the interactor's)
            self._press = self.plotter.iren.get_event_position()
        except Exception:  # an exception inside a VTK callback would abort the process
            traceback.print_exc()

    def _on_release(self, _obj, _event) -> None:
        try:
            pos = self.plotter.iren.get_event_position()
            if self._press is not None and abs(pos[0] - self._press[0]) + abs(pos[1] - self._press[1]) <= 3:
                self.pick_at(*pos)
        except Exception:  # an exception inside a VTK callback would abort the process
            traceback.print_exc()
        self._press = None

    def pick_at(self, x: int, y: int) -> int | None:
        """Select the leaf node of the box or part at display position (x, y) (VTK pixels,
        origin bottom-left); returns its key, or None when nothing is there."""
        import vtk

        s = self.session.current
        if s is None:
            return None
        for col, ren in enumerate(self.plotter.renderers):
            vx0, vy0, vx1, vy1 = ren.GetViewport()
            w, h = self.plotter.render_window.GetSize()
            if not (vx0 * w <= x < vx1 * w and vy0 * h <= y < vy1 * h):
                continue
            boxes = col == 1 or not s.has_geometry
            pool = self.boxes if col == 1 else self.solid_boxes
            if boxes:  # a ray cast through the pool's own face actors: the cell tells which box
                picker = vtk.vtkCellPicker()
                picker.SetTolerance(0.0)
                picker.PickFromListOn()
                for a in pool.actors():
                    picker.AddPickList(a)
            else:  # part meshes: the rendered actor (no ray cast through every triangle)
                picker = vtk.vtkPropPicker()
            if not picker.Pick(x, y, 0, ren) or picker.GetActor() is None:
                break  # empty space: clears the selection below
            actor = picker.GetActor()
            v = s.view
            if boxes:
                i = pool.box_at(actor, picker.GetCellId())
                key = None if i is None else v.node_of_box(i)
            else:
                p = self.parts.index_of(actor)
                hits = [] if p is None else np.nonzero(v.box_part == p)[0]
                key = v.node_of_box(int(hits[0])) if len(hits) else None
            if key is not None:
                self.session.select_node(key)
            self.picked.emit(key)
            return key
        self.session.select_node(None)
        self.picked.emit(None)
        return None

    def display_position(self, col: int, point) -> tuple[int, int]:
        """Display coordinates (x, y) of world point ``point`` in viewport ``col``."""
        ren = self.plotter.renderers[col]
        ren.SetWorldPoint(*point, 1.0)
        ren.WorldToDisplay()
        x, y, _ = ren.GetDisplayPoint()
        return int(round(x)), int(round(y))

    # --- images ------------------------------------------------------------------------------
    def screenshot(self, which: str = "both") -> np.ndarray:
        """(H, W, 3) uint8 image of the shape view, the hierarchy view or both."""
        self.plotter.render()
        img = self.plotter.screenshot(return_img=True)
        if which == "both":
            return img
        w = img.shape[1]
        col = 0 if which == "shape" else 1
        x0, _, x1, _ = self.plotter.renderers[col].GetViewport()
        return np.ascontiguousarray(img[:, int(x0 * w): int(x1 * w)])

    def close(self) -> bool:
        """Release the render windows (once, however often the window closes), then close."""
        if not getattr(self, "_released", False):
            self._released = True
            self.parts.clear()
            self.plotter.close()
        return super().close()
