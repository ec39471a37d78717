"""Training pairs, IoU, and a real (small) training run of the part geometry networks."""
import numpy as np
import pytest

from core.dataset import DataSet
from core.errors import GrassError
from core.model.train import load_model
from core.partgeom.network import check_pair, load_geometry
from core.partgeom.train import GeometryTrainConfig, build_part_set, iou, train_geometry


def test_iou_of_known_cases():
    a = np.zeros((3, 4, 4, 4), bool)
    b = a.copy()
    a[0] = True
    b[0] = True  # identical: 1
    a[1, :2] = True
    b[1, 2:] = True  # disjoint: 0
    a[2] = True
    b[2, :2] = True  # half: 0.5
    np.testing.assert_allclose(iou(a, b), [1.0, 0.0, 0.5])
    assert iou(np.zeros((1, 2, 2, 2), bool), np.zeros((1, 2, 2, 2), bool))[0] == 1.0  # both empty


def test_pairs_are_the_generator_leaves_with_their_part_meshes(shipped_ae, few_shapes):
    pick = [0, 10, 14]  # a chair, a bike, an airplane
    assert [few_shapes[i].category for i in pick] == ["chair", "bike", "airplane"]
    parts = build_part_set(shipped_ae, few_shapes, pick, resolution=16)
    want = sum(sum(leaf.part is not None for leaf in few_shapes[i].hierarchy.leaves()) for i in pick)
    assert len(parts) == want and parts.voxels.shape == (want, 16, 16, 16)
    assert parts.sarf.shape == (want, 3 * shipped_ae.n)
    assert set(parts.shape.tolist()) == set(pick)
    chair = [k for k in range(want) if parts.category[k] == "chair" and parts.label[k] == "seat"]
    assert chair and parts.voxels[chair[0]].mean() > 0.95  # a chair seat is a slab: its box, full
    assert min(parts.voxels[k].mean() for k in range(want)) < 0.5  # and not every part is a box


def test_shapes_without_part_meshes_give_no_pairs(shipped_ae, few_shapes):
    bare = DataSet(shapes=[few_shapes[0]], name="bare")
    bare.shapes[0] = type(few_shapes[0])(name="boxes only", hierarchies=few_shapes[0].hierarchies,
                                         parts=few_shapes[0].parts, labels=few_shapes[0].labels)
    with pytest.raises(GrassError, match="none of the selected shapes has part meshes"):
        build_part_set(shipped_ae, bare, [0])


def test_training_learns_part_geometry_from_context(small_geometry, shipped_ae):
    path, res = small_geometry
    net, meta = load_geometry(path)
    check_pair(net, meta, shipped_ae)
    hist = meta["history"]
    assert len(hist) == 6 and hist[-1]["recon"] < 0.7 * hist[0]["recon"]  # the part autoencoder learns
    assert hist[-1]["map"] < hist[0]["map"]
    assert res["held_out_parts"] > 0 and res["training_parts"] > res["held_out_parts"]
    for k in ("iou_synthesized", "iou_autoencoded", "iou_full_box", "iou_nearest_training_part"):
        assert 0.0 <= res[k] <= 1.0
    assert res["iou_synthesized"] > 0.3  # far from nothing, after a few epochs on 20 shapes
    assert set(res["per_category"]) <= {"airplane", "bike", "candelabra", "chair", "excavator"}


def test_bad_settings_are_refused_before_any_work(few_shapes, tmp_path):
    from core.assets import DEFAULT_MODEL

    for bad in (dict(epochs=0), dict(lr=float("nan")), dict(map_weight=-1.0), dict(validation_fraction=1.0),
                dict(synthesis_weight=float("inf")), dict(synthesis_weight=-0.5)):
        with pytest.raises(GrassError, match="bad part geometry training settings"):
            train_geometry(DEFAULT_MODEL, few_shapes, GeometryTrainConfig(**bad), tmp_path / "g.pt")
    for r in (0, -8, 30):
        with pytest.raises(GrassError, match="multiple of 8"):
            train_geometry(DEFAULT_MODEL, few_shapes, GeometryTrainConfig(resolution=r), tmp_path / "g.pt")
    assert not (tmp_path / "g.pt").exists()


def test_the_synthesis_loss_trains_the_path_synthesis_uses(small_geometry, few_shapes, tmp_path):
    """With ``synthesis_weight`` (default 1, as small_geometry trains) the grid decoded from
    GeoMap's code is trained too: its cross entropy is recorded, falls, and ends below that of the
    same training without it (0, the paper's two losses alone)."""
    import torch
    import torch.nn.functional as F

    from core.assets import DEFAULT_MODEL
    from core.model.train import load_checkpoint
    from core.partgeom.train import held_out_split, predict

    path, _ = small_geometry
    net, meta = load_geometry(path)
    hist = meta["history"]
    assert all("synthesis" in h for h in hist) and hist[-1]["synthesis"] < 0.8 * hist[0]["synthesis"]
    cfg = GeometryTrainConfig(epochs=6, batch_size=16, resolution=16, validation_fraction=0.25, lr=2e-3,
                              synthesis_weight=0.0)  # otherwise as small_geometry
    train_geometry(DEFAULT_MODEL, few_shapes, cfg, tmp_path / "plain.pt")
    plain, plain_meta = load_geometry(tmp_path / "plain.pt")
    assert "synthesis" not in plain_meta["history"][-1]
    ae = load_model(DEFAULT_MODEL)[0]
    train_idx, _ = held_out_split(load_checkpoint(DEFAULT_MODEL), DEFAULT_MODEL, few_shapes, 0.25, 0)  # as training
    parts = build_part_set(ae, few_shapes, train_idx, 16)

    def synthesis_bce(n):
        p = torch.from_numpy(predict(n, sarf=parts.sarf)).clamp(1e-6, 1 - 1e-6)
        return float(F.binary_cross_entropy(p, torch.from_numpy(parts.voxels).float()))

    assert synthesis_bce(net) < synthesis_bce(plain)
