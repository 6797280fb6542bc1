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

from amaranth import Array, Const, Module, Mux, Signal, unsigned
from amaranth.lib import data, stream, wiring
from amaranth.lib.wiring import In, Out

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


def result_layout(net: IntSFAM, n_classes: int, tag_width: int = 1) -> data.StructLayout:
    """A classifier's result: the class, the winning category, the unfamiliar flag, the tag."""
    return data.StructLayout(
        {
            "label": unsigned(max(1, n_classes.bit_length())),
            "category": unsigned(index_width(net.n_categories)),
            "unfamiliar": 1,
            "tag": unsigned(max(1, tag_width)),
        }
    )


def lane_layout(spec: FixedSpec, n_categories: int) -> data.StructLayout:
    """A lane of the choice: a category's match ``S``, size ``W = |w|``, index ``j``, and ``ok``
    (the lane holds a category; the padding lanes of a last block do not)."""
    sw = unsigned(spec.sum_width)
    return data.StructLayout({"S": sw, "W": sw, "j": unsigned(index_width(n_categories)), "ok": 1})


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

    Ports
    -----
    i : In(ArrayLayout(unsigned(n), 2M)) - the complement-coded input
    w : In(ArrayLayout(unsigned(n), 2M)) - the category's weights
    en : In(1) - load the minima (only with ``pipelined``)
    s : Out(unsigned(sum_width)) - ``S``

    Logic: 2M comparators, then an adder tree of depth ``ceil(log2(2M))``.
    Latency (:attr:`latency`): 0, or 1 enabled cycle with ``pipelined``.
    """

    def __init__(self, *, spec: FixedSpec, pipelined: bool = False):
        self.spec, self.pipelined = spec, bool(pipelined)
        row = data.ArrayLayout(unsigned(spec.n), 2 * spec.m)
        ports = {"i": In(row), "w": In(row), "s": Out(unsigned(spec.sum_width))}
        if self.pipelined:
            ports["en"] = In(1)
        super().__init__(ports)

    @property
    def latency(self) -> int:
        return 1 if self.pipelined else 0

    def elaborate(self, platform):
        m = Module()
        M2 = 2 * self.spec.m
        pipe = Pipeline(m, en=self.en if self.pipelined else None)
        mins = pipe.register(
            "mins",
            data.ArrayLayout(unsigned(self.spec.n), M2),
            [Mux(self.i[k] < self.w[k], self.i[k], self.w[k]) for k in range(M2)],
        )
        m.d.comb += self.s.eq(adder_tree(mins[k] for k in range(M2)))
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

    Ports
    -----
    x_a, x_b : In(unsigned(product_width)) - ``S_a W_b`` and ``S_b W_a``
    s_a, s_b : In(unsigned(sum_width)) - ``S_a`` and ``S_b``
    a_beats_b : Out(1) - ``x_a > x_b``, or ``x_a == x_b`` and ``S_a > S_b``
    tie : Out(1) - ``x_a == x_b`` and ``S_a == S_b``: neither beats the other

    On equal choices the larger match wins, since ``alpha > 0`` in Eq. 3 favours it. A full tie
    is not a win, so a caller keeps its earlier candidate (ties go to the lower index).
    Logic: two comparators of ``product_width`` and ``sum_width`` bits. Latency 0.
    """

    latency = 0

    def __init__(self, *, spec: FixedSpec):
        self.spec = spec
        s, x = unsigned(spec.sum_width), unsigned(spec.product_width)
        super().__init__({"x_a": In(x), "x_b": In(x), "s_a": In(s), "s_b": In(s), "a_beats_b": Out(1), "tie": Out(1)})

    def elaborate(self, platform):
        m = Module()
        same = self.x_a == self.x_b
        m.d.comb += [
            self.a_beats_b.eq((self.x_a > self.x_b) | (same & (self.s_a > self.s_b))),
            self.tie.eq(same & (self.s_a == self.s_b)),
        ]
        return m


class VigilanceTest(wiring.Component):
    """The vigilance test ``S >= theta``, ``theta = ceil(rho M Q)`` (paper, Eq. 4, in integers).

    Parameters
    ----------
    spec : FixedSpec
    theta : int in [0, sum_max]

    Ports
    -----
    s : In(unsigned(sum_width)) - the match ``S`` of a category
    resonant : Out(1) - ``S >= theta``; the classifier's unfamiliar flag is its negation

    Latency 0 (combinational).
    """

    latency = 0

    def __init__(self, *, spec: FixedSpec, theta: int):
        if isinstance(theta, bool) or not isinstance(theta, numbers.Integral):
            raise TypeError(f"VigilanceTest theta must be an integer, not {theta!r}")
        if not 0 <= theta <= spec.sum_max:
            raise ValueError(f"VigilanceTest theta must lie in [0, {spec.sum_max}], not {theta}")
        self.spec, self.theta = spec, int(theta)
        super().__init__({"s": In(unsigned(spec.sum_width)), "resonant": Out(1)})

    def elaborate(self, platform):
        m = Module()
        m.d.comb += self.resonant.eq(self.s >= self.theta)
        return m


class FAMNNClassifier(wiring.Component):
    """A trained SFAM classifier in hardware: a stream of inputs in, a stream of classes out.

    Parameters
    ----------
    spec : FixedSpec
    net : IntSFAM
        Its weights and category-to-class map become constants.
    n_classes : int
        Classes (6 for FAMNN1, 30 for FAMNN2); sets the label width.
    parallel : int in [1, n_categories]
        ``P``, the categories compared per clock.
    tag_width : int
        Bits carried unchanged from the input to its result (side-band).
    depth : int, optional
        Pipeline registers between the issue of a block and the output register; at least
        :meth:`min_depth` (the default). A top pads the shallower of two classifiers so that
        both finish together.

    Ports
    -----
    i : In(stream.Signature(input_layout)) - ``{x: M x n, tag}``
    o : Out(stream.Signature(result_layout)) - ``{label, category, unfamiliar, tag}``

    Pipeline
    --------
    A :class:`~famnn.hw.pipeline.BlockIssue` splits each accepted input into
    ``B = ceil(C / P)`` blocks of ``P`` categories, one per clock. A block passes through the
    registered stages of a :class:`~famnn.hw.pipeline.Pipeline`:

    1. ``sel``: the complement-coded input (:class:`ComplementCoder`) and each lane's weights,
       ``W_j`` and ``j`` (constants, multiplexed on the block index);
    2. ``min``: the minima, inside each lane's :class:`MinSum` (``pipelined``);
    3. ``sum``: each lane ``{S, W, j, ok}``;
    4. for each of the ``L = ceil(log2 P)`` levels of the comparator tree
       (:func:`~famnn.hw.pipeline.reduce_tree`), a stage of :class:`CrossProducts` and a stage
       of :class:`ChoiceCompare` and select, ties to the lower index;
    5. padding up to ``depth``.

    With ``B > 1`` the block winners are folded into two accumulators, even and odd blocks,
    each with a two-cycle loop (products, compare); after the last block the two are combined
    (products, compare; ties to the lower category). The winner's ``S`` goes through the
    :class:`VigilanceTest`, and the label, category and flag into the
    :class:`~famnn.hw.pipeline.OutputRegister`.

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
    ):
        C = net.n_categories
        message = f"FAMNNClassifier parallel must be an integer in [1, {C}] (the categories), not {parallel!r}"
        if isinstance(parallel, bool) or not isinstance(parallel, int):
            raise TypeError(message)
        if not 1 <= parallel <= C:
            raise ValueError(message)
        if net.spec != spec:
            raise ValueError(f"FAMNNClassifier net was made for {net.spec!r}, not for spec {spec!r}")
        blocks = math.ceil(C / parallel)
        lo = self.min_depth(parallel, blocks)
        depth = lo if depth is None else depth
        message = f"FAMNNClassifier depth must be an integer >= {lo} for parallel={parallel}, not {depth!r}"
        if isinstance(depth, bool) or not isinstance(depth, int):
            raise TypeError(message)
        if depth < lo:
            raise ValueError(message)
        self.spec, self.net, self.n_classes, self.parallel, self.tag_width = spec, net, n_classes, parallel, tag_width
        self.blocks, self.tree_levels, self.depth = blocks, (parallel - 1).bit_length(), depth
        super().__init__(
            {
                "i": In(stream.Signature(input_layout(spec, tag_width))),
                "o": Out(stream.Signature(result_layout(net, n_classes, tag_width))),
            }
        )

    @staticmethod
    def min_depth(parallel: int, blocks: int = 1) -> int:
        """Registers from issue to the output register: weights, minima, sums, two per
        comparator-tree level, and, when there are several blocks, three for the fold."""
        return 3 + 2 * (parallel - 1).bit_length() + (3 if blocks > 1 else 0)

    @property
    def latency(self) -> int:
        return self.blocks + self.depth + 1

    @property
    def interval(self) -> int:
        """Cycles between accepted inputs at full throughput."""
        return self.blocks

    def elaborate(self, platform):
        m = Module()
        spec, net, P, B = self.spec, self.net, self.parallel, self.blocks
        C, M2, n, sw, pw = net.n_categories, 2 * spec.m, spec.n, spec.sum_width, spec.product_width
        tw = max(1, self.tag_width)
        lane = lane_layout(spec, C)
        row = data.ArrayLayout(unsigned(n), M2)
        stall = Signal()

        m.submodules.issue = issue = BlockIssue(layout=self.i.payload.shape(), blocks=B)
        m.submodules.coder = coder = ComplementCoder(spec=spec)
        m.submodules.vigilance = vigilance = VigilanceTest(spec=spec, theta=net.theta)
        m.submodules.result = result = OutputRegister(layout=self.o.payload.shape())
        wiring.connect(m, wiring.flipped(self.i), issue.i)
        wiring.connect(m, result.o, wiring.flipped(self.o))
        m.d.comb += [issue.en.eq(~stall), coder.x.eq(issue.data.x)]

        # The control of a block: valid, its parity and place for the fold, the tag.
        blk = issue.block
        ctl = data.StructLayout({"valid": 1, "last": 1, "par": 1, "firstp": 1, "tag": unsigned(tw)})
        pipe = Pipeline(
            m,
            en=~stall,
            ctl=pack(ctl, valid=issue.valid, last=blk == B - 1, par=blk[0], firstp=blk < 2, tag=issue.data.tag),
        )

        # -- 1. sel: the block's categories, one per lane (constants on the block index) -----------
        category = data.StructLayout({"W": unsigned(sw), "j": lane["j"].shape, "ok": 1})
        word = lambda r: sum(int(v) << (n * k) for k, v in enumerate(r))  # noqa: E731
        weights, categories = [], []
        for k in range(P):
            js = [b * P + k for b in range(B)]
            weights.append(Array([Const(word(net.weights_[j]) if j < C else 0, M2 * n) for j in js])[blk])
            categories.append(
                {
                    "W": Array([Const(int(net.weights_[j].sum()) if j < C else 0, sw) for j in js])[blk],
                    "j": blk * P + k,
                    "ok": Array([Const(int(j < C), 1) for j in js])[blk],
                }
            )
        sel = pipe.stage(
            "sel",
            i=(row, coder.i),
            w=(data.ArrayLayout(row, P), weights),
            cat=(data.ArrayLayout(category, P), categories),
        )

        # -- 2. min and 3. sum: one MinSum per lane --------------------------------------------
        matches = []
        for k in range(P):
            m.submodules[f"minsum{k}"] = minsum = MinSum(spec=spec, pipelined=True)
            m.d.comb += [minsum.i.eq(sel.i), minsum.w.eq(sel.w[k]), minsum.en.eq(~stall)]
            matches.append(minsum.s)
        mid = pipe.stage("min", cat=(data.ArrayLayout(category, P), sel.cat))
        sums = pipe.stage(
            "sum",
            lanes=(
                data.ArrayLayout(lane, P),
                [{"S": matches[k], "W": mid.cat[k].W, "j": mid.cat[k].j, "ok": mid.cat[k].ok} for k in range(P)],
            ),
        )

        # -- 4. the comparator tree: cross products, then compare and select, per level --------
        crosses, choices = itertools.count(), itertools.count()

        def products(a, b):
            m.submodules[f"cross{next(crosses)}"] = cross = CrossProducts(spec=spec)
            m.d.comb += [cross.s_a.eq(a.S), cross.w_a.eq(a.W), cross.s_b.eq(b.S), cross.w_b.eq(b.W)]
            return {"x_a": (unsigned(pw), cross.x_a), "x_b": (unsigned(pw), cross.x_b)}

        def b_beats_a(pair):
            m.submodules[f"choice{next(choices)}"] = choice = ChoiceCompare(spec=spec)
            m.d.comb += [
                choice.x_a.eq(pair.x_b),
                choice.x_b.eq(pair.x_a),
                choice.s_a.eq(pair.b.S),
                choice.s_b.eq(pair.a.S),
            ]
            return choice.a_beats_b

        best = reduce_tree(
            [sums.lanes[k] for k in range(P)], better=b_beats_a, prepare=products, pipe=pipe, trailing_mask=True
        )

        # -- 5. padding, so that two classifiers of one top finish together -------------------
        for k in range(self.depth - self.min_depth(P, B)):
            best = pipe.stage(f"pad{k}", lane=(lane, best)).lane

        labels = Array([Const(int(c), max(1, self.n_classes.bit_length())) for c in net.labels_])

        def emit(valid, s, j, tag):
            """The result of an input into the output register (stalls when it is full)."""
            m.d.comb += [
                vigilance.s.eq(s),
                result.i.valid.eq(valid),
                result.i.payload.label.eq(labels[j]),
                result.i.payload.category.eq(j),
                result.i.payload.unfamiliar.eq(~vigilance.resonant),
                result.i.payload.tag.eq(tag),
                stall.eq(valid & ~result.i.ready),
            ]

        if B == 1:  # every block is a whole input: the tree's winner is the result
            emit(pipe.ctl.valid, best.S, best.j, pipe.ctl.tag)
            return m

        # -- the fold, B > 1: even and odd blocks go to two accumulators, each with a two-cycle
        # loop (products, then compare), and the two are combined after the last block.
        held = data.StructLayout({"S": unsigned(sw), "W": unsigned(sw), "j": lane["j"].shape})
        acc = [signals(held, name=f"acc{p}") for p in (0, 1)]
        par = pipe.ctl.par
        m.submodules.fold_cross = cross = CrossProducts(spec=spec)
        m.d.comb += [
            cross.s_a.eq(best.S),
            cross.w_a.eq(best.W),
            cross.s_b.eq(Mux(par, acc[1].S, acc[0].S)),
            cross.w_b.eq(Mux(par, acc[1].W, acc[0].W)),
        ]
        fp = pipe.stage(
            "fprod",
            cand=(held, {"S": best.S, "W": best.W, "j": best.j}),
            x_a=(unsigned(pw), cross.x_a),
            x_b=(unsigned(pw), cross.x_b),
        )
        m.submodules.fold_choice = choice = ChoiceCompare(spec=spec)
        m.d.comb += [
            choice.x_a.eq(fp.x_a),
            choice.x_b.eq(fp.x_b),
            choice.s_a.eq(fp.cand.S),
            choice.s_b.eq(Mux(fp.ctl.par, acc[1].S, acc[0].S)),
        ]
        take = fp.ctl.firstp | choice.a_beats_b
        for p in (0, 1):
            with m.If(fp.ctl.valid & ~stall & (fp.ctl.par == p) & take):
                m.d.sync += acc[p].eq(fp.cand)

        done = data.StructLayout({"valid": 1, "tag": unsigned(tw)})
        pipe.ctl = pack(done, valid=fp.ctl.valid & fp.ctl.last, tag=fp.ctl.tag)
        pipe.stage("combine")
        m.submodules.combine_cross = cross = CrossProducts(spec=spec)
        m.d.comb += [cross.s_a.eq(acc[1].S), cross.w_a.eq(acc[1].W), cross.s_b.eq(acc[0].S), cross.w_b.eq(acc[0].W)]
        cp = pipe.stage(
            "cprod",
            acc=(data.ArrayLayout(held, 2), acc),
            x_a=(unsigned(pw), cross.x_a),
            x_b=(unsigned(pw), cross.x_b),
        )
        m.submodules.combine_choice = choice = ChoiceCompare(spec=spec)
        m.d.comb += [
            choice.x_a.eq(cp.x_a),
            choice.x_b.eq(cp.x_b),
            choice.s_a.eq(cp.acc[1].S),
            choice.s_b.eq(cp.acc[0].S),
        ]
        odd = Signal()
        m.d.comb += odd.eq(choice.a_beats_b | (choice.tie & (cp.acc[1].j < cp.acc[0].j)))
        emit(cp.ctl.valid, Mux(odd, cp.acc[1].S, cp.acc[0].S), Mux(odd, cp.acc[1].j, cp.acc[0].j), cp.ctl.tag)
        return m
