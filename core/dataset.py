"""In-memory data sets: shapes with flat parts, labels, sub-classes and hierarchies."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .box import OrientedBox, boxes_from_array
from .errors import GeometryError
from .hierarchy import Hierarchy


@dataclass(eq=False)
class Shape:
    """One shape.

    name: unique within its data set; hierarchies: zero or more symmetry hierarchies over the
    shape (the first is the *primary* one); parts: (P, 12) flat part boxes of the segmentation,
    or None when the source has none; labels: one semantic label per part, or None;
    category / subclass: names or None; metadata: JSON-serialisable extras.
    """

    name: str
    hierarchies: list[Hierarchy] = field(default_factory=list)
    parts: np.ndarray | None = None
    labels: list[str] | None = None
    category: str | None = None
    subclass: str | None = None
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """GeometryError unless the name is text, category and sub-class text or None, and parts
        are valid (P, 12) boxes (finite, lengths ≥ 0, two independent axes) with one label each
        (also what saving checks again: a shape changed after it was made must still load)."""
        if not isinstance(self.name, str):
            raise GeometryError(f"a shape's name must be text, got {type(self.name).__name__} {self.name!r}")
        for what in ("category", "subclass"):
            v = getattr(self, what)
            if v is not None and not isinstance(v, str):
                raise GeometryError(f"shape {self.name!r}: its {what} must be text or None, got {v!r}")
        if self.parts is not None:
            p = np.asarray(self.parts, dtype=float)
            if p.ndim != 2 or p.shape[1] != 12:
                raise GeometryError(f"shape {self.name!r}: parts must have shape (P, 12), got {p.shape}")
            if not np.all(np.isfinite(p)):
                raise GeometryError(f"shape {self.name!r}: parts have non-finite values")
            try:
                boxes_from_array(p)
            except GeometryError as e:
                raise GeometryError(f"shape {self.name!r}: part {e}") from None
            self.parts = p
        if self.labels is not None:
            self.labels = [str(x) for x in self.labels]
            n = None if self.parts is None else len(self.parts)
            if n is not None and len(self.labels) != n:
                raise GeometryError(f"shape {self.name!r}: {len(self.labels)} labels for {n} parts")

    @property
    def hierarchy(self) -> Hierarchy | None:
        """The primary hierarchy, or None."""
        return self.hierarchies[0] if self.hierarchies else None

    def part_boxes(self) -> list[OrientedBox]:
        return [] if self.parts is None else boxes_from_array(self.parts)


@dataclass(eq=False)
class DataSet:
    """An ordered collection of shapes. ``extras`` holds named arrays that later formats add
    (meshes, codes, …); the native format stores and restores them untouched."""

    shapes: list[Shape]
    name: str = ""
    source: str | None = None
    metadata: dict[str, Any] = field(default_factory=dict)
    extras: dict[str, np.ndarray] = field(default_factory=dict)
    #: the content digest of ``source`` as it was read (:func:`core.digest.path_digest`; set by
    #: :func:`core.formats.load_dataset`): caches key the data set by it, not by the file as it is
    #: later, which may have been replaced or removed since. None for a data set made in memory.
    digest: str | None = field(default=None, compare=False, repr=False)

    def __len__(self) -> int:
        return len(self.shapes)

    def __getitem__(self, i: int) -> Shape:
        return self.shapes[i]

    def __iter__(self):
        return iter(self.shapes)

    def categories(self) -> dict[str, dict[str, int]]:
        """category → sub-class → count (``None`` names shown as "")."""
        out: dict[str, dict[str, int]] = {}
        for s in self.shapes:
            cat = out.setdefault(s.category or "", {})
            cat[s.subclass or ""] = cat.get(s.subclass or "", 0) + 1
        return out
