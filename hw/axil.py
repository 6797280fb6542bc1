"""AXI4-Lite and AXI4-Stream signatures, and the AXI4-Lite register block generated from a RegMap.

Signatures describe the *initiator* (manager / stream source); a responder takes
``In(signature)``. Member names are the AXI names in lower case, so that flattening with a
prefix (:func:`flat_members`) gives Xilinx port names (``s_axi_awaddr``): Amaranth would join a
nested member's path with ``__`` (``s_axi__awaddr``), which Vivado does not infer as AXI.

The register block :class:`AxiLiteRegisters` is generated from the SystemRDL register map
(:mod:`famnn.hw.regmap`), so the decoder, the C header, the driver's offsets and
docs/registers.md cannot disagree. Vivado interface attributes: :func:`interface_attributes`,
:func:`annotate` and :func:`check_attributes`.
"""

from __future__ import annotations

import re

from amaranth import Cat, Const, Module, Mux, Signal
from amaranth.lib import wiring
from amaranth.lib.wiring import In, Out
from amaranth.utils import ceil_log2

from famnn.hw.regmap import RegMap

OKAY, SLVERR = 0b00, 0b10


class AXI4LiteSignature(wiring.Signature):
    def __init__(self, *, addr_width: int, data_width: int = 32):
        if data_width not in (32, 64):
            raise ValueError(f"AXI4-Lite data_width must be 32 or 64, not {data_width}")
        self.addr_width, self.data_width = addr_width, data_width
        super().__init__(
            {
                "awaddr": Out(addr_width),
                "awprot": Out(3),
                "awvalid": Out(1),
                "awready": In(1),
                "wdata": Out(data_width),
                "wstrb": Out(data_width // 8),
                "wvalid": Out(1),
                "wready": In(1),
                "bresp": In(2),
                "bvalid": In(1),
                "bready": Out(1),
                "araddr": Out(addr_width),
                "arprot": Out(3),
                "arvalid": Out(1),
                "arready": In(1),
                "rdata": In(data_width),
                "rresp": In(2),
                "rvalid": In(1),
                "rready": Out(1),
            }
        )


class AXI4StreamSignature(wiring.Signature):
    def __init__(self, *, data_width: int):
        if data_width % 8:
            raise ValueError(f"AXI4-Stream data_width must be a multiple of 8, not {data_width}")
        self.data_width = data_width
        super().__init__({"tdata": Out(data_width), "tlast": Out(1), "tvalid": Out(1), "tready": In(1)})


class MemWindowSignature(wiring.Signature):
    """Register block (initiator) to an external memory: one write port, one read port of latency 1."""

    def __init__(self, *, addr_width: int, data_width: int):
        super().__init__(
            {
                "addr": Out(addr_width),
                "w_data": Out(data_width),
                "w_en": Out(data_width // 8),
                "r_en": Out(1),
                "r_data": In(data_width),
            }
        )


def flat_members(prefix: str, member: wiring.Member) -> dict:
    """``{prefix_name: In/Out(shape)}`` for the ports of ``member`` (an ``In``/``Out`` of a signature)."""
    out = {}
    # For an In(signature) member, .signature is already flipped: flows are as seen by the component.
    for path, m in member.signature.members.flatten():
        out[f"{prefix}_{'_'.join(path)}"] = In(m.shape, init=m.init) if m.flow == In else Out(m.shape, init=m.init)
    return out


def connect_flat(m: Module, outer, prefix: str, inner, *, live=None) -> None:
    """Connect the flat ports ``outer.<prefix>_<name>`` to the interface ``inner`` (same side of the bus).

    ``live`` (a 1-bit value, or None): every handshake signal (``*valid``, ``*ready``), in either
    direction, is and'ed with it, so that no channel can complete a transfer while it is low
    (a reset: AXI4 A3.1.2)."""
    for path, member, value in inner.signature.flatten(inner):
        name = "_".join(path)
        port = getattr(outer, f"{prefix}_{name}")
        gate = live is not None and name.endswith(("valid", "ready"))
        if member.flow == In:
            m.d.comb += value.eq(port & live if gate else port)
        else:
            m.d.comb += port.eq(value & live if gate else value)


class AxiLiteRegisters(wiring.Component):
    """AXI4-Lite responder for the registers and memory windows of a :class:`RegMap`.

    Parameters
    ----------
    regmap : RegMap
        The compiled register map (:func:`famnn.hw.regmap.load`).
    addr_width : int
        Width of ``awaddr``/``araddr``; at least ``ceil_log2(regmap.size)``.

    Members
    -------
    bus : In(AXI4LiteSignature)
    hw : Out(Signature)
        One member per field: ``<reg>_<field>`` is ``Out`` for a software-written
        field (its value, or a one-cycle pulse for ``singlepulse``), ``In`` for a
        hardware-written one; plus ``<mem>``, an ``Out(MemWindowSignature)``.

    Notes
    -----
    Write: AW and W are each held in a one-entry buffer, so they may come in
    either order; the write happens when both are held and B is free. Latency
    from the later of AW/W to ``bvalid``: 2 cycles. Throughput: one write per 3
    cycles when ``bready`` is high.

    Read: ``araddr`` is registered, the memory is read with the registered
    address, and ``rdata`` is registered. Latency from AR handshake to
    ``rvalid``: 3 cycles; one read in flight. No output depends combinationally
    on an input, so the block adds no port-to-port path.

    An address that maps to nothing reads 0 and answers ``SLVERR``; a write to
    it is ignored and answers ``SLVERR``. Writes to read-only fields are ignored.
    """

    def __init__(self, regmap: RegMap, *, addr_width: int):
        if not isinstance(regmap, RegMap):
            raise TypeError(f"AxiLiteRegisters regmap must be a RegMap, not {regmap!r}")
        need = ceil_log2(regmap.size)
        if addr_width < need:
            raise ValueError(f"AxiLiteRegisters addr_width must be at least {need} for {regmap.name}, not {addr_width}")
        self.regmap = regmap
        self.addr_width = addr_width
        dw = regmap.data_width
        hw = {}
        for reg in regmap.registers:
            for f in reg.fields:
                name = f"{reg.name}_{f.name}".lower()
                if "w" in f.sw:
                    hw[name] = Out(f.width, init=0 if f.singlepulse else f.reset)
                elif f.hw == "w":
                    hw[name] = In(f.width)
        for mem in regmap.memories:
            if mem.width != dw:
                raise ValueError(f"mem {mem.name}: memwidth must equal the bus width {dw}, not {mem.width}")
            hw[mem.name.lower()] = Out(MemWindowSignature(addr_width=ceil_log2(mem.entries), data_width=dw))
        super().__init__(
            {
                "bus": In(AXI4LiteSignature(addr_width=addr_width, data_width=dw)),
                "hw": Out(wiring.Signature(hw)),
            }
        )

    def elaborate(self, platform):
        m = Module()
        bus, hw, rm = self.bus, self.hw, self.regmap
        dw = rm.data_width
        lanes = dw // 8
        word = ceil_log2(lanes)  # byte-address bits below the word index

        # --- write channel ---------------------------------------------------
        aw_full = Signal()
        aw_addr = Signal(self.addr_width)
        w_full = Signal()
        w_data = Signal(dw)
        w_strb = Signal(lanes)
        m.d.comb += [bus.awready.eq(~aw_full), bus.wready.eq(~w_full)]
        with m.If(bus.awvalid & bus.awready):
            m.d.sync += [aw_full.eq(1), aw_addr.eq(bus.awaddr)]
        with m.If(bus.wvalid & bus.wready):
            m.d.sync += [w_full.eq(1), w_data.eq(bus.wdata), w_strb.eq(bus.wstrb)]

        bvalid = Signal()
        bresp = Signal(2)
        m.d.comb += [bus.bvalid.eq(bvalid), bus.bresp.eq(bresp)]
        with m.If(bvalid & bus.bready):
            m.d.sync += bvalid.eq(0)
        do_write = Signal()  # driven below, with the read channel
        bit_mask = Cat(b.replicate(8) for b in w_strb)
        hit_w = Signal()

        # Single-pulse outputs are 0 except in the cycle after the write of a 1.
        for reg in rm.registers:
            for f in reg.fields:
                if f.singlepulse:
                    m.d.sync += getattr(hw, f"{reg.name}_{f.name}".lower()).eq(0)

        with m.If(do_write):
            m.d.sync += [aw_full.eq(0), w_full.eq(0), bvalid.eq(1), bresp.eq(Mux(hit_w, OKAY, SLVERR))]
            with m.Switch(aw_addr[word:]):
                for reg in rm.registers:
                    with m.Case(reg.offset >> word):
                        m.d.comb += hit_w.eq(1)
                        for f in reg.fields:
                            if "w" not in f.sw:
                                continue
                            port = getattr(hw, f"{reg.name}_{f.name}".lower())
                            sl = slice(f.lsb, f.lsb + f.width)
                            new = (w_data[sl] & bit_mask[sl]) | (port & ~bit_mask[sl])
                            m.d.sync += port.eq(w_data[sl] & bit_mask[sl] if f.singlepulse else new)
                for mem in rm.memories:
                    lo, n = mem.offset >> word, mem.entries
                    # A window is a power-of-two aligned range, so its index is a bit slice.
                    assert n & (n - 1) == 0 and lo % n == 0, f"mem {mem.name} must be power-of-two sized and aligned"
                    with m.Case(f"{(lo // n):0{self.addr_width - word - ceil_log2(n)}b}" + "-" * ceil_log2(n)):
                        m.d.comb += hit_w.eq(1)
                        port = getattr(hw, mem.name.lower())
                        m.d.comb += port.w_en.eq(w_strb)

        for mem in rm.memories:
            port = getattr(hw, mem.name.lower())
            m.d.comb += [port.w_data.eq(w_data), port.addr.eq(aw_addr[word:])]

        # --- read channel ----------------------------------------------------
        ar_busy = Signal()
        ar_addr = Signal(self.addr_width)
        stage1 = Signal()  # registered address valid: memories read in this cycle
        stage2 = Signal()  # memory data valid: rdata is captured in this cycle
        rvalid = Signal()
        rdata = Signal(dw)
        rresp = Signal(2)
        m.d.comb += [bus.arready.eq(~ar_busy), bus.rvalid.eq(rvalid), bus.rdata.eq(rdata), bus.rresp.eq(rresp)]
        with m.If(bus.arvalid & bus.arready):
            m.d.sync += [ar_busy.eq(1), ar_addr.eq(bus.araddr), stage1.eq(1)]
        m.d.sync += [stage2.eq(stage1)]
        with m.If(stage1):
            m.d.sync += stage1.eq(0)

        # While a read is in flight, the memory port's address is the read address;
        # a write waits (do_write needs ~ar_busy) so that the two never share a cycle.
        m.d.comb += do_write.eq(aw_full & w_full & ~bvalid & ~ar_busy)

        read_value = Signal(dw)
        hit_r = Signal()
        with m.Switch(ar_addr[word:]):
            for reg in rm.registers:
                with m.Case(reg.offset >> word):
                    m.d.comb += hit_r.eq(1)
                    for f in reg.fields:
                        if "r" not in f.sw or f.singlepulse:
                            continue
                        name = f"{reg.name}_{f.name}".lower()
                        value = getattr(hw, name) if hasattr(hw, name) else Const(f.reset, f.width)
                        m.d.comb += read_value[f.lsb : f.lsb + f.width].eq(value)
            for mem in rm.memories:
                lo, n = mem.offset >> word, mem.entries
                with m.Case(f"{(lo // n):0{self.addr_width - word - ceil_log2(n)}b}" + "-" * ceil_log2(n)):
                    m.d.comb += hit_r.eq(1)
                    m.d.comb += read_value.eq(getattr(hw, mem.name.lower()).r_data)
        for mem in rm.memories:
            port = getattr(hw, mem.name.lower())
            with m.If(ar_busy):
                m.d.comb += port.addr.eq(ar_addr[word:])
            m.d.comb += port.r_en.eq(stage1)

        with m.If(stage2):
            m.d.sync += [rvalid.eq(1), rdata.eq(read_value), rresp.eq(Mux(hit_r, OKAY, SLVERR))]
        with m.If(rvalid & bus.rready):
            m.d.sync += [rvalid.eq(0), ar_busy.eq(0)]
        return m


# -- Vivado interface attributes ----------------------------------------------------------------

AXIMM = "xilinx.com:interface:aximm:1.0"
AXIS = "xilinx.com:interface:axis:1.0"
CLOCK = "xilinx.com:signal:clock:1.0"
RESET = "xilinx.com:signal:reset:1.0"


def _ports(prefix, signature):
    for path, _member in signature.members.flatten():
        name = "_".join(path)
        yield f"{prefix}_{name}", name.upper()


def interface_attributes(*, clock, reset, freq_hz, axi_lite=(), axis_slaves=(), axis_masters=()) -> dict:
    """``{port: {attr: value}}`` for the given buses (each ``{BUSIF: (prefix, signature)}``).

    Vivado's IP packager and block designs infer an interface from port attributes:
    ``(* X_INTERFACE_INFO = "xilinx.com:interface:aximm:1.0 S_AXI AWADDR" *)`` on each port,
    ``X_INTERFACE_PARAMETER`` on the first port of each interface and on the clock and reset.
    """
    attrs = {}
    busifs = [*dict(axi_lite), *dict(axis_slaves), *dict(axis_masters)]
    attrs[clock] = {
        "X_INTERFACE_INFO": f"{CLOCK} {clock} CLK",
        "X_INTERFACE_PARAMETER": (
            f"XIL_INTERFACENAME {clock}, ASSOCIATED_BUSIF {':'.join(busifs)}, "
            f"ASSOCIATED_RESET {reset}, FREQ_HZ {freq_hz}"
        ),
    }
    attrs[reset] = {
        "X_INTERFACE_INFO": f"{RESET} {reset} RST",
        "X_INTERFACE_PARAMETER": f"XIL_INTERFACENAME {reset}, POLARITY ACTIVE_LOW",
    }
    for busif, (prefix, sig) in dict(axi_lite).items():
        for i, (port, logical) in enumerate(_ports(prefix, sig)):
            attrs[port] = {"X_INTERFACE_INFO": f"{AXIMM} {busif} {logical}"}
            if i == 0:
                attrs[port]["X_INTERFACE_PARAMETER"] = (
                    f"XIL_INTERFACENAME {busif}, PROTOCOL AXI4LITE, DATA_WIDTH {sig.data_width}, "
                    f"ADDR_WIDTH {sig.addr_width}, FREQ_HZ {freq_hz}"
                )
    for busif, (prefix, sig) in [*dict(axis_slaves).items(), *dict(axis_masters).items()]:
        for i, (port, logical) in enumerate(_ports(prefix, sig)):
            attrs[port] = {"X_INTERFACE_INFO": f"{AXIS} {busif} {logical}"}
            if i == 0:
                attrs[port]["X_INTERFACE_PARAMETER"] = (
                    f"XIL_INTERFACENAME {busif}, TDATA_NUM_BYTES {sig.data_width // 8}, HAS_TLAST 1, "
                    f"HAS_TREADY 1, HAS_TKEEP 0, HAS_TSTRB 0, TUSER_WIDTH 0, FREQ_HZ {freq_hz}"
                )
    return attrs


def annotate(component, **kwargs) -> dict:
    """Put the :func:`expected` attributes on the component's port signals; return them."""
    attrs = interface_attributes(**kwargs)
    for port, values in attrs.items():
        getattr(component, port).attrs.update(values)
    return attrs


_DECL = re.compile(r"((?:\(\*[^*]*\*\)\s*)*)\b(input|output)\s+(?:\[[^\]]+\]\s*)?(\w+)\s*;")
_ATTR = re.compile(r'\(\*\s*(\w+)\s*=\s*"([^"]*)"\s*\*\)')


def port_attributes(verilog: str, module: str) -> dict:
    """``{port: {attr: value}}`` as written in the Verilog of ``module`` (Yosys's output style)."""
    body = verilog.split(f"module {module}(", 1)[1].split("endmodule", 1)[0]
    return {m.group(3): dict(_ATTR.findall(m.group(1))) for m in _DECL.finditer(body)}


def check_attributes(verilog: str, module: str, attrs: dict) -> list[str]:
    """Problems with the attributes of ``module``'s ports in ``verilog``; an empty list when all are right.

    Two things can go wrong: Amaranth #1616 (two output ports that are one net, for example two
    outputs driven by the same constant, get the same attribute set, the last one written; so
    every output of famnn_axi is driven by its own cell), and a port optimised away or renamed.
    """
    found = port_attributes(verilog, module)
    problems = []
    for port, want in attrs.items():
        if port not in found:
            problems.append(f"port {port} is missing from module {module}")
            continue
        for key, value in want.items():
            got = found[port].get(key)
            if got != value:
                problems.append(f"port {port}: {key} is {got!r}, expected {value!r}")
    return problems
