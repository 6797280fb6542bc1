"""Many single-vehicle worlds advanced together: one vectorised step over all of them.

:class:`BatchWorld` holds W worlds, each with one vehicle and its own obstacles
(padded to common counts with far-away dummies that no ray or disc reaches).
One step senses every active vehicle at once, asks one controller for all of
their decisions in one call, and moves them. The sensing kernel
(:mod:`famnn.model.core.sensors`) and the rules of motion
(:class:`famnn.sim.motion.Vehicles`) are those of :class:`famnn.sim.world.World`,
so world ``k`` of a batch follows the same trajectory as the same world run
alone with the same noise (tested in ``tests/sim/test_batch.py``).

Noise: :class:`LFSRBank` is the hardware LFSR for every world at once, so the
float controller sees in batch exactly the stream a single run with
``noise="lfsr"`` would give that vehicle.
"""

from __future__ import annotations

import numpy as np

from famnn.model.controller import FloatController
from famnn.model.core import geometry as G
from famnn.model.core import lfsr as L
from famnn.model.core.sensors import Observation, sense
from famnn.model.fixed import FixedController
from famnn.sim.motion import Vehicles
from famnn.sim.run import lfsr_sources
from famnn.sim.world import oscillator_positions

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


class BatchWorld(Vehicles):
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
        super().__init__(
            starts=[sc.starts[0] for sc in scenarios],
            targets=[sc.targets[0] for sc in scenarios],
            headings_deg=[sc.headings_deg[0] for sc in scenarios],
            params=params,
        )
        self.controller, self.noise = controller, noise
        obs = [sc.obstacles for sc in scenarios]
        self.circles = _pad([o.circles for o in obs], 3, [FAR, FAR, 0.0])
        self.segments = _pad([o.segments for o in obs], 4, [FAR, FAR, FAR + 1.0, FAR])
        self.osc_a = _pad([o.osc_a for o in obs], 2, [FAR, FAR])
        self.osc_b = _pad([o.osc_b for o in obs], 2, [FAR, FAR])
        self.osc_r = _pad([o.osc_radius[:, None] for o in obs], 1, [0.0])[..., 0]
        self.osc_speed = _pad([o.osc_speed[:, None] for o in obs], 1, [0.0])[..., 0]
        self.osc_phase = _pad([o.osc_phase[:, None] for o in obs], 1, [0.0])[..., 0]

    @property
    def n_worlds(self) -> int:
        return self.n_vehicles

    def discs(self, idx, step) -> np.ndarray:
        """The discs (n, C + K, 3) of worlds ``idx`` after ``step`` steps: static circles, then oscillators."""
        op = oscillator_positions(self.osc_a[idx], self.osc_b[idx], self.osc_speed[idx], self.osc_phase[idx], step)
        return np.concatenate([self.circles[idx], np.concatenate([op, self.osc_r[idx][..., None]], axis=-1)], axis=1)

    def sense(self, idx) -> Observation:
        """Readings of the vehicles of worlds ``idx``."""
        return sense(
            self.params,
            self.pos[idx],
            self.heading[idx],
            self.target[idx],
            discs=self.discs(idx, self.step_index),
            segments=self.segments[idx],
        )

    def clearance(self, idx, step) -> np.ndarray:
        """Signed gap (n,) between the vehicle of each world ``idx`` and its nearest obstacle."""
        gap = G.surface_distance(self.pos[idx], self.discs(idx, step), self.segments[idx])
        return gap - self.params.vehicle_radius_m

    def step(self):
        """Advance every active world by one step; return the active indices."""
        act = self.active()
        if len(act) == 0:
            return act
        obs = self.sense(act)
        if self.noise is not None:
            self.noise.select(act)
        dec = self.controller.decide(obs)
        self.move(act, dec.stop, dec.turn_deg)
        self.settle(act, self.clearance(act, self.step_index))
        return act

    def run(self) -> int:
        """Step until every world is done; return the vehicle-steps taken."""
        total = 0
        while True:
            act = self.step()
            if len(act) == 0:
                return total
            total += len(act)


def famnn_batch(model, scenarios, seeds):
    """A BatchWorld of the float FAMNN controller with each world's LFSR noise (as make_controllers 'lfsr')."""
    bits = model.fixed["quantised"].spec.noise_bits if "quantised" in model.fixed else 8
    states = [lfsr_sources(1, s, bits=bits)[0].lfsr.state for s in seeds]
    bank = LFSRBank(states, bits=bits, beta=model.nn3.beta)
    return BatchWorld(scenarios, FloatController(model, noise=bank), noise=bank)


def fixed_batch(fixed, scenarios, seeds):
    """A BatchWorld of the integer controller ``fixed`` (a FixedModel) with each world's LFSR noise
    (as ``make_controllers(..., backend="fixed")`` gives a single run with the same seed)."""
    bits = fixed.spec.noise_bits
    bank = LFSRBank([lfsr_sources(1, s, bits=bits)[0].lfsr.state for s in seeds], bits=bits)
    return BatchWorld(scenarios, FixedController(fixed, noise=bank), noise=bank)
