"""The paper's back-propagation baselines NN1 (5-5-6) and NN2 (5-15-30), float and integer.

The paper compares FAMNN1 and FAMNN2 with the networks of the authors' earlier
work: NN1 with 5 inputs, 5 hidden and 6 output neurons, and NN2 with 5, 15 and
30. It gives their sizes (55 and 525 weights, so no biases are counted) and
their epochs (43 and 50), not their training. :class:`MLP` trains them the
classic way: sigmoid hidden and output layers, squared error on one-hot
targets, online gradient descent with momentum, the patterns shuffled each
epoch, until every training pattern is classified right (the paper's "desired
result") or ``max_epochs``. docs/benchmarks.md gives the reasons for each
choice.

:class:`IntMLP` is the same network in integers, at the width of the SFAM
hardware, and computes exactly what :class:`famnn.hw.mlp.MLPClassifier` computes:

* inputs are the SFAM input codes ``x_q`` in ``[0, Q]``, ``Q = 2^n - 1``;
* each layer's weights are n-bit signed integers ``W_q = round(w 2^f)``, ``f``
  the largest that holds the layer's largest weight; a bias is added at the
  scale of the products, so it is a wider constant;
* a hidden neuron's sum ``acc`` is shifted right by ``k`` bits, saturated to a
  signed ``rom_bits`` address and read from a ROM that holds the sigmoid at that
  address's centre, as an n-bit code (``Q`` = 1.0);
* the output layer needs no sigmoid: it is monotone, so the argmax of the sums
  is the answer (ties to the lowest index).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from famnn.model.core.fixedpoint import FixedSpec


def sigmoid(z):
    return 1.0 / (1.0 + np.exp(-z))


@dataclass(frozen=True)
class MLPConfig:
    """Training choices of a baseline, by name."""

    hidden: int
    bias: bool = False  # the paper counts 55 and 525 weights: no biases
    learning_rate: float = 0.2
    momentum: float = 0.9
    init_range: float = 0.5
    max_epochs: int = 3000
    seed: int = 0


class MLP:
    """A 1-hidden-layer sigmoid perceptron trained by back-propagation."""

    def __init__(self, config: MLPConfig):
        if config.hidden < 1:
            raise ValueError(f"MLP hidden must be at least 1, not {config.hidden}")
        if config.learning_rate <= 0 or not 0 <= config.momentum < 1 or config.max_epochs < 1:
            raise ValueError(f"MLP config out of range: {config}")
        self.config = config
        self.W1 = self.b1 = self.W2 = self.b2 = None
        self.classes_ = None
        self.n_epochs_ = None
        self.fitted_ = False
        self.history_ = []

    @property
    def n_weights(self) -> int:
        """Multiplying weights (the paper's count) and biases."""
        h, m = self.W1.shape
        k = self.W2.shape[0]
        return {"weights": h * m + k * h, "biases": (h + k) if self.config.bias else 0}

    def _forward(self, X):
        H = sigmoid(X @ self.W1.T + self.b1)
        return H, sigmoid(H @ self.W2.T + self.b2)

    def fit(self, X, y):
        X = np.asarray(X, dtype=float)
        y = np.asarray(y)
        if X.ndim != 2 or len(X) != len(y) or len(X) == 0:
            raise ValueError(f"MLP.fit needs X (n, m) and y (n,), not {X.shape} and {y.shape}")
        if not np.isfinite(X).all():
            raise ValueError("MLP.fit: X has a non-finite value")
        cfg = self.config
        rng = np.random.default_rng(cfg.seed)
        self.classes_ = np.unique(y)
        k, m, h = len(self.classes_), X.shape[1], cfg.hidden
        T = (y[:, None] == self.classes_[None, :]).astype(float)
        r = cfg.init_range
        self.W1, self.W2 = rng.uniform(-r, r, (h, m)), rng.uniform(-r, r, (k, h))
        self.b1, self.b2 = np.zeros(h), np.zeros(k)
        vel = [np.zeros_like(a) for a in (self.W1, self.b1, self.W2, self.b2)]
        self.history_ = []
        self.n_epochs_ = None
        for epoch in range(1, cfg.max_epochs + 1):
            for i in rng.permutation(len(X)):
                x, t = X[i], T[i]
                hid = sigmoid(self.W1 @ x + self.b1)
                out = sigmoid(self.W2 @ hid + self.b2)
                d2 = (out - t) * out * (1 - out)
                d1 = (self.W2.T @ d2) * hid * (1 - hid)
                grads = (np.outer(d1, x), d1, np.outer(d2, hid), d2)
                for v, g, p, is_bias in zip(vel, grads, (self.W1, self.b1, self.W2, self.b2), (0, 1, 0, 1)):
                    if is_bias and not cfg.bias:
                        continue
                    v *= cfg.momentum
                    v -= cfg.learning_rate * g
                    p += v
            acc = float((self.predict(X) == y).mean())
            self.history_.append(acc)
            if acc == 1.0:
                self.n_epochs_ = epoch
                break
        self.fitted_ = True
        return self

    def scores(self, X) -> np.ndarray:
        """The output layer's sums (before the sigmoid, which does not change the argmax)."""
        H, _ = self._forward(np.asarray(X, dtype=float))
        return H @ self.W2.T + self.b2

    def predict(self, X) -> np.ndarray:
        return self.classes_[np.argmax(self.scores(X), axis=1)]

    def to_dict(self) -> dict:
        return {
            "config": asdict(self.config),
            "W1": self.W1.tolist(),
            "b1": self.b1.tolist(),
            "W2": self.W2.tolist(),
            "b2": self.b2.tolist(),
            "classes": self.classes_.tolist(),
            "epochs": self.n_epochs_,
            "history": self.history_,
        }

    @classmethod
    def from_dict(cls, d: dict) -> MLP:
        net = cls(MLPConfig(**d["config"]))
        net.W1, net.b1 = np.array(d["W1"]), np.array(d["b1"])
        net.W2, net.b2 = np.array(d["W2"]), np.array(d["b2"])
        net.classes_ = np.array(d["classes"], dtype=np.int64)
        net.n_epochs_, net.history_, net.fitted_ = d["epochs"], list(d["history"]), True
        return net


def sum_bounds(W, B, top: int) -> tuple[int, int]:
    """Exact (lo, hi) of ``x @ W.T + B`` over all inputs ``0 <= x <= top``, widened to include 0."""
    W, B = np.asarray(W, dtype=np.int64), np.asarray(B, dtype=np.int64)
    lo = (np.minimum(W, 0).sum(axis=1) * top + B).min()
    hi = (np.maximum(W, 0).sum(axis=1) * top + B).max()
    return int(min(lo, 0)), int(max(hi, 0))


def _frac_bits(w: np.ndarray, n: int) -> int:
    """Largest f with round(max|w| 2^f) <= 2^(n-1) - 1 (n-bit signed), from -32 up to 32."""
    top = (1 << (n - 1)) - 1
    big = float(np.max(np.abs(w))) if w.size else 0.0
    if big == 0.0:
        return 0
    f = math.floor(math.log2(top / big))
    while f > -32 and round(big * 2.0**f) > top:
        f -= 1
    return int(min(f, 32))


def _q(w, scale):
    return np.round(np.asarray(w, dtype=float) * scale).astype(np.int64)


class IntMLP:
    """An :class:`MLP` in integers at ``spec.n`` bits: what famnn.hw.mlp.MLPClassifier computes.

    Parameters
    ----------
    rom_bits : int
        Address bits of the sigmoid ROM (``2^rom_bits`` entries of n bits).
    sigmoid_range : float
        The ROM covers hidden sums in about ``[-sigmoid_range, +sigmoid_range)``;
        beyond, the address saturates (sigmoid(8) is within 3.4e-4 of 1).
    """

    def __init__(self, net: MLP, spec: FixedSpec, *, rom_bits: int | None = None, sigmoid_range: float = 8.0):
        if not net.fitted_:
            raise ValueError("IntMLP needs a fitted MLP")
        n, Q = spec.n, spec.q_max
        self.spec, self.classes_ = spec, np.asarray(net.classes_)
        self.rom_bits = n if rom_bits is None else int(rom_bits)
        if not 2 <= self.rom_bits <= 16:
            raise ValueError(f"IntMLP rom_bits must lie in [2, 16], not {self.rom_bits}")
        self.f1, self.f2 = _frac_bits(net.W1, n), _frac_bits(net.W2, n)
        self.W1, self.W2 = _q(net.W1, 2.0**self.f1), _q(net.W2, 2.0**self.f2)
        # Sums are at scale 2^f Q: the inputs and hidden values are codes of 1.0 = Q.
        self.B1, self.B2 = _q(net.b1, 2.0**self.f1 * Q), _q(net.b2, 2.0**self.f2 * Q)
        scale1 = 2.0**self.f1 * Q  # acc1 = z1 * scale1
        half = 1 << (self.rom_bits - 1)
        self.shift = max(0, math.ceil(math.log2(sigmoid_range * scale1 / half)))
        step = 2.0**self.shift / scale1  # z per address
        centres = (np.arange(-half, half) + 0.5) * step
        self.rom = np.round(sigmoid(centres) * Q).astype(np.int64)  # index: address + half
        self.sigmoid_range = sigmoid_range

    @property
    def hidden(self) -> int:
        return self.W1.shape[0]

    @property
    def n_classes(self) -> int:
        return self.W2.shape[0]

    def address(self, acc) -> np.ndarray:
        """ROM index of hidden sums: arithmetic shift right, saturate, offset to unsigned."""
        half = 1 << (self.rom_bits - 1)
        return np.clip(np.asarray(acc, dtype=np.int64) >> self.shift, -half, half - 1) + half

    def hidden_codes(self, xq) -> np.ndarray:
        xq = np.asarray(xq, dtype=np.int64)
        return self.rom[self.address(xq @ self.W1.T + self.B1)]

    def scores(self, xq) -> np.ndarray:
        return self.hidden_codes(xq) @ self.W2.T + self.B2

    def predict_index(self, xq) -> np.ndarray:
        return np.argmax(self.scores(xq), axis=1)  # ties: the lowest index, as in the hardware

    def predict(self, xq) -> np.ndarray:
        return self.classes_[self.predict_index(xq)]

    def sum_bounds(self):
        """Exact bounds (lo, hi) of every layer's sums over all inputs: the hardware's widths."""
        Q = self.spec.q_max
        return [sum_bounds(self.W1, self.B1, Q), sum_bounds(self.W2, self.B2, int(self.rom.max()))]

    def describe(self) -> dict:
        return {
            "n": self.spec.n,
            "weight_frac_bits": [self.f1, self.f2],
            "rom_bits": self.rom_bits,
            "rom_shift": self.shift,
            "sigmoid_range": self.sigmoid_range,
            "rom_entries": len(self.rom),
            "sum_bounds": self.sum_bounds(),
        }
