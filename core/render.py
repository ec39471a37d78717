"""Off-screen pictures of shapes (no Qt): part meshes beside their boxes.

Uses pyvista's off-screen plotter (EGL where there is no X server). Imported lazily by
the commands that draw; ``import core`` never loads VTK rendering.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np

from .atomic import atomic_path
from .box import BOX_QUADS, OrientedBox
from .errors import GrassError

#: tab10, the palette parts and boxes share across the project.
PALETTE = np.array([
    [31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40], [148, 103, 189],
    [140, 86, 75], [227, 119, 194], [127, 127, 127], [188, 189, 34], [23, 190, 207],
]) / 255.0

MIN_SIZE, MAX_SIZE = 16, 8192  # pixels each way (VTK aborts the process on a negative size)
VIEW = (1.0, 0.8, 1.6)  # 3/4 view from the front-left-top, +y up


def color(i: int) -> np.ndarray:
    return PALETTE[i % len(PALETTE)]


def _polydata(vertices, faces):
    import pyvista as pv

    faces = np.asarray(faces)
    f = np.hstack([np.full((len(faces), 1), faces.shape[1]), faces]).ravel()
    return pv.PolyData(np.asarray(vertices, float), f)


def box_polydata(box: OrientedBox):
    """A box as six quads (pyvista PolyData)."""
    return _polydata(box.corners(), BOX_QUADS)


def _headless_window() -> None:
    """Without an X display, ask VTK for its EGL window straight away. VTK would try X first, print
    "bad X server connection" and then fall back to EGL anyway; the picture is the same. A choice
    made in the environment (VTK_DEFAULT_OPENGL_WINDOW) is kept."""
    if sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
        import ctypes.util

        if ctypes.util.find_library("EGL"):  # (without EGL, VTK's own fallback goes on to OSMesa)
            os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")


def render_shape(out: str | Path, meshes=None, boxes: list[OrientedBox] | None = None,
                 colors: list[int] | None = None, size=(900, 420), title: str | None = None) -> Path:
    """Write a PNG: part meshes (left) beside boxes (right); either may be None (one panel).

    meshes: list of trimesh.Trimesh; boxes: list of boxes; colors: palette index per item
    (defaults to item order). Written to a temp file and renamed.
    """
    import pyvista as pv

    panels = [p for p in (("mesh", meshes), ("box", boxes)) if p[1] is not None]
    if not panels:
        raise ValueError("nothing to draw")
    try:
        w, h = (int(v) for v in size)
    except (TypeError, ValueError):
        raise GrassError(f"the picture size must be two whole numbers of pixels, got {size!r}") from None
    if not (MIN_SIZE <= w <= MAX_SIZE and MIN_SIZE <= h <= MAX_SIZE):
        raise GrassError(f"the picture size must be {MIN_SIZE} to {MAX_SIZE} pixels each way, got {w} × {h}")
    if Path(out).suffix.lower() != ".png":
        raise GrassError(f"{out}: pictures are written as PNG; name the file .png")
    size = (w, h)
    _headless_window()
    pl = pv.Plotter(off_screen=True, window_size=list(size), shape=(1, len(panels)), border=False)
    try:
        for k, (kind, items) in enumerate(panels):
            pl.subplot(0, k)
            pl.set_background("white")
            for i, item in enumerate(items):
                c = color(colors[i] if colors is not None else i)
                if kind == "mesh":
                    pl.add_mesh(_polydata(item.vertices, item.faces), color=c, smooth_shading=False)
                else:
                    pl.add_mesh(box_polydata(item), color=c, opacity=0.75, show_edges=True, edge_color="black")
            pl.view_vector(VIEW, viewup=(0.0, 1.0, 0.0))
            pl.reset_camera()
            if title and k == 0:
                pl.add_text(title, font_size=10, color="black")
        out = Path(out)
        with atomic_path(out, suffix=".png") as tmp:
            pl.screenshot(str(tmp))
    finally:
        pl.close()
    return out
