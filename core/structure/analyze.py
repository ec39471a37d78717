"""The analysis a flat part list goes through: boxes, adjacency, symmetries.

The same path serves the procedural data set and a user's own segmented mesh; it never reads a
generator's ground truth.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..box import OrientedBox
from ..errors import GeometryError
from .adjacency import box_adjacency, mesh_adjacency
from .fitting import fit_boxes, surface_only, validate_mesh
from .surface import DEFAULT_SPACING, SampledParts
from .symmetry_detect import MAX_PARTS, DetectedSymmetry, Tolerance, detect_symmetries

#: the extent DEFAULT_SPACING is set for (the data set's normalised shapes)
REFERENCE_EXTENT = 1.4


@dataclass
class StructureAnalysis:
    boxes: list[OrientedBox]
    adjacency: list[tuple[int, int]]
    symmetries: list[DetectedSymmetry]


def _check_count(n: int) -> None:
    if n == 0:
        raise GeometryError("no parts to analyse")
    if n > MAX_PARTS:
        raise GeometryError(f"{n} parts: the analysis handles at most {MAX_PARTS} parts per shape")


def _spacing(meshes) -> float:
    """The surface-sample spacing for these parts: DEFAULT_SPACING at the data set's extent
    (1.4), in proportion at any other, so that a shape analyses the same at any scale (the
    tolerances are fractions of the extent too)."""
    v = np.concatenate([np.asarray(m.vertices, float) for m in meshes])
    extent = float(np.ptp(v, axis=0).max())
    ratio = extent / REFERENCE_EXTENT
    return DEFAULT_SPACING if not np.isfinite(ratio) or ratio <= 0 or abs(ratio - 1.0) < 1e-6 else DEFAULT_SPACING * ratio


def analyze_meshes(meshes, tol: Tolerance | None = None) -> StructureAnalysis:
    """Analyse part meshes (a list of trimesh.Trimesh, one per part)."""
    meshes = list(meshes)
    _check_count(len(meshes))
    for i, m in enumerate(meshes):
        validate_mesh(m, f"part {i}")
    meshes = [surface_only(m) for m in meshes]  # stray vertices neither sample, touch nor size a part
    boxes = fit_boxes(meshes)
    samples = SampledParts(meshes, _spacing(meshes))
    return StructureAnalysis(boxes, mesh_adjacency(samples), detect_symmetries(boxes, samples, tol))


def analyze_boxes(boxes: list[OrientedBox], tol: Tolerance | None = None) -> StructureAnalysis:
    """Analyse a box-only part layout (no surfaces), with loose tolerances by default."""
    boxes = list(boxes)
    _check_count(len(boxes))
    tol = tol or Tolerance.loose()
    return StructureAnalysis(boxes, box_adjacency(boxes), detect_symmetries(boxes, None, tol))
