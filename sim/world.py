"""The continuous 2-D navigation world of Section 4.2.

State lives in arrays (positions, headings, statuses; obstacle tables), so that
one step is a handful of vectorised operations over all vehicles. The sensing
kernel is :mod:`famnn.model.core.sensors`, the rules of motion are
:class:`famnn.sim.motion.Vehicles`; a world adds the obstacles, the other
vehicles as obstacles, and one controller per vehicle.

Units: metres, steps and degrees. World angles are anticlockwise from +x; the
vehicle frame has 90 degrees straight ahead (Figure 1).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from famnn.model.core import kernels as K
from famnn.model.core.params import WorldParams
from famnn.model.core.sensors import Observation, sense
from famnn.sim.motion import REACHED, Vehicles


def oscillator_positions(a, b, speed, phase, step) -> np.ndarray:
    """Positions (..., K, 2) after ``step`` steps of discs oscillating between ``a`` and ``b`` (..., K, 2).

    A triangle wave: ``speed`` metres per step, starting at fraction ``phase`` of the way
    (0 = at a, moving towards b).
    """
    L = np.linalg.norm(b - a, axis=-1)
    Ls = np.maximum(L, 1e-12)
    s = np.mod(phase * Ls + speed * step, 2 * Ls)
    frac = np.where(s <= Ls, s, 2 * Ls - s) / Ls
    return a + frac[..., None] * (b - a)


class OscillatorPaths:
    """:func:`oscillator_positions` of fixed oscillators at step after step, into a table, to the bit.

    The parts that do not depend on the step (``b - a``, the clamped lengths, ``2 Ls``, the start
    ``phase Ls``) are computed once, and each step's operations write into buffers kept from one
    step to the next: the same operations on the same doubles as :func:`oscillator_positions`,
    without its allocations. The batched step calls it every step for every world (issue 15).
    """

    def __init__(self, a, b, speed, phase):
        self.a = np.asarray(a, dtype=float)
        self.ab = np.asarray(b, dtype=float) - self.a
        self.Ls = np.maximum(np.linalg.norm(self.ab, axis=-1), 1e-12)
        self.two_Ls = 2 * self.Ls
        self.start = np.asarray(phase, dtype=float) * self.Ls
        self.speed = np.asarray(speed, dtype=float)
        self._s = np.empty_like(self.Ls)
        self._frac = np.empty_like(self.Ls)
        self._xy = np.empty_like(self.ab)

    def at_rows(self, step, rows) -> np.ndarray:
        """``oscillator_positions(a[rows], b[rows], speed[rows], phase[rows], step)``, to the bit."""
        Ls, two_Ls = self.Ls[rows], self.two_Ls[rows]
        s = np.mod(self.start[rows] + self.speed[rows] * step, two_Ls)
        frac = np.where(s <= Ls, s, two_Ls - s) / Ls
        return self.a[rows] + frac[..., None] * self.ab[rows]

    def into(self, step, out) -> None:
        """``out[...] = oscillator_positions(a, b, speed, phase, step)`` (out: (..., K, 2), a view may do)."""
        s, frac = self._s, self._frac
        np.multiply(self.speed, step, out=s)
        np.add(self.start, s, out=s)
        np.mod(s, self.two_Ls, out=s)
        np.subtract(self.two_Ls, s, out=frac)
        np.copyto(frac, s, where=s <= self.Ls)  # np.where(s <= Ls, s, 2 Ls - s)
        np.divide(frac, self.Ls, out=frac)
        np.multiply(frac[..., None], self.ab, out=self._xy)
        np.add(self.a, self._xy, out=out)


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
        return oscillator_positions(self.osc_a, self.osc_b, self.osc_speed, self.osc_phase, step)

    def discs(self, step) -> np.ndarray:
        """Every disc (C + K, 3) after ``step`` steps: the static circles, then the oscillators."""
        osc = np.concatenate([self.oscillator_positions(step), self.osc_radius[:, None]], axis=1)
        return np.concatenate([self.circles, osc])


def rect_segments(x0, y0, x1, y1) -> np.ndarray:
    """The four sides (4, 4) of an axis-aligned rectangle."""
    return np.array([[x0, y0, x1, y0], [x1, y0, x1, y1], [x1, y1, x0, y1], [x0, y1, x0, y0]], dtype=float)


class World(Vehicles):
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
        super().__init__(starts=starts, targets=targets, headings_deg=headings_deg, params=params)
        n = self.n_vehicles
        if not (len(self.target) == len(self.heading) == len(controllers) == n):
            raise ValueError(
                f"world needs one start, target, heading and controller per vehicle; got "
                f"{n}, {len(self.target)}, {len(self.heading)}, {len(controllers)}"
            )
        self.obstacles = obstacles
        self.controllers = list(controllers)

    def present(self) -> np.ndarray:
        """Vehicles that are still obstacles for the others."""
        gone = (self.status == REACHED) if self.params.remove_reached else np.zeros(self.n_vehicles, bool)
        return ~gone

    # -- sensing ------------------------------------------------------------
    def sense(self, idx=None) -> Observation:
        """Sensor readings of the vehicles ``idx`` (default: all)."""
        p = self.params
        idx = np.arange(self.n_vehicles) if idx is None else np.asarray(idx)
        discs = self.obstacles.discs(self.step_index)
        seen = np.ones((len(idx), len(discs)), dtype=bool)
        if self.n_vehicles > 1:
            # The other vehicles still in the world are discs too.
            others = self.present()[None, :] & (np.arange(self.n_vehicles)[None, :] != idx[:, None])  # (n, V)
            vehicles = np.concatenate([self.pos, np.full((self.n_vehicles, 1), p.vehicle_radius_m)], axis=1)
            discs = np.concatenate([discs, vehicles])
            seen = np.concatenate([seen, others], axis=1)
        return sense(
            p,
            self.pos[idx],
            self.heading[idx],
            self.target[idx],
            discs=discs,
            segments=self.obstacles.segments,
            present=seen,
        )

    # -- collisions ----------------------------------------------------------
    def clearance(self, pos=None, *, step=None) -> np.ndarray:
        """Signed gap (V,) between each vehicle's disc and the nearest obstacle or other vehicle."""
        p = self.params
        pos = self.pos if pos is None else pos
        step = self.step_index if step is None else step
        gap = K.surface_distance(pos, self.obstacles.discs(step), self.obstacles.segments) - p.vehicle_radius_m
        if len(pos) > 1:
            dv = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=-1) - 2 * p.vehicle_radius_m
            dv[:, ~self.present()] = np.inf
            np.fill_diagonal(dv, np.inf)
            gap = np.minimum(gap, dv.min(axis=1))
        return gap

    # -- one step -------------------------------------------------------------
    def step(self):
        """Advance every active vehicle by one step. Returns (active idx, observation, decisions)."""
        act = self.active()
        if len(act) == 0:
            return act, None, []
        obs = self.sense(act)
        decisions = [self.controllers[v].decide(obs.row(k)) for k, v in enumerate(act)]
        stop = np.array([bool(dd.stop[0]) for dd in decisions])
        turn = np.array([float(dd.turn_deg[0]) for dd in decisions])
        self.move(act, stop, turn)
        self.settle(act, self.clearance()[act])
        return act, obs, decisions
