"""Part meshes for whole hierarchies (core.partgeom.synthesize)."""
import numpy as np
import pytest

from core.box import OrientedBox, orthonormal_frame
from core.hierarchy import BoxNode, Hierarchy, NodeType, SymNode
from core.symmetry import Symmetry
from core.partgeom.network import load_geometry
from core.partgeom.synthesize import expanded_transforms, synthesize


def test_transforms_reproduce_the_expansion(few_shapes):
    post = OrientedBox(OrientedBox.axis_aligned([0.3, 0, 0.1], [0.1, 0.5, 0.2]).center, [0.1, 0.5, 0.2],
                       orthonormal_frame([1.0, 0.2, 0.0], [0.0, 1.0, 0.3]))
    row = SymNode(BoxNode(post), Symmetry.translation([0.0, 0.0, 0.3], 3))
    nested = Hierarchy(SymNode(row, Symmetry.reflection([1.0, 0.0, 0.0], [0.0, 0.0, 0.0])))  # mirrored rows
    hs = [s.hierarchy for s in few_shapes.shapes] + [nested]
    kinds = {n.symmetry.kind.value for h in hs for n in h.post_order() if n.type is NodeType.SYM}
    assert {"reflection", "rotation", "translation"} <= kinds  # every kind of copy is checked
    assert len(nested.expand()) == 6
    for h in hs:
        leaves = h.leaves()
        got = expanded_transforms(h)
        want = h.expand()
        assert len(got) == len(want)
        for (leaf, a), e in zip(got, want):
            assert leaf == e.leaf
            assert leaves[leaf].box.transformed(a[:3, :3], a[:3, 3]).same_geometry(e.box, 1e-6)
            if e.is_generator:
                assert np.allclose(a, np.eye(4))


def test_every_box_gets_a_mesh_inside_it_and_copies_are_images_of_their_generator(small_geometry, shipped_ae,
                                                                                  few_shapes):
    net, _ = load_geometry(small_geometry[0])
    hs = [s.hierarchy for s in few_shapes.shapes[:6]]
    out = synthesize(net, shipped_ae, hs)
    for h, syn in zip(hs, out):
        exp = h.expand()
        assert len(syn.meshes) == len(exp) == len(syn.boxes)
        for m, e, b in zip(syn.meshes, exp, syn.boxes):
            assert b.same_geometry(e.box, 1e-6)
            assert len(m.faces) > 0 and np.all(np.isfinite(m.vertices))
            local = np.abs(b.to_local(m.vertices))
            assert np.all(local <= b.half_lengths + b.lengths / net.config.resolution + 1e-6)
        for (leaf, a), m in zip(expanded_transforms(h), syn.meshes):  # a copy is its generator moved
            gen = next(k for k, (lf, g) in enumerate(expanded_transforms(h)) if lf == leaf and np.allclose(g, np.eye(4)))
            mapped = syn.meshes[gen].vertices @ a[:3, :3].T + a[:3, 3]
            np.testing.assert_allclose(m.vertices, mapped, atol=1e-6)
    # not every part is its box: the networks give parts shapes of their own
    assert any(len(m.vertices) > 8 for syn in out for m in syn.meshes)
    # closed meshes with outward normals, mirrored copies too (their faces are re-wound)
    assert all(m.is_watertight and m.volume > 0 for syn in out for m in syn.meshes)
    post = OrientedBox.axis_aligned([0.3, 0, 0.1], [0.1, 0.5, 0.2])
    mirrored = Hierarchy(SymNode(BoxNode(post), Symmetry.reflection([1.0, 0.0, 0.0], [0.0, 0.0, 0.0])))
    (syn,) = synthesize(net, shipped_ae, [mirrored])
    assert len(syn.meshes) == 2 and all(m.is_watertight and m.volume > 0 for m in syn.meshes)
    np.testing.assert_allclose(syn.meshes[1].vertices[:, 0], -syn.meshes[0].vertices[:, 0], atol=1e-9)


def test_a_stop_request_stops_synthesis(small_geometry, shipped_ae, few_shapes):
    net, _ = load_geometry(small_geometry[0])

    class Stop(Exception):
        pass

    def check():
        raise Stop

    with pytest.raises(Stop):
        synthesize(net, shipped_ae, [few_shapes[0].hierarchy], check=check)
    assert synthesize(net, shipped_ae, []) == []
