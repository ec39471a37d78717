"""The GRASS release formats (MATLAB v5 ``.mat``).

A *GRASS folder* holds ``box_data.mat`` (``boxes``, 12 × B·N), ``op_data.mat`` (``ops``,
O × N int16, −1 padding), ``sym_data.mat`` (``syms``, 8 × S·N) and ``weights.mat``
(``weights``, 1 × N = leaves / B); the release uses B = 30, O = 50, S = 10. Tree *i* owns box
columns ``B·i … B·i+B−1`` and symmetry columns ``S·i … S·i+S−1``; unused columns are zeros.

A ``trainingData_*.mat`` file holds a 1 × N struct array ``data`` with fields ``boxes``
(12 × P flat part boxes), ``symshapes`` (12 × L leaf boxes), ``treekids`` (T × 3: left, right
(1-based, 0 = none), flag 1 = symmetry node; rows 1…L are the leaves, the last row the root) and
``symparams`` (1 × T cell; a SYM node's 8-D vector sits at its child's index).

Every reader validates and raises :class:`~core.errors.GrassFormatError` naming the file, the
tree and the problem; writers go through a temporary file and a rename, all four files at once.
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np
import scipy.io as sio

from ..atomic import atomic_paths
from ..box import OrientedBox, boxes_from_array
from ..errors import GeometryError, GrassFormatError, GrassWriteError, HierarchyError
from ..hierarchy import AdjNode, BoxNode, Hierarchy, Node, SymNode, subtree_center
from ..symmetry import Symmetry

BOX_FILE, OP_FILE, SYM_FILE, WEIGHT_FILE = "box_data.mat", "op_data.mat", "sym_data.mat", "weights.mat"
BOX_PAD, OP_PAD, SYM_PAD = 30, 50, 10


def is_grass_folder(path: str | Path) -> bool:
    p = Path(path)
    return p.is_dir() and all((p / f).is_file() for f in (BOX_FILE, OP_FILE, SYM_FILE))


def _loadmat(path: Path, **kw) -> dict:
    if not path.exists():
        raise GrassFormatError("file not found", path)
    if not path.is_file():
        raise GrassFormatError("not a file", path)
    try:
        return sio.loadmat(str(path), **kw)
    except Exception as e:  # scipy raises ValueError, MatReadError, TypeError, … on garbage
        raise GrassFormatError(f"not a readable MATLAB .mat file ({type(e).__name__}: {e})", path) from None


def _variable(mat: dict, name: str, path: Path) -> np.ndarray:
    if name not in mat:
        found = sorted(k for k in mat if not k.startswith("__"))
        raise GrassFormatError(f"missing variable '{name}' (found: {', '.join(found) or 'none'})", path)
    arr = mat[name]
    if not isinstance(arr, np.ndarray) or arr.dtype.kind not in "fiub":
        kind = getattr(getattr(arr, "dtype", None), "kind", type(arr).__name__)
        raise GrassFormatError(f"variable '{name}' must be a numeric matrix, got {kind!r}", path)
    if arr.ndim != 2:
        raise GrassFormatError(f"variable '{name}' must be 2-D, has shape {arr.shape}", path)
    return arr


def read_grass_folder(path: str | Path) -> list[Hierarchy]:
    """Read a GRASS folder into one hierarchy per tree (in column order)."""
    folder = Path(path)
    if not folder.exists():
        raise GrassFormatError("no such folder", folder)
    if not folder.is_dir():
        raise GrassFormatError("not a folder", folder)
    bpath, opath, spath = folder / BOX_FILE, folder / OP_FILE, folder / SYM_FILE
    boxes = _variable(_loadmat(bpath), "boxes", bpath)
    ops = _variable(_loadmat(opath), "ops", opath)
    syms = _variable(_loadmat(spath), "syms", spath)

    if ops.dtype.kind == "f":
        if not np.all(np.isfinite(ops)) or not np.all(ops == np.round(ops)):
            raise GrassFormatError("ops must hold whole numbers", opath)
    n = ops.shape[1]
    if n == 0:
        raise GrassFormatError("ops has no trees (0 columns)", opath)
    if boxes.shape[0] != 12:
        raise GrassFormatError(f"boxes must have 12 rows, has {boxes.shape[0]}", bpath)
    if syms.shape[0] != 8:
        raise GrassFormatError(f"syms must have 8 rows, has {syms.shape[0]}", spath)
    if boxes.shape[1] % n or boxes.shape[1] == 0:
        raise GrassFormatError(f"boxes has {boxes.shape[1]} columns, not a positive multiple of the {n} trees in ops", bpath)
    if syms.shape[1] % n:
        raise GrassFormatError(f"syms has {syms.shape[1]} columns, not a multiple of the {n} trees in ops", spath)
    box_pad, sym_pad = boxes.shape[1] // n, syms.shape[1] // n
    ops = ops.astype(np.int64)
    boxes = boxes.astype(float)
    syms = syms.astype(float)

    out = []
    for i in range(n):
        col = ops[:, i]
        pad = np.nonzero(col == -1)[0]
        length = int(pad[0]) if pad.size else col.size
        if np.any(col[length:] != -1):
            raise GrassFormatError(f"ops continue after the −1 padding at row {length}", opath, i)
        seq = col[:length]
        nb = int(np.sum(seq == 0))
        ns = int(np.sum(seq == 2))
        if nb > box_pad:
            raise GrassFormatError(f"ops consume {nb} boxes, only {box_pad} are stored per tree", opath, i)
        if ns > sym_pad:
            raise GrassFormatError(f"ops consume {ns} symmetries, only {sym_pad} are stored per tree", opath, i)
        b = boxes[:, box_pad * i: box_pad * i + nb].T
        s = syms[:, sym_pad * i: sym_pad * i + ns].T
        if not np.all(np.isfinite(b)):
            raise GrassFormatError("non-finite values in the tree's boxes", bpath, i)
        if not np.all(np.isfinite(s)):
            raise GrassFormatError("non-finite values in the tree's symmetry vectors", spath, i)
        try:
            out.append(Hierarchy.from_ops(seq, b, s))
        except HierarchyError as e:
            raise GrassFormatError(str(e), opath, i) from None
        except GeometryError as e:
            which = spath if str(e).startswith("symmetry") else bpath
            raise GrassFormatError(str(e), which, i) from None
    return out


def write_grass_folder(
    hierarchies: Sequence[Hierarchy],
    path: str | Path,
    box_pad: int = BOX_PAD,
    op_pad: int = OP_PAD,
    sym_pad: int = SYM_PAD,
) -> None:
    """Write hierarchies as a GRASS folder (same variables, dtypes, layout and padding as the
    release). All four files are written to temporary files first and renamed only when every
    one of them succeeded, so a failure leaves the folder as it was."""
    hierarchies = list(hierarchies)
    if not hierarchies:
        raise GrassWriteError("nothing to write: no hierarchies")
    n = len(hierarchies)
    boxes = np.zeros((12, box_pad * n))
    ops = np.full((op_pad, n), -1, dtype=np.int16)
    syms = np.zeros((8, sym_pad * n))
    weights = np.zeros((1, n))
    for i, h in enumerate(hierarchies):
        o, b, s = h.to_ops()
        if len(o) > op_pad or len(b) > box_pad or len(s) > sym_pad:
            raise GrassWriteError(
                f"tree {i} has {len(o)} nodes, {len(b)} leaves and {len(s)} symmetries; "
                f"the layout holds at most {op_pad}, {box_pad} and {sym_pad}"
            )
        ops[: len(o), i] = o
        boxes[:, box_pad * i: box_pad * i + len(b)] = b.T
        syms[:, sym_pad * i: sym_pad * i + len(s)] = s.T
        weights[0, i] = len(b) / box_pad
    folder = Path(path)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as e:  # a file where the folder (or one above it) should be, a read-only place
        raise GrassWriteError(f"{folder}: cannot make the GRASS folder here ({e.strerror or e})") from None
    atomic_savemats(folder, {BOX_FILE: {"boxes": boxes}, OP_FILE: {"ops": ops},
                             SYM_FILE: {"syms": syms}, WEIGHT_FILE: {"weights": weights}})


def atomic_savemats(folder: Path, files: dict[str, dict[str, np.ndarray]]) -> None:
    """Save several .mat files into ``folder`` together (:func:`~core.atomic.atomic_paths`): a
    failure while writing or renaming leaves every target as it was."""
    names = list(files)
    with atomic_paths([folder / n for n in names], [".mat"] * len(names)) as temps:
        for name, tmp in zip(names, temps):
            sio.savemat(tmp, files[name], do_compression=True, oned_as="column")


# --- trainingData_*.mat -------------------------------------------------------------------------
_FIELDS = ("boxes", "symshapes", "treekids", "symparams")


def read_training_data(path: str | Path) -> list[tuple[np.ndarray, Hierarchy]]:
    """Read ``trainingData_*.mat``: per shape ``(flat part boxes (P, 12), hierarchy)``."""
    path = Path(path)
    mat = _loadmat(path, squeeze_me=False, struct_as_record=True)
    if "data" not in mat:
        found = sorted(k for k in mat if not k.startswith("__"))
        hint = (f"; {path.name} is one file of a GRASS folder: open the folder that holds {BOX_FILE}, {OP_FILE} "
                f"and {SYM_FILE}" if path.name in (BOX_FILE, OP_FILE, SYM_FILE, WEIGHT_FILE) else "")
        raise GrassFormatError(f"missing variable 'data' (found: {', '.join(found) or 'none'}){hint}", path)
    records = _struct_records(mat["data"], path)
    out = []
    for i, rec in enumerate(records):
        missing = [f for f in _FIELDS if f not in rec.dtype.names]
        if missing:
            raise GrassFormatError(f"struct lacks the field(s) {', '.join(missing)}", path, i)
        try:
            out.append(_training_record(rec))
        except (HierarchyError, GeometryError) as e:
            raise GrassFormatError(str(e), path, i) from None
    return out


def _struct_records(data, path: Path) -> list:
    """The records of a struct array, or of a cell/object array of 1 × 1 structs (the release)."""
    if not isinstance(data, np.ndarray):
        raise GrassFormatError("variable 'data' must be a struct array", path)
    flat = data.reshape(-1)
    if flat.size == 0:
        raise GrassFormatError("struct array 'data' is empty", path)
    if data.dtype.names is not None:
        return list(flat)
    records = []
    for i, elem in enumerate(flat):
        if not isinstance(elem, np.ndarray) or elem.dtype.names is None or elem.size != 1:
            raise GrassFormatError("variable 'data' must be a struct array (element is not a struct)", path, i)
        records.append(elem.reshape(-1)[0])
    return records


def _numeric(x, name: str, rows: int | None = None, cols: int | None = None) -> np.ndarray:
    if not isinstance(x, np.ndarray) or x.dtype.kind not in "fiub":
        raise HierarchyError(f"field '{name}' must be a numeric matrix")
    if x.size == 0:  # MATLAB's [] is 0 × 0 whatever the field
        x = np.zeros((rows if rows is not None else 0, cols if cols is not None else 0))
    if x.ndim != 2:
        raise HierarchyError(f"field '{name}' must be 2-D, has shape {x.shape}")
    if rows is not None and x.shape[0] != rows:
        raise HierarchyError(f"field '{name}' must have {rows} rows, has shape {x.shape}")
    if cols is not None and x.shape[1] != cols:
        raise HierarchyError(f"field '{name}' must have {cols} columns, has shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise HierarchyError(f"field '{name}' has non-finite values")
    return x.astype(float)


def _training_record(rec) -> tuple[np.ndarray, Hierarchy]:
    parts = _numeric(rec["boxes"], "boxes", rows=12).T
    if not len(parts):
        raise HierarchyError("field 'boxes' holds no part boxes (a shape has at least one part)")
    try:
        boxes_from_array(parts)  # valid boxes (lengths ≥ 0, independent axes), not just numbers
    except GeometryError as e:
        raise GeometryError(f"field 'boxes': {e}") from None
    leaves = _numeric(rec["symshapes"], "symshapes", rows=12).T
    kids = _numeric(rec["treekids"], "treekids", cols=3)
    params = rec["symparams"]
    if not isinstance(params, np.ndarray) or params.dtype != object:
        raise HierarchyError("field 'symparams' must be a cell array")
    params = params.reshape(-1)
    t, nleaf = kids.shape[0], leaves.shape[0]
    if t == 0 or nleaf == 0:
        raise HierarchyError("empty tree (no treekids rows or no symshapes)")
    if nleaf > t:
        raise HierarchyError(f"{nleaf} leaf boxes but only {t} treekids rows")
    if params.size != t:
        raise HierarchyError(f"symparams has {params.size} cells, treekids {t} rows")
    if not np.all(kids == np.round(kids)) or np.any(kids < 0):
        raise HierarchyError("treekids must hold non-negative whole numbers")
    kids = kids.astype(np.int64)
    nodes: list[Node | None] = [None] * t
    used = np.zeros(t, dtype=bool)

    def take(c: int, row: int) -> Node:
        if not 1 <= c <= row:  # children come before their parent: no cycles
            raise HierarchyError(f"treekids row {row + 1}: child {c} out of range 1…{row}")
        if used[c - 1]:
            raise HierarchyError(f"treekids row {row + 1}: node {c} already has a parent")
        used[c - 1] = True
        return nodes[c - 1]

    for r in range(t):
        left, right, flag = kids[r]
        if r < nleaf:
            if left or right or flag:
                raise HierarchyError(f"treekids row {r + 1} is a leaf row but has children")
            nodes[r] = BoxNode(OrientedBox.from_vector(leaves[r]), None, leaves[r].copy())
            continue
        if flag not in (0, 1):
            raise HierarchyError(f"treekids row {r + 1}: flag must be 0 or 1, got {flag}")
        if flag == 1:
            if right:
                raise HierarchyError(f"treekids row {r + 1}: a symmetry node has one child")
            child = take(left, r)
            vec = params[left - 1]
            try:
                vec = (np.asarray(vec, dtype=float).reshape(-1)
                       if isinstance(vec, np.ndarray) and not np.iscomplexobj(vec) else None)
            except (TypeError, ValueError):  # text, a nested cell or a struct where numbers belong
                vec = None
            if vec is None or vec.size != 8:
                raise HierarchyError(f"symparams{{{left}}} must hold the 8-D vector of symmetry node {r + 1}")
            nodes[r] = SymNode(child, Symmetry.from_vector(vec, subtree_center(child)), vec.copy())
        else:
            if not left or not right:
                raise HierarchyError(f"treekids row {r + 1}: an adjacency node needs two children")
            nodes[r] = AdjNode(take(left, r), take(right, r))
    unused = [i + 1 for i in range(t - 1) if not used[i]]
    if unused:
        raise HierarchyError(f"treekids nodes {unused[:5]} are not connected to the root (row {t})")
    h = Hierarchy(nodes[-1])
    h.check_size()
    return parts, h
