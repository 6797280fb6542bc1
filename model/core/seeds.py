"""numpy's ``SeedSequence`` for many integer seeds at once: the same words, computed in arrays.

A batch of W worlds derives W noise seeds, each through two ``np.random.SeedSequence`` objects
(:func:`famnn.sim.run.vehicle_seeds`, :func:`famnn.model.core.lfsr.seed_from`): about 15 µs a
world in Python, as long as a thousand worlds take to step a dozen times. This module runs the
same algorithm (O'Neill's ``seed_seq`` alternative, as numpy 1.17+ implements it, with the
default pool of four 32-bit words) over arrays of seeds; ``tests/model/core/test_seeds.py`` pins
it to ``np.random.SeedSequence`` word for word.

Seeds outside ``[0, 2^32)`` (more than one entropy word) go through numpy itself.
"""

from __future__ import annotations

import numpy as np

_M32 = np.uint64(0xFFFFFFFF)
_INIT_A, _MULT_A = 0x43B0D7E5, 0x931E8875
_INIT_B, _MULT_B = 0x8B51F9DD, 0x58F38DED
_MIX_L, _MIX_R = np.uint64(0xCA01F9DD), np.uint64(0x4973F715)
_SHIFT = np.uint64(16)
_POOL = 4


def _first_word(entropy: list[np.ndarray]) -> np.ndarray:
    """``generate_state(1)[0]`` of SeedSequences whose assembled entropy words are ``entropy`` (uint64 < 2^32)."""
    hash_const = _INIT_A

    def hashmix(value):
        nonlocal hash_const
        value = (value ^ np.uint64(hash_const)) & _M32
        hash_const = (hash_const * _MULT_A) & 0xFFFFFFFF
        value = (value * np.uint64(hash_const)) & _M32
        return value ^ (value >> _SHIFT)

    def mix(x, y):
        result = (_MIX_L * x - _MIX_R * y) & _M32
        return result ^ (result >> _SHIFT)

    zero = np.zeros_like(entropy[0])
    pool = [hashmix(entropy[i] if i < len(entropy) else zero) for i in range(_POOL)]
    for src in range(_POOL):
        for dst in range(_POOL):
            if src != dst:
                pool[dst] = mix(pool[dst], hashmix(pool[src]))
    for src in range(_POOL, len(entropy)):
        for dst in range(_POOL):
            pool[dst] = mix(pool[dst], hashmix(entropy[src]))
    value = pool[0] ^ np.uint64(_INIT_B)
    value = (value * np.uint64((_INIT_B * _MULT_B) & 0xFFFFFFFF)) & _M32
    return value ^ (value >> _SHIFT)


def _as_seeds(seeds) -> tuple[np.ndarray, bool]:
    """The seeds as uint64, and whether every one is a single entropy word."""
    seeds = np.asarray(seeds)
    if seeds.ndim != 1 or (seeds.size and not np.issubdtype(seeds.dtype, np.integer)):
        return seeds, False
    if seeds.size and (seeds.min() < 0 or seeds.max() > 0xFFFFFFFF):
        return seeds, False
    return seeds.astype(np.uint64), True


def first_words(seeds) -> np.ndarray:
    """``[SeedSequence(s).generate_state(1)[0] for s in seeds]`` as an int64 array."""
    words, fast = _as_seeds(seeds)
    if not fast:
        return np.array([int(np.random.SeedSequence(int(s)).generate_state(1)[0]) for s in seeds], dtype=np.int64)
    return _first_word([words]).astype(np.int64)


def child_words(seeds, child: int = 0) -> np.ndarray:
    """``[SeedSequence(s).spawn(child + 1)[child].generate_state(1)[0] for s in seeds]`` as an int64 array.

    A spawned child's entropy is its parent's, padded with zeros to the pool size, then its
    spawn key ``(child,)``.
    """
    words, fast = _as_seeds(seeds)
    if not fast or not 0 <= child <= 0xFFFFFFFF:
        return np.array(
            [int(np.random.SeedSequence(int(s)).spawn(child + 1)[child].generate_state(1)[0]) for s in seeds],
            dtype=np.int64,
        )
    zero = np.zeros_like(words)
    return _first_word([words, zero, zero, zero, np.full_like(words, child)]).astype(np.int64)
