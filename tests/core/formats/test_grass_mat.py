import numpy as np
import scipy.io as sio

from core.box import boxes_from_array
from core.formats import load_dataset, read_grass_folder, read_training_data, write_grass_folder
from core.hierarchy import NodeType
from core.symmetry import SymmetryKind

FILES = {"box_data.mat": "boxes", "op_data.mat": "ops", "sym_data.mat": "syms", "weights.mat": "weights"}


def test_reads_all_300_chairs(chair_trees):
    assert len(chair_trees) == 300
    for h in chair_trees:
        assert h.root.type is NodeType.ADJ
        assert 4 <= len(h.leaves()) <= 30


def test_read_write_read_is_equal_and_files_match(chair_trees, grass_chairs, tmp_path):
    write_grass_folder(chair_trees, tmp_path)
    again = read_grass_folder(tmp_path)
    assert len(again) == 300
    assert all(a == b for a, b in zip(chair_trees, again))
    for name, var in FILES.items():
        orig = sio.loadmat(grass_chairs / name)[var]
        ours = sio.loadmat(tmp_path / name)
        assert var in ours, name
        assert ours[var].dtype == orig.dtype and ours[var].shape == orig.shape, name
        assert np.array_equal(ours[var], orig), name  # unchanged data is written back exactly
    assert not list(tmp_path.glob("*.tmp"))


def test_both_routes_give_the_same_hierarchies(chair_trees, grass_chairs):
    records = read_training_data(grass_chairs / "trainingData_chair.mat")
    assert len(records) == 300
    for h, (parts, th) in zip(chair_trees, records):
        assert h == th
        assert parts.shape[1] == 12


def test_folder_load_attaches_flat_parts(grass_chairs):
    ds = load_dataset(grass_chairs)
    assert len(ds) == 300 and ds.metadata["parts_from"] == "trainingData_chair.mat"
    assert all(s.parts is not None and len(s.parts) >= len(s.hierarchy.leaves()) for s in ds)


def test_reflection_only_expansion_lands_on_flat_parts(grass_chairs):
    """Expanded reflection-only chairs land on the flat parts.

    Generators land exactly. Mirrored copies land within the sample's own jitter: the release's
    perturbed variants move parts of a mirrored pair independently (e.g. tree 220: a pair at
    z = −0.223 / +0.300 about a plane at z = 0.004), so on this 300-chair sample 88.5 % of the
    shapes are within 0.03 and all within 0.07 (median worst error 0.006, as the data README's
    0.005 for the full release).
    """
    records = read_training_data(grass_chairs / "trainingData_chair.mat")
    worst, generator_worst = [], 0.0
    for parts, h in records:
        kinds = {n.symmetry.kind for n in h.post_order() if n.type is NodeType.SYM}
        if kinds - {SymmetryKind.REFLECTION}:
            continue
        flat = np.array([b.center for b in boxes_from_array(parts)])
        ex = h.expand()
        d = np.array([np.linalg.norm(flat - e.box.center, axis=1).min() for e in ex])
        worst.append(d.max())
        generator_worst = max(generator_worst, max(x for x, e in zip(d, ex) if e.is_generator))
    worst = np.array(worst)
    assert len(worst) >= 100  # most of the sample is reflection-only
    assert generator_worst < 1e-6
    assert np.median(worst) <= 0.01
    assert (worst <= 0.03).mean() >= 0.85
    assert (worst <= 0.05).mean() >= 0.95
    assert worst.max() <= 0.07


def test_symmetry_counts_match_raw_arrays(chair_trees, grass_chairs):
    ops = sio.loadmat(grass_chairs / "op_data.mat")["ops"]
    syms = sio.loadmat(grass_chairs / "sym_data.mat")["syms"]
    expected = {"reflection": 0, "rotation": 0, "translation": 0}
    for i in range(ops.shape[1]):
        for j in range(int((ops[:, i] == 2).sum())):
            t = syms[0, 10 * i + j]
            expected["reflection" if abs(t - 1) < 0.15 else "rotation" if abs(t + 1) < 0.15 else "translation"] += 1
    got = {"reflection": 0, "rotation": 0, "translation": 0}
    for h in chair_trees:
        for k, v in h.symmetry_counts().items():
            got[k] += v
    assert got == expected and sum(expected.values()) > 0


def test_a_folder_given_as_dot_is_named_as_the_folder(grass_chairs, monkeypatch):
    monkeypatch.chdir(grass_chairs)
    ds = load_dataset(".")
    assert ds.name == grass_chairs.resolve().name and ds[0].name == f"{ds.name}_0000"
    monkeypatch.chdir(grass_chairs / "..")
    assert load_dataset(grass_chairs.name).name == ds.name  # as the checkpoints of runs on it record it
