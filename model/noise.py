"""Injectable sources of the NN3 noise ``N_i`` on (0, beta] (eq. 1).

A source is an object with ``draw(n) -> (n, 5)`` floats. Each vehicle owns one,
so that two implementations driven by equal sources see equal noise. The
interval is half-open at 0 on purpose: with ``N_i > 0`` a direction whose
pre-activation is positive always beats one whose activation is 0.
"""

from __future__ import annotations

import numpy as np

from model.situations import N_ACTIONS


class UniformNoise:
    """``N_i = beta * (1 - u)`` with ``u`` uniform on [0, 1) from numpy's PCG64."""

    def __init__(self, *, seed: int, beta: float = 1.0):
        self.seed = seed
        self.beta = float(beta)
        self._rng = np.random.default_rng(seed)

    def draw(self, n: int) -> np.ndarray:
        return self.beta * (1.0 - self._rng.random((n, N_ACTIONS)))
