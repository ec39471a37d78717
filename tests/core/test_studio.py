import numpy as np
import pytest

from core.assets import DEFAULT_DATASET, DEFAULT_MODEL
from core.errors import GrassError
from core.formats import load_dataset
from core.model.grassae import CodeError
from core.model.train import CheckpointError
from core.studio import Studio, shape_structure


@pytest.fixture(scope="module")
def studio():
    return Studio.load(DEFAULT_MODEL)


@pytest.fixture(scope="module")
def ds():
    return load_dataset(DEFAULT_DATASET, max_hierarchies=1)


def test_dataset_shape_structure_has_meshes_and_code(studio, ds):
    s = studio.structure_of(ds[3], index=3)
    assert s.has_geometry and len(s.meshes) == len(ds[3].parts) and s.index == 3
    assert s.code.shape == (studio.feature_size,) and np.all(np.isfinite(s.code))
    assert sorted(s.view.box_part.tolist()) == list(range(len(ds[3].parts)))
    bare = shape_structure(ds[3], meshes=False)
    assert bare.code is None and bare.meshes is None


def test_interpolation_end_points_decode_like_the_shapes(studio, ds):
    za, zb = studio.encode([ds[0].hierarchy, ds[300].hierarchy])
    strip = studio.interpolate(za, zb, [0.0, 0.5, 1.0])
    assert [s.source for s in strip] == ["decoded"] * 3
    np.testing.assert_allclose(strip[0].code, za, atol=1e-6)
    np.testing.assert_allclose(strip[2].code, zb, atol=1e-6)
    np.testing.assert_allclose(strip[1].code, (za + zb) / 2, atol=1e-6)
    assert len(strip[0].view) > 0 and len(strip[2].view) > 0


def test_sampling_is_deterministic_in_the_seed(studio):
    a = studio.sample(6, seed=5, spread=1.0)
    b = studio.sample(6, seed=5, spread=1.0)
    c = studio.sample(6, seed=6, spread=1.0)
    # equal to 1e-5: float32 products of equal rows can differ in the last bits between batch rows
    assert all(x.hierarchy.equals(y.hierarchy, atol=1e-5) for x, y in zip(a, b))
    assert not np.allclose(np.array([x.code for x in a]), np.array([x.code for x in c]))
    zero = studio.sample(2, seed=1, spread=0.0)
    assert np.all(zero[0].code == 0) and zero[0].hierarchy.equals(zero[1].hierarchy, atol=1e-5)
    with pytest.raises(GrassError):
        studio.sample(0, seed=1)
    with pytest.raises(GrassError):
        studio.sample(2, seed=1, spread=float("nan"))
    with pytest.raises(CodeError):
        studio.decode(np.full(studio.feature_size, np.inf))


def test_bad_checkpoint(tmp_path):
    bad = tmp_path / "x.pt"
    bad.write_bytes(b"garbage")
    with pytest.raises(CheckpointError, match="x.pt"):
        Studio.load(bad)
    with pytest.raises(CheckpointError, match="not found"):
        Studio.load(tmp_path / "missing.pt")


def test_import_json_layout_and_mesh(studio, tmp_path):
    import json

    from core.procedural import generate

    from core.structure.fitting import fit_box

    g = generate("chair", 2, 3)
    p = tmp_path / "boxes.json"
    p.write_text(json.dumps({"boxes": [fit_box(m).to_vector().tolist() for m in g.meshes]}))
    seen = []
    s = studio.import_file(p, progress=lambda d, t, msg: seen.append(d))
    assert s.source == "imported" and s.meshes is None and s.labels is None
    assert sorted(s.view.box_part.tolist()) == list(range(len(g.parts)))
    assert np.abs(np.array([b.center for b in s.view.boxes]) - s.parts[s.view.box_part, :3]).max() < 1e-6
    assert s.code.shape == (studio.feature_size,) and seen == [0, 2, 3, 4]
    # the imported code is fitted to the parts: its decode is nearer them than the latent mean's
    from core.box import boxes_from_array
    from core.model.metrics import box_chamfer

    mean = studio.encode([s.hierarchy])[0]
    assert not np.allclose(mean, s.code)
    target = boxes_from_array(s.parts)
    fitted, plain = (box_chamfer(target, x.hierarchy.expanded_boxes(), seed=0) for x in studio.decode(np.stack([s.code, mean])))
    assert fitted < plain
    from core.errors import GrassError

    class Stop(Exception):
        pass

    def stop():
        raise Stop()

    with pytest.raises(Stop):  # cancelling between stages
        studio.import_file(p, check=stop)
    bad = tmp_path / "bad.json"
    bad.write_text('{"boxes": []}')
    with pytest.raises(GrassError, match="bad.json"):
        studio.import_file(bad)


def test_interpolation_checks_its_end_points(studio):
    z = np.zeros(studio.feature_size, np.float32)
    with pytest.raises(CodeError, match="another model"):
        studio.interpolate(z, np.zeros(3), [0.5])
    with pytest.raises(CodeError):
        studio.decode(np.zeros((2, studio.feature_size + 1)))
    with pytest.raises(GrassError, match="seed"):
        studio.sample(2, seed=-1)
    for args, what in (((2.5, 1), "count"), (("3", 1), "count"), ((2, float("nan")), "seed"),
                       ((2, 1, "1"), "spread"), ((2 ** 40, 1), "count"), ((2, 1, 1e39), "spread")):
        with pytest.raises(GrassError, match=what):
            studio.sample(*args)
    for ts in ([[0.1, 0.2]], [float("nan")], ["x"]):
        with pytest.raises(GrassError, match="interpolation steps"):
            studio.interpolate(z, z, ts)
    for codes in ([[0.0] * 3, [0.0]], np.array(["a"] * studio.feature_size), np.zeros(studio.feature_size) * 1j):
        with pytest.raises(CodeError, match="real numbers"):
            studio.decode(codes)
    with pytest.raises(GrassError, match="1 names for 3 codes"):
        studio.decode(np.zeros((3, studio.feature_size)), names=["a"])
    h = studio.sample(1, seed=2)[0].hierarchy
    for steps in (float("nan"), float("inf"), -5, 2.5):
        with pytest.raises(GrassError, match="refinement steps"):
            studio.refined_codes([h], steps=steps)
    many = studio.sample(40, seed=3)  # decoded in chunks, same as one batch
    one = studio.decode(np.array([s.code for s in many]))
    assert all(a.hierarchy.equals(b.hierarchy, atol=1e-5) for a, b in zip(many, one))


def test_a_shape_without_a_stored_hierarchy_is_shown_with_one_given(ds):
    import copy

    from core.errors import HierarchyError

    bare = copy.copy(ds[0])
    bare.hierarchies = []
    with pytest.raises(HierarchyError, match="no hierarchy"):
        shape_structure(bare, meshes=False)
    h = ds[0].hierarchies[-1]  # e.g. one inferred when indexing
    st = shape_structure(bare, index=0, meshes=False, hierarchy=h)
    assert st.hierarchy is h and sorted(st.view.box_part.tolist()) == list(range(len(bare.parts)))


def test_an_import_locks_the_model_for_one_search_step_at_a_time(studio, tmp_path):
    """The hierarchy search of an import (seconds for many parts) must not hold the model lock
    throughout, or the GUI thread's live decodes wait for all of it: between its steps (where
    ``check`` is called) the lock is free, and every model call inside it is made under it."""
    import json

    from core.procedural import generate
    from core.structure.fitting import fit_box

    g = generate("chair", 2, 3)
    p = tmp_path / "boxes.json"
    p.write_text(json.dumps({"boxes": [fit_box(m).to_vector().tolist() for m in g.meshes]}))
    stages, held = [], []
    studio.import_file(p, progress=lambda d, t, msg: stages.append(msg),
                       check=lambda: held.append((stages[-1], studio._lock.locked())))
    during = [h for stage, h in held if stage == "inferring the hierarchy"]
    assert len(during) >= 5 and not any(during)
    calls = []
    real = studio.model.recon_errors

    def spy(*a, **k):
        calls.append(studio._lock.locked())
        return real(*a, **k)

    studio.model.recon_errors = spy
    try:
        studio.import_file(p)
    finally:
        del studio.model.recon_errors
    assert calls and all(calls)


def test_an_import_in_millimetres_is_scaled_to_the_models_size(studio, tmp_path):
    import json

    from core.procedural import generate
    from core.structure.fitting import fit_box

    from core.box import OrientedBox

    g = generate("chair", 2, 3)
    boxes = [fit_box(m) for m in g.meshes]
    pts = np.concatenate([b.corners() for b in boxes])
    k, c = 1.4 / np.ptp(pts, axis=0).max(), 0.5 * (pts.min(0) + pts.max(0))  # exactly the model's size
    vectors = [OrientedBox((b.center - c) * k, b.lengths * k, b.axes).to_vector() for b in boxes]
    p1, p2 = tmp_path / "m.json", tmp_path / "mm.json"
    p1.write_text(json.dumps({"boxes": [v.tolist() for v in vectors]}))
    mm = [np.concatenate([v[:3] * 1000 + [500, 0, 0], v[3:6] * 1000, v[6:]]) for v in vectors]
    p2.write_text(json.dumps({"boxes": [v.tolist() for v in mm]}))
    a, b = studio.import_file(p1), studio.import_file(p2)
    assert a.scale == 1.0 and 0.5e-3 < b.scale < 2e-3  # the chair as it is; the millimetres scaled
    extent = lambda s: float(np.ptp(np.concatenate([x.corners() for x in s.view.boxes]), axis=0).max())  # noqa: E731
    assert extent(b) == pytest.approx(1.4, rel=1e-6) and extent(a) == pytest.approx(extent(b) / b.scale / 1000)
    assert [n.type for n in b.hierarchy.post_order()] == [n.type for n in a.hierarchy.post_order()]


def test_the_model_lock_goes_to_waiters_in_turn_and_a_waiter_that_gives_up_blocks_nobody():
    import threading
    import time

    from core.studio import _FairLock

    lock, order = _FairLock(), []

    def take(name):
        with lock:
            order.append(name)

    def queued(k):  # k callers are waiting behind the holder
        t = time.monotonic()
        while lock._next - lock._serving - 1 < k:
            assert time.monotonic() - t < 10
            time.sleep(0.001)

    lock.acquire()  # a worker's step holds the model …
    first = threading.Thread(target=take, args=("gui",))
    first.start()
    queued(1)
    lock.release()
    lock.acquire()  # … releases it and asks again at once: it waits for the caller queued before it
    order.append("worker")
    lock.release()
    first.join(10)
    assert order == ["gui", "worker"]
    # a waiter that stops waiting (an interrupt) gives its turn on
    lock.acquire()
    gave_up = threading.Event()

    def impatient():
        real = lock._cond.wait

        def wait(*a, **k):
            real(0.01)
            gave_up.set()
            raise KeyboardInterrupt

        lock._cond.wait = wait
        try:
            lock.acquire()
        except KeyboardInterrupt:
            pass
        finally:
            lock._cond.wait = real

    t1 = threading.Thread(target=impatient)
    t1.start()
    assert gave_up.wait(10)
    t1.join(10)
    t2 = threading.Thread(target=take, args=("after",))
    t2.start()
    queued(1)
    lock.release()
    t2.join(10)
    assert not t2.is_alive() and order[-1] == "after" and lock._abandoned == set()


def test_part_geometry_is_synthesised_for_samples_and_for_shapes_in_part_order(ds, tmp_path):
    from core.assets import DEFAULT_GEOMETRY
    from core.box import boxes_from_array
    from core.errors import ModelNotReadyError
    from core.partgeom.network import GeometryModelError, load_geometry, save_geometry

    st = Studio.load(DEFAULT_MODEL)
    samples = st.sample(3, seed=2)
    with pytest.raises(ModelNotReadyError, match="no part geometry model"):
        st.with_geometry(samples)
    net, _ = load_geometry(DEFAULT_GEOMETRY)
    other = tmp_path / "other.pt"
    save_geometry(other, net, "0123456789abcdef")  # the same networks, said to be for another encoder
    with pytest.raises(GeometryModelError, match="another autoencoder"):
        st.load_geometry(other)
    assert st.geometry is None
    st.load_geometry()
    out = st.with_geometry(samples)
    for s, g in zip(samples, out):
        assert s.meshes is None and not s.synthesized  # the originals are kept
        assert g.synthesized and g.has_geometry and len(g.meshes) == len(s.view) == len(g.view)
        assert sorted(g.view.box_part.tolist()) == list(range(len(g.meshes)))
        assert g.hierarchy is s.hierarchy and np.array_equal(g.code, s.code)
    shape = st.structure_of(ds[3], index=3, meshes=False)
    synth = st.with_geometry([shape])[0]
    boxes = boxes_from_array(ds[3].parts)
    assert len(synth.meshes) == len(boxes) and synth.labels == ds[3].labels
    for m, b in zip(synth.meshes, boxes):  # part i's mesh lies in part i's box
        assert np.all(np.abs(b.to_local(m.vertices)) <= b.half_lengths + b.lengths / 16 + 1e-6)
