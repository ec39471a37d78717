"""The native GRASS Studio data-set format: one ``.npz`` file (a zip of ``.npy`` arrays).

Schema, version 1
-----------------
* ``schema`` — a 0-d unicode array holding JSON::

      {"format": "grass-studio-dataset", "version": 1, "name": str, "metadata": {...},
       "shapes": [{"name": str, "category": str|null, "subclass": str|null,
                   "labels": [str]|null, "metadata": {...}}, ...]}

* ``parts`` (ΣP, 12) float64 flat part boxes of all shapes; ``parts_count`` (S,) int64, −1 for
  a shape without flat parts.
* Hierarchies, in GRASS ops form, concatenated: ``hier_shape`` (H,) int64 (owning shape),
  ``hier_ops`` (ΣT,) int8, ``hier_boxes`` (ΣL,) int64 rows of ``box_table`` (B, 12) float64,
  ``hier_syms`` (ΣS',) int64 rows of ``sym_table`` (Y, 8) float64 (the 20 hierarchies of a
  shape share their leaf boxes, so the tables store each distinct vector once),
  ``hier_leaf_parts`` (ΣL,) int64 (part index of each leaf, −1 for none) and the per-hierarchy
  lengths ``hier_ops_count``, ``hier_boxes_count``, ``hier_syms_count`` (H,) int64.
* ``extra/<name>`` — any further arrays (later issues: meshes, codes…), kept as they are.

Loading never unpickles (``allow_pickle=False``). Writing goes to a temporary file in the
target folder and is renamed into place.
"""
from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np

from ..atomic import atomic_path
from ..box import OrientedBox, boxes_from_array
from ..dataset import DataSet, Shape
from ..errors import GeometryError, GrassFormatError, GrassWriteError, HierarchyError
from ..hierarchy import Hierarchy

FORMAT = "grass-studio-dataset"
VERSION = 1
_REQUIRED = ("schema", "parts", "parts_count", "hier_shape", "hier_ops", "hier_boxes", "hier_syms", "box_table", "sym_table",
             "hier_leaf_parts", "hier_ops_count", "hier_boxes_count", "hier_syms_count")


def is_native(path: str | Path) -> bool:
    p = Path(path)
    if not p.is_file() or not zipfile.is_zipfile(p):
        return False
    try:
        with zipfile.ZipFile(p) as z:
            return "schema.npy" in z.namelist()
    except (zipfile.BadZipFile, OSError):
        return False


def save_dataset(ds: DataSet, path: str | Path) -> Path:
    """Write ``ds`` to ``path`` (``.npz`` is appended if missing); returns the path written."""
    path = Path(path)
    if path.suffix.lower() != ".npz":
        path = path.with_name(path.name + ".npz")
    shapes_meta, parts, parts_count = [], [], []
    hs, ops, boxes, syms, leaf_parts, oc, bc, sc = [], [], [], [], [], [], [], []
    for i, s in enumerate(ds.shapes):  # what loading would refuse is not written (the old file stays)
        try:
            s.validate()
        except GeometryError as e:
            raise GrassWriteError(f"{path}: not written: shape {i}: {e}") from None
        np_parts = 0 if s.parts is None else len(s.parts)
        for h in s.hierarchies:
            if any(n.part is not None and not 0 <= n.part < np_parts for n in h.leaves()):
                raise GrassWriteError(f"{path}: not written: shape {i} ({s.name}): a hierarchy leaf refers to a "
                                      f"part it does not have ({np_parts} parts)")
        shapes_meta.append({"name": s.name, "category": s.category, "subclass": s.subclass,
                            "labels": s.labels, "metadata": s.metadata})
        if s.parts is None:
            parts_count.append(-1)
        else:
            parts.append(s.parts)
            parts_count.append(len(s.parts))
        for h in s.hierarchies:
            o, b, y = h.to_ops()
            hs.append(i)
            ops.append(o.astype(np.int8))
            boxes.append(b)
            syms.append(y)
            leaf_parts.append([-1 if n.part is None else n.part for n in h.leaves()])
            oc.append(len(o))
            bc.append(len(b))
            sc.append(len(y))
    # metadata["format"] names the format a data set was read from (a GRASS folder, a trainingData
    # file); the file written is native, so it is not carried over
    meta = {k: v for k, v in ds.metadata.items() if k != "format"}
    schema = {"format": FORMAT, "version": VERSION, "name": ds.name, "metadata": meta,
              "shapes": shapes_meta}
    all_boxes = np.concatenate(boxes) if boxes else np.zeros((0, 12))
    all_syms = np.concatenate(syms) if syms else np.zeros((0, 8))
    box_table, box_index = np.unique(all_boxes, axis=0, return_inverse=True)
    sym_table, sym_index = np.unique(all_syms, axis=0, return_inverse=True)
    arrays = {
        "parts": np.concatenate(parts) if parts else np.zeros((0, 12)),
        "parts_count": np.array(parts_count, dtype=np.int64),
        "hier_shape": np.array(hs, dtype=np.int64),
        "hier_ops": np.concatenate(ops) if ops else np.zeros(0, np.int8),
        "box_table": box_table.reshape(-1, 12),
        "sym_table": sym_table.reshape(-1, 8),
        "hier_boxes": box_index.reshape(-1).astype(np.int64),
        "hier_syms": sym_index.reshape(-1).astype(np.int64),
        "hier_leaf_parts": np.concatenate([np.array(x, dtype=np.int64) for x in leaf_parts]) if leaf_parts else np.zeros(0, np.int64),
        "hier_ops_count": np.array(oc, dtype=np.int64),
        "hier_boxes_count": np.array(bc, dtype=np.int64),
        "hier_syms_count": np.array(sc, dtype=np.int64),
    }
    for k, v in ds.extras.items():
        a = np.asarray(v)
        if a.dtype.kind not in "biufcSU":
            raise GrassWriteError(f"extra array {k!r} has dtype {a.dtype}; only plain numbers and strings are stored")
        arrays[f"extra/{k}"] = a
    try:
        schema_json = json.dumps(schema)
    except (TypeError, ValueError) as e:
        raise GrassWriteError(f"metadata is not JSON-serialisable: {e}") from None
    arrays["schema"] = np.array(schema_json)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez_compressed(f, **arrays)
    return path


def _str_or_none(v) -> bool:
    return v is None or isinstance(v, str)


def load_native(path: str | Path, max_hierarchies: int | None = None) -> DataSet:
    """Read a native data set; raises GrassFormatError on anything malformed.

    ``max_hierarchies`` keeps only the first that many hierarchies of each shape (the app needs
    only the primary one, and building all 20 of each default shape dominates the load time);
    the skipped ones are still validated for array bounds, not built."""
    path = Path(path)
    if not path.is_file():
        raise GrassFormatError("file not found", path)
    import zipfile

    if not zipfile.is_zipfile(path):
        raise GrassFormatError("not a GRASS Studio data set (.npz): not a zip archive (damaged, cut short, or "
                               "another kind of file)", path)
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except ValueError as e:
        if "pickle" in str(e):  # numpy's message suggests loading it unsafely; GRASS Studio never writes objects
            raise GrassFormatError("not a GRASS Studio data set (.npz): it holds Python objects, which a data set "
                                   "never does (refused: reading them could run code)", path) from None
        raise GrassFormatError(f"not a GRASS Studio data set (.npz) ({type(e).__name__}: {e})", path) from None
    except Exception as e:
        raise GrassFormatError(f"not a GRASS Studio data set (.npz) ({type(e).__name__}: {e})", path) from None
    missing = [k for k in _REQUIRED if k not in arrays]
    if missing:
        raise GrassFormatError(f"missing array(s) {', '.join(missing)}", path)
    try:
        schema = json.loads(str(arrays["schema"][()]))
    except (ValueError, TypeError) as e:
        raise GrassFormatError(f"schema is not valid JSON ({e})", path) from None
    except RecursionError:
        raise GrassFormatError("schema is not a data set's (JSON nested too deeply)", path) from None
    if not isinstance(schema, dict) or schema.get("format") != FORMAT:
        raise GrassFormatError(f"not a {FORMAT} file", path)
    version = schema.get("version")
    if not isinstance(version, int) or version < 1:
        raise GrassFormatError(f"bad schema version {version!r}", path)
    if version > VERSION:
        raise GrassFormatError(f"schema version {version} is newer than this GRASS Studio reads ({VERSION}); upgrade", path)
    metas = schema.get("shapes")
    if not isinstance(metas, list):
        raise GrassFormatError("schema lacks the shape list", path)
    n = len(metas)

    def arr(name, ndim, cols=None, kind="fi"):
        a = arrays[name]
        if a.ndim != ndim or (cols is not None and a.shape[1] != cols) or a.dtype.kind not in kind:
            want = f"{ndim}-D" + (f" with {cols} columns" if cols is not None else "") + \
                f", {'float' if kind == 'f' else 'integer' if kind == 'i' else 'numeric'}"
            raise GrassFormatError(f"array {name!r} has shape {a.shape} and dtype {a.dtype}; expected {want}", path)
        return a

    parts = arr("parts", 2, 12, "f")
    parts_count = arr("parts_count", 1, kind="i")
    if len(parts_count) != n:
        raise GrassFormatError(f"parts_count has {len(parts_count)} entries for {n} shapes", path)
    if np.any(parts_count < -1) or parts_count[parts_count > 0].sum() != len(parts):
        raise GrassFormatError("parts_count does not add up to the stored parts", path)
    h_shape = arr("hier_shape", 1, kind="i")
    counts = {k: arr(f"hier_{k}_count", 1, kind="i") for k in ("ops", "boxes", "syms")}
    h_ops = arr("hier_ops", 1, kind="i")
    box_table = arr("box_table", 2, 12, "f")
    sym_table = arr("sym_table", 2, 8, "f")
    h_box_idx = arr("hier_boxes", 1, kind="i")
    h_sym_idx = arr("hier_syms", 1, kind="i")
    for name, idx, table in (("hier_boxes", h_box_idx, box_table), ("hier_syms", h_sym_idx, sym_table)):
        if len(idx) and (idx.min() < 0 or idx.max() >= len(table)):
            raise GrassFormatError(f"{name} refers to rows missing from its table", path)
    h_boxes = box_table[h_box_idx]
    h_syms = sym_table[h_sym_idx]
    box_objects: dict[int, OrientedBox] = {}  # each distinct box is built once, shared by its trees
    h_leaf = arr("hier_leaf_parts", 1, kind="i")
    nh = len(h_shape)
    for k, c in counts.items():
        if len(c) != nh or np.any(c < 0):
            raise GrassFormatError(f"hier_{k}_count does not match the {nh} hierarchies", path)
    if (counts["ops"].sum() != len(h_ops) or counts["boxes"].sum() != len(h_boxes)
            or counts["syms"].sum() != len(h_syms) or len(h_leaf) != len(h_boxes)):
        raise GrassFormatError("hierarchy array lengths do not add up", path)
    if nh and (h_shape.min() < 0 or h_shape.max() >= n):
        raise GrassFormatError("a hierarchy refers to a shape that does not exist", path)

    shapes = []
    p0 = 0
    for i, m in enumerate(metas):
        if not isinstance(m, dict) or not isinstance(m.get("name"), str):
            raise GrassFormatError("shape entry lacks a name", path, i)
        bad = [k for k, ok in (("category", _str_or_none(m.get("category"))), ("subclass", _str_or_none(m.get("subclass"))),
                               ("labels", m.get("labels") is None or (isinstance(m["labels"], list)
                                                                      and all(isinstance(x, str) for x in m["labels"]))),
                               ("metadata", m.get("metadata") is None or isinstance(m["metadata"], dict)))
               if not ok]
        if bad:
            raise GrassFormatError(f"shape entry has a malformed {', '.join(bad)} (category, subclass: text; labels: "
                                   "a list of texts; metadata: an object)", path, i)
        pc = int(parts_count[i])
        shape_parts = None if pc < 0 else parts[p0:p0 + pc]
        p0 += max(pc, 0)
        try:
            shapes.append(Shape(name=m["name"], parts=shape_parts, labels=m.get("labels"),
                                category=m.get("category"), subclass=m.get("subclass"),
                                metadata=m.get("metadata") or {}))
        except GeometryError as e:
            raise GrassFormatError(str(e), path, i) from None
    oo = np.concatenate([[0], np.cumsum(counts["ops"])])
    bo = np.concatenate([[0], np.cumsum(counts["boxes"])])
    so = np.concatenate([[0], np.cumsum(counts["syms"])])
    if max_hierarchies is None:
        keep = list(range(nh))
    else:
        kept = np.zeros(n, np.int64)
        keep = []
        for j in range(nh):
            s = int(h_shape[j])
            if kept[s] < max_hierarchies:
                kept[s] += 1
                keep.append(j)
    if keep:  # build every box the kept trees use in one vectorised pass
        need = np.unique(np.concatenate([h_box_idx[bo[j]:bo[j + 1]] for j in keep]))
        try:
            box_objects.update(zip(need.tolist(), boxes_from_array(box_table[need])))
        except GeometryError:
            pass  # the loop below names the hierarchy with the bad box
    for j in keep:
        s = int(h_shape[j])
        try:
            rows = h_box_idx[bo[j]:bo[j + 1]].tolist()
            for r in rows:
                if r not in box_objects:
                    box_objects[r] = OrientedBox.from_vector(box_table[r])
            h = Hierarchy.from_ops(h_ops[oo[j]:oo[j + 1]], h_boxes[bo[j]:bo[j + 1]], h_syms[so[j]:so[j + 1]],
                                   box_objects=[box_objects[r] for r in rows])
        except (HierarchyError, GeometryError) as e:
            raise GrassFormatError(f"hierarchy {j}: {e}", path, s) from None
        leaf_parts = h_leaf[bo[j]:bo[j + 1]]
        np_parts = -1 if shapes[s].parts is None else len(shapes[s].parts)
        for leaf, p in zip(h.leaves(), leaf_parts.tolist()):
            if p >= 0:
                if p >= max(np_parts, 0):
                    raise GrassFormatError(f"hierarchy {j}: leaf refers to part {p} of {max(np_parts, 0)}", path, s)
                leaf.part = p
        shapes[s].hierarchies.append(h)
    extras = {k[len("extra/"):]: v for k, v in arrays.items() if k.startswith("extra/")}
    meta = schema.get("metadata") or {}
    if not isinstance(meta, dict):
        raise GrassFormatError(f"the data set's metadata must be an object, not {type(meta).__name__}", path)
    return DataSet(shapes=shapes, name=str(schema.get("name") or path.stem), source=str(path),
                   metadata=meta, extras=extras)
