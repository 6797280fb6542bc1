# amaranth: UnusedElaboratable=no
# (The first line is Amaranth's own linter option, as in its test suite: the error tests below
# build components that are refused, so never elaborated.)
"""The pipeline vocabulary of famnn.hw.pipeline: the reduce tree, the stages, the issue stage,
the output register and the join, each on its own, in the Amaranth simulator."""

import numpy as np
import pytest
from amaranth import Module, ResetInserter, Signal, unsigned
from amaranth.lib import data, stream, wiring
from amaranth.lib.wiring import In, Out
from amaranth.sim import Simulator
from hypothesis import given, settings

from famnn.hw import streams
from famnn.hw.pipeline import (
    BlockIssue,
    Join,
    OutputRegister,
    Pipeline,
    index_width,
    load,
    pack,
    parallel_lanes,
    reduce_tree,
)
from tests.hw.conftest import TRAFFIC, traffic
from tests.strategies import tree_cases

BITS = 4


class Argmax(wiring.Component):
    """A test harness around reduce_tree: ``lanes`` of {v, j, ok} in, the winning lane out.

    ``better`` is ``b.v > a.v``; with ``prepared`` the comparison reads ``b.v - a.v`` from a
    prepare stage instead, as the classifier reads its cross products.
    """

    def __init__(self, n, *, pipelined=False, prepared=False, trailing_mask=False, decide=False, hold=False):
        self.n, self.pipelined, self.prepared, self.trailing_mask = n, pipelined, prepared, trailing_mask
        self.decide, self.hold = decide, hold
        self.lane = data.StructLayout({"v": unsigned(BITS), "j": unsigned(index_width(n)), "ok": 1})
        super().__init__({"lanes": In(data.ArrayLayout(self.lane, n)), "en": In(1), "winner": Out(self.lane)})

    @property
    def latency(self):
        levels = (self.n - 1).bit_length()
        return levels * (1 + self.prepared + self.hold + self.decide) if self.pipelined else 0

    def elaborate(self, platform):
        m = Module()
        pipe = Pipeline(m, en=self.en if self.pipelined else None)  # registers, or wires
        if self.prepared:

            def prepare(a, b):
                return {"d": (unsigned(BITS + 1), b.v - a.v)}

            def better(pair):
                return ~pair.d[BITS] & (pair.d != 0)  # b.v - a.v > 0, from its sign and value

        else:
            prepare = None

            def better(pair):
                return pair.b.v > pair.a.v

        lanes = [self.lanes[k] for k in range(self.n)]
        best = reduce_tree(
            lanes,
            better=better,
            prepare=prepare,
            pipe=pipe,
            trailing_mask=self.trailing_mask,
            decide=self.decide,
            hold=self.hold,
        )
        m.d.comb += self.winner.eq(best)
        return m


def expected_winner(values, oks):
    """The first lane of the largest value among the lanes that hold a candidate (reference)."""
    values, oks = np.asarray(values), np.asarray(oks, dtype=bool)
    if not oks.any():
        return None
    return int(np.flatnonzero(oks)[np.argmax(values[oks])])


def run_argmax(dut, cases):
    """The winner (v, j, ok) of each case (values, oks), after the tree's latency in enabled cycles."""
    got = []

    async def tb(ctx):
        ctx.set(dut.en, 1)
        for values, oks in cases:
            ctx.set(dut.lanes, [{"v": int(v), "j": k, "ok": int(o)} for k, (v, o) in enumerate(zip(values, oks))])
            for _ in range(dut.latency):
                await ctx.tick()
            w = ctx.get(dut.winner)
            got.append((w.v, w.j, w.ok))

    sim = Simulator(dut)
    if dut.latency:  # a combinational tree has no clock domain
        sim.add_clock(streams.CLOCK_PERIOD_S)
    sim.add_testbench(tb)
    sim.run()
    return got


def check_argmax(dut, cases):
    for (values, oks), (v, j, ok) in zip(cases, run_argmax(dut, cases)):
        want = expected_winner(values, oks)
        if want is None:
            assert ok == 0, (values, oks)
        else:
            assert (ok, j, v) == (1, want, values[want]), (values, oks, (v, j, ok))


CORNERS = [
    ([3, 3, 3, 3, 3], [1] * 5),  # every lane ties: the first wins
    ([0, 0, 0, 0, 0], [1] * 5),  # all zero
    ([15, 15, 15, 15, 15], [1] * 5),  # all at the top
    ([1, 9, 9, 2, 9], [1] * 5),  # a tie between non-adjacent lanes
    ([1, 2, 3, 4, 15], [1, 1, 1, 1, 0]),  # the largest lane is padding: masked
    ([15, 0, 0, 0, 0], [0, 1, 1, 1, 1]),  # the first lane masked, the rest tie
    ([5, 6, 7, 8, 9], [0] * 5),  # nothing to choose
    ([2, 1, 0, 7, 7], [1, 1, 1, 1, 1]),  # the odd lane out of a level wins
]


@pytest.mark.parametrize(
    ("pipelined", "prepared", "decide", "hold"),
    [
        (False, False, False, False),
        (True, False, False, False),
        (True, True, False, False),
        (True, False, True, False),
        (True, True, True, False),
        (True, True, False, True),
        (True, True, True, True),
    ],
)
def test_reduce_tree_picks_the_first_best_unmasked_lane(pipelined, prepared, decide, hold):
    # With decide (the choice register) or hold (the prepared values again) each level has one
    # more stage: the winner comes exactly one cycle per level later, and is the same.
    rng = np.random.default_rng(0)
    cases = CORNERS + [(rng.integers(0, 16, 5), rng.random(5) < 0.8) for _ in range(60)]
    check_argmax(Argmax(5, pipelined=pipelined, prepared=prepared, decide=decide, hold=hold), cases)


def test_reduce_tree_decide_needs_an_enabled_pipe():
    m = Module()
    lanes = [Signal(data.StructLayout({"v": unsigned(BITS)})) for _ in range(2)]
    for pipe in (None, Pipeline(m)):
        with pytest.raises(ValueError, match="reduce_tree decide needs a pipe with an enable"):
            reduce_tree(lanes, better=lambda p: p.b.v > p.a.v, pipe=pipe, decide=True)


def test_reduce_tree_hold_needs_prepared_values_and_an_enabled_pipe():
    m = Module()
    lanes = [Signal(data.StructLayout({"v": unsigned(BITS)})) for _ in range(2)]

    def prepare(a, b):
        return {"d": (unsigned(BITS + 1), b.v - a.v)}

    message = "reduce_tree hold needs prepare or prepared and a pipe with an enable"
    for pipe, prep in ((Pipeline(m, en=Signal()), None), (None, prepare), (Pipeline(m), prepare)):
        with pytest.raises(ValueError) as e:
            reduce_tree(lanes, better=lambda p: p.b.v > p.a.v, prepare=prep, pipe=pipe, hold=True)
        assert str(e.value) == message


@pytest.mark.parametrize("n", [3, 6, 7])
def test_a_tree_with_trailing_masks_drops_the_padding(n):
    # As the classifier's last block: lanes from some point on are padding (ok low), and larger.
    rng = np.random.default_rng(n)
    cases = []
    for first_pad in range(1, n + 1):
        values = rng.integers(0, 16, n)
        values[first_pad:] = 15
        cases.append((values, np.arange(n) < first_pad))
    check_argmax(Argmax(n, pipelined=True, trailing_mask=True), cases)


@pytest.mark.parametrize("n", [1, 2, 3, 8, 31])
def test_reduce_tree_widths_and_latency(n):
    dut = Argmax(n, pipelined=True, prepared=True)
    assert dut.latency == 2 * (n - 1).bit_length()
    rng = np.random.default_rng(n)
    check_argmax(dut, [(rng.integers(0, 16, n), np.ones(n)) for _ in range(10)] + [([4] * n, [1] * n)])


@settings(max_examples=12, deadline=None)
@given(tree_cases(max_lanes=12, bits=BITS))
def test_reduce_tree_on_random_lanes(drawn):
    n, cases = drawn
    check_argmax(Argmax(n), cases)


def test_a_tree_of_one_expression():
    """Without a pipeline the tree is one expression: the same choice, for a few lanes."""

    class Expression(Argmax):
        def elaborate(self, platform):
            m = Module()
            lanes = [self.lanes[k] for k in range(self.n)]
            m.d.comb += self.winner.eq(reduce_tree(lanes, better=lambda p: p.b.v > p.a.v))
            return m

    check_argmax(Expression(5), CORNERS)


def test_a_registered_tree_holds_while_disabled():
    dut = Argmax(4, pipelined=True)
    got = []

    async def tb(ctx):
        ctx.set(dut.en, 1)
        ctx.set(dut.lanes, [{"v": v, "j": k, "ok": 1} for k, v in enumerate([1, 7, 3, 2])])
        for _ in range(dut.latency):
            await ctx.tick()
        ctx.set(dut.en, 0)
        ctx.set(dut.lanes, [{"v": v, "j": k, "ok": 1} for k, v in enumerate([9, 1, 1, 1])])
        for _ in range(3):
            await ctx.tick()
            got.append(ctx.get(dut.winner).j)

    sim = Simulator(dut)
    sim.add_clock(streams.CLOCK_PERIOD_S)
    sim.add_testbench(tb)
    sim.run()
    assert got == [1, 1, 1]


def test_load_and_pack_refuse_values_that_do_not_fit_the_layout():
    lay = data.StructLayout({"a": 2, "b": 3})
    s = Signal(lay)
    with pytest.raises(ValueError) as e:
        load(s, {"a": 1})
    assert str(e.value) == "a value of StructLayout({'a': 2, 'b': 3}) needs the fields ['a', 'b'], not ['a']"
    arr = Signal(data.ArrayLayout(2, 3))
    with pytest.raises(ValueError) as e:
        load(arr, [1, 2])
    assert str(e.value) == "a value of ArrayLayout(2, 3) needs 3 elements, not 2"
    with pytest.raises(ValueError) as e:
        pack(lay, a=Signal(2), b=Signal(4))
    assert str(e.value) == "field b of StructLayout({'a': 2, 'b': 3}) is 3 bits wide, not 4"


def test_parallel_lanes():
    assert parallel_lanes("all", 31, owner="X") == 31
    assert parallel_lanes(4, 31, owner="X") == 4
    assert parallel_lanes(64, 31, owner="X") == 31
    assert parallel_lanes(np.int64(2), 6, owner="X") == 2
    for bad, kind in ((0, ValueError), (-3, ValueError), ("al", ValueError), (1.5, TypeError), (True, TypeError)):
        with pytest.raises(kind) as e:
            parallel_lanes(bad, 6, owner="FamnnNav")
        assert str(e.value) == f"FamnnNav parallel must be a positive integer or 'all', not {bad!r}"


# -- the stream components ---------------------------------------------------------------------------


@pytest.mark.parametrize(("idle", "backpressure"), TRAFFIC)
def test_output_register_passes_every_item_once_in_order(idle, backpressure):
    dut = OutputRegister(layout=unsigned(8))
    items = list(range(1, 120))
    out = streams.run(dut, items, **traffic(idle, backpressure))
    assert [r[0] for r in out.rows] == items
    if not idle and not backpressure:
        assert out.delivered == [a + dut.latency for a in out.accepted]  # one per clock, latency 1


def test_output_register_holds_its_result_under_back_pressure():
    dut = OutputRegister(layout=unsigned(8))
    seen = []

    async def tb(ctx):
        ctx.set(dut.i.payload, 42)
        ctx.set(dut.i.valid, 1)
        await ctx.tick()
        ctx.set(dut.i.payload, 43)  # offered while the register is full and not read
        for _ in range(5):
            seen.append((ctx.get(dut.o.valid), ctx.get(dut.o.payload), ctx.get(dut.i.ready)))
            await ctx.tick()
        ctx.set(dut.o.ready, 1)
        assert ctx.get(dut.i.ready) == 1  # being emptied: it takes the next result in the same cycle
        await ctx.tick()
        seen.append((ctx.get(dut.o.valid), ctx.get(dut.o.payload), ctx.get(dut.i.ready)))

    sim = Simulator(dut)
    sim.add_clock(streams.CLOCK_PERIOD_S)
    sim.add_testbench(tb)
    sim.run()
    assert seen[:5] == [(1, 42, 0)] * 5 and seen[5] == (1, 43, 1)


class Issued(wiring.Component):
    """A test harness: a BlockIssue whose issued blocks come out as a stream of (input, block)."""

    def __init__(self, blocks):
        self.issue = BlockIssue(layout=unsigned(8), blocks=blocks)
        self.blocks = blocks
        super().__init__(
            {"i": In(stream.Signature(unsigned(8))), "o": Out(stream.Signature(data.StructLayout({"x": 8, "b": 8})))}
        )

    def elaborate(self, platform):
        m = Module()
        m.submodules.issue = issue = self.issue
        m.submodules.out = out = OutputRegister(layout=self.o.payload.shape())
        wiring.connect(m, wiring.flipped(self.i), issue.i)
        wiring.connect(m, out.o, wiring.flipped(self.o))
        m.d.comb += [
            issue.en.eq(out.i.ready),
            out.i.valid.eq(issue.valid),
            out.i.payload.x.eq(issue.data),
            out.i.payload.b.eq(issue.block),
        ]
        return m


@pytest.mark.parametrize("blocks", [1, 2, 5])
@pytest.mark.parametrize(("idle", "backpressure"), TRAFFIC)
def test_block_issue_issues_every_block_of_every_input_in_order(blocks, idle, backpressure):
    items = list(range(30))
    dut = Issued(blocks)
    out = streams.run(dut, items, count=len(items) * blocks, **traffic(idle, backpressure))
    want = [(x, b) for x in items for b in range(blocks)]
    assert [(r[0].x, r[0].b) for r in out.rows] == want
    if not idle and not backpressure:
        assert np.all(np.diff(out.accepted[:5]) == dut.issue.interval)


def test_block_issue_loads_its_input_register_on_ready_alone():
    # The input register's enable is the issue stage's ready, not the transfer: with ready high
    # and no valid input it loads the payload (and stays not valid); while blocks are being issued
    # (ready low) it holds its input, whatever the payload does.
    dut = BlockIssue(layout=unsigned(8), blocks=3)
    seen = []

    async def tb(ctx):
        ctx.set(dut.en, 1)
        ctx.set(dut.i.payload, 7)
        await ctx.tick()
        seen.append((ctx.get(dut.data), ctx.get(dut.valid)))  # loaded with no valid input
        ctx.set(dut.i.payload, 9)
        ctx.set(dut.i.valid, 1)
        await ctx.tick()
        ctx.set(dut.i.valid, 0)
        for p in (1, 2):
            ctx.set(dut.i.payload, p)
            seen.append((ctx.get(dut.data), ctx.get(dut.valid), ctx.get(dut.block), ctx.get(dut.i.ready)))
            await ctx.tick()
        seen.append((ctx.get(dut.data), ctx.get(dut.valid), ctx.get(dut.block), ctx.get(dut.i.ready)))

    sim = Simulator(dut)
    sim.add_clock(streams.CLOCK_PERIOD_S)
    sim.add_testbench(tb)
    sim.run()
    assert seen == [(7, 0), (9, 1, 0, 0), (9, 1, 1, 0), (9, 1, 2, 1)]


def test_block_issue_refuses_a_bad_block_count():
    with pytest.raises(ValueError) as e:
        BlockIssue(layout=unsigned(8), blocks=0)
    assert str(e.value) == "BlockIssue blocks must be a positive integer, not 0"
    with pytest.raises(TypeError) as e:
        BlockIssue(layout=unsigned(8), blocks=2.0)
    assert str(e.value) == "BlockIssue blocks must be a positive integer, not 2.0"


def test_join_transfers_both_sides_together():
    dut = Join(a=unsigned(8), b=unsigned(8))
    rng = np.random.default_rng(3)
    got, fired = [], []

    async def tb(ctx):
        na = nb = 0
        for _ in range(300):
            va, vb, ready = rng.random() < 0.6, rng.random() < 0.6, rng.random() < 0.7
            ctx.set(dut.a.valid, va)
            ctx.set(dut.a.payload, na)
            ctx.set(dut.b.valid, vb)
            ctx.set(dut.b.payload, 100 + nb)
            ctx.set(dut.o.ready, ready)
            both = va and vb and ready
            assert ctx.get(dut.o.valid) == (va and vb)
            assert ctx.get(dut.a.ready) == both and ctx.get(dut.b.ready) == both
            if both:
                o = ctx.get(dut.o.payload)
                got.append((o.a, o.b))
                na, nb = na + 1, nb + 1
            fired.append(both)
            await ctx.delay(streams.CLOCK_PERIOD_S)  # the join is combinational: no clock

    sim = Simulator(dut)
    sim.add_testbench(tb)
    sim.run()
    assert got == [(k, 100 + k) for k in range(len(got))] and sum(fired) > 50


@pytest.mark.parametrize("with_ctl", [True, False], ids=["ctl", "valid-field"])
def test_a_reset_clears_a_stages_control_and_keeps_its_data(with_ctl):
    """Only the control is reset (issue 14): ``ctl`` (or a pipeline's own ``valid`` field), not the data,
    so that no data flop needs the reset, and one that holds a constant is a plain flop."""
    m, rst, en = Module(), Signal(), Signal()
    ctl_layout = data.StructLayout({"valid": 1, "tag": 2})
    x = Signal(8)
    if with_ctl:
        pipe = Pipeline(m, en=en, ctl=pack(ctl_layout, valid=1, tag=3))
        stage = pipe.stage("s", x=(unsigned(8), x))
        valid, tag = stage.ctl.valid, stage.ctl.tag
    else:
        pipe = Pipeline(m, en=en)
        stage = pipe.register("s", data.StructLayout({"valid": 1, "x": 8}), {"valid": 1, "x": x})
        valid, tag = stage.valid, None
    dut = ResetInserter(rst)(m)
    got = []

    async def tb(ctx):
        ctx.set(en, 1)
        ctx.set(x, 0xA5)
        await ctx.tick()
        ctx.set(en, 0)
        got.append((ctx.get(valid), ctx.get(stage.x), tag is None or ctx.get(tag)))
        ctx.set(rst, 1)
        await ctx.tick()
        ctx.set(rst, 0)
        got.append((ctx.get(valid), ctx.get(stage.x), tag is None or ctx.get(tag) == 0))

    sim = Simulator(dut)
    sim.add_clock(streams.CLOCK_PERIOD_S)
    sim.add_testbench(tb)
    sim.run()
    assert got == [(1, 0xA5, True if tag is None else 3), (0, 0xA5, True)]
