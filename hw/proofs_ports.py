"""The formal specs of famnn's ports beyond the inference streams (docs/formal.md): the host
port of the memories (issue 13) and famnn_axi's AXI4-Lite channels (issue 14).

* :func:`host_port_spec` - on a design with a host port (``wr`` and ``rd`` requests in, the
  word on ``rdata`` out: a classifier, the learner, famnn_nav), with every stream free: the word
  held and stable until taken, no request taken in reset, one read outstanding.
* :func:`axi_lite_spec` - on famnn_axi with every input port free: no AXI4-Lite handshake in
  reset, B and R held and stable until taken, no response unasked.

Each takes ``mutation``, a known bug (one edit of a method's source), so that a test can check
that the proof then fails. Where the induction needs it, a spec adds a lemma on the design's own
registers, found by name in the elaborated design (as :mod:`famnn.hw.proofs_flow` does) and
proved with the properties.
"""

from __future__ import annotations

from amaranth import Cat, ClockSignal, ResetSignal, Signal
from amaranth.hdl import Assert, Fragment

from famnn.hw import axi as hw_axi
from famnn.hw import proofs_flow as flow
from famnn.hw import top as hw_top
from famnn.hw.axil import AxiLiteRegisters
from famnn.hw.learner import SFAMLearner
from famnn.hw.proofs import Harness, _check_mutation, _mutated, drive_streams, free_stream_inputs, mutant_class
from famnn.hw.sfam import FAMNNClassifier

# -- 1. the host port of the memories (issue 13) -----------------------------------------------------

HOST_PROPERTIES = ("rdata_valid_held", "rdata_payload_stable", "host_no_accept_in_reset", "one_read_outstanding")
# Proved by k-induction; one_read_outstanding counts requests against words in a register of the
# harness, which the induction does not relate to the design's own state, so it is checked by BMC.
HOST_INDUCTIVE = ("rdata_valid_held", "rdata_payload_stable", "host_no_accept_in_reset")
# famnn_nav's induction needs a lemma on its read registers: its two classifiers' and NN3's tables'
# (_nav_host_lemma).
HOST_NAV_INDUCTIVE = (*HOST_INDUCTIVE, "host_read_accounted")
# k for the k-induction of HOST_INDUCTIVE: a read passes reading, waiting and picking (the two
# registered steps of its select, stop 29) before rdata, so 3 cycles of history no longer rule out
# a word loaded onto an rdata that already holds one; 4 do.
HOST_PROVE_DEPTH = 4

# Mutations of the host port, each one edit of a method: (the class, the method, how, anchor,
# text, the property it breaks). ``FAMNNClassifier`` mutations reach a famnn_nav through its two
# classifiers.
HOST_MUTATIONS = {
    # A request taken in reset (the classifier's port before the gate of issue 17).
    "accept_in_reset": (
        FAMNNClassifier,
        "_host",
        "replace",
        "live = free & ~ResetSignal()",
        "live = free",
        "host_no_accept_in_reset",
    ),
    # A read taken while the last word still waits on rdata: the word is overwritten while stalled.
    "read_over_held_word": (
        FAMNNClassifier,
        "_host",
        "replace",
        "& ~waiting & ~self.rdata.valid & ~ResetSignal())",
        "& ~waiting & ~ResetSignal())",
        "rdata_payload_stable",
    ),
    # rdata cleared in the cycle after it rose, taken or not.
    "rdata_drop": (
        FAMNNClassifier,
        "_host",
        "replace",
        "with m.If(self.rdata.valid & self.rdata.ready):",
        "with m.If(self.rdata.valid):",
        "rdata_valid_held",
    ),
    # The learner's idle state takes a request in reset.
    "learner_accept_in_reset": (
        SFAMLearner,
        "elaborate",
        "replace",
        "with m.If(ResetSignal()):",
        "with m.If(Const(0, 1)):",
        "host_no_accept_in_reset",
    ),
    # famnn_nav: a second read, to the other classifier, taken while the first word is out.
    "second_read": (
        hw_top.FamnnNav,
        "_host",
        "replace",
        "c.rd.valid.eq(self.rd.valid & mine_r & ~busy & ok),",
        "c.rd.valid.eq(self.rd.valid & mine_r & ok),",
        "one_read_outstanding",
    ),
    # famnn_nav: the word of a read of NN3's tables cleared in the cycle after it rose, taken or not.
    "tables_rdata_drop": (
        hw_top.FamnnNav,
        "_host",
        "replace",
        "with m.If(t_valid & self.rdata.ready):",
        "with m.If(t_valid):",
        "rdata_valid_held",
    ),
}


def host_mutant(dut, mutation: str):
    """``dut`` (a :class:`~famnn.hw.sfam.FAMNNClassifier` with ``host=True``, a
    :class:`~famnn.hw.learner.SFAMLearner` or a :class:`~famnn.hw.top.FamnnNav`) with the
    host-port ``mutation`` of :data:`HOST_MUTATIONS` built in: the instance (or, for a classifier
    mutation in famnn_nav, each of its two classifiers) gets a subclass whose method is its
    source with one edit."""
    _check_mutation(mutation, HOST_MUTATIONS, "host_port_spec")
    cls, method, how, anchor, text, _ = HOST_MUTATIONS[mutation]
    inner = [getattr(dut, k, None) for k in ("c1", "c2")]
    targets = [dut] if isinstance(dut, cls) else [c for c in inner if isinstance(c, cls)]
    if not targets:
        for obj in (dut, *vars(dut).values()):  # not elaborated: no unused-elaboratable warnings
            if hasattr(obj, "_MustUse__silence"):
                obj._MustUse__silence = True
        where = f"{cls.__name__}.{method}"
        raise TypeError(f"host_port_spec mutation {mutation!r} edits {where}, which {type(dut).__name__} does not hold")
    mutant = mutant_class(cls, method, how, anchor, text, what=f"host mutation {mutation!r}")
    for t in targets:
        t.__class__ = mutant
    return dut


def _nav_host_lemma(nav):
    """famnn_nav elaborated, and the lemma its host-port induction needs: ``host_read_busy`` is
    high exactly while one classifier holds the read taken (reading its address, ``reading``;
    its word on its read registers, ``waiting``; its lane groups' words in ``host_group``,
    ``picking``; or on its ``rdata``) or NN3's tables hold it
    (``tables_reading``, then their read register, ``tables_rdata_valid``), and never two.
    Without it the induction starts from a state where a word waits on rdata with ``busy`` low,
    takes a read from the other classifier and switches the word under a stall: unreachable,
    but not excluded by 3 cycles of history."""
    fragment = Fragment.get(nav, None)
    top = flow._assigned(fragment)
    busy = flow._need(top, "host_read_busy", "famnn_nav")
    held = flow._need(top, "tables_reading", "famnn_nav") + flow._need(top, "tables_rdata_valid", "famnn_nav")
    for name in ("famnn1", "famnn2"):
        own = flow._assigned(flow._sub(fragment, name))
        held = held + flow._need(own, "reading", name) + flow._need(own, "waiting", name)
        held = held + flow._need(own, "picking", name)
        held = held + flow._need(own, "rdata__valid", name)
    return fragment, held == busy


def host_port_spec(make_dut, *, count_width: int = 4, mutation: str | None = None) -> Harness:
    """The stream contracts on the host port of ``make_dut()``: its ``wr`` and ``rd`` requests
    in, ``rdata`` out, with every stream of the design free (its inference input ``i`` and
    output ``o`` too, so host accesses meet decisions in flight) and a free reset.

    * ``rdata_valid_held``, ``rdata_payload_stable``: a read word, once offered, stays offered and
      unchanged until it is taken (outside reset; a reset may withdraw it);
    * ``host_no_accept_in_reset``: no write and no read request is taken while reset is high (a
      write taken then would change a memory, which reset does not clear);
    * ``one_read_outstanding``: every word delivered was requested, and at most one request is
      unanswered (the port has one read register); requests and words are counted modulo
      ``2 ** count_width`` since the last reset.

    ``mutation`` (one of :data:`HOST_MUTATIONS`) edits the design's ``_host`` (:func:`host_mutant`).
    """
    _check_mutation(mutation, HOST_MUTATIONS, "host_port_spec")
    dut = make_dut()
    if mutation is not None:
        dut = host_mutant(dut, mutation)
    design, lemma = dut, None
    if isinstance(dut, hw_top.FamnnNav):
        design, lemma = _nav_host_lemma(dut)
    inputs = free_stream_inputs(dut)

    def build(m, h):
        m.submodules.dut = design
        if lemma is not None:  # proved too (an assert, not an assumption): the induction needs it
            m.d.comb += Assert(lemma, "host_read_accounted")
        drive_streams(m, h, dut)
        rst = ResetSignal()
        was_stalled = Signal(name="rdata_was_stalled")
        was_word = Signal.like(dut.rdata.payload, name="rdata_was_word")
        m.d.sync += [was_stalled.eq(dut.rdata.valid & ~dut.rdata.ready), was_word.eq(dut.rdata.payload)]
        with m.If(was_stalled & ~rst):
            m.d.comb += Assert(dut.rdata.valid, "rdata_valid_held")
            m.d.comb += Assert(dut.rdata.payload == was_word, "rdata_payload_stable")
        wrote, asked = dut.wr.valid & dut.wr.ready, dut.rd.valid & dut.rd.ready
        with m.If(rst):
            m.d.comb += Assert(~wrote & ~asked, "host_no_accept_in_reset")
        gave = dut.rdata.valid & dut.rdata.ready
        requests = Signal(count_width, name="host_requests")
        words = Signal(count_width, name="host_words")
        m.d.sync += [requests.eq(requests + asked), words.eq(words + gave)]
        pending = Signal(count_width, name="host_pending")  # requests not yet answered, this cycle's included
        m.d.comb += pending.eq(requests + asked - words - gave)
        with m.If(~rst):
            m.d.comb += Assert((words + gave <= requests + asked) & (pending <= 1), "one_read_outstanding")

    return Harness(inputs, build)


# -- 2. famnn_axi's AXI4-Lite channels (issue 14's register block) ---------------------------------

LITE_PROPERTIES = (
    "lite_no_transfer_in_reset",
    "bvalid_held",
    "bresp_stable",
    "rvalid_held",
    "rdata_stable",
    "lite_no_response_unasked",
)
# Proved by k-induction, with the lemma lite_read_accounted (_lite_lemma); the response count
# (two counters per channel) by BMC.
LITE_INDUCTIVE = (*LITE_PROPERTIES[:-1], "lite_read_accounted")
_LITE_IN = {"awaddr", "awprot", "awvalid", "wdata", "wstrb", "wvalid", "bready", "araddr", "arprot", "arvalid",
            "rready"}  # fmt: skip

# Mutations, each one edit of AxiLiteRegisters.elaborate (``regs``) or FamnnAxi.elaborate
# (``axi``): (which, how, anchor, text, the property it breaks).
_LITE_LIVE = 'connect_flat(m, self, "s_axi", regs.bus, live=self.aresetn & ~rst_q)'
LITE_MUTATIONS = {
    # the write response withdrawn a cycle after it rose, taken or not
    "bvalid_drop": ("regs", "replace", "with m.If(bvalid & bus.bready):", "with m.If(bvalid):", "bvalid_held"),
    # a read taken while the last one's data waits on R: rdata overwritten under a stall
    "read_over_held_data": ("regs", "replace", "bus.arready.eq(~ar_busy)", "bus.arready.eq(1)", "rdata_stable"),
    # the channels not gated by the reset (before issue 17): a write taken in reset
    "lite_ungated": ("axi", "replace", _LITE_LIVE, 'connect_flat(m, self, "s_axi", regs.bus)',
                     "lite_no_transfer_in_reset"),
    # gated by the port alone: a response from before a one-cycle aresetn pulse is withdrawn
    "lite_port_gate_only": ("axi", "replace", _LITE_LIVE,
                            'connect_flat(m, self, "s_axi", regs.bus, live=self.aresetn)', "bvalid_held"),
}  # fmt: skip


def _lite_lemma(axi):
    """famnn_axi elaborated, and the lemma the induction of ``rdata_stable`` needs: the register
    block's read stages (``stage1``: the address registered, ``stage2``: the memory read, and
    ``rvalid``) hold one read at most, exactly while ``ar_busy`` is high. Without it the
    induction starts from an unreachable state with a second read behind a stalled one."""
    fragment = Fragment.get(axi, None)
    regs = flow._assigned(flow._sub(fragment, "regs"))
    held = 0
    for name in ("stage1", "stage2", "rvalid"):
        held = held + flow._need(regs, name, "the AXI4-Lite register block")
    return fragment, held == flow._need(regs, "ar_busy", "the AXI4-Lite register block")


def axi_lite_spec(make_axi, *, count_width: int = 4, mutation: str | None = None) -> Harness:
    """The AXI4-Lite responder contracts on famnn_axi's ``s_axi_*`` (``make_axi()``, a
    :class:`~famnn.hw.axi.FamnnAxi`), with every input port free: the five channels, both
    streams, and ``aresetn = ~rst``. After ARM IHI 0022 (AXI4-Lite), A3.1.2 and A3.2.1:

    * ``lite_no_transfer_in_reset``: no handshake on AW, W, AR, B or R while ``aresetn`` is low;
    * ``bvalid_held``, ``bresp_stable``, ``rvalid_held``, ``rdata_stable``: a response, once
      offered, stays offered and unchanged (``rdata`` and ``rresp``) until it is taken (outside
      reset: a reset may withdraw it);
    * ``lite_no_response_unasked``: B responses never outnumber the AW and W transfers, R
      responses never the AR transfers, since the last reset (counted modulo ``2 ** count_width``);
    * ``lite_read_accounted``: the lemma of :func:`_lite_lemma`.

    ``mutation`` (one of :data:`LITE_MUTATIONS`) builds the register block, or famnn_axi, from
    one edit of its ``elaborate``.
    """
    _check_mutation(mutation, LITE_MUTATIONS, "axi_lite_spec")
    dut = make_axi()
    if mutation is not None:
        which, how, anchor, text, _ = LITE_MUTATIONS[mutation]
        what = f"AXI4-Lite mutation {mutation!r}"
        if which == "regs":
            mutant = mutant_class(AxiLiteRegisters, "elaborate", how, anchor, text, what=what)
            dut = _mutated(dut, [(hw_axi, "AxiLiteRegisters", mutant)])
        else:
            dut.__class__ = mutant_class(type(dut), "elaborate", how, anchor, text, what=what)
    design, lemma = _lite_lemma(dut)
    port = lambda name: getattr(dut, f"s_axi_{name}")  # noqa: E731
    inputs = {f"s_axi_{k}": len(port(k)) for k in sorted(_LITE_IN)}
    inputs |= {k: len(getattr(dut, k)) for k in ("s_axis_tdata", "s_axis_tlast", "s_axis_tvalid", "m_axis_tready")}

    def build(m, h):
        m.submodules.dut = design
        m.d.comb += Assert(lemma, "lite_read_accounted")  # proved too: the induction needs it
        m.d.comb += [getattr(dut, k).eq(getattr(h, k)) for k in inputs]
        m.d.comb += [dut.aclk.eq(ClockSignal()), dut.aresetn.eq(~ResetSignal())]
        rst = ResetSignal()
        hs = {ch: port(f"{ch}valid") & port(f"{ch}ready") for ch in ("aw", "w", "ar", "b", "r")}
        with m.If(rst):
            m.d.comb += Assert(~(hs["aw"] | hs["w"] | hs["ar"] | hs["b"] | hs["r"]), "lite_no_transfer_in_reset")
        for ch, payload in (("b", port("bresp")), ("r", Cat(port("rdata"), port("rresp")))):
            stalled = Signal(name=f"{ch}_was_stalled")
            was = Signal(len(payload), name=f"{ch}_was_payload")
            m.d.sync += [stalled.eq(port(f"{ch}valid") & ~port(f"{ch}ready")), was.eq(payload)]
            with m.If(stalled & ~rst):
                m.d.comb += Assert(port(f"{ch}valid"), f"{ch}valid_held")
                m.d.comb += Assert(payload == was, "bresp_stable" if ch == "b" else "rdata_stable")
        count = {ch: Signal(count_width, name=f"n_{ch}") for ch in hs}
        m.d.sync += [count[ch].eq(count[ch] + hs[ch]) for ch in hs]
        now = {ch: count[ch] + hs[ch] for ch in hs}
        with m.If(~rst):
            ok = (now["b"] <= now["aw"]) & (now["b"] <= now["w"]) & (now["r"] <= now["ar"])
            m.d.comb += Assert(ok, "lite_no_response_unasked")

    return Harness(inputs, build)
