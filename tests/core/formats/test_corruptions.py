"""Malformed GRASS files: each corruption raises GrassFormatError naming file, tree and problem."""
import shutil

import numpy as np
import pytest
import scipy.io as sio

from core.errors import GrassFormatError
from core.formats import load_dataset, read_grass_folder, read_training_data

VAR = {"box_data.mat": "boxes", "op_data.mat": "ops", "sym_data.mat": "syms"}


@pytest.fixture()
def folder(grass_chairs, tmp_path):
    """A copy of the box/op/sym files of the shared chairs, in a temp folder (not the repo)."""
    for name in VAR:
        shutil.copy(grass_chairs / name, tmp_path / name)
    return tmp_path


def load(folder, name):
    return sio.loadmat(folder / name)[VAR[name]]


def save(folder, name, arr, var=None):
    sio.savemat(folder / name, {var or VAR[name]: arr})


def first_sym_tree(folder):
    ops = load(folder, "op_data.mat")
    return next(i for i in range(ops.shape[1]) if (ops[:, i] == 2).any())


def tree_with(folder, kind_code):
    ops, syms = load(folder, "op_data.mat"), load(folder, "sym_data.mat")
    for i in range(ops.shape[1]):
        for j in range(int((ops[:, i] == 2).sum())):
            if abs(syms[0, 10 * i + j] - kind_code) < 0.15:
                return i, j
    raise AssertionError("no such symmetry in the sample")


def c_garbage(f):
    (f / "box_data.mat").write_bytes(b"this is not a mat file at all" * 10)
    return "box_data.mat", "not a readable MATLAB", None


def c_truncated(f):
    data = (f / "sym_data.mat").read_bytes()
    (f / "sym_data.mat").write_bytes(data[: len(data) // 3])
    return "sym_data.mat", "not a readable MATLAB", None


def c_missing_file(f):
    (f / "op_data.mat").unlink()
    return "op_data.mat", "not found", None


def c_missing_variable(f):
    save(f, "box_data.mat", load(f, "box_data.mat"), var="shapes")
    return "box_data.mat", "missing variable 'boxes'", None


def c_box_rows(f):
    save(f, "box_data.mat", load(f, "box_data.mat")[:11])
    return "box_data.mat", "12 rows", None


def c_box_columns(f):
    save(f, "box_data.mat", load(f, "box_data.mat")[:, :-7])
    return "box_data.mat", "multiple", None


def c_sym_rows(f):
    save(f, "sym_data.mat", load(f, "sym_data.mat")[:7])
    return "sym_data.mat", "8 rows", None


def c_unknown_op(f):
    ops = load(f, "op_data.mat")
    ops[3, 5] = 3
    save(f, "op_data.mat", ops)
    return "op_data.mat", "unknown op code 3", 5


def c_underflow(f):
    ops = load(f, "op_data.mat")
    ops[0, 8] = 1
    save(f, "op_data.mat", ops)
    return "op_data.mat", "underflow", 8


def c_leftover(f):
    ops = load(f, "op_data.mat")
    n = int((ops[:, 9] >= 0).sum())
    ops[n - 1, 9] = -1
    save(f, "op_data.mat", ops)
    return "op_data.mat", "leave 2 nodes", 9


def c_after_padding(f):
    ops = load(f, "op_data.mat")
    ops[-1, 11] = 0
    save(f, "op_data.mat", ops)
    return "op_data.mat", "after the −1 padding", 11


def c_empty_tree(f):
    ops = load(f, "op_data.mat")
    ops[:, 12] = -1
    save(f, "op_data.mat", ops)
    return "op_data.mat", "empty ops", 12


def c_float_ops(f):
    ops = load(f, "op_data.mat").astype(float)
    ops[0, 0] = 0.5
    save(f, "op_data.mat", ops)
    return "op_data.mat", "whole numbers", None


def c_text_ops(f):
    save(f, "op_data.mat", np.array(["abc", "def"]))
    return "op_data.mat", "numeric matrix", None


def c_too_many_boxes(f):
    ops = np.full((70, 300), -1, dtype=np.int16)
    ops[:, :] = load_pad(load(f, "op_data.mat"), 70)
    seq = [0] + [0, 1] * 30  # 31 leaves
    ops[: len(seq), 2] = seq
    save(f, "op_data.mat", ops)
    return "op_data.mat", "consume 31 boxes, only 30", 2


def c_too_many_syms(f):
    ops = load(f, "op_data.mat")
    ops[:, 4] = -1
    ops[:12, 4] = [0] + [2] * 11
    save(f, "op_data.mat", ops)
    return "op_data.mat", "consume 11 symmetries, only 10", 4


def c_nan_box(f):
    b = load(f, "box_data.mat")
    b[2, 30 * 7 + 1] = np.nan
    save(f, "box_data.mat", b)
    return "box_data.mat", "non-finite", 7


def c_inf_sym(f):
    i = first_sym_tree(f)
    s = load(f, "sym_data.mat")
    s[3, 10 * i] = np.inf
    save(f, "sym_data.mat", s)
    return "sym_data.mat", "non-finite", i


def c_unknown_sym_type(f):
    i = first_sym_tree(f)
    s = load(f, "sym_data.mat")
    s[0, 10 * i] = 0.5
    save(f, "sym_data.mat", s)
    return "sym_data.mat", "unknown symmetry type", i


def c_zero_axis(f):
    b = load(f, "box_data.mat")
    b[6:9, 30 * 13] = 0
    save(f, "box_data.mat", b)
    return "box_data.mat", "axis is zero", 13


def c_negative_length(f):
    b = load(f, "box_data.mat")
    b[4, 30 * 14] = -0.2
    save(f, "box_data.mat", b)
    return "box_data.mat", "≥ 0", 14


def c_rotation_fold(f):
    i, j = tree_with(f, -1)
    s = load(f, "sym_data.mat")
    s[7, 10 * i + j] = 0.0
    save(f, "sym_data.mat", s)
    return "sym_data.mat", "1/k > 0", i


def c_zero_step(f):
    i, j = tree_with(f, 0)
    s = load(f, "sym_data.mat")
    s[1:4, 10 * i + j] = 0.0
    save(f, "sym_data.mat", s)
    return "sym_data.mat", "step is zero", i


def c_zero_normal(f):
    i, j = tree_with(f, 1)
    s = load(f, "sym_data.mat")
    s[1:4, 10 * i + j] = 0.0
    save(f, "sym_data.mat", s)
    return "sym_data.mat", "normal is zero", i


def c_no_trees(f):
    save(f, "op_data.mat", np.zeros((50, 0), dtype=np.int16))
    return "op_data.mat", "no trees", None


def load_pad(ops, rows):
    out = np.full((rows, ops.shape[1]), -1, dtype=np.int16)
    out[: ops.shape[0]] = ops
    return out


CORRUPTIONS = [c_garbage, c_truncated, c_missing_file, c_missing_variable, c_box_rows, c_box_columns,
               c_sym_rows, c_unknown_op, c_underflow, c_leftover, c_after_padding, c_empty_tree,
               c_float_ops, c_text_ops, c_too_many_boxes, c_too_many_syms, c_nan_box, c_inf_sym,
               c_unknown_sym_type, c_zero_axis, c_negative_length, c_rotation_fold, c_zero_step,
               c_zero_normal, c_no_trees]


@pytest.mark.parametrize("corrupt", CORRUPTIONS, ids=lambda c: c.__name__[2:])
def test_corrupt_grass_folder_raises_typed_error(folder, corrupt):
    name, msg, tree = corrupt(folder)
    with pytest.raises(GrassFormatError) as info:
        read_grass_folder(folder)
    err = info.value
    assert msg in str(err)
    assert err.path is not None and err.path.endswith(name), (err.path, name)
    assert err.tree == tree
    if tree is not None:
        assert f"tree {tree}" in str(err)
    with pytest.raises(GrassFormatError):  # the data-set entry gives the same typed error
        load_dataset(folder)


# --- trainingData ------------------------------------------------------------------------------
@pytest.fixture()
def records(grass_chairs):
    m = sio.loadmat(grass_chairs / "trainingData_chair.mat")
    return m["data"]


def _save_training(path, data):
    sio.savemat(path, {"data": data})


def _rec(data, i):
    return data[0, i][0, 0]


def t_no_data(data, path):
    sio.savemat(path, {"other": np.zeros(3)})
    return "missing variable 'data'", None


def t_not_struct(data, path):
    sio.savemat(path, {"data": np.zeros((1, 3))})
    return "struct array", 0


def t_bad_child(data, path):
    _rec(data, 3)["treekids"][-1, 0] = 200
    _save_training(path, data)
    return "out of range", 3


def t_two_parents(data, path):
    k = _rec(data, 4)["treekids"]
    k[-1, :2] = k[-2, :2]
    k[-1, 2] = 0
    _save_training(path, data)
    return "already has a parent", 4


def _set_first_symparam(data, path, value):
    """Replace the symmetry parameters of tree 0's first SYM node (``value(old)``) and save."""
    rec = _rec(data, 0)
    k = rec["treekids"]
    slot = k[int(np.nonzero(k[:, 2] == 1)[0][0]), 0] - 1
    rec["symparams"][0, slot] = value(rec["symparams"][0, slot])
    _save_training(path, data)
    return "8-D vector", 0


def t_missing_symparam(data, path):
    return _set_first_symparam(data, path, lambda old: np.zeros((0, 0)))


def t_text_symparam(data, path):
    return _set_first_symparam(data, path, lambda old: np.array(["abcdefgh"]))  # text where 8 numbers belong


def t_complex_symparam(data, path):
    return _set_first_symparam(data, path, lambda old: old.astype(complex) * 1j)


def t_nan_leaf(data, path):
    _rec(data, 5)["symshapes"][0, 0] = np.nan
    _save_training(path, data)
    return "non-finite", 5


def t_negative_part_length(data, path):
    _rec(data, 2)["boxes"][3, 1] = -5.0  # part 1's first length
    _save_training(path, data)
    return "box 1: box lengths must be ≥ 0", 2


def t_zero_part_axis(data, path):
    _rec(data, 6)["boxes"][6:9, 0] = 0.0  # part 0's first axis
    _save_training(path, data)
    return "box 0: first box axis is zero", 6


def t_no_parts(data, path):
    _rec(data, 1)["boxes"] = np.zeros((0, 0))  # MATLAB's []: a shape of no parts, under a tree of leaves
    _save_training(path, data)
    return "holds no part boxes", 1


@pytest.mark.parametrize("corrupt", [t_no_data, t_not_struct, t_bad_child, t_two_parents, t_missing_symparam,
                                     t_text_symparam, t_complex_symparam, t_nan_leaf, t_negative_part_length,
                                     t_zero_part_axis, t_no_parts],
                         ids=lambda c: c.__name__[2:])
def test_corrupt_training_data_raises_typed_error(records, tmp_path, corrupt):
    path = tmp_path / "trainingData_chair.mat"
    msg, tree = corrupt(records, path)
    with pytest.raises(GrassFormatError) as info:
        read_training_data(path)
    assert msg in str(info.value) and info.value.tree == tree
    assert info.value.path == str(path)


def test_non_mat_and_unknown_paths(tmp_path):
    txt = tmp_path / "notes.txt"
    txt.write_text("hello")
    for p in (tmp_path / "nope", txt, tmp_path):
        with pytest.raises(GrassFormatError):
            load_dataset(p)
    bad = tmp_path / "trainingData_x.mat"
    bad.write_bytes(b"\x00" * 200)
    with pytest.raises(GrassFormatError, match="not a readable MATLAB"):
        load_dataset(bad)


def test_a_broken_training_data_sibling_leaves_the_folder_readable(folder, records):
    t_text_symparam(records, folder / "trainingData_chair.mat")
    ds = load_dataset(folder)  # the box/op/sym files are fine: they load, without flat parts
    assert len(ds) == 300 and "parts not attached" in ds.metadata["parts_note"]
