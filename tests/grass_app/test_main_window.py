def test_open_grass_folder_and_show_boxes(window, qtbot, grass_chairs):
    with qtbot.waitSignal(window.dataset_loaded, timeout=30_000):
        window.open_path(grass_chairs)
    assert window.shape_list.count() == 300
    assert not window.progress.isVisible()
    shape = window.dataset[0]
    assert window.box_actor_count() == shape.hierarchy.expanded_count()
    window.shape_list.setCurrentRow(160)
    assert window.box_actor_count() == window.dataset[160].hierarchy.expanded_count()
    assert window.box_actor_count() != shape.hierarchy.expanded_count()


def test_corrupt_file_shows_dialog_and_window_survives(window, qtbot, tmp_path, grass_chairs):
    bad = tmp_path / "broken.npz"
    bad.write_bytes(b"not a data set")
    with qtbot.waitSignal(window.load_failed, timeout=30_000) as blocker:
        window.open_path(bad)
    assert "broken.npz" in blocker.args[0]
    assert window.error_dialog is not None and window.error_dialog.isVisible()
    assert "not a GRASS Studio data set" in window.error_dialog.text()
    window.error_dialog.accept()
    with qtbot.waitSignal(window.dataset_loaded, timeout=30_000):
        window.open_path(grass_chairs)
    assert window.shape_list.count() == 300
