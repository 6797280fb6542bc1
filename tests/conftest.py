import pytest

from famnn.model.training import train


@pytest.fixture(scope="session")
def trained():
    """The default model (seed 0) and its training sets."""
    return train(seed=0)


@pytest.fixture(scope="session")
def model(trained):
    return trained[0]


@pytest.fixture(scope="session")
def model_dir(model, tmp_path_factory):
    """The default model, saved: for commands and workers that load it from disk."""
    d = tmp_path_factory.mktemp("m")
    model.save(d)
    return d
