from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_CHAIRS = REPO.parent / "shared" / "data" / "grass_chairs"


@pytest.fixture(scope="session")
def grass_chairs() -> Path:
    """The shared real chairs (read in place, never copied into the repo)."""
    if not (SHARED_CHAIRS / "box_data.mat").is_file():
        pytest.skip(f"shared GRASS chairs not found at {SHARED_CHAIRS}")
    return SHARED_CHAIRS


@pytest.fixture(scope="session")
def chair_trees(grass_chairs):
    from core.formats import read_grass_folder

    return read_grass_folder(grass_chairs)
