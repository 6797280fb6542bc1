"""The memories of the hardware, as words: one map that the core, the host port and the fault studies share.

The integer model (:class:`famnn.model.fixed.FixedModel`) holds tables; the hardware holds
words in memories. This module is the one place that says which words, in which memory, at
which address, with which bit fields, so that

* the hardware initialises its memories from :func:`image` (the default core boots with the
  trained model),
* the host port reads and writes words by ``(memory, address)``,
* a fault study flips ``(memory, address, bit)`` in an :class:`Image` and decodes it back into an
  integer model (:meth:`Image.fixed`), which then computes exactly what the upset hardware does,
* a parity bit per word is computed the same way everywhere (:func:`parity`).

Parity (``parity=True``, ``famnn verilog --parity``)
----------------------------------------------------
A core generated with parity stores one more bit in every word of the memories it writes
(:data:`PROTECTED`: ``c.w``, ``c.label``, ``c.theta``), the field ``parity`` above the others,
even parity over the whole word (:func:`parity` of the word with its parity bit is 0). The
hardware generates it on every write and checks it on every read. A word that fails the check
(:meth:`Image.failing`) is *detected*: a category whose weight word or label word fails is left out
of the choice, as if not committed (:attr:`famnn.model.fixed.IntSFAM.excluded_`, which
:meth:`Image.fixed` sets); a threshold that fails is used as read. Every decision made while some
live word fails carries the flag ``parity_error`` (:meth:`Image.parity_error`): every committed
word and both thresholds are read for every decision, so the flag is a property of the image. The
NN3 tables are memories of the core too (:class:`famnn.hw.nn3.NN3` with ``tables``, the host
port's net 2), but carry no parity bit: a flip there is silent.

The memories
------------
For each classifier ``c`` in ``famnn1``, ``famnn2`` (capacity ``C_c`` words, generation choice):

* ``c.w``: one word per category ``j``: the ``2M`` weights of ``w_j`` (``n`` bits each, component
  ``k`` at bits ``k n``; the first ``M`` are the ``x`` half, the next ``M`` the complement half),
  then its norm ``|w_j|`` (``sum_width`` bits). The norm is stored, not recomputed: the choice
  ``S_j / |w_j|`` reads it, the learner writes ``|w_J| <- S_J`` (or ``M Q`` for a new category),
  and a host write stores the norm it is given (:func:`image` gives ``|w_j|``; the hardware does
  not recompute it). An upset, or a host that writes another norm, may therefore leave a norm
  that is not the sum of its weights, and the decoded model keeps that norm (``IntSFAM.norms_``).
* ``c.label``: one word per category, its class ``1 .. K_c`` (``bits(K_c)`` bits).
* ``c.theta``: one word, the vigilance threshold ``ceil(rho M Q)`` (``sum_width`` bits).

For NN3 (``weight_width``-bit two's complement weights, action ``i`` at bits ``i * weight_width``):

* ``nn3.u``: one word per target class ``t`` (address ``t - 1``): the column ``U[:, t - 1]``;
* ``nn3.v``: one word per obstacle class ``o`` (address ``o - 1``): the column ``V[:, o - 1]``.

The committed-category count and the match-tracking step are registers of the learner, not
memories; they are not part of the image.

Only committed words matter to a decision: :meth:`Image.bits` lists the bits of categories
``0 .. count - 1`` (and every NN3 and threshold bit), which is
:meth:`famnn.model.core.fixedpoint.FixedSpec.memory_bits` plus the norms and thresholds.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

from famnn.model.core import situations as S
from famnn.model.core.fixedpoint import FixedSpec

CLASSIFIERS = (("famnn1", S.N_TARGET_CLASSES), ("famnn2", S.N_OBSTACLE_CLASSES))
DEFAULT_CAPACITY = {"famnn1": 16, "famnn2": 64}
# The memories that carry a parity bit in a core generated with parity: those the core writes.
PROTECTED = tuple(f"{c}.{kind}" for c, _ in CLASSIFIERS for kind in ("w", "label", "theta"))


@dataclass(frozen=True)
class Field:
    """A bit field of a word: ``name``, ``lsb``, ``width``, and whether it is two's complement."""

    name: str
    lsb: int
    width: int
    signed: bool = False

    def get(self, word: int) -> int:
        v = (word >> self.lsb) & ((1 << self.width) - 1)
        return v - (1 << self.width) if self.signed and v >> (self.width - 1) else v

    def put(self, word: int, value: int) -> int:
        value = int(value)
        lo, hi = (-(1 << (self.width - 1)), (1 << (self.width - 1)) - 1) if self.signed else (0, (1 << self.width) - 1)
        if not lo <= value <= hi:
            raise ValueError(f"memory field {self.name} holds {lo}..{hi}; {value} does not fit")
        mask = ((1 << self.width) - 1) << self.lsb
        return (word & ~mask) | ((value << self.lsb) & mask)


@dataclass(frozen=True)
class MemoryLayout:
    """One memory: ``name``, ``depth`` words, each made of ``fields`` (LSB first, contiguous)."""

    name: str
    depth: int
    fields: tuple[Field, ...]

    @property
    def width(self) -> int:
        return sum(f.width for f in self.fields)

    def field(self, name: str) -> Field:
        for f in self.fields:
            if f.name == name:
                return f
        raise KeyError(f"memory {self.name} has no field {name!r}")

    def pack(self, **values) -> int:
        """The word of ``values``, one per field; the ``parity`` field, unless given, is the
        bit that makes the word's parity even (as the hardware writes it)."""
        word = 0
        for f in self.fields:
            if f.name == "parity" and "parity" not in values:
                return f.put(word, parity(word))
            word = f.put(word, values[f.name])
        return word

    def unpack(self, word: int) -> dict:
        return {f.name: f.get(word) for f in self.fields}


def _fields(*specs) -> tuple[Field, ...]:
    out, lsb = [], 0
    for name, width, signed in specs:
        out.append(Field(name, lsb, width, signed))
        lsb += width
    return tuple(out)


def _check_capacity(capacity) -> dict:
    cap = dict(DEFAULT_CAPACITY)
    if capacity is not None:
        if isinstance(capacity, dict):
            unknown = set(capacity) - set(cap)
            if unknown:
                raise ValueError(f"memory capacity names unknown classifiers {sorted(unknown)}; known: famnn1, famnn2")
            cap.update(capacity)
        else:
            cap = dict(zip(cap, capacity, strict=True))
    for name, v in cap.items():
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise ValueError(f"memory capacity of {name} must be a positive integer, not {v!r}")
    return {k: int(v) for k, v in cap.items()}


def _check_parity(parity) -> bool:
    if not isinstance(parity, bool):
        raise TypeError(f"memory parity must be a bool, not {parity!r}")
    return parity


def layouts(spec: FixedSpec, *, capacity=None, parity: bool = False) -> dict[str, MemoryLayout]:
    """Every memory of the hardware for ``spec`` and the classifiers' ``capacity``.

    ``capacity``: ``(C1, C2)`` or ``{"famnn1": C1, "famnn2": C2}``; default 16 and 64.
    ``parity``: the memories of :data:`PROTECTED` end with a one-bit field ``parity``.
    """
    cap = _check_capacity(capacity)
    _check_parity(parity)
    n, M2, sw, ww = spec.n, 2 * spec.m, spec.sum_width, spec.weight_width
    out = {}
    for c, k in CLASSIFIERS:
        out[f"{c}.w"] = MemoryLayout(
            f"{c}.w", cap[c], _fields(*[(f"w{i}", n, False) for i in range(M2)], ("norm", sw, False))
        )
        out[f"{c}.label"] = MemoryLayout(f"{c}.label", cap[c], _fields(("label", max(1, k.bit_length()), False)))
        out[f"{c}.theta"] = MemoryLayout(f"{c}.theta", 1, _fields(("theta", sw, False)))
    for name, depth in (("nn3.u", S.N_TARGET_CLASSES), ("nn3.v", S.N_OBSTACLE_CLASSES)):
        out[name] = MemoryLayout(name, depth, _fields(*[(f"a{i}", ww, True) for i in range(spec.n_actions)]))
    if parity:
        for name in PROTECTED:
            lay = out[name]
            out[name] = MemoryLayout(name, lay.depth, (*lay.fields, Field("parity", lay.width, 1)))
    return out


def parity(word: int) -> int:
    """Even parity of a word: the bit that makes the count of ones, parity included, even."""
    return int(word).bit_count() & 1


class Image:
    """The contents of every memory: ``words[name]`` (a list of Python ints), and each classifier's count.

    Build one with :func:`image`; change it with :meth:`flip` or :meth:`write`; turn it back into
    an integer model with :meth:`fixed`.
    """

    def __init__(self, *, spec: FixedSpec, layouts: dict[str, MemoryLayout], words: dict, count: dict, template):
        self.spec, self.layouts, self.words, self.count = spec, layouts, words, count
        self.parity = any(f.name == "parity" for lay in layouts.values() for f in lay.fields)
        self._template = template  # the FixedModel whose other parameters (rho, epsilon, source) the decode keeps

    def copy(self) -> Image:
        return Image(
            spec=self.spec,
            layouts=self.layouts,
            words={k: list(v) for k, v in self.words.items()},
            count=dict(self.count),
            template=self._template,
        )

    def _check(self, name, address):
        if name not in self.layouts:
            raise KeyError(f"no memory {name!r}; the memories are {', '.join(self.layouts)}")
        depth = self.layouts[name].depth
        if isinstance(address, bool) or not isinstance(address, (int, np.integer)) or not 0 <= address < depth:
            raise ValueError(f"memory {name} address must lie in [0, {depth - 1}], not {address!r}")

    def read(self, name: str, address: int) -> int:
        self._check(name, address)
        return self.words[name][address]

    def write(self, name: str, address: int, word: int) -> Image:
        """A copy with ``word`` at ``(name, address)``."""
        self._check(name, address)
        width = self.layouts[name].width
        if not 0 <= int(word) < (1 << width):
            raise ValueError(f"memory {name} words are {width} bits; {word} does not fit")
        out = self.copy()
        out.words[name][address] = int(word)
        return out

    def flip(self, name: str, address: int, bit: int) -> Image:
        """A copy with one bit inverted: a single-event upset."""
        self._check(name, address)
        width = self.layouts[name].width
        if isinstance(bit, bool) or not isinstance(bit, (int, np.integer)) or not 0 <= bit < width:
            raise ValueError(f"memory {name} bit must lie in [0, {width - 1}], not {bit!r}")
        return self.write(name, address, self.words[name][address] ^ (1 << int(bit)))

    def live(self, name: str) -> int:
        """Words of ``name`` that a decision reads: the committed categories, or the whole memory."""
        c = name.split(".")[0]
        return self.count[c] if name.endswith((".w", ".label")) else self.layouts[name].depth

    def bits(self) -> list[tuple[str, int, int]]:
        """Every bit a decision can read, as ``(memory, address, bit)``, in a fixed order."""
        return [
            (name, a, b) for name, lay in self.layouts.items() for a in range(self.live(name)) for b in range(lay.width)
        ]

    def failing(self) -> dict[str, list[int]]:
        """Per memory with a parity bit, the live addresses whose word fails the parity check
        (an odd count of ones); empty lists when every word passes, and no memory without parity."""
        return {
            name: [a for a in range(self.live(name)) if parity(self.words[name][a])]
            for name, lay in self.layouts.items()
            if any(f.name == "parity" for f in lay.fields)
        }

    def parity_error(self) -> bool:
        """Whether a decision made with these memories carries the flag ``parity_error``: some
        live word (a committed category's weight word or label, a threshold) fails its check."""
        return any(self.failing().values())

    def excluded(self, classifier: str) -> np.ndarray:
        """The committed categories of ``classifier`` left out of the choice: weight word or label
        word failing parity (all False without parity)."""
        bad = self.failing()
        out = np.zeros(self.count[classifier], dtype=bool)
        for kind in ("w", "label"):
            out[bad.get(f"{classifier}.{kind}", [])] = True
        return out

    def fixed(self):
        """The integer model these memories hold: what the hardware computes with them.

        Weights, labels and thresholds are read back field by field. A stored norm that is not the
        sum of its weights (an upset) is kept as ``IntSFAM.norms_``, which the choice then uses,
        as the hardware does. A label outside ``1 .. K`` is kept as it is (the decision treats a
        class it has no column for as contributing nothing). With parity, the categories whose
        weight or label word fails the check are :attr:`~famnn.model.fixed.IntSFAM.excluded_`.
        """
        out = copy.deepcopy(self._template)
        for c, _ in CLASSIFIERS:
            net = getattr(out, c)
            lay_w, lay_l = self.layouts[f"{c}.w"], self.layouts[f"{c}.label"]
            k = self.count[c]
            rows = [lay_w.unpack(w) for w in self.words[f"{c}.w"][:k]]
            M2 = 2 * self.spec.m
            net.weights_ = np.array([[r[f"w{i}"] for i in range(M2)] for r in rows], dtype=np.int64).reshape(k, M2)
            norms = np.array([r["norm"] for r in rows], dtype=np.int64)
            net.norms_ = None if np.array_equal(norms, net.weights_.sum(axis=1)) else norms
            net.labels_ = np.array([lay_l.unpack(w)["label"] for w in self.words[f"{c}.label"][:k]], dtype=np.int64)
            net.theta = self.layouts[f"{c}.theta"].unpack(self.words[f"{c}.theta"][0])["theta"]
            excluded = self.excluded(c)
            net.excluded_ = excluded if excluded.any() else None
        for name, attr in (("nn3.u", "U"), ("nn3.v", "V")):
            lay = self.layouts[name]
            cols = [lay.unpack(w) for w in self.words[name]]
            setattr(out.nn3, attr, np.array([[c[f"a{i}"] for c in cols] for i in range(self.spec.n_actions)]))
        return out


def image(fixed, *, capacity=None, parity: bool = False) -> Image:
    """The memories of a core generated with ``capacity`` (and ``parity``) and booted with the
    integer model ``fixed``.

    Words beyond a classifier's committed categories are 0 (with parity, 0 is a passing word).
    Categories that ``fixed`` excludes (``excluded_``) are written with their parity bit
    inverted, so that the image decodes back into the same model.
    """
    spec = fixed.spec
    lays = layouts(spec, capacity=capacity, parity=parity)
    words, count = {}, {}
    for c, _ in CLASSIFIERS:
        net = getattr(fixed, c)
        lay_w, lay_l = lays[f"{c}.w"], lays[f"{c}.label"]
        if net.n_categories > lay_w.depth:
            raise ValueError(f"{c} has {net.n_categories} categories, more than its capacity {lay_w.depth}")
        norms = net.weights_.sum(axis=1) if getattr(net, "norms_", None) is None else net.norms_
        w = [
            lay_w.pack(**{f"w{i}": v for i, v in enumerate(row)}, norm=int(nm))
            for row, nm in zip(net.weights_.tolist(), norms)
        ]
        lab = [lay_l.pack(label=int(v)) for v in net.labels_]
        words[f"{c}.w"] = w + [0] * (lay_w.depth - len(w))
        words[f"{c}.label"] = lab + [0] * (lay_l.depth - len(lab))
        words[f"{c}.theta"] = [lays[f"{c}.theta"].pack(theta=int(net.theta))]
        if parity:
            excluded = getattr(net, "excluded_", None)
            for j in [] if excluded is None else np.flatnonzero(excluded):
                words[f"{c}.w"][j] ^= 1 << lays[f"{c}.w"].field("parity").lsb
        count[c] = net.n_categories
    for name, table in (("nn3.u", fixed.nn3.U), ("nn3.v", fixed.nn3.V)):
        lay = lays[name]
        words[name] = [lay.pack(**{f"a{i}": int(v) for i, v in enumerate(col)}) for col in np.asarray(table).T]
    return Image(spec=spec, layouts=lays, words=words, count=count, template=fixed)
