"""Augmentation, the frame-free box error, fine-tuning from a checkpoint, inference scoring."""
import numpy as np
import pytest
import torch
from scipy.optimize import linear_sum_assignment

from core.formats import read_grass_folder
from core.hierarchy import AdjNode, BoxNode, Hierarchy, SymNode
from core.model.augment import augment_batch, node_trees, quarter_turns, tilts
from core.model.config import LossWeights, ModelConfig, TrainConfig
from core.model.grassae import GrassAE, box_error
from core.model.params import box_to_param, param_to_box, param_to_symmetry
from core.model.plan import ADJ, BOX, SYM, collate, plan_tree
from core.model.train import CheckpointError, Split, load_model, train
from core.box import OrientedBox


@pytest.fixture(scope="module")
def trees(grass_chairs):
    return read_grass_folder(grass_chairs)[::5]


def _rebuild(b):
    """The hierarchies a batch's arrays describe (post-order, children before parents)."""
    left = np.full(len(b.types), -1)
    right = np.full(len(b.types), -1)
    for adj, lft, rgt, sym, child in b.enc_levels:
        left[adj], right[adj], left[sym] = lft, rgt, child
    made = {}
    for i, t in enumerate(b.types):
        if t == BOX:
            made[i] = BoxNode(param_to_box(b.boxes[i]))
        elif t == ADJ:
            made[i] = AdjNode(made[left[i]], made[right[i]])
        else:
            made[i] = SymNode(made[left[i]], param_to_symmetry(b.syms[i]))
    return [Hierarchy(made[r]) for r in b.roots]


def test_augmentation_moves_each_whole_tree_by_its_own_map(trees):
    b = collate([plan_tree(h, subtrees=False) for h in trees])
    assert augment_batch(b, np.random.default_rng(0), 0.0, 0.0) is b
    a = augment_batch(b, np.random.default_rng(0), 0.2, 0.05)
    rng = np.random.default_rng(0)  # the same draws as augment_batch makes
    s = rng.uniform(0.8, 1.2, size=(b.n_trees, 3))
    t = rng.uniform(-0.05, 0.05, size=(b.n_trees, 3))
    tree = node_trees(b)
    rot = np.zeros(b.n_trees, bool)
    rot[tree[(b.types == SYM) & (b.syms[:, 0] < -0.5)]] = True
    s[rot] = s[rot].mean(axis=1, keepdims=True)
    assert np.array_equal(a.types, b.types) and not np.allclose(a.boxes, b.boxes)
    worst, rel = [], []
    for k, (h0, h1) in enumerate(zip(_rebuild(b), _rebuild(a))):
        e0, e1 = h0.expanded_boxes(), h1.expanded_boxes()
        assert len(e0) == len(e1)  # symmetry groups still expand to the same parts
        want = np.array([x.center for x in e0]) * s[k] + t[k]
        got = np.array([x.center for x in e1])
        d = np.linalg.norm(want[:, None] - got[None], axis=2)
        r, c = linear_sum_assignment(d)
        worst.append(d[r, c].max())
        vol0 = sorted(np.prod(x.lengths) * np.prod(s[k]) for x in e0)
        vol1 = sorted(np.prod(x.lengths) for x in e1)
        rel.append(np.max(np.abs(np.array(vol1) - vol0) / np.maximum(vol0, 1e-9)))
    assert np.median(worst) < 1e-3 and max(worst) < 0.02
    # volumes scale by det S (exactly for axis-aligned boxes, nearly for tilted ones)
    assert np.median(rel) < 0.01 and max(rel) < 0.2
    # the augmented boxes are canonical: re-canonicalising them changes nothing
    leaf = np.nonzero(a.types == BOX)[0]
    again = np.array([box_to_param(param_to_box(a.boxes[i])) for i in leaf])
    assert np.allclose(again, a.boxes[leaf], atol=1e-4)


@pytest.mark.parametrize("tilt", [False, True])
def test_quarter_turns_turn_each_whole_tree_symmetry_groups_included(tilt):
    from core.assets import DEFAULT_DATASET
    from core.formats import load_dataset

    ds = load_dataset(DEFAULT_DATASET, max_hierarchies=1)
    hs = [ds[i].hierarchies[0] for i in range(0, len(ds), 25)]  # every category, all three symmetry kinds
    b = collate([plan_tree(h, subtrees=False) for h in hs])
    kinds = {int(round(k)) for k in b.syms[b.types == SYM, 0]}
    assert kinds == {1, -1, 0}
    a = augment_batch(b, np.random.default_rng(4), 0.0, 0.0, turns=True, tilt=0.5 if tilt else 0.0)
    draws = np.random.default_rng(4)  # the draws turn_batch makes
    k = draws.integers(0, 4, size=b.n_trees)
    assert len(set(k)) == 4
    r = quarter_turns(k)
    if tilt:
        kx = draws.integers(1, 4, size=b.n_trees) * (draws.random(b.n_trees) < 0.5)
        assert 0 < np.count_nonzero(kx) < b.n_trees  # some trees tilted, some upright
        r = r @ tilts(kx)
    refl = (b.types == SYM) & (b.syms[:, 0] > 0.5)
    up = lambda batch: int(np.sum(np.abs(batch.syms[refl, 2]) > 0.99))  # mirror planes across the up axis
    assert up(b) == 0 and (up(a) > 0) == tilt
    for j, (h0, h1) in enumerate(zip(_rebuild(b), _rebuild(a))):
        e0, e1 = h0.expanded_boxes(), h1.expanded_boxes()
        assert len(e0) == len(e1)
        want = np.array([r[j] @ x.center for x in e0])
        got = np.array([x.center for x in e1])
        d = np.linalg.norm(want[:, None] - got[None], axis=2)
        ri, ci = linear_sum_assignment(d)
        assert d[ri, ci].max() < 1e-4, (j, k[j])
        for p0, p1 in zip(ri, ci):  # the same solid, turned: corners match as sets
            c0 = e0[p0].corners() @ r[j].T
            c1 = e1[p1].corners()
            assert np.abs(np.sort(c0, axis=0) - np.sort(c1, axis=0)).max() < 1e-4
    # the turned boxes are canonical, up to the sign of an axis whose two largest components are
    # equal in magnitude (a 45° axis), which no canonical form can fix
    leaf = np.nonzero(a.types == BOX)[0]
    again = np.array([box_to_param(param_to_box(a.boxes[i])) for i in leaf])
    off = np.abs(again - a.boxes[leaf]).max(axis=1) > 1e-5
    for row in a.boxes[leaf][off]:
        m = np.sort(np.abs(np.concatenate([row[6:9], row[9:12]]).reshape(2, 3)), axis=1)
        assert np.any(m[:, 2] - m[:, 1] < 1e-5)
    assert off.mean() < 0.02


def test_frame_free_box_error_ignores_axis_order_and_sign():
    box = OrientedBox(np.array([0.1, 0.2, 0.3]), np.array([0.5, 0.49, 0.1]),
                      np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]]))
    p = torch.tensor(box_to_param(box), dtype=torch.float32)[None]
    swapped = p.clone()
    swapped[0, 3:6] = torch.tensor([0.49, 0.5, 0.1])
    swapped[0, 6:9], swapped[0, 9:12] = p[0, 9:12].clone(), -p[0, 6:9]
    assert float(box_error(swapped, p)) > 1.0  # the plain 12-D error punishes the ambiguity
    assert float(box_error(swapped, p, 1.0)) < 1e-4  # the frame-free one does not
    moved = p.clone()
    moved[0, 0] += 0.1
    longer = p.clone()
    longer[0, 3] += 0.1
    assert float(box_error(moved, p, 1.0)) == pytest.approx(0.01, rel=1e-3)
    assert float(box_error(longer, p, 1.0)) == pytest.approx(0.01, rel=1e-3)


def _small(epochs, **kw):
    return TrainConfig(model=ModelConfig(feature_size=32, hidden_size=48), epochs=epochs, batch_size=16,
                       seed=1, **kw)


def test_augmented_frame_free_training_learns(grass_chairs, tmp_path):
    from core.formats import load_dataset

    ds = load_dataset(grass_chairs)
    ds.shapes = ds.shapes[:40]
    cfg = _small(12, lr=3e-3, augment_scale=0.2, augment_shift=0.03, loss=LossWeights(box_frame=0.5))
    state = train(ds, cfg, tmp_path / "aug", split=Split(list(range(40)), []), progress=False)
    h = state["history"]
    assert h[-1]["train_box"] < 0.6 * h[0]["train_box"]
    model, saved = load_model(tmp_path / "aug" / "last.pt")
    assert saved.augment_scale == 0.2 and saved.loss.box_frame == 0.5
    assert model.score_box_frame == 0.5  # inference scores boxes with the loss the model was trained on

    # fine-tuning: --init loads the weights only (a fresh optimizer and history)
    still = _small(1, lr=0.0)
    tuned = train(ds, still, tmp_path / "tuned", split=Split(list(range(10)), []), progress=False,
                  init=tmp_path / "aug" / "last.pt")
    assert tuned["epoch"] == 1 and len(tuned["history"]) == 1
    for k, v in model.state_dict().items():
        assert torch.equal(v, tuned["model"][k]), k
    other = TrainConfig(model=ModelConfig(feature_size=16, hidden_size=48), epochs=1)
    with pytest.raises(CheckpointError, match="another model config .*feature_size 32, not 16.*pass --feature-size 32"):
        train(ds, other, tmp_path / "bad", split=Split([0], []), progress=False, init=tmp_path / "aug" / "last.pt")


def test_inference_scores_boxes_with_the_training_box_error():
    torch.manual_seed(0)
    model = GrassAE()
    b = OrientedBox.axis_aligned([0.1, 0.2, -0.3], [0.5, 0.3, 0.05])
    plan = collate([plan_tree(Hierarchy(BoxNode(b)), subtrees=False)])
    x = torch.from_numpy(plan.boxes[plan.box_nodes])
    with torch.no_grad():
        pred = model.box_dec(model.box_enc(x))
    got = {}
    for frame in (0.0, 1.0):
        model.score_box_frame = frame
        got[frame] = float(model.recon_errors(plan)[0])
        assert got[frame] == pytest.approx(float(box_error(pred, x, frame)[0]), rel=1e-5)
    assert got[0.0] != pytest.approx(got[1.0], rel=1e-3)


def _tree_error(model, h):
    return float(model.recon_errors(collate([plan_tree(h, subtrees=False)]))[0])


def test_composed_candidate_plans_equal_fresh_plans(trees):
    from core.model.infer import _join_plan
    from core.model.params import symmetry_to_param

    def composed(node):
        if not node.children:
            return plan_tree(Hierarchy(node), subtrees=False)
        if node.type.name == "SYM":
            return _join_plan([composed(node.children[0])], symmetry_to_param(node.symmetry))
        return _join_plan([composed(c) for c in node.children])

    torch.manual_seed(0)
    model = GrassAE()
    fresh = model.recon_errors(collate([plan_tree(h, subtrees=False) for h in trees]))
    made = model.recon_errors(collate([composed(h.root) for h in trees]))
    assert np.allclose(fresh, made, rtol=1e-6, atol=1e-9)


def test_forest_score_and_beam_give_valid_hierarchies(grass_chairs, tmp_path):
    from core.formats import load_dataset
    from core.model.evaluate import layout_of
    from core.model.infer import infer_hierarchy
    from core.procedural import generate
    from core.structure.analyze import analyze_meshes
    from core.structure.synthesis import validate_hierarchy

    ds = load_dataset(grass_chairs)
    ds.shapes = ds.shapes[:40]
    train(ds, _small(3, lr=3e-3), tmp_path / "run", split=Split(list(range(40)), []), progress=False)
    model, _ = load_model(tmp_path / "run" / "last.pt")
    a = analyze_meshes(generate("chair", 8, 0).meshes)
    errs = {}
    for kw in ({"score": "subtree"}, {"beam": 1}, {"beam": 3}, {"beam": 3, "pick": "recon"},
               {"beam": 2, "lookahead": True}, {"beam": 1, "singletons": "zero"}):
        inf = infer_hierarchy(model, a.boxes, a.adjacency, a.symmetries, **kw)
        validate_hierarchy(inf.hierarchy, a.boxes, 1e-3)
        for node in inf.hierarchy.post_order():  # every node's parts are recorded, and only these
            assert inf.parts_of(node)
        assert len(inf.node_parts) == len(inf.hierarchy.post_order())
        errs[str(kw)] = _tree_error(model, inf.hierarchy)
    assert all(np.isfinite(v) for v in errs.values())
    with pytest.raises(ValueError, match="score"):
        infer_hierarchy(model, a.boxes, a.adjacency, a.symmetries, score="best")
    with pytest.raises(ValueError, match="pick"):
        infer_hierarchy(model, a.boxes, a.adjacency, a.symmetries, pick="best")
    with pytest.raises(ValueError, match="singletons"):
        infer_hierarchy(model, a.boxes, a.adjacency, a.symmetries, singletons="none")
    # with unmerged parts scored as nothing, the greedy search's first merge is the candidate tree
    # that reconstructs best (its summed error): the root's deepest first merge is one of those
    from core.structure.synthesis import adjacency_sets, merge_options
    from core.model.infer import _Item

    items = [_Item(BoxNode(b, part=i), frozenset([i])) for i, b in enumerate(a.boxes)]
    adj_opts, sym_opts = merge_options(items, adjacency_sets(len(a.boxes), a.adjacency),
                                       [(s, s.part_maps()) for s in a.symmetries])
    cands = [Hierarchy(AdjNode(items[i].node, items[j].node)) for i, j in adj_opts]
    cands += [Hierarchy(SymNode(items[k].node, s.symmetry)) for s, k, _ in sym_opts]
    cand_errs = model.recon_errors(collate([plan_tree(h, subtrees=False) for h in cands]))
    sums = cand_errs * np.array([sum(n.type.name == "BOX" for n in h.post_order()) for h in cands])
    best = cands[int(np.argmin(sums))]
    greedy = infer_hierarchy(model, a.boxes, a.adjacency, a.symmetries, beam=1, singletons="zero").hierarchy
    firsts = [n for n in greedy.post_order() if n.children and all(not c.children for c in n.children)]
    assert any(Hierarchy(n).equals(best) for n in firsts)
    # picking by teacher-forced error returns the finished tree with the lowest such error
    by_recon = infer_hierarchy(model, a.boxes, a.adjacency, a.symmetries, beam=3, pick="recon")
    assert errs[str({"beam": 3, "pick": "recon"})] == pytest.approx(_tree_error(model, by_recon.hierarchy))
    assert errs[str({"beam": 3, "pick": "recon"})] <= errs[str({"beam": 1})] * 1.5
    # a shape's own layout: the forest search on a real chair covers all its parts
    boxes, adj, syms = layout_of(ds[0])
    inf = infer_hierarchy(model, boxes, adj, syms, beam=2)
    assert inf.parts_of(inf.hierarchy.root) == frozenset(range(len(boxes)))
