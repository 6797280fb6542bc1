"""The controller contract shared by every implementation (float, fixed, HDL).

The world hands a controller an :class:`~famnn.model.core.sensors.Observation`
(what the sensor model produces) and gets a :class:`Decision` back; it never
looks inside. Every backend computes the same fields, so traces from different
backends can be compared column by column.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Protocol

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


@dataclass(frozen=True)
class NavDecision:
    """Every intermediate of the decision for n inputs, in the numbers of the model that made it.

    The float model gives float activations and noise; the integer model the integers of the
    hardware (``A_int``, ``N_int``). The fields are those of famnn_nav's output payload, in its
    order (the payload spells ``A`` as ``a``).

    Attributes
    ----------
    action : (n,) int array, 1..5, or 0 where ``stop``.
    t_class : (n,) int array, FAMNN1's target class, 1..6.
    o_class : (n,) int array, 0 ("no obstacle") and 31 ("all blocked") gated before FAMNN2, else
        FAMNN2's class, 1..30.
    stop : (n,) bool array, True where every direction is blocked (``o_class == 31``).
    unfamiliar_t, unfamiliar_o : (n,) bool arrays, True where FAMNN1's (FAMNN2's) winner fails the
        baseline vigilance; ``unfamiliar_o`` is False where O is gated.
    A : (n, 5) array, the activations of eq. (1); 0 where ``stop``.
    noise : (n, 5) array, the noise ``N_i`` of eq. (1).
    """

    FLAGS: ClassVar[tuple[str, ...]] = ("stop", "unfamiliar_t", "unfamiliar_o")

    action: np.ndarray
    t_class: np.ndarray
    o_class: np.ndarray
    stop: np.ndarray
    unfamiliar_t: np.ndarray
    unfamiliar_o: np.ndarray
    A: np.ndarray
    noise: np.ndarray


def nav_decision(famnn1, famnn2, nn3, *, x_t, x_o, free, noise) -> NavDecision:
    """The decision of Section 3.3 for n inputs, by the float or by the integer model.

    Parameters
    ----------
    famnn1, famnn2 : SFAM or IntSFAM
        The target and the obstacle classifier; ``explain(X)`` gives ``labels`` and ``unfamiliar``.
    nn3 : NN3 or IntNN3
        ``activations(t_class, o_class, noise)`` gives eq. (1).
    x_t, x_o : (n, 5) arrays
        X_T and X_O as the classifiers take them: readings in [0, 1], or n-bit codes.
    free : (n, 5) bool array
        The readings that see nothing: 1.0, or the code ``Q``.
    noise : (n, 5) array
        ``N_i`` on (0, beta] (floats), or ``N_int`` (integers).

    Returns
    -------
    NavDecision

    Notes
    -----
    1. ``T = FAMNN1(X_T)``.
    2. O is gated (``gate_obstacles``): 0 where every reading is free, 31 where none is; only the
       other rows are presented to FAMNN2.
    3. ``A_i = g(U T + V O) N_i`` (eqs. 1, 2), with ``O = 0`` in the sum where gated; ``A = 0``
       where ``O = 31``, which stops the vehicle.
    4. ``action = argmax_i A_i + 1``, ties to the lowest index; 0 where stopped.
    """
    x_o = np.asarray(x_o)
    pt = famnn1.explain(x_t)
    gate = gate_obstacles(free)
    o_class = gate.copy()
    unfamiliar_o = np.zeros(len(gate), dtype=bool)
    todo = gate < 0
    if todo.any():
        po = famnn2.explain(x_o[todo])
        o_class[todo] = po.labels
        unfamiliar_o[todo] = po.unfamiliar
    stop = o_class == S.ALL_BLOCKED
    A = nn3.activations(pt.labels, np.where(stop, 0, o_class), noise)
    A[stop] = 0
    action = np.where(stop, 0, np.argmax(A, axis=1) + 1)
    return NavDecision(
        action=action,
        t_class=pt.labels,
        o_class=o_class,
        stop=stop,
        unfamiliar_t=pt.unfamiliar,
        unfamiliar_o=unfamiliar_o,
        A=A,
        noise=np.asarray(noise),
    )


def float_decision(model, x_t, x_o, noise) -> NavDecision:
    """:func:`nav_decision` by the float model (a :class:`famnn.model.bundle.TrainedModel`) on readings.

    A reading of exactly 1.0 is free: a cone that sees nothing reads 1.0 (:mod:`famnn.model.core.sensors`).
    """
    return nav_decision(
        model.famnn1, model.famnn2, model.nn3, x_t=x_t, x_o=x_o, free=np.asarray(x_o) >= 1.0, noise=noise
    )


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
        d = float_decision(self.model, obs.x_t, obs.x_o, self.noise.draw(obs.x_t.shape[0]))
        return Decision(
            t_class=d.t_class,
            o_class=d.o_class,
            activations=d.A,
            noise=d.noise,
            action=d.action,
            stop=d.stop,
            unfamiliar_t=d.unfamiliar_t,
            unfamiliar_o=d.unfamiliar_o,
            turn_deg=turn_for(d.action),
        )
