"""Amaranth components that mirror the integer model of :mod:`model.fixed` bit for bit.

Every width comes from a :class:`model.fixedpoint.FixedSpec`; weights, labels
and thresholds come from a :class:`model.fixed.FixedModel`. Nothing here
chooses a number.

Components, one per hardware idea:

* :class:`ComplementCoder` - ``I = [x, Q - x]``; combinational.
* :class:`MinSum` - ``S = |I ^ w|`` for one category; combinational.
* :class:`ChoiceCompare` - does category a beat b (cross products, no divider); combinational.
* :class:`VigilanceTest` - ``S >= theta``; combinational.
* :class:`FAMNNClassifier` - a stream-in, stream-out SFAM classifier comparing
  ``P`` categories per clock.
* :class:`NoiseLFSR` - the 16-bit LFSR, advanced ``5 k`` shifts per decision.
* :class:`NN3` - column select, add, ReLU, multiply by the noise, argmax, stop; combinational.
* :class:`FamnnNav` - the top, ``famnn_nav``: X_T and X_O in, the decision out, through
  valid/ready streams.
"""

from __future__ import annotations

import math

from amaranth import Array, Cat, Const, Module, Mux, Signal, signed, unsigned
from amaranth.lib import data, stream, wiring
from amaranth.lib.wiring import In, Out

from model import lfsr as L
from model import situations as S
from model.fixed import FixedModel, IntSFAM
from model.fixedpoint import FixedSpec


def _refuse(component, message: str):
    """Raise ValueError from a constructor, without Amaranth's warning that the object went unused."""
    component._MustUse__silence = True
    raise ValueError(message)


def _index_width(n: int) -> int:
    return max(1, (n - 1).bit_length())


class ComplementCoder(wiring.Component):
    """Complement coding ``I = [x, Q - x]`` of M codes of n bits.

    Ports
    -----
    x : In(ArrayLayout(unsigned(n), M))
    i : Out(ArrayLayout(unsigned(n), 2M))

    Latency 0 (combinational).
    """

    def __init__(self, *, spec: FixedSpec):
        self.spec = spec
        super().__init__(
            {
                "x": In(data.ArrayLayout(unsigned(spec.n), spec.m)),
                "i": Out(data.ArrayLayout(unsigned(spec.n), 2 * spec.m)),
            }
        )

    latency = 0

    def elaborate(self, platform):
        m = Module()
        q = self.spec.q_max
        for k in range(self.spec.m):
            m.d.comb += [self.i[k].eq(self.x[k]), self.i[self.spec.m + k].eq(q - self.x[k])]
        return m


class MinSum(wiring.Component):
    """``S = sum_k min(I_k, w_k)`` over 2M components.

    Ports
    -----
    i, w : In(ArrayLayout(unsigned(n), 2M))
    s : Out(unsigned(sum_width))

    Latency 0 (combinational): 2M comparators and an adder tree of depth
    ``ceil(log2(2M))``.
    """

    latency = 0

    def __init__(self, *, spec: FixedSpec):
        self.spec = spec
        lay = data.ArrayLayout(unsigned(spec.n), 2 * spec.m)
        super().__init__({"i": In(lay), "w": In(lay), "s": Out(unsigned(spec.sum_width))})

    def elaborate(self, platform):
        m = Module()
        terms = [Mux(self.i[k] < self.w[k], self.i[k], self.w[k]) for k in range(2 * self.spec.m)]
        while len(terms) > 1:  # balanced adder tree
            terms = [terms[j] + terms[j + 1] if j + 1 < len(terms) else terms[j] for j in range(0, len(terms), 2)]
        m.d.comb += self.s.eq(terms[0])
        return m


def beats(Sa, Wa, Sb, Wb):
    """Expression: category a's choice beats b's (``S_a W_b > S_b W_a``, then ``S_a > S_b``)."""
    lhs = Sa * Wb
    rhs = Sb * Wa
    return (lhs > rhs) | ((lhs == rhs) & (Sa > Sb))


class ChoiceCompare(wiring.Component):
    """Does category a beat category b? The choice ``S / (alpha + W)`` compared without a divider.

    Ports
    -----
    s_a, w_a, s_b, w_b : In(unsigned(sum_width))
    a_beats_b : Out(1) - ``S_a W_b > S_b W_a``, or equal cross products and ``S_a > S_b``.

    Latency 0 (combinational): two ``sum_width`` x ``sum_width`` multipliers
    (``product_width`` bits) and a comparator.
    """

    latency = 0

    def __init__(self, *, spec: FixedSpec):
        self.spec = spec
        w = unsigned(spec.sum_width)
        super().__init__({"s_a": In(w), "w_a": In(w), "s_b": In(w), "w_b": In(w), "a_beats_b": Out(1)})

    def elaborate(self, platform):
        m = Module()
        m.d.comb += self.a_beats_b.eq(beats(self.s_a, self.w_a, self.s_b, self.w_b))
        return m


class VigilanceTest(wiring.Component):
    """``S >= theta`` with ``theta = ceil(rho M Q)``; its negation is the unfamiliar flag.

    Ports
    -----
    s : In(unsigned(sum_width))
    resonant : Out(1)

    Latency 0 (combinational).
    """

    latency = 0

    def __init__(self, *, spec: FixedSpec, theta: int):
        if not 0 <= theta <= spec.sum_max:
            _refuse(self, f"VigilanceTest theta must lie in [0, {spec.sum_max}], not {theta}")
        self.spec, self.theta = spec, theta
        super().__init__({"s": In(unsigned(spec.sum_width)), "resonant": Out(1)})

    def elaborate(self, platform):
        m = Module()
        m.d.comb += self.resonant.eq(self.s >= self.theta)
        return m


def classifier_result_layout(spec: FixedSpec, net: IntSFAM, n_classes: int, tag_width: int):
    return data.StructLayout(
        {
            "label": unsigned(max(1, n_classes.bit_length())),
            "category": unsigned(_index_width(net.n_categories)),
            "unfamiliar": 1,
            "tag": unsigned(max(1, tag_width)),
        }
    )


class FAMNNClassifier(wiring.Component):
    """A trained SFAM classifier in hardware: stream of inputs in, stream of classes out.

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

    Ports
    -----
    i : In(stream.Signature(StructLayout{x: M x n, tag}))
    o : Out(stream.Signature(StructLayout{label, category, unfamiliar, tag}))

    Timing
    ------
    With ``B = ceil(C / P)`` blocks of categories:

    * latency: ``B + 1`` cycles from the cycle an input is accepted to the cycle
      its result is first valid (:attr:`latency`): the input register, then one
      cycle per block;
    * throughput: one input every ``B`` cycles; with ``P = C`` one per clock.

    Each clock compares the ``P`` categories of one block (min-sums, then a tree
    of :func:`beats` comparators with ties to the lower index) and the block's
    winner against the running best. A result waits in the output register until
    taken; while it waits, a finished computation stalls.
    """

    def __init__(self, *, spec: FixedSpec, net: IntSFAM, n_classes: int, parallel: int, tag_width: int = 1):
        C = net.n_categories
        if isinstance(parallel, bool) or not isinstance(parallel, int) or not 1 <= parallel <= C:
            _refuse(self, f"FAMNNClassifier parallel must be an integer in [1, {C}] (the categories), not {parallel!r}")
        if net.spec != spec:
            _refuse(self, "FAMNNClassifier net was made for another FixedSpec")
        self.spec, self.net, self.n_classes, self.parallel, self.tag_width = spec, net, n_classes, parallel, tag_width
        self.blocks = math.ceil(C / parallel)
        in_layout = data.StructLayout(
            {
                "x": data.ArrayLayout(unsigned(spec.n), spec.m),
                "tag": unsigned(max(1, tag_width)),
            }
        )
        super().__init__(
            {
                "i": In(stream.Signature(in_layout)),
                "o": Out(stream.Signature(classifier_result_layout(spec, net, n_classes, tag_width))),
            }
        )

    @property
    def latency(self) -> int:
        return self.blocks + 1

    @property
    def interval(self) -> int:
        """Cycles between accepted inputs at full throughput."""
        return self.blocks

    def elaborate(self, platform):
        m = Module()
        spec, net, P, B = self.spec, self.net, self.parallel, self.blocks
        C = net.n_categories
        M2 = 2 * spec.m
        sw = spec.sum_width
        iw = _index_width(C)

        m.submodules.coder = coder = ComplementCoder(spec=spec)
        x_reg = Signal(data.ArrayLayout(unsigned(spec.n), spec.m))
        tag_reg = Signal(max(1, self.tag_width))
        m.d.comb += coder.x.eq(x_reg)

        busy = Signal()
        blk = Signal(range(max(B, 2)))
        best_s = Signal(sw)
        best_w = Signal(sw)
        best_j = Signal(iw)

        finishing = busy & (blk == B - 1)
        out_free = ~self.o.valid | self.o.ready
        advance = busy & (~finishing | out_free)
        m.d.comb += self.i.ready.eq(~busy | (finishing & out_free))

        # Lanes: the weights of category blk * P + lane, as a mux over blocks of constants.
        lane_s, lane_w, lane_j, lane_ok = [], [], [], []
        word = lambda row: sum(int(v) << (spec.n * k) for k, v in enumerate(row))  # noqa: E731
        for lane in range(P):
            cats = [b * P + lane for b in range(B)]
            rows = Array([Const(word(net.weights_[j]) if j < C else 0, M2 * spec.n) for j in cats])
            wsum = Array([Const(int(net.weights_[j].sum()) if j < C else 0, sw) for j in cats])
            okay = Array([Const(int(j < C), 1) for j in cats])
            ms = MinSum(spec=spec)
            m.submodules[f"minsum{lane}"] = ms
            m.d.comb += [ms.i.eq(coder.i), ms.w.as_value().eq(rows[blk])]
            lane_s.append(ms.s)
            lane_w.append(wsum[blk])
            lane_j.append(blk * P + lane)
            lane_ok.append(okay[blk])

        # Reduction tree over lanes: the later (higher-index) side wins only if valid and strictly better.
        nodes = list(zip(lane_s, lane_w, lane_j, lane_ok))
        while len(nodes) > 1:
            nxt = []
            for k in range(0, len(nodes), 2):
                if k + 1 == len(nodes):
                    nxt.append(nodes[k])
                    continue
                (sa, wa, ja, oa), (sb, wb, jb, ob) = nodes[k], nodes[k + 1]
                take_b = Signal(name=f"take_{len(nodes)}_{k}")
                m.d.comb += take_b.eq(ob & beats(sb, wb, sa, wa))
                nxt.append((Mux(take_b, sb, sa), Mux(take_b, wb, wa), Mux(take_b, jb, ja), oa | ob))
            nodes = nxt
        blk_s, blk_w, blk_j, _ = nodes[0]

        # Against the running best (the block's categories all have higher indices).
        take_blk = Signal()
        m.d.comb += take_blk.eq((blk == 0) | beats(blk_s, blk_w, best_s, best_w))
        new_s, new_w, new_j = Signal(sw), Signal(sw), Signal(iw)
        m.d.comb += [
            new_s.eq(Mux(take_blk, blk_s, best_s)),
            new_w.eq(Mux(take_blk, blk_w, best_w)),
            new_j.eq(Mux(take_blk, blk_j, best_j)),
        ]
        labels = Array([Const(int(c), max(1, self.n_classes.bit_length())) for c in net.labels_])

        with m.If(self.o.valid & self.o.ready):
            m.d.sync += self.o.valid.eq(0)
        with m.If(advance):
            m.d.sync += [best_s.eq(new_s), best_w.eq(new_w), best_j.eq(new_j), blk.eq(blk + 1)]
            with m.If(finishing):
                m.d.sync += [
                    self.o.valid.eq(1),
                    self.o.payload.label.eq(labels[new_j]),
                    self.o.payload.category.eq(new_j),
                    self.o.payload.unfamiliar.eq(new_s < net.theta),
                    self.o.payload.tag.eq(tag_reg),
                    busy.eq(0),
                    blk.eq(0),
                ]
        with m.If(self.i.valid & self.i.ready):
            m.d.sync += [x_reg.eq(self.i.payload.x), tag_reg.eq(self.i.payload.tag), busy.eq(1), blk.eq(0)]
        return m


def lfsr_leap(steps: int):
    """GF(2) masks of the LFSR after ``steps`` shifts: (output-bit masks, next-state masks).

    Bit ``k`` of a mask selects bit ``k`` of the current state; the bit is the XOR
    of the selected state bits. Derived by running :func:`model.lfsr.step` on
    symbolic states, so the hardware advances exactly as the model does.
    """
    state = [1 << k for k in range(L.WIDTH)]  # state[k] = mask of state bit k
    outs = []
    for _ in range(steps):
        out = state[15]
        fb = state[15] ^ state[13] ^ state[12] ^ state[10]
        outs.append(out)
        state = [fb] + state[:15]
    return outs, state


class NoiseLFSR(wiring.Component):
    """The 16-bit LFSR of :mod:`model.lfsr`, leaping ``5 k`` shifts per decision.

    Ports
    -----
    noise : Out(ArrayLayout(unsigned(k), 5)) - the values ``v`` of the current decision (A1 first)
    advance : In(1) - move to the next decision's state at the next clock edge

    The five values and the next state are XOR networks of the current state
    (:func:`lfsr_leap`), so a decision costs one clock. Reset loads ``seed``.
    """

    def __init__(self, *, spec: FixedSpec, seed: int):
        self.spec = spec
        self.seed = L.check_seed(seed)
        super().__init__(
            {
                "noise": Out(data.ArrayLayout(unsigned(spec.noise_bits), spec.n_actions)),
                "advance": In(1),
            }
        )

    def elaborate(self, platform):
        m = Module()
        k, A = self.spec.noise_bits, self.spec.n_actions
        state = Signal(L.WIDTH, init=self.seed)
        outs, nxt = lfsr_leap(A * k)
        par = lambda mask: (state & mask).xor()  # noqa: E731
        for a in range(A):
            bits = outs[a * k : (a + 1) * k]  # MSB first
            m.d.comb += self.noise[a].eq(Cat(*[par(bits[k - 1 - j]) for j in range(k)]))
        with m.If(self.advance):
            m.d.sync += state.eq(Cat(*[par(mask) for mask in nxt]))
        return m


class NN3(wiring.Component):
    """NN3 in integers: column select, add, ReLU, multiply by the noise, argmax, stop.

    Ports
    -----
    t_class : In(3) - 1..6
    o_class : In(5) - 0 no obstacle, 1..30, 31 all blocked
    noise : In(ArrayLayout(unsigned(k), 5)) - LFSR values ``v``; ``N_int = v + 1``
    a : Out(ArrayLayout(unsigned(activation_width), 5)) - ``A_int``, 0 when stopped
    action : Out(3) - 1..5, 0 when stopped
    stop : Out(1)

    Latency 0 (combinational): two table look-ups, five adders and five
    ``relu_width`` x ``noise_width`` multipliers, and a 5-way argmax.
    """

    latency = 0

    def __init__(self, *, spec: FixedSpec, U, V):
        self.spec = spec
        self.U = [[int(v) for v in row] for row in U]
        self.V = [[int(v) for v in row] for row in V]
        A = spec.n_actions
        super().__init__(
            {
                "t_class": In(3),
                "o_class": In(5),
                "noise": In(data.ArrayLayout(unsigned(spec.noise_bits), A)),
                "a": Out(data.ArrayLayout(unsigned(spec.activation_width), A)),
                "action": Out(3),
                "stop": Out(1),
            }
        )

    def elaborate(self, platform):
        m = Module()
        spec, A = self.spec, self.spec.n_actions
        ww, pw = spec.weight_width, spec.pre_width
        stop = self.o_class == S.ALL_BLOCKED
        has_o = (self.o_class >= 1) & (self.o_class <= S.N_OBSTACLE_CLASSES)
        acts = []
        for i in range(A):
            u = Array([Const(0, signed(ww))] + [Const(v, signed(ww)) for v in self.U[i]])[self.t_class]
            v = Array([Const(0, signed(ww))] + [Const(x, signed(ww)) for x in self.V[i]] + [Const(0, signed(ww))])[
                self.o_class
            ]
            pre = Signal(signed(pw), name=f"pre{i}")
            m.d.comb += pre.eq(u + Mux(has_o, v, 0))
            relu = Signal(spec.relu_width, name=f"relu{i}")
            m.d.comb += relu.eq(Mux(pre > 0, pre[: spec.relu_width], 0))
            act = Signal(spec.activation_width, name=f"act{i}")
            m.d.comb += act.eq(Mux(stop, 0, relu * (self.noise[i] + 1)))
            m.d.comb += self.a[i].eq(act)
            acts.append(act)
        # Argmax, ties to the lowest index: a later action wins only when strictly larger.
        best_v, best_i = acts[0], Const(1, 3)
        for i in range(1, A):
            take = Signal(name=f"take_action{i + 1}")
            m.d.comb += take.eq(acts[i] > best_v)
            best_v, best_i = Mux(take, acts[i], best_v), Mux(take, i + 1, best_i)
        m.d.comb += [self.stop.eq(stop), self.action.eq(Mux(stop, 0, best_i))]
        return m


def nav_input_layout(spec: FixedSpec):
    return data.StructLayout(
        {
            "xt": data.ArrayLayout(unsigned(spec.n), spec.m),
            "xo": data.ArrayLayout(unsigned(spec.n), spec.m),
        }
    )


def nav_output_layout(spec: FixedSpec):
    return data.StructLayout(
        {
            "action": unsigned(3),
            "t_class": unsigned(3),
            "o_class": unsigned(5),
            "stop": 1,
            "unfamiliar_t": 1,
            "unfamiliar_o": 1,
            "a": data.ArrayLayout(unsigned(spec.activation_width), spec.n_actions),
            "noise": data.ArrayLayout(unsigned(spec.noise_width), spec.n_actions),
        }
    )


class FamnnNav(wiring.Component):
    """The top, ``famnn_nav``: one navigation decision per input, through valid/ready streams.

    Parameters
    ----------
    fixed : FixedModel
        Weights, labels, thresholds and the spec.
    parallel : int or "all"
        Categories compared per clock in each classifier (capped at its category count).
    seed : int
        The LFSR's reset state (1..65535).

    Ports
    -----
    i : In(stream.Signature({xt: 5 x n, xo: 5 x n}))
    o : Out(stream.Signature({action, t_class, o_class, stop, unfamiliar_t, unfamiliar_o,
        a: 5 x activation_width, noise: 5 x noise_width}))

    ``noise`` is ``N_int = v + 1``. The LFSR advances once per decision, when
    the decision enters the output register.

    Timing
    ------
    ``B1 = ceil(C1 / P1)``, ``B2 = ceil(C2 / P2)`` blocks; both classifiers start
    together on each accepted input. Latency ``max(B1, B2) + 2`` cycles from the
    accepting cycle to the first cycle the decision is valid (:attr:`latency`:
    the classifiers' input register, their blocks, the output register);
    throughput one decision per ``max(B1, B2)`` cycles (:attr:`interval`), so one
    per clock when ``P`` covers every category.
    """

    def __init__(self, *, fixed: FixedModel, parallel="all", seed: int = 0xACE1):
        spec = fixed.spec
        C1, C2 = fixed.famnn1.n_categories, fixed.famnn2.n_categories
        if parallel == "all":
            p1, p2 = C1, C2
        elif isinstance(parallel, int) and not isinstance(parallel, bool) and parallel >= 1:
            p1, p2 = min(parallel, C1), min(parallel, C2)
        else:
            _refuse(self, f"FamnnNav parallel must be a positive integer or 'all', not {parallel!r}")
        self.fixed, self.spec, self.parallel, self.seed = fixed, spec, parallel, L.check_seed(seed)
        self.c1 = FAMNNClassifier(spec=spec, net=fixed.famnn1, n_classes=S.N_TARGET_CLASSES, parallel=p1)
        self.c2 = FAMNNClassifier(spec=spec, net=fixed.famnn2, n_classes=S.N_OBSTACLE_CLASSES, parallel=p2, tag_width=2)
        super().__init__(
            {
                "i": In(stream.Signature(nav_input_layout(spec))),
                "o": Out(stream.Signature(nav_output_layout(spec))),
            }
        )

    @property
    def interval(self) -> int:
        return max(self.c1.interval, self.c2.interval)

    @property
    def latency(self) -> int:
        return max(self.c1.latency, self.c2.latency) + 1

    def elaborate(self, platform):
        m = Module()
        spec = self.spec
        m.submodules.famnn1 = c1 = self.c1
        m.submodules.famnn2 = c2 = self.c2
        m.submodules.noise = rng = NoiseLFSR(spec=spec, seed=self.seed)
        m.submodules.nn3 = nn3 = NN3(spec=spec, U=self.fixed.nn3.U, V=self.fixed.nn3.V)

        # Fork: both classifiers take the input in the same cycle.
        q = spec.q_max
        xo = self.i.payload.xo
        free = [xo[k] == q for k in range(spec.m)]
        no_obstacle = Signal()
        all_blocked = Signal()
        m.d.comb += [no_obstacle.eq(Cat(*free).all()), all_blocked.eq(~Cat(*free).any())]
        m.d.comb += [
            self.i.ready.eq(c1.i.ready & c2.i.ready),
            c1.i.valid.eq(self.i.valid & c2.i.ready),
            c2.i.valid.eq(self.i.valid & c1.i.ready),
            c1.i.payload.x.eq(self.i.payload.xt),
            c2.i.payload.x.eq(xo),
            c2.i.payload.tag.eq(Cat(no_obstacle, all_blocked)),
        ]

        # Join: NN3 on both results, into the output register.
        gated_none, gated_all = c2.o.payload.tag[0], c2.o.payload.tag[1]
        o_class = Signal(5)
        m.d.comb += o_class.eq(Mux(gated_none, S.NO_OBSTACLE, Mux(gated_all, S.ALL_BLOCKED, c2.o.payload.label)))
        m.d.comb += [nn3.t_class.eq(c1.o.payload.label), nn3.o_class.eq(o_class), nn3.noise.eq(rng.noise)]
        out_free = ~self.o.valid | self.o.ready
        fire = Signal()
        m.d.comb += [
            fire.eq(c1.o.valid & c2.o.valid & out_free),
            c1.o.ready.eq(fire),
            c2.o.ready.eq(fire),
            rng.advance.eq(fire),
        ]
        p = self.o.payload
        with m.If(self.o.valid & self.o.ready):
            m.d.sync += self.o.valid.eq(0)
        with m.If(fire):
            m.d.sync += [
                self.o.valid.eq(1),
                p.action.eq(nn3.action),
                p.t_class.eq(c1.o.payload.label),
                p.o_class.eq(o_class),
                p.stop.eq(nn3.stop),
                p.unfamiliar_t.eq(c1.o.payload.unfamiliar),
                # FAMNN2's flag only means something when FAMNN2 decided (not gated).
                p.unfamiliar_o.eq(c2.o.payload.unfamiliar & ~gated_none & ~gated_all),
            ]
            for a in range(spec.n_actions):
                m.d.sync += [p.a[a].eq(nn3.a[a]), p.noise[a].eq(rng.noise[a] + 1)]
        return m
