import json
import subprocess
import sys

import numpy as np
import pytest
import trimesh

from core.formats import load_dataset
from core.model.config import TrainConfig
from core.model.evaluate import eval_recon
from core.model.infer import hierarchy_json, infer_hierarchy
from core.model.train import Split, train
from core.procedural import generate
from core.segmented import load_boxes_json, load_parts
from core.errors import GrassFormatError
from core.structure.analyze import analyze_meshes
from core.structure.synthesis import validate_hierarchy
from tests.meshes import write_obj


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory, grass_chairs):
    ds = load_dataset(grass_chairs)
    ds.shapes = ds.shapes[:40]
    out = tmp_path_factory.mktemp("run")
    train(ds, TrainConfig(epochs=2, batch_size=20), out, split=Split(list(range(40)), []), progress=False)
    return out / "last.pt"


def _members(node, out):
    if node["type"] == "SYM":
        out.append(node)
    for c in node.get("children", []):
        _members(c, out)
    return out


def _leaves(node):
    if node["type"] == "BOX":
        return [node["part"]]
    return [p for c in node["children"] for p in _leaves(c)]


def test_infer_covers_every_part_of_a_segmented_obj(checkpoint, tmp_path):
    g = generate("chair", 7, 0)  # a swivel chair: a rotational group
    path = tmp_path / "chair.obj"
    write_obj(path, g.meshes, [f"{l}{i}" for i, l in enumerate(g.labels)])
    meshes, names = load_parts(path)
    assert len(meshes) == len(g.parts) and names[0] == "seat0"
    r = subprocess.run([sys.executable, "-m", "core", "infer", str(path), "--model", str(checkpoint), "--json"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    tree = json.loads(r.stdout)
    covered = set(_leaves(tree))
    syms = _members(tree, [])
    for s in syms:
        covered |= set(s["members"])
        assert s["symmetry"] in ("reflection", "rotation", "translation") and len(s["members"]) >= 2
    assert covered == set(range(len(g.parts)))
    assert any(s["symmetry"] == "rotation" and len(s["members"]) >= 4 for s in syms) or not syms
    r = subprocess.run([sys.executable, "-m", "core", "infer", str(path), "--model", str(checkpoint), "--json",
                        "--symmetric"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    tree = json.loads(r.stdout)
    groups = _members(tree, [])
    assert any(s["symmetry"] == "rotation" and len(s["members"]) >= 4 for s in groups)  # the legs grouped first


def test_inferred_hierarchy_is_valid_and_json_lists_members(checkpoint):
    from core.model.train import load_model

    model, _ = load_model(checkpoint)
    g = generate("chair", 8, 0)
    a = analyze_meshes(g.meshes)
    inf = infer_hierarchy(model, a.boxes, a.adjacency, a.symmetries)
    validate_hierarchy(inf.hierarchy, a.boxes, 1e-3)
    js = hierarchy_json(inf)
    assert js["type"] in ("ADJ", "SYM")
    assert sorted(_leaves(js)) == sorted(leaf.part for leaf in inf.hierarchy.leaves())
    syms = []

    def walk(n):
        if n["type"] == "SYM":
            syms.append(n)
        for c in n.get("children", []):
            walk(c)

    walk(js)
    assert syms  # chair 8 has mirrored legs and arms
    orbits = [set(o) for s in a.symmetries for o in s.orbits]
    for n in syms:  # a group's members: its generator's leaves and images of them under the analysis' symmetries
        gen = set(_leaves(n))
        reach = set(gen)
        while True:  # (nested groups: images of images)
            more = reach.union(*[o for o in orbits if o & reach])
            if more == reach:
                break
            reach = more
        assert gen < set(n["members"]) <= reach
    # every part is a leaf or a member of some group
    assert set(_leaves(js)) | set().union(*[set(n["members"]) for n in syms]) == set(range(len(a.boxes)))


def test_json_boxes_and_glb_inputs(checkpoint, tmp_path):
    g = generate("candelabra", 0, 0)
    boxes = analyze_meshes(g.meshes).boxes
    (tmp_path / "layout.json").write_text(json.dumps({"boxes": [b.to_vector().tolist() for b in boxes]}))
    assert len(load_boxes_json(tmp_path / "layout.json")) == len(boxes)
    r = subprocess.run([sys.executable, "-m", "core", "infer", str(tmp_path / "layout.json"), "--model", str(checkpoint)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout.count("BOX") >= 1
    r = subprocess.run([sys.executable, "-m", "core", "infer", str(tmp_path / "layout.json"), "--model", str(checkpoint),
                        "--json"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    js = json.loads(r.stdout)
    js = js.get("hierarchy", js)
    covered, stack = set(), [js]
    while stack:  # every box of the layout is a leaf or a member of a group
        n = stack.pop()
        if n["type"] == "BOX":
            covered.add(n["part"])
        covered |= set(n.get("members", []))
        stack += n.get("children", [])
    assert covered == set(range(len(boxes)))
    scene = trimesh.Scene()
    for i, m in enumerate(g.meshes):
        scene.add_geometry(m, node_name=f"part{i}")
    scene.export(tmp_path / "c.glb")
    meshes, names = load_parts(tmp_path / "c.glb")
    assert len(meshes) == len(g.parts)


@pytest.mark.parametrize("content, msg", [
    ('{"boxes": []}', "at least one box"),
    ('{"boxes": [[1, 2, 3]]}', "box 0"),
    ("not json", "not a readable JSON"),
])
def test_bad_json_layouts(tmp_path, content, msg):
    p = tmp_path / "x.json"
    p.write_text(content)
    with pytest.raises(GrassFormatError, match=msg):
        load_boxes_json(p)


def test_bad_mesh_files(tmp_path):
    (tmp_path / "bad.obj").write_text("v 0 0 0\nf 1 2 3\n")
    with pytest.raises(GrassFormatError, match="does not exist"):
        load_parts(tmp_path / "bad.obj")
    (tmp_path / "x.xyz").write_text("1")
    with pytest.raises(GrassFormatError, match="unsupported"):
        load_parts(tmp_path / "x.xyz")
    r = subprocess.run([sys.executable, "-m", "core", "infer", str(tmp_path / "bad.obj")], capture_output=True, text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr


def test_eval_recon_reports_all_figures(checkpoint, grass_chairs):
    from core.model.train import load_model

    model, _ = load_model(checkpoint)
    res = eval_recon(model, load_dataset(grass_chairs), list(range(240, 246)))
    for k in ("topology_exact", "box_count_exact", "center_error", "box_chamfer"):
        assert set(res[k]) == {"given", "inferred"}
        assert all(np.isfinite(v) and v >= 0 for v in res[k].values())
    assert res["shapes"] == 6 and res["refine_steps"] == 0


def test_refined_codes_fit_their_shapes_better(checkpoint, grass_chairs):
    import torch

    from core.model.evaluate import reconstruct
    from core.model.metrics import box_chamfer
    from core.model.plan import collate, plan_tree
    from core.model.refine import RefineSettings, refine_codes
    from core.model.train import load_model

    model, cfg = load_model(checkpoint)
    before = {k: v.clone() for k, v in model.state_dict().items()}
    hs = [s.hierarchy for s in load_dataset(grass_chairs).shapes[240:250]]
    mu, _ = model.encode(collate([plan_tree(h, subtrees=False) for h in hs]))
    assert np.array_equal(refine_codes(model, hs, RefineSettings(steps=0)), mu)
    z = refine_codes(model, hs, RefineSettings(steps=60), cfg.loss)
    assert z.shape == mu.shape and np.isfinite(z).all() and not np.allclose(z, mu)
    for k, v in model.state_dict().items():  # the networks stay as they were
        assert torch.equal(v, before[k]), k
    assert all(p.requires_grad for p in model.parameters())
    tg = [h.expanded_boxes() for h in hs]
    plain = [box_chamfer(t, d.expanded_boxes(), seed=i) for i, (t, d) in enumerate(zip(tg, model.decode(mu)))]
    fitted = [box_chamfer(t, d.expanded_boxes(), seed=i)
              for i, (t, d) in enumerate(zip(tg, reconstruct(model, hs, RefineSettings(steps=60), cfg.loss)))]
    assert np.mean(fitted) < 0.9 * np.mean(plain)
    res = eval_recon(model, load_dataset(grass_chairs), list(range(240, 243)), RefineSettings(steps=5), cfg.loss)
    assert res["refine_steps"] == 5


def test_refinement_ignores_a_translations_redundant_offset(monkeypatch):
    """Decoding builds a translation group from its step and k alone, so refinement must not fit
    q = (k − 1)·step: codes refined against any q are the same."""
    import core.model.refine as R
    from core.assets import DEFAULT_DATASET, DEFAULT_MODEL
    from core.model.plan import SYM
    from core.model.train import load_model

    model, cfg = load_model(DEFAULT_MODEL)
    ds = load_dataset(DEFAULT_DATASET, max_hierarchies=1)
    hs = [s.hierarchies[0] for s in ds.shapes[:40]]
    settings = R.RefineSettings(steps=15)
    want = R.refine_codes(model, hs, settings, cfg.loss)
    real, encode = R.collate, model.encode_nodes

    def shifted(plans):  # the targets get another q; the encoder still sees the true one
        b, b0 = real(plans), real(plans)
        t = (b.types == SYM) & (b.syms[:, 0] == 0.0)
        assert t.any()  # the trees have translations, so the test can fail
        b.syms[t, 4:7] += 0.7
        monkeypatch.setattr(model, "encode_nodes", lambda _: encode(b0))
        return b

    monkeypatch.setattr(R, "collate", shifted)
    assert np.allclose(R.refine_codes(model, hs, settings, cfg.loss), want, atol=1e-6)


def test_orbits_say_which_assemblies_break_a_symmetry():
    from core.model.infer import _Orbits
    from core.structure.symmetry_detect import DetectedSymmetry
    from core.symmetry import Symmetry

    mirror = DetectedSymmetry(Symmetry.reflection([1.0, 0, 0], [0, 0, 0]), [(1, 2), (3, 4)])
    o = _Orbits([mirror])
    f = frozenset
    assert o.breaks(f({1}), f({0}))  # a member with a part the mirror fixes (M1: group first)
    assert o.breaks(f({1}), f({2}))  # a member with its own image (the group explains it)
    assert not o.breaks(f({1}), f({3}))  # leg and foot: their images are apart too (M2)
    assert not o.breaks(f({1, 2}), f({0}))  # the formed group with the fixed bar (A1)
    assert not o.breaks(f({0}), f({5}))
    row = DetectedSymmetry(Symmetry.translation([0.3, 0, 0], 3), [(1, 2, 3)])
    t = _Orbits([row])
    assert t.breaks(f({1}), f({2})) and t.breaks(f({2}), f({0}))
    assert not t.breaks(f({1, 2}), f({3}))  # already broken (two of three members): no constraint left


@pytest.mark.parametrize("category", ["chair", "bike", "excavator"])
def test_symmetric_search_never_assembles_a_member_before_its_group(category):
    """Random weights choose the merges; the constraint alone must keep every assembly
    symmetry-preserving, and the tree must still cover every part."""
    import torch

    from core.hierarchy import NodeType
    from core.model.grassae import GrassAE
    from core.model.infer import _Orbits

    torch.manual_seed(3)
    model = GrassAE().eval()
    g = generate(category, 5, 0)
    a = analyze_meshes(g.meshes)
    assert a.symmetries, "the shape needs a symmetry for the test to mean anything"
    orbits = _Orbits(a.symmetries)
    inf = infer_hierarchy(model, a.boxes, a.adjacency, a.symmetries, beam=1, symmetric=True)
    validate_hierarchy(inf.hierarchy, a.boxes, 1e-3)

    def broken(h):
        return [n for n in h.hierarchy.post_order() if n.type is NodeType.ADJ
                and orbits.breaks(h.parts_of(n.left), h.parts_of(n.right))]

    assert broken(inf) == []
    assert sorted(leaf.part for leaf in inf.hierarchy.leaves()) != [] and inf.parts_of(inf.hierarchy.root) == \
        frozenset(range(len(a.boxes)))


def test_symmetric_search_follows_m1_and_m2_whatever_the_weights():
    """The rule arrangements of M1 (a mirrored pair on a bar) and M2 (mirrored legs with feet):
    unconstrained, random weights sometimes assemble a member with the bar first or mirror the
    legs alone; constrained, never."""
    import torch

    from core.evaluation.rules import rule_cases
    from core.model.grassae import GrassAE

    cases = [c for c in rule_cases() if c.rule in ("M1", "M2")]
    plain_misses = 0
    for seed in range(6):
        torch.manual_seed(seed)
        model = GrassAE().eval()
        for c in cases:
            plain = infer_hierarchy(model, c.boxes, c.adjacency, c.symmetries, beam=1)
            plain_misses += not c.check(plain)
            inf = infer_hierarchy(model, c.boxes, c.adjacency, c.symmetries, beam=1, symmetric=True)
            assert c.check(inf), (seed, c.rule, c.variant)
    assert plain_misses > 0


def test_refinement_locks_the_model_one_step_at_a_time_and_stops_on_request():
    """Studio.refined_codes holds the model lock for one step, not for the whole fit (so the GUI
    thread's decodes wait milliseconds), never touches the parameters' gradients, and a check
    that raises stops it between steps."""
    import threading

    from core.assets import DEFAULT_DATASET
    from core.studio import Studio

    class CountingLock:
        def __init__(self):
            self.lock, self.entered, self.held = threading.Lock(), 0, False

        def __enter__(self):
            self.lock.acquire()
            assert not self.held
            self.entered += 1
            self.held = True

        def __exit__(self, *exc):
            self.held = False
            self.lock.release()

    studio = Studio.load()
    hs = [s.hierarchies[0] for s in load_dataset(DEFAULT_DATASET, max_hierarchies=1).shapes[:3]]
    studio._lock = lock = CountingLock()
    checks = []
    z = studio.refined_codes(hs, steps=8, check=lambda: checks.append(lock.held))
    assert z.shape == (3, studio.feature_size) and np.isfinite(z).all()
    assert lock.entered == 1 + 9 and not lock.held  # the encode, then each of the 9 passes alone
    assert len(checks) == 9 and not any(checks)  # every check runs with the model free
    assert all(p.grad is None for p in studio.model.parameters())

    class Stop(Exception):
        pass

    calls = []

    def stop_after_three():
        calls.append(1)
        if len(calls) > 3:
            raise Stop()

    with pytest.raises(Stop):
        studio.refined_codes(hs, steps=50, check=stop_after_three)
    assert len(calls) == 4 and not lock.held and not any(p.grad is not None for p in studio.model.parameters())


def test_a_single_part_is_a_one_leaf_hierarchy_and_piles_of_contacts_are_refused(checkpoint):
    from core.box import OrientedBox
    from core.errors import HierarchyError
    from core.model.infer import MAX_CONTACTS

    from core.model.train import load_model

    model, _ = load_model(checkpoint)
    one = infer_hierarchy(model, [OrientedBox.axis_aligned([0, 0, 0], [1, 0.5, 0.2])], [], [])
    assert not one.hierarchy.root.children and one.hierarchy.root.part == 0 and one.parts_of(one.hierarchy.root) == {0}
    n = 60  # 60 coincident boxes: every pair touches, 1770 pairs
    boxes = [OrientedBox.axis_aligned([0, 0, 0], [0.3, 0.3, 0.3]) for _ in range(n)]
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    assert len(pairs) > MAX_CONTACTS
    with pytest.raises(HierarchyError, match="pairs of the 60 parts touch"):
        infer_hierarchy(model, boxes, pairs, [])


def test_inference_stops_when_asked():
    from core.assets import DEFAULT_DATASET, DEFAULT_MODEL
    from core.model.evaluate import layout_of
    from core.model.train import load_model

    class Stop(Exception):
        pass

    model, _ = load_model(DEFAULT_MODEL)
    layout = layout_of(load_dataset(DEFAULT_DATASET, max_hierarchies=1)[0])
    calls = []

    def check():
        calls.append(1)
        if len(calls) == 3:
            raise Stop()

    with pytest.raises(Stop):
        infer_hierarchy(model, *layout, check=check)
    assert len(calls) == 3  # checked before each merge step
    steps = []
    infer_hierarchy(model, *layout, progress=lambda done, total: steps.append((done, total)))
    n = len(layout[0])
    assert steps[0] == (0, n - 1) and steps[-1] == (n - 1, n - 1) and len(steps) >= 3
    assert all(a[0] <= b[0] for a, b in zip(steps, steps[1:])) and {t for _, t in steps} == {n - 1}


def test_obj_vertices_need_three_coordinates(tmp_path):
    p = tmp_path / "flat.obj"
    p.write_text("v 0 0\nv 1 0\nv 0 1\nv 1 1\nv 0.5 2\nv 2 2\nf 1 2 3\n")  # 2-D points would regroup into 3-D ones
    with pytest.raises(GrassFormatError, match="line 1: malformed 'v'"):
        load_parts(p)


def test_a_member_stranded_by_an_earlier_merge_is_joined_to_its_image():
    """Part 0 touches 1, and 2 is 0's mirror image touching nothing: a search that assembles 0
    with 1 first strands 2; every search setting must still finish, joining 2 by its symmetry."""
    from core.assets import DEFAULT_MODEL
    from core.box import OrientedBox
    from core.model.train import load_model
    from core.structure.symmetry_detect import DetectedSymmetry
    from core.symmetry import Symmetry

    model, _ = load_model(DEFAULT_MODEL)
    boxes = [OrientedBox.axis_aligned([x, 0, 0], [0.3, 0.3, 0.3]) for x in (-0.6, 0.0, 0.6)]
    syms = [DetectedSymmetry(Symmetry.reflection([1, 0, 0], [0, 0, 0]), [(0, 2)])]
    for kw in ({"beam": 1}, {"beam": 8}, {"score": "subtree"}, {"singletons": "zero"}, {"symmetric": True}):
        inf = infer_hierarchy(model, boxes, [(0, 1)], syms, **kw)
        assert inf.parts_of(inf.hierarchy.root) == frozenset({0, 1, 2}), kw
        assert sorted(b.center[0] for b in inf.hierarchy.expanded_boxes()) == pytest.approx([-0.6, 0.0, 0.6]), kw


def test_layouts_naming_missing_parts_or_impossible_orbits_are_typed_errors():
    from core.assets import DEFAULT_MODEL
    from core.box import OrientedBox
    from core.errors import HierarchyError
    from core.model.train import load_model
    from core.structure.symmetry_detect import DetectedSymmetry
    from core.symmetry import Symmetry

    model, _ = load_model(DEFAULT_MODEL)
    boxes = [OrientedBox.axis_aligned([x, 0, 0], [0.3, 0.3, 0.3]) for x in (-0.3, 0.0, 0.3)]
    refl = Symmetry.reflection([1, 0, 0], [0, 0, 0])
    chain = [(0, 1), (1, 2)]
    for adjacency, syms, what in (([(1, 5)], [], "adjacency pair (1, 5)"), ([(1, -1)], [], "adjacency pair (1, -1)"),
                                  (chain, [DetectedSymmetry(refl, [(0, 7)])], "orbit (0, 7) names a part"),
                                  (chain, [DetectedSymmetry(refl, [(0, -1)])], "orbit (0, -1) names a part"),
                                  (chain, [DetectedSymmetry(refl, [(0, 1, 2)])], "cannot have the orbit (0, 1, 2)")):
        with pytest.raises(HierarchyError, match=what.replace("(", r"\(").replace(")", r"\)")):
            infer_hierarchy(model, boxes, adjacency, syms)
    with pytest.raises(HierarchyError, match="beam must be a whole number"):
        infer_hierarchy(model, boxes, chain, [], beam=float("nan"))


def test_a_layout_in_another_unit_is_searched_at_the_models_size_and_answered_in_its_own():
    from core.assets import DEFAULT_DATASET, DEFAULT_MODEL
    from core.model.evaluate import layout_of
    from core.model.infer import model_scale, scaled_box, scaled_symmetry
    from core.model.train import load_model
    from core.structure.symmetry_detect import DetectedSymmetry

    model, _ = load_model(DEFAULT_MODEL)
    ds = load_dataset(DEFAULT_DATASET)
    for i in (0, 510, 905):
        boxes, adj, syms = layout_of(ds[i])
        k0, c0 = model_scale(np.concatenate([b.corners() for b in boxes]))
        assert k0 == 1.0 and not np.any(c0)  # the data set's shapes are taken as they are
        here = infer_hierarchy(model, boxes, adj, syms, symmetric=True)
        for k, c in ((1.0, np.array([3.0, -2.0, 1.0])), (100.0, np.array([3.0, -2.0, 1.0]))):  # off-centre; in mm
            moved = [scaled_box(b, k, -c / k) for b in boxes]  # each point p ↦ k p + c
            moved_syms = [DetectedSymmetry(scaled_symmetry(d.symmetry, k, -c / k), list(d.orbits)) for d in syms]
            there = infer_hierarchy(model, moved, adj, moved_syms, symmetric=True)
            assert [n.type for n in there.hierarchy.post_order()] == [n.type for n in here.hierarchy.post_order()]
            want = sorted(tuple(np.round(b.center * k + c, 4)) for b in here.hierarchy.expanded_boxes())
            got = sorted(tuple(np.round(b.center, 4)) for b in there.hierarchy.expanded_boxes())
            assert np.allclose(got, want, atol=1e-3)  # the answer is in the input's units and place
            assert all(leaf.box is moved[leaf.part] for leaf in there.hierarchy.leaves())
    # a model trained on shapes ten times larger searches the data set's shapes at its own size
    model.shape_extent = 14.0
    assert model_scale(np.concatenate([b.corners() for b in boxes]), model.shape_extent)[0] > 5
