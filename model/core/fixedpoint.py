"""The fixed-point specification: one object that fixes every width.

Everything the hardware computes is an unsigned or two's-complement integer
whose width is derived here from a handful of chosen parameters. ``hw/``
takes its widths from a :class:`FixedSpec`, the tests quantise with it, and
the reports print it (:meth:`FixedSpec.describe`). docs/fixed-point.md
derives every width by hand.

Chosen parameters
    ``n``: bits of each normalised input (X_T and X_O components);
    ``weight_frac``: fractional bits of the NN3 weights U and V;
    ``noise_bits``: bits of each LFSR noise value;
    ``m``: inputs per classifier (5), ``n_actions`` (5).

Formats
    input ``x``: unsigned ``n`` bits, ``x = round(v * Q)`` with ``Q = 2^n - 1``;
    complement ``Q - x``: unsigned ``n`` bits;
    SFAM weight: unsigned ``n`` bits (2M of them per category);
    NN3 weight: signed, ``weight_frac`` fractional bits, value ``U_int / 2^weight_frac``;
    noise ``N_int``: unsigned, ``1 .. 2^noise_bits``, value ``N_int / 2^noise_bits``;
    activation ``A_int = relu(U_int + V_int) * N_int``, value ``A_int / 2^(weight_frac + noise_bits)``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from fractions import Fraction

import numpy as np


def _bits_unsigned(max_value: int) -> int:
    return max(1, int(max_value).bit_length())


def _bits_signed(max_abs: int) -> int:
    return int(max_abs).bit_length() + 1


def exact_fraction(value: float) -> Fraction:
    """The decimal a user wrote: ``0.4`` means 2/5, not the binary float nearest to it."""
    return Fraction(repr(float(value)))


@dataclass(frozen=True)
class FixedSpec:
    """Fixed-point specification.

    Parameters
    ----------
    n : int in [2, 16]
        Input width in bits.
    weight_frac : int in [0, 16]
        Fractional bits of U and V.
    noise_bits : int in [1, 16]
        Bits per LFSR noise value.
    weight_bound : float > 0
        Largest |U| or |V| the format must hold. The default 9 is max(P2, alpha):
        eq. (3) keeps every weight within [-P, alpha].
    m, n_actions : int
        Inputs per classifier and number of actions (5 and 5 in the paper).
    """

    n: int = 10
    weight_frac: int = 12
    noise_bits: int = 8
    weight_bound: float = 9.0
    m: int = 5
    n_actions: int = 5

    def __post_init__(self):
        for name, lo, hi in (
            ("n", 2, 16),
            ("weight_frac", 0, 16),
            ("noise_bits", 1, 16),
            ("m", 1, 64),
            ("n_actions", 2, 64),
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
                raise TypeError(f"FixedSpec {name} must be an integer, not {v!r}")
            if not lo <= v <= hi:
                raise ValueError(f"FixedSpec {name} must lie in [{lo}, {hi}], not {v}")
        b = self.weight_bound
        if isinstance(b, bool) or not isinstance(b, (int, float)) or not math.isfinite(b) or b <= 0:
            raise ValueError(f"FixedSpec weight_bound must be a positive finite number, not {b!r}")

    # -- derived quantities -----------------------------------------------------
    @property
    def q_max(self) -> int:
        """``Q = 2^n - 1``: the code of 1.0."""
        return (1 << self.n) - 1

    @property
    def norm_I(self) -> int:
        """``|I| = M Q`` for every complement-coded input."""
        return self.m * self.q_max

    @property
    def sum_max(self) -> int:
        """Largest ``|I ^ w|`` or ``|w|``: 2M terms of at most Q."""
        return 2 * self.m * self.q_max

    @property
    def sum_width(self) -> int:
        return _bits_unsigned(self.sum_max)

    @property
    def product_width(self) -> int:
        """Width of the cross products ``S_a * W_b`` of the choice comparison."""
        return _bits_unsigned(self.sum_max * self.sum_max)

    @property
    def weight_max(self) -> int:
        return math.floor(self.weight_bound * (1 << self.weight_frac) + 0.5)

    @property
    def weight_width(self) -> int:
        return _bits_signed(self.weight_max)

    @property
    def pre_width(self) -> int:
        """Signed width of ``U_int + V_int``."""
        return _bits_signed(2 * self.weight_max)

    @property
    def relu_width(self) -> int:
        return _bits_unsigned(2 * self.weight_max)

    @property
    def noise_max(self) -> int:
        return 1 << self.noise_bits

    @property
    def noise_width(self) -> int:
        return _bits_unsigned(self.noise_max)

    @property
    def activation_width(self) -> int:
        return _bits_unsigned(2 * self.weight_max * self.noise_max)

    @property
    def activation_scale(self) -> int:
        return 1 << (self.weight_frac + self.noise_bits)

    def vigilance_threshold(self, rho: float) -> int:
        """Smallest integer ``S`` with ``S >= rho |I|``: ``ceil(rho M Q)``, rho taken as the decimal written."""
        return math.ceil(exact_fraction(rho) * self.norm_I)

    def tracking_step(self, epsilon: float) -> int:
        """Match tracking: after a wrong label at ``S_J``, the next category needs ``S >= S_J + step``."""
        return math.ceil(exact_fraction(epsilon) * self.norm_I)

    def memory_bits(self, *, n_categories: list[int], n_classes: list[int]) -> dict:
        """Weight-memory size in bits: SFAM weights and category labels, and the NN3 tables."""
        sfam = sum(c * 2 * self.m * self.n for c in n_categories)
        labels = sum(c * _bits_unsigned(k) for c, k in zip(n_categories, n_classes))
        nn3 = self.n_actions * sum(n_classes) * self.weight_width
        return {"sfam_weights": sfam, "sfam_labels": labels, "nn3": nn3, "total": sfam + labels + nn3}

    def describe(self) -> dict:
        """Every chosen and derived width, for reports."""
        return {
            "chosen": asdict(self),
            "derived": {
                "q_max": self.q_max,
                "input_width": self.n,
                "complement_width": self.n,
                "sum_width": self.sum_width,
                "product_width": self.product_width,
                "weight_width": self.weight_width,
                "pre_width": self.pre_width,
                "relu_width": self.relu_width,
                "noise_width": self.noise_width,
                "activation_width": self.activation_width,
            },
        }


class Quantiser:
    """Maps normalised readings in [0, 1] onto ``n``-bit codes, counting saturations.

    ``q = floor(v * Q + 1/2)`` (round half up). Values below 0, above 1, NaN or
    infinite saturate: below 0, -inf and NaN give 0; above 1 and +inf give Q.
    Each saturated element is counted in ``saturated``.
    """

    def __init__(self, spec: FixedSpec):
        self.spec = spec
        self.saturated = 0

    def __call__(self, v) -> np.ndarray:
        v = np.asarray(v, dtype=float)
        Q = self.spec.q_max
        bad = ~np.isfinite(v) | (v < 0.0) | (v > 1.0)
        self.saturated += int(bad.sum())
        clean = np.where(np.isnan(v), 0.0, np.clip(v, 0.0, 1.0))
        return np.floor(clean * Q + 0.5).astype(np.int64)
