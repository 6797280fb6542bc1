import pytest

from famnn.model.training import train
from famnn.sim.studies.evaluate import navigation_observations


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


@pytest.fixture(scope="session")
def nav_readings(model):
    """A recorded navigation trace of the default model: X_T and X_O readings, (400, 5) each."""
    obs = navigation_observations(model, n_steps=400, seed=7, params=model.world_params())
    return obs["X_T"][:400], obs["X_O"][:400]
