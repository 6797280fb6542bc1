# amaranth: UnusedElaboratable=no
# (Amaranth's own linter option, as in its test suite: the error tests build refused components.)
"""famnn_nav in learn mode (FamnnNav(learn=True)): SFAM fast learning with MT+ on the top's input
stream, through the SFAMLearner that owns each classifier's memories, against IntSFAM.partial_fit
sample by sample; decisions interleaved with learning equal the integer model of that moment;
under idle cycles and back-pressure; read-back of the learnt memories; a reset in the middle of
learning."""

import copy
import itertools

import numpy as np
import pytest
from amaranth import Signal
from amaranth.hdl import ResetInserter
from amaranth.sim import Simulator

from famnn.hw import streams
from famnn.hw.learner import Outcome
from famnn.hw.reference import RowCodec
from famnn.hw.sfam import Target
from famnn.hw.top import FamnnNav
from famnn.model import memory
from famnn.model.core.fixedpoint import Quantiser
from famnn.model.fixed import IntSFAM
from famnn.model.noise import LFSRNoise
from tests.hw.test_top_memory import read_image

SEED = 0x5A5A


def seeded(fixed, sets, capacity, first: int = 1):
    """``fixed`` with each classifier re-learnt from the first ``first`` samples of its training set
    (so that the hardware learns the rest), with the capacity and label rules of the hardware."""
    out = copy.deepcopy(fixed)
    for name, (Xq, y), C, K in zip(("famnn1", "famnn2"), sets, capacity, (6, 30)):
        old = getattr(fixed, name)
        net = IntSFAM(spec=fixed.spec, rho=old.rho, epsilon=old.epsilon, capacity=C, n_classes=K)
        net.fit(Xq[:first], y[:first])
        setattr(out, name, net)
    return out


def commands(sets, *, first: int = 1, infer_every: int = 0, XT=None, XO=None):
    """The command stream: each training sample (FAMNN1's and FAMNN2's side by side, a learn bit
    each), with an inference every ``infer_every`` commands."""
    (X1, y1), (X2, y2) = sets
    n = max(len(y1), len(y2))
    out, infer = [], itertools.count()
    for k in range(first, n):
        t, o = k < len(y1), k < len(y2)
        out.append(
            {
                "xt": [int(v) for v in X1[min(k, len(y1) - 1)]],
                "xo": [int(v) for v in X2[min(k, len(y2) - 1)]],
                "learn_t": int(t),
                "learn_o": int(o),
                "t_label": int(y1[k]) if t else 0,
                "o_label": int(y2[k]) if o else 0,
            }
        )
        if infer_every and k % infer_every == 0:
            j = next(infer)
            out.append({"xt": [int(v) for v in XT[j]], "xo": [int(v) for v in XO[j]], "learn_t": 0, "learn_o": 0})
    for c in out:
        c.setdefault("t_label", 0)
        c.setdefault("o_label", 0)
    return out


def expected(boot, cmds, spec):
    """What the hardware must answer to each command: IntSFAM.partial_fit, one sample at a time,
    for a learn command; the integer model of that moment for an inference."""
    model = copy.deepcopy(boot)
    noise = LFSRNoise(seed=SEED, bits=spec.noise_bits).draw_ints(len(cmds))
    codec, decisions, learnt = RowCodec(spec), 0, []
    for c in cmds:
        if c["learn_t"] or c["learn_o"]:
            row = []
            for name, bit, x, label in (("famnn1", "learn_t", "xt", "t_label"), ("famnn2", "learn_o", "xo", "o_label")):
                if not c[bit]:
                    row.append(None)
                    continue
                net, h = getattr(model, name), []
                net.partial_fit(np.array([c[x]]), np.array([c[label]]), history=h)
                _, J, new = h[0]
                outcome = Outcome.REFUSED if J < 0 else Outcome.COMMITTED if new else Outcome.ACCEPTED
                row.append((max(J, 0), c[label], outcome.value))
            learnt.append(("learn", row))
        else:
            d = model.decide_codes(np.array([c["xt"]]), np.array([c["xo"]]), noise[decisions : decisions + 1])
            learnt.append(("infer", tuple(codec.rows(d)[0])))
            decisions += 1
    return model, learnt


async def drive(ctx, dut, cmds, idle):
    for c in cmds:
        while next(idle):
            ctx.set(dut.i.valid, 0)
            await ctx.tick()
        ctx.set(dut.i.payload, c)
        ctx.set(dut.i.valid, 1)
        await ctx.tick().until(dut.i.ready)
    ctx.set(dut.i.valid, 0)


async def collect(ctx, dut, cmds, backpressure):
    """Every answer, in command order (the top answers in order: a learn command waits for the
    decisions in flight, and the next command waits for the learners)."""
    fields = RowCodec(dut.spec).signals(dut.o.payload)
    want = ["learn" if c["learn_t"] or c["learn_o"] else "infer" for c in cmds]
    got = []
    while len(got) < len(cmds):
        ready = not next(backpressure)
        ctx.set(dut.o.ready, int(ready))
        ctx.set(dut.lo.ready, int(ready))
        if ready and ctx.get(dut.lo.valid):
            lo = ctx.get(dut.lo.payload)
            c = cmds[len(got)]
            got.append(
                (
                    "learn",
                    [
                        (int(r.category), int(r.label), int(r.outcome.value)) if c[bit] else None
                        for r, bit in ((lo.t, "learn_t"), (lo.o, "learn_o"))
                    ],
                )
            )
        if ready and ctx.get(dut.o.valid):
            got.append(("infer", tuple(ctx.get(f) for f in fields)))
        await ctx.tick()
    ctx.set(dut.o.ready, 0)
    ctx.set(dut.lo.ready, 0)
    assert [g[0] for g in got] == want
    return got


@pytest.fixture(scope="module")
def sets(trained, fixed):
    _, data = trained
    q = Quantiser(fixed.spec)
    return [(q(data[name][0]), np.asarray(data[name][1])) for name in ("famnn1", "famnn2")]


def out_of_range(sets):
    """The training sets with FAMNN1 labels 0 and 7 (refused) inserted near the start."""
    (X1, y1), s2 = sets
    y1 = y1.copy()
    y1[3], y1[5] = 0, 7
    return [(X1, y1), s2]


@pytest.mark.parametrize(("parallel", "capacity"), [(1, (16, 64)), (4, (16, 40))])
@pytest.mark.parametrize(("idle", "backpressure"), [(0.0, 0.0), (0.3, 0.4)], ids=["full-rate", "idle+backpressure"])
def test_learning_on_the_training_sets_is_bit_exact_with_intsfam(
    fixed, sets, nav_codes, parallel, capacity, idle, backpressure
):
    learn_sets = out_of_range(sets)
    boot = seeded(fixed, learn_sets, capacity)
    XT, XO = nav_codes
    cmds = commands(learn_sets, infer_every=7, XT=XT, XO=XO)
    final, want = expected(boot, cmds, fixed.spec)
    dut = FamnnNav(fixed=boot, parallel=parallel, seed=SEED, capacity=capacity, learn=True)
    out = {}

    async def host(ctx):
        out["got"] = await collect(ctx, dut, cmds, streams.bernoulli(backpressure, 4))
        out["image"] = await read_image(ctx, dut, capacity)
        out["refused"] = (ctx.get(dut.refused_t), ctx.get(dut.refused_o))

    async def source(ctx):
        await drive(ctx, dut, cmds, streams.bernoulli(idle, 3))

    sim = Simulator(dut)
    sim.add_clock(streams.CLOCK_PERIOD_S)
    sim.add_testbench(source)
    sim.add_testbench(host)
    sim.run()
    assert out["got"] == want
    img = memory.image(final, capacity=capacity)
    for c in ("famnn1", "famnn2"):
        assert out["image"][f"{c}.w"] == img.words[f"{c}.w"], c
        assert out["image"][f"{c}.label"] == img.words[f"{c}.label"], c
        assert out["image"][f"{c}.count"] == getattr(final, c).n_categories
    assert out["refused"] == (2, 0)
    outcomes = {o for kind, row in want if kind == "learn" for r in row if r for o in [r[2]]}
    assert outcomes == {Outcome.ACCEPTED.value, Outcome.COMMITTED.value, Outcome.REFUSED.value}


def test_a_full_capacity_refuses_and_writes_nothing(fixed, sets):
    """Capacities 3 and 12, below what the training sets need (6 and 31 categories): once full, a
    sample that no category accepts is refused and changes nothing, as in IntSFAM."""
    capacity = (3, 12)
    boot = seeded(fixed, sets, capacity)
    cmds = commands(sets)[:80]
    final, want = expected(boot, cmds, fixed.spec)
    refused = [sum(r[k] is not None and r[k][2] == Outcome.REFUSED.value for _, r in want) for k in (0, 1)]
    assert min(refused) > 0 and (final.famnn1.n_categories, final.famnn2.n_categories) == capacity
    dut = FamnnNav(fixed=boot, parallel=2, seed=SEED, capacity=capacity, learn=True)
    out = {}

    async def tb(ctx):
        out["got"] = await collect(ctx, dut, cmds, itertools.repeat(False))
        out["image"] = await read_image(ctx, dut, capacity)
        out["refused"] = [ctx.get(dut.refused_t), ctx.get(dut.refused_o)]

    async def source(ctx):
        await drive(ctx, dut, cmds, itertools.repeat(False))

    sim = Simulator(dut)
    sim.add_clock(streams.CLOCK_PERIOD_S)
    sim.add_testbench(source)
    sim.add_testbench(tb)
    sim.run()
    assert out["got"] == want and out["refused"] == refused
    img = memory.image(final, capacity=capacity)
    assert all(out["image"][f"{c}.w"] == img.words[f"{c}.w"] for c in ("famnn1", "famnn2"))


def test_reset_in_the_middle_of_learning(fixed, sets):
    """A reset while the learners search: the sample in flight is learnt entirely or not at all,
    the memories keep every sample completed before it, and learning goes on from there."""
    capacity = (16, 64)
    boot = seeded(fixed, sets, capacity)
    cmds = commands(sets)
    cut = 20
    rst = Signal()
    dut = FamnnNav(fixed=boot, parallel=1, seed=SEED, capacity=capacity, learn=True)
    out = {}

    async def tb(ctx):
        ctx.set(dut.lo.ready, 1)
        # Every command answered but the last, which is in flight (a reset also drops what the
        # input's skid buffer holds, so only one command is left unanswered).
        await collect_after(ctx, dut, cmds[: cut - 1])
        await drive(ctx, dut, cmds[cut - 1 : cut], itertools.repeat(False))
        await ctx.tick().repeat(5)
        ctx.set(rst, 1)
        await ctx.tick()
        ctx.set(rst, 0)
        # After the reset: the rest of the stream, from the command after the one in flight.
        out["got"] = await collect_after(ctx, dut, cmds[cut:])
        out["image"] = await read_image(ctx, dut, capacity)

    async def collect_after(ctx, dut, rest):
        got = []
        for c in rest:
            ctx.set(dut.i.payload, c)
            ctx.set(dut.i.valid, 1)
            await ctx.tick().until(dut.i.ready)
            ctx.set(dut.i.valid, 0)
            while not ctx.get(dut.lo.valid):
                await ctx.tick()
            got.append(ctx.get(dut.lo.payload))
            await ctx.tick()
        return got

    sim = Simulator(ResetInserter(rst)(dut))
    sim.add_clock(streams.CLOCK_PERIOD_S)
    sim.add_testbench(tb)
    sim.run()
    # Two histories are possible for each classifier: with and without the command cut off by the
    # reset (each learner writes a sample on one clock edge, and the two may straddle the reset).
    cut_off = expected(boot, cmds[: cut - 1] + cmds[cut:], fixed.spec)[0]
    kept = expected(boot, cmds, fixed.spec)[0]
    images = [memory.image(m, capacity=capacity) for m in (cut_off, kept)]
    got = out["image"]
    for c in ("famnn1", "famnn2"):
        assert any(got[f"{c}.w"] == i.words[f"{c}.w"] and got[f"{c}.label"] == i.words[f"{c}.label"] for i in images)
    assert len(out["got"]) == len(cmds) - cut


def test_host_writes_and_reads_go_through_the_learners(fixed, sets):
    """In learn mode the learners own the memories: a host write of a label changes the decision
    and reads back; a threshold write reaches the classifier's vigilance test."""
    capacity = (16, 64)
    dut = FamnnNav(fixed=fixed, parallel=8, seed=SEED, capacity=capacity, learn=True)
    Q = fixed.spec.q_max
    x = {"xt": [Q // 2] * 5, "xo": [3] * 5, "learn_t": 0, "learn_o": 0, "t_label": 0, "o_label": 0}
    out = {}

    async def tb(ctx):
        from tests.hw.test_top_memory import host_read, host_write

        ctx.set(dut.o.ready, 1)
        before = await one(ctx)
        J = fixed.famnn1.explain(np.array([x["xt"]])).category[0]
        new = 1 + fixed.famnn1.labels_[J] % 6
        await host_write(ctx, dut, 0, Target.LABEL, int(J), int(new))
        out["label"] = await host_read(ctx, dut, 0, Target.LABEL, int(J))
        after = await one(ctx)
        await host_write(ctx, dut, 0, Target.THETA, 0, fixed.spec.sum_max)
        out["theta"] = await host_read(ctx, dut, 0, Target.THETA, 0)
        unfamiliar = await one(ctx)
        out["rows"] = (before, after, unfamiliar, new)

    async def one(ctx):
        ctx.set(dut.i.payload, x)
        ctx.set(dut.i.valid, 1)
        await ctx.tick().until(dut.i.ready)
        ctx.set(dut.i.valid, 0)
        while not ctx.get(dut.o.valid):
            await ctx.tick()
        p = ctx.get(dut.o.payload)
        await ctx.tick()
        return int(p.t_class), int(p.unfamiliar_t)

    sim = Simulator(dut)
    sim.add_clock(streams.CLOCK_PERIOD_S)
    sim.add_testbench(tb)
    sim.run()
    before, after, unfamiliar, new = out["rows"]
    assert out["label"] == new and after[0] == new != before[0]
    assert out["theta"] == fixed.spec.sum_max and unfamiliar[1] == 1


def test_learn_mode_errors(fixed):
    with pytest.raises(ValueError) as e:
        FamnnNav(fixed=fixed, parallel="all", learn=True)
    assert str(e.value) == (
        "FamnnNav learn needs at least two blocks per classifier (parallel below the capacity 16, 64), "
        "not parallel='all'"
    )
    with pytest.raises(TypeError) as e:
        FamnnNav(fixed=fixed, parallel=1, learn=1)
    assert str(e.value) == "FamnnNav learn must be a bool, not 1"
