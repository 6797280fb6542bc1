import os
from pathlib import Path

import pytest

from famnn.model.training import train
from famnn.sim.studies.evaluate import navigation_observations

# The Verilator builds of the cocotb tests compile the model's C++ at -O1 (OPT_FAST) and Verilator's runtime
# at -O1 (OPT_GLOBAL), not verilated.mk's -Os: on famnn_nav at P = 4, n = 8 the build took 40 s of CPU against
# 57 s, and the run of its six scenarios 16 s against 17 s (docs/hil.md). OPT_SLOW (the constructors and the
# symbol table) stays unoptimised, as verilated.mk has it: -O1 there took minutes. Verilator's runtime objects,
# the same in every build folder, compile once (tests/hw/objcache.py). make reads variables from MAKEFLAGS as
# if given on its command line; famnn.hw.cosim adds its own. A MAKEFLAGS that sets OPT_FAST already is kept.
OBJCACHE = Path(__file__).parent / "hw" / "objcache.py"
if "OPT_FAST=" not in os.environ.get("MAKEFLAGS", ""):
    flags = f"OPT_FAST=-O1 OPT_GLOBAL=-O1 OBJCACHE={OBJCACHE}"
    os.environ["MAKEFLAGS"] = (os.environ.get("MAKEFLAGS", "") + " " + flags).strip()
os.environ.setdefault("FAMNN_OBJCACHE_DIR", str(Path(__file__).parents[1] / "build" / "verilator-objcache"))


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
