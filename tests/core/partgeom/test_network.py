"""The GeoEnc / GeoDec / GeoMap networks and their checkpoint (core.partgeom.network)."""
import copy

import pytest
import torch

from core.model.train import save_checkpoint
from core.partgeom.network import (GeometryConfig, GeometryModelError, PartGeometryNet, check_pair, encoder_digest,
                                   load_geometry, save_geometry)


def test_shapes_through_the_three_networks():
    net = PartGeometryNet(GeometryConfig(resolution=16, sarf_size=30))
    v = (torch.rand(3, 16, 16, 16) > 0.5).float()
    code = net.encode(v)
    assert code.shape == (3, 32)
    assert net.decode(code).shape == (3, 16, 16, 16)
    assert net.map(torch.zeros(3, 30)).shape == (3, 32)


@pytest.mark.parametrize("kw, match", [({"resolution": 20}, "multiple of 8"), ({"code_size": 0}, "code size"),
                                       ({"channels": (8, 16)}, "three channel")])
def test_bad_configs_are_refused(kw, match):
    with pytest.raises(GeometryModelError, match=match):
        PartGeometryNet(GeometryConfig(**kw))


def test_damaged_configs_are_refused_before_anything_is_allocated():
    from core.partgeom.network import GeometryConfig

    with pytest.raises(GeometryModelError, match="JSON object"):
        GeometryConfig.from_json("[1]")
    with pytest.raises(GeometryModelError, match="more than the"):
        PartGeometryNet(GeometryConfig(resolution=128, channels=(64, 128, 1024), code_size=1024))


def test_a_checkpoint_round_trips_and_knows_its_autoencoder(shipped_ae, tmp_path):
    net = PartGeometryNet(GeometryConfig(resolution=8, sarf_size=3 * shipped_ae.n))
    p = tmp_path / "g.pt"
    save_geometry(p, net, encoder_digest(shipped_ae), {"history": []})
    back, meta = load_geometry(p)
    for a, b in zip(net.state_dict().values(), back.state_dict().values()):
        assert torch.equal(a, b)
    check_pair(back, meta, shipped_ae)  # its own autoencoder: fine
    other = copy.deepcopy(shipped_ae)
    with torch.no_grad():
        other.box_enc[0].weight[0, 0] += 0.01
    assert encoder_digest(other) != encoder_digest(shipped_ae)
    with pytest.raises(GeometryModelError, match="another autoencoder"):
        check_pair(back, meta, other)
    with torch.no_grad():  # a decoder-only change does not matter to SARF
        tuned = copy.deepcopy(shipped_ae)
        tuned.box_dec[0].weight[0, 0] += 0.01
    check_pair(back, meta, tuned)
    small = PartGeometryNet(GeometryConfig(resolution=8, sarf_size=48))
    with pytest.raises(GeometryModelError, match="reads 48-D features, this autoencoder makes 240-D"):
        check_pair(small, meta, shipped_ae)


def test_bad_checkpoints_are_refused_with_what_they_are(shipped_ae, tmp_path):
    with pytest.raises(GeometryModelError, match="not found"):
        load_geometry(tmp_path / "none.pt")
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(GeometryModelError, match="not a PyTorch zip"):
        load_geometry(junk)
    ae = tmp_path / "ae.pt"
    save_checkpoint(ae, {"format": "grass-studio-ae", "model": {}})
    with pytest.raises(GeometryModelError, match="an autoencoder checkpoint"):
        load_geometry(ae)
    net = PartGeometryNet(GeometryConfig(resolution=8, sarf_size=3 * shipped_ae.n))
    p = tmp_path / "nan.pt"
    with torch.no_grad():
        net.map[0].weight[0, 0] = float("nan")
    save_geometry(p, net, "x")
    with pytest.raises(GeometryModelError, match="NaN"):
        load_geometry(p)
    state = torch.load(p, weights_only=True)
    state["config"] = '{"resolution": 12}'
    torch.save(state, p)
    with pytest.raises(GeometryModelError, match="damaged"):
        load_geometry(p)
    state["format_version"] = 99
    torch.save(state, p)
    with pytest.raises(GeometryModelError, match="newer"):
        load_geometry(p)
