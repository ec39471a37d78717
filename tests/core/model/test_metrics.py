"""The reconstruction metrics of ``grass eval recon`` on hand-made structures with known answers."""
import numpy as np
import pytest

from core.box import OrientedBox
from core.hierarchy import AdjNode, BoxNode, Hierarchy, SymNode
from core.model.evaluate import _scores
from core.model.metrics import box_chamfer, center_error, topology_equal
from core.symmetry import Symmetry

B = OrientedBox.axis_aligned


def test_center_error_matches_boxes_one_to_one():
    a = [B([0, 0, 0], [1, 1, 1]), B([1, 0, 0], [1, 1, 1])]
    b = [B([1, 0.1, 0], [1, 1, 1]), B([0, 0, 0.2], [1, 1, 1])]  # listed the other way round
    assert center_error(a, b) == pytest.approx((0.1 + 0.2) / 2)
    # more boxes on one side: the two nearest are matched, the extra one is left out
    assert center_error(a + [B([5, 5, 5], [1, 1, 1])], b) == pytest.approx(0.15)


def test_topology_compares_node_types_in_post_order():
    x, y, z = (BoxNode(B([i, 0, 0], [1, 1, 1])) for i in range(3))
    mirror = Symmetry.reflection([1, 0, 0], [2, 0, 0])
    h1 = Hierarchy(AdjNode(SymNode(x, mirror), y))
    h2 = Hierarchy(AdjNode(SymNode(BoxNode(B([0, 1, 0], [2, 1, 1])), mirror), BoxNode(B([1, 1, 0], [1, 1, 1]))))
    h3 = Hierarchy(AdjNode(AdjNode(x, z), y))
    assert topology_equal(h1, h2)  # same types, other boxes
    assert not topology_equal(h1, h3)


def test_box_chamfer_of_far_apart_cubes_is_about_their_distance():
    near = box_chamfer([B([0, 0, 0], [1, 1, 1])], [B([0, 0, 0], [1, 1, 1])])
    far = box_chamfer([B([0, 0, 0], [1, 1, 1])], [B([10, 0, 0], [1, 1, 1])])
    assert near < 0.05  # one cube, two samplings of its surface
    # the nearest point of the other cube is 9 to 11 away along x, the mean over its surface ≈ 9.5–10
    assert 9.0 < far < 10.5


def test_scores_count_exact_topologies_and_boxes():
    x, y = BoxNode(B([0, 0, 0], [1, 1, 1])), BoxNode(B([1, 0, 0], [1, 1, 1]))
    mirror = Symmetry.reflection([1, 0, 0], [0.5, 0, 0])
    given = [Hierarchy(AdjNode(x, y)), Hierarchy(AdjNode(x, y))]
    decoded = [Hierarchy(AdjNode(BoxNode(B([0, 0, 0], [1, 1, 1])), BoxNode(B([1, 0.5, 0], [1, 1, 1])))),
               Hierarchy(SymNode(BoxNode(B([0, 0, 0], [1, 1, 1])), mirror))]  # 2 boxes, another topology
    targets = [h.expanded_boxes() for h in given]
    s = _scores(given, decoded, targets)
    assert s["topology_exact"] == 0.5 and s["box_count_exact"] == 1.0
    assert s["center_error"] == pytest.approx((0.25 + 0.0) / 2)  # one box 0.5 off, of two; the mirror exact
    more = [Hierarchy(AdjNode(AdjNode(x, y), BoxNode(B([2, 0, 0], [1, 1, 1]))))] * 2
    assert _scores(given, more, targets)["box_count_exact"] == 0.0
