import pytest

from model.training import train


@pytest.fixture(scope="session")
def trained():
    """The default model (seed 0) and its training sets."""
    return train(seed=0)


@pytest.fixture(scope="session")
def model(trained):
    return trained[0]
