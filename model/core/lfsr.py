"""The hardware noise generator: a maximal-length Fibonacci LFSR.

Polynomial ``x^16 + x^14 + x^13 + x^11 + 1`` (taps 16, 14, 13, 11; period
``2^16 - 1``). The state is a 16-bit integer, never 0. One shift computes
``fb = s[15] ^ s[13] ^ s[12] ^ s[10]`` (bits numbered from 0), outputs the
bit ``s[15]`` that leaves, and shifts ``fb`` in at bit 0:
``s <- ((s << 1) | fb) & 0xFFFF``.

A noise value of ``k`` bits is the next ``k`` output bits, most significant
first: ``v`` in ``0 .. 2^k - 1``; NN3 uses ``N_int = v + 1`` in ``1 .. 2^k``,
i.e. ``N = N_int / 2^k`` on (0, 1] (see :mod:`famnn.model.noise`). One decision
takes five values, A1's first: ``5 k`` shifts.
"""

from __future__ import annotations

import numpy as np

from famnn.model.core.seeds import first_words

WIDTH = 16
TAPS = (16, 14, 13, 11)
MASK = (1 << WIDTH) - 1
PERIOD = (1 << WIDTH) - 1


def check_seed(seed: int) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"LFSR seed must be an integer, not {seed!r}")
    if not 0 < seed <= MASK:
        raise ValueError(f"LFSR seed must lie in [1, {MASK}] (a 16-bit state that is not 0), not {seed}")
    return int(seed)


def step(state: int) -> tuple[int, int]:
    """One shift: (new state, output bit)."""
    out = (state >> 15) & 1
    fb = ((state >> 15) ^ (state >> 13) ^ (state >> 12) ^ (state >> 10)) & 1
    return ((state << 1) | fb) & MASK, out


def values(state: int, count: int, bits: int) -> tuple[int, list[int]]:
    """``count`` values of ``bits`` bits from ``state``: (new state, values)."""
    out = []
    for _ in range(count):
        v = 0
        for _ in range(bits):
            state, b = step(state)
            v = (v << 1) | b
        out.append(v)
    return state, out


class LFSR:
    """A stateful LFSR: ``draw_ints(n)`` gives (n, 5) noise values ``v`` in 0 .. 2^bits - 1."""

    def __init__(self, *, seed: int, bits: int):
        self.state = check_seed(seed)
        if isinstance(bits, bool) or not isinstance(bits, int) or not 1 <= bits <= WIDTH:
            raise ValueError(f"LFSR noise bits must be an integer in [1, {WIDTH}], not {bits!r}")
        self.bits = bits

    def draw_ints(self, n: int) -> np.ndarray:
        self.state, v = values(self.state, 5 * n, self.bits)
        return np.array(v, dtype=np.int64).reshape(n, 5)


def leap_masks(steps: int) -> tuple[list[int], list[int]]:
    """GF(2) masks of the LFSR after ``steps`` shifts: (output-bit masks, next-state masks).

    Bit ``k`` of a mask selects bit ``k`` of the current state; the bit is the XOR
    of the selected state bits. Derived by running :func:`step` on symbolic
    states, so the hardware (famnn.hw.lfsr.NoiseLFSR) and the batched worlds
    (famnn.sim.batch.LFSRBank) advance exactly as the model does.
    """
    state = [1 << k for k in range(WIDTH)]  # state[k] = mask of state bit k
    outs = []
    for _ in range(steps):
        outs.append(state[15])
        fb = state[15] ^ state[13] ^ state[12] ^ state[10]
        state = [fb] + state[:15]
    return outs, state


def seed_from(seed: int) -> int:
    """A valid nonzero 16-bit LFSR state derived from any integer seed."""
    return int(seeds_from([seed])[0])


def seeds_from(seeds) -> np.ndarray:
    """:func:`seed_from` of each of many seeds (int64): the first word of ``SeedSequence(seed)``, its
    low 16 bits, and 1 for 0 (:mod:`famnn.model.core.seeds` computes the words in arrays)."""
    s = first_words(seeds) & MASK
    s[s == 0] = 1
    return s
