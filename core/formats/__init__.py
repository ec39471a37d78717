"""Reading and writing data sets: the GRASS release formats and the native format.

:func:`load_dataset` is the one entry: it recognises a GRASS folder, a ``trainingData_*.mat``
file or a native ``.npz`` data set and returns a :class:`~core.dataset.DataSet`.
"""
from __future__ import annotations

from pathlib import Path

from ..dataset import DataSet, Shape
from ..errors import GrassError, GrassFormatError
from .grass_mat import BOX_FILE, OP_FILE, SYM_FILE, is_grass_folder, read_grass_folder, read_training_data, \
    write_grass_folder
from .native import is_native, load_native, save_dataset

__all__ = ["load_dataset", "save_dataset", "read_grass_folder", "write_grass_folder",
           "read_training_data", "load_native", "is_grass_folder", "is_native"]


def load_dataset(path: str | Path, max_hierarchies: int | None = None) -> DataSet:
    """Load any supported data set.

    * a folder with box_data / op_data / sym_data ``.mat``: one shape per tree; if the folder also
      holds exactly one ``trainingData_*.mat`` with the same trees, its flat part boxes are
      attached to the shapes;
    * a ``trainingData_*.mat`` file: flat parts and the hierarchy of each shape;
    * a native ``.npz`` data set.

    ``max_hierarchies`` caps the hierarchies built per shape (native files; the GRASS formats
    hold one per shape).
    """
    p = Path(path)
    if not p.exists():
        raise GrassFormatError("no such file or folder", p)
    if p.is_dir() and not is_grass_folder(p):  # (refused before anything is read)
        need = (BOX_FILE, OP_FILE, SYM_FILE)
        missing = [n for n in need if not (p / n).is_file()]
        raise GrassFormatError(f"folder holds no GRASS data ({', '.join(need)}"
                               + (f"; {', '.join(missing)} missing)" if len(missing) < len(need) else ")"), p)
    if p.is_file() and p.suffix.lower() not in (".mat", ".npz") and not is_native(p):
        raise GrassFormatError("unknown data-set format (expected a GRASS folder, a trainingData .mat or a .npz)", p)
    from ..digest import path_digest

    stamp = _stamp(p)
    try:
        digest = path_digest(p)
    except OSError:  # (e.g. an unreadable file beside a GRASS folder's own): caches key it by path then
        digest = None
    ds = _load(p, max_hierarchies)
    if _stamp(p) != stamp:  # replaced or edited while it was read: what was read may be neither version
        raise GrassFormatError("changed while it was being read; open it again once it is written", p)
    ds.digest = digest
    return ds


def _stamp(p: Path) -> tuple:
    """Size and modification time of a data-set file, or of a folder's data files (what
    :func:`~core.digest.path_digest` reads): cheap to compare before and after reading."""
    from ..digest import DATA_FILES

    files = [p] if p.is_file() else sorted({q for pat in DATA_FILES for q in p.glob(pat)})
    out = []
    for f in files:
        try:
            st = f.stat()
            out.append((f.name, st.st_size, st.st_mtime_ns))
        except OSError:
            out.append((f.name, None, None))
    return tuple(out)


def _load(p: Path, max_hierarchies: int | None) -> DataSet:
    """The data set at ``p``, a GRASS folder or a file :func:`load_dataset` has seen to be one."""
    if p.is_dir():
        trees = read_grass_folder(p)
        name = p.name if p.name not in ("", "..") else p.resolve().name  # "." names the folder it is
        shapes = [Shape(name=f"{name}_{i:04d}", hierarchies=[h]) for i, h in enumerate(trees)]
        ds = DataSet(shapes=shapes, name=name, source=str(p), metadata={"format": "grass-folder"})
        _attach_training_parts(ds, p)
        return ds
    if p.suffix.lower() == ".mat":
        records = read_training_data(p)
        shapes = [Shape(name=f"{p.stem}_{i:04d}", hierarchies=[h], parts=parts)
                  for i, (parts, h) in enumerate(records)]
        return DataSet(shapes=shapes, name=p.stem, source=str(p), metadata={"format": "grass-training-data"})
    if p.suffix.lower() == ".npz" or is_native(p):
        return load_native(p, max_hierarchies=max_hierarchies)
    raise GrassFormatError("unknown data-set format (expected a GRASS folder, a trainingData .mat or a .npz)", p)


def _attach_training_parts(ds: DataSet, folder: Path) -> None:
    """Attach flat parts from a sibling trainingData file when it describes the same trees."""
    candidates = sorted(folder.glob("trainingData_*.mat"))
    if len(candidates) != 1:
        return
    try:
        records = read_training_data(candidates[0])
    except GrassError as e:  # a broken sibling file: the folder still opens, without parts
        ds.metadata["parts_note"] = f"parts not attached: {e}"
        return
    if len(records) != len(ds.shapes):
        ds.metadata["parts_note"] = f"{candidates[0].name} has {len(records)} shapes, not {len(ds.shapes)}: parts not attached"
        return
    for shape, (parts, h) in zip(ds.shapes, records):
        if not h.equals(shape.hierarchy, atol=1e-6):
            ds.metadata["parts_note"] = f"{candidates[0].name} describes other trees: parts not attached"
            return
    for shape, (parts, _) in zip(ds.shapes, records):
        shape.parts = parts
    ds.metadata["parts_from"] = candidates[0].name
