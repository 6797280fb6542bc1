"""Amaranth components that mirror the integer model of :mod:`famnn.model.fixed` bit for bit.

Every width comes from a :class:`famnn.model.core.fixedpoint.FixedSpec`; weights, labels
and thresholds come from a :class:`famnn.model.fixed.FixedModel`. Nothing here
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

from famnn.model.core import lfsr as L
from famnn.model.core import situations as S
from famnn.model.core.fixedpoint import FixedSpec
from famnn.model.fixed import FixedModel, IntSFAM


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
        mins = [minimum(self.i[k], self.w[k]) for k in range(2 * self.spec.m)]
        m.d.comb += self.s.eq(adder_tree(mins))
        return m


def minimum(a, b):
    """Expression: the fuzzy AND of two codes."""
    return Mux(a < b, a, b)


def adder_tree(terms):
    """Expression: the sum of ``terms`` as a balanced tree of adders."""
    terms = list(terms)
    while len(terms) > 1:
        terms = [terms[j] + terms[j + 1] if j + 1 < len(terms) else terms[j] for j in range(0, len(terms), 2)]
    return terms[0]


def wins(x_a, x_b, s_a, s_b):
    """Expression: a's choice beats b's, given the cross products ``x_a = S_a W_b`` and ``x_b = S_b W_a``.

    The larger cross product wins; on equal ones, the larger ``S`` (alpha > 0). A full tie is
    not a win, so the caller's earlier candidate stays.
    """
    return (x_a > x_b) | ((x_a == x_b) & (s_a > s_b))


def beats(Sa, Wa, Sb, Wb):
    """Expression: category a's choice beats b's (``S_a W_b > S_b W_a``, then ``S_a > S_b``)."""
    return wins(Sa * Wb, Sb * Wa, Sa, Sb)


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


def issue_blocks(m, port, *, x_shape, tag_width: int, blocks: int, stall):
    """The issue stage of a classifier that works in blocks: input register and block counter.

    An accepted input is held in ``x_reg`` while ``blk`` counts its ``blocks`` blocks, one per
    clock when not stalled; the next input is accepted in the cycle of the last block.
    Returns ``(x_reg, tag_reg, busy, blk)``.
    """
    x_reg = Signal(x_shape, name="x_reg")
    tag_reg = Signal(tag_width, name="tag_reg")
    busy = Signal(name="busy")
    blk = Signal(range(max(blocks, 2)), name="blk")
    last_issue = busy & (blk == blocks - 1)
    m.d.comb += port.ready.eq(~stall & (~busy | last_issue))
    with m.If(~stall & busy):
        m.d.sync += blk.eq(Mux(last_issue, 0, blk + 1))
        with m.If(last_issue):
            m.d.sync += busy.eq(0)
    with m.If(port.valid & port.ready):
        m.d.sync += [x_reg.eq(port.payload.x), tag_reg.eq(port.payload.tag), busy.eq(1), blk.eq(0)]
    return x_reg, tag_reg, busy, blk


def stage_maker(m, stall):
    """``stage(name, signals)``: register ``signals`` (name -> (shape, value)) into a new pipeline
    stage, loaded in every cycle that ``stall`` is low; returns the registers by name."""

    def stage(name, signals):
        regs = {}
        for k, (shape, value) in signals.items():
            r = Signal(shape, name=f"{name}_{k}")
            with m.If(~stall):
                m.d.sync += r.eq(value)
            regs[k] = r
        return regs

    return stage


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
    depth : int, optional
        Pipeline registers between the issue of a block and the output register;
        at least :meth:`min_depth` (the default). A top pads the shallower of two
        classifiers so that both finish together.

    Ports
    -----
    i : In(stream.Signature(StructLayout{x: M x n, tag}))
    o : Out(stream.Signature(StructLayout{label, category, unfamiliar, tag}))

    Pipeline
    --------
    Each accepted input is split into ``B = ceil(C / P)`` blocks of ``P`` categories,
    issued one per clock. A block passes through registered stages: the selected
    weights, the 2M minima, the min-sums, then for each of the ``L = ceil(log2 P)``
    levels of the comparator tree a stage of cross products and a stage of
    compare-and-select (ties to the lower index), then padding. With ``B > 1`` the
    block winners are folded into two accumulators, even and odd blocks, each with a
    two-cycle loop (products, compare); after the last block the two are combined
    (products, compare; ties to the lower category) into the output register.

    * latency: ``B + depth + 1`` cycles from the cycle an input is accepted to the
      first cycle its result is valid (:attr:`latency`);
    * throughput: one input every ``B`` cycles (:attr:`interval`); with ``P = C``,
      one per clock.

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
        if isinstance(parallel, bool) or not isinstance(parallel, int) or not 1 <= parallel <= C:
            _refuse(self, f"FAMNNClassifier parallel must be an integer in [1, {C}] (the categories), not {parallel!r}")
        if net.spec != spec:
            _refuse(self, "FAMNNClassifier net was made for another FixedSpec")
        self.spec, self.net, self.n_classes, self.parallel, self.tag_width = spec, net, n_classes, parallel, tag_width
        self.blocks = math.ceil(C / parallel)
        self.tree_levels = (parallel - 1).bit_length()
        lo = self.min_depth(parallel, self.blocks)
        if depth is None:
            depth = lo
        if isinstance(depth, bool) or not isinstance(depth, int) or depth < lo:
            _refuse(self, f"FAMNNClassifier depth must be an integer >= {lo} for parallel={parallel}, not {depth!r}")
        self.depth = depth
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
        C, M2, n, sw = net.n_categories, 2 * spec.m, spec.n, spec.sum_width
        iw = _index_width(C)
        tw = max(1, self.tag_width)
        pw = spec.product_width
        stall = Signal()

        # -- issue: input register and block counter ------------------------------------
        m.submodules.coder = coder = ComplementCoder(spec=spec)
        x_reg, tag_reg, busy, blk = issue_blocks(
            m, self.i, x_shape=data.ArrayLayout(unsigned(n), spec.m), tag_width=tw, blocks=B, stall=stall
        )
        m.d.comb += coder.x.eq(x_reg)
        stage = stage_maker(m, stall)

        word = lambda row: sum(int(v) << (n * k) for k, v in enumerate(row))  # noqa: E731
        issue = {
            "valid": (1, busy),
            "first": (1, blk == 0),
            "last": (1, blk == B - 1),
            "tag": (tw, tag_reg),
            "par": (1, blk[0]),
            "firstp": (1, blk < 2),
            "i": (M2 * n, coder.i.as_value()),
        }
        for lane in range(P):
            cats = [b * P + lane for b in range(B)]
            rows = Array([Const(word(net.weights_[j]) if j < C else 0, M2 * n) for j in cats])
            wsum = Array([Const(int(net.weights_[j].sum()) if j < C else 0, sw) for j in cats])
            okay = Array([Const(int(j < C), 1) for j in cats])
            issue[f"w{lane}"] = (M2 * n, rows[blk])
            issue[f"W{lane}"] = (sw, wsum[blk])
            issue[f"j{lane}"] = (iw, blk * P + lane)
            issue[f"ok{lane}"] = (1, okay[blk])
        s1 = stage("sel", issue)

        carry = ("valid", "first", "last", "tag", "par", "firstp")
        pass_on = lambda st: {k: (len(st[k]), st[k]) for k in carry}  # noqa: E731

        # -- minima, then sums --------------------------------------------------------------
        mins = pass_on(s1)
        for lane in range(P):
            for k in range(M2):
                a, b = s1["i"][k * n : (k + 1) * n], s1[f"w{lane}"][k * n : (k + 1) * n]
                mins[f"m{lane}_{k}"] = (n, minimum(a, b))
            for key in ("W", "j", "ok"):
                mins[f"{key}{lane}"] = (len(s1[f"{key}{lane}"]), s1[f"{key}{lane}"])
        s2 = stage("min", mins)
        sums = pass_on(s2)
        for lane in range(P):
            sums[f"S{lane}"] = (sw, adder_tree(s2[f"m{lane}_{k}"] for k in range(M2)))
            for key in ("W", "j", "ok"):
                sums[f"{key}{lane}"] = (len(s2[f"{key}{lane}"]), s2[f"{key}{lane}"])
        cur = stage("sum", sums)
        lanes = [(f"S{k}", f"W{k}", f"j{k}", f"ok{k}") for k in range(P)]

        # -- comparator tree: products, then compare and select, per level ---------------
        for level in range(self.tree_levels):
            prod = pass_on(cur)
            pairs = [(lanes[k], lanes[k + 1] if k + 1 < len(lanes) else None) for k in range(0, len(lanes), 2)]
            for p_i, (a, b) in enumerate(pairs):
                for key, src in zip(("Sa", "Wa", "ja", "oka"), a):
                    prod[f"{key}{p_i}"] = (len(cur[src]), cur[src])
                if b is not None:
                    for key, src in zip(("Sb", "Wb", "jb", "okb"), b):
                        prod[f"{key}{p_i}"] = (len(cur[src]), cur[src])
                    prod[f"xa{p_i}"] = (pw, cur[a[0]] * cur[b[1]])  # S_a W_b
                    prod[f"xb{p_i}"] = (pw, cur[b[0]] * cur[a[1]])  # S_b W_a
            cur_p = stage(f"prod{level}", prod)
            sel = pass_on(cur_p)
            new_lanes = []
            for p_i, (_, b) in enumerate(pairs):
                names = (f"S{p_i}", f"W{p_i}", f"j{p_i}", f"ok{p_i}")
                if b is None:
                    for dst, key in zip(names, ("Sa", "Wa", "ja", "oka")):
                        sel[dst] = (len(cur_p[f"{key}{p_i}"]), cur_p[f"{key}{p_i}"])
                else:
                    xa, xb = cur_p[f"xa{p_i}"], cur_p[f"xb{p_i}"]
                    Sa, Sb = cur_p[f"Sa{p_i}"], cur_p[f"Sb{p_i}"]
                    take_b = cur_p[f"okb{p_i}"] & wins(xb, xa, Sb, Sa)
                    for dst, ka, kb in zip(names, ("Sa", "Wa", "ja", "oka"), ("Sb", "Wb", "jb", "okb")):
                        va, vb = cur_p[f"{ka}{p_i}"], cur_p[f"{kb}{p_i}"]
                        sel[dst] = (len(va), Mux(take_b, vb, va) if dst[0] != "o" else va | vb)
                new_lanes.append(names)
            cur = stage(f"sel{level}", sel)
            lanes = new_lanes

        # -- padding, so that two classifiers of one top finish together ---------------------
        for k in range(self.depth - self.min_depth(P, B)):
            cur = stage(f"pad{k}", {key: (len(v), v) for key, v in cur.items()})

        labels = Array([Const(int(c), max(1, self.n_classes.bit_length())) for c in net.labels_])
        with m.If(self.o.valid & self.o.ready):
            m.d.sync += self.o.valid.eq(0)

        def emit(valid, s_, j_, tag):
            """Write a result into the output register (stalls when it is full)."""
            m.d.comb += stall.eq(valid & self.o.valid & ~self.o.ready)
            with m.If(valid & ~stall):
                m.d.sync += [
                    self.o.valid.eq(1),
                    self.o.payload.label.eq(labels[j_]),
                    self.o.payload.category.eq(j_),
                    self.o.payload.unfamiliar.eq(s_ < net.theta),
                    self.o.payload.tag.eq(tag),
                ]

        if B == 1:  # every block is a whole input: its winner is the result
            emit(cur["valid"], cur["S0"], cur["j0"], cur["tag"])
            return m

        # -- fold, B > 1: even and odd blocks go to two accumulators, each with a two-cycle
        # loop (products, then compare), and the two are combined after the last block.
        acc = [{k: Signal(w, name=f"acc{p}_{k}") for k, w in (("S", sw), ("W", sw), ("j", iw))} for p in (0, 1)]
        par = cur["par"]
        sel = {k: Mux(par, acc[1][k], acc[0][k]) for k in ("S", "W", "j")}
        fp = stage(
            "fprod",
            {
                **pass_on(cur),
                "S": (sw, cur["S0"]),
                "W": (sw, cur["W0"]),
                "j": (iw, cur["j0"]),
                "xa": (pw, cur["S0"] * sel["W"]),
                "xb": (pw, sel["S"] * cur["W0"]),
            },
        )
        acc_s = Mux(fp["par"], acc[1]["S"], acc[0]["S"])
        take = fp["firstp"] | wins(fp["xa"], fp["xb"], fp["S"], acc_s)
        for p_ in (0, 1):
            with m.If(fp["valid"] & ~stall & (fp["par"] == p_) & take):
                m.d.sync += [acc[p_]["S"].eq(fp["S"]), acc[p_]["W"].eq(fp["W"]), acc[p_]["j"].eq(fp["j"])]
        cmb = stage("combine", {"valid": (1, fp["valid"] & fp["last"]), "tag": (tw, fp["tag"])})
        cp = stage(
            "cprod",
            {
                "valid": (1, cmb["valid"]),
                "tag": (tw, cmb["tag"]),
                **{f"{k}{p_}": (len(acc[p_][k]), acc[p_][k]) for p_ in (0, 1) for k in ("S", "W", "j")},
                "x1": (pw, acc[1]["S"] * acc[0]["W"]),
                "x0": (pw, acc[0]["S"] * acc[1]["W"]),
            },
        )
        tie = (cp["x1"] == cp["x0"]) & (cp["S1"] == cp["S0"])
        odd = Signal()
        m.d.comb += odd.eq(wins(cp["x1"], cp["x0"], cp["S1"], cp["S0"]) | (tie & (cp["j1"] < cp["j0"])))
        emit(cp["valid"], Mux(odd, cp["S1"], cp["S0"]), Mux(odd, cp["j1"], cp["j0"]), cp["tag"])
        return m


def lfsr_leap(steps: int):
    """GF(2) masks of the LFSR after ``steps`` shifts (:func:`famnn.model.core.lfsr.leap_masks`)."""
    return L.leap_masks(steps)


class NoiseLFSR(wiring.Component):
    """The 16-bit LFSR of :mod:`famnn.model.core.lfsr`, leaping ``5 k`` shifts per decision.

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
        # The only state a decision leaves behind; testbenches that play several vehicles on one
        # instance save and restore it (hw/hil.py).
        self.state = Signal(L.WIDTH, init=self.seed, name="state")

    def elaborate(self, platform):
        m = Module()
        k, A = self.spec.noise_bits, self.spec.n_actions
        state = self.state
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

    Parameters
    ----------
    spec : FixedSpec
    U, V : integer tables (5 x 6, 5 x 30) in the ``weight_frac`` format
    pipelined : bool
        False: all combinational (latency 0). True: registers after the sums and after
        the products, both loaded when ``en`` is high (latency 2 enabled cycles); the
        argmax stays combinational after the product registers.

    Ports
    -----
    t_class : In(3) - 1..6
    o_class : In(5) - 0 no obstacle, 1..30, 31 all blocked
    noise : In(ArrayLayout(unsigned(k), 5)) - LFSR values ``v``; ``N_int = v + 1``
    en : In(1) - advance the pipeline (only with ``pipelined``)
    a : Out(ArrayLayout(unsigned(activation_width), 5)) - ``A_int``, 0 when stopped
    action : Out(3) - 1..5, 0 when stopped
    stop : Out(1)

    Logic: two table look-ups, five adders, five ``relu_width`` x ``noise_width``
    multipliers, and a 5-way argmax as a tree (ties to the lowest index).
    """

    def __init__(self, *, spec: FixedSpec, U, V, pipelined: bool = False):
        self.spec = spec
        self.U = [[int(v) for v in row] for row in U]
        self.V = [[int(v) for v in row] for row in V]
        self.pipelined = bool(pipelined)
        A = spec.n_actions
        super().__init__(
            {
                "t_class": In(3),
                "o_class": In(5),
                "noise": In(data.ArrayLayout(unsigned(spec.noise_bits), A)),
                "en": In(1),
                "a": Out(data.ArrayLayout(unsigned(spec.activation_width), A)),
                "action": Out(3),
                "stop": Out(1),
            }
        )

    @property
    def latency(self) -> int:
        return 2 if self.pipelined else 0

    def elaborate(self, platform):
        m = Module()
        spec, A = self.spec, self.spec.n_actions
        ww, pw = spec.weight_width, spec.pre_width

        def hold(sig, name):
            """``sig`` registered on ``en`` when pipelined, else ``sig`` itself."""
            if not self.pipelined:
                return sig
            r = Signal.like(sig, name=name)
            with m.If(self.en):
                m.d.sync += r.eq(sig)
            return r

        stop0 = Signal()
        m.d.comb += stop0.eq(self.o_class == S.ALL_BLOCKED)
        has_o = (self.o_class >= 1) & (self.o_class <= S.N_OBSTACLE_CLASSES)
        stop1 = hold(stop0, "stop_s1")
        stop2 = hold(stop1, "stop_s2")
        acts = []
        for i in range(A):
            u = Array([Const(0, signed(ww))] + [Const(v, signed(ww)) for v in self.U[i]])[self.t_class]
            v = Array([Const(0, signed(ww))] + [Const(x, signed(ww)) for x in self.V[i]] + [Const(0, signed(ww))])[
                self.o_class
            ]
            pre = Signal(signed(pw), name=f"pre{i}")
            m.d.comb += pre.eq(u + Mux(has_o, v, 0))
            n_int = Signal(spec.noise_width, name=f"n_int{i}")
            m.d.comb += n_int.eq(self.noise[i] + 1)
            pre1, n1 = hold(pre, f"pre{i}_s1"), hold(n_int, f"n_int{i}_s1")
            relu = Signal(spec.relu_width, name=f"relu{i}")
            m.d.comb += relu.eq(Mux(pre1 > 0, pre1[: spec.relu_width], 0))
            prod = Signal(spec.activation_width, name=f"prod{i}")
            m.d.comb += prod.eq(Mux(stop1, 0, relu * n1))
            act = hold(prod, f"act{i}_s2")
            m.d.comb += self.a[i].eq(act)
            acts.append((act, Const(i + 1, 3)))
        # Argmax as a tree: the later side wins only when strictly larger, so ties go low.
        while len(acts) > 1:
            nxt = []
            for k in range(0, len(acts), 2):
                if k + 1 == len(acts):
                    nxt.append(acts[k])
                    continue
                (va, ia), (vb, ib) = acts[k], acts[k + 1]
                take = Signal(name=f"take_{len(acts)}_{k}")
                m.d.comb += take.eq(vb > va)
                nxt.append((Mux(take, vb, va), Mux(take, ib, ia)))
            acts = nxt
        m.d.comb += [self.stop.eq(stop2), self.action.eq(Mux(stop2, 0, acts[0][1]))]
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

    ``noise`` is ``N_int = v + 1``. The LFSR advances once per decision, when both
    classifiers' results are joined.

    Timing
    ------
    ``B1 = ceil(C1 / P1)``, ``B2 = ceil(C2 / P2)``. Both classifiers start together on
    each accepted input and have the same pipeline depth ``D`` (the deeper one's), so
    they finish ``B2 - B1`` cycles apart. After the join come a register of the classes
    and noise, NN3's two registers, and the output register.

    * latency: ``max(B1, B2) + D + 5`` cycles from the accepting cycle to the first
      cycle the decision is valid (:attr:`latency`);
    * throughput: one decision every ``max(B1, B2)`` cycles (:attr:`interval`), so one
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
        depth = max(
            FAMNNClassifier.min_depth(p1, math.ceil(C1 / p1)), FAMNNClassifier.min_depth(p2, math.ceil(C2 / p2))
        )
        self.c1 = FAMNNClassifier(spec=spec, net=fixed.famnn1, n_classes=S.N_TARGET_CLASSES, parallel=p1, depth=depth)
        self.c2 = FAMNNClassifier(
            spec=spec, net=fixed.famnn2, n_classes=S.N_OBSTACLE_CLASSES, parallel=p2, tag_width=2, depth=depth
        )
        self.nn3 = NN3(spec=spec, U=fixed.nn3.U, V=fixed.nn3.V, pipelined=True)
        self.lfsr = NoiseLFSR(spec=spec, seed=self.seed)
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
        # The slower classifier, then the join register, NN3's registers, the output register.
        return max(self.c1.latency, self.c2.latency) + 1 + self.nn3.latency + 1

    def elaborate(self, platform):
        m = Module()
        spec = self.spec
        m.submodules.famnn1 = c1 = self.c1
        m.submodules.famnn2 = c2 = self.c2
        m.submodules.lfsr = rng = self.lfsr
        m.submodules.nn3 = nn3 = self.nn3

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

        # Pipeline after the join: J (classes, flags, noise) -> NN3 s1 -> NN3 s2 -> output register.
        valid = [Signal(name=f"v_j{k}") for k in range(3)]
        stall = Signal()
        m.d.comb += stall.eq(valid[2] & self.o.valid & ~self.o.ready)
        fire = Signal()
        m.d.comb += [
            fire.eq(c1.o.valid & c2.o.valid & ~stall),
            c1.o.ready.eq(fire),
            c2.o.ready.eq(fire),
            rng.advance.eq(fire),
            nn3.en.eq(~stall),
        ]
        gated_none, gated_all = c2.o.payload.tag[0], c2.o.payload.tag[1]
        o_class = Signal(5)
        m.d.comb += o_class.eq(Mux(gated_none, S.NO_OBSTACLE, Mux(gated_all, S.ALL_BLOCKED, c2.o.payload.label)))
        side = {
            "t_class": (3, c1.o.payload.label),
            "o_class": (5, o_class),
            "unfamiliar_t": (1, c1.o.payload.unfamiliar),
            # FAMNN2's flag only means something when FAMNN2 decided (not gated).
            "unfamiliar_o": (1, c2.o.payload.unfamiliar & ~gated_none & ~gated_all),
        }
        for a in range(spec.n_actions):
            side[f"noise{a}"] = (spec.noise_bits, rng.noise[a])
        stages = [{k: Signal(w, name=f"j0_{k}") for k, (w, _) in side.items()}]
        with m.If(~stall):
            m.d.sync += valid[0].eq(fire)
            m.d.sync += [stages[0][k].eq(v) for k, (_, v) in side.items()]
            for k in (1, 2):
                stages.append({key: Signal.like(s, name=f"j{k}_{key}") for key, s in stages[0].items()})
                m.d.sync += valid[k].eq(valid[k - 1])
                m.d.sync += [stages[k][key].eq(stages[k - 1][key]) for key in stages[0]]
        j0, j2 = stages[0], stages[2]
        m.d.comb += [nn3.t_class.eq(j0["t_class"]), nn3.o_class.eq(j0["o_class"])]
        m.d.comb += [nn3.noise[a].eq(j0[f"noise{a}"]) for a in range(spec.n_actions)]

        p = self.o.payload
        with m.If(self.o.valid & self.o.ready):
            m.d.sync += self.o.valid.eq(0)
        with m.If(valid[2] & ~stall):
            m.d.sync += [
                self.o.valid.eq(1),
                p.action.eq(nn3.action),
                p.t_class.eq(j2["t_class"]),
                p.o_class.eq(j2["o_class"]),
                p.stop.eq(nn3.stop),
                p.unfamiliar_t.eq(j2["unfamiliar_t"]),
                p.unfamiliar_o.eq(j2["unfamiliar_o"]),
            ]
            for a in range(spec.n_actions):
                m.d.sync += [p.a[a].eq(nn3.a[a]), p.noise[a].eq(j2[f"noise{a}"] + 1)]
        return m
