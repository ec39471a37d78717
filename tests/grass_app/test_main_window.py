"""The real window under Xvfb: real Qt, real VTK, the shipped model and data set."""
import json

import numpy as np
import pytest
import trimesh
from PySide6 import QtCore, QtGui, QtWidgets

from core.errors import GrassWriteError
from core.hierarchy import NodeType
from core.procedural import generate
from core.segmented import load_parts
from tests.meshes import write_obj


def _wait_idle(window, qtbot, timeout=60_000):
    qtbot.waitUntil(lambda: not window.runner.busy(), timeout=timeout)


def test_browse_select_highlight_and_pick(default_window, qtbot):
    w = default_window
    ds = w.session.dataset
    assert len(ds) == 1000 and w.browser.grid.count() == 1000
    s = w.session.current
    assert s is not None and s.index == 0
    vp = w.viewports
    assert vp.parts.visible() == len(ds[0].parts) == len(s.meshes)
    assert vp.boxes.visible() == ds[0].hierarchy.expanded_count()
    # another shape with a different part count: both views follow
    k = next(i for i in range(1, len(ds)) if len(ds[i].parts) != len(ds[0].parts) and ds[i].category == "chair")
    w.browser.select_index(k)
    assert w.session.current.index == k
    assert vp.parts.visible() == len(ds[k].parts)
    assert vp.boxes.visible() == ds[k].hierarchy.expanded_count()
    assert w.hierarchy.tree.topLevelItemCount() == 1
    assert len(w.hierarchy.items) == len(ds[k].hierarchy)
    # a SYM node in the panel highlights its boxes and parts in both views
    v = w.session.current.view
    sym = next(key for key, n in v.nodes.items() if n.type is NodeType.SYM)
    assert "SYM" in w.hierarchy.items[sym].text(0) and "×" in w.hierarchy.items[sym].text(0)
    w.hierarchy.select_key(sym)
    assert w.session.selected_node == sym
    on = set(v.boxes_of(sym).tolist())
    assert len(on) >= 2
    for i in range(len(v)):  # (read back from the drawn geometry: the per-cell colours)
        d = vp.boxes.drawn(i)
        assert d["face_opacity"] == (1.0 if i in on else pytest.approx(0.06, abs=0.003))
        assert d["edge_width"] == (3.0 if i in on else 1.0)
        plain = [0, 0, 0] if v.generator[i] else [0.45] * 3  # (unselected symmetry copies: grey edges)
        np.testing.assert_allclose(d["edge_color"], [0.9, 0.1, 0.1] if i in on else plain, atol=0.01)
    parts_on = set(v.parts_of(sym).tolist())
    assert len(parts_on) == len(on)
    for p, actor in enumerate(vp.parts.actors):
        assert (actor.prop.opacity == 1.0) == (p in parts_on)
    # clicking a box in the hierarchy view (a real mouse click) selects its leaf node: the box
    # whose nearest corner is nearest the camera is the one in front at its centre's pixel
    vp.reset_camera()
    cam = np.array(vp.plotter.renderers[1].GetActiveCamera().GetPosition())
    target = min(range(len(v)), key=lambda i: np.linalg.norm(v.boxes[i].center - cam))
    x, y = vp.display_position(1, v.boxes[target].center)
    h = vp.plotter.render_window.GetSize()[1]
    ratio = vp.plotter.interactor.devicePixelRatioF()
    pos = QtCore.QPoint(int(x / ratio), int((h - y) / ratio))  # Qt: logical pixels, y down
    qtbot.mouseClick(vp.plotter.interactor, QtCore.Qt.MouseButton.LeftButton, pos=pos)
    key = w.session.selected_node
    assert key is not None and v.nodes[key].type is NodeType.BOX and key != sym
    assert target in v.boxes_of(key).tolist()
    assert w.hierarchy.items[key].isSelected()
    assert w.session.current.labels[v.nodes[key].part] in w.hierarchy.items[key].text(0)  # "BOX leg (part 3)"
    qtbot.mouseClick(vp.plotter.interactor, QtCore.Qt.MouseButton.LeftButton, pos=QtCore.QPoint(3, 3))
    assert w.session.selected_node is None  # a click on empty space clears the selection
    # filters and search
    w.browser.category.setCurrentText("bike")
    assert len(w.browser.visible_keys()) == 200
    sub = [w.browser.subclass.itemText(i) for i in range(w.browser.subclass.count())]
    assert "tricycle" in sub
    w.browser.subclass.setCurrentText("tricycle")
    assert len(w.browser.visible_keys()) == 50
    w.browser.category.setCurrentText("All")
    w.browser.search.setText("617")
    assert w.browser.visible_keys() == [("dataset", 617)]
    # colour by semantic label: two legs share a colour
    w.browser.search.clear()
    w.browser.select_index(0)
    w.hierarchy.color_mode.setCurrentIndex(1)
    labels = ds[0].labels
    legs = [i for i, lab in enumerate(labels) if lab == "leg"]
    cols = [tuple(vp.parts.actors[i].prop.color) for i in legs]
    assert len(set(cols)) == 1 and len(legs) == 4
    qtbot.waitUntil(lambda: w.browser.thumbnails_done() == 1000, timeout=120_000)


def test_the_neighbours_of_the_shape_shown_are_built_ahead(default_window, qtbot):
    w = default_window
    w.browser.select_index(500)
    ahead = [501, 502, 499, 498]
    qtbot.waitUntil(lambda: all(w.session.cached(i) for i in ahead), timeout=30_000)
    prepared = w.session.structure_at(501)
    assert prepared.meshes is not None and len(prepared.meshes) == len(w.session.dataset[501].parts)
    # drawn from what the worker built, in one software-GL frame (the camera is fitted without one)
    renders = []
    real = w.viewports.plotter.render
    w.viewports.plotter.render = lambda *a, **k: (renders.append(1), real(*a, **k))[1]
    try:
        w.browser.select_index(501)
    finally:
        del w.viewports.plotter.render
    assert w.session.current is prepared and w.viewports.parts.visible() == len(prepared.meshes)
    assert len(renders) == 1


def _pixels(img: QtGui.QImage) -> np.ndarray:
    """(H, W, 3) R, G, B of a QImage."""
    img = img.convertToFormat(QtGui.QImage.Format.Format_RGB888)
    rows = np.frombuffer(bytes(img.constBits()), np.uint8).reshape(img.height(), img.bytesPerLine())
    return rows[:, :3 * img.width()].reshape(img.height(), img.width(), 3).copy()


def test_the_browser_draws_the_part_meshes_of_the_shapes_in_view(default_window, qtbot, grass_chairs, tmp_path):
    """Box thumbnails for all; the shapes in view are then redrawn with their part meshes, lazily
    (as the grid scrolls or the filter changes); unticking brings the boxes back."""
    from core.studio import shape_structure
    from grass_app.thumbs import paint_boxes, paint_structure, structure_colors

    w = default_window
    b = w.browser
    ds = w.session.dataset
    assert b.meshes.isEnabled() and b.meshes.isChecked()
    qtbot.waitUntil(lambda: b.thumbnails_done() == 1000, timeout=120_000)
    qtbot.waitUntil(lambda: b.in_view() and set(b.in_view()) <= b.mesh_thumbnails(), timeout=30_000)
    first = b.in_view()
    assert first[0] == 0 and 999 not in b.mesh_thumbnails()  # only what was in view: not all 1,000
    size = b.grid.iconSize()

    def shown(i):
        return _pixels(b.items[i].icon().pixmap(size).toImage())

    def same(a, b_):  # up to the X server's colour depth (pytest-xvfb's screen has 16 bits)
        return np.abs(a.astype(int) - b_.astype(int)).max() <= 8

    st = shape_structure(ds[0], index=0)
    meshes = _pixels(paint_structure(st, 96))
    boxes = _pixels(paint_boxes(st.view.boxes, structure_colors(st), 96))
    assert same(shown(0), meshes)  # its part meshes, as paint_structure draws them
    assert (np.abs(meshes.astype(int) - boxes).max(-1) > 8).mean() > 0.02
    # scrolling to the end draws the shapes that come into view there
    b.grid.scrollToItem(b.items[999])
    qtbot.waitUntil(lambda: 999 in b.mesh_thumbnails(), timeout=30_000)
    assert set(b.in_view()) <= b.mesh_thumbnails() and not set(b.in_view()) & set(first)
    # a filter: the bikes in view get theirs
    b.category.setCurrentText("bike")
    qtbot.waitUntil(lambda: set(b.in_view()) <= b.mesh_thumbnails(), timeout=30_000)
    assert b.in_view() and all(ds[i].category == "bike" for i in b.in_view())
    _wait_idle(w, qtbot)
    qtbot.waitUntil(lambda: b._mesh_task is None, timeout=30_000)
    # unticked: every item shows its boxes; ticked again, the meshes drawn come back at once
    drawn = b.mesh_thumbnails()
    b.meshes.setChecked(False)
    keys = {it.icon().cacheKey() for it in b.items}
    assert not keys & {icon.cacheKey() for icon in b._mesh_icons.values()} and same(shown(0), boxes)
    b.meshes.setChecked(True)
    assert b.mesh_thumbnails() == drawn and 0 in drawn and same(shown(0), meshes)
    # the real GRASS chairs store no part meshes: boxes, and the box says why it is off
    with qtbot.waitSignal(w.dataset_loaded, timeout=60_000):
        w.open_path(grass_chairs)
    assert not b.meshes.isEnabled() and "has part meshes (this data set stores none)" in b.meshes.toolTip()
    qtbot.waitUntil(lambda: b.thumbnails_done() == len(w.session.dataset), timeout=60_000)
    qtbot.wait(300)  # (past the timer that would start a mesh pass)
    assert b._mesh_icons == {} and b._mesh_task is None
    # an imported mesh among them: its item after the data set's, its part meshes drawn in a worker
    g = generate("chair", 3, 11)
    obj = tmp_path / "mychair.obj"
    write_obj(obj, g.meshes, [f"{lab}{i}" for i, lab in enumerate(g.labels)])
    with qtbot.waitSignal(w.imported, timeout=60_000) as got:
        w.open_any(obj)
    imp = got.args[0]
    qtbot.waitUntil(lambda: b.imported_icons(imp)[1] is not None, timeout=30_000)
    item = b.grid.item(b.grid.count() - 1)
    assert b.grid.count() == len(w.session.dataset) + 1 and item.text() == f"imported  {imp.name}"
    assert b.meshes.isEnabled()  # a shape in the grid has meshes now
    assert same(_pixels(item.icon().pixmap(size).toImage()), _pixels(paint_structure(imp, 96)))
    b.meshes.setChecked(False)
    assert same(_pixels(item.icon().pixmap(size).toImage()), _pixels(paint_boxes(imp.view.boxes, structure_colors(imp), 96)))
    b.meshes.setChecked(True)
    _wait_idle(w, qtbot)


def test_interpolation_slider_decodes_and_exports_a_strip(default_window, qtbot, tmp_path, monkeypatch):
    w = default_window
    ds = w.session.dataset
    a = 0
    b = next(i for i in range(1, 500) if ds[i].subclass != ds[0].subclass
             and ds[i].hierarchy.expanded_count() != ds[0].hierarchy.expanded_count())
    assert not w.interp.slider.isEnabled()
    w.session.set_a()
    w.browser.select_index(b + 1)
    assert w.session.current.code is None  # (no code yet: the button encodes it in a worker)
    w.interp.set_b_btn.click()
    assert w.interp.b_label.text() == f"B: {ds[b + 1].name} (encoding…)" and w.session.b is None
    w.session.set_b(w.session.a)  # B set another way meanwhile (as a sample's → B does): that one wins
    assert w.interp.b_label.text() == f"B: {w.session.a.name}"
    qtbot.waitUntil(lambda: w.runner.quick.activeThreadCount() == 0 and not w.runner.running, timeout=30_000)
    qtbot.wait(50)  # (the finished encode's callback)
    assert w.session.b is w.session.a and w.interp.b_label.text() == f"B: {w.session.a.name}"
    w.interp.set_b_btn.click()  # B: shape b + 1 again, pending
    assert w.session.can_interpolate() and not w.interp.slider.isEnabled()  # not on the old pair meanwhile
    play, strip = (next(a for a in w._needs["ends"] if a.text().startswith(t)) for t in ("&Play", "Export"))
    assert not play.isEnabled() and not strip.isEnabled()  # nor Ctrl+P / the strip export
    w.interp.play(True)
    assert not w.interp.timer.isActive()
    w.browser.select_index(b)
    w._needs["coded"][1].trigger()  # Explore ▸ Set B (Ctrl+2), asked again before the first arrived: newest wins
    assert w.interp.b_label.text() == f"B: {ds[b].name} (encoding…)" and w.session.b is w.session.a
    assert not w.interp.slider.isEnabled()
    qtbot.waitUntil(lambda: w.session.b is not w.session.a, timeout=30_000)
    assert w.session.b.index == b and w.session.b.code is not None
    if not w.session.b.code_fitted:  # (the fit that follows lands hundreds of ms later)
        np.testing.assert_allclose(w.session.b.code, w.session.studio.encode([ds[b].hierarchy])[0], atol=1e-5)
    assert w.interp.b_label.text() == f"B: {ds[b].name}"
    assert w.interp.slider.isEnabled() and "chair" in w.interp.a_label.text()
    seen = []
    for v in (250, 0, 500, 750, 1000):  # (the slider starts at 0: moving to 0 would not signal)
        w.interp.slider.setValue(v)
        cur = w.session.current
        assert cur.source == "decoded" and w.session.t == v / 1000
        assert w.viewports.boxes.visible() == len(cur.view)  # the views follow
        for i, bx in enumerate(cur.view.boxes):
            np.testing.assert_allclose(w.viewports.boxes.drawn(i)["corners"], bx.corners(), atol=1e-6)
        assert len(w.hierarchy.items) == len(cur.view.nodes)
        assert w.viewports.solid_boxes.visible() == len(cur.view) and w.viewports.parts.visible() == 0
        assert "solid parts" in w.viewports._notes[0]
        seen.append(np.array([bx.center for bx in cur.view.boxes]))
    assert w.interp.t_label.text() == "t = 1.00"
    note = w.viewports._note_actors[0]  # the title is one text actor, updated in place frame to frame
    w.interp.slider.setValue(900)
    assert w.viewports._note_actors[0] is note and "t = 0.90" in note.GetText(2) == w.viewports._notes[0]
    w.interp.slider.setValue(1000)
    z0 = w.session.studio.encode([ds[a].hierarchy])[0]  # A's latent mean (its fit may have landed by now)
    np.testing.assert_allclose(w.session.current.code, w.session.code_of(w.session.b), atol=1e-6)
    assert not np.allclose(z0, w.session.current.code)
    first, last = seen[1], seen[-1]
    assert len(first) != len(last) or not np.allclose(first, last, atol=1e-3)  # A and B decode differently
    # A's and B's codes are fitted to their shapes in a worker; once fitted, t = 0 decodes nearer A
    # than A's latent mean does, and the slider's view was decoded again from the fitted codes
    from core.box import boxes_from_array
    from core.model.metrics import box_chamfer

    qtbot.waitUntil(lambda: w.session.a.code_fitted and w.session.b.code_fitted and not w.runner.busy(),
                    timeout=60_000)
    np.testing.assert_allclose(w.session.current.code, w.session.b.code, atol=1e-6)  # t = 1, re-decoded
    assert not np.allclose(w.session.a.code, z0)
    target = boxes_from_array(ds[a].parts)
    fitted, mean = (box_chamfer(target, x.hierarchy.expanded_boxes(), seed=0)
                    for x in w.session.studio.decode(np.stack([w.session.a.code, z0])))
    assert fitted < mean
    # play with loop: t moves on its own
    w.interp.slider.setValue(0)
    w.interp.play(True)
    qtbot.waitUntil(lambda: w.session.t > 0.1, timeout=10_000)
    w.interp.play(False)
    assert not w.interp.timer.isActive()
    # the strip: N PNG frames and a GIF; the button asks for a folder (the file dialog is the
    # one thing answered for the test), then exports in a worker
    w.interp.frames.setValue(5)
    folder = tmp_path / "strips"
    folder.mkdir()
    mine = {f"frame_{i:03d}.png": b"the user's own file" for i in range(8)}  # names a strip would use
    for name, data in mine.items():
        (folder / name).write_bytes(data)
    monkeypatch.setattr(QtWidgets.QFileDialog, "getExistingDirectory", lambda *a, **k: str(folder))
    assert w.interp.export_btn.isEnabled()
    w.interp.export_btn.click()
    qtbot.waitUntil(lambda: (folder / "strip" / "strip.gif").exists() and not w.runner.busy(), timeout=60_000)
    paths = sorted((folder / "strip").glob("frame_*.png")) + [folder / "strip" / "strip.gif"]
    assert [p.name for p in paths] == [f"frame_{i:03d}.png" for i in range(5)] + ["strip.gif"]
    from PIL import Image

    with Image.open(paths[-1]) as gif:
        assert gif.n_frames == 8  # A → B → back, for a seamless loop
    frames = [np.asarray(Image.open(p).convert("RGB")) for p in paths[:-1]]
    assert frames[0].shape == (320, 320, 3) and (frames[0] < 250).any()
    assert not np.array_equal(frames[0], frames[-1])
    # with part geometry ticked (the default with the shipped networks) the frames draw the meshes
    # synthesised for each structure, not its boxes
    import grass_app.panels as panels

    assert w.interp.geometry.isChecked() and w.interp.geometry.isEnabled()
    first = w.session.studio.interpolate(w.session.code_of(w.session.a), w.session.code_of(w.session.b),
                                         np.array([0.0]))[0]
    assert panels.paint_frame(first, None, 320).save(str(tmp_path / "boxes.png"))
    boxes = np.asarray(Image.open(tmp_path / "boxes.png").convert("RGB"))
    assert frames[0].shape == boxes.shape and np.abs(frames[0].astype(int) - boxes).sum(-1).astype(bool).mean() > 0.02
    # an export that fails part-way (here: the third frame cannot be drawn) leaves the folder as
    # it was: no new frames among the old ones, no leftovers

    def everything():
        return {str(p.relative_to(folder)): p.read_bytes() if p.is_file() else None for p in folder.rglob("*")}

    before = everything()
    drawn, real = [], panels.paint_frame

    def third_fails(*a, **k):
        drawn.append(1)
        if len(drawn) == 3:
            raise GrassWriteError("the disk is full")
        return real(*a, **k)

    monkeypatch.setattr(panels, "paint_frame", third_fails)
    outcome = []
    w.interp.frames.setValue(6)
    w.interp.export_strip(folder, on_done=lambda r: outcome.append("done"), on_error=outcome.append)
    qtbot.waitUntil(lambda: bool(outcome), timeout=60_000)
    assert "disk is full" in outcome[0] and len(drawn) == 3
    assert everything() == before
    monkeypatch.setattr(panels, "paint_frame", real)
    # another strip goes into a folder of its own; nothing of the user's, nor the first strip, is touched
    w.interp.frames.setValue(3)
    w.interp.export_strip(folder)
    qtbot.waitUntil(lambda: not w.runner.busy(), timeout=60_000)
    assert sorted(p.name for p in (folder / "strip-2").iterdir()) == ["frame_000.png", "frame_001.png",
                                                                      "frame_002.png", "strip.gif"]
    assert {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()} == mine
    assert len(list((folder / "strip").iterdir())) == 6 and sorted(p.name for p in folder.iterdir() if p.is_dir()) \
        == ["strip", "strip-2"]


def test_sampling_twice_with_one_seed_gives_the_same_structures(default_window, qtbot):
    w = default_window
    w.tabs.setCurrentWidget(w.sampling)
    w.sampling.seed.setValue(42)
    w.sampling.count.setValue(6)

    def run():
        with qtbot.waitSignal(w.sampling.sampled, timeout=60_000):
            w.sampling.sample_btn.click()
        return [s for s in w.session.samples]

    first = run()
    second = run()
    assert len(first) == len(second) == 6 == w.sampling.gallery.count()
    assert all(np.array_equal(x.code, y.code) for x, y in zip(first, second))
    # (float32 products may differ in the last bits between runs: compare to 1e-5)
    assert all(x.hierarchy.equals(y.hierarchy, atol=1e-5) for x, y in zip(first, second))
    w.sampling.seed.setValue(43)
    third = run()
    assert not np.allclose(np.array([s.code for s in first]), np.array([s.code for s in third]))
    w.sampling.gallery.setCurrentRow(2)
    assert w.session.current is w.session.samples[2]
    assert w.viewports.boxes.visible() == len(w.session.samples[2].view)
    w.sampling.to_a.click()
    assert w.session.a is w.session.samples[2]


def test_import_obj_then_export_glb_json_and_screenshots(window, qtbot, tmp_path):
    w = window
    g = generate("chair", 3, 11)
    obj = tmp_path / "mychair.obj"
    write_obj(obj, g.meshes, [f"{lab}{i}" for i, lab in enumerate(g.labels)])
    with qtbot.waitSignal(w.imported, timeout=60_000) as got:
        w.open_any(obj)  # the drop route: a mesh is imported
    s = got.args[0]
    assert s.source == "imported" and w.session.current is s and s.code is not None
    v = s.view
    assert sorted(v.box_part.tolist()) == list(range(len(g.meshes)))  # the hierarchy covers every part
    centers = np.array([b.center for b in v.boxes])
    assert np.abs(centers - s.parts[v.box_part, :3]).max() < 1e-6  # each expanded box is its part
    assert s.labels == [f"{lab}{i}" for i, lab in enumerate(g.labels)]  # the OBJ's group names
    assert w.viewports.parts.visible() == len(g.meshes) and w.viewports.boxes.visible() == len(g.meshes)
    assert w.browser.grid.count() == 1 and w.browser.category.findText("imported") >= 0
    # its thumbnail: its part meshes (the box is on offer though no data set is open), or its boxes
    from grass_app.thumbs import paint_boxes, paint_structure, structure_colors

    item, b = w.browser.grid.item(0), w.browser

    def icon_is(img):
        return np.abs(_pixels(item.icon().pixmap(b.grid.iconSize()).toImage()).astype(int) - _pixels(img)).max() <= 8

    qtbot.waitUntil(lambda: b.imported_icons(s)[1] is not None, timeout=30_000)  # (drawn in a worker)
    assert b.meshes.isEnabled() and icon_is(paint_structure(s, 96))
    b.meshes.setChecked(False)
    assert icon_is(paint_boxes(v.boxes, structure_colors(s), 96)) and not icon_is(paint_structure(s, 96))
    b.meshes.setChecked(True)
    assert icon_is(paint_structure(s, 96))
    # export: GLB keeps one node per part
    glb = tmp_path / "out" / "mychair.glb"
    done = []
    w.export_shape(glb, on_done=done.append)
    qtbot.waitUntil(lambda: bool(done), timeout=30_000)
    meshes, names = load_parts(glb)
    assert len(meshes) == len(g.meshes)
    want = sorted(float(m.area) for m in g.meshes)
    np.testing.assert_allclose(sorted(float(m.area) for m in meshes), want, rtol=1e-4)  # GLB stores float32
    d = json.loads(w.export_hierarchy(tmp_path / "h.json").read_text())
    assert d["type"] in ("ADJ", "SYM")
    from core.segmented import load_boxes_json

    back = load_boxes_json(tmp_path / "h.json")  # the whole hierarchy: every box of the view, read back
    assert len(back) == len(v.boxes)
    from scipy.spatial.distance import cdist

    dist = cdist([b.center for b in back], [b.center for b in v.boxes])  # (the JSON keeps 6 decimals)
    assert dist.min(axis=0).max() < 1e-5 and dist.min(axis=1).max() < 1e-5
    # both viewports as PNG
    from PIL import Image

    shots = []
    for which in ("shape", "hierarchy", "both"):  # read back here, encoded and written in a worker
        w.screenshot(tmp_path / f"{which}.png", which, on_done=shots.append)
    qtbot.waitUntil(lambda: len(shots) == 3, timeout=30_000)
    for p in shots:
        with Image.open(p) as im:
            arr = np.asarray(im.convert("RGB"))
        assert arr.shape[0] > 100 and (arr < 200).any()  # something is drawn on white
    sizes = {k: Image.open(tmp_path / f"{k}.png").size for k in ("shape", "hierarchy", "both")}
    assert sizes["shape"][0] < sizes["both"][0] and sizes["hierarchy"][0] < sizes["both"][0]
    pix = {k: np.asarray(Image.open(tmp_path / f"{k}.png").convert("RGB")) for k in ("shape", "hierarchy")}
    assert pix["shape"].shape != pix["hierarchy"].shape or np.abs(
        pix["shape"].astype(int) - pix["hierarchy"].astype(int)).mean() > 1  # two different views
    # as end point A it keeps a fitted code, also after another model is loaded (fitted anew)
    w.session.set_a(s)
    assert s.code_fitted
    with qtbot.waitSignal(w.model_loaded, timeout=60_000):
        w.load_model(None)
    assert w.session.a is s
    qtbot.waitUntil(lambda: s.code_fitted, timeout=60_000)
    # a real drop event of a data set file
    from core.assets import DEFAULT_DATASET

    mime = QtCore.QMimeData()
    mime.setUrls([QtCore.QUrl.fromLocalFile(str(DEFAULT_DATASET))])
    ev = QtGui.QDropEvent(QtCore.QPointF(10, 10), QtCore.Qt.DropAction.CopyAction, mime,
                          QtCore.Qt.MouseButton.LeftButton, QtCore.Qt.KeyboardModifier.NoModifier)
    with qtbot.waitSignal(w.dataset_loaded, timeout=60_000):
        w.dropEvent(ev)
    assert w.browser.grid.count() == 1001  # the import stays in the session


def test_bad_files_show_a_dialog_and_the_window_survives(window, qtbot, tmp_path, grass_chairs):
    w = window
    bad = tmp_path / "broken.npz"
    bad.write_bytes(b"not a data set")
    with qtbot.waitSignal(w.load_failed, timeout=30_000) as blocker:
        w.open_path(bad)
    assert "broken.npz" in blocker.args[0]
    assert w.error_dialog is not None and w.error_dialog.isVisible()
    assert "not a GRASS Studio data set" in w.error_dialog.text()
    w.error_dialog.accept()
    for name, content in (("empty.obj", "# nothing\n"), ("junk.glb", "garbage")):
        p = tmp_path / name
        p.write_text(content)
        with qtbot.waitSignal(w.load_failed, timeout=30_000) as blocker:
            w.import_path(p)
        assert name in blocker.args[0]
    with qtbot.waitSignal(w.error_shown, timeout=5_000):
        w.open_any(tmp_path / "notes.txt")
    with qtbot.waitSignal(w.load_failed, timeout=30_000) as blocker:
        w.load_model(bad)
    assert "broken.npz" in blocker.args[0]
    assert w.session.studio is not None  # the working model stays
    # and a real GRASS folder still opens (shapes without part meshes show boxes as parts)
    with qtbot.waitSignal(w.dataset_loaded, timeout=60_000):
        w.open_path(grass_chairs)
    assert w.browser.grid.count() == 300
    assert w.viewports.solid_boxes.visible() == w.session.dataset[0].hierarchy.expanded_count()
    assert "no part meshes" in w.viewports._notes[0]
    assert w.isVisible()


def test_settings_recent_files_and_shortcuts(window, qtbot, tmp_path):
    from core.assets import DEFAULT_DATASET
    from grass_app.main import MainWindow, settings

    w = window
    with qtbot.waitSignal(w.dataset_loaded, timeout=60_000):
        w.open_path(DEFAULT_DATASET)
    assert w.recent_files()[0] == str(DEFAULT_DATASET)
    assert w.recent_menu.actions()[0].text() == str(DEFAULT_DATASET)
    shortcuts = {a.shortcut().toString() for a in w.actions()}
    for key in ("Ctrl+O", "Ctrl+I", "Ctrl+E", "Ctrl+Shift+S", "Ctrl+G", "Ctrl+P"):
        assert key in shortcuts
    w.resize(1234, 777)
    _wait_idle(w, qtbot)
    w.close()
    assert settings().value("paths/last_folder") == str(DEFAULT_DATASET.parent)
    again = MainWindow()
    qtbot.addWidget(again)
    try:
        assert again.size().width() == 1234
        assert again.recent_files()[0] == str(DEFAULT_DATASET)
        with qtbot.waitSignal(again.model_loaded, timeout=60_000):
            pass
        _wait_idle(again, qtbot)
    finally:
        again.close()



def test_grass_studio_command_opens_a_path_with_a_model(grass_chairs, tmp_path):
    """`grass-studio PATH --model CKPT` (here with --check, which exits once the first shape is drawn)."""
    import subprocess
    import sys

    from core.assets import DEFAULT_MODEL

    env = dict(__import__("os").environ, XDG_CONFIG_HOME=str(tmp_path), XDG_CACHE_HOME=str(tmp_path))
    r = subprocess.run([sys.executable, "-m", "grass_app", str(grass_chairs), "--model", str(DEFAULT_MODEL), "--check"],
                       capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 0, r.stderr
    assert "300 shapes" in r.stdout and "grass_chairs_0000" in r.stdout and str(DEFAULT_MODEL) in r.stdout
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"junk")
    r = subprocess.run([sys.executable, "-m", "grass_app", str(bad), "--check"],
                       capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 1 and "bad.npz" in r.stderr


def test_a_shape_without_hierarchy_gives_a_dialog_not_an_exception(window, qtbot, tmp_path):
    from core.assets import DEFAULT_DATASET
    from core.dataset import DataSet, Shape
    from core.formats import load_dataset, save_dataset

    ds = load_dataset(DEFAULT_DATASET, max_hierarchies=1)
    bare = Shape(name="bare", parts=ds[0].parts, labels=ds[0].labels, category="chair")
    path = tmp_path / "mixed.npz"
    save_dataset(DataSet(shapes=[bare, ds[1]], name="mixed"), path)
    with qtbot.waitSignal(window.error_shown, timeout=60_000) as err:
        window.open_path(path)  # shape 0 is shown first: it has nothing to show
    assert "bare" in err.args[0] and "hierarchy" in err.args[0]
    assert window.session.current is None and window.browser.grid.count() == 2
    assert "no hierarchy" in window.browser.grid.item(0).text()
    window.browser.select_index(1)
    assert window.session.current.name == ds[1].name
    assert window.viewports.boxes.visible() == ds[1].hierarchy.expanded_count()


@pytest.mark.qt_no_exception_capture  # pytest-qt's own hook would stand in front of the window's
def test_an_exception_in_any_slot_becomes_a_dialog(window, qtbot, monkeypatch):
    """A slot outside the error guard that raises still gives a dialog (the window's exception
    hook, installed when the window is made), and then goes on to the hook before it."""
    import sys

    assert sys.excepthook == window._slot_exception
    before = []
    monkeypatch.setattr(window, "_previous_excepthook", lambda *exc: before.append(exc[0]))
    button = QtWidgets.QPushButton(window)

    def bad():
        raise KeyError("the generator record has no 'seed'")

    button.clicked.connect(bad)
    with qtbot.waitSignal(window.error_shown, timeout=5_000) as err:
        button.click()
    assert "KeyError" in err.args[0] and "seed" in err.args[0] and before == [KeyError]


def test_when_no_model_can_be_loaded_the_controls_say_so(qtbot, tmp_path):
    from grass_app.main import MainWindow
    from core.errors import ModelNotReadyError

    bad = tmp_path / "random.pt"
    bad.write_bytes(b"not a checkpoint")
    w = MainWindow(model_path=bad)
    qtbot.addWidget(w)
    try:
        assert "it is loading" in w.interp.set_a_btn.toolTip()  # before: still loading
        with qtbot.waitSignal(w.load_failed, timeout=60_000):
            w.show()
        assert w.session.studio is None and w.session.model_error is not None
        for b in (w.interp.set_a_btn, w.interp.set_b_btn, w.sampling.sample_btn):
            assert not b.isEnabled() and "none could be loaded" in b.toolTip() and "Load model" in b.toolTip()
        from core.assets import DEFAULT_DATASET

        with qtbot.waitSignal(w.dataset_loaded, timeout=60_000):
            w.open_path(DEFAULT_DATASET)
        with pytest.raises(ModelNotReadyError, match="no model is loaded"):
            w.session.code_of(w.session.current)
        with qtbot.waitSignal(w.model_loaded, timeout=60_000):  # a good one: the controls are back
            w.load_model(None)
            assert "it is loading" in w.interp.set_a_btn.toolTip()  # meanwhile: loading, not "none could be"
        assert w.session.model_error is None and w.interp.set_a_btn.isEnabled()
        assert w.interp.set_a_btn.toolTip() == "" and w.sampling.sample_btn.isEnabled()
    finally:
        w.close()


def test_two_data_sets_dropped_the_second_broken_the_first_opens(window, qtbot, tmp_path):
    from core.assets import DEFAULT_DATASET

    w = window
    bad = tmp_path / "broken.npz"
    bad.write_bytes(b"not a data set")
    with qtbot.waitSignal(w.dataset_loaded, timeout=60_000) as got:
        w.open_path(DEFAULT_DATASET)
        w.open_path(bad)  # newer, and it fails: the good one is shown, not dropped
    assert got.args[0] is w.session.dataset and len(w.session.dataset) == 1000
    assert "broken.npz" in w.error_dialog.text()
    w.error_dialog.accept()
    # a mesh whose part cannot be fitted (all its vertices one point): the message names the file
    point = tmp_path / "point.obj"
    point.write_text("v 0 0 0\nv 0 0 0\nv 0 0 0\nf 1 2 3\n")
    with qtbot.waitSignal(w.load_failed, timeout=30_000) as blocker:
        w.import_path(point)
    assert "point.obj" in blocker.args[0]


def test_a_grass_folder_whose_parts_file_is_broken_says_so(window, qtbot, tmp_path, grass_chairs):
    import shutil

    w = window
    folder = tmp_path / "chairs"
    folder.mkdir()
    for f in grass_chairs.glob("*.mat"):
        if not f.name.startswith("trainingData"):
            shutil.copy(f, folder / f.name)
    (folder / "trainingData_chair.mat").write_bytes(b"not a mat file")
    with qtbot.waitSignal(w.dataset_loaded, timeout=60_000):
        w.open_path(folder)
    assert len(w.session.dataset) == 300
    assert w.error_dialog is not None and "without the flat part boxes" in w.error_dialog.text()
    assert "trainingData_chair.mat" in w.error_dialog.text() or "parts not attached" in w.error_dialog.text()
    w.error_dialog.accept()
    # a warning, not an error: `grass-studio --check` still passes on such a folder
    import subprocess
    import sys

    env = dict(__import__("os").environ, XDG_CONFIG_HOME=str(tmp_path), XDG_CACHE_HOME=str(tmp_path))
    r = subprocess.run([sys.executable, "-m", "grass_app", str(folder), "--check"], capture_output=True, text=True,
                       timeout=180, env=env)
    assert r.returncode == 0, r.stdout + r.stderr


def test_a_saved_position_off_every_screen_is_not_used(qtbot):
    from grass_app.main import MainWindow, settings

    st = settings()
    st.setValue("window/pos", QtCore.QPoint(-99999, -99999))  # a monitor unplugged since, a damaged file
    st.sync()
    w = MainWindow()
    qtbot.addWidget(w)
    try:
        screens = [s.availableGeometry() for s in QtGui.QGuiApplication.screens()]
        assert any(g.intersects(QtCore.QRect(w.pos(), QtCore.QSize(120, 60))) for g in screens)
        st.setValue("window/pos", QtCore.QPoint(30, 40))  # on the screen: kept
        st.sync()
        w2 = MainWindow()
        qtbot.addWidget(w2)
        assert w2.pos() == QtCore.QPoint(30, 40)
        w2.close()
    finally:
        w.close()  # (it saves its position as it closes: removed after)
        st.remove("window/pos")


def test_a_damaged_part_geometry_file_beside_the_model_is_said_in_a_dialog(qtbot, tmp_path):
    """The model loads and works; its part geometry file, there but unreadable, is a warning
    dialog (not an error: --check would still pass), and the part geometry boxes are off."""
    import shutil

    from core.assets import DEFAULT_MODEL
    from grass_app.main import MainWindow

    model = tmp_path / "mine.pt"
    shutil.copy(DEFAULT_MODEL, model)
    (tmp_path / "mine.geometry.pt").write_bytes(b"not a checkpoint")
    win = MainWindow(model_path=str(model))
    qtbot.addWidget(win)
    errors = []
    win.error_shown.connect(errors.append)
    with qtbot.waitSignal(win.model_loaded, timeout=60_000):
        win.show()
    try:
        assert win.session.studio.geometry is None and not win.sampling.geometry.isEnabled()
        assert win.error_dialog is not None and win.error_dialog.isVisible()
        text = win.error_dialog.text()
        assert "mine.pt loaded, but its part geometry networks did not" in text and "mine.geometry.pt" in text
        assert "grass train geometry --model" in text and not errors
        win.error_dialog.accept()
    finally:
        win.close()


def test_a_generator_checkpoint_opens_and_its_samples_draw_through_f_l(qtbot, tmp_path):
    """A checkpoint of the adversarial stage (grass train gan) is a model the window opens; its
    Sampling tab's structures are the decodes of f_l's codes, not of the draws themselves."""
    import torch

    from core.assets import DEFAULT_DATASET, DEFAULT_MODEL
    from core.formats import load_dataset
    from core.model.gan import GanConfig, train_gan
    from grass_app.main import MainWindow

    small = load_dataset(DEFAULT_DATASET, max_hierarchies=1)
    small.shapes = small.shapes[::50]
    train_gan(small, DEFAULT_MODEL, tmp_path / "g", GanConfig(steps=2, batch_size=4, save_every=2), progress=False)
    win = MainWindow(model_path=str(tmp_path / "g" / "last.pt"))
    qtbot.addWidget(win)
    with qtbot.waitSignal(win.model_loaded, timeout=60_000):
        win.show()
    try:
        gen = win.session.studio.model
        assert gen.sampler is not None
        # no part geometry networks beside it: sampling draws boxes, and the box says why
        assert win.session.studio.geometry is None and not win.sampling.geometry.isEnabled()
        assert "last.geometry.pt: part geometry checkpoint not found" in win.sampling.geometry.toolTip()
        win.tabs.setCurrentWidget(win.sampling)
        win.sampling.seed.setValue(7)
        win.sampling.count.setValue(4)
        with qtbot.waitSignal(win.sampling.sampled, timeout=60_000):
            win.sampling.sample_btn.click()
        got = np.stack([s.code for s in win.session.samples])
        z = np.random.default_rng(7).standard_normal((4, gen.n)).astype(np.float32)
        with torch.no_grad():
            want = gen.sample_latent(torch.from_numpy(z)).numpy()
        assert got.shape == (4, gen.n) and np.allclose(got, want, atol=1e-5) and not np.allclose(got, z)
        assert win.sampling.gallery.count() == 4
        win.sampling.gallery.setCurrentRow(0)  # boxes, and no networks to give them volumes: no solid
        assert win.session.current is win.session.samples[0] and not win._needs["solid"][0].isEnabled()
        from core.errors import GrassError

        with pytest.raises(GrassError, match="no part geometry networks are loaded"):
            win.export_solid(tmp_path / "solid.stl")
        assert not (tmp_path / "solid.stl").exists()
    finally:
        win.close()


def test_samples_get_synthesised_part_meshes_and_any_structure_can_be_given_them(default_window, qtbot):
    """The shipped part geometry networks load with the shipped model; the Sampling tab's
    structures then carry synthesised part meshes (§6), drawn as parts, and Explore → Synthesise
    part geometry gives them to a structure shown as boxes."""
    w = default_window
    assert w.session.studio.geometry is not None
    w.tabs.setCurrentWidget(w.sampling)
    assert w.sampling.geometry.isEnabled() and w.sampling.geometry.isChecked()
    w.sampling.seed.setValue(11)
    w.sampling.count.setValue(3)
    with qtbot.waitSignal(w.sampling.sampled, timeout=60_000):
        w.sampling.sample_btn.click()
    s = w.session.samples[1]
    assert s.synthesized and s.has_geometry and len(s.meshes) == len(s.view)
    assert any(len(m.vertices) > 8 for m in s.meshes)  # not boxes
    from grass_app.thumbs import paint_boxes, structure_colors

    def pixels(img):
        img = img.convertToFormat(QtGui.QImage.Format.Format_RGB32)
        return np.frombuffer(bytes(img.constBits()), np.uint8).reshape(img.height(), img.width(), 4)[..., :3]

    boxes = pixels(paint_boxes(s.view.boxes, structure_colors(s), 80))
    shown = pixels(w.sampling._images[1])  # the gallery draws its part meshes, not its boxes
    assert shown.shape == boxes.shape and (shown != boxes).any(-1).mean() > 0.02 and (shown < 250).any()
    w.sampling.gallery.setCurrentRow(1)
    assert w.session.current is s and len(w.viewports.parts.actors) == len(s.meshes)
    assert "synthesised" in w.viewports._notes[0]
    w.sampling.geometry.setChecked(False)
    with qtbot.waitSignal(w.sampling.sampled, timeout=60_000):
        w.sampling.sample_btn.click()
    plain = w.session.samples[1]
    assert not plain.has_geometry and plain.hierarchy.equals(s.hierarchy, atol=1e-5)
    np.testing.assert_array_equal(pixels(w.sampling._images[1]),
                                  pixels(paint_boxes(plain.view.boxes, structure_colors(plain), 80)))
    w.sampling.gallery.setCurrentRow(1)
    action = w._needs["geometry"][0]
    assert action.isEnabled()
    with qtbot.waitSignal(w.session.current_changed, timeout=60_000):
        action.trigger()
    now = w.session.current
    assert now is not plain and now.synthesized and len(now.meshes) == len(plain.view)
    assert len(w.viewports.parts.actors) == len(now.meshes)


def test_a_shape_exports_as_one_solid_mesh(default_window, qtbot, tmp_path):
    """File → Export shape as one solid mesh: a data-set shape's own part meshes, or a sampled
    structure's boxes filled by the part geometry networks, embedded in one volume and meshed
    closed (§6), made in a worker."""
    w = default_window
    s = w.session.current
    assert s.meshes is not None and not s.synthesized and w._needs["solid"][0].isEnabled()
    got = []
    w.export_solid(tmp_path / "own.stl", on_done=got.append)
    qtbot.waitUntil(lambda: bool(got), timeout=60_000)
    m = trimesh.load(got[0], force="mesh")
    lo = np.min([b.corners().min(0) for b in s.view.boxes], axis=0)
    hi = np.max([b.corners().max(0) for b in s.view.boxes], axis=0)
    assert m.is_watertight and np.allclose(m.bounds, [lo, hi], atol=0.03)
    w.tabs.setCurrentWidget(w.sampling)
    w.sampling.geometry.setChecked(False)
    w.sampling.seed.setValue(5)
    w.sampling.count.setValue(2)
    with qtbot.waitSignal(w.sampling.sampled, timeout=60_000):
        w.sampling.sample_btn.click()
    w.sampling.gallery.setCurrentRow(0)
    sample = w.session.current
    assert sample.source == "sample" and not sample.has_geometry and w._needs["solid"][0].isEnabled()
    got.clear()
    w.export_solid(tmp_path / "sample.ply", on_done=got.append)
    qtbot.waitUntil(lambda: bool(got), timeout=60_000)
    solid = trimesh.load(got[0], force="mesh")
    assert solid.is_watertight and solid.volume > 0 and len(solid.vertices) > 8 * len(sample.view.boxes)


def test_the_samples_export_into_a_new_folder(default_window, qtbot, tmp_path, monkeypatch):
    """Sampling ▸ Export all…: every sample's parts (GLB) and hierarchy (JSON) and their codes,
    in a new subfolder of the folder chosen, beside what is there."""
    w = default_window
    w.tabs.setCurrentWidget(w.sampling)
    assert not w.sampling.export_btn.isEnabled()  # nothing sampled yet
    w.sampling.seed.setValue(4)
    w.sampling.count.setValue(3)
    with qtbot.waitSignal(w.sampling.sampled, timeout=60_000):
        w.sampling.sample_btn.click()
    assert w.sampling.export_btn.isEnabled()
    folder = tmp_path / "out"
    (folder / "samples").mkdir(parents=True)
    (folder / "samples" / "mine.txt").write_text("the user's")
    monkeypatch.setattr(QtWidgets.QFileDialog, "getExistingDirectory", lambda *a, **k: str(folder))
    w.sampling.export_btn.click()
    qtbot.waitUntil(lambda: (folder / "samples-2" / "codes.npy").exists() and not w.runner.busy(), timeout=60_000)
    out = folder / "samples-2"
    assert sorted(p.name for p in out.iterdir()) == ["codes.npy"] + [f"sample_{i}.{x}" for i in range(3)
                                                                     for x in ("glb", "json")]
    np.testing.assert_allclose(np.load(out / "codes.npy"), np.stack([s.code for s in w.session.samples]), atol=1e-6)
    s = w.session.samples[2]
    assert s.synthesized  # the shipped networks are loaded: the samples carry part meshes, and so do the files
    scene = trimesh.load(out / "sample_2.glb", force="scene")
    assert len(scene.geometry) == len(s.meshes)
    assert sum(len(g.vertices) for g in scene.geometry.values()) == sum(len(m.vertices) for m in s.meshes)
    assert (folder / "samples" / "mine.txt").read_text() == "the user's" and len(list(folder.iterdir())) == 2


def test_the_interpolated_structure_gets_part_geometry_when_the_slider_rests(default_window, qtbot):
    """Dragging decodes boxes live; once the slider is still for REST_MS, a worker synthesises the
    structure's part meshes and they replace its boxes on screen; moving again drops them."""
    w = default_window
    w.session.set_a()
    w.browser.select_index(300)
    with qtbot.waitSignal(w.interp.ready_changed, timeout=30_000, check_params_cb=lambda *a: w.interp.ready()):
        w.interp.set_b_btn.click()
    qtbot.waitUntil(lambda: w.interp.ready() and not w.interp._fitting, timeout=30_000)  # (fits re-decode)
    assert w.interp.geometry.isEnabled() and w.interp.geometry.isChecked()
    w.interp.slider.setValue(400)
    live = w.session.current
    assert live.source == "decoded" and not live.has_geometry  # boxes while it moves
    w.session.select_node(live.view.root)  # picked while it waits: kept when the meshes land
    qtbot.waitUntil(lambda: w.session.current is not live and w.session.current.synthesized, timeout=30_000)
    now = w.session.current
    assert now.hierarchy is live.hierarchy and len(now.meshes) == len(live.view)
    assert w.session.selected_node == live.view.root
    assert len(w.viewports.parts.actors) == len(now.meshes) and w.session.t == 0.4
    w.interp.slider.setValue(600)  # moving again: boxes, until it rests
    assert not w.session.current.has_geometry
    w.interp.geometry.setChecked(False)
    qtbot.wait(2 * w.interp.REST_MS)
    qtbot.waitUntil(lambda: not w.runner.running, timeout=30_000)
    assert not w.session.current.has_geometry  # unticked: it stays boxes
