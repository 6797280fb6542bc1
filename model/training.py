"""Training sets of Section 4.1 and the training of the whole controller.

FAMNN1 (Figure 9(a)): ``n_famnn1`` random positions and orientations of the
vehicle in an obstacle-free square arena with the target at its centre.

FAMNN2 (Figure 9(b)): ``n_famnn2`` random obstacle configurations. Each draws
an obstacle class (balanced: every class the same number of times, in random
order), puts one small disc in each blocked direction's cone at a random
distance within sensor range, and reads the five sensors with the same sensor
model as navigation. The label is what the sensors detect; a draw whose
detection differs from the class asked for (a disc seen by two cones) is
drawn again, so that the labels stay balanced and always agree with the
readings.

Both labels come from :mod:`famnn.model.labels`, the rules that label online learning too.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from famnn.model.bundle import TrainedModel
from famnn.model.core import situations as S
from famnn.model.core.fixedpoint import FixedSpec
from famnn.model.core.params import WorldParams
from famnn.model.core.sensors import sense
from famnn.model.fixed import FixedModel
from famnn.model.labels import obstacle_label, target_label
from famnn.model.nn3 import NN3, TrialSchedule
from famnn.model.sfam import SFAM


@dataclass(frozen=True)
class TrainingConfig:
    """Every training choice, by name (paper values where the paper gives them)."""

    n_famnn1: int = 24
    n_famnn2: int = 150
    rho1: float = 0.4
    rho2: float = 0.25
    alpha: float = 1e-7
    beta: float = 1.0
    epsilon: float = 1e-4
    epochs: int = 1
    arena_m: float = 20.0
    obstacle_radius_m: tuple = (0.1, 0.5)
    balanced_famnn2: bool = True
    nn3_schedule: TrialSchedule = TrialSchedule()


def famnn1_training_set(rng, *, n, arena_m):
    """X_T (n, 5) and T labels (n,) from random poses around a central target."""
    half = arena_m / 2
    pos = rng.uniform(-half, half, size=(n, 2))
    heading = rng.uniform(0.0, 360.0, size=n)
    bearing = S.wrap_deg(np.degrees(np.arctan2(-pos[:, 1], -pos[:, 0])) - heading + 90.0)
    return S.temperature(bearing), target_label(bearing), bearing


def famnn2_configuration(rng, mask, *, world_params, radius_range):
    """One random configuration with the obstacle class ``mask``: (x_o, detected mask)."""
    blocked = S.mask_to_blocked(mask)
    R = world_params.sensor_range_m
    discs = []
    for k in np.flatnonzero(blocked):
        r = rng.uniform(*radius_range)
        # The reading is the free travel of the inflated vehicle: choose it uniformly.
        reading = rng.uniform(0.0, 1.0) * R
        dist = reading + r + world_params.sense_radius_m
        ang = np.radians(S.ACTION_DEG[k] + rng.uniform(-S.SENSOR_HALF_WIDTH_DEG, S.SENSOR_HALF_WIDTH_DEG))
        discs.append([dist * np.cos(ang), dist * np.sin(ang), r])
    # The vehicle at the origin facing +y (vehicle-frame bearings equal world angles), read by
    # the navigation sensor model; the target far away: no range gate in training.
    obs = sense(
        world_params,
        np.zeros((1, 2)),
        np.radians([90.0]),
        np.array([[0.0, 1e6]]),
        discs=np.array(discs, dtype=float).reshape(-1, 3),
    )
    x_o = obs.x_o[0]
    return x_o, int(obstacle_label(x_o))


def famnn2_training_set(rng, *, n, world_params, radius_range, balanced=True, max_tries=20_000):
    """X_O (n, 5) and O labels (n,), drawn as described in the module docstring."""
    if balanced:
        classes = np.resize(np.arange(1, S.N_OBSTACLE_CLASSES + 1), n)
        rng.shuffle(classes)
    else:
        classes = rng.integers(1, S.N_OBSTACLE_CLASSES + 1, size=n)
    X = np.empty((n, S.N_ACTIONS))
    for i, c in enumerate(classes):
        for _ in range(max_tries):
            x, got = famnn2_configuration(rng, int(c), world_params=world_params, radius_range=radius_range)
            if got == c:
                break
        else:
            raise RuntimeError(f"could not draw a configuration of obstacle class {c} in {max_tries} tries")
        X[i] = x
    return X, classes.astype(np.int64)


def train(*, seed: int, config: TrainingConfig | None = None, world_params=None, spec=None):
    """Train FAMNN1, FAMNN2 and NN3 as in Section 4.1. Returns (TrainedModel, training data).

    The model also carries its two integer versions at ``spec`` (default
    :class:`FixedSpec`): ``fixed["quantised"]``, the float model quantised, and
    ``fixed["trained"]``, SFAM trained again on the quantised training sets.
    """
    config = config or TrainingConfig()
    world_params = world_params or WorldParams()
    rng = np.random.default_rng(seed)
    X1, y1, _ = famnn1_training_set(rng, n=config.n_famnn1, arena_m=config.arena_m)
    X2, y2 = famnn2_training_set(
        rng,
        n=config.n_famnn2,
        world_params=world_params,
        radius_range=config.obstacle_radius_m,
        balanced=config.balanced_famnn2,
    )
    kw = dict(alpha=config.alpha, beta=config.beta, epsilon=config.epsilon)
    f1 = SFAM(rho=config.rho1, **kw).fit(X1, y1, epochs=config.epochs)
    f2 = SFAM(rho=config.rho2, **kw).fit(X2, y2, epochs=config.epochs)
    nn3 = NN3(beta=1.0, alpha=5.0, P1=7.0, P2=9.0, schedule=config.nn3_schedule).fit()
    cfg = asdict(config)
    model = TrainedModel(
        famnn1=f1,
        famnn2=f2,
        nn3=nn3,
        meta={"seed": seed, "training": cfg, "world": asdict(world_params)},
    )
    data = {"famnn1": (X1, y1), "famnn2": (X2, y2)}
    spec = spec or FixedSpec()
    model.fixed = {"quantised": FixedModel.quantised(model, spec), "trained": FixedModel.trained(model, data, spec)}
    return model, data


def training_config(model) -> TrainingConfig:
    """The :class:`TrainingConfig` ``model`` was trained with (from its ``meta``)."""
    cfg = dict(model.meta["training"])
    cfg["nn3_schedule"] = TrialSchedule(**cfg["nn3_schedule"])
    cfg["obstacle_radius_m"] = tuple(cfg["obstacle_radius_m"])
    return TrainingConfig(**cfg)


def training_data(model):
    """The training sets of ``model``, drawn again from its seed and configuration (deterministic)."""
    _, data = train(
        seed=model.meta["seed"], config=training_config(model), world_params=WorldParams(**model.meta["world"])
    )
    return data


def fixed_model_for(model, *, spec=None, source: str = "quantised"):
    """The integer model of ``model`` at ``spec`` (the stored one when it matches).

    ``source`` is "quantised" (the float model's weights quantised) or "trained" (SFAM trained
    again on the quantised training sets, drawn again from the model's seed).
    """
    stored = model.fixed.get(source)
    if stored is not None and (spec is None or stored.spec == spec):
        return stored
    spec = spec or FixedSpec()
    if source == "quantised":
        return FixedModel.quantised(model, spec)
    if source == "trained":
        return FixedModel.trained(model, training_data(model), spec)
    raise ValueError(f"fixed source must be one of {FixedModel.SOURCES}, not {source!r}")
