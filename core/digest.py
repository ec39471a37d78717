"""Content digests of files (what caches and node priors key a checkpoint by)."""
from __future__ import annotations

import hashlib
from pathlib import Path


def file_digest(path: str | Path) -> str:
    """SHA-1 of a file's content (a replaced checkpoint is a new key)."""
    h = hashlib.sha1()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


#: the files of a data-set folder its content is (the GRASS release: box / op / sym data and
#: trainingData .mat files); anything else there (a cache folder, notes) does not change the key
DATA_FILES = ("*.mat", "*.npz")


def path_digest(path: str | Path) -> str:
    """SHA-1 of a file's content, or of a data-set folder's (its top-level DATA_FILES, by name and
    content): a folder whose data files are edited or replaced is a new key too."""
    p = Path(path)
    if p.is_file():
        return file_digest(p)
    if not p.is_dir():
        raise FileNotFoundError(f"{p} does not exist")
    h = hashlib.sha1(b"folder/")
    for f in sorted({q for pat in DATA_FILES for q in p.glob(pat) if q.is_file()}):
        h.update(f"{f.name}/{file_digest(f)}/".encode())
    return h.hexdigest()
