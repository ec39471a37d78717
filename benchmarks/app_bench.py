"""GRASS Studio app benchmark (a real window; under Xvfb when there is no display).

Prints:
* launch → first shape shown: wall time from starting a fresh Python process that opens the app
  on the default data set and model, to the first shape drawn in both viewports (goal ≤ 3 s);
* slider updates per second while dragging from A to B (decode + both viewports rendered and
  painted), A a 12-part chair, B a chair of another sub-class (goal ≥ 30 per second).

    python benchmarks/app_bench.py [--steps 200] [--launches 3]
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _fresh_settings() -> None:
    """The benchmark's windows read and write settings in a temporary folder: the user's window
    size (which changes the render cost) and recent files are neither used nor touched."""
    import tempfile

    from PySide6 import QtCore

    folder = os.environ.setdefault("GRASS_BENCH_SETTINGS", tempfile.mkdtemp(prefix="grass-bench-"))
    QtCore.QStandardPaths.setTestModeEnabled(True)
    QtCore.QSettings.setPath(QtCore.QSettings.Format.IniFormat, QtCore.QSettings.Scope.UserScope, folder)


def _display():
    if os.environ.get("DISPLAY"):
        return None
    from pyvirtualdisplay import Display

    d = Display(visible=False, size=(1600, 1000), color_depth=24)
    d.start()
    return d


def child() -> None:
    """Launch the app as a user would and report when the first shape is on screen."""
    t0 = float(os.environ["GRASS_BENCH_T0"])
    from PySide6 import QtCore, QtWidgets

    from grass_app.main import MainWindow

    app = QtWidgets.QApplication(sys.argv[:1])
    _fresh_settings()
    win = MainWindow()
    win.show()

    def shown(s):
        if s is not None:
            win.viewports.plotter.render()
            app.processEvents()
            print(f"SHOWN {time.time() - t0:.3f}", flush=True)
            QtCore.QTimer.singleShot(0, win.close)

    win.session.current_changed.connect(shown)
    from core.assets import DEFAULT_DATASET

    win.open_path(DEFAULT_DATASET)
    app.exec()


def launch_time() -> float:
    env = dict(os.environ, GRASS_BENCH_T0=repr(time.time()))
    r = subprocess.run([sys.executable, __file__, "--child"], env=env, capture_output=True, text=True, timeout=300)
    for line in r.stdout.splitlines():
        if line.startswith("SHOWN"):
            return float(line.split()[1])
    raise RuntimeError(f"the app did not show a shape:\n{r.stdout}\n{r.stderr}")


def slider_rate(steps: int) -> tuple[float, str, str]:
    from PySide6 import QtWidgets

    from core.assets import DEFAULT_DATASET
    from grass_app.main import MainWindow

    app = QtWidgets.QApplication.instance() or QtWidgets.QApplication(sys.argv[:1])
    _fresh_settings()
    win = MainWindow()
    win.show()
    loaded = []
    win.dataset_loaded.connect(loaded.append)
    win.model_loaded.connect(loaded.append)
    win.open_path(DEFAULT_DATASET)
    t = time.time()
    def settle(what: str) -> None:
        t = time.time()
        while (len(loaded) < 2 or win.runner.busy()) and time.time() - t < 300:
            app.processEvents()
            time.sleep(0.005)
        if len(loaded) < 2 or win.runner.busy():
            raise RuntimeError(f"the app was still busy after 5 minutes ({what})")

    settle("loading the data set and model")
    ds = win.session.dataset
    a = next(i for i, s in enumerate(ds) if s.category == "chair" and len(s.parts) == 12)
    b = next(i for i, s in enumerate(ds) if s.category == "chair" and s.subclass != ds[a].subclass)
    win.browser.select_index(a)
    win.session.set_a()
    win.browser.select_index(b)
    win.session.set_b()
    settle("fitting the codes of A and B")  # a one-time cost, not the slider's
    slider = win.interp.slider
    for _ in range(5):
        app.processEvents()
    t = time.perf_counter()
    for k in range(steps):
        slider.setValue(int(round(1000 * (k + 1) / steps)))
        app.processEvents()  # paint
    rate = steps / (time.perf_counter() - t)
    names = ds[a].name + f" ({ds[a].subclass}, 12 parts)", ds[b].name + f" ({ds[b].subclass})"
    win.close()
    return rate, *names


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--launches", type=int, default=3)
    args = ap.parse_args()
    if not 1 <= args.steps <= 1000 or args.launches < 1:  # (the slider has 1000 steps: more would repeat values)
        raise SystemExit("--steps must be in 1…1000 and --launches at least 1")
    if args.child:
        child()
        return
    d = _display()
    try:
        times = [launch_time() for _ in range(args.launches)]
        print(f"launch → first shape shown: median {sorted(times)[len(times) // 2]:.2f} s "
              f"(runs: {', '.join(f'{x:.2f}' for x in times)}; goal ≤ 3 s)")
        rate, a, b = slider_rate(args.steps)
        print(f"slider A → B ({a} → {b}): {rate:.1f} updates per second over {args.steps} steps (goal ≥ 30)")
    finally:
        if d is not None:
            d.stop()


if __name__ == "__main__":
    main()
