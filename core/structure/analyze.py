"""The analysis a flat part list goes through: boxes, adjacency, symmetries.

The same path serves the procedural data set and a user's own segmented mesh; it never reads a
generator's ground truth.
"""
from __future__ import annotations

from dataclasses import dataclass

from ..box import OrientedBox
from ..errors import GeometryError
from .adjacency import box_adjacency, mesh_adjacency
from .fitting import fit_boxes, validate_mesh
from .surface import SampledParts
from .symmetry_detect import MAX_PARTS, DetectedSymmetry, Tolerance, detect_symmetries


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


def analyze_meshes(meshes, tol: Tolerance | None = None) -> StructureAnalysis:
    """Analyse part meshes (a list of trimesh.Trimesh, one per part)."""
    meshes = list(meshes)
    _check_count(len(meshes))
    for i, m in enumerate(meshes):
        validate_mesh(m, f"part {i}")
    boxes = fit_boxes(meshes)
    samples = SampledParts(meshes)
    return StructureAnalysis(boxes, mesh_adjacency(samples), detect_symmetries(boxes, samples, tol))


def analyze_boxes(boxes: list[OrientedBox], tol: Tolerance | None = None) -> StructureAnalysis:
    """Analyse a box-only part layout (no surfaces), with loose tolerances by default."""
    boxes = list(boxes)
    _check_count(len(boxes))
    tol = tol or Tolerance.loose()
    return StructureAnalysis(boxes, box_adjacency(boxes), detect_symmetries(boxes, None, tol))
