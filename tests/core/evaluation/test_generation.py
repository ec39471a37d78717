import numpy as np
import pytest
from scipy.spatial.distance import cdist

from core.box import OrientedBox
from core.evaluation.generation import (chamfer_matrix, coverage, interpenetration, mmd, one_nn_accuracy,
                                        structure_ok)


def test_a_set_against_itself_has_full_coverage_and_zero_mmd():
    x = np.random.default_rng(0).normal(size=(30, 4))
    d = cdist(x, x)
    assert coverage(d) == 1.0
    assert mmd(d) == 0.0


def test_coverage_counts_distinct_nearest_references():
    d_sr = np.array([[0.0, 5, 5], [0.1, 5, 5], [5, 5, 0.2]])  # samples 0, 1 → ref 0; sample 2 → ref 2
    assert coverage(d_sr) == pytest.approx(2 / 3)
    assert mmd(d_sr) == pytest.approx((0.0 + 5 + 0.2) / 3)
    # coverage goes from samples to references, not back: three samples, two references, every
    # sample nearest reference 0 → ½ (the other way round, each reference's nearest sample, would
    # cover every sample it names); MMD goes from references to samples
    d_sr = np.array([[0.0, 5.0], [0.1, 5.0], [0.2, 4.0]])
    assert coverage(d_sr) == 0.5
    assert mmd(d_sr) == pytest.approx((0.0 + 4.0) / 2)


def test_one_nn_accuracy():
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(300, 2)), rng.normal(size=(300, 2))
    # two independent draws of one distribution: indistinguishable, near ½
    assert abs(one_nn_accuracy(cdist(a, a), cdist(b, b), cdist(a, b)) - 0.5) < 0.08
    # an exact copy: every point's nearest other point is its copy in the other set → 0
    assert one_nn_accuracy(cdist(a, a), cdist(a, a), cdist(a, a)) == 0.0
    # far apart: always told apart → 1
    assert one_nn_accuracy(cdist(a, a), cdist(b + 100, b + 100), cdist(a, b + 100)) == 1.0


def test_one_nn_ties_count_half():
    # two samples and two references all at distance 1 from each other: every point ties
    d = np.ones((2, 2))
    assert one_nn_accuracy(d, d, d) == 0.5


def test_one_nn_accuracy_stays_near_half_for_sets_of_different_sizes():
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(400, 2)), rng.normal(size=(40, 2))  # one distribution, 10 × more samples
    # the plain accuracy is far from ½ here (most points' nearest neighbour is a sample)
    assert abs(one_nn_accuracy(cdist(a, a), cdist(b, b), cdist(a, b)) - 0.5) < 0.1
    assert one_nn_accuracy(cdist(a, a), cdist(b, b), cdist(a, b), balanced=False) > 0.7


def test_one_nn_accuracy_plain_and_balanced_on_a_small_case():
    # samples at 0, 1; references at 10, 11, 12: every point's nearest other point is in its own set,
    # except reference 10 once the sample at 1 is put at 9.5 (its nearest is then that sample)
    s, r = np.array([[0.0], [9.5]]), np.array([[10.0], [11.0], [12.0]])
    args = cdist(s, s), cdist(r, r), cdist(s, r)
    # samples: 0 → 9.5 (own, right), 9.5 → 10 (other, wrong); references: 10 → 9.5 (wrong), 11, 12 right
    assert one_nn_accuracy(*args, balanced=False) == pytest.approx(3 / 5)
    assert one_nn_accuracy(*args) == pytest.approx(0.5 * (1 / 2 + 2 / 3))


def test_chamfer_matrix_is_the_mean_of_the_two_directed_means():
    rng = np.random.default_rng(2)
    a = [rng.normal(size=(50, 3)) for _ in range(3)]
    b = [rng.normal(size=(50, 3)) + 1 for _ in range(2)]
    m = chamfer_matrix(a, b)
    for i in range(3):
        for j in range(2):
            d = cdist(a[i], b[j])
            assert m[i, j] == pytest.approx(0.5 * (d.min(1).mean() + d.min(0).mean()))
    assert np.allclose(np.diag(chamfer_matrix(a, a)), 0.0)


def _box(x, y, w=1.0, h=1.0):
    return OrientedBox.axis_aligned([x, y, 0], [w, h, 1.0])


def test_connected_and_interpenetrating_structures():
    assert structure_ok([_box(0, 0), _box(1, 0)])[:2] == (True, True)  # touching
    assert structure_ok([_box(0, 0), _box(3, 0)])[0] is False  # apart
    ok, no_overlap, worst = structure_ok([_box(0, 0), _box(0, 0)])  # on top of each other
    assert ok and not no_overlap and worst == pytest.approx(1.0)
    # exact intersection over union: sunk in by 0.1 of 1 → 0.1 / 1.9; half over → 0.5 / 1.5
    assert interpenetration(_box(0, 0), _box(0.9, 0)) == pytest.approx(0.1 / 1.9)
    assert interpenetration(_box(0, 0), _box(0.5, 0)) == pytest.approx(1 / 3)
    assert interpenetration(_box(0, 0), _box(0.5, 0.5)) == pytest.approx(0.25 / 1.75)
    assert interpenetration(_box(0, 0), _box(0.5, 1.0)) == 0.0  # touching along an edge
    # a small box inside a big one: its volume over the big one's (a wheel's box holds its spokes)
    assert interpenetration(OrientedBox.axis_aligned([0, 0, 0], [2.0, 2.0, 2.0]), _box(0, 0)) == pytest.approx(1 / 8)
    # flat (zero-volume) boxes: side by side they do not overlap at all; one on the other fully
    flat = lambda x: OrientedBox.axis_aligned([x, 0, 0], [1.0, 1.0, 0.0])
    assert interpenetration(flat(0), flat(1)) == 0.0
    assert structure_ok([flat(0), flat(1)])[:2] == (True, True)
    assert interpenetration(flat(0), flat(0)) == 1.0
    # a small flat panel lying on a big one: the same as for solids, area over area
    big, small = OrientedBox.axis_aligned([0, 0, 0], [2.0, 2.0, 0.0]), OrientedBox.axis_aligned([0, 0, 0], [0.5, 0.5, 0.0])
    assert interpenetration(big, small) == interpenetration(small, big) == pytest.approx(0.25 / 4)
    assert interpenetration(flat(0), flat(0.5)) == pytest.approx(1 / 3)
    # panels in parallel planes, crossing panels, a panel through a solid: no shared volume or area
    assert interpenetration(flat(0), OrientedBox.axis_aligned([0, 0, 0.01], [1.0, 1.0, 0.0])) == 0.0
    assert interpenetration(flat(0), OrientedBox.axis_aligned([0, 0, 0], [1.0, 0.0, 1.0])) == 0.0
    assert interpenetration(flat(0), _box(0, 0)) == 0.0
    from scipy.spatial.transform import Rotation

    r = Rotation.from_euler("xyz", [0.3, 0.7, 1.1]).as_matrix()  # coincident once turned: still 1
    assert interpenetration(flat(0).transformed(r, np.zeros(3)), flat(0).transformed(r, np.zeros(3))) == pytest.approx(1.0)


def test_interpenetration_of_turned_boxes_is_exact():
    from scipy.spatial.transform import Rotation

    a = OrientedBox.axis_aligned([0, 0, 0], [1.0, 1.0, 1.0])
    b = OrientedBox([0, 0, 0], [1.0, 1.0, 1.0], Rotation.from_euler("z", 45, degrees=True).as_matrix())
    octagon = 2 * (np.sqrt(2) - 1)  # the shared cross-section of a unit square and itself turned by 45°
    assert interpenetration(a, b) == pytest.approx(octagon / (2 - octagon))
    # two boxes turned every which way: against a fine Monte Carlo estimate
    rng = np.random.default_rng(0)
    c = OrientedBox([0.1, -0.05, 0.0], [0.9, 0.6, 0.7], Rotation.from_euler("xyz", [0.4, 0.9, 0.2]).as_matrix())
    d = OrientedBox([-0.1, 0.1, 0.15], [0.8, 0.7, 0.5], Rotation.from_euler("xyz", [1.2, -0.3, 0.6]).as_matrix())
    lo = np.minimum(c.corners().min(0), d.corners().min(0))
    hi = np.maximum(c.corners().max(0), d.corners().max(0))
    p = rng.uniform(lo, hi, size=(400_000, 3))
    ic, id_ = c.contains(p, 0.0), d.contains(p, 0.0)
    mc = (ic & id_).sum() / (ic | id_).sum()
    assert interpenetration(c, d) == pytest.approx(mc, abs=0.005)
    assert interpenetration(c, d) == pytest.approx(interpenetration(d, c))


def test_generation_metrics_do_not_depend_on_the_order_of_the_sets():
    from core.evaluation.generation import compare_sets

    rng = np.random.default_rng(4)
    sets = [[OrientedBox.axis_aligned(rng.normal(size=3) * 0.3, rng.uniform(0.2, 0.8, 3)) for _ in range(3)]
            for _ in range(10)]
    s, r = sets[:5], sets[5:]
    a = compare_sets(s, r, points=64)
    b = compare_sets(s[::-1], r[::-1], points=64)
    assert (a.coverage, a.mmd, a.one_nn_accuracy) == pytest.approx((b.coverage, b.mmd, b.one_nn_accuracy))
    # a sample that is a copy of a reference gets the reference's cloud: distance 0, whatever its place
    from core.evaluation.generation import chamfer_matrix, point_clouds

    d = chamfer_matrix(point_clouds([s[1], r[2]], 64), point_clouds(r, 64))
    assert d[1, 2] == 0.0 and (np.delete(d[1], 2) > 0).all()


def test_sampling_spread(ae_model):
    from core.errors import GrassError
    from core.evaluation.generation import sample_structures

    same = sample_structures(ae_model, 3, seed=1, spread=0.0)  # every code is 0
    assert all(h.equals(same[0], atol=1e-6) for h in same)
    wide = sample_structures(ae_model, 3, seed=1, spread=1.0)
    assert not all(h.equals(wide[0], atol=1e-6) for h in wide)
    with pytest.raises(GrassError, match="spread"):
        sample_structures(ae_model, 3, seed=1, spread=float("nan"))


def test_compare_sets_feeds_each_metric_its_own_distances():
    from core.evaluation.generation import compare_sets

    rng = np.random.default_rng(5)

    def shape(shift):  # two touching boxes, the pair moved by ``shift`` along x
        w = rng.uniform(0.3, 0.6)
        return [OrientedBox.axis_aligned([shift, 0, 0], [w, 0.5, 0.5]),
                OrientedBox.axis_aligned([shift + w / 2 + 0.25, 0, 0], [0.5, 0.5, 0.5])]

    refs = [shape(0.0) for _ in range(6)]
    same = compare_sets(refs, refs, points=64)  # the set against itself
    assert same.coverage == 1.0 and same.mmd == 0.0 and same.one_nn_accuracy == 0.0
    assert same.connected_fraction == same.reference_connected_fraction == 1.0
    # the same shapes moved far away: every reference's nearest sample is its own copy, 5 away; the
    # samples are told apart from the references (1-NN 1) and cover only the references nearest them
    far = compare_sets([[b.transformed(np.eye(3), [5.0, 0, 0]) for b in s] for s in refs], refs, points=64)
    assert far.one_nn_accuracy == 1.0
    assert 4.0 < far.mmd < 5.1  # about the shift, less what the shapes overlap along x
    assert far.coverage < 1.0
    # only the samples fall apart (their two boxes 1 apart): the reference figure stays 1
    apart = [[s[0], s[1].transformed(np.eye(3), [1.0, 0, 0])] for s in refs]
    r = compare_sets(apart, refs, points=64)
    assert r.connected_fraction == 0.0 and r.reference_connected_fraction == 1.0
    assert r.extras["connected_only_fraction"] == 0.0
