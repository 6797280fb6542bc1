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

import itertools
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from numba import njit

from famnn.model.controller import FloatController
from famnn.model.core import geometry as G
from famnn.model.core import kernels as K
from famnn.model.core import lfsr as L
from famnn.model.core.kernels import JIT
from famnn.model.core.sensors import Observation, free_distances_reference, readings_reference, sense
from famnn.model.fixed import FixedController
from famnn.model.training import fixed_model_for
from famnn.sim.motion import ACTIVE, COLLISION, OUTCOMES, REACHED, STOPPED, TIMEOUT, Vehicles
from famnn.sim.run import first_vehicle_lfsr_states, first_vehicle_seeds, lfsr_sources, noise_for
from famnn.sim.world import oscillator_positions

FAR = 1.0e6  # where the padding obstacles sit: far beyond any sensor range


class LFSRBank:
    """One 16-bit LFSR per world, advanced together: ``N = beta * (v + 1) / 2^bits`` as LFSRNoise.

    ``select(idx)`` names the worlds whose vehicles the next ``draw(len(idx))`` is for.

    Notes
    -----
    A decision takes ``5 bits`` shifts. The bank leaps them at once with the GF(2) masks of
    :func:`famnn.model.core.lfsr.leap_masks`: output bit ``k`` is the parity of ``state & outs[k]``
    and the next state's bit ``k`` the parity of ``state & next[k]``, so each world's stream is
    the one :class:`famnn.model.noise.LFSRNoise` gives it (tests/sim/test_batch.py).
    """

    def __init__(self, seeds, *, bits: int, beta: float = 1.0):
        seeds = np.asarray(seeds)
        if (
            seeds.dtype.kind in "iu"
            and seeds.ndim == 1
            and (seeds.size == 0 or (seeds.min() > 0 and seeds.max() <= L.MASK))
        ):
            self.state = seeds.astype(np.int64)
        else:  # check_seed names the first bad one
            self.state = np.array([L.check_seed(s) for s in seeds.tolist()], dtype=np.int64)
        self.bits, self.beta = bits, float(beta)
        outs, nxt = L.leap_masks(5 * bits)
        self._outs = np.array(outs, dtype=np.int64)  # (5 bits,)
        self._next = np.array(nxt, dtype=np.int64)  # (16,)
        self._idx = np.arange(len(self.state))

    def select(self, idx):
        self._idx = np.asarray(idx, dtype=np.int64)

    def draw_ints(self, n: int) -> np.ndarray:
        if n != len(self._idx):
            raise ValueError(f"draw for {n} vehicles, but {len(self._idx)} are selected")
        out = np.empty((n, 5), dtype=np.int64)
        _lfsr_draw(self.state, self._idx, self._outs, self._next, self.bits, out)
        return out

    def draw(self, n: int) -> np.ndarray:
        return self.beta * self.draw_ints(n) / float(1 << self.bits)


@njit(inline="always", **JIT)
def _parity(x):
    x = x ^ (x >> 8)
    x = x ^ (x >> 4)
    x = x ^ (x >> 2)
    x = x ^ (x >> 1)
    return x & 1


@njit(**JIT)
def _lfsr_draw(state, idx, outs, nxt, bits, out):
    """``N_int = v + 1`` (len(idx), 5) for the worlds ``idx``, whose states advance by one decision."""
    for j in range(len(idx)):
        s = state[idx[j]]
        for a in range(5):
            v = 0
            for b in range(bits):
                v = (v << 1) | _parity(s & outs[a * bits + b])
            out[j, a] = v + 1
        ns = 0
        for k in range(16):
            ns |= _parity(s & nxt[k]) << k
        state[idx[j]] = ns


class ReferenceLFSRBank(LFSRBank):
    """:class:`LFSRBank` in numpy (the arithmetic before the compiled kernel): the reference of the bench."""

    def draw_ints(self, n: int) -> np.ndarray:
        if n != len(self._idx):
            raise ValueError(f"draw for {n} vehicles, but {len(self._idx)} are selected")
        s = self.state[self._idx]
        bits = _np_parity(s[:, None] & self._outs[None, :]).reshape(n, 5, self.bits)
        self.state[self._idx] = (_np_parity(s[:, None] & self._next[None, :]) << np.arange(L.WIDTH)).sum(axis=1)
        return bits @ (1 << np.arange(self.bits - 1, -1, -1)).astype(np.int64) + 1


def _np_parity(x: np.ndarray) -> np.ndarray:
    x = x ^ (x >> 8)
    x = x ^ (x >> 4)
    x = x ^ (x >> 2)
    x = x ^ (x >> 1)
    return x & 1


class UniformBank:
    """One :class:`famnn.model.noise.UniformNoise` per world, drawn together: ``N = beta * (1 - u)``.

    World ``k`` draws from its own PCG64 generator, seeded as ``UniformNoise(seed=seeds[k])``,
    so it sees the stream a single run gives it. ``select(idx)`` as :class:`LFSRBank`.

    Notes
    -----
    A Generator's doubles are one per 64-bit output, in order, so ``random((B, 5))`` gives the
    rows that B calls of ``random((1, 5))`` give. Each world's doubles are drawn ``block``
    decisions at a time and handed out a row per decision.
    """

    def __init__(self, seeds, *, beta: float = 1.0, block: int = 64):
        self.beta = float(beta)
        self._rngs = [np.random.default_rng(int(s)) for s in seeds]
        self._block = int(block)
        self._buf = np.empty((len(self._rngs), self._block, 5))
        self._next = np.full(len(self._rngs), self._block, dtype=np.int64)  # all empty
        self._idx = np.arange(len(self._rngs))

    def select(self, idx):
        self._idx = np.asarray(idx, dtype=np.int64)

    def draw(self, n: int) -> np.ndarray:
        if n != len(self._idx):
            raise ValueError(f"draw for {n} vehicles, but {len(self._idx)} are selected")
        idx = self._idx
        for k in idx[self._next[idx] == self._block].tolist():
            self._buf[k] = self._rngs[k].random((self._block, 5))
            self._next[k] = 0
        u = self._buf[idx, self._next[idx]]
        self._next[idx] += 1
        return self.beta * (1.0 - u)


def _pad(arrays, width, fill):
    """Tables (W, k, width) from W arrays of up to k rows, padded with the row ``fill``."""
    arrays = [np.asarray(a, dtype=float).reshape(-1, width) for a in arrays]
    lengths = np.array([len(a) for a in arrays], dtype=np.int64)
    k = max(int(lengths.max(initial=0)), 1)
    out = np.empty((len(arrays), k, width))
    out[:] = np.asarray(fill, dtype=float)
    if lengths.sum():
        out[np.arange(k)[None, :] < lengths[:, None]] = np.concatenate(arrays)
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
        self.osc_r = _pad([o.osc_radius for o in obs], 1, [0.0])[..., 0]
        self.osc_speed = _pad([o.osc_speed for o in obs], 1, [0.0])[..., 0]
        self.osc_phase = _pad([o.osc_phase for o in obs], 1, [0.0])[..., 0]
        # Every world's discs, static circles then oscillators, as of step _disc_step.
        self._discs = np.concatenate([self.circles, np.zeros(self.osc_a.shape[:2] + (3,))], axis=1)
        self._discs[:, self.circles.shape[1] :, 2] = self.osc_r
        self._disc_step = None

    @property
    def n_worlds(self) -> int:
        return self.n_vehicles

    def disc_table(self, step) -> np.ndarray:
        """The discs (W, C + K, 3) of every world after ``step`` steps: static circles, then oscillators.

        One table, updated in place when ``step`` changes.
        """
        if self._disc_step != step:
            C = self.circles.shape[1]
            op = oscillator_positions(self.osc_a, self.osc_b, self.osc_speed, self.osc_phase, step)
            self._discs[:, C:, :2] = op
            self._disc_step = step
        return self._discs

    def discs(self, idx, step) -> np.ndarray:
        """The discs (n, C + K, 3) of worlds ``idx`` after ``step`` steps: static circles, then oscillators."""
        return self.disc_table(step)[idx]

    def sense(self, idx) -> Observation:
        """Readings of the vehicles of worlds ``idx``."""
        return sense(
            self.params,
            self.pos[idx],
            self.heading[idx],
            self.target[idx],
            discs=self.disc_table(self.step_index),
            segments=self.segments,
            rows=idx,
        )

    def clearance(self, idx, step) -> np.ndarray:
        """Signed gap (n,) between the vehicle of each world ``idx`` and its nearest obstacle."""
        gap = K.surface_distance(self.pos[idx], self.disc_table(step), self.segments, rows=idx)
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

    def run(self, *, steps: int | None = None) -> int:
        """Step until every world is done, or ``steps`` steps; return the vehicle-steps taken."""
        total = 0
        for _ in itertools.count() if steps is None else range(steps):
            act = self.step()
            if len(act) == 0:
                break
            total += len(act)
        return total

    def outcomes(self) -> list[str]:
        return [OUTCOMES[s] for s in self.status.tolist()]


class ReferenceBatchWorld(BatchWorld):
    """:class:`BatchWorld` stepped by the numpy reference arithmetic, with no compiled kernel.

    Sensing by :func:`famnn.model.core.sensors.free_distances_reference` and
    :func:`~famnn.model.core.sensors.readings_reference`, clearance by
    :func:`famnn.model.core.geometry.surface_distance` over each active world's gathered
    tables, and motion and outcomes in numpy, as the batch computed them before the kernels
    (:mod:`famnn.model.core.kernels`). It follows the same trajectories to the last bit
    (tests/sim/test_batch.py); ``famnn bench-nav`` times both in one run.
    """

    def discs(self, idx, step) -> np.ndarray:
        op = oscillator_positions(self.osc_a[idx], self.osc_b[idx], self.osc_speed[idx], self.osc_phase[idx], step)
        return np.concatenate([self.circles[idx], np.concatenate([op, self.osc_r[idx][..., None]], axis=-1)], axis=1)

    def sense(self, idx) -> Observation:
        p, pos, heading = self.params, self.pos[idx], self.heading[idx]
        t = free_distances_reference(
            p, pos, heading, discs=self.discs(idx, self.step_index), segments=self.segments[idx]
        )
        return readings_reference(p, t, pos, self.target[idx], heading)

    def clearance(self, idx, step) -> np.ndarray:
        gap = G.surface_distance(self.pos[idx], self.discs(idx, step), self.segments[idx])
        return gap - self.params.vehicle_radius_m

    def move(self, act, stop, turn_deg):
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
        p = self.params
        self.status[act[np.asarray(gap) < 0.0]] = COLLISION
        still = act[self.status[act] == ACTIVE]
        reached = still[np.linalg.norm(self.pos[still] - self.target[still], axis=1) <= p.reach_radius_m]
        self.status[reached] = REACHED
        still = act[self.status[act] == ACTIVE]
        self.status[still[self.blocked_run[still] >= p.stop_patience]] = STOPPED
        still = act[self.status[act] == ACTIVE]
        self.status[still[self.steps_taken[still] >= p.max_steps]] = TIMEOUT


class SplitBatch:
    """Batches of consecutive worlds, each stepped on its own thread: one batch of their worlds in all.

    Worlds never interact, so the parts need no barrier between them: each thread steps its
    part on its own, to the end (or ``steps`` steps), and world ``k`` follows the trajectory it
    follows in one batch, or alone. The compiled kernels release the GIL, so the parts run on
    separate cores while they are in them.

    Attributes
    ----------
    parts : the BatchWorlds, in world order.
    """

    def __init__(self, parts):
        self.parts = list(parts)

    @property
    def n_worlds(self) -> int:
        return sum(b.n_worlds for b in self.parts)

    def run(self, *, steps: int | None = None) -> int:
        """Step every part until its worlds are done, or ``steps`` steps; return the vehicle-steps taken."""
        if len(self.parts) == 1:
            return self.parts[0].run(steps=steps)
        with ThreadPoolExecutor(len(self.parts)) as pool:
            return sum(pool.map(lambda b: b.run(steps=steps), self.parts))

    def _cat(self, name):
        return np.concatenate([getattr(b, name) for b in self.parts])

    @property
    def status(self) -> np.ndarray:
        return self._cat("status")

    @property
    def steps_taken(self) -> np.ndarray:
        return self._cat("steps_taken")

    @property
    def path_length(self) -> np.ndarray:
        return self._cat("path_length")

    def outcomes(self) -> list[str]:
        return [o for b in self.parts for o in b.outcomes()]


def famnn_batch(
    model, scenarios, seeds, *, backend: str = "float", noise: str = "lfsr", threads: int = 1, reference: bool = False
):
    """The FAMNN controller over a batch of single-vehicle worlds, world ``k`` seeded ``seeds[k]``.

    World ``k`` gets the controller and the noise that ``make_controllers(model, n=1,
    seed=seeds[k], backend=backend, noise=noise)`` gives its single run, so it follows the same
    trajectory (tests/sim/test_batch.py).

    Parameters
    ----------
    backend : "float" or "fixed" (the integer model of ``fixed_model_for(model)``).
    noise : "lfsr" (every backend) or "uniform" (float only).
    threads : the worlds are cut into this many parts of consecutive worlds, each stepped on its
        own thread (:class:`SplitBatch`). 1: one BatchWorld.
    reference : True steps the worlds by the numpy reference arithmetic
        (:class:`ReferenceBatchWorld`, :class:`ReferenceLFSRBank`): the same trajectories, slower.

    Returns
    -------
    BatchWorld, or a SplitBatch of ``threads`` BatchWorlds.
    """
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ValueError(f"famnn_batch threads must be a positive integer, not {threads!r}")
    if not isinstance(reference, bool):
        raise TypeError(f"famnn_batch reference must be a bool, not {reference!r}")
    noise = noise_for(backend, noise)
    if backend == "hdl":
        raise ValueError("famnn_batch runs the float and fixed backends; the hdl backend steps world by world")
    scenarios, seeds = list(scenarios), np.asarray(seeds, dtype=np.int64)
    if len(seeds) != len(scenarios):
        raise ValueError(f"famnn_batch needs one seed per world; got {len(seeds)} for {len(scenarios)}")
    fixed = fixed_model_for(model) if (noise == "lfsr" or backend == "fixed") else None
    if noise == "lfsr" and reference:  # one run's sources per world, as the batch drew them before
        states = [lfsr_sources(1, int(s), bits=fixed.spec.noise_bits)[0].lfsr.state for s in seeds.tolist()]
    elif noise == "lfsr":
        states = first_vehicle_lfsr_states(seeds)

    def part(lo, hi):
        if noise == "uniform":
            bank = UniformBank(first_vehicle_seeds(seeds[lo:hi]), beta=model.nn3.beta)
        else:
            bank = (ReferenceLFSRBank if reference else LFSRBank)(
                states[lo:hi], bits=fixed.spec.noise_bits, beta=model.nn3.beta
            )
        ctrl = FloatController(model, noise=bank) if backend == "float" else FixedController(fixed, noise=bank)
        return (ReferenceBatchWorld if reference else BatchWorld)(scenarios[lo:hi], ctrl, noise=bank)

    if threads == 1:
        return part(0, len(scenarios))
    cuts = np.linspace(0, len(scenarios), threads + 1).round().astype(int)
    return SplitBatch([part(lo, hi) for lo, hi in zip(cuts[:-1], cuts[1:]) if hi > lo])
