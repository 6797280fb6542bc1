"""The rules of motion: how vehicles move, stop and end, for one world or a batch of worlds.

:class:`Vehicles` holds the state of n vehicles in arrays (positions, headings,
statuses, counters) and applies one step's decisions (:meth:`Vehicles.move`) and
the end-of-step rules (:meth:`Vehicles.settle`). :class:`famnn.sim.world.World`
and :class:`famnn.sim.batch.BatchWorld` are both made of it; they differ only in
how they sense and measure clearance.
"""

from __future__ import annotations

import numpy as np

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
        "rotate" policy it also turns on the spot by ``rotate_deg``.
        """
        p = self.params
        stop = np.asarray(stop, dtype=bool)
        mv, st = act[~stop], act[stop]
        self.heading[mv] += np.radians(np.asarray(turn_deg, dtype=float)[~stop])
        self.pos[mv] += p.step_m * np.stack([np.cos(self.heading[mv]), np.sin(self.heading[mv])], axis=1)
        self.path_length[mv] += p.step_m
        self.blocked_run[mv] = 0
        self.blocked_run[st] += 1
        if p.blocked_policy == "rotate":
            self.heading[st] += np.radians(p.rotate_deg)
        self.heading = np.mod(self.heading, 2 * np.pi)
        self.steps_taken[act] += 1
        self.step_index += 1

    def settle(self, act, gap):
        """End the step of vehicles ``act`` given their clearance ``gap`` (len(act),), in this order.

        A negative gap is a collision; then a vehicle within ``reach_radius_m`` of its target has
        reached it; then one blocked for ``stop_patience`` steps has stopped; then one that has
        taken ``max_steps`` steps has timed out.
        """
        p = self.params
        self.status[act[np.asarray(gap) < 0.0]] = COLLISION
        still = act[self.status[act] == ACTIVE]
        reached = still[np.linalg.norm(self.pos[still] - self.target[still], axis=1) <= p.reach_radius_m]
        self.status[reached] = REACHED
        still = act[self.status[act] == ACTIVE]
        self.status[still[self.blocked_run[still] >= p.stop_patience]] = STOPPED
        still = act[self.status[act] == ACTIVE]
        self.status[still[self.steps_taken[still] >= p.max_steps]] = TIMEOUT

    def done(self) -> bool:
        return not np.any(self.status == ACTIVE)

    def outcomes(self) -> list[str]:
        return [OUTCOMES[int(s)] for s in self.status]
