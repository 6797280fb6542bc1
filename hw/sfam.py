"""Simplified Fuzzy ARTMAP in hardware: the classifier and the components it is built from.

Every width comes from a :class:`famnn.model.core.fixedpoint.FixedSpec`; the weights, labels
and threshold come from a :class:`famnn.model.fixed.IntSFAM`. The components, one per idea of
the model (docs/hardware.md):

* :class:`ComplementCoder` - ``I = [x, Q - x]``;
* :class:`MinSum` - ``S = |I ^ w|``, the match of one category, with an optional register
  after the minima;
* :class:`CrossProducts` and :class:`ChoiceCompare` - does category a's choice beat b's,
  ``S_a W_b > S_b W_a`` (no divider), in two parts so that a register can sit between them;
* :class:`VigilanceTest` - ``S >= theta``;
* :class:`FAMNNClassifier` - a stream of inputs in, a stream of classes out, ``P``
  categories compared per clock, built from the four above and the vocabulary of
  :mod:`famnn.hw.pipeline` (lanes, stages, the reduce tree, the output register).
"""

from __future__ import annotations

import itertools
import math
import numbers

import numpy as np
from amaranth import Cat, Const, Module, Mux, ResetSignal, Signal, unsigned
from amaranth.lib import data, enum, stream, wiring
from amaranth.lib.memory import Memory
from amaranth.lib.wiring import In, Out

from famnn.hw.dsp import Multiplier, check_target
from famnn.hw.pipeline import (
    BlockIssue,
    OutputRegister,
    Pipeline,
    adder_tree,
    index_width,
    pack,
    reduce_tree,
    signals,
)
from famnn.model.core.fixedpoint import FixedSpec
from famnn.model.fixed import IntSFAM


def input_layout(spec: FixedSpec, tag_width: int = 1) -> data.StructLayout:
    """A classifier's input: the M codes ``x`` and a side-band ``tag`` carried to the result."""
    return data.StructLayout({"x": data.ArrayLayout(unsigned(spec.n), spec.m), "tag": unsigned(max(1, tag_width))})


def result_layout(capacity: int, n_classes: int, tag_width: int = 1, *, parity: bool = False) -> data.StructLayout:
    """A classifier's result: the class, the winning category, the unfamiliar flag, the tag; with
    ``parity``, also ``parity_error``: some word read for this input failed its parity check."""
    return data.StructLayout(
        {
            "label": unsigned(max(1, n_classes.bit_length())),
            "category": unsigned(index_width(capacity)),
            "unfamiliar": 1,
            "tag": unsigned(max(1, tag_width)),
            **({"parity_error": 1} if parity else {}),
        }
    )


# The fold's accumulators, and the cycles of its loop (products, compare, select): each block b
# goes to accumulator b mod 3 (issue 14: two left the compare and its select in one cycle).
FOLD_ACCUMULATORS = 3
# The host's read picks its word out of the P lanes in two registered steps: first within groups of
# this many lanes (docs/hardware.md, "P = 16": the one-step select was the critical path on ECP5).
# Four: a 4-to-1 select is two LUT4s and a PFUMX on ECP5, one LUT6 on a 7-series.
READ_GROUP = 4


def lane_layout(spec: FixedSpec, n_categories: int, label_width: int = 0) -> data.StructLayout:
    """A lane of the choice: a category's match ``S``, size ``W = |w|``, index ``j``, and ``ok``
    (the lane holds a committed category; the padding lanes of a last block and the lanes beyond
    the committed count do not); with ``label_width``, also the category's class ``label``."""
    sw = unsigned(spec.sum_width)
    fields = {"S": sw, "W": sw, "j": unsigned(index_width(n_categories)), "ok": 1}
    if label_width:
        fields["label"] = unsigned(label_width)
    return data.StructLayout(fields)


class Target(enum.Enum, shape=2):
    """The memory or register a host access addresses (the words of :mod:`famnn.model.memory`).

    One encoding for every host port of famnn: :class:`FAMNNClassifier`,
    :class:`famnn.hw.learner.SFAMLearner` and the top :class:`famnn.hw.top.FamnnNav`.
    """

    W = 0  #: ``c.w``: the 2M weights of a category (n bits each, component k at bit k n), then its norm
    LABEL = 1  #: ``c.label``: the class of a category
    THETA = 2  #: ``c.theta``: the vigilance threshold (address ignored)
    COUNT = 3  #: the committed-category count (address ignored)


def host_write(
    m,
    p,
    *,
    wr_w,
    wr_l,
    theta,
    count,
    parallel: int,
    capacity: int,
    word_width: int,
    label_width: int,
    theta_parity=None,
    high=None,
):
    """The statements of one host write ``p`` (a host-write payload: target, addr, data) taken
    this cycle: a weight word or a label through the write ports ``wr_w`` / ``wr_l`` of memories
    whose word ``addr // parallel`` holds lane ``addr % parallel``, the threshold register
    ``theta``, or the count ``count`` (clamped to ``capacity``). One decoder for every host port
    in :class:`Target`'s format: :class:`FAMNNClassifier` and :class:`famnn.hw.learner.SFAMLearner`.

    With parity (``theta_parity``, the threshold's parity register, given; ``p`` has the field
    ``inject``): each word is stored with its even-parity bit above it, the parity of the data
    written, inverted when ``inject`` is 1 (an error injected on purpose, as Xilinx's
    ``injectsbiterr``).

    The count's clamp is ``data > capacity`` split in two: any bit of ``data`` above the count's
    width, or its low bits above ``capacity``. ``high``, when given, is the first, loaded into a
    register by the caller a cycle before (:class:`FAMNNClassifier`'s ``host_wr_high``): the
    compare of the whole data word was ECP5's critical path at P = 4, a 112-cell carry chain into
    the count's set/reset (issue 14)."""
    P, C = parallel, capacity

    def word(value):
        if theta_parity is None:
            return value
        return Cat(value, value.xor() ^ p.inject)

    with m.Switch(p.target):
        with m.Case(Target.W):
            m.d.comb += [wr_w.addr.eq(p.addr // P), wr_w.en.eq(Const(1, P) << (p.addr % P))]
            m.d.comb += [wr_w.data[q].eq(word(p.data[:word_width])) for q in range(P)]
        with m.Case(Target.LABEL):
            m.d.comb += [wr_l.addr.eq(p.addr // P), wr_l.en.eq(Const(1, P) << (p.addr % P))]
            m.d.comb += [wr_l.data[q].eq(word(p.data[:label_width])) for q in range(P)]
        with m.Case(Target.THETA):
            m.d.sync += theta.eq(p.data[: len(theta)])
            if theta_parity is not None:
                m.d.sync += theta_parity.eq(word(p.data[: len(theta)])[-1])
        with m.Case(Target.COUNT):
            w = len(count)
            over = p.data[w:].any() if high is None else high
            m.d.sync += count.eq(Mux(over | (p.data[:w] > C), C, p.data[:w]))


def weight_word_layout(spec: FixedSpec, parity: bool = False) -> data.StructLayout:
    """One category's word in the weight memory: ``{w: 2M x n, norm: sum_width}``, the layout of
    ``c.w`` in :mod:`famnn.model.memory` (component ``k`` at bit ``k n``, then the norm); with
    ``parity``, then the word's even-parity bit ``parity``."""
    fields = {"w": data.ArrayLayout(unsigned(spec.n), 2 * spec.m), "norm": unsigned(spec.sum_width)}
    return data.StructLayout(fields | ({"parity": 1} if parity else {}))


def memory_init(
    spec: FixedSpec, *, capacity: int, parallel: int, weights, labels, norms=None, parity=False, label_width=1
):
    """The boot contents of a weight memory and a label memory of ``ceil(capacity / parallel)``
    words of ``parallel`` categories each (category ``j`` in word ``j // P``, lane ``j % P``):
    ``(weight words, label words)`` for :class:`amaranth.lib.memory.Memory` ``init``. Categories
    beyond ``len(weights)`` are 0. With ``parity``, each word carries its even-parity bit (a label's
    at bit ``label_width``)."""
    M2, P = 2 * spec.m, parallel
    W = np.asarray(weights, dtype=np.int64).reshape(-1, M2)
    N = W.sum(axis=1) if norms is None else np.asarray(norms, dtype=np.int64)
    blocks = -(-capacity // P)
    pad = blocks * P - len(W)
    cats = [{"w": [int(v) for v in row], "norm": int(nm)} for row, nm in zip(W, N)]
    cats += [{"w": [0] * M2, "norm": 0}] * pad
    labs = [int(v) for v in labels] + [0] * pad
    if parity:
        ones = lambda *vs: sum(int(v).bit_count() for v in vs) & 1  # noqa: E731
        cats = [c | {"parity": ones(*c["w"], c["norm"])} for c in cats]
        labs = [v | (ones(v) << label_width) for v in labs]
    return [cats[b * P : (b + 1) * P] for b in range(blocks)], [labs[b * P : (b + 1) * P] for b in range(blocks)]


def host_layouts(*, index_width: int, data_width: int, parity: bool = False):
    """The payloads of a host port: a write ``{target, addr, data}`` (with ``parity``, also
    ``inject``: store the word with its parity bit inverted) and a read ``{target, addr}``."""
    inject = {"inject": 1} if parity else {}
    return (
        data.StructLayout({"target": Target, "addr": unsigned(index_width), "data": unsigned(data_width), **inject}),
        data.StructLayout({"target": Target, "addr": unsigned(index_width)}),
    )


class ComplementCoder(wiring.Component):
    """Complement coding ``I = [x, Q - x]`` of M codes of n bits (paper, Section 3).

    Ports
    -----
    x : In(ArrayLayout(unsigned(n), M)) - the codes
    i : Out(ArrayLayout(unsigned(n), 2M)) - ``x`` then ``Q - x``

    Latency 0 (combinational).
    """

    latency = 0

    def __init__(self, *, spec: FixedSpec):
        self.spec = spec
        super().__init__(
            {
                "x": In(data.ArrayLayout(unsigned(spec.n), spec.m)),
                "i": Out(data.ArrayLayout(unsigned(spec.n), 2 * spec.m)),
            }
        )

    def elaborate(self, platform):
        m = Module()
        q = self.spec.q_max
        for k in range(self.spec.m):
            m.d.comb += [self.i[k].eq(self.x[k]), self.i[self.spec.m + k].eq(q - self.x[k])]
        return m


class MinSum(wiring.Component):
    """The match of one category, ``S = |I ^ w| = sum_k min(I_k, w_k)`` over 2M components.

    Parameters
    ----------
    spec : FixedSpec
    pipelined : bool
        False: combinational. True: a register after the 2M minima, loaded when ``en`` is high;
        the adder tree follows it.
    split : bool
        With ``pipelined``: also a register after the first ``floor(L / 2)`` of the adder tree's
        ``L = ceil(log2(2M))`` levels (the partial sums), loaded when ``en`` is high (issue 14:
        the whole tree after the minima was the critical path on ECP5).

    Ports
    -----
    i : In(ArrayLayout(unsigned(n), 2M)) - the complement-coded input
    w : In(ArrayLayout(unsigned(n), 2M)) - the category's weights
    en : In(1) - load the minima (only with ``pipelined``)
    s : Out(unsigned(sum_width)) - ``S``

    Logic: 2M comparators, then an adder tree of depth ``ceil(log2(2M))``.
    Latency (:attr:`latency`): 0, or 1 enabled cycle with ``pipelined``, 2 with ``split``.
    """

    def __init__(self, *, spec: FixedSpec, pipelined: bool = False, split: bool = False):
        if split and not pipelined:
            raise ValueError("MinSum split needs pipelined=True: its register is a pipeline stage")
        self.spec, self.pipelined, self.split = spec, bool(pipelined), bool(split)
        row = data.ArrayLayout(unsigned(spec.n), 2 * spec.m)
        ports = {"i": In(row), "w": In(row), "s": Out(unsigned(spec.sum_width))}
        if self.pipelined:
            ports["en"] = In(1)
        super().__init__(ports)

    @property
    def latency(self) -> int:
        return int(self.pipelined) + int(self.split)

    def elaborate(self, platform):
        m = Module()
        M2, n = 2 * self.spec.m, self.spec.n
        pipe = Pipeline(m, en=self.en if self.pipelined else None)
        mins = pipe.register(
            "mins",
            data.ArrayLayout(unsigned(n), M2),
            [Mux(self.i[k] < self.w[k], self.i[k], self.w[k]) for k in range(M2)],
        )
        terms = [mins[k] for k in range(M2)]
        if self.split:
            first = (M2 - 1).bit_length() // 2
            for _ in range(first):
                terms = [adder_tree(terms[j : j + 2]) for j in range(0, len(terms), 2)]
            part = pipe.register("partial", data.ArrayLayout(unsigned(n + first), len(terms)), terms)
            terms = [part[k] for k in range(len(terms))]
        m.d.comb += self.s.eq(adder_tree(terms))
        return m


class CrossProducts(wiring.Component):
    """The cross products of the choice comparison, ``x_a = S_a W_b`` and ``x_b = S_b W_a``.

    The choice ``T_j = S_j / (alpha + W_j)`` (paper, Eq. 3) of category a beats b's, for
    ``alpha -> 0``, when ``S_a W_b > S_b W_a``: comparing these products needs no divider
    (:class:`ChoiceCompare` compares them).

    Ports
    -----
    s_a, w_a, s_b, w_b : In(unsigned(sum_width)) - the matches and sizes of categories a and b
    x_a, x_b : Out(unsigned(product_width))

    Logic: two ``sum_width`` x ``sum_width`` multipliers. Latency 0 (combinational).
    """

    latency = 0

    def __init__(self, *, spec: FixedSpec):
        self.spec = spec
        s, x = unsigned(spec.sum_width), unsigned(spec.product_width)
        super().__init__({"s_a": In(s), "w_a": In(s), "s_b": In(s), "w_b": In(s), "x_a": Out(x), "x_b": Out(x)})

    def elaborate(self, platform):
        m = Module()
        m.d.comb += [self.x_a.eq(self.s_a * self.w_b), self.x_b.eq(self.s_b * self.w_a)]
        return m


class ChoiceCompare(wiring.Component):
    """Does category a's choice beat category b's, given the cross products of :class:`CrossProducts`?

    Parameters
    ----------
    spec : FixedSpec
    index_width : int >= 1, or None
        With it, the component also applies the ties rule, "the lower index wins": inputs
        ``j_a`` and ``j_b`` (the categories' indices) and the output ``a_first``. None (the
        default): no indices; a caller that keeps its earlier candidate on a tie needs none.

    Ports
    -----
    x_a, x_b : In(unsigned(product_width)) - ``S_a W_b`` and ``S_b W_a``
    s_a, s_b : In(unsigned(sum_width)) - ``S_a`` and ``S_b``
    j_a, j_b : In(unsigned(index_width)) - the indices of a and b (only with ``index_width``)
    a_beats_b : Out(1) - ``x_a > x_b``, or ``x_a == x_b`` and ``S_a > S_b``
    tie : Out(1) - ``x_a == x_b`` and ``S_a == S_b``: neither beats the other
    a_first : Out(1) - ``a_beats_b``, or ``tie`` and ``j_a < j_b``: a comes before b in the
        choice order (only with ``index_width``)

    On equal choices the larger match wins, since ``alpha > 0`` in Eq. 3 favours it. A full tie
    is not a win, so a caller keeps its earlier candidate (ties go to the lower index), or reads
    ``a_first``. The classifier's combine of its two accumulators and the learner's search
    (:class:`famnn.hw.learner.SFAMLearner`, step 0) both order by ``a_first``.
    Logic: two comparators of ``product_width`` and ``sum_width`` bits (and one of
    ``index_width`` bits). Latency 0.
    """

    latency = 0

    def __init__(self, *, spec: FixedSpec, index_width: int | None = None):
        if index_width is not None:
            if isinstance(index_width, bool) or not isinstance(index_width, numbers.Integral):
                raise TypeError(f"ChoiceCompare index_width must be a positive integer or None, not {index_width!r}")
            if index_width < 1:
                raise ValueError(f"ChoiceCompare index_width must be a positive integer or None, not {index_width!r}")
            index_width = int(index_width)
        self.spec, self.index_width = spec, index_width
        s, x = unsigned(spec.sum_width), unsigned(spec.product_width)
        ports = {"x_a": In(x), "x_b": In(x), "s_a": In(s), "s_b": In(s), "a_beats_b": Out(1), "tie": Out(1)}
        if index_width is not None:
            ports |= {"j_a": In(unsigned(index_width)), "j_b": In(unsigned(index_width)), "a_first": Out(1)}
        super().__init__(ports)

    def elaborate(self, platform):
        m = Module()
        same = self.x_a == self.x_b
        m.d.comb += [
            self.a_beats_b.eq((self.x_a > self.x_b) | (same & (self.s_a > self.s_b))),
            self.tie.eq(same & (self.s_a == self.s_b)),
        ]
        if self.index_width is not None:
            m.d.comb += self.a_first.eq(self.a_beats_b | (self.tie & (self.j_a < self.j_b)))
        return m


class VigilanceTest(wiring.Component):
    """The vigilance test ``S >= theta``, ``theta = ceil(rho M Q)`` (paper, Eq. 4, in integers).

    Parameters
    ----------
    spec : FixedSpec
    theta : int in [0, sum_max], or None
        The threshold, a constant; None: the threshold is the input ``threshold`` (a register
        that a host writes, in a classifier with a host port, or the learner's search threshold).
    step : int >= 0
        The match-tracking step ``spec.tracking_step(epsilon)`` of a learner that raises the
        threshold to just above a match (MT+, ``thr = S_J + step``): the input ``threshold``
        then holds up to ``sum_max + step`` (:attr:`threshold_max`). 0, the default, for a
        classifier, whose threshold never exceeds ``sum_max``.

    Ports
    -----
    s : In(unsigned(sum_width)) - the match ``S`` of a category
    threshold : In(unsigned(bits(threshold_max))) - ``theta``, only when ``theta`` is None
        (``sum_width`` bits when ``step`` is 0)
    resonant : Out(1) - ``S >= theta``; the classifier's unfamiliar flag is its negation

    Latency 0 (combinational).
    """

    latency = 0

    def __init__(self, *, spec: FixedSpec, theta: int | None, step: int = 0):
        if isinstance(step, bool) or not isinstance(step, numbers.Integral):
            raise TypeError(f"VigilanceTest step must be a non-negative integer, not {step!r}")
        if step < 0:
            raise ValueError(f"VigilanceTest step must be a non-negative integer, not {step!r}")
        self.threshold_max = spec.sum_max + int(step)
        ports = {"s": In(unsigned(spec.sum_width)), "resonant": Out(1)}
        if theta is None:
            ports["threshold"] = In(unsigned(max(spec.sum_width, self.threshold_max.bit_length())))
        else:
            if isinstance(theta, bool) or not isinstance(theta, numbers.Integral):
                raise TypeError(f"VigilanceTest theta must be an integer or None, not {theta!r}")
            if not 0 <= theta <= spec.sum_max:
                raise ValueError(f"VigilanceTest theta must lie in [0, {spec.sum_max}], not {theta}")
            theta = int(theta)
        self.spec, self.theta, self.step = spec, theta, int(step)
        super().__init__(ports)

    def elaborate(self, platform):
        m = Module()
        m.d.comb += self.resonant.eq(self.s >= (self.threshold if self.theta is None else self.theta))
        return m


class RegisterFile(wiring.Component):
    """One word of storage in registers, for a classifier of one block (``P = C``): the read
    "port" is the register itself, the write port has one enable per lane.

    It offers the ports of :class:`amaranth.lib.memory.Memory` that :class:`FAMNNClassifier` uses
    (``read_port()``, ``write_port(granularity=1)``; their ``addr`` is ignored) and a ``data``
    attribute, the register, for a testbench. The registers are reset-less: a reset keeps them.
    """

    def __init__(self, *, shape: data.ArrayLayout, init, name: str):
        self.shape = shape
        self.data = Signal(shape, init=init, reset_less=True, name=name)
        self._writes = []
        super().__init__({})

    def read_port(self):
        return _Port(data=self.data, addr=Signal(1, name="unused_addr"), en=Signal(name="unused_en"))

    def write_port(self, *, granularity=1):
        n = self.shape.length
        port = _Port(data=Signal(self.shape), addr=Signal(1, name="unused_addr"), en=Signal(n))
        self._writes.append(port)
        return port

    def elaborate(self, platform):
        m = Module()
        for port in self._writes:
            for q in range(self.shape.length):
                with m.If(port.en[q]):
                    m.d.sync += self.data[q].eq(port.data[q])
        return m


class _Port:
    def __init__(self, *, data, addr, en):
        self.data, self.addr, self.en = data, addr, en


class FAMNNClassifier(wiring.Component):
    """An SFAM classifier in hardware: a stream of inputs in, a stream of classes out, its
    categories in memories.

    Parameters
    ----------
    spec : FixedSpec
    net : IntSFAM
        The categories the core boots with: its weights (and stored norms ``norms_``), labels
        and threshold initialise the memories, the count and the threshold register.
    n_classes : int
        Classes (6 for FAMNN1, 30 for FAMNN2); sets the label width.
    parallel : int in [1, capacity]
        ``P``, the categories compared per clock.
    tag_width : int
        Bits carried unchanged from the input to its result (side-band).
    depth : int, optional
        Pipeline registers between the issue of a block and the output register; at least
        :meth:`min_depth` (the default). A top pads the shallower of two classifiers so that
        both finish together.
    capacity : int, optional
        ``C``, the categories the memories hold, at least ``net.n_categories`` (the default).
    host : bool
        Add the host port (``wr``, ``rd``, ``rdata``) and make the threshold a register.
    parity : bool
        With ``host``: an even-parity bit above every weight word, label and the threshold,
        generated by :func:`host_write` (``wr.inject`` inverts it) and checked at every read; a
        committed category whose weight or label word fails takes no part in the choice, and
        the result's ``parity_error`` is set when any committed word or the threshold fails.
    target : "generic" or "ecp5"
        The cross products' :class:`~famnn.hw.dsp.Multiplier` target; the same behaviour.

    Ports
    -----
    i : In(stream.Signature(input_layout)) - ``{x: M x n, tag}``
    o : Out(stream.Signature(result_layout)) - ``{label, category, unfamiliar, tag}``
    count : Out(bits(C + 1)) - the committed categories; only they can win
    wr : In(stream) ``{target: Target, addr, data}`` - a host write of a raw word (``host``)
    rd : In(stream) ``{target: Target, addr}``, rdata : Out(stream) ``data`` - a host read (``host``)

    Memories
    --------
    ``wmem``: ``B = ceil(C / P)`` words of ``P`` categories, each :func:`weight_word_layout`
    (category ``j`` in word ``j // P``, lane ``j % P``, the layout of
    :class:`famnn.hw.learner.SFAMLearner`); ``lmem``: ``B`` words of ``P`` labels. One
    synchronous read port each, addressed by the block being issued; with ``host``, one write
    port with a write enable per lane. The count and the threshold are registers. An empty
    classifier (count 0) answers category 0, label 0, unfamiliar.

    Host accesses (``host``)
    ------------------------
    A write is taken in a cycle where no input is in the pipeline (none accepted in that cycle
    or earlier whose result has not reached the output register), so every input reads the
    memories and the threshold either wholly before the write or wholly after it: a write
    takes effect for the inputs accepted after it, between two decisions. The word is stored raw,
    norm included (as SFAMLearner's ``wr``; the norm is not recomputed). A ``COUNT`` above
    ``C`` is clamped to ``C``. A read is taken in such a cycle too, when the pipeline is not
    stalled and no earlier read waits on ``rdata``; its word is on ``rdata`` two cycles later.

    Pipeline
    --------
    A :class:`~famnn.hw.pipeline.BlockIssue` splits each accepted input into ``B`` blocks of
    ``P`` categories, one per clock. A block passes through the registered stages of a
    :class:`~famnn.hw.pipeline.Pipeline`:

    1. ``sel``: the complement-coded input (:class:`ComplementCoder`), ``j`` and ``ok =
       j < count``; the block's words are read from the memories in the same cycle (the
       read ports' data registers are this stage's weights, norms ``W_j`` and labels);
    1b. with ``B > 1``, ``word``: the words read again, into fabric registers (a block RAM's
       read data come late in the cycle: an ECP5 DP16KD's clock-to-out is 5.8 ns);
    2. ``min``: the minima, inside each lane's :class:`MinSum` (``pipelined``), then ``part``:
       its partial sums (``split``);
    3. ``sum``: each lane ``{S, W, j, ok, label}``;
    4. for each of the ``L = ceil(log2 P)`` levels of the comparator tree
       (:func:`~famnn.hw.pipeline.reduce_tree`), a stage of :class:`CrossProducts`, a stage
       that holds the products again in fabric registers (``_hold``), a stage of
       :class:`ChoiceCompare` (``_cmp``: the pair and the choice bit) and a stage of the
       select, ties to the lower index;
    5. padding up to ``depth``.

    With ``B > 1`` the block winners are folded into three accumulators (``FOLD_ACCUMULATORS``),
    blocks ``b mod 3``, each with a three-cycle loop (``fin``: the block's winner and its
    accumulator; ``fprod``: their cross products; ``fchoice``: the compare's choice bit; the
    select into ``fin``); after the last block the accumulators (two when ``B = 2``) are combined
    (``combine``, ``cprod``: the products of every pair, ``chold``: the products again in fabric
    registers, ``cchoice``: each pair's choice bit, ties to the lower category; the select). A
    block with no committed category never replaces an accumulator that holds one. The winner's
    (with ``B > 1``, each accumulator's, before the select) ``S`` goes through a
    :class:`VigilanceTest`, and the label, category and flag into the
    :class:`~famnn.hw.pipeline.OutputRegister`.

    A host write is made in the cycle after it is taken, from registers; a host read's address
    is read in the cycle after it is taken, from registers, and its word is on ``rdata`` in
    the one after (issue 14: the request's gates stay off the memories' ports).

    Every cross product is a :class:`~famnn.hw.dsp.Multiplier` (the products of
    :class:`CrossProducts`, registered in and out), whose input registers stand beside the stage
    that holds its operands (``sum``, a tree level; the fold's and the combine's are ``fin`` and
    ``combine`` themselves, ``registered_inputs=False``) and whose product
    register beside the next (a tree level's ``_prep``, ``fprod``, ``cprod``); ``target``
    (``"generic"`` or ``"ecp5"``) puts these registers in the fabric, where synth_xilinx packs them
    into the DSP48E1, or inside an ECP5 MULT18X18D (issue 14). The latency is the same.

    * latency: ``B + depth + 1`` cycles from the cycle an input is accepted to the first cycle
      its result is valid (:attr:`latency`);
    * throughput: one input every ``B`` cycles (:attr:`interval`); with ``P = C``, one per clock.

    The pipeline stalls only when a finished result meets a full output register.
    """

    def __init__(
        self,
        *,
        spec: FixedSpec,
        net: IntSFAM,
        n_classes: int,
        parallel: int,
        tag_width: int = 1,
        depth: int | None = None,
        capacity: int | None = None,
        host: bool = False,
        learner=None,
        parity: bool = False,
        target: str = "generic",
    ):
        self.target = check_target(target, owner="FAMNNClassifier")
        if net.spec != spec:
            raise ValueError(f"FAMNNClassifier net was made for {net.spec!r}, not for spec {spec!r}")
        trained = net.n_categories
        C = max(trained, 1) if capacity is None else capacity
        message = f"FAMNNClassifier capacity must be an integer >= {max(trained, 1)} (the net's categories), not {C!r}"
        if isinstance(C, bool) or not isinstance(C, numbers.Integral):
            raise TypeError(message)
        if C < max(trained, 1):
            raise ValueError(message)
        C = int(C)
        message = f"FAMNNClassifier parallel must be an integer in [1, {C}] (the capacity), not {parallel!r}"
        if isinstance(parallel, bool) or not isinstance(parallel, int):
            raise TypeError(message)
        if not 1 <= parallel <= C:
            raise ValueError(message)
        if not isinstance(host, bool):
            raise TypeError(f"FAMNNClassifier host must be a bool, not {host!r}")
        if not isinstance(parity, bool):
            raise TypeError(f"FAMNNClassifier parity must be a bool, not {parity!r}")
        if parity and not host:
            raise ValueError(
                "FAMNNClassifier parity needs host=True: the words are written with their parity bit by the "
                "host port (the learner does not generate parity)"
            )
        if learner is not None:
            if host:
                raise ValueError("FAMNNClassifier host and learner exclude each other: the learner owns the host port")
            mine = (spec, C, parallel, max(1, n_classes.bit_length()))
            theirs = (learner.spec, learner.capacity, learner.parallel, learner.label_width)
            if mine != theirs or math.ceil(C / parallel) < 2:
                raise ValueError(
                    f"FAMNNClassifier learner must have the classifier's spec, capacity, parallel (with at least "
                    f"two blocks) and label width {mine[1:]}, not {theirs[1:]}"
                )
        blocks = math.ceil(C / parallel)
        lo = self.min_depth(parallel, blocks)
        depth = lo if depth is None else depth
        message = f"FAMNNClassifier depth must be an integer >= {lo} for parallel={parallel}, not {depth!r}"
        if isinstance(depth, bool) or not isinstance(depth, int):
            raise TypeError(message)
        if depth < lo:
            raise ValueError(message)
        self.spec, self.net, self.n_classes, self.parallel, self.tag_width = spec, net, n_classes, parallel, tag_width
        self.capacity, self.host, self.learner, self.parity = C, host, learner, parity
        self.blocks, self.tree_levels, self.depth = blocks, (parallel - 1).bit_length(), depth
        self.label_width = max(1, n_classes.bit_length())
        self.index_width = index_width(C)
        self.word_width = 2 * spec.m * spec.n + spec.sum_width
        # A host read returns the word as stored, with its parity bit (famnn.model.memory's words).
        pb = int(parity)
        self.data_width = max(self.word_width + pb, self.label_width + pb, spec.sum_width + pb, index_width(C + 1))
        w_init, l_init = memory_init(
            spec,
            capacity=C,
            parallel=parallel,
            weights=net.weights_,
            labels=net.labels_,
            norms=getattr(net, "norms_", None),
            parity=parity,
            label_width=self.label_width,
        )
        w_shape = data.ArrayLayout(weight_word_layout(spec, parity), parallel)
        l_shape = data.ArrayLayout(unsigned(self.label_width + pb), parallel)
        if learner is not None:
            # The learner's memories, which it writes; the classifier only reads them.
            self.wmem, self.lmem = learner.wmem, learner.lmem
        elif blocks > 1:
            self.wmem = Memory(shape=w_shape, depth=blocks, init=w_init)
            self.lmem = Memory(shape=l_shape, depth=blocks, init=l_init)
        else:
            # One block (P = C): every category is read in every cycle, so the storage is one
            # wide register, read without a port (a memory of one word would have an address of
            # no bits). It changes only between decisions, so it needs no read register.
            self.wmem = RegisterFile(shape=w_shape, init=w_init[0], name="wmem")
            self.lmem = RegisterFile(shape=l_shape, init=l_init[0], name="lmem")
        ports = {
            "i": In(stream.Signature(input_layout(spec, tag_width))),
            "o": Out(stream.Signature(result_layout(C, n_classes, tag_width, parity=parity))),
            "count": Out(unsigned(index_width(C + 1))),
        }
        if learner is not None:
            ports |= {"committed": In(unsigned(index_width(C + 1))), "threshold": In(unsigned(spec.sum_width))}
            ports |= {"busy": Out(1)}
        if host:
            wr, rd = host_layouts(index_width=self.index_width, data_width=self.data_width, parity=parity)
            ports |= {
                "wr": In(stream.Signature(wr)),
                "rd": In(stream.Signature(rd)),
                "rdata": Out(stream.Signature(unsigned(self.data_width))),
            }
        super().__init__(ports)

    @staticmethod
    def min_depth(parallel: int, blocks: int = 1) -> int:
        """Registers from issue to the output register: weights, minima, partial sums, sums, four
        per comparator-tree level (products, their fabric copy, choice, winners), and, when there
        are several blocks, the memory words' fabric register (word) and seven for the fold (fin,
        fprod, fchoice, combine, cprod, chold, cchoice)."""
        return 4 + 4 * (parallel - 1).bit_length() + (8 if blocks > 1 else 0)

    @property
    def latency(self) -> int:
        return self.blocks + self.depth + 1

    @property
    def interval(self) -> int:
        """Cycles between accepted inputs at full throughput."""
        return self.blocks

    def contents(self, ctx) -> tuple[list[int], list[int]]:
        """In a simulation testbench: every category's raw weight word and its label, as ints."""
        P = self.parallel
        if self.blocks == 1:
            blocks, labels = [ctx.get(self.wmem.data)], [ctx.get(self.lmem.data)]
        else:
            blocks = [ctx.get(self.wmem.data[b]) for b in range(self.blocks)]
            labels = [ctx.get(self.lmem.data[b]) for b in range(self.blocks)]
        words = [blocks[j // P][j % P].as_value().value for j in range(self.capacity)]
        return words, [int(labels[j // P][j % P]) for j in range(self.capacity)]

    def elaborate(self, platform):
        m = Module()
        spec, net, P, B, C = self.spec, self.net, self.parallel, self.blocks, self.capacity
        M2, n, sw, pw, lw = 2 * spec.m, spec.n, spec.sum_width, spec.product_width, self.label_width
        tw = max(1, self.tag_width)
        lane = lane_layout(spec, C, lw)
        row = data.ArrayLayout(unsigned(n), M2)
        stall = Signal()

        # The count and the threshold describe the memories, which a reset does not clear.
        if self.learner is None:
            count = Signal(index_width(C + 1), init=net.n_categories, reset_less=True)
            m.submodules.wmem = wmem = self.wmem
            m.submodules.lmem = lmem = self.lmem
        else:  # the learner's count and memories (a submodule of the learner)
            count, wmem, lmem = self.committed, self.wmem, self.lmem
        m.d.comb += self.count.eq(count)
        rd_w, rd_l = wmem.read_port(), lmem.read_port()

        m.submodules.issue = issue = BlockIssue(layout=self.i.payload.shape(), blocks=B)
        m.submodules.coder = coder = ComplementCoder(spec=spec)
        threshold = Signal(sw, name="threshold")  # the host's register or the learner's
        tests = itertools.count()

        def vigilance(s):
            """``S >= theta`` for the match ``s``, by a :class:`VigilanceTest` of its own."""
            variable = self.host or self.learner is not None
            k = next(tests)
            m.submodules[f"vigilance{k or ''}"] = test = VigilanceTest(spec=spec, theta=None if variable else net.theta)
            m.d.comb += test.s.eq(s)
            if variable:
                m.d.comb += test.threshold.eq(threshold)
            return test.resonant

        m.submodules.result = result = OutputRegister(layout=self.o.payload.shape())
        wiring.connect(m, wiring.flipped(self.i), issue.i)
        wiring.connect(m, result.o, wiring.flipped(self.o))
        m.d.comb += [issue.en.eq(~stall), coder.x.eq(issue.data.x)]

        # The memories are read in the cycle a block is issued: their read registers are the
        # sel stage's weights, so they advance with the pipeline.
        blk = issue.block
        m.d.comb += [rd_w.en.eq(~stall), rd_l.en.eq(~stall), rd_w.addr.eq(blk), rd_l.addr.eq(blk)]

        # The control of a block: valid, its parity and place for the fold, the tag.
        perr = {"perr": 1} if self.parity else {}  # a word of the block failed its parity check
        ctl = data.StructLayout({"valid": 1, "last": 1, "first": 1, "firstp": 1, "tag": unsigned(tw), **perr})
        pipe = Pipeline(
            m,
            en=~stall,
            ctl=pack(
                ctl,
                valid=issue.valid,
                last=blk == B - 1,
                first=blk == 0,
                firstp=blk < FOLD_ACCUMULATORS,
                tag=issue.data.tag,
                **{k: Const(0, 1) for k in perr},
            ),
        )

        # -- 1. sel: the block's categories, one per lane: the memory words and j, ok -----------
        place = data.StructLayout({"j": lane["j"].shape, "ok": 1})
        sel = pipe.stage(
            "sel",
            i=(row, coder.i),
            at=(data.ArrayLayout(place, P), [{"j": blk * P + k, "ok": blk * P + k < count} for k in range(P)]),
        )
        words, labels = rd_w.data, rd_l.data
        if B > 1:
            # -- 1b. word: the memory words again, in fabric registers: a block RAM's read data
            # come late in the cycle (an ECP5 DP16KD's clock-to-out is 5.8 ns; issue 14).
            sel = pipe.stage(
                "word",
                i=(row, sel.i),
                at=(data.ArrayLayout(place, P), sel.at),
                w=(words.shape(), words),
                l=(labels.shape(), labels),
            )
            words, labels = sel.w, sel.l
        category = data.StructLayout({"W": unsigned(sw), "j": lane["j"].shape, "ok": 1, "label": unsigned(lw)})
        # With parity, a committed category whose weight word or label word fails its check is
        # left out of the choice (ok low), and the block is marked.
        ok = [sel.at[k].ok for k in range(P)]
        if self.parity:
            bad = [words[k].as_value().xor() | labels[k].xor() for k in range(P)]
            pipe.ctl = pack(
                ctl,
                **{n: pipe.ctl[n] for n, _ in ctl if n != "perr"},
                perr=Cat(*[o & b for o, b in zip(ok, bad)]).any(),
            )
            ok = [o & ~b for o, b in zip(ok, bad)]

        # -- 2. min and 3. sum: one MinSum per lane --------------------------------------------
        matches = []
        for k in range(P):
            m.submodules[f"minsum{k}"] = minsum = MinSum(spec=spec, pipelined=True, split=True)
            m.d.comb += [minsum.i.eq(sel.i), minsum.w.eq(words[k].w), minsum.en.eq(~stall)]
            matches.append(minsum.s)
        mid = pipe.stage(
            "min",
            cat=(
                data.ArrayLayout(category, P),
                [{"W": words[k].norm, "j": sel.at[k].j, "ok": ok[k], "label": labels[k][:lw]} for k in range(P)],
            ),
        )
        mid = pipe.stage("part", cat=(data.ArrayLayout(category, P), mid.cat))  # beside MinSum's partial sums
        sums = pipe.stage(
            "sum",
            lanes=(
                data.ArrayLayout(lane, P),
                [
                    {
                        "S": matches[k],
                        "W": mid.cat[k].W,
                        "j": mid.cat[k].j,
                        "ok": mid.cat[k].ok,
                        "label": mid.cat[k].label,
                    }
                    for k in range(P)
                ],
            ),
        )

        # -- 4. the comparator tree: cross products, then compare and select, per level --------
        crosses, choices = itertools.count(), itertools.count()

        def multiply(x, y, registered_inputs=True):
            """``x y`` two advancing cycles later (one without ``registered_inputs``): a
            :class:`Multiplier` (CrossProducts' products)."""
            m.submodules[f"mul{next(crosses)}"] = mul = Multiplier(
                a_shape=unsigned(sw), b_shape=unsigned(sw), target=self.target, registered_inputs=registered_inputs
            )
            m.d.comb += [mul.a.eq(x), mul.b.eq(y), mul.en.eq(~stall)]
            return mul.p[:pw]  # exact: S W <= sum_max ** 2

        def products(a, b, registered_inputs=True):
            """``x_a = S_a W_b``, ``x_b = S_b W_a`` of the lanes that the next stage loads (of
            the lanes in a stage, without ``registered_inputs``)."""
            return {"x_a": multiply(a.S, b.W, registered_inputs), "x_b": multiply(b.S, a.W, registered_inputs)}

        def b_beats_a(pair):
            m.submodules[f"choice{next(choices)}"] = choice = ChoiceCompare(spec=spec)
            m.d.comb += [
                choice.x_a.eq(pair.x_b),
                choice.x_b.eq(pair.x_a),
                choice.s_a.eq(pair.b.S),
                choice.s_b.eq(pair.a.S),
            ]
            return choice.a_beats_b

        # ok = j < count is low only in trailing lanes of a block: the tree's trailing mask holds
        # (not with parity, which can clear any lane's ok).
        best = reduce_tree(
            [sums.lanes[k] for k in range(P)],
            better=b_beats_a,
            prepared=products,
            lanes_next=[pipe.next("sum").lanes[k] for k in range(P)],
            pipe=pipe,
            trailing_mask=not self.parity,
            decide=True,
            hold=True,
        )

        # -- 5. padding, so that two classifiers of one top finish together -------------------
        for k in range(self.depth - self.min_depth(P, B)):
            best = pipe.stage(f"pad{k}", lane=(lane, best)).lane

        # Inputs accepted whose result has not reached the output register: the memories are read
        # at issue, the threshold at the end, so a write waits until there is none. The count
        # takes an accepted input one cycle late (``taken_r``, a register), so that the issue
        # stage's handshake does not reach the counter's carry chain in the same cycle (ECP5's
        # critical path at P = 2, issue 14); ``taken_r`` itself counts as in flight meanwhile.
        inflight = Signal(range(self.latency + 2))
        taken, done = issue.i.valid & issue.i.ready, result.i.valid & result.i.ready
        taken_r = Signal()
        m.d.sync += [taken_r.eq(taken), inflight.eq(inflight + taken_r - done)]
        theta_bad = Const(0, 1)
        if self.host:
            theta = Signal(sw, init=net.theta, reset_less=True)
            theta_parity = None
            if self.parity:
                theta_parity = Signal(init=int(net.theta).bit_count() & 1, reset_less=True)
                theta_bad = theta.xor() ^ theta_parity  # used as read, only marked
            m.d.comb += threshold.eq(theta)
            # With none in flight the issue stage is idle and the pipeline unstalled, so an input
            # offered is an input taken: testing its valid, not its transfer, keeps the issue
            # logic (block index, stall) off the path to the memories' write ports (issue 14).
            free = (inflight == 0) & ~taken_r & ~issue.i.valid
            self._host(
                m,
                issue=issue,
                free=free,
                stall=stall,
                rd_w=rd_w,
                rd_l=rd_l,
                count=count,
                theta=theta,
                theta_parity=theta_parity,
            )
        if self.learner is not None:
            m.d.comb += [threshold.eq(self.threshold), self.busy.eq((inflight != 0) | taken_r | taken)]

        def emit(valid, win, resonant, perr=None):
            """The result of an input into the output register (stalls when it is full)."""
            if self.parity:
                m.d.comb += result.i.payload.parity_error.eq(perr | theta_bad)
            m.d.comb += [
                result.i.valid.eq(valid),
                result.i.payload.label.eq(Mux(win.ok, win.label, 0)),
                result.i.payload.category.eq(Mux(win.ok, win.j, 0)),
                result.i.payload.unfamiliar.eq(~resonant | ~win.ok),
                result.i.payload.tag.eq(pipe.ctl.tag),
                stall.eq(valid & ~result.i.ready),
            ]

        if B == 1:  # every block is a whole input: the tree's winner is the result
            emit(pipe.ctl.valid, best, vigilance(best.S), pipe.ctl.perr if self.parity else None)
            return m

        # -- the fold, B > 1: the block winners go to three accumulators, blocks b mod 3, each a
        # three-cycle loop through the registers of the fold: ``fin`` (the block's winner and its
        # accumulator, the multipliers' operands), ``fprod`` (their cross products, the
        # multipliers' output registers), ``fchoice`` (the pair and the compare's choice bit),
        # whose select loads the accumulator into ``fin`` again three blocks later. So a compare
        # and the select it drives are in two cycles (compare, then select, in one was ECP5's
        # critical path at P = 2, issue 14). After the last block the accumulators (two when
        # B = 2) are combined: ``combine`` (operands), ``cprod`` (the products of every pair),
        # ``chold`` (the products in fabric registers), ``cchoice`` (each pair's choice bit), then
        # the select into the output register.
        held = data.StructLayout(
            {"S": unsigned(sw), "W": unsigned(sw), "j": lane["j"].shape, "ok": 1, "label": unsigned(lw)}
        )
        K = min(FOLD_ACCUMULATORS, B)
        nacc = signals(held, name="fold_acc")  # the accumulator after the block in fchoice
        fin = pipe.stage("fin", cand=(held, best), acc=(held, nacc))
        # The fold's loop: fin's operands come from the select, so they stay in fabric registers
        # (fin itself); only the products are the DSP's (ECP5: 7.6 ns of routing out of the DSP
        # and back in one cycle with its input registers, 97 MHz at P = 1).
        x_a, x_b = products(fin.cand, fin.acc, registered_inputs=False).values()
        fp = pipe.stage("fprod", cand=(held, fin.cand), acc=(held, fin.acc))
        m.submodules.fold_choice = choice = ChoiceCompare(spec=spec)
        m.d.comb += [
            choice.x_a.eq(x_a),
            choice.x_b.eq(x_b),
            choice.s_a.eq(fp.cand.S),
            choice.s_b.eq(fp.acc.S),
        ]
        # Blocks in order, so a block's winner is only ever later than its accumulator's: with no
        # committed category it never replaces one (and only trailing blocks lack them; with
        # parity any block may, so an accumulator without a candidate takes any that has one).
        # The first three blocks of an input start the accumulators afresh. The blocks of an
        # input are issued in consecutive advancing cycles, so block b + 3 is in fin when b's
        # accumulator is loaded there.
        if self.parity:
            take = fp.ctl.firstp | (fp.cand.ok & (~fp.acc.ok | choice.a_beats_b))
        else:
            take = fp.ctl.firstp | (fp.cand.ok & choice.a_beats_b)
        fc = pipe.stage("fchoice", cand=(held, fp.cand), acc=(held, fp.acc), take=(1, take))
        m.d.comb += nacc.eq(Mux(fc.take, fc.cand, fc.acc))

        done = data.StructLayout({"valid": 1, "tag": unsigned(tw), **perr})
        perr_in = {}
        if self.parity:  # the blocks' marks, or'ed over the input (the first block starts afresh)
            seen = Signal(name="perr_seen")
            with m.If(fc.ctl.valid & ~stall):
                m.d.sync += seen.eq(Mux(fc.ctl.first, 0, seen) | fc.ctl.perr)
            perr_in = {"perr": Mux(fc.ctl.first, 0, seen) | fc.ctl.perr}
        # With the last block in fchoice, its accumulator is nacc, block B - 2's is in fin (loaded
        # a cycle ago) and block B - 3's in fprod: all are loaded into combine, in block order.
        pipe.ctl = pack(done, valid=fc.ctl.valid & fc.ctl.last, tag=fc.ctl.tag, **perr_in)
        # One accumulator per register of the loop (fprod, fin, fchoice's select): the loop's
        # length is FOLD_ACCUMULATORS, so the constant names this structure, it does not tune it.
        loop = [fp.acc, fin.acc, nacc]
        assert len(loop) == FOLD_ACCUMULATORS
        accs = loop[FOLD_ACCUMULATORS - K :]
        cb = pipe.stage("combine", acc=(data.ArrayLayout(held, K), accs))
        pairs = [(p, q) for p in range(K) for q in range(p + 1, K)]
        # The combine's operands are combine itself, fabric registers, as the fold's are fin: the
        # select into the multipliers' own input registers was ECP5's critical path at P = 1
        # (the fold's products, compare, select, then the routing into the DSP; issue 14).
        prods = [products(cb.acc[q], cb.acc[p], registered_inputs=False) for p, q in pairs]
        # The vigilance test of every accumulator here, so that it does not follow the select.
        resonant = [vigilance(cb.acc[p].S) for p in range(K)]
        cp = pipe.stage(
            "cprod",
            acc=(data.ArrayLayout(held, K), cb.acc),
            resonant=(data.ArrayLayout(1, K), resonant),
        )
        # chold: the products again, in fabric registers, so that the compares read no DSP's
        # product register (the routing out of an ECP5 MULT18X18D into this compare was the
        # critical path at P = 4, issue 14).
        ch = pipe.stage(
            "chold",
            acc=(data.ArrayLayout(held, K), cp.acc),
            resonant=(data.ArrayLayout(1, K), cp.resonant),
            prods=(
                data.ArrayLayout(data.StructLayout({"x_a": unsigned(pw), "x_b": unsigned(pw)}), len(pairs)),
                prods,
            ),
        )
        # later[k]: accumulator q comes before p in the choice order (ties to the lower category).
        later = []
        for k, (p, q) in enumerate(pairs):
            a, b, x = ch.acc[q], ch.acc[p], ch.prods[k]
            m.submodules[f"combine_choice{k or ''}"] = choice = ChoiceCompare(spec=spec, index_width=len(a.j))
            m.d.comb += [
                choice.x_a.eq(x.x_a),
                choice.x_b.eq(x.x_b),
                choice.s_a.eq(a.S),
                choice.s_b.eq(b.S),
                choice.j_a.eq(a.j),
                choice.j_b.eq(b.j),
            ]
            later.append(a.ok & (~b.ok | choice.a_first))
        cc = pipe.stage(
            "cchoice",
            acc=(data.ArrayLayout(held, K), ch.acc),
            resonant=(data.ArrayLayout(1, K), ch.resonant),
            later=(data.ArrayLayout(1, len(pairs)), later),
        )
        # Accumulator k wins when it comes before every other (the order is total on the
        # accumulators that hold a candidate; with none, the last is taken, its ok low).
        before = {}
        for k, (p, q) in enumerate(pairs):
            before[p, q], before[q, p] = ~cc.later[k], cc.later[k]
        win, resonant_w = Signal(held), Signal()
        m.d.comb += [win.eq(cc.acc[K - 1]), resonant_w.eq(cc.resonant[K - 1])]
        for k in reversed(range(K - 1)):
            with m.If(Cat(*[before[k, o] for o in range(K) if o != k]).all()):
                m.d.comb += [win.eq(cc.acc[k]), resonant_w.eq(cc.resonant[k])]
        emit(cc.ctl.valid, win, resonant_w, cc.ctl.perr if self.parity else None)
        return m

    def _host(self, m, *, issue, free, stall, rd_w, rd_l, count, theta, theta_parity=None):
        """The host port: writes and reads of raw words between inputs (see the class docstring)."""
        P, C = self.parallel, self.capacity
        wr_w, wr_l = self.wmem.write_port(granularity=1), self.lmem.write_port(granularity=1)
        # A block of an input is issued in this cycle or held for the next: the read ports are busy.
        idle = ~issue.valid
        p = self.wr.payload
        # No request is taken while reset is high: a write would change a memory, which reset
        # does not clear (host_no_accept_in_reset, hw/proofs_ports.py).
        live = free & ~ResetSignal()
        m.d.comb += self.wr.ready.eq(live)
        # A write taken is made in the next cycle, from registers (``host_wr``, ``host_wr_valid``):
        # the memories' write enables then come from registers, not from the request's gates and
        # the reset (the reset -> every LUTRAM's write enable was ECP5's critical path at P = 4,
        # issue 14). Reset-less, as the memories: a write taken lands. A read or an input taken
        # in that cycle is served in the next, after the write.
        wq = Signal(p.shape(), name="host_wr", reset_less=True)
        wv = Signal(name="host_wr_valid", reset_less=True)
        wh = Signal(name="host_wr_high", reset_less=True)  # the data has a bit above the count's width
        m.d.sync += [wv.eq(self.wr.valid & live), wq.eq(p), wh.eq(p.data[len(count) :].any())]
        # The write address whether or not a write is made (only the enables depend on it).
        m.d.comb += [wr_w.addr.eq(wq.addr // P), wr_l.addr.eq(wq.addr // P)]
        with m.If(wv):
            host_write(m, wq, wr_w=wr_w, wr_l=wr_l, theta=theta, count=count, parallel=P, capacity=C,
                       word_width=self.word_width, label_width=self.label_width,
                       theta_parity=theta_parity, high=wh)  # fmt: skip

        # A read is taken in an idle, unstalled cycle with no input offered, so that no block is
        # issued in the next: the read ports read the taken address, from a register, in that
        # next cycle (``reading``), and the word is on the read registers in the one after, held
        # on rdata until it is taken. The address comes from registers, not from the handshake:
        # the host's request, through the top's gates, to the address of every LUTRAM was ECP5's
        # critical path at P = 2 (issue 14). A read costs one cycle more.
        # The word is picked out of the P lanes in two registered steps: its lane within each
        # group of READ_GROUP lanes (``host_group``, in the cycle ``waiting``), then its group and
        # the target (``picking``, into rdata). The P lanes' read registers lie beside their
        # lanes, across the chip: the P-to-1 select, then the target's, from haddr to rdata in one
        # cycle, was ECP5's critical path at P = 16 (11.86 ns, 10.1 of it routing; issue 14).
        q = self.rd.payload
        reading = Signal()  # the read ports read the host's address in this cycle
        waiting = Signal()  # the read ports deliver the host's word in this cycle
        picking = Signal()  # the word of each group of lanes is in host_group in this cycle
        target = Signal(Target)
        haddr = Signal(self.index_width)
        take = Signal()
        quiet = idle & ~stall & ~self.wr.valid & ~self.i.valid & ~reading
        m.d.comb += take.eq(self.rd.valid & quiet & ~picking & ~waiting & ~self.rdata.valid & ~ResetSignal())
        m.d.comb += self.rd.ready.eq(take)
        with m.If(take):
            m.d.sync += [haddr.eq(q.addr), target.eq(q.target)]
        # The pipeline may stall in that cycle: its sel stage then holds no block (none was
        # issued), so the read registers load the word all the same.
        with m.If(reading):
            m.d.comb += [rd_w.addr.eq(haddr // P), rd_l.addr.eq(haddr // P), rd_w.en.eq(1), rd_l.en.eq(1)]
        m.d.sync += [reading.eq(take), waiting.eq(reading), picking.eq(waiting)]

        def lane_of(index, shape, lanes):
            out = Signal(shape)
            with m.Switch(index):
                for k, value in enumerate(lanes):
                    with m.Case(k):
                        m.d.comb += out.eq(value)
            return out

        pb = int(self.parity)
        G = min(P, READ_GROUP)
        groups = -(-P // G)
        wl = weight_word_layout(self.spec, self.parity)
        entry = data.StructLayout({"w": wl, "l": unsigned(self.label_width + pb)})
        picked = Signal(data.ArrayLayout(entry, groups), name="host_group", reset_less=True)
        lane = haddr % P
        members = [range(g * G, min(P, (g + 1) * G)) for g in range(groups)]
        in_group = [
            {
                "w": lane_of(lane % G, wl, [rd_w.data[k] for k in ks]),
                "l": lane_of(lane % G, entry["l"].shape, [rd_l.data[k] for k in ks]),
            }
            for ks in members
        ]
        # The threshold and the count are read in the same cycle as before the two steps, so that a
        # write taken after the read is never seen by it.
        stored_theta = theta if theta_parity is None else Cat(theta, theta_parity)
        other = Signal(len(self.rdata.payload), name="host_other", reset_less=True)
        with m.If(waiting):
            for g in range(groups):
                m.d.sync += [picked[g].w.eq(in_group[g]["w"]), picked[g].l.eq(in_group[g]["l"])]
            m.d.sync += other.eq(Mux(target == Target.THETA, stored_theta, count))
        one = lane_of(lane // G, entry, [picked[g] for g in range(groups)])
        word, label = one.w, one.l
        with m.If(self.rdata.valid & self.rdata.ready):
            m.d.sync += self.rdata.valid.eq(0)
        with m.If(picking):
            m.d.sync += [
                self.rdata.valid.eq(1),
                self.rdata.payload.eq(
                    Mux(
                        target == Target.W,
                        word.as_value(),
                        Mux(target == Target.LABEL, label, other),
                    )
                ),
            ]
