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


def path_digest(path: str | Path) -> str:
    """SHA-1 of a file's content, or of a folder's (every file below it, by relative path and
    content): a data set stored as a folder (the GRASS release's ``.mat`` files) whose files are
    edited or replaced is a new key too."""
    p = Path(path)
    if p.is_file():
        return file_digest(p)
    if not p.is_dir():
        raise FileNotFoundError(f"{p} does not exist")
    h = hashlib.sha1(b"folder/")
    for f in sorted(q for q in p.rglob("*") if q.is_file()):
        h.update(f"{f.relative_to(p).as_posix()}/{file_digest(f)}/".encode())
    return h.hexdigest()
