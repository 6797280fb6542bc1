"""NN3, the association network, in integers: column select, add, ReLU, times the noise, argmax, stop."""

from __future__ import annotations

from amaranth import Array, Cat, Const, Module, Mux, Signal, signed, unsigned
from amaranth.lib import data, wiring
from amaranth.lib.memory import Memory
from amaranth.lib.wiring import In, Out

from famnn.hw.dsp import Multiplier, check_style, check_target
from famnn.hw.pipeline import Pipeline, pack, reduce_tree
from famnn.model.core import situations as S
from famnn.model.core.fixedpoint import FixedSpec


class NN3(wiring.Component):
    """NN3 in integers (:class:`famnn.model.fixed.IntNN3`): the action for a pair of classes.

    Parameters
    ----------
    spec : FixedSpec
    U, V : integer tables (5 x 6, 5 x 30) in the ``weight_frac`` format
    pipelined : bool
        False: all combinational (latency 0), the argmax a :func:`~famnn.hw.pipeline.reduce_tree`.
        True: a stage after the table look-ups (``words``: the tables' words, so that a look-up
        and the add are in different cycles), one after the sums, one after the ReLU (the
        multipliers' input registers), one after the products, and a stage of the argmax's ten
        pairwise compares, all loaded when ``en`` is high (latency 5 enabled cycles); a one-hot
        encode of the compares follows the fifth (issue 14: the tree's three 25-bit compares in
        series, then the V table's asynchronous LUTRAM read followed by the add, were the
        critical paths on ECP5).
    tables : bool
        False: ``U`` and ``V`` are constants of the netlist. True: they are two memories
        (``amaranth.lib.memory.Memory``, initialised from ``U`` and ``V``): ``nn3.u``, a word per
        target class, and ``nn3.v``, a word per obstacle class (:mod:`famnn.model.memory`'s words:
        action ``i`` at bits ``i * weight_width``, two's complement), written through ``w_*`` and
        read through ``r_*`` (famnn_nav's host port, net 2).
    target : "generic" or "ecp5"
        With ``pipelined``: the five products are :class:`~famnn.hw.dsp.Multiplier` s, their
        registers those of the ``relus`` and ``acts`` stages (fabric ones, or an ECP5
        MULT18X18D's own); the latency is the same.
    products : "dsp" or "fabric"
        With ``pipelined``: the :class:`~famnn.hw.dsp.Multiplier` style of the five products, a
        multiplier block each (the default) or adders in the fabric (for famnn_nav at P = all on the
        ECP5: its classifiers' 156 products take all 156 MULT18X18D of the LFE5U-85F); the same
        latency and results.

    Ports
    -----
    t_class : In(3) - 1..6
    o_class : In(5) - 0 no obstacle, 1..30, 31 all blocked
    noise : In(ArrayLayout(unsigned(k), 5)) - LFSR values ``v``; ``N_int = v + 1``
    en : In(1) - advance the pipeline (only with ``pipelined``)
    a : Out(ArrayLayout(unsigned(activation_width), 5)) - ``A_int``, 0 when stopped
    action : Out(3) - 1..5, 0 when stopped
    stop : Out(1)
    w_en, w_table, w_addr, w_data : In - with ``tables``: write ``w_data`` (a word) to table
        ``w_table`` (0 ``nn3.u``, 1 ``nn3.v``) at ``w_addr`` (``class - 1``; an address beyond the
        table is ignored) at the clock edge; a decision whose classes are looked up in that cycle
        reads the old word
    r_table, r_addr : In, r_data : Out - with ``tables``: the word at ``(r_table, r_addr)``, read
        combinationally (0 beyond the table)

    Logic: two table look-ups, five adders, five ``relu_width`` x ``noise_width``
    multipliers, and the 5-way argmax (ties to the lowest index, as ``numpy.argmax``): a
    :func:`~famnn.hw.pipeline.reduce_tree`, or, pipelined, ten compares in parallel (action
    ``i`` wins when ``a_i > a_j`` for every ``j < i`` and ``a_i >= a_j`` for every ``j > i``).
    """

    def __init__(
        self,
        *,
        spec: FixedSpec,
        U,
        V,
        pipelined: bool = False,
        tables: bool = False,
        target="generic",
        products: str = "dsp",
    ):
        self.spec, self.target = spec, check_target(target, owner="NN3")
        self.products = check_style(products, owner="NN3 products")
        self.U = [[int(v) for v in row] for row in U]
        self.V = [[int(v) for v in row] for row in V]
        self.pipelined = bool(pipelined)
        self.tables = bool(tables)
        A = spec.n_actions
        ports = {
            "t_class": In(3),
            "o_class": In(5),
            "noise": In(data.ArrayLayout(unsigned(spec.noise_bits), A)),
            "a": Out(data.ArrayLayout(unsigned(spec.activation_width), A)),
            "action": Out(3),
            "stop": Out(1),
        }
        if self.pipelined:
            ports["en"] = In(1)
        if self.tables:
            ports |= {
                "w_en": In(1),
                "w_table": In(1),
                "w_addr": In(5),
                "w_data": In(self.word_width),
                "r_table": In(1),
                "r_addr": In(5),
                "r_data": Out(self.word_width),
            }
        super().__init__(ports)

    @property
    def word_width(self) -> int:
        """Bits of a table word: ``n_actions * weight_width``."""
        return self.spec.n_actions * self.spec.weight_width

    def words(self, table: str) -> list[int]:
        """The initial words of ``table`` ("u" or "v"): column ``c`` of ``U`` or ``V`` at address ``c``."""
        cols = self.U if table == "u" else self.V
        ww = self.spec.weight_width
        return [
            sum((cols[i][c] & ((1 << ww) - 1)) << (i * ww) for i in range(self.spec.n_actions))
            for c in range(len(cols[0]))
        ]

    @property
    def latency(self) -> int:
        return 5 if self.pipelined else 0

    def elaborate(self, platform):
        m = Module()
        spec, A = self.spec, self.spec.n_actions
        ww, pw = spec.weight_width, spec.pre_width
        pipe = Pipeline(m, en=self.en if self.pipelined else None)

        stop = Signal()
        m.d.comb += stop.eq(self.o_class == S.ALL_BLOCKED)
        has_o = (self.o_class >= 1) & (self.o_class <= S.N_OBSTACLE_CLASSES)
        if self.tables:
            us, vs = self._tables(m, has_o)
        else:
            us = [Array([Const(0, signed(ww))] + [Const(v, signed(ww)) for v in row])[self.t_class] for row in self.U]
            vs = [
                Mux(
                    has_o,
                    Array([Const(0, signed(ww))] + [Const(x, signed(ww)) for x in row] + [Const(0, signed(ww))])[
                        self.o_class
                    ],
                    0,
                )
                for row in self.V
            ]
        words = data.ArrayLayout(signed(ww), A)
        looked = pipe.stage(
            "words",
            stop=(1, stop),
            u=(words, us),
            v=(words, vs),
            noise=(self.noise.shape(), self.noise),
        )
        pre = [looked.u[i] + looked.v[i] for i in range(A)]
        n_int = [looked.noise[i] + 1 for i in range(A)]
        sums = pipe.stage(
            "sums",
            stop=(1, looked.stop),
            pre=(data.ArrayLayout(signed(pw), A), pre),
            n_int=(data.ArrayLayout(unsigned(spec.noise_width), A), n_int),
        )
        # The ReLU, 0 when stopped, in a stage of its own: the multipliers read registers only.
        relu = [Mux(~sums.stop & (sums.pre[i] > 0), sums.pre[i][: spec.relu_width], 0) for i in range(A)]
        relus = pipe.stage(
            "relus",
            stop=(1, sums.stop),
            relu=(data.ArrayLayout(unsigned(spec.relu_width), A), relu),
            n_int=(data.ArrayLayout(unsigned(spec.noise_width), A), [sums.n_int[i] for i in range(A)]),
        )
        if self.pipelined:
            # Each product a Multiplier (hw/dsp.py), its operand registers beside relus and its
            # product register beside acts: on ECP5 the MULT18X18D's own (a bare one, used
            # combinationally between fabric registers, was the critical path at P = 1, issue 14).
            nxt, prods = pipe.next("relus"), []
            for i in range(A):
                m.submodules[f"mul{i}"] = mul = Multiplier(
                    a_shape=unsigned(spec.relu_width),
                    b_shape=unsigned(spec.noise_width),
                    target=self.target,
                    style=self.products,
                )
                m.d.comb += [mul.a.eq(nxt.relu[i]), mul.b.eq(nxt.n_int[i]), mul.en.eq(self.en)]
                prods.append(mul.p[: spec.activation_width])
            acts = pipe.stage("acts", stop=(1, relus.stop))
            acts_a = prods  # the product registers are this stage's
        else:
            prods = [relus.relu[i] * relus.n_int[i] for i in range(A)]
            acts = pipe.stage("acts", stop=(1, relus.stop), a=(self.a.shape(), prods))
            acts_a = acts.a

        if self.pipelined:
            # The argmax as ten compares in parallel, registered, then a one-hot encode: one
            # compare between two registers, where the tree had three in series.
            pairs = [(i, j) for i in range(A) for j in range(i + 1, A)]
            cmp = pipe.stage(
                "cmp",
                stop=(1, acts.stop),
                a=(self.a.shape(), acts_a),
                gt=(unsigned(len(pairs)), Cat(*[acts_a[j] > acts_a[i] for i, j in pairs])),
            )
            gt = {pair: cmp.gt[k] for k, pair in enumerate(pairs)}
            code = Const(0, 3)
            for i in reversed(range(A)):
                wins = Cat(*[gt[j, i] for j in range(i)], *[~gt[i, j] for j in range(i + 1, A)]).all()
                code = Mux(wins, i + 1, code)
            m.d.comb += [self.a.eq(cmp.a), self.stop.eq(cmp.stop), self.action.eq(Mux(cmp.stop, 0, code))]
            return m
        m.d.comb += self.a.eq(acts.a)
        # The argmax: a lane per action, the later one winning only when strictly larger.
        choice = data.StructLayout({"A": unsigned(spec.activation_width), "action": unsigned(3)})
        lanes = [pack(choice, A=acts.a[i], action=Const(i + 1, 3)) for i in range(A)]
        best = reduce_tree(lanes, better=lambda pair: pair.b.A > pair.a.A, pipe=Pipeline(m), name="argmax")
        m.d.comb += [self.stop.eq(acts.stop), self.action.eq(Mux(acts.stop, 0, best.action))]
        return m

    def _tables(self, m, has_o):
        """The two memories, their look-ups at the classes (as the constant tables: class 0 reads
        0, a target class of 7 the last column) and the host's write and read."""
        ww, A = self.spec.weight_width, self.spec.n_actions
        m.submodules.u_mem = um = Memory(shape=unsigned(self.word_width), depth=len(self.U[0]), init=self.words("u"))
        m.submodules.v_mem = vm = Memory(shape=unsigned(self.word_width), depth=len(self.V[0]), init=self.words("v"))
        ur, vr = um.read_port(domain="comb"), vm.read_port(domain="comb")
        t = self.t_class
        m.d.comb += [
            ur.addr.eq(Mux(t >= um.depth, um.depth - 1, t - 1)),
            vr.addr.eq(self.o_class - 1),
        ]
        us = [Mux(t == 0, 0, ur.data.word_select(i, ww).as_signed()) for i in range(A)]
        vs = [Mux(has_o, vr.data.word_select(i, ww).as_signed(), 0) for i in range(A)]
        for k, mem in enumerate((um, vm)):
            wp = mem.write_port()
            hr = mem.read_port(domain="comb")
            m.d.comb += [
                wp.addr.eq(self.w_addr),
                wp.data.eq(self.w_data),
                wp.en.eq(self.w_en & (self.w_table == k) & (self.w_addr < mem.depth)),
                hr.addr.eq(self.r_addr),
            ]
            with m.If((self.r_table == k) & (self.r_addr < mem.depth)):
                m.d.comb += self.r_data.eq(hr.data)
        return us, vs
