"""Faults to inject: in the sensors, in the classifiers' categories, in the weight memories.

Each fault is a named, seeded object with two hooks, so that one campaign can drive the float,
the fixed and the HDL model alike:

* ``observe(x_t, x_o, rng) -> (x_t, x_o)`` changes what the sensors report (normalised
  readings, before quantisation);
* ``model(fixed) -> FixedModel`` changes the integer model (a lost category, flipped bits).

Sensor readings keep the world's conventions: a cone that sees nothing reads exactly 1.0, a
detected obstacle reads ``detected_reading_max * d / R``.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

from famnn.model.fixed import FixedModel


@dataclass(frozen=True)
class Fault:
    """No fault: the reference run."""

    name: str = "none"

    def observe(self, x_t, x_o, rng):
        return x_t, x_o

    def model(self, fixed: FixedModel) -> FixedModel:
        return fixed


@dataclass(frozen=True)
class SensorStuck(Fault):
    """Sensor ``sensor`` (0-based) always reads ``value``: 1.0 is "stuck at free", 0.0 "stuck at zero"."""

    sensor: int = 0
    value: float = 1.0

    def observe(self, x_t, x_o, rng):
        x_o = np.array(x_o, dtype=float)
        x_o[:, self.sensor] = self.value
        return x_t, x_o


@dataclass(frozen=True)
class Dropout(Fault):
    """Each reading is lost with probability ``p``; a lost echo reads as nothing in range (1.0)."""

    p: float = 0.1

    def observe(self, x_t, x_o, rng):
        x_o = np.array(x_o, dtype=float)
        x_o[rng.random(x_o.shape) < self.p] = 1.0
        return x_t, x_o


@dataclass(frozen=True)
class ReadingNoise(Fault):
    """Gaussian noise of ``sigma`` (in units of the sensor range) on every detected distance.

    A detected reading ``x = g d / R`` becomes ``g (d / R + sigma * e) ... ``: noise on the
    distance, with ``g = detected_reading_max``. A noisy distance beyond the range reads free;
    a negative one reads 0. Free readings stay free: no echo, no noise.
    """

    sigma: float = 0.05
    detected_reading_max: float = 0.5

    def observe(self, x_t, x_o, rng):
        x_o = np.array(x_o, dtype=float)
        g = self.detected_reading_max
        hit = x_o < 1.0
        d = x_o / g + self.sigma * rng.standard_normal(x_o.shape)
        noisy = np.where(d >= 1.0, 1.0, g * np.maximum(d, 0.0))
        x_o[hit] = noisy[hit]
        return x_t, x_o


@dataclass(frozen=True)
class CategoryLost(Fault):
    """Category ``category`` of FAMNN ``network`` (1 or 2) is gone (a dead neuron)."""

    network: int = 2
    category: int = 0

    def model(self, fixed: FixedModel) -> FixedModel:
        out = copy.deepcopy(fixed)
        net = out.famnn1 if self.network == 1 else out.famnn2
        keep = np.arange(net.n_categories) != self.category
        net.weights_, net.labels_ = net.weights_[keep], net.labels_[keep]
        return out


def weight_memory_bits(fixed: FixedModel) -> list[tuple[str, tuple, int]]:
    """Every bit of the weight memories: (table, index, bit), in a fixed order.

    The tables are FAMNN1's and FAMNN2's weights (n bits each) and NN3's U and V
    (``weight_width`` bits each, two's complement).
    """
    spec = fixed.spec
    out = []
    for name, arr, width in (
        ("famnn1", fixed.famnn1.weights_, spec.n),
        ("famnn2", fixed.famnn2.weights_, spec.n),
        ("U", fixed.nn3.U, spec.weight_width),
        ("V", fixed.nn3.V, spec.weight_width),
    ):
        for idx in np.ndindex(arr.shape):
            out += [(name, idx, b) for b in range(width)]
    return out


def flip_bits(fixed: FixedModel, flips: list[tuple[str, tuple, int]]) -> FixedModel:
    """A copy of ``fixed`` with the given weight-memory bits inverted (single-event upsets)."""
    out = copy.deepcopy(fixed)
    spec = out.spec
    tables = {"famnn1": out.famnn1.weights_, "famnn2": out.famnn2.weights_, "U": out.nn3.U, "V": out.nn3.V}
    for name, idx, bit in flips:
        arr = tables[name]
        if name in ("famnn1", "famnn2"):
            arr[idx] = int(arr[idx]) ^ (1 << bit)
        else:  # two's complement in weight_width bits
            w = spec.weight_width
            u = (int(arr[idx]) & ((1 << w) - 1)) ^ (1 << bit)
            arr[idx] = u - (1 << w) if u >> (w - 1) else u
    return out


@dataclass(frozen=True)
class BitFlips(Fault):
    """``k`` distinct random bits of the weight memories flipped, drawn with ``seed``."""

    k: int = 1
    seed: int = 0

    def draw(self, fixed: FixedModel) -> list[tuple[str, tuple, int]]:
        bits = weight_memory_bits(fixed)
        pick = np.random.default_rng(self.seed).choice(len(bits), size=self.k, replace=False)
        return [bits[i] for i in sorted(pick)]

    def model(self, fixed: FixedModel) -> FixedModel:
        return flip_bits(fixed, self.draw(fixed))
