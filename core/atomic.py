"""Atomic file writes: write to a temporary file beside the target, then rename over it.

A crash, a kill or an exception while writing leaves the target as it was (or absent) and no
temporary file behind.
"""
from __future__ import annotations

import os
import tempfile

from .errors import GrassWriteError

_UMASK = os.umask(0)  # read once: os.umask is process-wide, not safe to flip from many threads
os.umask(_UMASK)
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator


@contextmanager
def atomic_path(path: str | Path, suffix: str = ".tmp") -> Iterator[Path]:
    """Yield a temporary path (ending in ``suffix``, for writers that go by the extension) to
    write; on success it replaces ``path`` (mode 0644 less umask). A refusal of the file system
    (read-only folder, disk full, …) becomes :class:`~core.errors.GrassWriteError`."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    except OSError as e:
        raise GrassWriteError(f"{path}: cannot write here ({e.strerror or e})") from None
    os.close(fd)
    tmp = Path(tmp)
    try:
        yield tmp
        os.chmod(tmp, 0o644 & ~_UMASK)
        os.replace(tmp, path)
    except GrassWriteError:
        raise
    except OSError as e:
        raise GrassWriteError(f"{path}: could not be written ({e.strerror or e})") from None
    finally:
        tmp.unlink(missing_ok=True)


def atomic_write_text(path: str | Path, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text)
