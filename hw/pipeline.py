"""The pipeline vocabulary of famnn's hardware: lanes, stages, one reduce tree, one output register.

Every pipelined component of ``famnn.hw`` (the SFAM classifier, NN3, the top, the
back-propagation baselines) is written in these words:

* a **lane** is one candidate of a choice (a category, a neuron, an action): a view of a
  :class:`amaranth.lib.data.StructLayout`, for example the classifier's ``{S, W, j, ok}``.
  Where a lane layout has a 1-bit field ``ok``, it says whether the lane holds a candidate
  at all (the padding lanes of a last block do not; a vigilance test can take a category out);
* a **stage** is the registers between two steps of a pipeline: a view of a ``StructLayout``
  over one register (:func:`signals`), loaded in every cycle the pipeline advances
  (:class:`Pipeline`);
* :func:`reduce_tree` chooses the best lane by a balanced tree of pairwise choices, ties to
  the earlier lane; the classifier's comparator tree, NN3's argmax and the baselines' argmax
  are three uses of it;
* :class:`BlockIssue` is the issue stage of a design that works on each input in blocks;
* :class:`OutputRegister` is the last register of every pipeline: valid/ready, it holds its
  result under back-pressure and stalls the pipeline behind it;
* :class:`SkidBuffer` is a register slice: a stream in, the same stream out, with every output
  (``o.valid``, ``o.payload`` and ``i.ready``) from a register, so that no path crosses it
  combinationally (the input port of famnn_nav);
* :class:`Join` joins two result streams into one;
* :func:`parallel_lanes` reads a ``parallel`` argument (an integer or ``"all"``).
"""

from __future__ import annotations

import numbers
from types import SimpleNamespace

from amaranth import Cat, Module, Mux, ResetSignal, Shape, Signal, Value
from amaranth.lib import data, stream, wiring
from amaranth.lib.wiring import In, Out


def index_width(n: int) -> int:
    """Bits of an index into ``n`` items (at least 1)."""
    return max(1, (n - 1).bit_length())


def parallel_lanes(parallel, count: int, *, owner: str) -> int:
    """The lanes that ``parallel`` asks for over ``count`` items (categories, neurons).

    ``"all"`` gives ``count``; a positive integer ``P`` gives ``min(P, count)``. This is the one
    reading of a ``parallel`` argument in famnn (:class:`famnn.hw.top.FamnnNav`,
    :class:`famnn.hw.mlp.MLPClassifier`, and the studies that size a design). ``owner`` names the
    caller in the error message.
    """
    message = f"{owner} parallel must be a positive integer or 'all', not {parallel!r}"
    if isinstance(parallel, str):
        if parallel != "all":
            raise ValueError(message)
        return count
    if isinstance(parallel, bool) or not isinstance(parallel, numbers.Integral):
        raise TypeError(message)
    if parallel < 1:
        raise ValueError(message)
    return min(int(parallel), count)


def adder_tree(terms):
    """Expression: the sum of ``terms`` as a balanced tree of adders, ``ceil(log2 len(terms))`` deep."""
    terms = list(terms)
    while len(terms) > 1:
        terms = [terms[j] + terms[j + 1] if j + 1 < len(terms) else terms[j] for j in range(0, len(terms), 2)]
    return terms[0]


def load(target, value) -> list:
    """Statements that assign ``value`` to the view ``target``, field by field.

    ``value`` is a value (or view) of the target's shape, a dict of field values for a
    ``StructLayout`` (every field, no other), or a list of element values for an
    ``ArrayLayout``. Each leaf is assigned with ``eq``, so it is truncated or extended to its
    field exactly as an assignment to a signal of that shape would be.
    """
    if isinstance(value, dict):
        names = [name for name, _ in target.shape()]
        if sorted(names) != sorted(value):
            raise ValueError(f"a value of {target.shape()!r} needs the fields {names}, not {sorted(value)}")
        return [s for name, v in value.items() for s in load(target[name], v)]
    if isinstance(value, (list, tuple)):
        length = target.shape().length
        if len(value) != length:
            raise ValueError(f"a value of {target.shape()!r} needs {length} elements, not {len(value)}")
        return [s for k, v in enumerate(value) for s in load(target[k], v)]
    return [target.eq(value)]


def pack(layout: data.StructLayout, **fields) -> data.View:
    """A view of ``layout`` over the concatenation of ``fields``, each exactly its field's width.

    For lanes that are computed, not registered: a reduce tree's first level over constants,
    a combinational tree's winners.
    """
    parts = []
    for name, field in sorted(layout, key=lambda f: f[1].offset):
        v = Value.cast(fields[name])
        if len(v) != field.width:
            raise ValueError(f"field {name} of {layout!r} is {field.width} bits wide, not {len(v)}")
        parts.append(v)
    if set(fields) != {name for name, _ in layout}:
        raise ValueError(f"fields {sorted(fields)} do not match {layout!r}")
    return data.View(layout, Cat(*parts))


def signals(layout, *, name: str):
    """One register of ``layout``: a ``Signal`` of it (a view when ``layout`` is a layout), named ``name``.

    A stage is one signal whose fields are read as views (``sum.lanes[k].S``), not a view over a
    concatenation of one signal per field: Amaranth's simulator evaluates a field of such a
    concatenation by evaluating the whole of it, which made the NN2 testbench at P = all 40 times
    slower and 10 GB large. Yosys splits the register per bit either way.
    """
    return Signal(layout, name=name)


def _leaves(layout, path: str, offset: int = 0) -> list:
    """``(name, offset, width)`` of every leaf field of ``layout``, in bit order."""
    if isinstance(layout, data.StructLayout):
        fields = sorted(layout, key=lambda f: f[1].offset)
        return [leaf for n, f in fields for leaf in _leaves(f.shape, f"{path}__{n}", offset + f.offset)]
    if isinstance(layout, data.ArrayLayout):
        step = Shape.cast(layout.elem_shape).width
        elem = layout.elem_shape
        return [leaf for k in range(layout.length) for leaf in _leaves(elem, f"{path}__{k}", offset + k * step)]
    width = Shape.cast(layout).width
    return [(path, offset, width)] if width else []


class Pipeline:
    """The stages of a pipeline that advances as one.

    Parameters
    ----------
    m : Module
    en : Value or None
        The pipeline advances in every cycle ``en`` is high: every stage register loads. With
        None the stages are wires (a combinational pipeline, latency 0).
    ctl : View or None
        The control that travels with every stage (valid, last block, tag...): each stage has it
        as its first field ``ctl``, and :attr:`ctl` is the latest stage's.

    A stage is a view of a ``StructLayout`` (:meth:`stage`, :meth:`register`) over one register
    (:func:`signals`), so a stage reads like a datasheet row: ``sum.lanes[k].S``.

    Only a stage's control is reset: its fields named in :data:`RESET_FIELDS` (``ctl``, and
    ``valid`` for a pipeline that carries its valid bit as a field); the data fields are
    reset-less, since a stage whose valid bit is low holds nothing. So the reset reaches control
    alone (issue 14), and a data register that holds a constant (a lane's index bits) is a plain
    flop, not one whose set/reset needs the reset and the enable combined (P = 4's critical path
    on ECP5 at stop 25: the stall through a LUT into such flops' LSR; docs/hardware.md).
    """

    RESET_FIELDS = ("ctl", "valid")

    def __init__(self, m: Module, *, en=None, ctl: data.View | None = None):
        self.m, self.en, self.ctl = m, en, ctl
        self.nexts = {}  # stage name -> the value it loads (a view of its layout)

    def next(self, name: str) -> data.View:
        """The value that stage ``name`` loads when the pipeline advances (its register's input),
        for a component whose own input registers stand beside the stage (:class:`famnn.hw.dsp.Multiplier`)."""
        return self.nexts[name]

    def register(self, name: str, layout, value) -> data.View:
        """One stage register of ``layout``, loaded from ``value`` (see :func:`load`).

        The register is one flip-flop group per leaf field (``name__field__index``), so that the
        synthesis tools see, merge or drop each field on its own (a product register next to its
        multiplier is absorbed into the DSP48E1); it is read through one signal of ``layout``
        (:func:`signals`) that concatenates them, so that the simulator reads a field as a slice of
        one signal, not of a concatenation it would evaluate whole.
        """
        reg = signals(layout, name=name)
        if self.en is None:
            self.m.d.comb += load(reg, value)
            return reg
        if not isinstance(layout, data.Layout):
            with self.m.If(self.en):
                self.m.d.sync += load(reg, value)
            return reg
        nxt = signals(layout, name=f"{name}_next")
        self.m.d.comb += load(nxt, value)
        self.nexts[name] = nxt
        flops = []
        control = [f"{name}__{f}" for f in self.RESET_FIELDS]
        for path, offset, width in _leaves(layout, name):
            reset = any(path == c or path.startswith(c + "__") for c in control)
            q = Signal(width, name=path, reset_less=not reset)
            with self.m.If(self.en):
                self.m.d.sync += q.eq(nxt.as_value()[offset : offset + width])
            flops.append(q)
        self.m.d.comb += reg.as_value().eq(Cat(*flops))
        return reg

    def stage(self, name: str, **fields) -> data.View:
        """A stage of ``{ctl, **fields}``; each field is given as ``(shape, value)``."""
        members, values = {}, {}
        if self.ctl is not None:
            members["ctl"], values["ctl"] = self.ctl.shape(), self.ctl
        for key, (shape, value) in fields.items():
            members[key], values[key] = shape, value
        reg = self.register(name, data.StructLayout(members), values)
        if self.ctl is not None:
            self.ctl = reg.ctl
        return reg


def select(take, a: data.View, b: data.View) -> data.View:
    """Lane ``b`` where ``take`` is high, else lane ``a``, field by field.

    A lane layout's ``ok`` field is not selected but merged, ``a.ok | b.ok``: the pair holds a
    candidate if either lane does.
    """
    layout = a.shape()
    return pack(layout, **{n: (a.ok | b.ok) if n == "ok" else Mux(take, b[n], a[n]) for n, _ in layout})


def reduce_tree(
    lanes,
    *,
    better,
    prepare=None,
    pipe: Pipeline | None = None,
    trailing_mask: bool = False,
    name: str = "tree",
    prepared=None,
    lanes_next=None,
    decide: bool = False,
    hold: bool = False,
) -> data.View:
    """The best of ``lanes`` by a balanced tree of pairwise choices, ties to the earlier lane.

    Parameters
    ----------
    lanes : list of View
        Views of one ``StructLayout``, earliest (lowest index) first.
    better : callable(pair) -> Value
        1 when ``pair.b``, the later lane, replaces ``pair.a``. It must be 0 on a tie, so that a
        tie goes to the earlier lane and the tree's winner is the first best lane.
    prepare : callable(a, b) -> dict of name -> (shape, value), optional
        Values that the choice needs, computed from the two lanes in a stage of their own (the
        classifier's cross products); ``better`` reads them as ``pair.<name>``.
    pipe : Pipeline, optional
        Holds every level: a prepare stage (with ``prepare``) and a choice stage, registers when
        the pipeline has an enable, named wires when it has none. Without it the tree is one
        expression, which is fine for a few lanes (the simulator evaluates a deep one slowly).
    prepared : callable(a_next, b_next) -> dict of name -> value, optional
        Instead of ``prepare``: values that a component registers itself, at the prep stage's
        time, from the two lanes' *next* values (the inputs of the registers that hold them):
        a :class:`~famnn.hw.dsp.Multiplier`, whose input registers stand beside that stage and
        whose product register beside the prep stage. It needs ``pipe`` with an enable and
        ``lanes_next``; each later level's next values are the previous level's winners.
    lanes_next : list of View, optional
        With ``prepared``: the values that ``lanes``' registers load (``pipe.next(stage)``).
    trailing_mask : bool
        A promise that only trailing lanes can have ``ok`` low (the padding of a last block):
        then the earlier lane of a pair always holds a candidate when the later one does, and
        its ``ok`` need not be tested.
    decide : bool
        With ``pipe`` (with an enable): a register between each level's choice and its select,
        ``{name}{level}_cmp``, that holds the pair and the choice bit, so that a compare and the
        select it drives are in two cycles (the classifier's tree, where the compare of two
        DSP products then the select into the next level's multipliers was ECP5's critical path
        at P = 4, issue 14). One more stage per level.
    hold : bool
        With ``prepare`` or ``prepared`` (and ``pipe`` with an enable): a register after each
        level's prep stage, ``{name}{level}_hold``, that holds the pairs and the prepared values
        again, in the fabric, so that the compare reads fabric registers, not a DSP's product
        register (the routing out of an ECP5 MULT18X18D into the compare was the critical path
        at P = 2 and 4, issue 14). One more stage per level.
    name : str
        Prefix of the stage names.

    Returns
    -------
    View
        The winning lane.

    Notes
    -----
    ``L = ceil(log2 len(lanes))`` levels; pipelined, a level costs one stage, or two with
    ``prepare`` (or ``prepared``), and one more with ``decide``, so the tree's latency is ``L``,
    ``2 L`` or ``3 L`` stages (``4 L`` with ``hold`` too). An odd lane out of a level
    passes to the next unchanged.

    Masking: where the lane layout has a 1-bit field ``ok``, a lane whose ``ok`` is low never
    wins over one whose ``ok`` is high (``take = b.ok & (~a.ok | better(pair))``, or
    ``b.ok & better(pair)`` with ``trailing_mask``), and the winner's ``ok`` is ``a.ok | b.ok``:
    low only when no lane holds a candidate. So the padding lanes of a last block drop out, and
    so can, anywhere, the categories that a vigilance test rejects.
    """
    lanes = list(lanes)
    layout = lanes[0].shape()
    masked = "ok" in layout.members
    if prepared is not None:
        if prepare is not None:
            raise ValueError("reduce_tree takes prepare or prepared, not both")
        if pipe is None or pipe.en is None or lanes_next is None or len(lanes_next) != len(lanes):
            raise ValueError("reduce_tree prepared needs a pipe with an enable and one lanes_next per lane")
        lanes_next = list(lanes_next)
    if decide and (pipe is None or pipe.en is None):
        raise ValueError("reduce_tree decide needs a pipe with an enable")
    if hold and (pipe is None or pipe.en is None or (prepare is None and prepared is None)):
        raise ValueError("reduce_tree hold needs prepare or prepared and a pipe with an enable")
    level = 0
    while len(lanes) > 1:
        halves = [(lanes[k], lanes[k + 1]) for k in range(0, len(lanes) - 1, 2)]
        odd = lanes[-1:] if len(lanes) % 2 else []
        extra = [prepare(a, b) for a, b in halves] if prepare is not None else [{} for _ in halves]
        if prepared is not None:
            ready = [prepared(lanes_next[k], lanes_next[k + 1]) for k in range(0, len(lanes) - 1, 2)]
            pair_layout = data.StructLayout({"a": layout, "b": layout})
            fields = {"pairs": (data.ArrayLayout(pair_layout, len(halves)), [{"a": a, "b": b} for a, b in halves])}
            if odd:
                fields["odd"] = (layout, odd[0])
            st = pipe.stage(f"{name}{level}_prep", **fields)
            pairs = [SimpleNamespace(a=st.pairs[k].a, b=st.pairs[k].b, **ready[k]) for k in range(len(halves))]
            odd = [st.odd] if odd else []
        elif prepare is not None and pipe is not None:
            pair_layout = data.StructLayout({"a": layout, "b": layout, **{k: s for k, (s, _) in extra[0].items()}})
            values = [{"a": a, "b": b, **{k: v for k, (_, v) in e.items()}} for (a, b), e in zip(halves, extra)]
            fields = {"pairs": (data.ArrayLayout(pair_layout, len(halves)), values)}
            if odd:
                fields["odd"] = (layout, odd[0])
            st = pipe.stage(f"{name}{level}_prep", **fields)
            pairs = [st.pairs[k] for k in range(len(halves))]
            odd = [st.odd] if odd else []
        else:
            pairs = [SimpleNamespace(a=a, b=b, **{k: v for k, (_, v) in e.items()}) for (a, b), e in zip(halves, extra)]
        if hold:  # the pairs and the prepared values again, in fabric registers
            names = list(ready[0]) if prepared is not None else list(extra[0])
            shapes = {k: getattr(pairs[0], k).shape() for k in names}
            held = data.StructLayout({"a": layout, "b": layout, **shapes})
            values = [{"a": p.a, "b": p.b, **{k: getattr(p, k) for k in names}} for p in pairs]
            fields = {"pairs": (data.ArrayLayout(held, len(pairs)), values)}
            if odd:
                fields["odd"] = (layout, odd[0])
            st = pipe.stage(f"{name}{level}_hold", **fields)
            pairs = [st.pairs[k] for k in range(len(pairs))]
            odd = [st.odd] if odd else []
        takes = []
        for p in pairs:
            take = better(p)
            if masked:
                take = p.b.ok & (take if trailing_mask else ~p.a.ok | take)
            takes.append(take)
        if decide:  # the pairs and their choices in a register; the select in the next cycle
            pair_layout = data.StructLayout({"a": layout, "b": layout})
            fields = {
                "pairs": (data.ArrayLayout(pair_layout, len(pairs)), [{"a": p.a, "b": p.b} for p in pairs]),
                "take": (data.ArrayLayout(1, len(pairs)), takes),
            }
            if odd:
                fields["odd"] = (layout, odd[0])
            st = pipe.stage(f"{name}{level}_cmp", **fields)
            pairs = [SimpleNamespace(a=st.pairs[k].a, b=st.pairs[k].b) for k in range(len(pairs))]
            takes = [st.take[k] for k in range(len(pairs))]
            odd = [st.odd] if odd else []
        winners = [select(take, p.a, p.b) for take, p in zip(takes, pairs)]
        winners += odd
        lanes_next = winners
        if pipe is not None:
            st = pipe.stage(f"{name}{level}", lanes=(data.ArrayLayout(layout, len(winners)), winners))
            winners = [st.lanes[k] for k in range(len(winners))]
        lanes = winners
        level += 1
    return lanes[0]


def _check_blocks(blocks):
    if isinstance(blocks, bool) or not isinstance(blocks, int):
        raise TypeError(f"BlockIssue blocks must be a positive integer, not {blocks!r}")
    if blocks < 1:
        raise ValueError(f"BlockIssue blocks must be a positive integer, not {blocks!r}")


class BlockIssue(wiring.Component):
    """The issue stage of a design that works on each input in ``blocks`` blocks.

    Parameters
    ----------
    layout : Layout
        The input payload.
    blocks : int >= 1
        ``B``, the blocks of each input (``ceil(C / P)`` for ``C`` categories, ``P`` lanes).

    Ports
    -----
    i : In(stream.Signature(layout)) - the inputs
    en : In(1) - the pipeline behind advances: issue a block, and accept an input if one is due
    data : Out(layout) - the input whose blocks are being issued (a register; it loads in
        every cycle that ``i.ready`` is high, so it holds an input only while ``valid``)
    valid : Out(1) - a block of ``data`` is issued in this cycle (when ``en``)
    block : Out(range(max(B, 2))) - that block's index, 0 to B - 1

    Timing
    ------
    An input accepted in cycle ``t`` issues its blocks in the cycles ``t + 1 ... t + B`` that
    ``en`` is high, and the next input is accepted in the cycle of the last block:

    * latency 1 (:attr:`latency`), from the accepting cycle to the first block;
    * one input every ``B`` cycles at full rate (:attr:`interval`).
    """

    def __init__(self, *, layout, blocks: int):
        _check_blocks(blocks)
        self.blocks = blocks
        super().__init__(
            {
                "i": In(stream.Signature(layout)),
                "en": In(1),
                "data": Out(layout),
                "valid": Out(1),
                "block": Out(range(max(blocks, 2))),
            }
        )

    latency = 1

    @property
    def interval(self) -> int:
        return self.blocks

    def elaborate(self, platform):
        m = Module()
        held = signals(self.data.shape(), name="held")
        B = self.blocks
        # ``at_end`` is ``~valid | (block == B - 1)`` (no input, or its last block), kept in a
        # register computed from the next state, so that ``i.ready`` is ``en`` and one flop:
        # in famnn_nav, where ``en`` is 1, the fork's transfer is an AND of registers (the block
        # index's compare before it was ECP5's critical path at P = 8, issue 14).
        at_end = Signal(init=1, name="at_end")
        last = self.valid & at_end
        valid_n, block_n = Signal(name="valid_next"), Signal.like(self.block, name="block_next")
        m.d.comb += [
            self.i.ready.eq(self.en & at_end),
            self.data.eq(held),
            valid_n.eq(self.valid),
            block_n.eq(self.block),
        ]
        with m.If(self.en & self.valid):
            m.d.comb += block_n.eq(Mux(last, 0, self.block + 1))
            with m.If(last):
                m.d.comb += valid_n.eq(0)
        with m.If(self.i.valid & self.i.ready):
            m.d.comb += [valid_n.eq(1), block_n.eq(0)]
        m.d.sync += [self.valid.eq(valid_n), self.block.eq(block_n), at_end.eq(~valid_n | (block_n == B - 1))]
        # The input register loads whenever it may (ready), valid or not: a load with no input
        # leaves ``valid`` low, so nothing reads it. Its clock enable is then this issue stage's
        # own ``ready``, not the transfer: the upstream valid, and in famnn_nav the credit and the
        # other classifier's ready, stay off the enable of its wide register (ECP5's critical path
        # at P = 8, issue 14).
        with m.If(self.i.ready):
            m.d.sync += held.eq(self.i.payload)
        return m


class OutputRegister(wiring.Component):
    """The last register of a pipeline: a result in, held on ``o`` until it is taken.

    Parameters
    ----------
    layout : Layout
        The result payload.

    Ports
    -----
    i : In(stream.Signature(layout)) - the pipeline's result; ``i.ready`` low means stall
    o : Out(stream.Signature(layout)) - the result, from a register

    ``i.ready = ~o.valid | o.ready``: a result is taken while the register is empty or being
    emptied. A full register whose result is not taken holds it, unchanged, and its low
    ``i.ready`` stalls the pipeline behind it (back-pressure), so no result is lost or repeated.

    * latency 1 (:attr:`latency`); one result per clock (:attr:`interval`).
    """

    latency = 1
    interval = 1

    def __init__(self, *, layout):
        super().__init__({"i": In(stream.Signature(layout)), "o": Out(stream.Signature(layout))})

    def elaborate(self, platform):
        m = Module()
        m.d.comb += self.i.ready.eq(~self.o.valid | self.o.ready)
        with m.If(self.o.valid & self.o.ready):
            m.d.sync += self.o.valid.eq(0)
        with m.If(self.i.valid & self.i.ready):
            m.d.sync += [self.o.valid.eq(1), self.o.payload.eq(self.i.payload)]
        return m


class Join(wiring.Component):
    """Two streams into one: a transfer on ``o`` takes one item from ``a`` and one from ``b``.

    Parameters
    ----------
    a, b : Layout
        The two payloads.

    Ports
    -----
    a : In(stream.Signature(a))
    b : In(stream.Signature(b))
    o : Out(stream.Signature(StructLayout{a, b})) - both payloads

    ``o.valid = a.valid & b.valid``; ``a`` and ``b`` transfer together, in the cycle ``o`` does
    (``ready = a.valid & b.valid & o.ready``). Combinational, latency 0.
    """

    latency = 0

    def __init__(self, *, a, b):
        super().__init__(
            {
                "a": In(stream.Signature(a)),
                "b": In(stream.Signature(b)),
                "o": Out(stream.Signature(data.StructLayout({"a": a, "b": b}))),
            }
        )

    def elaborate(self, platform):
        m = Module()
        fire = self.a.valid & self.b.valid & self.o.ready
        m.d.comb += [
            self.o.valid.eq(self.a.valid & self.b.valid),
            self.o.payload.a.eq(self.a.payload),
            self.o.payload.b.eq(self.b.payload),
            self.a.ready.eq(fire),
            self.b.ready.eq(fire),
        ]
        return m


class SkidBuffer(wiring.Component):
    """A register slice (a two-entry skid buffer): ``i`` in, the same items out on ``o``, in order.

    Parameters
    ----------
    layout : Layout
        The payload.

    Ports
    -----
    i : In(stream.Signature(layout))
    o : Out(stream.Signature(layout)) - ``o.valid`` and ``o.payload`` from registers

    ``i.ready`` is a register (``~skid``, one entry free) and'ed with ``~rst``: no input is taken
    while reset is high, nor in the cycle after it. An input that arrives while ``o`` is stalled
    goes into the skid register, so ``o.ready`` reaches only registers' inputs: no path from
    ``o.ready`` to ``i.ready`` nor from ``i`` to ``o`` is combinational, and ``o.ready`` loads
    only this slice's own registers (the fan-out of a stall stops here).

    * latency 1 (:attr:`latency`); one item per clock (:attr:`interval`), also under back-pressure
      once the skid register drains.
    """

    latency = 1
    interval = 1

    def __init__(self, *, layout):
        super().__init__({"i": In(stream.Signature(layout)), "o": Out(stream.Signature(layout))})

    def elaborate(self, platform):
        m = Module()
        ready = Signal(name="ready_q")  # 0 at reset: the slice takes nothing until reset is over
        skid = Signal.like(self.i.payload, name="skid_data")
        skid_valid = Signal(name="skid_valid")
        m.d.comb += self.i.ready.eq(ready & ~ResetSignal())
        take = self.i.valid & self.i.ready
        space = ~self.o.valid | self.o.ready  # the output register may load in this cycle
        with m.If(space):
            with m.If(skid_valid):
                m.d.sync += [self.o.payload.eq(skid), self.o.valid.eq(1), skid_valid.eq(0)]
            with m.Else():
                m.d.sync += self.o.valid.eq(take)
                with m.If(take):
                    m.d.sync += self.o.payload.eq(self.i.payload)
        with m.Elif(take):
            m.d.sync += [skid.eq(self.i.payload), skid_valid.eq(1)]
        # ready while the skid register will be free after this edge (it is, unless o stalls).
        m.d.sync += ready.eq(~Mux(space, 0, skid_valid | take))
        return m
