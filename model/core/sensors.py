"""The sensor model's output: what the five ultrasonic cones and the target sensor give a controller.

The world frame has angles anticlockwise from +x; the vehicle frame has 90 degrees straight
ahead (Figure 1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from famnn.model.core import situations as S
from famnn.model.core.params import WorldParams


@dataclass
class Observation:
    """What the sensors give one or more vehicles (n rows).

    Attributes
    ----------
    x_t : (n, 5) temperature vector X_T in [0, 1].
    x_o : (n, 5) normalised distance vector X_O in [0, 1]; 1.0 means free.
    rays : (n, 5, R) free distance along each ray of each cone, in metres.
    target_bearing_deg : (n,) target bearing in the vehicle frame (90 = ahead).
    target_distance_m : (n,) distance to the target.
    range_m : the sensor range.
    """

    x_t: np.ndarray
    x_o: np.ndarray
    rays: np.ndarray
    target_bearing_deg: np.ndarray
    target_distance_m: np.ndarray
    range_m: float

    def row(self, k: int) -> Observation:
        """The observation of vehicle ``k`` alone (one row)."""
        return Observation(
            x_t=self.x_t[k : k + 1],
            x_o=self.x_o[k : k + 1],
            rays=self.rays[k : k + 1],
            target_bearing_deg=self.target_bearing_deg[k : k + 1],
            target_distance_m=self.target_distance_m[k : k + 1],
            range_m=self.range_m,
        )


def readings(p: WorldParams, t, pos, target, heading) -> Observation:
    """The Observation of vehicles at ``pos`` from their rays' free distances ``t`` (n, 5, R).

    Caps the rays at the sensor range, turns the nearest echo of each cone into
    X_O (1.0 when free or gated beyond the target), and the target bearing into X_T.
    """
    rays = np.minimum(t, p.sensor_range_m)
    near = rays.min(axis=-1)
    delta = target - pos
    dist = np.linalg.norm(delta, axis=1)
    gate = np.full(len(pos), p.sensor_range_m)
    if p.gate_at_target:
        gate = np.clip(dist, 2 * p.step_m + p.reach_radius_m, p.sensor_range_m)
    x_o = np.where(near < gate[:, None], p.detected_reading_max * near / p.sensor_range_m, 1.0)
    bearing = S.wrap_deg(np.degrees(np.arctan2(delta[:, 1], delta[:, 0]) - heading) + 90.0)
    return Observation(
        x_t=S.temperature(bearing),
        x_o=x_o,
        rays=rays,
        target_bearing_deg=bearing,
        target_distance_m=dist,
        range_m=p.sensor_range_m,
    )
