"""Where the shipped assets live (``assets/`` at the repository root, beside ``core``).

* ``default_dataset.npz`` — the procedural default data set, made by
  ``grass dataset make --out assets/default_dataset.npz`` (defaults: 1,000 shapes, 20
  hierarchies each, seed 0); the command reproduces it exactly;
* ``ae.pt`` — the pretrained autoencoder, provisional (see the README for the command that
  trains it).
"""
from __future__ import annotations

import os
from pathlib import Path

from .errors import GrassFormatError

ASSETS = Path(os.environ.get("GRASS_STUDIO_ASSETS", Path(__file__).resolve().parent.parent / "assets"))
DEFAULT_DATASET = ASSETS / "default_dataset.npz"
DEFAULT_MODEL = ASSETS / "ae.pt"


def default_dataset_path() -> Path:
    """The default data set's path; raises GrassFormatError with the command that makes it."""
    if not DEFAULT_DATASET.is_file():
        raise GrassFormatError(
            f"the default data set is missing; make it with: grass dataset make --out {DEFAULT_DATASET}",
            DEFAULT_DATASET)
    return DEFAULT_DATASET
