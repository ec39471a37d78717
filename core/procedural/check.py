"""Self-checks of a generated shape (used by generator tests and while writing generators)."""
from __future__ import annotations

import numpy as np

from ..structure.surface import SampledParts
from ..structure.synthesis import components
from .base import GeneratedShape

#: Parts the generator declares touching must intersect or touch (distance ≤ TOUCH);
#: every other pair must stay at least GAP apart, so that contact is never ambiguous.
TOUCH = 0.01
GAP = 0.03


def check_shape(shape: GeneratedShape) -> list[str]:
    """Problems with ``shape`` as a list of messages (empty when it is fine)."""
    problems = []
    for i, p in enumerate(shape.parts):
        if not p.mesh.is_watertight:
            problems.append(f"part {i} ({p.label}) is not watertight")
        if p.mesh.volume <= 0:
            problems.append(f"part {i} ({p.label}) has non-positive volume (inside out?)")
    v = np.concatenate([p.mesh.vertices for p in shape.parts])
    ext = v.max(axis=0) - v.min(axis=0)
    if abs(ext.max() - 1.4) > 1e-6:
        problems.append(f"longest extent {ext.max():.3f} is not 1.4")
    sp = SampledParts(shape.meshes)
    declared = set(shape.adjacency)
    for i, j in sp.candidate_pairs(GAP):
        d = sp.distance(i, j, upper=2 * GAP)
        if (i, j) in declared and d > TOUCH:
            problems.append(f"parts {i} ({shape.parts[i].label}) and {j} ({shape.parts[j].label}) are declared "
                            f"touching but {d:.3f} apart")
        if (i, j) not in declared and d < GAP:
            problems.append(f"parts {i} ({shape.parts[i].label}) and {j} ({shape.parts[j].label}) are {d:.3f} "
                            f"apart but not declared touching (touch, or keep ≥ {GAP})")
    far = [(i, j) for (i, j) in declared if (i, j) not in set(sp.candidate_pairs(GAP))]
    for i, j in far:
        problems.append(f"parts {i} and {j} are declared touching but far apart")
    if len(components(len(shape.parts), declared, shape.symmetries)) != 1:
        problems.append("parts do not form one component under adjacency ∪ symmetry")
    return problems
