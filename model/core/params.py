"""The parameters of the world and of the sensor model, by name.

The sensor model is part of a trained model (FAMNN2 learns the readings it produces), so
these parameters are saved with it and training reads the sensors with them.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np


@dataclass(frozen=True)
class WorldParams:
    """Every open choice of the world, by name (defaults argued in docs/choices.md).

    Attributes
    ----------
    step_m : distance a vehicle moves per step (its speed times the step time).
    vehicle_radius_m : vehicles are discs of this radius.
    sensor_range_m : ultrasonic range; a direction reads 1.0 (free) when its
        cone holds nothing closer.
    clearance_m : extra margin added to the vehicle radius when sensing: a
        ray reports how far the vehicle's disc, plus this margin, could travel.
    rays_per_sensor : rays cast across each 30-degree cone.
    detected_reading_max : normalisation of X_O. An obstacle at free distance
        ``d < sensor_range_m`` reads ``detected_reading_max * d / sensor_range_m``;
        a cone with nothing in range reads exactly 1.0. The gap between the two
        keeps FAMNN2's classes apart (docs/choices.md has the measurement).
    gate_at_target : a vehicle ignores echoes from beyond its target: a cone
        counts as blocked only for an obstacle nearer than the target (but always
        within ``2 * step_m + reach_radius_m``). Without it, a target near a wall
        can never be approached, since the wall blocks every direction towards it.
    reach_radius_m : a vehicle whose centre is this close to its target has reached it.
    max_steps : a vehicle still going after this many steps has timed out.
    blocked_policy : what a vehicle does when all five directions are blocked:
        "stop" (the paper: it stops) or "rotate" (it stops, and turns on the spot by
        ``rotate_deg``, a way back out of a dead end, which the paper leaves open).
    rotate_deg : the on-the-spot turn of the "rotate" policy.
    stop_patience : consecutive blocked steps after which the outcome is "stopped".
    remove_reached : a vehicle that reached its target leaves the world (True)
        or stays there as an obstacle (False).
    """

    step_m: float = 0.2
    vehicle_radius_m: float = 0.2
    sensor_range_m: float = 2.0
    clearance_m: float = 0.15
    rays_per_sensor: int = 7
    detected_reading_max: float = 0.5
    reach_radius_m: float = 0.4
    gate_at_target: bool = True
    max_steps: int = 1000
    blocked_policy: str = "rotate"
    rotate_deg: float = 90.0
    stop_patience: int = 8
    remove_reached: bool = True

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "blocked_policy":
                if v not in ("stop", "rotate"):
                    raise ValueError(f"world blocked_policy must be 'stop' or 'rotate', not {v!r}")
            elif f.name in ("remove_reached", "gate_at_target"):
                if not isinstance(v, bool):
                    raise TypeError(f"world {f.name} must be a bool, not {v!r}")
            elif f.type in ("int", int):
                if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                    raise ValueError(f"world {f.name} must be a positive integer, not {v!r}")
            else:
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
                    raise TypeError(f"world {f.name} must be a real number, not {v!r}")
                if f.name == "detected_reading_max" and not 0 < v <= 1:
                    raise ValueError(f"world detected_reading_max must lie in (0, 1], not {v!r}")
                if f.name == "clearance_m":
                    if v < 0:
                        raise ValueError(f"world clearance_m must be >= 0, not {v!r}")
                elif f.name != "rotate_deg" and v <= 0:
                    raise ValueError(f"world {f.name} must be positive, not {v!r}")
        if self.sensor_range_m <= self.step_m:
            raise ValueError(
                f"world sensor_range_m ({self.sensor_range_m}) must exceed step_m ({self.step_m}):"
                " a vehicle must see at least one step ahead"
            )

    @property
    def sense_radius_m(self) -> float:
        return self.vehicle_radius_m + self.clearance_m
