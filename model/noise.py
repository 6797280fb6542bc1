"""Injectable sources of the NN3 noise ``N_i`` on (0, beta] (eq. 1).

A source is an object with ``draw(n) -> (n, 5)`` floats. Each vehicle owns one,
so that two implementations driven by equal sources see equal noise. The
interval is half-open at 0 on purpose: with ``N_i > 0`` a direction whose
pre-activation is positive always beats one whose activation is 0.
"""

from __future__ import annotations

import numpy as np

from famnn.model.core.lfsr import LFSR
from famnn.model.core.situations import N_ACTIONS


class UniformNoise:
    """``N_i = beta * (1 - u)`` with ``u`` uniform on [0, 1) from numpy's PCG64."""

    def __init__(self, *, seed: int, beta: float = 1.0):
        self.seed = seed
        self.beta = float(beta)
        self._rng = np.random.default_rng(seed)

    def draw(self, n: int) -> np.ndarray:
        return self.beta * (1.0 - self._rng.random((n, N_ACTIONS)))


class LFSRNoise:
    """Noise from the hardware LFSR (:mod:`famnn.model.core.lfsr`): ``N = beta * (v + 1) / 2^bits``.

    ``draw`` gives floats for the float backend; ``draw_ints`` the integers
    ``N_int = v + 1`` that the fixed-point and HDL backends use. Two sources
    made with the same seed give the same sequence, in either form.
    """

    def __init__(self, *, seed: int, bits: int, beta: float = 1.0):
        self.lfsr = LFSR(seed=seed, bits=bits)
        self.bits = bits
        self.beta = float(beta)

    def draw_ints(self, n: int) -> np.ndarray:
        return self.lfsr.draw_ints(n) + 1

    def draw(self, n: int) -> np.ndarray:
        return self.beta * self.draw_ints(n) / float(1 << self.bits)
