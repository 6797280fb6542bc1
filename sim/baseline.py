"""A classical baseline: an artificial potential field on the same sensors.

It sees what the FAMNN controller sees (the rays of the five cones, the target
bearing and distance) and answers through the same :class:`Decision`, with a
continuous turn instead of one of five actions. Its T/O classes and
activations are not defined and are reported as 0.

Force in the vehicle frame: ``k_att * e_target`` plus, for every ray whose
free distance ``d`` is below the range ``R``,
``k_rep * (1/d - 1/R) / d**2`` pushing away along the ray. The vehicle turns
to the ray nearest the force direction among those that leave at least one
step free (at most ``max_turn_deg`` away from ahead); when none does, it
stops, like the FAMNN vehicle.
"""

from __future__ import annotations

import numpy as np

from famnn.model.controller import Decision
from famnn.model.core import situations as S
from famnn.model.core.sensors import Observation, cone_offsets_deg


class PotentialFieldController:
    def __init__(
        self, *, step_m: float, rays_per_sensor: int, k_att: float = 1.0, k_rep: float = 0.5, d_min: float = 0.05
    ):
        self.step_m, self.k_att, self.k_rep, self.d_min = step_m, k_att, k_rep, d_min
        offs = cone_offsets_deg(rays_per_sensor)
        self.ray_deg = (S.ACTION_DEG[:, None] + offs[None, :]).ravel()  # vehicle frame, 90 ahead

    def decide(self, obs: Observation) -> Decision:
        n = obs.x_t.shape[0]
        rays = obs.rays.reshape(n, -1)
        phi = np.radians(obs.target_bearing_deg)
        F = self.k_att * np.stack([np.cos(phi), np.sin(phi)], axis=1)
        th = np.radians(self.ray_deg)
        e = np.stack([np.cos(th), np.sin(th)], axis=1)  # (K, 2)
        d = np.maximum(rays, self.d_min)
        mag = np.where(rays < obs.range_m, self.k_rep * (1.0 / d - 1.0 / obs.range_m) / d**2, 0.0)
        F -= mag @ e
        want = np.degrees(np.arctan2(F[:, 1], F[:, 0]))
        gap = S.angle_gap_deg(self.ray_deg[None, :], want[:, None])
        ok = rays >= self.step_m + 1e-9
        gap = np.where(ok, gap, np.inf)
        k = np.argmin(gap, axis=1)
        stop = ~ok.any(axis=1)
        turn = np.where(stop, 0.0, self.ray_deg[k] - 90.0)
        z = np.zeros(n, dtype=np.int64)
        return Decision(
            t_class=z,
            o_class=z,
            activations=np.zeros((n, S.N_ACTIONS)),
            noise=np.zeros((n, S.N_ACTIONS)),
            action=np.where(stop, 0, 1 + np.clip(np.round((self.ray_deg[k] - 30) / 30), 0, 4).astype(int)),
            stop=stop,
            unfamiliar_t=np.zeros(n, bool),
            unfamiliar_o=np.zeros(n, bool),
            turn_deg=turn,
        )
