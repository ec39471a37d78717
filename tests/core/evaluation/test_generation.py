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
    # the plain accuracy would be about 0.8 here (most points' nearest neighbour is a sample)
    assert abs(one_nn_accuracy(cdist(a, a), cdist(b, b), cdist(a, b)) - 0.5) < 0.1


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
    assert interpenetration(_box(0, 0), _box(0.9, 0)) < 0.15  # slightly sunk in
    # flat (zero-volume) boxes: side by side they do not overlap at all; one on the other fully
    flat = lambda x: OrientedBox.axis_aligned([x, 0, 0], [1.0, 1.0, 0.0])
    assert interpenetration(flat(0), flat(1)) == 0.0
    assert structure_ok([flat(0), flat(1)])[:2] == (True, True)
    assert interpenetration(flat(0), flat(0)) == 1.0
    # a small flat panel lying on a big one: covered whichever comes first
    big, small = OrientedBox.axis_aligned([0, 0, 0], [2.0, 2.0, 0.0]), OrientedBox.axis_aligned([0, 0, 0], [0.5, 0.5, 0.0])
    assert interpenetration(big, small) == interpenetration(small, big) == 1.0
    from scipy.spatial.transform import Rotation

    r = Rotation.from_euler("xyz", [0.3, 0.7, 1.1]).as_matrix()  # coincident once turned: still 1
    assert interpenetration(flat(0).transformed(r, np.zeros(3)), flat(0).transformed(r, np.zeros(3))) == 1.0


def test_sampling_spread(ae_model):
    from core.errors import GrassError
    from core.evaluation.generation import sample_structures

    same = sample_structures(ae_model, 3, seed=1, spread=0.0)  # every code is 0
    assert all(h.equals(same[0], atol=1e-6) for h in same)
    wide = sample_structures(ae_model, 3, seed=1, spread=1.0)
    assert not all(h.equals(wide[0], atol=1e-6) for h in wide)
    with pytest.raises(GrassError, match="spread"):
        sample_structures(ae_model, 3, seed=1, spread=float("nan"))
