"""The controller contract shared by every implementation (float, fixed, HDL).

The world hands a controller an :class:`~famnn.model.core.sensors.Observation`
(what the sensor model produces) and gets a :class:`Decision` back; it never
looks inside. Every backend computes the same fields, so traces from different
backends can be compared column by column.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from famnn.model.core import situations as S
from famnn.model.core.sensors import Observation


@dataclass
class Decision:
    """A controller's answer for n vehicles, with every intermediate value.

    ``action`` is 1..5, or 0 when ``stop`` (all five directions blocked).
    ``o_class`` is 0 for "no obstacle" and 31 for "all blocked" (both gated
    before FAMNN2), else 1..30. ``turn_deg`` is the heading change the world
    applies: ``ACTION_DEG[action - 1] - 90``. ``raw`` holds backend-specific
    integers (the fixed and HDL backends' codes), or None.
    """

    t_class: np.ndarray
    o_class: np.ndarray
    activations: np.ndarray
    noise: np.ndarray
    action: np.ndarray
    stop: np.ndarray
    unfamiliar_t: np.ndarray
    unfamiliar_o: np.ndarray
    turn_deg: np.ndarray
    raw: dict | None = None


class Controller(Protocol):
    def decide(self, obs: Observation) -> Decision: ...


def gate_obstacles(x_o_free: np.ndarray) -> np.ndarray:
    """Gating class from a boolean free mask (n, 5): 0 all free, 31 all blocked, else -1."""
    free = np.asarray(x_o_free, dtype=bool)
    out = np.full(free.shape[0], -1, dtype=np.int64)
    out[free.all(axis=1)] = S.NO_OBSTACLE
    out[(~free).all(axis=1)] = S.ALL_BLOCKED
    return out


def turn_for(action: np.ndarray) -> np.ndarray:
    action = np.asarray(action)
    turn = np.zeros(action.shape, dtype=float)
    moving = action > 0
    turn[moving] = S.ACTION_DEG[action[moving] - 1] - 90.0
    return turn


class FloatController:
    """The float reference: FAMNN1, FAMNN2 and NN3 in double precision.

    Parameters
    ----------
    model : famnn.model.bundle.TrainedModel
    noise : a noise source (see :mod:`famnn.model.noise`), owned by this controller.
    """

    def __init__(self, model, *, noise):
        self.model = model
        self.noise = noise

    def decide(self, obs: Observation) -> Decision:
        m = self.model
        n = obs.x_t.shape[0]
        pt = m.famnn1.explain(obs.x_t)
        gate = gate_obstacles(obs.x_o >= 1.0)
        o_class = gate.copy()
        unfamiliar_o = np.zeros(n, dtype=bool)
        todo = gate < 0
        if todo.any():
            po = m.famnn2.explain(obs.x_o[todo])
            o_class[todo] = po.labels
            unfamiliar_o[todo] = po.unfamiliar
        noise = self.noise.draw(n)
        stop = o_class == S.ALL_BLOCKED
        A = m.nn3.activations(pt.labels, np.where(stop, 0, o_class), noise)
        A[stop] = 0.0
        action = np.where(stop, 0, m.nn3.decide(A))
        return Decision(
            t_class=pt.labels,
            o_class=o_class,
            activations=A,
            noise=noise,
            action=action,
            stop=stop,
            unfamiliar_t=pt.unfamiliar,
            unfamiliar_o=unfamiliar_o,
            turn_deg=turn_for(action),
        )
