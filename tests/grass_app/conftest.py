import gc

import pytest


@pytest.fixture(autouse=True, scope="session")
def _isolated_settings(tmp_path_factory):
    """QSettings go to a temporary folder, never to the user's configuration."""
    from PySide6 import QtCore

    folder = tmp_path_factory.mktemp("settings")
    QtCore.QStandardPaths.setTestModeEnabled(True)  # caches go to a test location too
    QtCore.QSettings.setPath(QtCore.QSettings.Format.IniFormat, QtCore.QSettings.Scope.UserScope, str(folder))
    yield folder


@pytest.fixture(autouse=True)
def _no_leftovers(qapp):
    """No plotter and no running worker thread survives a test."""
    import sys

    yield
    from PySide6 import QtCore

    from grass_app.workers import TaskRunner

    for runner in list(TaskRunner.instances):  # every runner any window or panel made
        try:
            running, active = runner.running, runner.pool.activeThreadCount() + runner.quick.activeThreadCount()
        except RuntimeError:  # its C++ side is gone with its window: nothing can run
            continue
        assert not running, f"tasks still running: {[t.title for t in running]}"
        assert active == 0, "a worker thread is still busy"
    assert QtCore.QThreadPool.globalInstance().activeThreadCount() == 0
    gc.collect()
    plotter = sys.modules.get("pyvista.plotting.plotter")  # not loaded: no plotter was ever made
    plotters = plotter._ALL_PLOTTERS.values() if plotter is not None else []
    alive = [p for p in plotters if not getattr(p, "_closed", False)]
    assert not alive, f"plotters left open: {alive}"


@pytest.fixture()
def window(qtbot):
    """The real main window on the shipped model; the test opens what it needs."""
    from grass_app.main import MainWindow

    win = MainWindow()
    qtbot.addWidget(win)
    with qtbot.waitSignal(win.model_loaded, timeout=60_000):
        win.show()
    qtbot.waitExposed(win)
    yield win
    win.close()
    assert win.viewports.plotter._closed
    assert not win.runner.running


@pytest.fixture()
def default_window(window, qtbot):
    """The window with the default data set open and its first shape shown."""
    from core.assets import DEFAULT_DATASET

    with qtbot.waitSignal(window.dataset_loaded, timeout=60_000):
        window.open_path(DEFAULT_DATASET)
    return window
