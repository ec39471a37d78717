"""Atomic file writes: write to a temporary file beside the target, then rename over it.

A crash, a kill or an exception while writing leaves the target as it was (or absent) and no
temporary file behind.
"""
from __future__ import annotations

import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from .errors import GrassWriteError

_UMASK = os.umask(0)  # read once: os.umask is process-wide, not safe to flip from many threads
os.umask(_UMASK)


def _prefix(path: Path) -> str:
    """A temporary name's start: ``.name.``, the name cut to 150 bytes (a file name may have 255),
    so that long names, and names in scripts of several bytes a letter, still fit."""
    short = path.name.encode()[:150].decode(errors="ignore")
    return f".{short}."


def _target(path) -> Path:
    """The file a write replaces: a symbolic link is written through, to the file it names."""
    path = Path(path)
    return Path(os.path.realpath(path)) if path.is_symlink() else path


def _mode(path: Path) -> int:
    """A replaced file keeps its permissions; a new one gets 0644 less umask."""
    try:
        return path.stat().st_mode & 0o7777 if path.is_file() else 0o644 & ~_UMASK
    except OSError:
        return 0o644 & ~_UMASK


def _temp(path: Path, suffix: str) -> Path:
    """An empty temporary file beside ``path`` (its name within the 255 bytes a name may have)."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=_prefix(path), suffix=suffix[:40], dir=path.parent)
    except OSError as e:
        raise GrassWriteError(f"{path}: cannot write here ({e.strerror or e})") from None
    os.close(fd)
    return Path(tmp)


def _sync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)  # the data is on disk before a name points at it
    finally:
        os.close(fd)


def check_location(path: str | Path, folder: bool = False, what: str | None = None, writable: bool = True) -> None:
    """Refuse, before any long work, a place that cannot take the file (``folder``: the folder)
    ``path``: a file where a folder must be on the way, a folder where the file should go, or an
    existing folder on the way that cannot be written (``writable`` False: where writing is
    optional, as to a cache, that is allowed). Raises GrassWriteError naming ``what`` (e.g.
    ``--out``) and the path; missing folders are fine (writing creates them)."""
    path = Path(path)
    name = f"{what} {path}" if what else str(path)
    if not folder and path.is_dir():
        raise GrassWriteError(f"{name} is a folder: name the file to write in it")
    for p in (path, *path.parents) if folder else path.parents:
        if p.exists():
            if not p.is_dir():
                raise GrassWriteError(f"{name}: {p} is a file, not a folder")
            if writable and not os.access(p, os.W_OK | os.X_OK):
                raise GrassWriteError(f"{name}: {p} cannot be written to; name a place you may write")
            return


@contextmanager
def atomic_path(path: str | Path, suffix: str = ".tmp") -> Iterator[Path]:
    """Yield a temporary path (ending in ``suffix``, for writers that go by the extension) to
    write; on success it is flushed to disk and replaces ``path``. A file replaced keeps its
    permissions (a new one gets 0644 less umask); a symbolic link is written through, to the file
    it names. A refusal of the file system (read-only folder, disk full, …) becomes
    :class:`~core.errors.GrassWriteError`."""
    path = _target(path)
    mode = _mode(path)
    tmp = _temp(path, suffix)
    try:
        yield tmp
        os.chmod(tmp, mode)
        _sync(tmp)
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


@contextmanager
def atomic_paths(paths: list[str | Path], suffixes: list[str] | None = None) -> Iterator[list[Path]]:
    """Several files replaced together: yield one temporary path per target (ending in its
    suffix) to write; on success each replaces its target. If a write fails, no target changes;
    if a rename fails part-way, the targets already replaced get their old files back (or are
    removed when they had none), so the set is all old or all new."""
    suffixes = suffixes or [".tmp"] * len(paths)
    targets = [_target(p) for p in paths]
    temps: list[Path] = []
    backups: list[Path] = []
    try:
        for path, suffix in zip(targets, suffixes):
            temps.append(_temp(path, suffix))
        yield list(temps)
        done: list[tuple[Path, Path | None]] = []
        try:
            for path, tmp in zip(targets, temps):
                os.chmod(tmp, _mode(path))
                _sync(tmp)
            for path, tmp in zip(targets, temps):
                backup = None
                if path.is_file():
                    backup = _temp(path, ".old")
                    backups.append(backup)
                    shutil.copy2(path, backup)
                os.replace(tmp, path)
                done.append((path, backup))
        except OSError as e:
            stuck = []
            for path, backup in reversed(done):  # undo: the old files back
                try:
                    if backup is not None:
                        os.replace(backup, path)
                    else:
                        path.unlink(missing_ok=True)
                except OSError:
                    stuck.append((path, backup))
                    if backup is not None:
                        backups.remove(backup)  # the only copy of the old file left: kept
            where = targets[len(done)] if len(done) < len(targets) else targets[-1]
            state = ("the files are as they were" if not stuck else
                     "and " + ", ".join(f"{p.name} could not be restored" + (f" (its old content is in {b.name})"
                                                                               if b is not None else "")
                                        for p, b in stuck))
            raise GrassWriteError(f"{where}: could not be written ({e.strerror or e}); {state}") from None
    finally:
        for t in temps + backups:
            t.unlink(missing_ok=True)


class AtomicFolder:
    """A folder written whole or not at all: ``with AtomicFolder(parent, names) as f:`` fill
    ``f.stage`` (a hidden folder in ``parent``); on success it is renamed to the first of
    ``names`` that does not exist yet (``f.path``), on an error (or if every name is taken) it is
    removed, so nothing half-written is left."""

    def __init__(self, parent: str | Path, names):
        self.parent, self.names = Path(parent), list(names)
        self.stage: Path | None = None
        self.path: Path | None = None

    def __enter__(self) -> "AtomicFolder":
        try:
            self.parent.mkdir(parents=True, exist_ok=True)
            first = self.names[0] if self.names else "folder"
            self.stage = Path(tempfile.mkdtemp(prefix=_prefix(self.parent / first), dir=self.parent))
        except OSError as e:
            raise GrassWriteError(f"{self.parent}: cannot write here ({e.strerror or e})") from None
        return self

    def __exit__(self, etype, value, tb) -> None:
        try:
            if etype is None:
                self.stage.chmod(0o777 & ~_UMASK)  # (mkdtemp makes it private)
                for name in self.names:
                    target = self.parent / name
                    if target.exists():
                        continue
                    try:
                        self.stage.rename(target)  # fails rather than replaces if taken meanwhile
                    except OSError:
                        if target.exists():
                            continue
                        raise
                    self.path = target
                    return
                raise GrassWriteError(f"{self.parent}: {', '.join(self.names[:3])}"
                                      f"{' …' if len(self.names) > 3 else ''} already exist")
            if isinstance(value, OSError) and self.stage is not None and str(self.stage) in str(value):
                # a write into the hidden staging folder failed (a full disk): name the folder it
                # would have become (the first free name), not the staging one, which is removed now
                free = next((n for n in self.names if not (self.parent / n).exists()), self.names[0])
                raise GrassWriteError(str(value).replace(str(self.stage), str(self.parent / free))) from None
        except GrassWriteError:
            raise  # (already says what and where)
        except OSError as e:
            raise GrassWriteError(f"{self.parent}: the folder could not be written ({e.strerror or e})") from None
        finally:
            shutil.rmtree(self.stage, ignore_errors=True)
