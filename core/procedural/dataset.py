"""The default data set: procedural shapes analysed like a user's segmented meshes.

``make_dataset`` generates each shape, then runs exactly the analysis a segmented mesh goes
through (box fitting, adjacency, symmetry detection) and synthesises training hierarchies from
the *detected* structure; the generator's ground truth is stored beside it for evaluation only.
Part meshes are not stored: ``shape_meshes`` rebuilds them exactly from the recorded generator
parameters.
"""
from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor
from typing import Callable, Iterable

import numpy as np

from ..box import boxes_to_array
from ..dataset import DataSet, Shape
from ..errors import GrassError, HierarchyError
from ..structure.analyze import analyze_meshes
from ..structure.symmetry_detect import DetectedSymmetry
from ..structure.synthesis import synthesize_hierarchies, validate_hierarchy
from . import CATEGORIES, DEFAULT_COUNTS, GENERATOR_VERSION, SUBCLASSES, generate

DEFAULT_HIERARCHIES = 20
DEFAULT_SEED = 0
#: An expanded box must land within this fraction of the shape's extent of its part.
EXPANSION_TOLERANCE = 0.01
#: ... as an absolute distance for the default set's shapes (about 1.4 across): what every built
#: hierarchy is checked with, here and by ``grass dataset check``
HIERARCHY_TOLERANCE = EXPANSION_TOLERANCE * 1.4


class DatasetBuildError(GrassError):
    """A shape could not be analysed into valid hierarchies (it names the shape)."""


def shape_name(category: str, index: int) -> str:
    return f"{category}_{index:04d}"


def build_shape(category: str, index: int, seed: int, hierarchies: int, split_images: bool = False) -> Shape:
    """Generate, analyse and synthesise one shape (``split_images``: see
    :func:`core.structure.synthesis.merge_options`); raises DatasetBuildError naming it."""
    name = shape_name(category, index)
    g = generate(category, index, seed)
    try:
        a = analyze_meshes(g.meshes)
        hs = synthesize_hierarchies(a.boxes, a.adjacency, a.symmetries, hierarchies,
                                    seed=np.random.default_rng([seed, 7, CATEGORIES.index(category), index]),
                                    split_images=split_images)
        for h in hs:
            validate_hierarchy(h, a.boxes, HIERARCHY_TOLERANCE)
    except GrassError as e:
        raise DatasetBuildError(f"{name} ({g.subclass}): {e}") from None
    meta = {
        "generator": {"category": category, "index": int(index), "seed": int(seed), "version": GENERATOR_VERSION},
        "adjacency": [list(e) for e in a.adjacency],
        "symmetries": [s.to_json() for s in a.symmetries],
        "truth": g.truth_json(),
    }
    return Shape(name=name, hierarchies=hs, parts=boxes_to_array(a.boxes), labels=g.labels,
                 category=category, subclass=g.subclass, metadata=meta)


def _build_chunk(args) -> list[Shape]:
    jobs, seed, hierarchies, split_images = args
    return [build_shape(c, i, seed, hierarchies, split_images) for c, i in jobs]


def make_dataset(categories: Iterable[str] | None = None, per_category: int | dict | None = None,
                 hierarchies: int = DEFAULT_HIERARCHIES, seed: int = DEFAULT_SEED, workers: int | None = None,
                 progress: Callable[[int, int], None] | None = None, split_images: bool = False) -> DataSet:
    """Build a data set. ``per_category``: one count for all, a dict, or None for the paper's sizes;
    ``split_images``: how training hierarchies are synthesised (see
    :func:`core.structure.synthesis.merge_options`; off for the shipped data set)."""
    cats = list(categories or CATEGORIES)
    doubled = sorted({c for c in cats if cats.count(c) > 1})
    if doubled:  # the same shapes twice, under one name each: refused rather than written
        raise DatasetBuildError(f"category {', '.join(map(repr, doubled))} named more than once; name each category once")
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise DatasetBuildError(f"the seed must be a whole number ≥ 0, got {seed!r}")
    for c in cats:
        if c not in SUBCLASSES:
            raise DatasetBuildError(f"unknown category {c!r}; choose from {', '.join(CATEGORIES)}")
    if per_category is None:
        counts = {c: DEFAULT_COUNTS[c] for c in cats}
    elif isinstance(per_category, dict):
        unknown = sorted(set(per_category) - set(cats))
        if unknown:
            raise DatasetBuildError(f"counts given for {', '.join(map(repr, unknown))}, which is not among the "
                                    f"categories built ({', '.join(cats)})")
        counts = {c: int(per_category.get(c, DEFAULT_COUNTS[c])) for c in cats}
    else:
        counts = {c: int(per_category) for c in cats}
    if any(v < 0 for v in counts.values()) or hierarchies < 1:
        raise DatasetBuildError("counts must be ≥ 0 and hierarchies ≥ 1")
    if not any(counts.values()):
        raise DatasetBuildError("every count is 0: a data set needs at least one shape")
    jobs = [(c, i) for c in cats for i in range(counts[c])]
    workers = workers if workers is not None else min(os.cpu_count() or 1, 4)
    chunk = 25
    chunks = [(jobs[k:k + chunk], seed, hierarchies, bool(split_images)) for k in range(0, len(jobs), chunk)]
    shapes: list[Shape] = []
    if workers > 1 and len(chunks) > 1:
        with ProcessPoolExecutor(max_workers=workers) as ex:
            for part in ex.map(_build_chunk, chunks):
                shapes.extend(part)
                if progress:
                    progress(len(shapes), len(jobs))
    else:
        for ch in chunks:
            shapes.extend(_build_chunk(ch))
            if progress:
                progress(len(shapes), len(jobs))
    meta = {"generator_version": GENERATOR_VERSION, "seed": int(seed), "hierarchies_per_shape": int(hierarchies),
            "counts": counts, "kind": "procedural"}
    if split_images:  # recorded only when set, so the default build's metadata stays as shipped
        meta["split_images"] = True
    return DataSet(shapes=shapes, name="grass-studio-default" if counts == DEFAULT_COUNTS else "procedural",
                   metadata=meta)


def shape_meshes(shape: Shape):
    """Rebuild the part meshes of a procedural shape from its recorded generator parameters."""
    g = shape.metadata.get("generator")
    if not g:
        raise HierarchyError(f"{shape.name} has no generator parameters; its meshes are not stored")
    version = g.get("version") if isinstance(g, dict) else None
    if version != GENERATOR_VERSION:  # first: another version's record may have other fields
        raise DatasetBuildError(f"{shape.name} was made by generator version {version}, "
                                f"this GRASS Studio has {GENERATOR_VERSION}: regenerate the data set")
    try:
        category, index, seed = g["category"], int(g["index"]), int(g["seed"])
        if not isinstance(category, str):
            raise TypeError(f"category {category!r} is not a name")
    except (KeyError, TypeError, ValueError) as e:
        raise DatasetBuildError(f"{shape.name}: its generator record is malformed ({type(e).__name__}: {e}); "
                                "its boxes can be shown, its meshes not — regenerate the data set") from None
    try:
        return generate(category, index, seed).meshes
    except ValueError as e:  # an unknown category or sub-class
        raise DatasetBuildError(f"{shape.name}: {e}") from None


def detected_symmetries(shape: Shape) -> list[DetectedSymmetry]:
    n = None if shape.parts is None else len(shape.parts)
    return [DetectedSymmetry.from_json(d, n) for d in shape.metadata.get("symmetries", [])]
