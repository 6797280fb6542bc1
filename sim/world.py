"""The continuous 2-D navigation world of Section 4.2.

State lives in arrays (positions, headings, statuses; obstacle tables), so that
one step is a handful of vectorised operations over all vehicles and a batch
of worlds can later be stacked along a leading axis.

Units: metres, steps and degrees. World angles are anticlockwise from +x; the
vehicle frame has 90 degrees straight ahead (Figure 1).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from famnn.model.core import geometry as G
from famnn.model.core import situations as S
from famnn.model.core.params import WorldParams
from famnn.model.core.sensors import Observation, readings

# Vehicle statuses (and final outcomes).
ACTIVE, REACHED, COLLISION, STOPPED, TIMEOUT = 0, 1, 2, 3, 4
OUTCOMES = {ACTIVE: "active", REACHED: "reached", COLLISION: "collision", STOPPED: "stopped", TIMEOUT: "timeout"}


@dataclass
class Obstacles:
    """Obstacle tables. Circles (C, 3): x, y, r. Segments (S, 4): ax, ay, bx, by.

    Oscillators move back and forth between ``osc_a`` and ``osc_b`` (K, 2) at
    ``osc_speed`` metres per step, starting at fraction ``osc_phase`` of the
    way (0 = at a, moving towards b); they are discs of ``osc_radius``.
    """

    circles: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    segments: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    osc_a: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    osc_b: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    osc_radius: np.ndarray = field(default_factory=lambda: np.zeros(0))
    osc_speed: np.ndarray = field(default_factory=lambda: np.zeros(0))
    osc_phase: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def oscillator_positions(self, step) -> np.ndarray:
        """Positions (K, 2) of the oscillators after ``step`` steps (triangle wave)."""
        if len(self.osc_a) == 0:
            return np.zeros((0, 2))
        L = np.linalg.norm(self.osc_b - self.osc_a, axis=1)
        Ls = np.maximum(L, 1e-12)
        s = np.mod(self.osc_phase * Ls + self.osc_speed * step, 2 * Ls)
        frac = np.where(s <= Ls, s, 2 * Ls - s) / Ls
        return self.osc_a + frac[:, None] * (self.osc_b - self.osc_a)


def rect_segments(x0, y0, x1, y1) -> np.ndarray:
    """The four sides (4, 4) of an axis-aligned rectangle."""
    return np.array([[x0, y0, x1, y0], [x1, y0, x1, y1], [x1, y1, x0, y1], [x0, y1, x0, y0]], dtype=float)


class World:
    """Vehicles, obstacles and the rules of one step.

    Parameters
    ----------
    obstacles : Obstacles
    starts, targets : (V, 2) arrays
    headings_deg : (V,) initial headings (world frame)
    controllers : one controller per vehicle
    params : WorldParams
    """

    def __init__(self, *, obstacles: Obstacles, starts, targets, headings_deg, controllers, params: WorldParams):
        self.params = params
        self.obstacles = obstacles
        self.pos = np.array(starts, dtype=float).reshape(-1, 2)
        self.target = np.array(targets, dtype=float).reshape(-1, 2)
        self.heading = np.radians(np.array(headings_deg, dtype=float).reshape(-1))
        n = len(self.pos)
        if not (len(self.target) == len(self.heading) == len(controllers) == n):
            raise ValueError(
                f"world needs one start, target, heading and controller per vehicle; got "
                f"{n}, {len(self.target)}, {len(self.heading)}, {len(controllers)}"
            )
        self.controllers = list(controllers)
        self.status = np.full(n, ACTIVE, dtype=np.int64)
        self.steps_taken = np.zeros(n, dtype=np.int64)
        self.path_length = np.zeros(n)
        self.blocked_run = np.zeros(n, dtype=np.int64)
        self.step_index = 0
        offs = np.linspace(-S.SENSOR_HALF_WIDTH_DEG, S.SENSOR_HALF_WIDTH_DEG, params.rays_per_sensor)
        # Ray angles in the vehicle frame, (5, R), relative to straight ahead.
        self._ray_rel = np.radians(S.ACTION_DEG[:, None] - 90.0 + offs[None, :])

    @property
    def n_vehicles(self) -> int:
        return len(self.pos)

    def present(self) -> np.ndarray:
        """Vehicles that are still obstacles for the others."""
        gone = (self.status == REACHED) if self.params.remove_reached else np.zeros(self.n_vehicles, bool)
        return ~gone

    # -- sensing ------------------------------------------------------------
    def sense(self, idx=None) -> Observation:
        """Sensor readings of the vehicles ``idx`` (default: all)."""
        p = self.params
        idx = np.arange(self.n_vehicles) if idx is None else np.asarray(idx)
        o = self.pos[idx]
        ang = self.heading[idx][:, None, None] + self._ray_rel[None]  # (n, 5, R)
        d = np.stack([np.cos(ang), np.sin(ang)], axis=-1)
        origin = np.broadcast_to(o[:, None, None, :], d.shape)
        rs = p.sense_radius_m
        ob = self.obstacles
        t = np.full(d.shape[:-1], np.inf)
        if len(ob.circles):
            t = np.minimum(t, G.ray_discs(origin, d, ob.circles[:, :2], ob.circles[:, 2] + rs).min(axis=-1))
        if len(ob.segments):
            t = np.minimum(t, G.ray_capsules(origin, d, ob.segments[:, :2], ob.segments[:, 2:], rs).min(axis=-1))
        if len(ob.osc_a):
            op = ob.oscillator_positions(self.step_index)
            t = np.minimum(t, G.ray_discs(origin, d, op, ob.osc_radius + rs).min(axis=-1))
        others = self.present()
        if self.n_vehicles > 1:
            tv = G.ray_discs(origin, d, self.pos, np.full(self.n_vehicles, p.vehicle_radius_m + rs))
            mask = others[None, :] & (np.arange(self.n_vehicles)[None, :] != idx[:, None])  # (n, V)
            tv = np.where(mask[:, None, None, :], tv, np.inf)
            t = np.minimum(t, tv.min(axis=-1))
        return readings(p, t, o, self.target[idx], self.heading[idx])

    # -- collisions ----------------------------------------------------------
    def clearance(self, pos=None, *, step=None) -> np.ndarray:
        """Signed gap (V,) between each vehicle's disc and the nearest obstacle or other vehicle."""
        p = self.params
        pos = self.pos if pos is None else pos
        step = self.step_index if step is None else step
        ob = self.obstacles
        gap = np.full(len(pos), np.inf)
        if len(ob.circles):
            dc = np.linalg.norm(pos[:, None, :] - ob.circles[None, :, :2], axis=-1) - ob.circles[None, :, 2]
            gap = np.minimum(gap, dc.min(axis=1))
        if len(ob.segments):
            gap = np.minimum(gap, G.point_segment_distance(pos, ob.segments[:, :2], ob.segments[:, 2:]).min(axis=1))
        if len(ob.osc_a):
            op = ob.oscillator_positions(step)
            do = np.linalg.norm(pos[:, None, :] - op[None], axis=-1) - ob.osc_radius[None]
            gap = np.minimum(gap, do.min(axis=1))
        gap = gap - p.vehicle_radius_m
        if len(pos) > 1:
            dv = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=-1) - 2 * p.vehicle_radius_m
            here = self.present()
            dv[:, ~here] = np.inf
            np.fill_diagonal(dv, np.inf)
            gap = np.minimum(gap, dv.min(axis=1))
        return gap

    # -- one step -------------------------------------------------------------
    def step(self):
        """Advance every active vehicle by one step. Returns (active idx, observation, decisions)."""
        p = self.params
        act = np.flatnonzero(self.status == ACTIVE)
        if len(act) == 0:
            return act, None, []
        obs = self.sense(act)
        decisions = []
        for k, v in enumerate(act):
            sub = Observation(
                x_t=obs.x_t[k : k + 1],
                x_o=obs.x_o[k : k + 1],
                rays=obs.rays[k : k + 1],
                target_bearing_deg=obs.target_bearing_deg[k : k + 1],
                target_distance_m=obs.target_distance_m[k : k + 1],
                range_m=obs.range_m,
            )
            decisions.append(self.controllers[v].decide(sub))
        stop = np.array([bool(dd.stop[0]) for dd in decisions])
        turn = np.array([float(dd.turn_deg[0]) for dd in decisions])
        mv = act[~stop]
        self.heading[mv] += np.radians(turn[~stop])
        self.pos[mv] += p.step_m * np.stack([np.cos(self.heading[mv]), np.sin(self.heading[mv])], axis=1)
        self.path_length[mv] += p.step_m
        self.blocked_run[mv] = 0
        st = act[stop]
        self.blocked_run[st] += 1
        if p.blocked_policy == "rotate":
            self.heading[st] += np.radians(p.rotate_deg)
        self.heading = np.mod(self.heading, 2 * np.pi)
        self.steps_taken[act] += 1
        self.step_index += 1
        self._settle(act)
        return act, obs, decisions

    def _settle(self, act):
        p = self.params
        gap = self.clearance()
        hit = act[gap[act] < 0.0]
        self.status[hit] = COLLISION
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
