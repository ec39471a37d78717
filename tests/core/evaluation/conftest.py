from __future__ import annotations

import pytest

from core.assets import DEFAULT_DATASET, DEFAULT_MODEL


@pytest.fixture(scope="session")
def ae_model():
    """The shipped pretrained autoencoder (a real model; whatever checkpoint is shipped)."""
    assert DEFAULT_MODEL.is_file(), f"the shipped model is missing: {DEFAULT_MODEL} (see the README for its command)"
    import torch

    from core.model.train import load_model

    torch.set_num_threads(1)
    return load_model(DEFAULT_MODEL)[0]


@pytest.fixture(scope="session")
def small_data(tmp_path_factory):
    """A small native data set: the first 6 shapes of each category of the default data set
    (sub-classes cycle, so at least two share one; labelled parts, stored adjacency and symmetries)."""
    assert DEFAULT_DATASET.is_file(), f"the shipped data set is missing: {DEFAULT_DATASET}"
    from core.formats import load_dataset, save_dataset

    ds = load_dataset(DEFAULT_DATASET, max_hierarchies=1)
    seen: dict[str, int] = {}
    keep = []
    for s in ds.shapes:
        if seen.get(s.category, 0) < 6:
            seen[s.category] = seen.get(s.category, 0) + 1
            keep.append(s)
    ds.shapes = keep
    path = tmp_path_factory.mktemp("evaldata") / "small.npz"
    save_dataset(ds, path)
    return path


@pytest.fixture(scope="session")
def small_scorer(small_data, tmp_path_factory):
    """A second real checkpoint (16-D codes, a few epochs on the small data set) to score the
    hierarchy search with."""
    from core.formats import load_dataset
    from core.model.config import ModelConfig, TrainConfig
    from core.model.train import Split, train

    ds = load_dataset(small_data)
    out = tmp_path_factory.mktemp("scorer")
    cfg = TrainConfig(model=ModelConfig(feature_size=16), epochs=4, batch_size=16, seed=1)
    train(ds, cfg, out, split=Split(list(range(len(ds))), []), progress=False)
    return out / "last.pt"
