"""Where the shipped assets live (``assets/`` at the repository root, beside ``core``).

* ``default_dataset.npz`` — the procedural default data set, made by
  ``grass dataset make --out assets/default_dataset.npz`` (defaults: 1,000 shapes, 20
  hierarchies each, seed 0); the command reproduces it exactly;
* ``ae.pt`` — the pretrained autoencoder (see the README for the command that trains it);
* ``ae.geometry.pt`` — the part geometry networks for ``ae.pt`` (``grass train geometry``; a
  checkpoint's networks live beside it, see :func:`core.partgeom.network.geometry_path`).
"""
from __future__ import annotations

import os
from pathlib import Path

from .errors import GrassFormatError

ASSETS = Path(os.environ.get("GRASS_STUDIO_ASSETS", Path(__file__).resolve().parent.parent / "assets"))
DEFAULT_DATASET = ASSETS / "default_dataset.npz"
DEFAULT_MODEL = ASSETS / "ae.pt"
#: the part geometry networks (§6) trained for ``ae.pt``: ``grass train geometry``
DEFAULT_GEOMETRY = ASSETS / "ae.geometry.pt"


def default_dataset_path() -> Path:
    """The default data set's path; raises GrassFormatError with the command that makes it."""
    if not DEFAULT_DATASET.is_file():
        raise GrassFormatError(
            f"the default data set is missing; make it with: grass dataset make --out {DEFAULT_DATASET}",
            DEFAULT_DATASET)
    return DEFAULT_DATASET
