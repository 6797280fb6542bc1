"""The one multiplier of famnn's pipelines, registered in and out, for a generic or an ECP5 target.

:class:`Multiplier` is ``p = a b`` with a register on each operand and one on the product, so
that its latency is 2 and no path enters or leaves it through the multiply:

* ``target="generic"`` (the default; what ``famnn verilog`` writes): ``a * b`` between fabric
  registers. Yosys' ``synth_xilinx`` packs them into the DSP48E1's AREG/BREG/MREG.
* ``target="ecp5"``: an ``Instance("MULT18X18D")`` with the same three registers inside the DSP
  block (``REG_INPUTA_CLK``, ``REG_INPUTB_CLK``, ``REG_OUTPUT_CLK = "CLK0"``, clock enable
  ``CE0``, synchronous reset ``RST0``). Yosys' ``synth_ecp5`` maps a ``$mul`` to a bare
  MULT18X18D and never packs registers into it, so without this the multiply sits between two
  fabric registers with the routing to and from the DSP on the same path (issue 14).

On either target, ``style="fabric"`` builds the product from shifted partial products in the
fabric (adders, no multiplier block), with the same registers and latency: in the input stage the
partial products of each group of :data:`FABRIC_GROUP` bits of ``b`` are summed and registered, in
the product stage the groups' sums are added. It is for a design that has more products than its
device has multiplier blocks: famnn_nav at P = all on the ECP5 (161 products, 156 MULT18X18D) puts
NN3's five there (``FamnnNav(nn3_products="fabric")``, ``famnn verilog --nn3-products fabric``).

The targets and styles are the same function of the cycle-by-cycle inputs; tests/hw/test_dsp.py
simulates the ECP5 netlist (with a model of the primitive, the only one, since Yosys ships it as a
black box) and the fabric style against the generic one on random vectors with stalls and resets.
"""

from __future__ import annotations

from amaranth import ClockSignal, Const, Instance, Module, Mux, ResetSignal, Shape, Signal
from amaranth.lib import wiring
from amaranth.lib.wiring import In, Out

TARGETS = ("generic", "ecp5")
STYLES = ("dsp", "fabric")  # a multiplier block (Yosys' inference, or the MULT18X18D), or adders
ECP5_WIDTH = 18  # MULT18X18D operands, each signed or not by its SIGNEDA / SIGNEDB pin
FABRIC_GROUP = 3  # bits of b per partial-product sum in the fabric style's input stage


def _one_of(value, choices, *, what: str, owner: str) -> str:
    """``value`` if it is one of ``choices`` (strings), else a TypeError or ValueError naming ``owner``'s ``what``."""
    message = f"{owner} {what} must be one of {', '.join(choices)}, not {value!r}"
    if not isinstance(value, str):
        raise TypeError(message)
    if value not in choices:
        raise ValueError(message)
    return value


def check_style(style, *, owner: str) -> str:
    """``style`` read as one of :data:`STYLES`; ``owner`` names the caller in the error."""
    return _one_of(style, STYLES, what="style", owner=owner)


def check_target(target, *, owner: str) -> str:
    """``target`` read as one of :data:`TARGETS`; ``owner`` names the caller in the error."""
    return _one_of(target, TARGETS, what="target", owner=owner)


class Multiplier(wiring.Component):
    """``p = a b``, with the operands and the product registered: latency 2 cycles (:attr:`latency`).

    Parameters
    ----------
    a_shape, b_shape : Shape
        The operands, each signed or unsigned.
    target : "generic" or "ecp5"
        Fabric registers around an Amaranth ``*``, or the registers of an ECP5 MULT18X18D.
    registered_inputs : bool
        True (the default): the operand registers are the multiplier's own, latency 2. False: the
        operands are registers already (the caller's), only the product is registered, latency 1;
        for a loop whose operands are the output of a select (the classifier's fold), where an
        operand register inside the DSP would put the DSP's routing out and back in one cycle.
    style : "dsp" or "fabric"
        "dsp" (the default): a multiplier block. "fabric": shifted partial products and adders,
        the same registers and latency (``b`` unsigned only; with ``registered_inputs`` the input
        stage registers the sums of each :data:`FABRIC_GROUP` bits of ``b``' partial products).

    Ports
    -----
    a : In(a_shape), b : In(b_shape) - the operands, loaded into the input registers when ``en``
    en : In(1) - the pipeline advances: every register loads (a clock enable)
    p : Out(shape of ``a * b``) - the product register, ``a b`` of the operands loaded one
        advancing cycle before it loads

    Notes
    -----
    ``p[t] = a[t'] b[t']`` where ``t'`` is the second-last advancing cycle before ``t`` (the last
    with ``registered_inputs=False``); the sync
    reset clears all three registers. Throughput: one product per clock. On ECP5 each operand must
    fit the primitive's 18 bits (a signed one is sign-extended, an unsigned one zero-extended).
    """

    def __init__(
        self, *, a_shape, b_shape, target: str = "generic", registered_inputs: bool = True, style: str = "dsp"
    ):
        try:
            self.target = check_target(target, owner="Multiplier")
            self.style = check_style(style, owner="Multiplier")
            if not isinstance(registered_inputs, bool):
                raise TypeError(f"Multiplier registered_inputs must be a bool, not {registered_inputs!r}")
            a_shape, b_shape = Shape.cast(a_shape), Shape.cast(b_shape)
            for name, s in (("a_shape", a_shape), ("b_shape", b_shape)):
                if target == "ecp5" and style == "dsp" and s.width > ECP5_WIDTH:
                    raise ValueError(
                        f"Multiplier {name} must be at most {ECP5_WIDTH} bits wide on target ecp5 "
                        f"(one MULT18X18D), not {s.width} ({s!r})"
                    )
            if style == "fabric" and b_shape.signed:
                raise ValueError(f"Multiplier b_shape must be unsigned in the fabric style, not {b_shape!r}")
        except (TypeError, ValueError):
            self._MustUse__silence = True  # refused: never to be elaborated
            raise
        p_shape = (Signal(a_shape) * Signal(b_shape)).shape()
        self.a_shape, self.b_shape, self.registered_inputs = a_shape, b_shape, registered_inputs
        super().__init__({"a": In(a_shape), "b": In(b_shape), "en": In(1), "p": Out(p_shape)})

    @property
    def latency(self) -> int:
        return 2 if self.registered_inputs else 1

    def elaborate(self, platform):
        m = Module()
        if self.style == "fabric":
            return self._fabric(m)
        if self.target == "generic":
            a_q, b_q = self.a, self.b
            if self.registered_inputs:
                a_q, b_q = Signal(self.a_shape, name="a_q"), Signal(self.b_shape, name="b_q")
                with m.If(self.en):
                    m.d.sync += [a_q.eq(self.a), b_q.eq(self.b)]
            with m.If(self.en):
                m.d.sync += self.p.eq(a_q * b_q)
            return m
        # The operands extended to 18 bits by their own signedness, the pins telling the DSP.
        a18, b18 = Signal(ECP5_WIDTH), Signal(ECP5_WIDTH)
        m.d.comb += [a18.eq(self.a), b18.eq(self.b)]
        p36 = Signal(2 * ECP5_WIDTH)
        ports = {f"i_A{k}": a18[k] for k in range(ECP5_WIDTH)} | {f"i_B{k}": b18[k] for k in range(ECP5_WIDTH)}
        ports |= {f"i_C{k}": Const(0, 1) for k in range(ECP5_WIDTH)}
        ports |= {f"o_P{k}": p36[k] for k in range(2 * ECP5_WIDTH)}
        ports |= {
            "i_SIGNEDA": Const(int(self.a_shape.signed), 1),
            "i_SIGNEDB": Const(int(self.b_shape.signed), 1),
            "i_SOURCEA": Const(0, 1),
            "i_SOURCEB": Const(0, 1),
            "i_CLK0": ClockSignal(),
            "i_CE0": self.en,
            "i_RST0": ResetSignal(),
        }
        # The shift chains (SRIA, SRIB) and the other clocks, enables and resets are left
        # unconnected, as Yosys' own mapping leaves them (lattice/dsp_map_18x18.v): tied to a
        # constant, their 20-odd pins per block make nextpnr fail to route the ground net.
        regs = ("INPUTA", "INPUTB", "OUTPUT") if self.registered_inputs else ("OUTPUT",)
        params = {f"p_REG_{r}_{f}": v for r in regs for f, v in _REG.items()}
        if not self.registered_inputs:
            params |= {"p_REG_INPUTA_CLK": "NONE", "p_REG_INPUTB_CLK": "NONE"}
        m.submodules.mult = Instance(
            "MULT18X18D",
            **params,
            p_REG_INPUTC_CLK="NONE",
            p_REG_PIPELINE_CLK="NONE",
            p_RESETMODE="SYNC",
            p_GSR="DISABLED",
            **ports,
        )
        m.d.comb += self.p.eq(p36)
        return m

    def _fabric(self, m):
        """``a b`` as ``sum_i b[i] (a << i)``: in the input stage (with ``registered_inputs``) the
        sum of each group of :data:`FABRIC_GROUP` bits, registered; in the product stage the sum
        of the groups, each shifted to its place. No ``$mul`` reaches Yosys, so no DSP block."""

        def partial(a, b, lo, hi):  # sum over i in [lo, hi) of b[i] (a << (i - lo))
            terms = [Mux(b[i], a << (i - lo), 0) for i in range(lo, hi)]
            return sum(terms[1:], terms[0])

        w = self.b_shape.width
        groups = [(lo, min(lo + FABRIC_GROUP, w)) for lo in range(0, w, FABRIC_GROUP)]
        sums = [partial(self.a, self.b, lo, hi) for lo, hi in groups]
        if self.registered_inputs:
            regs = [
                Signal(Shape(self.a_shape.width + FABRIC_GROUP, self.a_shape.signed), name=f"g{k}")
                for k in range(len(groups))
            ]
            with m.If(self.en):
                m.d.sync += [r.eq(v) for r, v in zip(regs, sums)]
            sums = regs
        total = sum(v << lo for v, (lo, _) in zip(sums, groups))
        with m.If(self.en):
            m.d.sync += self.p.eq(total)  # the exact product, which fits p's shape
        return m


_REG = {"CLK": "CLK0", "CE": "CE0", "RST": "RST0"}
