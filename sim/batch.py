"""Many single-vehicle worlds advanced together: one vectorised step over all of them.

:class:`BatchWorld` holds W worlds, each with one vehicle and its own obstacles
(padded to common counts with far-away dummies that no ray or disc reaches).
One step senses every active vehicle at once, asks one controller for all of
their decisions in one call, and moves them. The rules are those of
:class:`famnn.sim.world.World` for a single vehicle, and world ``k`` of a batch
follows the same trajectory as the same world run alone with the same noise
(tested in ``tests/sim/test_batch.py``).

Noise: :class:`LFSRBank` is the hardware LFSR for every world at once, so the
float controller sees in batch exactly the stream a single run with
``noise="lfsr"`` would give that vehicle.
"""

from __future__ import annotations

import numpy as np

from famnn.model.controller import FloatController
from famnn.model.core import geometry as G
from famnn.model.core import lfsr as L
from famnn.model.core import situations as S
from famnn.model.core.sensors import Observation, readings
from famnn.sim.run import lfsr_sources
from famnn.sim.world import ACTIVE, COLLISION, OUTCOMES, REACHED, STOPPED, TIMEOUT

FAR = 1.0e6  # where the padding obstacles sit: far beyond any sensor range


def _parity(x: np.ndarray) -> np.ndarray:
    x = x ^ (x >> 8)
    x = x ^ (x >> 4)
    x = x ^ (x >> 2)
    x = x ^ (x >> 1)
    return x & 1


class LFSRBank:
    """One 16-bit LFSR per world, advanced together: ``N = beta * (v + 1) / 2^bits`` as LFSRNoise.

    ``select(idx)`` names the worlds whose vehicles the next ``draw(len(idx))`` is for.
    """

    def __init__(self, seeds, *, bits: int, beta: float = 1.0):
        self.state = np.array([L.check_seed(int(s)) for s in seeds], dtype=np.int64)
        self.bits, self.beta = bits, float(beta)
        outs, nxt = L.leap_masks(5 * bits)
        self._outs = np.array(outs, dtype=np.int64)  # (5 bits,)
        self._next = np.array(nxt, dtype=np.int64)  # (16,)
        self._weights = (1 << np.arange(bits - 1, -1, -1)).astype(np.int64)
        self._idx = np.arange(len(self.state))

    def select(self, idx):
        self._idx = np.asarray(idx)

    def draw_ints(self, n: int) -> np.ndarray:
        if n != len(self._idx):
            raise ValueError(f"draw for {n} vehicles, but {len(self._idx)} are selected")
        s = self.state[self._idx]
        bits = _parity(s[:, None] & self._outs[None, :]).reshape(n, 5, self.bits)
        self.state[self._idx] = (_parity(s[:, None] & self._next[None, :]) << np.arange(L.WIDTH)).sum(axis=1)
        return bits @ self._weights + 1

    def draw(self, n: int) -> np.ndarray:
        return self.beta * self.draw_ints(n) / float(1 << self.bits)


def _pad(arrays, width, fill):
    k = max((len(a) for a in arrays), default=0)
    out = np.tile(np.asarray(fill, dtype=float), (len(arrays), max(k, 1), 1)).reshape(len(arrays), max(k, 1), width)
    for i, a in enumerate(arrays):
        if len(a):
            out[i, : len(a)] = np.asarray(a, dtype=float).reshape(-1, width)
    return out


def ray_capsules_batched(o, d, a, b, r):
    """:func:`famnn.model.core.geometry.ray_capsules` with per-world segments: o, d (W, 5, R, 2); a, b (W, S, 2)."""
    A, B = a[:, None, None], b[:, None, None]  # (W, 1, 1, S, 2)
    rr = np.full(A.shape[:-1], r)
    t_ends = np.minimum(G.ray_discs(o, d, A, rr), G.ray_discs(o, d, B, rr))
    ab = B - A
    Ln = np.linalg.norm(ab, axis=-1)
    u = ab / np.maximum(Ln, 1e-300)[..., None]
    n = np.stack([-u[..., 1], u[..., 0]], axis=-1)
    best = t_ends
    # Two-component dot products written out (the same products and sum as an einsum over c).
    dx, dy, ox, oy = d[..., 0:1], d[..., 1:2], o[..., 0:1], o[..., 1:2]
    nx, ny, ux, uy, ax, ay = n[..., 0], n[..., 1], u[..., 0], u[..., 1], A[..., 0], A[..., 1]
    denom_n = dx * nx + dy * ny
    on = ox * nx + oy * ny
    for sign in (1.0, -1.0):
        px, py = ax + sign * r * nx, ay + sign * r * ny
        num = (px * nx + py * ny) - on
        with np.errstate(divide="ignore", invalid="ignore"):
            t = num / denom_n
            hx, hy = ox + t * dx, oy + t * dy
            s = (hx - ax) * ux + (hy - ay) * uy
        ok = (t >= 0.0) & (s >= 0.0) & (s <= Ln) & np.isfinite(t)
        best = np.minimum(best, np.where(ok, t, np.inf))
    inside = _point_segment_batched(o, A, B) <= r
    return np.where(inside, 0.0, best)


def _point_segment_batched(p, a, b):
    """Distance from points p (..., 2) to segments a, b broadcastable to (..., S, 2)."""
    ab = b - a
    L2 = np.maximum(np.einsum("...sc,...sc->...s", ab, ab), 1e-300)
    ap = p[..., None, :] - a
    s = np.clip(np.einsum("...sc,...sc->...s", ap, ab) / L2, 0.0, 1.0)
    closest = a + s[..., None] * ab
    return np.linalg.norm(p[..., None, :] - closest, axis=-1)


def _min_into(t, v, tp):
    """t[v[i]] = min(t[v[i]], tp[i]) for pairs sorted by vehicle ``v``."""
    starts = np.flatnonzero(np.r_[True, v[1:] != v[:-1]])
    rows = v[starts]
    t[rows] = np.minimum(t[rows], np.minimum.reduceat(tp, starts, axis=0))


class BatchWorld:
    """W single-vehicle scenarios (the same WorldParams) stepped together with one controller."""

    def __init__(self, scenarios, controller, *, noise: LFSRBank | None = None):
        if not scenarios:
            raise ValueError("a batch needs at least one world")
        params = scenarios[0].params
        for sc in scenarios:
            if sc.n_vehicles != 1:
                raise ValueError(f"{sc.name}: a batch world has one vehicle, not {sc.n_vehicles}")
            if sc.params != params:
                raise ValueError(f"{sc.name}: every world of a batch must share the same WorldParams")
        self.params, self.controller, self.noise = params, controller, noise
        W = len(scenarios)
        obs = [sc.obstacles for sc in scenarios]
        self.circles = _pad([o.circles for o in obs], 3, [FAR, FAR, 0.0])
        self.segments = _pad([o.segments for o in obs], 4, [FAR, FAR, FAR + 1.0, FAR])
        self.osc_a = _pad([o.osc_a for o in obs], 2, [FAR, FAR])
        self.osc_b = _pad([o.osc_b for o in obs], 2, [FAR, FAR])
        self.osc_r = _pad([o.osc_radius[:, None] for o in obs], 1, [0.0])[..., 0]
        self.osc_speed = _pad([o.osc_speed[:, None] for o in obs], 1, [0.0])[..., 0]
        self.osc_phase = _pad([o.osc_phase[:, None] for o in obs], 1, [0.0])[..., 0]
        self.pos = np.array([sc.starts[0] for sc in scenarios], dtype=float)
        self.target = np.array([sc.targets[0] for sc in scenarios], dtype=float)
        self.heading = np.radians(np.array([sc.headings_deg[0] for sc in scenarios], dtype=float))
        self.status = np.full(W, ACTIVE, dtype=np.int64)
        self.steps_taken = np.zeros(W, dtype=np.int64)
        self.path_length = np.zeros(W)
        self.blocked_run = np.zeros(W, dtype=np.int64)
        self.step_index = 0
        offs = np.linspace(-S.SENSOR_HALF_WIDTH_DEG, S.SENSOR_HALF_WIDTH_DEG, params.rays_per_sensor)
        self._ray_rel = np.radians(S.ACTION_DEG[:, None] - 90.0 + offs[None, :])

    @property
    def n_worlds(self) -> int:
        return len(self.pos)

    def oscillator_positions(self, idx, step):
        a, b = self.osc_a[idx], self.osc_b[idx]
        Ln = np.linalg.norm(b - a, axis=-1)
        Ls = np.maximum(Ln, 1e-12)
        s = np.mod(self.osc_phase[idx] * Ls + self.osc_speed[idx] * step, 2 * Ls)
        frac = np.where(s <= Ls, s, 2 * Ls - s) / Ls
        return a + frac[..., None] * (b - a)

    def sense(self, idx) -> Observation:
        """Readings of the vehicles of worlds ``idx``.

        Broad phase: an obstacle whose surface is farther than the sensor range
        cannot shorten a reading (readings are capped at the range), so rays are
        cast only for the (vehicle, obstacle) pairs within range, and each
        vehicle takes the minimum over its pairs. The narrow phase is the single
        world's arithmetic, so the readings are equal to the last bit.
        """
        p = self.params
        o = self.pos[idx]
        ang = self.heading[idx][:, None, None] + self._ray_rel[None]
        d = np.stack([np.cos(ang), np.sin(ang)], axis=-1)
        origin = np.broadcast_to(o[:, None, None, :], d.shape)
        rs = p.sense_radius_m
        reach = p.sensor_range_m + rs
        c = self.circles[idx]
        op = self.oscillator_positions(idx, self.step_index)
        discs = np.concatenate([c[..., :2], op], axis=1)  # (n, C + K, 2)
        radii = np.concatenate([c[..., 2], self.osc_r[idx]], axis=1) + rs
        surface = np.linalg.norm(discs - o[:, None, :], axis=-1) - radii
        t = np.full(d.shape[:-1], np.inf)
        v, k = np.nonzero(surface <= reach)  # the (vehicle, disc) pairs worth casting, by vehicle
        if len(v):
            tp = G.ray_discs(origin[v], d[v], discs[v, k][:, None, None, None], radii[v, k][:, None, None, None])
            _min_into(t, v, tp[..., 0])
        seg = self.segments[idx]
        ds = _point_segment_batched(o, seg[..., :2], seg[..., 2:]) - rs
        v, k = np.nonzero(ds <= reach)
        if len(v):
            s2 = seg[v, k][:, None]  # (P, 1, 4)
            tp = ray_capsules_batched(origin[v], d[v], s2[..., :2], s2[..., 2:], rs)
            _min_into(t, v, tp[..., 0])
        return readings(p, t, o, self.target[idx], self.heading[idx])

    def clearance(self, idx, step) -> np.ndarray:
        p = self.params
        pos = self.pos[idx]
        c = self.circles[idx]
        gap = (np.linalg.norm(pos[:, None, :] - c[..., :2], axis=-1) - c[..., 2]).min(axis=1)
        seg = self.segments[idx]
        gap = np.minimum(gap, _point_segment_batched(pos, seg[..., :2], seg[..., 2:]).min(axis=1))
        op = self.oscillator_positions(idx, step)
        gap = np.minimum(gap, (np.linalg.norm(pos[:, None, :] - op, axis=-1) - self.osc_r[idx]).min(axis=1))
        return gap - p.vehicle_radius_m

    def step(self):
        """Advance every active world by one step; return the active indices."""
        p = self.params
        act = np.flatnonzero(self.status == ACTIVE)
        if len(act) == 0:
            return act
        obs = self.sense(act)
        if self.noise is not None:
            self.noise.select(act)
        dec = self.controller.decide(obs)
        stop = np.asarray(dec.stop, dtype=bool)
        mv, st = act[~stop], act[stop]
        self.heading[mv] += np.radians(np.asarray(dec.turn_deg, dtype=float)[~stop])
        self.pos[mv] += p.step_m * np.stack([np.cos(self.heading[mv]), np.sin(self.heading[mv])], axis=1)
        self.path_length[mv] += p.step_m
        self.blocked_run[mv] = 0
        self.blocked_run[st] += 1
        if p.blocked_policy == "rotate":
            self.heading[st] += np.radians(p.rotate_deg)
        self.heading = np.mod(self.heading, 2 * np.pi)
        self.steps_taken[act] += 1
        self.step_index += 1
        gap = self.clearance(act, self.step_index)
        self.status[act[gap < 0.0]] = COLLISION
        still = act[self.status[act] == ACTIVE]
        reached = still[np.linalg.norm(self.pos[still] - self.target[still], axis=1) <= p.reach_radius_m]
        self.status[reached] = REACHED
        still = act[self.status[act] == ACTIVE]
        self.status[still[self.blocked_run[still] >= p.stop_patience]] = STOPPED
        still = act[self.status[act] == ACTIVE]
        self.status[still[self.steps_taken[still] >= p.max_steps]] = TIMEOUT
        return act

    def run(self) -> int:
        """Step until every world is done; return the vehicle-steps taken."""
        total = 0
        while True:
            act = self.step()
            if len(act) == 0:
                return total
            total += len(act)

    def outcomes(self) -> list[str]:
        return [OUTCOMES[int(s)] for s in self.status]


def famnn_batch(model, scenarios, seeds):
    """A BatchWorld of the float FAMNN controller with each world's LFSR noise (as make_controllers 'lfsr')."""
    bits = model.fixed["quantised"].spec.noise_bits if "quantised" in model.fixed else 8
    states = [lfsr_sources(1, s, bits=bits)[0].lfsr.state for s in seeds]
    bank = LFSRBank(states, bits=bits, beta=model.nn3.beta)
    return BatchWorld(scenarios, FloatController(model, noise=bank), noise=bank)
