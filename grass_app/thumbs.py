"""Thumbnails painted with QPainter onto QImages — safe in worker threads (no OpenGL)."""
from __future__ import annotations

import numpy as np
from PySide6 import QtCore, QtGui

from core.render import PALETTE
from core.studio import Structure
from core.thumbnail import rasterize_meshes, thumbnail_polygons


def structure_colors(s: Structure) -> np.ndarray:
    """(E, 3) colours of the expanded boxes: by part where known, else by leaf."""
    v = s.view
    idx = np.where(v.box_part >= 0, v.box_part, [v.node_of_box(i) for i in range(len(v))])
    return PALETTE[np.asarray(idx, int) % len(PALETTE)]


def paint_boxes(boxes, colors: np.ndarray, size: int = 96, highlight: np.ndarray | None = None,
                background=(255, 255, 255)) -> QtGui.QImage:
    """A ``size``² QImage of the boxes; ``highlight`` (E,) bool fades the others and outlines
    the highlighted ones in red."""
    img = QtGui.QImage(size, size, QtGui.QImage.Format.Format_RGB32)
    img.fill(QtGui.QColor(*background))
    if len(boxes) == 0:
        return img
    colors = np.asarray(colors, float)
    edge_of = np.zeros(len(boxes), int)
    if highlight is not None:
        highlight = np.asarray(highlight, bool)
        colors = np.where(highlight[:, None], colors, 0.25 * colors + 0.75)
        edge_of = highlight.astype(int)
    p = QtGui.QPainter(img)
    try:
        p.setRenderHint(QtGui.QPainter.RenderHint.Antialiasing)
        polys = thumbnail_polygons(list(boxes), colors, size=size)
        pens = [QtGui.QPen(QtGui.QColor(40, 40, 40), 0.6), QtGui.QPen(QtGui.QColor(220, 20, 20), 1.6)]
        for poly in polys:
            e = poly.box
            r, g, b_ = (poly.rgb * 255).astype(int)
            p.setBrush(QtGui.QColor(int(r), int(g), int(b_)))
            p.setPen(pens[edge_of[e]])
            p.drawPolygon(QtGui.QPolygonF([QtCore.QPointF(float(x), float(y)) for x, y in poly.points]))
    finally:
        p.end()
    return img


def part_colors(s: Structure) -> np.ndarray:
    """(P, 3) colours of a structure's part meshes (mesh p is part p), as its boxes take them."""
    return PALETTE[np.arange(len(s.meshes)) % len(PALETTE)]


def paint_meshes(meshes, colors: np.ndarray, size: int = 96, background=(255, 255, 255),
                 highlight: np.ndarray | None = None) -> QtGui.QImage:
    """A ``size``² QImage of part meshes (colors: (M, 3) in [0, 1], one per mesh), flat-shaded
    (:func:`core.thumbnail.rasterize_meshes`, a z-buffer in numpy); no OpenGL, so safe in a worker.
    ``highlight`` (M,) bool fades the others and outlines the highlighted ones in red, as
    :func:`paint_boxes` does."""
    colors = np.asarray(colors, float)
    if highlight is not None:
        highlight = np.asarray(highlight, bool)
        colors = np.where(highlight[:, None], colors, 0.25 * colors + 0.75)
    rgb = np.ascontiguousarray(rasterize_meshes(list(meshes), colors, size=size, background=background,
                                                outline=highlight))
    return QtGui.QImage(rgb.data, size, size, 3 * size, QtGui.QImage.Format.Format_RGB888).copy()


def paint_structure(s: Structure, size: int = 96, parts=None, background=(255, 255, 255)) -> QtGui.QImage:
    """A thumbnail of a structure: its part meshes when it has them, else its boxes; ``parts``
    (part indices) are highlighted, the rest faded."""
    if s.has_geometry:
        mask = None if parts is None else np.isin(np.arange(len(s.meshes)), list(parts))
        return paint_meshes(s.meshes, part_colors(s), size, background=background, highlight=mask)
    mask = None if parts is None else np.isin(s.view.box_part, list(parts))
    return paint_boxes(s.view.boxes, structure_colors(s), size, highlight=mask, background=background)
