from __future__ import annotations

import pytest

from core.assets import DEFAULT_DATASET, DEFAULT_MODEL


@pytest.fixture(scope="session")
def shipped_ae():
    """The shipped autoencoder (whose codes make the SARF)."""
    import torch

    from core.model.train import load_model

    torch.set_num_threads(1)
    return load_model(DEFAULT_MODEL)[0]


@pytest.fixture(scope="session")
def few_shapes():
    """Every 50th shape of the default data set (20 shapes, every category), one hierarchy each."""
    from core.formats import load_dataset

    ds = load_dataset(DEFAULT_DATASET, max_hierarchies=1)
    ds.shapes = ds.shapes[::50]
    ds.name = "few"
    return ds


@pytest.fixture(scope="session")
def small_geometry(few_shapes, tmp_path_factory):
    """Part geometry networks really trained (16³ grids, a few epochs) for the shipped autoencoder
    on ``few_shapes``: (checkpoint path, figures)."""
    from core.partgeom.train import GeometryTrainConfig, train_geometry

    out = tmp_path_factory.mktemp("geometry") / "geometry.pt"
    res = train_geometry(DEFAULT_MODEL, few_shapes, GeometryTrainConfig(epochs=6, batch_size=16, resolution=16,
                                                                        validation_fraction=0.25, lr=2e-3), out)
    return out, res


@pytest.fixture(scope="session")
def few_shapes_path(few_shapes, tmp_path_factory):
    from core.formats import save_dataset

    p = tmp_path_factory.mktemp("few") / "few.npz"
    save_dataset(few_shapes, p)
    return p
