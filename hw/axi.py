"""``famnn_axi``: famnn_nav as a Xilinx-style IP core, AXI4-Stream in and out, AXI4-Lite control.

Ports (flat, named as Vivado expects, each with its ``X_INTERFACE_INFO`` attribute):

* ``aclk``, ``aresetn`` (active low, synchronous to ``aclk``);
* ``s_axis_*`` - observations, one beat each (:class:`AxiPacking`, ``tlast`` marks the last
  observation of an episode and comes out on the decision of that observation);
* ``m_axis_*`` - decisions, one beat each, fields byte-aligned (:class:`AxiPacking`);
* ``s_axi_*`` - AXI4-Lite, the registers of ``hw/rdl/famnn_axi.rdl`` (docs/registers.md),
  including a window onto famnn_nav's memories (:meth:`FamnnAxi._memory_window`).

Built with ``learn=True``, famnn_nav's learn mode: learn commands on ``s_axis`` (with CTRL.learn)
and their results on ``m_axis``, in order with the decisions (:meth:`FamnnAxi._learn_output`).
Built with ``parity=True``, famnn_nav's parity (docs/hardware.md): each decision's flags carry its
``parity_error``, PARITY and PARITY_ERRORS the sticky flag and the count, MEM_CMD.inject reaches
famnn_nav's ``wr.inject``.

Structure: ``aresetn`` goes through a flip-flop (so the reset net starts at a register, not at a
port) and resets the register block and the counters; the core (famnn_nav, in its own clock
domain on ``aclk``) is reset by a second flip-flop, from that one or from CTRL.soft_reset. The
core's ``i.ready`` is its skid buffer's register, low while the core is in reset; its outputs
are its output register's, so no path from an input port to an output port is combinational.
"""

from __future__ import annotations

import binascii
import dataclasses
import json

from amaranth import Cat, ClockDomain, ClockSignal, Const, DomainRenamer, Elaboratable, Module, Mux, Signal
from amaranth.lib import wiring
from amaranth.lib.wiring import In

from famnn.hw.axil import (
    AXI4LiteSignature,
    AXI4StreamSignature,
    AxiLiteRegisters,
    annotate,
    connect_flat,
    flat_members,
)
from famnn.hw.regmap import RegMap
from famnn.hw.top import FamnnNav
from famnn.model.core import situations as S
from famnn.model.core.fixedpoint import FixedSpec
from famnn.model.fixed import FixedModel

TOP = "famnn_axi"
ADDR_WIDTH = 12
VERSION = (1, 3)


def spec_id(spec: FixedSpec) -> int:
    """The SPEC_ID register: CRC-32 of ``spec.describe()`` as sorted, compact JSON."""
    return binascii.crc32(json.dumps(spec.describe(), sort_keys=True, separators=(",", ":")).encode())


def _pow2_bytes(n: int) -> int:
    b = 4
    while b < n:
        b *= 2
    return b


@dataclasses.dataclass(frozen=True)
class StreamField:
    """A field of a stream beat: ``name``, its first ``byte``, ``bytes`` wide, holding ``width`` bits."""

    name: str
    byte: int
    bytes: int
    width: int
    meaning: str

    @property
    def lsb(self) -> int:
        return 8 * self.byte


class AxiPacking:
    """The byte layout of famnn_axi's two streams, from a :class:`FixedSpec`.

    Observation (``s_axis_tdata``, :attr:`obs_bytes` bytes, little-endian fields): ``xt0..xt4``
    then ``xo0..xo4``, each code in ``code_bytes`` (1 for n <= 8, else 2) bytes; a value above
    ``Q = 2^n - 1`` is clamped to Q and counted (SATURATED). The bytes after them are ignored.

    Decision (``m_axis_tdata``, :attr:`dec_bytes` bytes): byte 0 action (0 stop, 1..5), byte 1
    t_class (1..6), byte 2 o_class (0 no obstacle, 1..30, 31 all blocked), byte 3 flags (bit 0
    stop, bit 1 unfamiliar_t, bit 2 unfamiliar_o, bit 3 0 (1 marks a learn result), bit 4
    parity_error: a word the decision read failed its parity check, always 0 in a core built
    without parity), then ``a0..a4`` (the activations, 4 bytes each up to 32 bits), then
    ``v0..v4``, the LFSR values of the decision (``noise_bits`` bits each, ``N_int = v + 1``);
    the remaining bytes are 0.

    Both widths are rounded up to a power of two bytes (at least 4), as AXI DMA wants.
    """

    def __init__(self, spec: FixedSpec):
        if spec.n > 16:
            raise ValueError(f"AxiPacking needs n <= 16 (a code in at most 2 bytes), not {spec.n}")
        self.spec = spec
        cb = 1 if spec.n <= 8 else 2
        self.code_bytes = cb
        M = spec.m
        self.obs_fields = tuple(
            StreamField(f"{v}{k}", (j * M + k) * cb, cb, spec.n, f"{'X_T' if v == 'xt' else 'X_O'} code {k}")
            for j, v in enumerate(("xt", "xo"))
            for k in range(M)
        )
        L = 2 * M * cb
        self.learn_fields = (
            StreamField("learn", L, 1, 2, "CTRL.learn: bit 0 FAMNN1 learns xt as t_label, bit 1 FAMNN2 xo as o_label"),
            StreamField("t_label", L + 1, 1, 3, "the target class 1..6 that FAMNN1 learns"),
            StreamField("o_label", L + 2, 1, 5, "the obstacle class 1..30 that FAMNN2 learns"),
        )
        self.obs_bytes = _pow2_bytes(L + 3)
        ab = (spec.activation_width + 7) // 8
        ab = 4 if ab <= 4 else 8
        nb = (spec.noise_bits + 7) // 8
        A = spec.n_actions
        fields = [
            StreamField("action", 0, 1, 3, "0 stop, 1..5 the action"),
            StreamField("t_class", 1, 1, 3, "target class 1..6"),
            StreamField("o_class", 2, 1, 5, "obstacle class: 0 none, 1..30, 31 all blocked"),
            StreamField("flags", 3, 1, 5, "bit 0 stop, 1 unfamiliar_t, 2 unfamiliar_o, 4 parity_error (0: no parity)"),
        ]
        fields += [
            StreamField(f"a{k}", 4 + ab * k, ab, spec.activation_width, f"activation A{k + 1}") for k in range(A)
        ]
        base = 4 + ab * A
        fields += [
            StreamField(f"v{k}", base + nb * k, nb, spec.noise_bits, f"LFSR value of A{k + 1}") for k in range(A)
        ]
        self.dec_fields = tuple(fields)
        self.dec_bytes = _pow2_bytes(base + nb * A)
        self.learn_result_fields = (
            StreamField("outcome_t", 0, 1, 2, "FAMNN1: 0 accepted, 1 committed, 2 refused (0 when it did not learn)"),
            StreamField("outcome_o", 1, 1, 2, "FAMNN2: 0 accepted, 1 committed, 2 refused (0 when it did not learn)"),
            StreamField("flags", 3, 1, 4, "bit 3 set: a learn result, not a decision"),
            StreamField("category_t", 4, 2, 16, "FAMNN1's category that learnt the sample (0 when refused)"),
            StreamField("category_o", 6, 2, 16, "FAMNN2's category that learnt the sample (0 when refused)"),
        )

    def describe(self) -> dict:
        return {
            "s_axis_tdata_bytes": self.obs_bytes,
            "m_axis_tdata_bytes": self.dec_bytes,
            "observation": [dataclasses.asdict(f) for f in self.obs_fields + self.learn_fields],
            "decision": [dataclasses.asdict(f) for f in self.dec_fields],
            "learn_result": [dataclasses.asdict(f) for f in self.learn_result_fields],
        }

    # -- host side: the driver and the testbenches pack and unpack with these --------------------

    def pack_observation(self, xt, xo, *, learn: int = 0, t_label: int = 0, o_label: int = 0) -> int:
        """One ``s_axis_tdata`` word (an int) of the codes ``xt``, ``xo`` (each M values) and, for a
        learn command, the learn bits and the labels."""
        word = 0
        fields = self.obs_fields + self.learn_fields
        for f, v in zip(fields, [*xt, *xo, learn, t_label, o_label], strict=True):
            v = int(v)
            if not 0 <= v < 1 << (8 * f.bytes):
                raise ValueError(f"AxiPacking {f.name} must lie in [0, {(1 << (8 * f.bytes)) - 1}], not {v}")
            word |= v << f.lsb
        return word

    def unpack_learn_result(self, word: int) -> dict | None:
        """The fields of an ``m_axis_tdata`` word that is a learn result (flags bit 3), else None."""
        get = {f.name: (int(word) >> f.lsb) & ((1 << (8 * f.bytes)) - 1) for f in self.learn_result_fields}
        if not get.pop("flags") >> 3 & 1:
            return None
        return get

    def unpack_decision(self, word: int) -> dict:
        """The fields of one ``m_axis_tdata`` word, as famnn_nav's output names them (``noise`` is N_int)."""
        get = {f.name: (int(word) >> f.lsb) & ((1 << (8 * f.bytes)) - 1) for f in self.dec_fields}
        A = self.spec.n_actions
        return {
            "action": get["action"],
            "t_class": get["t_class"],
            "o_class": get["o_class"],
            "stop": get["flags"] & 1,
            "unfamiliar_t": (get["flags"] >> 1) & 1,
            "unfamiliar_o": (get["flags"] >> 2) & 1,
            "parity_error": (get["flags"] >> 4) & 1,
            **{f"a[{k}]": get[f"a{k}"] for k in range(A)},
            **{f"noise[{k}]": get[f"v{k}"] + 1 for k in range(A)},
        }


def _silence(*objs, depth: int = 3) -> None:
    """Mark a refused component and the components it built as never to be elaborated (no
    UnusedElaboratable warning for an object that raised in its constructor)."""
    for obj in objs:
        if isinstance(obj, Elaboratable):
            obj._MustUse__silence = True
            if depth:
                _silence(*vars(obj).values(), depth=depth - 1)


def regmap_parameters(seed: int) -> dict:
    """The parameters of famnn_axi.rdl for a build."""
    return {"LFSR_SEED": int(seed)}


class FamnnAxi(wiring.Component):
    """famnn_axi: :class:`~famnn.hw.top.FamnnNav` behind AXI4-Stream and AXI4-Lite (module docstring).

    Parameters
    ----------
    fixed : FixedModel
    regmap : RegMap
        famnn_axi.rdl compiled with :func:`regmap_parameters` of the same ``seed``.
    parallel : int or "all"
    seed : int
        The LFSR seed of a reset until SEED is written.
    capacity : (int, int), optional
        famnn_nav's classifier capacities (default 16, 64).
    learn : bool
        Build famnn_nav's learn mode (needs ``parallel`` below both capacities): with CTRL.learn,
        a beat with a learn bit is a learn command, and its result leaves on ``m_axis`` in order,
        a beat flagged as a learn result (:class:`AxiPacking`). A learn command closes
        ``s_axis`` until its result has left, and its result waits until every earlier decision
        has left.
    parity : bool
        Build famnn_nav with parity (``FamnnNav(parity=True)``; not with ``learn``): flags bit 4 of
        each decision, PARITY, PARITY_ERRORS and MEM_CMD.inject act, FEATURES.parity reads 1.
        Without it those read 0 and inject is ignored.
    freq_hz : int
        The ``FREQ_HZ`` of the interface attributes.
    target, nn3_products
        famnn_nav's (:class:`~famnn.hw.top.FamnnNav`): where the multipliers keep their registers,
        and NN3's products in multiplier blocks or in the fabric.

    Timing: latency of famnn_nav plus 0 (the stream ports are famnn_nav's, re-packed); one
    decision every ``interval`` cycles; AXI4-Lite as :class:`~famnn.hw.axil.AxiLiteRegisters`.
    """

    def __init__(
        self,
        *,
        fixed: FixedModel,
        regmap: RegMap,
        parallel="all",
        seed: int = 0xACE1,
        capacity=None,
        learn: bool = False,
        parity: bool = False,
        freq_hz: int = 100_000_000,
        target: str = "generic",
        nn3_products: str = "dsp",
    ):
        if not isinstance(regmap, RegMap):
            raise TypeError(f"FamnnAxi regmap must be a RegMap, not {regmap!r}")
        self.learn = learn
        try:
            self.nav = FamnnNav(
                fixed=fixed,
                parallel=parallel,
                seed=seed,
                capacity=capacity,
                learn=learn,
                parity=parity,
                user_width=1,
                seed_port=True,
                target=target,
                nn3_products=nn3_products,
            )
        except (TypeError, ValueError):
            _silence(self)  # refused by famnn_nav (its message names the parameter)
            raise
        self.parity = parity
        self.fixed, self.regmap, self.parallel, self.seed = fixed, regmap, parallel, self.nav.seed
        windows = {w.name: w for w in regmap.memories}
        if "MEM_DATA" not in windows:
            _silence(self, self.nav)
            raise ValueError(f"FamnnAxi regmap must have the memory window MEM_DATA, not {sorted(windows)}")
        #: MEM_DATA's 32-bit slices, and the bits of a memory word they hold.
        self.slices = windows["MEM_DATA"].entries
        self.word_width = self.nav.rdata.payload.shape().width
        if self.word_width > 32 * self.slices:
            _silence(self, self.nav)  # refused: never to be elaborated
            raise ValueError(
                f"FamnnAxi memory words must fit the {self.slices} MEM_DATA slices ({32 * self.slices} bits), "
                f"not {self.word_width} bits (n = {fixed.spec.n})"
            )
        self.packing = AxiPacking(fixed.spec)
        self._axil = AXI4LiteSignature(addr_width=ADDR_WIDTH, data_width=32)
        self._s_axis = AXI4StreamSignature(data_width=8 * self.packing.obs_bytes)
        self._m_axis = AXI4StreamSignature(data_width=8 * self.packing.dec_bytes)
        members = {"aclk": In(1), "aresetn": In(1)}
        members |= flat_members("s_axi", In(self._axil))
        members |= flat_members("s_axis", In(self._s_axis))
        members |= flat_members("m_axis", wiring.Out(self._m_axis))
        super().__init__(members)
        self.attributes = annotate(
            self,
            clock="aclk",
            reset="aresetn",
            freq_hz=freq_hz,
            axi_lite={"S_AXI": ("s_axi", self._axil)},
            axis_slaves={"S_AXIS": ("s_axis", self._s_axis)},
            axis_masters={"M_AXIS": ("m_axis", self._m_axis)},
        )

    @property
    def latency(self) -> int:
        return self.nav.latency

    @property
    def interval(self) -> int:
        return self.nav.interval

    def elaborate(self, platform):
        m = Module()
        spec, pk = self.fixed.spec, self.packing

        # Clocks and resets: aresetn through one flip-flop resets the register block and the
        # counters (bus); a second flip-flop, set by that reset or by CTRL.soft_reset, resets the
        # core (core). Both flip-flops power up asserted. The domains are local and none is named
        # "sync", so famnn_axi can sit inside a design with its own (the proofs of hw/proofs.py).
        m.domains.bus = cd_bus = ClockDomain("bus", local=True)
        m.domains.core = cd_core = ClockDomain("core", local=True)
        m.domains.por = ClockDomain("por", reset_less=True, local=True)
        rst_q = Signal(init=1, name="rst_q")
        core_rst_q = Signal(init=1, name="core_rst_q")
        m.d.comb += [
            cd_bus.clk.eq(self.aclk),
            cd_core.clk.eq(self.aclk),
            ClockSignal("por").eq(self.aclk),
            cd_bus.rst.eq(rst_q),
            cd_core.rst.eq(core_rst_q),
        ]

        regs = AxiLiteRegisters(self.regmap, addr_width=ADDR_WIDTH)
        m.submodules.regs = DomainRenamer({"sync": "bus"})(regs)
        # Every AXI4-Lite handshake is gated by aresetn and the bus reset flip-flop, as the streams
        # are below: no channel transfers while aresetn is low (A3.1.2), and a response held from
        # before a one-cycle aresetn pulse is not withdrawn without its handshake (the
        # counterexamples of axi_lite_spec, hw/proofs_ports.py).
        connect_flat(m, self, "s_axi", regs.bus, live=self.aresetn & ~rst_q)
        hw = regs.hw
        m.d.por += [rst_q.eq(~self.aresetn), core_rst_q.eq(rst_q | hw.ctrl_soft_reset)]

        m.submodules.nav = DomainRenamer({"sync": "core"})(self.nav)
        nav = self.nav

        # s_axis -> the core: codes clamped to Q, tlast as the core's side-band bit.
        Q = spec.q_max
        data = self.s_axis_tdata
        codes = [data[f.lsb : f.lsb + 8 * f.bytes] for f in pk.obs_fields]
        if 8 * pk.code_bytes > spec.n or Q < (1 << spec.n) - 1:
            over = Cat(*[c > Q for c in codes])
            clamped = [Mux(c > Q, Q, c[: spec.n]) for c in codes]
        else:  # a field of exactly n bits cannot exceed Q = 2^n - 1
            over, clamped = Const(0, 1), codes
        M = spec.m
        m.d.comb += [nav.i.payload.xt[k].eq(clamped[k]) for k in range(M)]
        m.d.comb += [nav.i.payload.xo[k].eq(clamped[M + k]) for k in range(M)]
        # While aresetn is low, and until the core's own reset has taken effect, s_axis_tready and
        # m_axis_tvalid are low (AXI4-Stream's reset rule, ARM IHI 0051B 2.8.2). The reset
        # flip-flops reach the core two cycles after aresetn, so each stream is gated by the port
        # itself (one LUT from aresetn to the two outputs) and by both reset flip-flops.
        # Without the gate, a beat offered as aresetn fell was taken and then discarded by the
        # reset, and after a one-cycle aresetn pulse m_axis_tvalid rose and fell without a
        # handshake (the counterexamples of the famnn_axi stream contracts, hw/proofs.py).
        live = self.aresetn & ~rst_q & ~core_rst_q
        m.d.comb += [nav.i.payload.user.eq(self.s_axis_tlast), nav.lfsr_seed.eq(hw.seed_seed)]
        if self.learn:
            learning, is_learn, learn_tlast = self._learn_input(m, hw, data)
            m.d.comb += [
                nav.i.valid.eq(self.s_axis_tvalid & live & ~learning),
                self.s_axis_tready.eq(nav.i.ready & live & ~learning),
            ]
        else:
            m.d.comb += [nav.i.valid.eq(self.s_axis_tvalid & live), self.s_axis_tready.eq(nav.i.ready & live)]
        self._memory_window(m, hw)

        # The core -> m_axis: the output register's bits, re-packed into bytes.
        o = nav.o.payload
        perr = o.parity_error if self.parity else Const(0, 1)  # flags bit 4; bit 3 marks a learn result
        by_name = {f.name: f for f in pk.dec_fields}
        parts = {
            "action": o.action,
            "t_class": o.t_class,
            "o_class": o.o_class,
            "flags": Cat(o.stop, o.unfamiliar_t, o.unfamiliar_o, Const(0, 1), perr),
            **{f"a{k}": o.a[k] for k in range(spec.n_actions)},
            **{f"v{k}": (o.noise[k] - 1)[: spec.noise_bits] for k in range(spec.n_actions)},
        }
        word = Signal(8 * pk.dec_bytes, name="decision_word")
        for name, value in parts.items():
            f = by_name[name]
            m.d.comb += word[f.lsb : f.lsb + 8 * f.bytes].eq(value)
        result = Const(0, 1)  # m_axis carries a learn result in this cycle
        if self.learn:
            result = self._learn_output(m, word, live, is_learn, learn_tlast)
        else:
            m.d.comb += [
                self.m_axis_tdata.eq(word),
                self.m_axis_tlast.eq(o.user[0]),
                self.m_axis_tvalid.eq(nav.o.valid & live),
                nav.o.ready.eq(self.m_axis_tready & live),
            ]

        # Identification and counters (cleared by reset and by soft reset).
        p1, p2 = nav.c1.parallel, nav.c2.parallel
        m.d.comb += [
            hw.spec_id_crc.eq(Const(spec_id(spec), 32)),
            hw.config_n.eq(spec.n),
            hw.config_p1.eq(min(p1, 255)),
            hw.config_p2.eq(min(p2, 255)),
            hw.config_interval.eq(min(nav.interval, 255)),
            hw.capacity_c1.eq(nav.capacity[0]),
            hw.capacity_c2.eq(nav.capacity[1]),
            hw.committed_t.eq(nav.count_t),
            hw.committed_o.eq(nav.count_o),
            hw.features_learn.eq(int(self.learn)),
            hw.features_parity.eq(int(self.parity)),
        ]
        if self.parity:  # famnn_nav's, in the core domain: cleared by reset and by soft reset
            m.d.comb += [hw.parity_error.eq(nav.parity_error), hw.parity_errors_count.eq(nav.parity_errors)]
        else:  # no parity bits to check: nothing is ever marked
            m.d.comb += [hw.parity_error.eq(0), hw.parity_errors_count.eq(0)]
        if self.learn:
            m.d.comb += [hw.refused_t.eq(nav.refused_t[:16]), hw.refused_o.eq(nav.refused_o[:16])]
        else:  # built without famnn_nav's learn mode: the core never learns, so it refuses nothing
            m.d.comb += [hw.refused_t.eq(0), hw.refused_o.eq(0)]
        took = self.s_axis_tvalid & self.s_axis_tready
        gave = self.m_axis_tvalid & self.m_axis_tready & ~result
        counters = {
            "decisions_count": gave,
            "unfamiliar_t_count": gave & o.unfamiliar_t,
            "unfamiliar_o_count": gave & o.unfamiliar_o,
            "saturated_count": took & over.any(),
        }
        for name, inc in counters.items():
            c = Signal(32, name=name)
            with m.If(hw.ctrl_soft_reset):
                m.d.bus += c.eq(0)
            with m.Else():
                m.d.bus += c.eq(c + inc)
            m.d.comb += getattr(hw, name).eq(c)
        return m

    def _learn_input(self, m, hw, data):
        """The learn byte and the labels of a beat into famnn_nav's learn command (with CTRL.learn).
        Returns ``learning`` (a learn command was taken and its result has not left: s_axis is
        closed), "this beat is a learn command" and the tlast of the command taken."""
        nav, pk = self.nav, self.packing
        f = {x.name: data[x.lsb : x.lsb + 8] for x in pk.learn_fields}
        bits = f["learn"][:2] & hw.ctrl_learn.replicate(2)
        p = nav.i.payload
        # A label byte outside 1..K becomes 0, which the learner refuses (never a wrapped class).
        for name, top in (("t_label", S.N_TARGET_CLASSES), ("o_label", S.N_OBSTACLE_CLASSES)):
            width = len(getattr(p, name))
            m.d.comb += getattr(p, name).eq(Mux(f[name] > top, 0, f[name][:width]))
        m.d.comb += [p.learn_t.eq(bits[0]), p.learn_o.eq(bits[1])]
        learning = Signal(name="learn_pending")
        last = Signal(name="learn_tlast")
        with m.If(self.s_axis_tvalid & self.s_axis_tready & bits.any()):
            m.d.core += [learning.eq(1), last.eq(self.s_axis_tlast)]
        with m.If(nav.lo.valid & nav.lo.ready):
            m.d.core += learning.eq(0)
        return learning, bits.any(), last

    def _learn_output(self, m, word, live, is_learn, learn_tlast):
        """m_axis from famnn_nav's decisions and learn results, in the order of their commands:
        a result is offered once every decision taken before its command has left (``pending``,
        the decisions taken from s_axis and not yet given). Returns "m_axis carries a result"."""
        nav, pk = self.nav, self.packing
        took = self.s_axis_tvalid & self.s_axis_tready & ~is_learn
        gave = nav.o.valid & nav.o.ready
        pending = Signal(range(nav.credits + 4), name="decisions_pending")
        m.d.core += pending.eq(pending + took - gave)
        ok = nav.lo.valid & (pending == 0) & ~nav.o.valid
        lo = nav.lo.payload
        res = Signal(8 * pk.dec_bytes, name="learn_result_word")
        by_name = {f.name: f for f in pk.learn_result_fields}
        for name, value in (
            ("outcome_t", lo.t.outcome),
            ("outcome_o", lo.o.outcome),
            ("flags", Const(0b1000, 4)),
            ("category_t", lo.t.category),
            ("category_o", lo.o.category),
        ):
            f = by_name[name]
            m.d.comb += res[f.lsb : f.lsb + 8 * f.bytes].eq(value)
        m.d.comb += [
            self.m_axis_tdata.eq(Mux(ok, res, word)),
            self.m_axis_tlast.eq(Mux(ok, learn_tlast, nav.o.payload.user[0])),
            self.m_axis_tvalid.eq((nav.o.valid | ok) & live),
            nav.o.ready.eq(self.m_axis_tready & live),
            nav.lo.ready.eq(self.m_axis_tready & live & ok),
        ]
        return ok

    def _memory_window(self, m, hw):
        """famnn_nav's host port behind MEM_SEL, MEM_CMD, MEM_STATUS and the MEM_DATA slices.

        MEM_DATA is a buffer of :attr:`slices` 32-bit registers (the bus domain, not reset): the
        AXI4-Lite block writes and reads it as a memory window, and a host read fills it. A write
        of MEM_CMD copies MEM_SEL and raises ``wr.valid`` (the buffer as ``data``) and/or
        ``rd.valid`` (a write is taken before a read: famnn_nav's classifiers take a read only while
        no write is offered); the word of a read arrives on ``rdata`` and is copied into the buffer.
        The request state is in the core domain, so CTRL.soft_reset drops an access in progress.
        With parity, MEM_CMD.inject (written with write) is copied with MEM_SEL to ``wr.inject``;
        without, it is ignored.
        """
        nav = self.nav
        width = self.word_width
        bufs = [Signal(32, name=f"mem_data{k}", reset_less=True) for k in range(self.slices)]
        port = hw.mem_data
        flat = Cat(*bufs)

        pend_w = Signal(name="mem_pend_w")
        pend_r = Signal(name="mem_pend_r")
        wait_r = Signal(name="mem_wait_r")
        busy = pend_w | pend_r | wait_r
        sel_net = Signal(2, name="mem_sel_net")
        sel_target = Signal(2, name="mem_sel_target")
        sel_addr = Signal(16, name="mem_sel_addr")
        sel_inject = Signal(name="mem_sel_inject")
        start = (hw.mem_cmd_write | hw.mem_cmd_read) & ~busy
        with m.If(start):
            m.d.core += [
                pend_w.eq(hw.mem_cmd_write),
                pend_r.eq(hw.mem_cmd_read),
                sel_net.eq(hw.mem_sel_net),
                sel_target.eq(hw.mem_sel_target),
                sel_addr.eq(hw.mem_sel_addr),
                sel_inject.eq(hw.mem_cmd_inject & hw.mem_cmd_write),
            ]
        w, r = nav.wr.payload, nav.rd.payload
        m.d.comb += [
            nav.wr.valid.eq(pend_w),
            w.net.eq(sel_net),
            w.target.eq(sel_target),
            w.addr.eq(sel_addr),
            w.data.eq(flat[:width]),
            *([w.inject.eq(sel_inject)] if self.parity else []),
            nav.rd.valid.eq(pend_r),
            r.net.eq(sel_net),
            r.target.eq(sel_target),
            r.addr.eq(sel_addr),
            nav.rdata.ready.eq(1),
            hw.mem_status_busy.eq(busy | hw.mem_cmd_write | hw.mem_cmd_read),
            hw.mem_status_width.eq(width),
        ]
        with m.If(nav.wr.valid & nav.wr.ready):
            m.d.core += pend_w.eq(0)
        with m.If(nav.rd.valid & nav.rd.ready):
            m.d.core += [pend_r.eq(0), wait_r.eq(1)]
        fill = nav.rdata.valid & wait_r
        with m.If(fill):
            m.d.core += wait_r.eq(0)

        # The AXI4-Lite side of the buffer: byte-lane writes, reads one cycle after r_en.
        for k, b in enumerate(bufs):
            with m.If(fill):
                m.d.bus += b.eq(nav.rdata.payload[32 * k : 32 * (k + 1)] if 32 * k < width else 0)
            with m.Elif(port.addr == k):
                for lane in range(4):
                    with m.If(port.w_en[lane]):
                        m.d.bus += b[8 * lane : 8 * lane + 8].eq(port.w_data[8 * lane : 8 * lane + 8])
        r_data = Signal(32, name="mem_r_data")
        with m.If(port.r_en):
            with m.Switch(port.addr):
                for k, b in enumerate(bufs):
                    with m.Case(k):
                        m.d.bus += r_data.eq(b)
        m.d.comb += port.r_data.eq(r_data)
