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


def _best_pair(studio, ds, sub_a: str, sub_b: str) -> tuple[int, int]:
    """A chair of each sub-class for the strip: among the ten of each whose own (fitted, as the
    app's end points are) code decodes closest to them (exact box count, least center error), the pair whose codes are nearest —
    the strip then starts and ends at faithful reconstructions and stays in a well-covered part
    of the code space."""
    import numpy as np

    from core.model.metrics import center_error

    picks = []
    for sub in (sub_a, sub_b):
        idx = [i for i, s in enumerate(ds) if s.subclass == sub][:60]
        codes = studio.refined_codes([ds[i].hierarchy for i in idx])
        decoded = studio.decode(codes)
        scored = sorted((center_error(ds[i].hierarchy.expanded_boxes(), d.view.boxes), i, z)
                        for i, d, z in zip(idx, decoded, codes) if len(d.view) == ds[i].hierarchy.expanded_count())
        picks.append(scored[:10] or [(0.0, idx[0], codes[0])])
    best = min(((float(np.linalg.norm(za - zb)), a, b) for _, a, za in picks[0] for _, b, zb in picks[1]))
    return best[1], best[2]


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

        import tempfile

        from PySide6 import QtCore

        # the pictures never depend on (or change) the user's saved window layout
        QtCore.QSettings.setPath(QtCore.QSettings.Format.IniFormat, QtCore.QSettings.Scope.UserScope,
                                 tempfile.mkdtemp())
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
        studio = win.session.studio
        a, b = _best_pair(studio, ds, "armchair", "four-leg")
        shown = next(i for i, s in enumerate(ds) if s.subclass == "swivel")
        win.browser.category.setCurrentText("chair")
        win.browser.select_index(b)
        win.session.set_b()
        win.browser.select_index(a)
        win.session.set_a()
        _wait(app, lambda: win.session.a.code_fitted and win.session.b.code_fitted and not win.runner.busy())
        win.browser.select_index(shown)  # the window shows a swivel chair: it has a rotation group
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
