"""The rules of motion: how vehicles move, stop and end, for one world or a batch of worlds.

:class:`Vehicles` holds the state of n vehicles in arrays (positions, headings,
statuses, counters) and applies one step's decisions (:meth:`Vehicles.move`) and
the end-of-step rules (:meth:`Vehicles.settle`). :class:`famnn.sim.world.World`
and :class:`famnn.sim.batch.BatchWorld` are both made of it; they differ only in
how they sense and measure clearance.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from famnn.model.core.kernels import JIT
from famnn.model.core.params import WorldParams

# Vehicle statuses (and final outcomes).
ACTIVE, REACHED, COLLISION, STOPPED, TIMEOUT = 0, 1, 2, 3, 4
OUTCOMES = {ACTIVE: "active", REACHED: "reached", COLLISION: "collision", STOPPED: "stopped", TIMEOUT: "timeout"}


class Vehicles:
    """Positions, headings and statuses of n vehicles, and the rules of one step.

    Parameters
    ----------
    starts, targets : (n, 2) arrays
    headings_deg : (n,) initial headings (world frame, degrees)
    params : WorldParams
    """

    def __init__(self, *, starts, targets, headings_deg, params: WorldParams):
        self.params = params
        self.pos = np.array(starts, dtype=float).reshape(-1, 2)
        self.target = np.array(targets, dtype=float).reshape(-1, 2)
        self.heading = np.radians(np.array(headings_deg, dtype=float).reshape(-1))
        n = len(self.pos)
        self.status = np.full(n, ACTIVE, dtype=np.int64)
        self.steps_taken = np.zeros(n, dtype=np.int64)
        self.path_length = np.zeros(n)
        self.blocked_run = np.zeros(n, dtype=np.int64)
        self.step_index = 0

    @property
    def n_vehicles(self) -> int:
        return len(self.pos)

    def active(self) -> np.ndarray:
        """Indices of the vehicles still going."""
        return np.flatnonzero(self.status == ACTIVE)

    def move(self, act, stop, turn_deg):
        """Apply the decisions of the active vehicles ``act``: turn and step, or stop.

        A vehicle that does not stop turns by ``turn_deg`` and moves ``step_m`` along its new
        heading. One that stops stays where it is and counts a blocked step; under the
        "rotate" policy it also turns on the spot by ``rotate_deg``. Headings are kept in
        [0, 2 pi).
        """
        p = self.params
        _move(
            self.pos,
            self.heading,
            self.path_length,
            self.blocked_run,
            self.steps_taken,
            np.asarray(act, dtype=np.int64),
            np.asarray(stop, dtype=np.bool_),
            np.asarray(turn_deg, dtype=float),
            p.step_m,
            p.blocked_policy == "rotate",
            float(np.radians(p.rotate_deg)),
        )
        self.step_index += 1

    def settle(self, act, gap):
        """End the step of vehicles ``act`` given their clearance ``gap`` (len(act),), in this order.

        A negative gap is a collision; then a vehicle within ``reach_radius_m`` of its target has
        reached it; then one blocked for ``stop_patience`` steps has stopped; then one that has
        taken ``max_steps`` steps has timed out.
        """
        p = self.params
        _settle(
            self.status,
            self.pos,
            self.target,
            self.blocked_run,
            self.steps_taken,
            np.asarray(act, dtype=np.int64),
            np.asarray(gap, dtype=float),
            p.reach_radius_m,
            p.stop_patience,
            p.max_steps,
        )

    def done(self) -> bool:
        return not np.any(self.status == ACTIVE)

    def outcomes(self) -> list[str]:
        return [OUTCOMES[int(s)] for s in self.status]


@njit(**JIT)
def _move(pos, heading, path_length, blocked_run, steps_taken, act, stop, turn_deg, step_m, rotate, rotate_rad):
    """:meth:`Vehicles.move` for each vehicle ``act[j]`` (:func:`move_vehicle`)."""
    for j in range(len(act)):
        move_vehicle(
            pos,
            heading,
            path_length,
            blocked_run,
            steps_taken,
            act[j],
            stop[j],
            turn_deg[j],
            step_m,
            rotate,
            rotate_rad,
        )


@njit(inline="always", **JIT)
def move_vehicle(pos, heading, path_length, blocked_run, steps_taken, i, stop, turn_deg, step_m, rotate, rotate_rad):
    """Vehicle ``i`` stops (and maybe rotates) or turns by ``turn_deg`` and steps: heading, then position,
    then the counters. The one rule of motion of the project (:meth:`Vehicles.move`, the batched step)."""
    if stop:
        blocked_run[i] += 1
        if rotate:
            heading[i] = heading[i] + rotate_rad
    else:
        h = heading[i] + np.radians(turn_deg)
        heading[i] = h
        pos[i, 0] = pos[i, 0] + step_m * np.cos(h)
        pos[i, 1] = pos[i, 1] + step_m * np.sin(h)
        path_length[i] = path_length[i] + step_m
        blocked_run[i] = 0
    heading[i] = np.mod(heading[i], 2 * np.pi)
    steps_taken[i] += 1


@njit(**JIT)
def _settle(status, pos, target, blocked_run, steps_taken, act, gap, reach_radius, patience, max_steps):
    """:meth:`Vehicles.settle` for each vehicle ``act[j]`` (:func:`settle_vehicle`)."""
    for j in range(len(act)):
        settle_vehicle(status, pos, target, blocked_run, steps_taken, act[j], gap[j], reach_radius, patience, max_steps)


@njit(inline="always", **JIT)
def settle_vehicle(status, pos, target, blocked_run, steps_taken, i, gap, reach_radius, patience, max_steps):
    """The end of vehicle ``i``'s step: collision, reached, stopped, timeout, in that order (the one rule)."""
    if gap < 0.0:
        status[i] = COLLISION
    if status[i] != ACTIVE:
        return
    dx = pos[i, 0] - target[i, 0]
    dy = pos[i, 1] - target[i, 1]
    if np.sqrt(dx * dx + dy * dy) <= reach_radius:
        status[i] = REACHED
    elif blocked_run[i] >= patience:
        status[i] = STOPPED
    elif steps_taken[i] >= max_steps:
        status[i] = TIMEOUT
