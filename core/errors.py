"""Typed errors raised by :mod:`core`.

Every loader and validator raises a subclass of :class:`GrassError` with a message a user can
act on; the command line prints that message and exits non-zero, the app shows it in a dialog.
"""
from __future__ import annotations

from pathlib import Path


class GrassError(Exception):
    """Base class of every error :mod:`core` raises on purpose."""


class GeometryError(GrassError, ValueError):
    """A box, symmetry or transform is invalid (non-finite, degenerate, wrong shape)."""


class HierarchyError(GrassError, ValueError):
    """A hierarchy is malformed (bad ops sequence, wrong child count, …)."""


class GrassFormatError(GrassError):
    """A file cannot be read as what it claims to be.

    ``path`` is the offending file, ``tree`` the 0-based index of the shape/tree inside it when
    the problem is local to one tree.
    """

    def __init__(self, message: str, path: str | Path | None = None, tree: int | None = None):
        self.reason = message
        self.path = None if path is None else str(path)
        self.tree = tree
        where = []
        if self.path is not None:
            where.append(self.path)
        if tree is not None:
            where.append(f"tree {tree}")
        super().__init__(f"{': '.join([', '.join(where), message]) if where else message}")


class GrassWriteError(GrassError, OSError):
    """Data cannot be written: the requested format cannot hold it (e.g. a tree exceeds the
    padding size), or the file system refused (read-only folder, disk full)."""


class ModelNotReadyError(GrassError):
    """An operation needs the autoencoder, which is not loaded (yet)."""
