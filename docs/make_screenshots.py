"""The README's pictures of the app: the main window with a chair and its hierarchy, and an
interpolation strip between two chairs of different structure (a real window; Xvfb when there is
no display).

    python docs/make_screenshots.py        # writes docs/app/main_window.png and docs/app/strip.png
"""
from __future__ import annotations

import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
OUT = ROOT / "docs" / "app"


def _wait(app, cond, timeout=120):
    t = time.time()
    while not cond() and time.time() - t < timeout:
        app.processEvents()
        time.sleep(0.01)


def main() -> None:
    display = None
    if not os.environ.get("DISPLAY"):
        from pyvirtualdisplay import Display

        display = Display(visible=False, size=(1600, 1000), color_depth=24)
        display.start()
    try:
        import numpy as np
        from PIL import Image
        from PySide6 import QtWidgets

        from core.assets import DEFAULT_DATASET
        from core.hierarchy import NodeType
        from grass_app.main import MainWindow

        app = QtWidgets.QApplication(sys.argv[:1])
        win = MainWindow()
        win.resize(1500, 900)
        win.show()
        got = []
        win.dataset_loaded.connect(got.append)
        win.model_loaded.connect(got.append)
        win.open_path(DEFAULT_DATASET)
        _wait(app, lambda: len(got) == 2 and not win.runner.busy())
        ds = win.session.dataset
        a = next(i for i, s in enumerate(ds) if s.subclass == "swivel")
        b = next(i for i, s in enumerate(ds) if s.subclass == "four-leg")
        win.browser.category.setCurrentText("chair")
        # B first, then A: A stays on screen with its hierarchy
        win.browser.select_index(b)
        win.session.set_b()
        win.browser.select_index(a)
        win.session.set_a()
        v = win.session.current.view
        sym = next(k for k, n in v.nodes.items() if n.type is NodeType.SYM and n.kind == "rotation")
        win.hierarchy.select_key(sym)
        _wait(app, lambda: False, timeout=0.5)
        OUT.mkdir(parents=True, exist_ok=True)
        win.viewports.plotter.render()
        shot = win.grab().toImage()
        # the GL viewports are composited separately: paste the VTK image over the grab
        img = np.array(Image.frombytes("RGBA", (shot.width(), shot.height()), bytes(shot.constBits()), "raw", "BGRA"))
        vtk_img = win.viewports.screenshot("both")
        pos = win.viewports.mapTo(win, win.viewports.rect().topLeft())
        h, w = vtk_img.shape[:2]
        img[pos.y():pos.y() + h, pos.x():pos.x() + w, :3] = vtk_img[: img.shape[0] - pos.y(), : img.shape[1] - pos.x()]
        Image.fromarray(img[..., :3]).save(OUT / "main_window.png")
        # the strip: N decoded in-betweens side by side (both views of the app, boxes as parts)
        frames = []
        studio = win.session.studio
        za, zb = win.session.code_of(win.session.a), win.session.code_of(win.session.b)
        for t in np.linspace(0, 1, 6):
            s = studio.interpolate(za, zb, [t])[0]
            win.session.set_current(s)
            win.viewports.reset_camera()
            frames.append(win.viewports.screenshot("shape"))
        hmin = min(f.shape[0] for f in frames)
        Image.fromarray(np.concatenate([f[:hmin] for f in frames], axis=1)).save(OUT / "strip.png")
        print("wrote", OUT / "main_window.png", OUT / "strip.png")
        win.close()
    finally:
        if display is not None:
            display.stop()


if __name__ == "__main__":
    main()
