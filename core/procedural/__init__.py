"""Procedural shape families: the project's own default data set.

``generate(category, index, seed)`` builds shape ``index`` of a category deterministically; the
sub-class is ``SUBCLASSES[category][index % len(...)]``. Each category module registers one
generator function per sub-class with :func:`register`.
"""
from __future__ import annotations

import importlib
from typing import Callable

import numpy as np

from .base import GeneratedShape, ShapeBuilder

#: Bump when any generator changes the shapes it makes for a seed (data sets record it).
GENERATOR_VERSION = 1

CATEGORIES = ("chair", "bike", "airplane", "excavator", "candelabra")
#: The paper's sizes (§7).
DEFAULT_COUNTS = {"chair": 500, "bike": 200, "airplane": 100, "excavator": 100, "candelabra": 100}
SUBCLASSES = {
    "chair": ("armchair", "folding", "swivel", "four-leg", "sofa"),
    "bike": ("motorcycle", "bicycle", "tricycle", "mountain-bike"),
    "airplane": ("jet", "straight-wing", "fighter", "delta-wing", "swept-wing"),
    "excavator": ("tracked", "wheeled", "backhoe"),
    "candelabra": ("with-arms", "without-arms", "two-level"),
}

_GENERATORS: dict[tuple[str, str], Callable[[np.random.Generator], ShapeBuilder]] = {}


def register(category: str, subclass: str):
    """Decorator: ``fn(rng) -> ShapeBuilder`` builds one shape of (category, subclass)."""
    if subclass not in SUBCLASSES.get(category, ()):
        raise ValueError(f"unknown sub-class {category}/{subclass}")

    def deco(fn):
        _GENERATORS[(category, subclass)] = fn
        return fn

    return deco


def _load(category: str) -> None:
    """Import the category's module, which registers its generators."""
    importlib.import_module(f"{__name__}.{category}")


def subclass_of(category: str, index: int) -> str:
    subs = SUBCLASSES[category]
    return subs[index % len(subs)]


def shape_rng(category: str, index: int, seed: int) -> np.random.Generator:
    return np.random.default_rng([int(seed), CATEGORIES.index(category), int(index)])


def generate(category: str, index: int, seed: int = 0) -> GeneratedShape:
    """Shape ``index`` of ``category`` for ``seed`` — the same every time."""
    if category not in SUBCLASSES:
        raise ValueError(f"unknown category {category!r}; choose from {', '.join(CATEGORIES)}")
    _load(category)
    sub = subclass_of(category, index)
    fn = _GENERATORS.get((category, sub))
    if fn is None:
        raise ValueError(f"no generator for {category}/{sub}")
    builder = fn(shape_rng(category, index, seed))
    shape = builder.finish()
    shape.params.update({"category": category, "index": int(index), "seed": int(seed),
                         "generator_version": GENERATOR_VERSION})
    return shape
