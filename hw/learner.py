"""SFAM fast learning in hardware: :class:`SFAMLearner`, weights and labels in RAM.

One sample at a time, the learner does exactly what :func:`famnn.model.sfam.learn_sample` does
with the arithmetic of :class:`famnn.model.fixed.IntArithmetic` and the capacity and label rules
of :class:`famnn.model.fixed.IntSFAM` (docs/learning-hw.md):

* candidates in decreasing choice ``S_j / |w_j|`` (cross products, no divider), then decreasing
  ``S_j``, then increasing index;
* a candidate resonates when ``S_j >= thr``; ``thr`` starts at ``theta``; one that resonates with
  another label raises it to ``S_j + step`` (match tracking, MT+) and the search goes on;
* the first resonating candidate with the sample's label learns, ``w <- min(I, w)``, and its
  stored norm becomes ``S_J``;
* none: a new category ``w = I`` (norm ``M Q``) if ``count < capacity``; else the sample is
  refused and nothing is written. A label outside ``1 .. n_classes`` is refused before any search.

The search is a sequence of passes over the committed categories, ``P`` categories (one memory
word) per clock from a single read port. A pass finds the best candidate, in the order above, among those with
``S_j >= thr``; since ``thr`` rises above every candidate already tried (``step >= 1``), that is
the next candidate the sequential search would try. With ``step = 0`` a tried candidate could
resonate again, so the pass also keeps only candidates after the last one tried in the order.

The rules are the classifier's own components (:mod:`famnn.hw.sfam`, issue 13 item 5), as
submodules: :class:`ComplementCoder`, a :class:`MinSum` per lane, a :class:`VigilanceTest` per
lane (``S_j >= thr``; its ``step`` widens the threshold to ``sum_max + step``) and one for an
inference's unfamiliar flag (``S < theta``), and :class:`CrossProducts` with :class:`ChoiceCompare`
for every comparison: the ``P`` lanes of a block by the classifier's argmax
(:func:`famnn.hw.pipeline.reduce_tree`, combinational here, ties to the lower lane), its winner
folded into the best so far (a strict win replaces it), and with ``step = 0`` the order against
the last candidate tried (``ChoiceCompare(index_width=...)``'s ties rule, the lower index first).

In learning the choice uses ``|w_j|`` summed from the weights read, as ``learn_sample`` does; in
inference it uses the stored norm, as the classifier and :meth:`IntSFAM.explain` do (they differ
only after an upset of a norm, :mod:`famnn.model.memory`).
"""

from __future__ import annotations

import json
import numbers

import numpy as np
from amaranth import Const, Module, Mux, ResetSignal, Signal, unsigned
from amaranth.lib import data, enum, stream, wiring
from amaranth.lib.memory import Memory
from amaranth.lib.wiring import In, Out
from amaranth.sim import Simulator

from famnn.hw import streams
from famnn.hw.pipeline import Pipeline, adder_tree, index_width, reduce_tree
from famnn.hw.sfam import (
    ChoiceCompare,
    ComplementCoder,
    CrossProducts,
    MinSum,
    Target,
    VigilanceTest,
    host_write,
)
from famnn.model.core.fixedpoint import FixedSpec, Quantiser
from famnn.model.fixed import IntSFAM
from famnn.model.training import train


class Outcome(enum.Enum, shape=2):
    """What the learner did with a command."""

    ACCEPTED = 0  #: an existing category resonated with the label and learnt the sample
    COMMITTED = 1  #: no category accepted it; a new one was committed, ``w = I``
    REFUSED = 2  #: no category accepted it and the memory is full, or its label is out of range
    INFERRED = 3  #: an inference: the winner by choice, no learning


def _check_int(name, value, *, low, high=None):
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"SFAMLearner {name} must be an integer, not {value!r}")
    if value < low or (high is not None and value > high):
        rng = f"[{low}, {high}]" if high is not None else f"an integer >= {low}"
        raise ValueError(f"SFAMLearner {name} must lie in {rng}, not {value!r}")
    return int(value)


class SFAMLearner(wiring.Component):
    """An SFAM classifier that learns: weights, norms and labels in memories, a command stream in.

    Parameters
    ----------
    spec : FixedSpec
        Widths: ``M`` inputs of ``n`` bits, ``sum_width``, ``product_width``.
    capacity : int >= 1
        ``C``, the categories the memories hold.
    n_classes : int >= 1
        ``K``: labels ``1 .. K`` learn; the label field is ``bits(K)`` wide.
    theta : int in [0, sum_max]
        The vigilance threshold at reset, ``spec.vigilance_threshold(rho)``; a host write changes it.
    step : int >= 0
        The match-tracking step ``spec.tracking_step(epsilon)``, fixed at generation.
    parallel : int in [1, capacity]
        ``P``, the categories compared per clock: each memory word holds ``P`` categories
        (category ``j`` in word ``j // P``, lane ``j % P``), ``ceil(C / P)`` words.
    weights, labels : optional
        The categories the core boots with (``count`` of them, at most ``C``): ``(count, 2M)`` codes
        and ``(count,)`` classes. Default: none (an empty memory, ``count = 0``).
    norms : optional
        Their stored norms; default the sums of the weights.

    Ports
    -----
    i : In(stream) ``{x: M x n, label, learn}`` - a sample to learn (``learn = 1``) or to classify
    o : Out(stream) ``{category, label, outcome: Outcome, unfamiliar}`` - one result per command:
        the category that learnt or won (0 when refused), its class (the sample's when refused),
        and, for an inference, whether the winner fails the vigilance ``S < theta`` (an inference
        on an empty memory answers category 0, label 0, unfamiliar)
    wr : In(stream) ``{target: Target, addr, data}`` - a host write of a raw memory word, taken
        only between commands (it takes effect before the next command)
    rd : In(stream) ``{target: Target, addr}`` and rdata : Out(stream) ``{data}`` - a host read
    count : Out - the committed categories; refused : Out(32) - the refused samples since reset

    Reset
    -----
    A reset aborts the command in flight (its result is never delivered) and clears ``refused``.
    The memories, ``count`` and ``theta`` keep their contents: the learner holds exactly the
    categories of the commands completed before the reset. A command's writes and its count
    update happen on one clock edge, so a reset never leaves half a sample learnt; if it comes
    after that edge but before the result is delivered, the sample is learnt unannounced.
    """

    def __init__(
        self,
        *,
        spec: FixedSpec,
        capacity: int,
        n_classes: int,
        theta: int,
        step: int,
        parallel: int = 1,
        weights=None,
        labels=None,
        norms=None,
    ):
        if not isinstance(spec, FixedSpec):
            raise TypeError(f"SFAMLearner spec must be a FixedSpec, not {spec!r}")
        self.spec = spec
        self.capacity = _check_int("capacity", capacity, low=1)
        self.n_classes = _check_int("n_classes", n_classes, low=1)
        self.theta = _check_int("theta", theta, low=0, high=spec.sum_max)
        self.step = _check_int("step", step, low=0)
        self.parallel = _check_int("parallel", parallel, low=1, high=self.capacity)
        self.blocks = -(-self.capacity // self.parallel)
        # At P = C there is one word; a memory of depth 1 has a zero-width address, which Amaranth writes
        # as [-1:0] and Verilator refuses. The memories keep a second, never-addressed word then.
        self.depth = max(2, self.blocks)
        M2, n, sw = 2 * spec.m, spec.n, spec.sum_width
        W = np.zeros((0, M2), dtype=np.int64) if weights is None else np.asarray(weights, dtype=np.int64)
        L = np.zeros(0, dtype=np.int64) if labels is None else np.asarray(labels, dtype=np.int64)
        if W.ndim != 2 or W.shape[1] != M2 or L.shape != (len(W),):
            raise ValueError(
                f"SFAMLearner weights must be (count, {M2}) with one label each; got {W.shape} and {L.shape}"
            )
        if len(W) > self.capacity:
            raise ValueError(f"SFAMLearner holds {len(W)} categories, more than its capacity {self.capacity}")
        N = W.sum(axis=1) if norms is None else np.asarray(norms, dtype=np.int64)
        self.label_width = max(1, self.n_classes.bit_length())
        self.index_width = index_width(self.capacity)
        self.word_width = M2 * n + sw
        self.init_count = len(W)
        self.init_words = [
            sum(int(v) << (k * n) for k, v in enumerate(row)) | (int(nm) << (M2 * n)) for row, nm in zip(W, N)
        ] + [0] * (self.capacity - len(W))
        self.init_labels = [int(v) for v in L] + [0] * (self.capacity - len(W))
        P, pad = self.parallel, self.blocks * self.parallel - self.capacity
        word = data.StructLayout({"w": data.ArrayLayout(unsigned(n), M2), "norm": unsigned(sw)})
        words = self.init_words + [0] * pad
        labs = self.init_labels + [0] * pad
        self.wmem = Memory(
            shape=data.ArrayLayout(word, P),
            depth=self.depth,
            init=[
                [
                    {"w": [(v >> (k * n)) & ((1 << n) - 1) for k in range(M2)], "norm": v >> (M2 * n)}
                    for v in words[b * P : (b + 1) * P]
                ]
                for b in range(self.blocks)
            ],
        )
        self.lmem = Memory(
            shape=data.ArrayLayout(unsigned(self.label_width), P),
            depth=self.depth,
            init=[labs[b * P : (b + 1) * P] for b in range(self.blocks)],
        )
        data_width = max(self.word_width, self.label_width, sw, self.index_width + 1)
        self.data_width = data_width
        cmd = data.StructLayout(
            {"x": data.ArrayLayout(unsigned(n), spec.m), "label": unsigned(self.label_width), "learn": 1}
        )
        res = data.StructLayout(
            {
                "category": unsigned(self.index_width),
                "label": unsigned(self.label_width),
                "outcome": Outcome,
                "unfamiliar": 1,
            }
        )
        super().__init__(
            {
                "i": In(stream.Signature(cmd)),
                "o": Out(stream.Signature(res)),
                "wr": In(
                    stream.Signature(
                        data.StructLayout(
                            {"target": Target, "addr": unsigned(self.index_width), "data": unsigned(data_width)}
                        )
                    )
                ),
                "rd": In(stream.Signature(data.StructLayout({"target": Target, "addr": unsigned(self.index_width)}))),
                "rdata": Out(stream.Signature(unsigned(data_width))),
                "count": Out(unsigned(index_width(self.capacity + 1))),
                "refused": Out(32),
            }
        )

    def contents(self, ctx) -> tuple[list[int], list[int]]:
        """In a simulation testbench: every category's raw weight word and its label, as ints."""
        P = self.parallel
        blocks = [ctx.get(self.wmem.data[b]) for b in range(self.blocks)]
        labels = [ctx.get(self.lmem.data[b]) for b in range(self.blocks)]
        words = [blocks[j // P][j % P].as_value().value for j in range(self.capacity)]
        return words, [int(labels[j // P][j % P]) for j in range(self.capacity)]

    def elaborate(self, platform):
        m = Module()
        spec, C, M2, n, sw = self.spec, self.capacity, 2 * self.spec.m, self.spec.n, self.spec.sum_width
        iw = self.index_width

        P = self.parallel
        m.submodules.wmem = wmem = self.wmem
        m.submodules.lmem = lmem = self.lmem
        wr_w, rd_w = wmem.write_port(granularity=1), wmem.read_port()
        wr_l, rd_l = lmem.write_port(granularity=1), lmem.read_port()
        word = wmem.shape.elem_shape

        # The count and the threshold describe the memories, which a reset does not clear: they are
        # reset-less, so that a reset aborts the command in flight and keeps what was learnt.
        count = Signal(index_width(C + 1), init=self.init_count, reset_less=True)
        refused = Signal(32)
        theta = Signal(sw, init=self.theta, reset_less=True)
        m.d.comb += [self.count.eq(count), self.refused.eq(refused)]

        # -- the sample
        m.submodules.coder = coder = ComplementCoder(spec=spec)
        x = Signal(data.ArrayLayout(unsigned(n), spec.m))
        label = Signal(self.label_width)
        learn = Signal()
        m.d.comb += coder.x.eq(x)
        I = coder.i  # noqa: E741

        cand = data.StructLayout(
            {"S": unsigned(sw), "W": unsigned(sw), "j": unsigned(iw), "label": unsigned(self.label_width)}
        )
        best = Signal(cand)
        found = Signal()
        last = Signal(cand)
        have_last = Signal()
        bd = Signal(range(self.depth))  # the block whose words the read ports deliver
        vd = Signal()  # ... and they are a block of the scan
        thr = None  # the search threshold, of the shape of VigilanceTest's threshold with this step

        def products(a, b):
            """The cross products of lanes a and b (the classifier's CrossProducts)."""
            m.submodules[f"cross{len(crosses)}"] = xp = CrossProducts(spec=spec)
            crosses.append(xp)
            m.d.comb += [xp.s_a.eq(a.S), xp.w_a.eq(a.W), xp.s_b.eq(b.S), xp.w_b.eq(b.W)]
            return {"x_a": (unsigned(spec.product_width), xp.x_a), "x_b": (unsigned(spec.product_width), xp.x_b)}

        def compare(a, b, x, *, index=False):
            """The classifier's ChoiceCompare of a against b, given their cross products ``x``; with
            ``index``, also its ties rule (``a_first``: the lower index wins a tie)."""
            m.submodules[f"choice{len(choices)}"] = cc = ChoiceCompare(spec=spec, index_width=iw if index else None)
            choices.append(cc)
            m.d.comb += [cc.x_a.eq(x["x_a"][1]), cc.x_b.eq(x["x_b"][1]), cc.s_a.eq(a.S), cc.s_b.eq(b.S)]
            if index:
                m.d.comb += [cc.j_a.eq(a.j), cc.j_b.eq(b.j)]
            return cc

        crosses, choices = [], []

        # -- P categories per clock: their match (MinSum), size (summed in learning, stored in
        # inference), label, and ok: committed and resonant (VigilanceTest against the search
        # threshold). The block's best by the classifier's argmax (reduce_tree, ties to the lower
        # lane), then folded into the best so far: a strictly better choice replaces it, so ties
        # keep the lower index (an earlier block).
        lane_l = data.StructLayout({**cand.members, "ok": 1})
        lanes = []
        for p in range(P):
            m.submodules[f"minsum{p}"] = minsum = MinSum(spec=spec)
            m.submodules[f"vigilance{p}"] = vig = VigilanceTest(spec=spec, theta=None, step=self.step)
            if thr is None:
                thr = Signal(vig.threshold.shape(), name="thr")
            w_p = rd_w.data[p]
            m.d.comb += [minsum.i.eq(I), minsum.w.eq(w_p.w), vig.s.eq(minsum.s), vig.threshold.eq(thr)]
            c_p = Signal(cand, name=f"cat{p}")
            m.d.comb += [
                c_p.S.eq(minsum.s),
                c_p.W.eq(Mux(learn, adder_tree(w_p.w[k] for k in range(M2)), w_p.norm)),
                c_p.j.eq(bd * P + p),
                c_p.label.eq(rd_l.data[p]),
            ]
            eligible = vd & (c_p.j < count) & vig.resonant
            if self.step == 0:
                # with step 0 a tried candidate keeps S >= thr: keep only those after it in the order
                eligible = eligible & (~have_last | compare(last, c_p, products(last, c_p), index=True).a_first)
            # the lane a signal of its own, so that its ok is not a function of its other fields
            # (a loop through one signal for Verilator, UNOPTFLAT)
            lane = Signal(lane_l, name=f"lane{p}")
            m.d.comb += [lane[k].eq(c_p[k]) for k, _ in cand] + [lane.ok.eq(eligible)]
            lanes.append(lane)
        win = reduce_tree(
            lanes,
            better=lambda pair: compare(pair.b, pair.a, {"x_a": (None, pair.x_b), "x_b": (None, pair.x_a)}).a_beats_b,
            prepare=products,
            pipe=Pipeline(m),
            name="lanes",
        )
        block_best = Signal(cand)
        m.d.comb += [block_best[k].eq(win[k]) for k, _ in cand]
        c = compare(block_best, best, products(block_best, best))
        take = Signal()
        m.d.comb += take.eq(win.ok & (~found | c.a_beats_b))
        cur, cur_found = Signal(cand, name="best_next"), Signal(name="found_next")
        m.d.comb += [cur.eq(Mux(take, block_best, best)), cur_found.eq(found | take)]

        # An inference's unfamiliar flag: the winner fails the vigilance, S < theta (the classifier's rule).
        m.submodules.familiar = familiar = VigilanceTest(spec=spec, theta=None)
        m.d.comb += [familiar.s.eq(best.S), familiar.threshold.eq(theta)]

        blk = Signal(range(self.blocks + 1))  # the next block to read
        raddr = Signal(range(self.depth))
        haddr = Signal(iw)  # a host read's address, held while its word waits on rdata
        m.d.comb += [rd_w.addr.eq(raddr), rd_l.addr.eq(raddr), raddr.eq(haddr // P)]

        def lane_of(array, index, shape):
            """``array[index]`` for a lane index that is a signal."""
            out = Signal(shape)
            with m.Switch(index):
                for q in range(P):
                    with m.Case(q):
                        m.d.comb += out.eq(array[q])
            return out

        best_word = lane_of(rd_w.data, best.j % P, word)
        host_word = lane_of(rd_w.data, haddr % P, word)
        host_label = lane_of(rd_l.data, haddr % P, unsigned(self.label_width))

        res = Signal(self.o.payload.shape())

        def result(**fields):
            return [getattr(res, k).eq(v) for k, v in fields.items()]

        m.d.comb += self.o.payload.eq(res)
        rtarget = Signal(Target)
        m.d.comb += self.rdata.payload.eq(
            Mux(
                rtarget == Target.W,
                host_word.as_value(),
                Mux(rtarget == Target.LABEL, host_label, Mux(rtarget == Target.THETA, theta, count)),
            )
        )

        full = count == C
        with m.FSM():
            with m.State("IDLE"):
                m.d.sync += vd.eq(0)
                # Nothing is taken while reset is high: a host write would change a memory,
                # which reset does not clear (host_no_accept_in_reset, hw/proofs_ports.py).
                with m.If(ResetSignal()):
                    pass
                with m.Elif(self.wr.valid):
                    m.d.comb += self.wr.ready.eq(1)
                    host_write(m, self.wr.payload, wr_w=wr_w, wr_l=wr_l, theta=theta, count=count, parallel=P,
                               capacity=C, word_width=self.word_width, label_width=self.label_width)  # fmt: skip
                with m.Elif(self.rd.valid):
                    m.d.comb += self.rd.ready.eq(1)
                    m.d.comb += raddr.eq(self.rd.payload.addr // P)
                    m.d.sync += [haddr.eq(self.rd.payload.addr), rtarget.eq(self.rd.payload.target)]
                    m.next = "RDATA"
                with m.Elif(self.i.valid):
                    m.d.comb += self.i.ready.eq(1)
                    p = self.i.payload
                    m.d.sync += [
                        x.eq(p.x),
                        label.eq(p.label),
                        learn.eq(p.learn),
                        found.eq(0),
                        have_last.eq(0),
                        blk.eq(0),
                        thr.eq(Mux(p.learn, theta, 0)),
                    ]
                    bad = (p.label == 0) | (p.label > self.n_classes)
                    with m.If(p.learn & bad):
                        m.d.sync += [
                            result(category=0, label=p.label, outcome=Outcome.REFUSED, unfamiliar=0),
                            refused.eq(refused + 1),
                        ]
                        m.next = "OUT"
                    with m.Elif(count == 0):
                        with m.If(p.learn):
                            m.next = "DECIDE"  # nothing found: commit
                        with m.Else():
                            m.d.sync += result(category=0, label=0, outcome=Outcome.INFERRED, unfamiliar=1)
                            m.next = "OUT"
                    with m.Else():
                        m.next = "SCAN"
            with m.State("RDATA"):
                m.d.comb += self.rdata.valid.eq(1)
                with m.If(self.rdata.ready):
                    m.next = "IDLE"
            with m.State("SCAN"):
                issuing = blk * P < count
                m.d.comb += raddr.eq(blk)
                m.d.sync += [vd.eq(issuing), bd.eq(blk), best.eq(cur), found.eq(cur_found)]
                with m.If(issuing):
                    m.d.sync += blk.eq(blk + 1)
                with m.If(~issuing):  # the last block is compared in this cycle
                    m.next = "DECIDE"
            with m.State("DECIDE"):
                m.d.comb += raddr.eq(best.j // P)  # the winner's block, for the update
                with m.If(~learn):
                    m.d.sync += result(
                        category=best.j,
                        label=best.label,
                        outcome=Outcome.INFERRED,
                        unfamiliar=~familiar.resonant,
                    )
                    m.next = "OUT"
                with m.Elif(~found):
                    with m.If(full):
                        m.d.sync += [
                            result(category=0, label=label, outcome=Outcome.REFUSED, unfamiliar=0),
                            refused.eq(refused + 1),
                        ]
                    with m.Else():
                        lane_en = Const(1, P) << (count % P)
                        m.d.comb += [wr_w.addr.eq(count // P), wr_w.en.eq(lane_en), wr_l.addr.eq(count // P)]
                        m.d.comb += [wr_l.en.eq(lane_en)]
                        for q in range(P):
                            m.d.comb += [
                                wr_w.data[q].w.eq(I),
                                wr_w.data[q].norm.eq(spec.norm_I),
                                wr_l.data[q].eq(label),
                            ]
                        m.d.sync += [
                            result(category=count, label=label, outcome=Outcome.COMMITTED, unfamiliar=0),
                            count.eq(count + 1),
                        ]
                    m.next = "OUT"
                with m.Elif(best.label == label):
                    m.d.sync += result(category=best.j, label=label, outcome=Outcome.ACCEPTED, unfamiliar=0)
                    m.next = "UPDATE"
                with m.Else():  # match tracking: the threshold just above this match, and search again
                    m.d.sync += [
                        thr.eq(best.S + self.step),
                        last.eq(best),
                        have_last.eq(1),
                        found.eq(0),
                        blk.eq(0),
                    ]
                    m.next = "SCAN"
            with m.State("UPDATE"):
                m.d.comb += [
                    raddr.eq(best.j // P),
                    wr_w.addr.eq(best.j // P),
                    wr_w.en.eq(Const(1, P) << (best.j % P)),
                ]
                for q in range(P):
                    m.d.comb += wr_w.data[q].norm.eq(best.S)
                    m.d.comb += [
                        wr_w.data[q].w[k].eq(Mux(I[k] < best_word.w[k], I[k], best_word.w[k])) for k in range(M2)
                    ]
                m.next = "OUT"
            with m.State("OUT"):
                m.d.comb += self.o.valid.eq(1)
                with m.If(self.o.ready):
                    m.next = "IDLE"
        return m


def learn_latency(*, count: int, passes: int, outcome: Outcome, parallel: int = 1) -> int:
    """Cycles from the one that accepts a command to the one that delivers its result, both
    included, at full rate (the design's figure; the tests measure it).

    ``count``: the categories committed before the command, read in ``ceil(count / parallel)``
    blocks per scan; ``passes``: the scans of the search
    (1 + the match-tracking steps, and one more when the search is exhausted). A refused label or
    a sample into an empty memory is not searched (``passes = 0``). The next command is accepted
    the cycle after the result is delivered.
    """
    if outcome == Outcome.REFUSED and passes == 0:
        return 2  # accept, result
    if count == 0:
        return 3  # accept, commit, result
    return 1 + passes * (-(-count // parallel) + 2) + (outcome == Outcome.ACCEPTED) + 1


def learning_cycles(learner: SFAMLearner, X, y, *, learn: int = 1) -> dict:
    """Stream the samples ``(X, y)`` through ``learner`` in the Amaranth simulator, at full rate.

    Returns ``{"cycles": [...], "outcome": [...], "count": [...]}``: per sample, the cycles from its
    acceptance to its result (both included), what the learner did, and the categories committed
    before it.
    """
    items = [{"x": [int(v) for v in X[k]], "label": int(y[k]), "learn": learn} for k in range(len(X))]
    out = {}

    async def testbench(ctx):
        t = await streams.transfer(ctx, learner, items, fields=[learner.o.payload.outcome])
        out["cycles"] = [d - a + 1 for a, d in zip(t.accepted, t.delivered)]
        out["outcome"] = [Outcome(o).name.lower() for (o,) in t.rows]

    sim = Simulator(learner)
    sim.add_clock(streams.CLOCK_PERIOD_S)
    sim.add_testbench(testbench)
    sim.run()
    counts, c = [], learner.init_count
    for o in out["outcome"]:
        counts.append(c)
        c += o == "committed"
    out["count"] = counts
    return out


def training_set_cycles(*, seed: int = 0, capacity=(16, 64), parallel: int = 1) -> dict:
    """The learn cycles of FAMNN1 and FAMNN2 on the paper's training sets (the model of ``seed``,
    quantised), learnt from an empty memory in the simulated learner, with the outcomes checked
    against IntSFAM's. The figures of docs/learning-hw.md: ``python -m famnn.hw.learner``."""
    model, data = train(seed=seed)
    spec = FixedSpec()
    report = {}
    for (name, n_classes), C in zip((("famnn1", 6), ("famnn2", 30)), capacity):
        X, y = data[name]
        Xq = Quantiser(spec)(X)
        f = getattr(model, name)
        net = IntSFAM(spec=spec, rho=f.rho, epsilon=f.epsilon, capacity=C, n_classes=n_classes)
        history = []
        net.fit(Xq, y, history=history)
        r = learning_cycles(
            SFAMLearner(spec=spec, capacity=C, n_classes=n_classes, theta=net.theta, step=net.step, parallel=parallel),
            Xq,
            y,
        )
        expected = ["refused" if J < 0 else "committed" if new else "accepted" for _, J, new in history]
        cyc = np.asarray(r["cycles"])
        acc = cyc[[o == "accepted" for o in r["outcome"]]]
        report[name] = {
            "samples": len(y),
            "capacity": C,
            "parallel": parallel,
            "categories": net.n_categories,
            "outcomes_match_intsfam": r["outcome"] == expected,
            "cycles_total": int(cyc.sum()),
            "cycles_per_sample": {"mean": float(cyc.mean()), "median": float(np.median(cyc)), "max": int(cyc.max())},
            "cycles_accepted": {"median": float(np.median(acc)), "max": int(acc.max())},
            "cycles_per_sample_bound_first_candidate": -(-C // parallel) + 5,
        }
    return report


if __name__ == "__main__":
    rep = {f"P={P}": training_set_cycles(parallel=P) for P in (1, 4, 16)}
    for name, r in ((f"{k} {c}", v) for k, p in rep.items() for c, v in p.items()):
        c = r["cycles_per_sample"]
        print(
            f"{name}: {r['samples']} samples -> {r['categories']} categories (capacity {r['capacity']}), "
            f"{r['cycles_total']} cycles: {c['mean']:.2f} per sample (median {c['median']:g}, max {c['max']}); "
            f"outcomes equal IntSFAM's: {r['outcomes_match_intsfam']}"
        )
    print(json.dumps(rep, indent=1))
