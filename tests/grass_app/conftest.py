import pytest


@pytest.fixture()
def window(qtbot):
    from grass_app.main import MainWindow

    win = MainWindow()
    qtbot.addWidget(win)
    win.show()
    qtbot.waitExposed(win)
    yield win
    win.close()
    assert win.plotter._closed
