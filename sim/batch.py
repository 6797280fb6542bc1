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

import functools
import itertools
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from numba import njit

from famnn.model import kernels as SK
from famnn.model.controller import FloatController
from famnn.model.core import geometry as G
from famnn.model.core import kernels as K
from famnn.model.core import lfsr as L
from famnn.model.core import situations as S
from famnn.model.core.kernels import JIT
from famnn.model.core.sensors import Observation, free_distances_reference, ray_angles, readings_reference, sense
from famnn.model.fixed import FixedController
from famnn.model.training import fixed_model_for
from famnn.sim.motion import (
    ACTIVE,
    COLLISION,
    OUTCOMES,
    REACHED,
    STOPPED,
    TIMEOUT,
    Vehicles,
    move_vehicle,
    settle_vehicle,
)
from famnn.sim.run import first_vehicle_lfsr_states, first_vehicle_seeds, lfsr_sources, noise_for
from famnn.sim.world import OscillatorPaths, oscillator_positions

FAR = 1.0e6  # where the padding obstacles sit: far beyond any sensor range
TAIL_SHARE = 4  # the compiled step moves only the active worlds' oscillators once under 1 / TAIL_SHARE are left


class LFSRBank:
    """One 16-bit LFSR per world, advanced together: ``N = beta * (v + 1) / 2^bits`` as LFSRNoise.

    ``select(idx)`` names the worlds whose vehicles the next ``draw(len(idx))`` is for.

    Notes
    -----
    A decision takes ``5 bits`` shifts. The bank leaps them at once with the GF(2) masks of
    :func:`famnn.model.core.lfsr.leap_masks`: output bit ``k`` is the parity of ``state & outs[k]``
    and the next state's bit ``k`` the parity of ``state & next[k]``, so each world's stream is
    the one :class:`famnn.model.noise.LFSRNoise` gives it (tests/sim/test_batch.py). Each value
    and the next state are linear over GF(2) in the state's bits, so the compiled draw looks them
    up per byte of the state, ``f(s) = f(s & 0xFF) ^ f(s & 0xFF00)`` (:func:`leap_tables`): 12
    look-ups instead of ``5 bits + 16`` parities (issue 15).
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
        self._outs, self._next, self._leap = _leap(bits)
        self._idx = np.arange(len(self.state))

    def select(self, idx):
        self._idx = np.asarray(idx, dtype=np.int64)

    def draw_ints(self, n: int) -> np.ndarray:
        if n != len(self._idx):
            raise ValueError(f"draw for {n} vehicles, but {len(self._idx)} are selected")
        out = np.empty((n, 5), dtype=np.int64)
        _lfsr_draw(self.state, self._idx, self._leap, out)
        return out

    def draw(self, n: int) -> np.ndarray:
        return self.beta * self.draw_ints(n) / float(1 << self.bits)


@functools.cache
def _leap(bits: int):
    """The masks of :func:`famnn.model.core.lfsr.leap_masks` for one decision, and its :func:`leap_tables`."""
    outs, nxt = L.leap_masks(5 * bits)
    outs, nxt = np.array(outs, dtype=np.int64), np.array(nxt, dtype=np.int64)  # (5 bits,), (16,)
    tables = leap_tables(outs, nxt, bits)
    for a in (outs, nxt, tables):
        a.flags.writeable = False  # shared by every bank of these bits
    return outs, nxt, tables


def leap_tables(outs, nxt, bits: int) -> np.ndarray:
    """(2, 256, 6) int64: ``[h, x, a]`` is draw ``a`` (0..4: ``v``, 5: the next state) of the state ``x << 8 h``.

    Draw ``a`` of a state ``s`` is ``v_a = sum_b parity(s & outs[a bits + b]) 2^(bits - 1 - b)`` and the
    next state ``sum_k parity(s & next[k]) 2^k``: each is linear over GF(2) in the bits of ``s``, so
    for a 16-bit state it is ``T[0, s & 0xFF, a] ^ T[1, s >> 8, a]``.
    """
    basis = np.zeros((L.WIDTH, 6), dtype=np.int64)  # the draws of the state 1 << i
    for i in range(L.WIDTH):
        for a in range(5):
            for b in range(bits):
                basis[i, a] = (basis[i, a] << 1) | ((int(outs[a * bits + b]) >> i) & 1)
        basis[i, 5] = sum(((int(nxt[k]) >> i) & 1) << k for k in range(L.WIDTH))
    T = np.zeros((2, 256, 6), dtype=np.int64)
    for h in range(2):
        for x in range(1, 256):
            low = (x & -x).bit_length() - 1  # x's lowest set bit: x = (x with it cleared) ^ (1 << low)
            T[h, x] = T[h, x & (x - 1)] ^ basis[8 * h + low]
    return T


@njit(**JIT)
def _lfsr_draw(state, idx, leap, out):
    """``N_int = v + 1`` (len(idx), 5) for the worlds ``idx``, whose states advance by one decision."""
    for j in range(len(idx)):
        _lfsr_vehicle(state, idx[j], leap, out, j)


@njit(inline="always", **JIT)
def _lfsr_vehicle(state, i, leap, out, j):
    """World ``i``'s draw ``N_int`` into ``out[j]`` (5,), and its 16-bit state advanced by one decision."""
    s = state[i]
    lo = s & 0xFF
    hi = (s >> 8) & 0xFF
    for a in range(5):
        out[j, a] = (leap[0, lo, a] ^ leap[1, hi, a]) + 1
    state[i] = leap[0, lo, 5] ^ leap[1, hi, 5]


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


# -- one step of a batch in one compiled call ------------------------------------------------------
#
# The step of BatchWorld.step (sense, decide, move, clearance, settle) for the float and the fixed
# controller with LFSR noise, as one call per step. It is made of the project's one copy of each
# part: the ray caster and the readings (famnn.model.core.kernels.cast_vehicle, read_vehicle), the
# SFAM winner scan (famnn.model.kernels.explain), the LFSR leap (_lfsr_vehicle), the rules of
# motion (famnn.sim.motion.move_vehicle, settle_vehicle) and the clearance (surface_gap); only the
# glue between them (the gate, NN3's two columns and its argmax, the quantiser) is written here,
# with the operations of famnn.model.controller.nav_decision, NN3.activations and Quantiser.


@njit(inline="always", **JIT)
def _sense_all(act, atan, pos, heading, target, discs, segments, ray_rel, rs, reach, action_rad, rng, gate_lo, gated,
               detected_max, XT, XO):  # fmt: skip
    """X_T and X_O (n, 5) of the vehicles of worlds ``act``: the world's sense, vehicle by vehicle."""
    n_cones, R = ray_rel.shape
    nq = n_cones * R
    dx = np.empty(nq)
    dy = np.empty(nq)
    t = np.empty(nq)
    tb = np.empty((1, n_cones, R))
    rb = np.empty((1, n_cones, R))
    every = np.zeros((0, 0), dtype=np.bool_)
    for j in range(len(act)):
        i = act[j]
        K.cast_vehicle(pos[i, 0], pos[i, 1], heading[i], ray_rel, discs, i, every, 0, segments, i, rs, reach, dx, dy,
                       t, tb, 0)  # fmt: skip
        K.read_vehicle(tb, 0, pos[i, 0], pos[i, 1], target[i, 0], target[i, 1], heading[i], atan[j], action_rad, rng,
                       gate_lo, gated, detected_max, rb, 0, XO, XT, j)  # fmt: skip


@njit(inline="always", **JIT)
def _gate(row, free_code, XO, j):
    """``gate_obstacles`` of row ``j``: 0 every cone free, 31 none, -1 FAMNN2 decides."""
    nfree = 0
    for c in range(XO.shape[1]):
        if (XO[j, c] >= free_code) if row else (XO[j, c] == free_code):
            nfree += 1
    if nfree == XO.shape[1]:
        return 0
    if nfree == 0:
        return 31
    return -1


@njit(inline="always", **JIT)
def _finish(act, stop, turn, pos, heading, path_length, blocked_run, steps_taken, status, target, discs_next, segments,
            step_m, rotate, rotate_rad, vehicle_r, reach_r, patience, max_steps):  # fmt: skip
    """Move the vehicles of worlds ``act``, then settle each on its clearance after the move."""
    for j in range(len(act)):
        i = act[j]
        move_vehicle(pos, heading, path_length, blocked_run, steps_taken, i, stop[j], turn[j], step_m, rotate,
                     rotate_rad)  # fmt: skip
    for j in range(len(act)):
        i = act[j]
        gap = K.surface_gap(pos[i, 0], pos[i, 1], discs_next, i, segments, i) - vehicle_r
        settle_vehicle(status, pos, target, blocked_run, steps_taken, i, gap, reach_r, patience, max_steps)


@njit(inline="always", **JIT)
def _act(stop, A, action_deg, turn, action, j):
    """``action = argmax A + 1`` (first maximum) and the turn ``ACTION_DEG[action - 1] - 90``; 0 where stopped."""
    if stop:
        action[j] = 0
        turn[j] = 0.0
        return
    best = 0
    for a in range(1, A.shape[0]):
        if A[a] > A[best]:
            best = a
    action[j] = best + 1
    turn[j] = action_deg[best] - 90.0


@njit(**JIT)
def _float_step(act, atan, pos, heading, target, status, steps_taken, path_length, blocked_run, lfsr, discs,
                discs_next, segments, ray_rel, rs, reach, action_rad, rng, gate_lo, gated, detected_max, W1, N1, L1, R1,
                W2, N2, L2, R2, U, V, leap, bits, beta, action_deg, step_m, rotate, rotate_rad, vehicle_r,
                reach_r, patience, max_steps, o_class, action):  # fmt: skip
    """One step of the float controller (FloatController.decide) over worlds ``act``; ``o_class`` and
    ``action`` (n,) receive the decisions."""
    n = len(act)
    XT = np.empty((n, 5))
    XO = np.empty((n, 5))
    _sense_all(act, atan, pos, heading, target, discs, segments, ray_rel, rs, reach, action_rad, rng, gate_lo, gated,
               detected_max, XT, XO)  # fmt: skip
    t_class = SK.explain(XT, W1, N1, L1, R1, 1.0, False)[0]
    m = 0
    for j in range(n):
        o_class[j] = _gate(True, 1.0, XO, j)
        if o_class[j] < 0:
            m += 1
    todo = np.empty((m, 5))
    m = 0
    for j in range(n):
        if o_class[j] < 0:
            todo[m] = XO[j]
            m += 1
    lab = SK.explain(todo, W2, N2, L2, R2, 1.0, False)[0]
    noise = np.empty((1, 5), dtype=np.int64)
    A = np.empty(5)
    stop = np.empty(n, dtype=np.bool_)
    turn = np.empty(n)
    m = 0
    scale = float(1 << bits)
    for j in range(n):
        if o_class[j] < 0:
            o_class[j] = lab[m]
            m += 1
        _lfsr_vehicle(lfsr, act[j], leap, noise, 0)
        o = o_class[j]
        stop[j] = o == 31
        tc = t_class[j]
        for a in range(5):  # NN3.activations: g(U[:, T] + V[:, O]) N, a class without a column adds nothing
            x = U[a, tc - 1] if 1 <= tc <= U.shape[1] else 0.0
            if 1 <= o <= V.shape[1]:
                x = x + V[a, o - 1]
            A[a] = K._max(x, 0.0) * (beta * noise[0, a] / scale)
        _act(stop[j], A, action_deg, turn, action, j)
    _finish(act, stop, turn, pos, heading, path_length, blocked_run, steps_taken, status, target, discs_next, segments,
            step_m, rotate, rotate_rad, vehicle_r, reach_r, patience, max_steps)  # fmt: skip


@njit(inline="always", **JIT)
def _quantise(v, Q):
    """``Quantiser``: ``floor(clip(v, 0, 1) Q + 1/2)``, NaN to 0; returns (code, saturated)."""
    bad = not np.isfinite(v) or v < 0.0 or v > 1.0
    clean = 0.0 if v != v else min(max(v, 0.0), 1.0)
    return np.int64(np.floor(clean * Q + 0.5)), bad


@njit(**JIT)
def _fixed_step(act, atan, pos, heading, target, status, steps_taken, path_length, blocked_run, lfsr, discs,
                discs_next, segments, ray_rel, rs, reach, action_rad, rng, gate_lo, gated, detected_max, W1, N1, L1, R1,
                W2, N2, L2, R2, U, V, leap, bits, Q, action_deg, step_m, rotate, rotate_rad, vehicle_r, reach_r,
                patience, max_steps, o_class, action):  # fmt: skip
    """One step of the fixed controller (FixedController.decide) over worlds ``act``; ``o_class`` and
    ``action`` (n,) receive the decisions. Returns the readings the quantiser saturated."""
    n = len(act)
    XT = np.empty((n, 5))
    XO = np.empty((n, 5))
    _sense_all(act, atan, pos, heading, target, discs, segments, ray_rel, rs, reach, action_rad, rng, gate_lo, gated,
               detected_max, XT, XO)  # fmt: skip
    qt = np.empty((n, 5), dtype=np.int64)
    qo = np.empty((n, 5), dtype=np.int64)
    saturated = 0
    for j in range(n):
        for c in range(5):
            qt[j, c], bad = _quantise(XT[j, c], float(Q))
            saturated += bad
    for j in range(n):
        for c in range(5):
            qo[j, c], bad = _quantise(XO[j, c], float(Q))
            saturated += bad
    t_class = SK.explain(qt, W1, N1, L1, R1, Q, False)[0]
    m = 0
    for j in range(n):
        o_class[j] = _gate(False, Q, qo, j)
        if o_class[j] < 0:
            m += 1
    todo = np.empty((m, 5), dtype=np.int64)
    m = 0
    for j in range(n):
        if o_class[j] < 0:
            todo[m] = qo[j]
            m += 1
    lab = SK.explain(todo, W2, N2, L2, R2, Q, False)[0]
    noise = np.empty((1, 5), dtype=np.int64)
    A = np.empty(5, dtype=np.int64)
    stop = np.empty(n, dtype=np.bool_)
    turn = np.empty(n)
    m = 0
    for j in range(n):
        if o_class[j] < 0:
            o_class[j] = lab[m]
            m += 1
        _lfsr_vehicle(lfsr, act[j], leap, noise, 0)
        o = o_class[j]
        stop[j] = o == 31
        tc = t_class[j]
        for a in range(5):  # IntNN3.activations: relu(U[:, T] + V[:, O]) N_int
            x = U[a, tc - 1] if 1 <= tc <= U.shape[1] else 0
            if 1 <= o <= V.shape[1]:
                x = x + V[a, o - 1]
            A[a] = max(x, 0) * noise[0, a]
        _act(stop[j], A, action_deg, turn, action, j)
    _finish(act, stop, turn, pos, heading, path_length, blocked_run, steps_taken, status, target, discs_next, segments,
            step_m, rotate, rotate_rad, vehicle_r, reach_r, patience, max_steps)  # fmt: skip
    return saturated


def _pad(arrays, width, fill):
    """Tables (W, k, width) from W arrays of up to k rows, padded with the row ``fill``."""
    try:  # every world with the same count (the random worlds): one array, no padding
        same = np.array(arrays, dtype=float)
    except ValueError:  # ragged
        same = None
    if same is not None and same.ndim >= 2 and same.shape[1] > 0 and same[0].size == same.shape[1] * width:
        return same.reshape(len(same), -1, width)
    arrays = [np.asarray(a, dtype=float).reshape(-1, width) for a in arrays]
    lengths = np.array([len(a) for a in arrays], dtype=np.int64)
    k = max(int(lengths.max(initial=0)), 1)
    out = np.empty((len(arrays), k, width))
    out[:] = np.asarray(fill, dtype=float)
    if lengths.sum():
        out[np.arange(k)[None, :] < lengths[:, None]] = np.concatenate(arrays)
    return out


def _oscillator_table(name: str) -> property:
    """A BatchWorld attribute whose assignment drops the oscillators' paths and the disc table built from it."""
    key = "_" + name

    def get(self):
        return self.__dict__[key]

    def set_(self, value):
        self.__dict__[key] = value
        self._paths = None
        self._disc_step = self._rows_step = None

    return property(get, set_, doc=f"The oscillators' {name} table (W, K, ...).")


class BatchWorld(Vehicles):
    """W single-vehicle scenarios (the same WorldParams) stepped together with one controller."""

    def __init__(self, scenarios, controller, *, noise: LFSRBank | None = None):
        if not scenarios:
            raise ValueError("a batch needs at least one world")
        params = scenarios[0].params
        for sc in scenarios:
            if sc.n_vehicles != 1:
                raise ValueError(f"{sc.name}: a batch world has one vehicle, not {sc.n_vehicles}")
            if sc.params is not params and sc.params != params:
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
        # The compiled step's: the step at which _discs holds the discs of every world still active
        # (all of them when it equals _disc_step), and its second table, the discs after the step.
        self._rows_step = None
        self._discs_next = None
        self._tables = None  # the compiled step's arguments, or False where it does not apply

    @property
    def n_worlds(self) -> int:
        return self.n_vehicles

    # The oscillators' tables: assigning one recomputes their paths (_oscillators); change them by
    # assignment, not in place.
    osc_a, osc_b, osc_speed, osc_phase = (_oscillator_table(n) for n in ("osc_a", "osc_b", "osc_speed", "osc_phase"))

    def _oscillators(self) -> OscillatorPaths:
        if self._paths is None:
            self._paths = OscillatorPaths(self.osc_a, self.osc_b, self.osc_speed, self.osc_phase)
        return self._paths

    def disc_table(self, step) -> np.ndarray:
        """The discs (W, C + K, 3) of every world after ``step`` steps: static circles, then oscillators.

        One table, updated in place when ``step`` changes.
        """
        if self._disc_step != step:
            self._oscillators().into(step, self._discs[:, self.circles.shape[1] :, :2])
            self._disc_step = self._rows_step = step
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

    #: Step by :meth:`compiled_step` where it applies (False: always sense, decide and move in parts).
    one_call_step = True

    def step(self):
        """Advance every active world by one step; return the active indices.

        With the float or the fixed controller and its :class:`LFSRBank`, the whole step is one
        compiled call (:meth:`compiled_step`); any other controller or noise goes through
        ``sense``, ``controller.decide``, ``move`` and ``settle``. Both give the same bits
        (tests/sim/test_batch.py). The one-call step reads the controller's model (weights, norms,
        labels, NN3) at the batch's first step: a batch runs a frozen model (lifelong learning runs
        world by world, :func:`famnn.sim.run.run_world`).
        """
        act = self.active()
        if len(act) == 0:
            return act
        if self._tables is None:
            self._tables = self._step_tables()
        if self._tables:
            self.compiled_step(act)
            return act
        obs = self.sense(act)
        if self.noise is not None:
            self.noise.select(act)
        dec = self.controller.decide(obs)
        self.move(act, dec.stop, dec.turn_deg)
        self.settle(act, self.clearance(act, self.step_index))
        return act

    def _step_tables(self):
        """The compiled step's model tables for this controller, or False where it does not apply."""
        c, bank, p = self.controller, self.noise, self.params
        if not self.one_call_step or type(bank) is not LFSRBank or getattr(c, "noise", None) is not bank:
            return False
        if p.rays_per_sensor < 1:
            return False
        if type(c) is FloatController:
            nets = (c.model.famnn1, c.model.famnn2)
            tables = []
            for net in nets:
                W = np.ascontiguousarray(net.weights_)
                ar = net.arithmetic(W.shape[1] // 2)
                if W.shape[1] != 10 or not ar.kernel_ready(W.shape[1], W):
                    return False
                tables += [W, W.sum(axis=1), net.labels_, ar.rule()]
            return (_float_step, (*tables, c.model.nn3.U, c.model.nn3.V, bank._leap, bank.bits, bank.beta))
        if type(c) is FixedController:
            f, Q = c.fixed, int(c.fixed.spec.q_max)
            tables = []
            for net in (f.famnn1, f.famnn2):
                W = np.ascontiguousarray(net.weights_)
                Wm = W.sum(axis=1) if net.norms_ is None else np.asarray(net.norms_, dtype=np.int64)
                labels = np.asarray(net.labels_, dtype=np.int64)
                excluded = getattr(net, "excluded_", None)
                if excluded is not None:  # a parity error: choose among the others (IntSFAM.explain)
                    keep = np.flatnonzero(~np.asarray(excluded, dtype=bool))
                    if len(keep) == 0:
                        return False
                    W, Wm, labels = np.ascontiguousarray(W[keep]), Wm[keep], labels[keep]
                if W.shape[1] != 10 or not net.arithmetic().kernel_ready(10, W, Wm, np.array([Q])):
                    return False
                tables += [W, Wm, labels, net.arithmetic().rule()]
            return (_fixed_step, (*tables, f.nn3.U, f.nn3.V, bank._leap, bank.bits, Q))
        return False

    def compiled_step(self, act):
        """One step of worlds ``act`` (the active ones) in one compiled call: sense, decide, move, settle.

        Only the target bearing's arctan2 (numpy's, see :func:`famnn.model.core.sensors.readings`)
        and the oscillators' positions (:func:`famnn.sim.world.oscillator_positions`) are computed
        by numpy around the call. Returns (o_class, action) of the decisions.
        """
        if self._tables is None:
            self._tables = self._step_tables()
        if not self._tables:
            raise ValueError(
                f"BatchWorld compiled_step runs the float and the fixed controller with their own LFSRBank, "
                f"not {type(self.controller).__name__} with {type(self.noise).__name__}"
            )
        p = self.params
        fn, model = self._tables
        step = self.step_index
        discs = self._discs if self._rows_step == step else self.disc_table(step)
        if self._discs_next is None:
            self._discs_next = self._discs.copy()
        nxt = self._discs_next
        C = self.circles.shape[1]
        # Few worlds left (the tail of a batch): the oscillators of theirs only; the table is then whole
        # for them alone (_rows_step), and disc_table recomputes every world's when asked.
        whole = len(act) * TAIL_SHARE > len(self.pos)
        if whole:
            self._oscillators().into(step + 1, nxt[:, C:, :2])
        else:
            nxt[act, C:, :2] = self._oscillators().at_rows(step + 1, act)
        # every world active (most steps of a batch): the whole tables, without gathering them
        d = self.target - self.pos if len(act) == len(self.pos) else self.target[act] - self.pos[act]
        atan = np.arctan2(d[:, 1], d[:, 0])
        o_class = np.empty(len(act), dtype=np.int64)
        action = np.empty(len(act), dtype=np.int64)
        rs = p.sense_radius_m
        out = fn(
            act, atan, self.pos, self.heading, self.target, self.status, self.steps_taken, self.path_length,
            self.blocked_run, self.noise.state, discs, nxt, self.segments, _ray_rel(p.rays_per_sensor), rs,
            p.sensor_range_m + rs, _ACTION_RAD, float(p.sensor_range_m), float(2 * p.step_m + p.reach_radius_m),
            bool(p.gate_at_target), float(p.detected_reading_max), *model, _ACTION_DEG, p.step_m,
            p.blocked_policy == "rotate", float(np.radians(p.rotate_deg)), p.vehicle_radius_m, p.reach_radius_m,
            p.stop_patience, p.max_steps, o_class, action,
        )  # fmt: skip
        if out is not None:  # the fixed step: readings the quantiser saturated
            self.controller.quantiser.saturated += int(out)
        self._discs, self._discs_next = nxt, discs
        self._disc_step = step + 1 if whole else None
        self._rows_step = step + 1
        self.step_index += 1
        return o_class, action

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


_ACTION_RAD = np.radians(S.ACTION_DEG).astype(float)
_ACTION_DEG = np.asarray(S.ACTION_DEG, dtype=float)


@functools.cache
def _ray_rel(rays_per_sensor: int) -> np.ndarray:
    return np.ascontiguousarray(ray_angles(rays_per_sensor))


class ReferenceBatchWorld(BatchWorld):
    """:class:`BatchWorld` stepped by the numpy reference arithmetic, with no compiled kernel.

    Sensing by :func:`famnn.model.core.sensors.free_distances_reference` and
    :func:`~famnn.model.core.sensors.readings_reference`, clearance by
    :func:`famnn.model.core.geometry.surface_distance` over each active world's gathered
    tables, and motion and outcomes in numpy, as the batch computed them before the kernels
    (:mod:`famnn.model.core.kernels`). It follows the same trajectories to the last bit
    (tests/sim/test_batch.py); ``famnn bench-nav`` times both in one run.
    """

    one_call_step = False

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
    """Batches of interleaved worlds, each stepped on its own thread: one batch of their worlds in all.

    Part ``p`` of ``T`` holds worlds ``p, p + T, p + 2 T, ...`` (``worlds[p]``), so that the parts
    get alike worlds and keep alike counts of active vehicles as worlds finish: halves of
    consecutive worlds left one thread waiting for the other (issue 15). Worlds never interact,
    so the parts need no barrier between them: each thread steps its part on its own, to the
    end (or ``steps`` steps), and world ``k`` follows the trajectory it follows in one batch, or
    alone. The compiled kernels release the GIL, so the parts run on separate cores while they
    are in them.

    Attributes
    ----------
    parts : the BatchWorlds.
    worlds : per part, the (n,) int64 indices of its worlds in the whole batch.
    """

    def __init__(self, parts, worlds=None):
        self.parts = list(parts)
        if worlds is None:  # consecutive worlds, in part order
            ends = np.cumsum([0] + [b.n_worlds for b in self.parts])
            worlds = [np.arange(lo, hi) for lo, hi in zip(ends[:-1], ends[1:])]
        self.worlds = [np.asarray(w, dtype=np.int64) for w in worlds]
        if [len(w) for w in self.worlds] != [b.n_worlds for b in self.parts]:
            raise ValueError("SplitBatch worlds must give one index per world of each part")
        order = np.concatenate(self.worlds) if self.worlds else np.zeros(0, dtype=np.int64)
        if not np.array_equal(np.sort(order), np.arange(len(order))):
            raise ValueError("SplitBatch worlds must name every world of the batch once")
        self._order = order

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
        """The parts' arrays ``name`` as one, in the batch's world order."""
        parts = [np.asarray(getattr(b, name)) for b in self.parts]
        out = np.empty((len(self._order),) + parts[0].shape[1:], dtype=parts[0].dtype)
        out[self._order] = np.concatenate(parts)
        return out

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
        return [OUTCOMES[s] for s in self.status.tolist()]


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
    threads : the worlds are dealt into this many parts, world ``k`` to part ``k % threads``, each
        stepped on its own thread (:class:`SplitBatch`). 1: one BatchWorld.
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

    def part(ks):
        if noise == "uniform":
            bank = UniformBank(first_vehicle_seeds(seeds[ks]), beta=model.nn3.beta)
        else:
            bank = (ReferenceLFSRBank if reference else LFSRBank)(
                np.asarray(states)[ks], bits=fixed.spec.noise_bits, beta=model.nn3.beta
            )
        ctrl = FloatController(model, noise=bank) if backend == "float" else FixedController(fixed, noise=bank)
        return (ReferenceBatchWorld if reference else BatchWorld)([scenarios[k] for k in ks], ctrl, noise=bank)

    if threads == 1:
        return part(np.arange(len(scenarios)))
    worlds = [w for w in (np.arange(p, len(scenarios), threads) for p in range(threads)) if len(w)]
    return SplitBatch([part(w) for w in worlds], worlds)


def fixed_batch(fixed, scenarios, seeds, *, bank=None) -> BatchWorld:
    """A BatchWorld of the integer controller ``fixed`` (a FixedModel, e.g. a learned one), world
    ``k`` with the LFSR noise ``make_controllers(..., seed=seeds[k], backend="fixed")`` gives its
    single run; ``bank``: another noise bank of those states (e.g. one that records its draws)."""
    seeds = np.asarray(list(seeds), dtype=np.int64)
    if bank is None:
        bank = LFSRBank(first_vehicle_lfsr_states(seeds), bits=fixed.spec.noise_bits)
    return BatchWorld(list(scenarios), FixedController(fixed, noise=bank), noise=bank)
