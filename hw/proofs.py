"""The formal specs of famnn's hardware: what :mod:`famnn.hw.formal` proves (docs/formal.md).

Three kinds, each a function that returns an Amaranth spec (a design with named asserts) and
takes ``mutation``, a known bug to inject, so that a test can check that the proof then fails:

* **against a naive reference** - :func:`complement_coder_spec`, :func:`min_sum_spec`,
  :func:`choice_spec`, :func:`vigilance_spec`: the component and a combinational description
  written straight from the paper's equations, on free inputs (every input value), one assert
  that the two agree. Checked by BMC of depth 1 (combinational: complete).
* **equivalence across P** - :func:`p_equivalence_spec`: the classifier at ``P = 1`` and at
  ``P = k`` take the same free input stream in lockstep, with no back-pressure; the faster one's
  output is delayed by the difference in latency, and then in every cycle the valids agree and,
  when valid, the whole result (label, category, unfamiliar flag, tag). Checked by k-induction
  (every input sequence, every reachable state, any reset).
* **stream contracts** - :func:`stream_contract_spec`: on a design with one stream in and one
  out (``famnn_nav``, a classifier), with free input valid/payload, output ready and reset:
  ``valid_held`` (valid, once high, stays high until ready), ``payload_stable`` (the payload is
  unchanged while valid and not ready), ``no_accept_in_reset`` (no input transfer while reset is
  high) and ``no_duplicate`` (never more outputs delivered than inputs accepted since reset).
"""

from __future__ import annotations

import contextlib
import inspect
import sys
import textwrap
from fractions import Fraction

import numpy as np
from amaranth import ClockSignal, Module, Mux, ResetSignal, Signal, unsigned
from amaranth.asserts import AnyConst
from amaranth.hdl import Assert, Assume
from amaranth.lib import data, stream, wiring
from amaranth.lib.wiring import In, Out

from famnn.hw import pipeline as hw_pipeline
from famnn.hw import regmap as hw_regmap
from famnn.hw import sfam as hw_sfam
from famnn.hw import top as hw_top
from famnn.hw.axi import FamnnAxi, regmap_parameters
from famnn.hw.sfam import ChoiceCompare, ComplementCoder, CrossProducts, FAMNNClassifier, MinSum, VigilanceTest
from famnn.model.core.fixedpoint import FixedSpec, exact_fraction
from famnn.model.fixed import IntSFAM

RESULT_FIELDS = ("label", "category", "unfamiliar", "tag")


class Harness(wiring.Component):
    """Free inputs of the given shapes; ``build(m, harness)`` adds the designs and the asserts."""

    def __init__(self, inputs: dict, build):
        self._build = build
        super().__init__({k: In(v) for k, v in inputs.items()})

    def elaborate(self, platform):
        m = Module()
        self._build(m, self)
        return m


HOST_STREAMS = (("i", "wr", "rd"), ("o", "rdata"))  # a design with a host port: streams in, streams out


def free_stream_inputs(dut, streams=HOST_STREAMS) -> dict:
    """The :class:`Harness` inputs that drive ``dut``'s streams freely: ``<s>_valid`` and
    ``<s>_payload`` of each input stream, ``<s>_ready`` of each output stream (see :func:`drive_streams`)."""
    ins, outs = streams
    inputs = {}
    for s in ins:
        inputs |= {f"{s}_valid": 1, f"{s}_payload": unsigned(len(getattr(dut, s).payload.as_value()))}
    return inputs | {f"{s}_ready": 1 for s in outs}


def drive_streams(m, h, dut, streams=HOST_STREAMS) -> None:
    """Drive ``dut``'s streams from the harness ``h``'s inputs of :func:`free_stream_inputs`."""
    ins, outs = streams
    for s in ins:
        port = getattr(dut, s)
        m.d.comb += [port.valid.eq(getattr(h, f"{s}_valid")), port.payload.eq(getattr(h, f"{s}_payload"))]
    m.d.comb += [getattr(dut, s).ready.eq(getattr(h, f"{s}_ready")) for s in outs]


def _check_mutation(mutation, allowed, owner):
    if mutation is not None and mutation not in allowed:
        raise ValueError(f"{owner} mutation must be None or one of {tuple(allowed)}, not {mutation!r}")


# -- mutants: each a known bug that some proof must catch ----------------------------------------


class _CoderOffByOne(ComplementCoder):
    """Complement coding with ``Q + 1 - x`` (an off-by-one complement)."""

    def elaborate(self, platform):
        m = Module()
        M = self.spec.m
        for k in range(M):
            m.d.comb += [self.i[k].eq(self.x[k]), self.i[M + k].eq(self.spec.q_max + 1 - self.x[k])]
        return m


class _MinSumFlipped(MinSum):
    """``min`` written with the comparison flipped (a max in the last component)."""

    def elaborate(self, platform):
        m = Module()
        M2 = 2 * self.spec.m
        terms = [Mux(self.i[k] < self.w[k], self.i[k], self.w[k]) for k in range(M2 - 1)]
        terms.append(Mux(self.i[M2 - 1] > self.w[M2 - 1], self.i[M2 - 1], self.w[M2 - 1]))
        m.d.comb += self.s.eq(hw_pipeline.adder_tree(terms))
        return m


class _ChoiceTieWins(ChoiceCompare):
    """Equal choices and equal matches counted as a win (``>=`` for ``>`` on the match)."""

    def elaborate(self, platform):
        m = Module()
        same = self.x_a == self.x_b
        m.d.comb += [
            self.a_beats_b.eq((self.x_a > self.x_b) | (same & (self.s_a >= self.s_b))),
            self.tie.eq(same & (self.s_a == self.s_b)),
        ]
        if self.index_width is not None:  # the index rule as ChoiceCompare's, on the mutated win
            m.d.comb += self.a_first.eq(self.a_beats_b | (self.tie & (self.j_a < self.j_b)))
        return m


class _OutputRegisterNoStall(hw_pipeline.OutputRegister):
    """An output register that ignores ``o.ready`` (the dropped stall): it loads every result."""

    def elaborate(self, platform):
        m = Module()
        m.d.comb += self.i.ready.eq(1)
        with m.If(self.o.valid & self.o.ready):
            m.d.sync += self.o.valid.eq(0)
        with m.If(self.i.valid):
            m.d.sync += [self.o.valid.eq(1), self.o.payload.eq(self.i.payload)]
        return m


class _OutputRegisterValidDrop(hw_pipeline.OutputRegister):
    """An output register that withdraws valid after one cycle, taken or not."""

    def elaborate(self, platform):
        m = Module()
        m.d.comb += self.i.ready.eq(~self.o.valid | self.o.ready)
        m.d.sync += self.o.valid.eq(0)
        with m.If(self.i.valid & self.i.ready):
            m.d.sync += [self.o.valid.eq(1), self.o.payload.eq(self.i.payload)]
        return m


class _OutputRegisterRepeat(hw_pipeline.OutputRegister):
    """An output register that keeps valid after a transfer (each result delivered twice)."""

    def elaborate(self, platform):
        m = Module()
        m.d.comb += self.i.ready.eq(~self.o.valid | self.o.ready)
        repeat = Signal()
        with m.If(self.o.valid & self.o.ready):
            m.d.sync += [self.o.valid.eq(~repeat), repeat.eq(~repeat)]
        with m.If(self.i.valid & self.i.ready):
            m.d.sync += [self.o.valid.eq(1), self.o.payload.eq(self.i.payload), repeat.eq(0)]
        return m


@contextlib.contextmanager
def _patched(module, name, value):
    old = getattr(module, name)
    setattr(module, name, value)
    try:
        yield
    finally:
        setattr(module, name, old)


def _mutated(dut, patches):
    """``dut``, elaborated with each ``(module, name, value)`` of ``patches`` in place.

    A design builds its components inside ``elaborate``, so a component class replaced there
    (``famnn.hw.sfam.ChoiceCompare``, ``famnn.hw.top.OutputRegister``) becomes the mutant in it.
    """
    elaborate = dut.elaborate

    def patched_elaborate(platform):
        with contextlib.ExitStack() as stack:
            for p in patches:
                stack.enter_context(_patched(*p))
            return elaborate(platform)

    dut.elaborate = patched_elaborate
    return dut


class MutationAnchorError(RuntimeError):
    """A source mutation's anchor is not (or not once) in the method it edits: the design changed."""


def edit_source(src: str, how: str, anchor: str, text: str, *, what: str, where: str, error=MutationAnchorError) -> str:
    """``src`` with one textual edit: ``replace`` (the ``anchor``, found exactly once, becomes
    ``text``) or ``insert`` (``text``'s lines go after the one line whose stripped content is the
    anchor, one level deeper). ``what`` names the mutation and ``where`` the method in the error."""
    if how == "replace":
        n = src.count(anchor)
        if n != 1:
            raise error(f"{what}: {anchor!r} occurs {n} times in {where}, not once")
        return src.replace(anchor, text)
    lines = src.split("\n")
    at = [i for i, line in enumerate(lines) if line.strip() == anchor]
    if len(at) != 1:
        raise error(f"{what}: the line {anchor!r} occurs {len(at)} times in {where}, not once")
    (i,) = at
    indent = " " * (len(lines[i]) - len(lines[i].lstrip()) + 4)
    return "\n".join([*lines[: i + 1], *(indent + t for t in text.split("\n")), *lines[i + 1 :]])


def mutant_class(cls: type, method: str, how: str, anchor: str, text: str, *, what: str, error=MutationAnchorError):
    """A subclass of ``cls`` whose ``method`` is its source with one :func:`edit_source` edit,
    compiled in the namespace of ``cls``'s module."""
    where = f"{cls.__name__}.{method}"
    src = edit_source(textwrap.dedent(inspect.getsource(getattr(cls, method))), how, anchor, text,
                      what=what, where=where, error=error)  # fmt: skip
    scope = dict(vars(sys.modules[cls.__module__]))
    exec(compile(src, f"<{where}, {what}>", "exec"), scope)  # noqa: S102
    return type(f"{cls.__name__}_mutant", (cls,), {method: scope[method]})


# -- 1. against a naive reference ----------------------------------------------------------------


def complement_coder_spec(spec: FixedSpec, *, mutation: str | None = None) -> Harness:
    """``ComplementCoder`` against ``I = [x, 1 - x]``: in codes, ``I_{M+k} = Q - x_k`` (all x)."""
    _check_mutation(mutation, ("off_by_one",), "complement_coder_spec")
    M, Q = spec.m, spec.q_max

    def build(m, h):
        m.submodules.dut = dut = (_CoderOffByOne if mutation else ComplementCoder)(spec=spec)
        m.d.comb += dut.x.eq(h.x)
        ok = []
        for k in range(M):
            # 1 - x in codes: the integer Q - x, in an unbounded (wide) expression.
            ok += [dut.i[k] == h.x[k], dut.i[M + k] == Q - h.x[k]]
        m.d.comb += Assert(_all(ok), "complement_coder")

    return Harness({"x": data.ArrayLayout(unsigned(spec.n), M)}, build)


def _all(terms):
    out = terms[0]
    for t in terms[1:]:
        out = out & t
    return out


def min_sum_spec(spec: FixedSpec, *, mutation: str | None = None) -> Harness:
    """``MinSum`` against ``|I ^ w| = sum_k min(I_k, w_k)``: a running sum of minima (all I, w)."""
    _check_mutation(mutation, ("flipped_compare",), "min_sum_spec")
    M2 = 2 * spec.m
    row = data.ArrayLayout(unsigned(spec.n), M2)

    def build(m, h):
        m.submodules.dut = dut = (_MinSumFlipped if mutation else MinSum)(spec=spec)
        m.d.comb += [dut.i.eq(h.i), dut.w.eq(h.w)]
        total = 0
        for k in range(M2):
            a, b = h.i[k], h.w[k]
            total = total + Mux(a <= b, a, b)  # min(a, b), written the other way round from the DUT
        m.d.comb += Assert(dut.s == total, "min_sum")

    return Harness({"i": row, "w": row}, build)


CHOICE_FORMS = ("direct", "expanded")


def choice_spec(spec: FixedSpec, *, form: str = "expanded", mutation: str | None = None) -> Harness:
    """``CrossProducts`` then ``ChoiceCompare`` against the paper's choice ``T = S / (alpha + W)``.

    For every ``S_a, W_a, S_b, W_b`` in ``[0, sum_max]`` (the values a match and a size can
    take): a beats b iff ``T_a > T_b`` for a small ``alpha > 0``, and ``tie`` iff ``T_a = T_b``.
    With ``alpha = 1 / K``, ``T_a > T_b`` is ``S_a (1 + K W_b) > S_b (1 + K W_a)``; any
    ``K > sum_max`` gives the order of every smaller ``alpha`` (a difference of cross products
    is at least 1 and outweighs ``|S_a - S_b| / K < 1``).

    ``form="direct"``: that inequality as written, ``K = sum_max + 1``; the solver then proves
    two multipliers equal to the design's and is practical only at small widths (n = 2, M = 2:
    seconds; n = 4, M = 2: over 300 s). ``form="expanded"``: ``S_a + 2^sw (S_a W_b) >
    S_b + 2^sw (S_b W_a)``, ``K = 2^sw`` (``sw`` = ``sum_width``), with the products in
    ``product_width`` bits, which hold ``sum_max^2``; yosys merges them with the design's own
    multipliers, so the proof checks everything but the multipliers (yosys's ``$mul``, trusted).
    """
    _check_mutation(mutation, ("tie_wins",), "choice_spec")
    if form not in CHOICE_FORMS:
        raise ValueError(f"choice_spec form must be one of {CHOICE_FORMS}, not {form!r}")
    sw, smax, pw = unsigned(spec.sum_width), spec.sum_max, spec.product_width

    def build(m, h):
        m.submodules.cross = cross = CrossProducts(spec=spec)
        m.submodules.dut = dut = (_ChoiceTieWins if mutation else ChoiceCompare)(spec=spec)
        m.d.comb += [cross.s_a.eq(h.s_a), cross.w_a.eq(h.w_a), cross.s_b.eq(h.s_b), cross.w_b.eq(h.w_b)]
        m.d.comb += [dut.x_a.eq(cross.x_a), dut.x_b.eq(cross.x_b), dut.s_a.eq(h.s_a), dut.s_b.eq(h.s_b)]
        m.d.comb += Assume((h.s_a <= smax) & (h.w_a <= smax) & (h.s_b <= smax) & (h.w_b <= smax))
        if form == "direct":
            K = smax + 1
            t_a, t_b = h.s_a * (1 + K * h.w_b), h.s_b * (1 + K * h.w_a)
        else:
            x_a, x_b = Signal(pw, name="ref_x_a"), Signal(pw, name="ref_x_b")
            m.d.comb += [x_a.eq(h.s_a * h.w_b), x_b.eq(h.s_b * h.w_a)]
            t_a, t_b = h.s_a + (x_a << spec.sum_width), h.s_b + (x_b << spec.sum_width)
        m.d.comb += Assert((dut.a_beats_b == (t_a > t_b)) & (dut.tie == (t_a == t_b)), "choice")

    return Harness({"s_a": sw, "w_a": sw, "s_b": sw, "w_b": sw}, build)


def vigilance_spec(spec: FixedSpec, *, rho: float, mutation: str | None = None) -> Harness:
    """``VigilanceTest(theta = spec.vigilance_threshold(rho))`` against ``|I ^ w| / |I| >= rho``.

    ``|I| = M Q``, ``rho = p / q`` (the decimal written): ``q S >= p M Q``, for every ``S``.
    """
    _check_mutation(mutation, ("off_by_one",), "vigilance_spec")
    theta = spec.vigilance_threshold(rho) + (1 if mutation else 0)
    fr: Fraction = exact_fraction(rho)

    def build(m, h):
        m.submodules.dut = dut = VigilanceTest(spec=spec, theta=min(theta, spec.sum_max))
        m.d.comb += dut.s.eq(h.s)
        m.d.comb += Assert(dut.resonant == (h.s * fr.denominator >= fr.numerator * spec.norm_I), "vigilance")

    return Harness({"s": unsigned(spec.sum_width)}, build)


# -- 2. equivalence across P -----------------------------------------------------------------------


def random_net(spec: FixedSpec, *, n_categories: int, n_classes: int, seed: int, rho: float = 0.5) -> IntSFAM:
    """A classifier's weights as fast learning leaves them (``w_k + w_{M+k} <= Q``), drawn at random.

    The last category repeats the first one's weights under another label, so that full ties of
    the choice occur (a tie-break bug is then visible for the inputs that category wins).
    """
    rng = np.random.default_rng(seed)
    Q, M = spec.q_max, spec.m
    lo, hi = rng.integers(0, Q + 1, size=(2, n_categories, M))
    u, v = np.minimum(lo, hi), np.maximum(lo, hi)
    net = IntSFAM(spec=spec, rho=rho)
    net.weights_ = np.concatenate([u, Q - v], axis=1).astype(np.int64)
    net.labels_ = rng.integers(1, n_classes + 1, size=n_categories).astype(np.int64)
    if n_categories > 1:
        net.weights_[-1] = net.weights_[0]
        net.labels_[-1] = net.labels_[0] % n_classes + 1
    return net


def p_equivalence_spec(
    spec: FixedSpec, net: IntSFAM, *, n_classes: int, parallel: int, tag_width: int = 1, mutation: str | None = None
) -> Harness:
    """The classifier at ``P = 1`` and at ``P = parallel`` on one input stream, in lockstep.

    Both take each input in the same cycle (a fork: valid to each only when the other is ready),
    neither sees back-pressure, so each has its fixed latency; the faster one's output is delayed
    by the difference. Asserts: ``eq_valid`` (the valids agree in every cycle), and ``eq_label``,
    ``eq_category``, ``eq_unfamiliar``, ``eq_tag`` (the results agree whenever valid).
    ``mutation="tie_wins"``: the ``P = parallel`` classifier breaks full ties to the later category.
    """
    _check_mutation(mutation, ("tie_wins",), "p_equivalence_spec")
    kw = dict(spec=spec, net=net, n_classes=n_classes, tag_width=tag_width)
    a = FAMNNClassifier(parallel=1, **kw)
    b = FAMNNClassifier(parallel=parallel, **kw)
    if mutation:
        b = _mutated(b, [(hw_sfam, "ChoiceCompare", _ChoiceTieWins)])
    tw = max(1, tag_width)

    def build(m, h):
        m.submodules.a, m.submodules.b = a, b
        m.d.comb += [
            a.i.payload.x.eq(h.x),
            b.i.payload.x.eq(h.x),
            a.i.payload.tag.eq(h.tag),
            b.i.payload.tag.eq(h.tag),
            a.i.valid.eq(h.i_valid & b.i.ready),
            b.i.valid.eq(h.i_valid & a.i.ready),
            a.o.ready.eq(1),
            b.o.ready.eq(1),
        ]
        slow, fast = (a, b) if a.latency >= b.latency else (b, a)
        v, p = fast.o.valid, fast.o.payload
        for k in range(slow.latency - fast.latency):
            v_, p_ = Signal(name=f"dly{k}_valid"), Signal.like(fast.o.payload, name=f"dly{k}_payload")
            m.d.sync += [v_.eq(v), p_.eq(p)]
            v, p = v_, p_
        m.d.comb += Assert(slow.o.valid == v, "eq_valid")
        with m.If(slow.o.valid):
            for f in RESULT_FIELDS:
                m.d.comb += Assert(getattr(slow.o.payload, f) == getattr(p, f), f"eq_{f}")

    h = Harness({"i_valid": 1, "x": data.ArrayLayout(unsigned(spec.n), spec.m), "tag": unsigned(tw)}, build)
    h.latency = max(a.latency, b.latency)
    return h


# -- 3. stream contracts ---------------------------------------------------------------------------

STREAM_PROPERTIES = ("valid_held", "payload_stable", "no_accept_in_reset", "no_duplicate")
STREAM_MUTATIONS = {
    # mutation: (the output register that replaces the design's last one, the property it breaks)
    "dropped_stall": (_OutputRegisterNoStall, "payload_stable"),
    "valid_drop": (_OutputRegisterValidDrop, "valid_held"),
    "repeat": (_OutputRegisterRepeat, "no_duplicate"),
}
STREAM_MUTATION_TARGETS = tuple(sorted({prop for _, prop in STREAM_MUTATIONS.values()}))


class _ResetGated(wiring.Component):
    """``dut`` with its input ready forced low during reset (the fix issue 14 asks for)."""

    def __init__(self, dut):
        self.dut = dut
        super().__init__(dut.signature)

    def elaborate(self, platform):
        m = Module()
        m.submodules.dut = dut = self.dut
        wiring.connect(m, dut.o, wiring.flipped(self.o))
        m.d.comb += [
            dut.i.payload.eq(self.i.payload),
            dut.i.valid.eq(self.i.valid & ~ResetSignal()),
            self.i.ready.eq(dut.i.ready & ~ResetSignal()),
        ]
        return m


# famnn_axi's own mutations, each one edit of FamnnAxi.elaborate: (how, anchor, text, the
# property it breaks). Without the reset gate a beat is taken while aresetn is low; gated by the
# port alone, a stale result rises and falls after a one-cycle aresetn pulse.
_LIVE = "live = self.aresetn & ~rst_q & ~core_rst_q"
AXI_MUTATIONS = {
    "ungated_reset": ("replace", _LIVE, "live = Const(1, 1)", "no_accept_in_reset"),
    "port_gate_only": ("replace", _LIVE, "live = self.aresetn", "valid_held"),
}


class AxiStreamView(wiring.Component):
    """famnn_axi's AXI4-Stream ports seen as the streams ``i`` (``s_axis``) and ``o``
    (``m_axis``), each payload ``{tdata, tlast}``, for :func:`stream_contract_spec`.

    The harness's reset is the core's bus reset: ``aresetn = ~rst``, ``aclk`` its clock. The
    AXI4-Lite port is held idle (no valid on any channel): a soft reset through it discards what
    is in flight by design, so the stream contracts are stated for a bus that does not reset the
    core. ``axi`` is the :class:`~famnn.hw.axi.FamnnAxi` inside, ``nav`` its famnn_nav (the
    stream mutations of :func:`stream_contract_spec` replace famnn_nav's output register);
    ``mutation`` (one of :data:`AXI_MUTATIONS`) builds famnn_axi from one edit of its source;
    ``capacity`` is famnn_axi's (default: its own).
    """

    def __init__(self, *, fixed, parallel="all", seed: int = 0xACE1, mutation: str | None = None, capacity=None):
        _check_mutation(mutation, AXI_MUTATIONS, "AxiStreamView")
        rm = hw_regmap.load(parameters=regmap_parameters(seed))
        cls = FamnnAxi
        if mutation is not None:
            how, anchor, text, _ = AXI_MUTATIONS[mutation]
            cls = mutant_class(FamnnAxi, "elaborate", how, anchor, text, what=f"famnn_axi mutation {mutation!r}")
        self.mutation = mutation
        self.axi = cls(fixed=fixed, regmap=rm, parallel=parallel, seed=seed, capacity=capacity)
        self.nav = self.axi.nav
        self.latency, self.interval = self.axi.latency, self.axi.interval
        beat = lambda port: data.StructLayout({"tdata": len(port), "tlast": 1})  # noqa: E731
        i, o = beat(self.axi.s_axis_tdata), beat(self.axi.m_axis_tdata)
        super().__init__({"i": In(stream.Signature(i)), "o": Out(stream.Signature(o))})

    def elaborate(self, platform):
        m = Module()
        m.submodules.axi = a = self.axi
        m.d.comb += [a.s_axi_awvalid.eq(0), a.s_axi_wvalid.eq(0), a.s_axi_arvalid.eq(0)]
        m.d.comb += [
            a.aclk.eq(ClockSignal()),
            a.aresetn.eq(~ResetSignal()),
            a.s_axis_tdata.eq(self.i.payload.tdata),
            a.s_axis_tlast.eq(self.i.payload.tlast),
            a.s_axis_tvalid.eq(self.i.valid),
            self.i.ready.eq(a.s_axis_tready),
            self.o.payload.tdata.eq(a.m_axis_tdata),
            self.o.payload.tlast.eq(a.m_axis_tlast),
            self.o.valid.eq(a.m_axis_tvalid),
            a.m_axis_tready.eq(self.o.ready),
        ]
        return m


def stream_contract_spec(make_dut, *, count_width: int = 8, mutation: str | None = None, reset_gated=False):
    """The stream contracts on ``make_dut()``, a design with a stream ``i`` in and ``o`` out.

    ``mutation`` (one of :data:`STREAM_MUTATIONS`) replaces the design's last output register
    (the one of :mod:`famnn.hw.top` for famnn_nav, of :mod:`famnn.hw.sfam` for a classifier)
    while it elaborates. ``reset_gated`` wraps it in :class:`_ResetGated`.
    ``no_duplicate`` counts transfers modulo ``2 ** count_width`` since the last reset, so it is
    exact for the first ``2 ** count_width - 1`` inputs of a BMC run.
    """
    _check_mutation(mutation, STREAM_MUTATIONS, "stream_contract_spec")
    if mutation is None:
        dut = make_dut()
    else:
        reg = STREAM_MUTATIONS[mutation][0]
        dut = make_dut()
        # Only the top's own output register: famnn_nav's is famnn.hw.top's, a classifier's
        # famnn.hw.sfam's (the classifiers inside famnn_nav elaborate later, unpatched).
        if isinstance(dut, AxiStreamView):
            _mutated(dut.nav, [(hw_top, "OutputRegister", reg)])
        else:
            dut = _mutated(dut, [(hw_top if isinstance(dut, hw_top.FamnnNav) else hw_sfam, "OutputRegister", reg)])
    if reset_gated:
        dut = _ResetGated(dut)
    width = len(dut.i.payload.as_value())

    def build(m, h):
        m.submodules.dut = dut
        m.d.comb += [dut.i.valid.eq(h.i_valid), dut.i.payload.eq(h.i_payload), dut.o.ready.eq(h.o_ready)]
        rst = ResetSignal()
        # One cycle of history, in the same domain: cleared by a reset, so after one the checks
        # of a held output are vacuous for a cycle.
        was_stalled = Signal(name="was_stalled")
        was_payload = Signal.like(dut.o.payload, name="was_payload")
        m.d.sync += [was_stalled.eq(dut.o.valid & ~dut.o.ready), was_payload.eq(dut.o.payload)]
        with m.If(was_stalled & ~rst):  # a reset may withdraw a result (AXI4-Stream 2.8.2)
            m.d.comb += Assert(dut.o.valid, "valid_held")
            m.d.comb += Assert(dut.o.payload.as_value() == was_payload.as_value(), "payload_stable")
        with m.If(rst):
            m.d.comb += Assert(~(dut.i.valid & dut.i.ready), "no_accept_in_reset")
        accepted = Signal(count_width, name="accepted")
        delivered = Signal(count_width, name="delivered")
        took, gave = dut.i.valid & dut.i.ready, dut.o.valid & dut.o.ready
        m.d.sync += [accepted.eq(accepted + took), delivered.eq(delivered + gave)]
        with m.If(~rst):
            m.d.comb += Assert((delivered + gave) <= (accepted + took), "no_duplicate")

    return Harness({"i_valid": 1, "i_payload": unsigned(width), "o_ready": 1}, build)


# -- 4. the skid buffer of famnn_nav's input (issue 14) --------------------------------------------


class _SkidNoSkid(hw_pipeline.SkidBuffer):
    """A "slice" without its skid register: ready always (but in reset), the output overwritten
    by a new input while it is stalled."""

    def elaborate(self, platform):
        m = Module()
        m.d.comb += self.i.ready.eq(~ResetSignal())
        with m.If(self.o.valid & self.o.ready):
            m.d.sync += self.o.valid.eq(0)
        with m.If(self.i.valid & self.i.ready):
            m.d.sync += [self.o.valid.eq(1), self.o.payload.eq(self.i.payload)]
        return m


class _SkidReadyInReset(hw_pipeline.SkidBuffer):
    """The skid buffer with ``i.ready`` not gated by reset (the bug issue 14 reports)."""

    def elaborate(self, platform):
        m = super().elaborate(platform)
        ready = Signal(name="ungated_ready")
        m.d.sync += ready.eq(1)
        m.d.comb += self.i.ready.eq(ready)
        return m


class _SkidLosesSkid(hw_pipeline.SkidBuffer):
    """The skid buffer that, when the output frees, loads the newest input, not the one in the skid
    register (an item lost, another out of order)."""

    def elaborate(self, platform):
        m = Module()
        ready = Signal(name="ready_q")
        skid = Signal.like(self.i.payload, name="skid_data")
        skid_valid = Signal(name="skid_valid")
        m.d.comb += self.i.ready.eq(ready & ~ResetSignal())
        take = self.i.valid & self.i.ready
        space = ~self.o.valid | self.o.ready
        with m.If(space):
            m.d.sync += [self.o.valid.eq(take | skid_valid), skid_valid.eq(0)]
            with m.If(take):
                m.d.sync += self.o.payload.eq(self.i.payload)
            with m.Elif(skid_valid):
                m.d.sync += self.o.payload.eq(skid)
        with m.Elif(take):
            m.d.sync += [skid.eq(self.i.payload), skid_valid.eq(1)]
        m.d.sync += ready.eq(1)
        return m


SKID_PROPERTIES = (*STREAM_PROPERTIES, "in_order")
SKID_MUTATIONS = {
    # mutation: (the skid buffer that replaces SkidBuffer, the property it breaks)
    "no_skid": (_SkidNoSkid, "payload_stable"),
    "ready_in_reset": (_SkidReadyInReset, "no_accept_in_reset"),
    "loses_skid": (_SkidLosesSkid, "in_order"),
}


def skid_buffer_spec(*, width: int = 3, count_width: int = 5, mutation: str | None = None) -> Harness:
    """famnn_nav's input register slice (:class:`~famnn.hw.pipeline.SkidBuffer`) on free streams.

    The four stream contracts of :func:`stream_contract_spec`, and ``in_order``: the ``k``-th item
    delivered is the ``k``-th item accepted, for a ``k`` the solver picks (an ``AnyConst``), so
    no item is lost, duplicated, reordered or changed, up to ``2 ** count_width - 1`` items.
    ``mutation`` (one of :data:`SKID_MUTATIONS`) builds the known bug in its place.
    """
    _check_mutation(mutation, SKID_MUTATIONS, "skid_buffer_spec")
    cls = hw_pipeline.SkidBuffer if mutation is None else SKID_MUTATIONS[mutation][0]
    dut = cls(layout=data.StructLayout({"x": unsigned(width)}))
    streams = stream_contract_spec(lambda: dut, count_width=count_width)
    streams._MustUse__silence = True  # only its asserts are used, in the harness below
    inner = streams._build

    def build(m, h):
        inner(m, h)
        pick = Signal(count_width, name="pick")
        m.d.comb += pick.eq(AnyConst(count_width))
        accepted, delivered = Signal(count_width, name="n_in"), Signal(count_width, name="n_out")
        took, gave = dut.i.valid & dut.i.ready, dut.o.valid & dut.o.ready
        m.d.sync += [accepted.eq(accepted + took), delivered.eq(delivered + gave)]
        seen, item = Signal(name="pick_seen"), Signal(width, name="pick_item")
        with m.If(took & (accepted == pick) & ~seen):
            m.d.sync += [seen.eq(1), item.eq(dut.i.payload.x)]
        with m.If(gave & (delivered == pick) & ~ResetSignal()):
            # The slice has a latency of 1: the item was taken in an earlier cycle.
            m.d.comb += Assert(seen & (dut.o.payload.x == item), "in_order")

    return Harness({"i_valid": 1, "i_payload": unsigned(width), "o_ready": 1}, build)
