# amaranth: UnusedElaboratable=no
# (Amaranth's own linter option, as in its test suite: the error tests build refused components.)
"""famnn_nav's memories (famnn.hw.top, famnn.hw.sfam, famnn.hw.nn3): the capacity, the committed
count, the host port's writes and read-backs in famnn.model.memory's words (the classifiers' and
NN3's tables), a write during inference (it takes effect between decisions), and a reset that
keeps what the host wrote."""

import numpy as np
import pytest
from amaranth import Signal
from amaranth.hdl import ResetInserter
from amaranth.sim import Simulator

from famnn.hw import streams
from famnn.hw.reference import expected_rows
from famnn.hw.sfam import Target
from famnn.hw.top import FamnnNav
from famnn.model import memory
from famnn.model.core import situations as S
from tests.hw.conftest import traffic
from tests.hw.top import top_fields, top_inputs

NETS = (("famnn1", 0), ("famnn2", 1))
TABLES = (("nn3.u", 0), ("nn3.v", 1))  # net 2, target 0 and 1


async def host_write(ctx, dut, net: int, target, addr: int, data: int):
    ctx.set(dut.wr.payload, {"net": net, "target": target, "addr": addr, "data": data})
    ctx.set(dut.wr.valid, 1)
    await ctx.tick().until(dut.wr.ready)
    ctx.set(dut.wr.valid, 0)


async def host_read(ctx, dut, net: int, target, addr: int, waits: set | None = None) -> int:
    """The word at ``addr``; the cycles from the request's transfer to rdata go into ``waits``."""
    ctx.set(dut.rd.payload, {"net": net, "target": target, "addr": addr})
    ctx.set(dut.rd.valid, 1)
    await ctx.tick().until(dut.rd.ready)
    ctx.set(dut.rd.valid, 0)
    ctx.set(dut.rdata.ready, 1)
    cycles = 1
    while not ctx.get(dut.rdata.valid):
        await ctx.tick()
        cycles += 1
    if waits is not None:
        waits.add(cycles)
    word = ctx.get(dut.rdata.payload)
    await ctx.tick()
    ctx.set(dut.rdata.ready, 0)
    return word


async def write_image(ctx, dut, img: memory.Image):
    """Every word of both classifiers, then the thresholds and the counts."""
    for c, net in NETS:
        for a, w in enumerate(img.words[f"{c}.w"]):
            await host_write(ctx, dut, net, Target.W, a, w)
        for a, w in enumerate(img.words[f"{c}.label"]):
            await host_write(ctx, dut, net, Target.LABEL, a, w)
        await host_write(ctx, dut, net, Target.THETA, 0, img.words[f"{c}.theta"][0])
        await host_write(ctx, dut, net, Target.COUNT, 0, img.count[c])
    for name, target in TABLES:
        for a, w in enumerate(img.words[name]):
            await host_write(ctx, dut, 2, target, a, w)


async def read_image(ctx, dut, capacity) -> dict:
    out = {}
    for (c, net), C in zip(NETS, capacity):
        out[f"{c}.w"] = [await host_read(ctx, dut, net, Target.W, a) for a in range(C)]
        out[f"{c}.label"] = [await host_read(ctx, dut, net, Target.LABEL, a) for a in range(C)]
        out[f"{c}.theta"] = [await host_read(ctx, dut, net, Target.THETA, 0)]
        out[f"{c}.count"] = await host_read(ctx, dut, net, Target.COUNT, 0)
    for name, target in TABLES:
        out[name] = [await host_read(ctx, dut, 2, target, a) for a in range(len(dut.nn3.words(name[-1])))]
    return out


def other_image(fixed, capacity, seed: int) -> memory.Image:
    """The boot image with new categories: random weights (one with a norm that is not the sum of
    its weights), random labels, other thresholds and counts below the trained ones."""
    rng = np.random.default_rng(seed)
    img = memory.image(fixed, capacity=capacity)
    spec, Q = fixed.spec, fixed.spec.q_max
    for (c, _), K, count in zip(NETS, (S.N_TARGET_CLASSES, S.N_OBSTACLE_CLASSES), (5, 20)):
        lay_w, lay_l = img.layouts[f"{c}.w"], img.layouts[f"{c}.label"]
        for a in range(count):
            lo = rng.integers(0, Q // 2, spec.m)
            w = np.concatenate([lo, Q - lo - rng.integers(0, Q // 2, spec.m)])
            norm = int(w.sum()) + (7 if a == 2 else 0)
            img = img.write(f"{c}.w", a, lay_w.pack(**{f"w{i}": int(v) for i, v in enumerate(w)}, norm=norm))
            img = img.write(f"{c}.label", a, lay_l.pack(label=int(rng.integers(1, K + 1))))
        img.count[c] = count
        img = img.write(f"{c}.theta", 0, img.layouts[f"{c}.theta"].pack(theta=int(spec.vigilance_threshold(0.3))))
    return other_tables(img, rng)


def other_tables(img: memory.Image, rng) -> memory.Image:
    """``img`` with random NN3 weights in [-2^(ww-2), 2^(ww-2)) (the sums stay in range)."""
    ww = img.spec.weight_width
    for name, _ in TABLES:
        lay = img.layouts[name]
        for a in range(len(img.words[name])):
            col = rng.integers(-(1 << (ww - 2)), 1 << (ww - 2), img.spec.n_actions)
            img = img.write(name, a, lay.pack(**{f"a{i}": int(v) for i, v in enumerate(col)}))
    return img


@pytest.mark.parametrize(("parallel", "capacity"), [(1, (8, 40)), (4, (16, 64)), ("all", (8, 40))])
def test_host_writes_an_image_reads_it_back_and_decides_with_it_after_a_reset(fixed, nav_codes, parallel, capacity):
    XT, XO = top_inputs(fixed, nav_codes, k=40)
    new = other_image(fixed, capacity, seed=3)
    rst = Signal()
    dut = FamnnNav(fixed=fixed, parallel=parallel, seed=0x2222, capacity=capacity)
    boot = memory.image(fixed, capacity=capacity)
    got = {}

    async def tb(ctx):
        got["boot"] = await read_image(ctx, dut, capacity)
        await write_image(ctx, dut, new)
        got["back"] = await read_image(ctx, dut, capacity)
        # A reset keeps the memories, the thresholds and the counts (the LFSR restarts).
        ctx.set(rst, 1)
        await ctx.tick()
        ctx.set(rst, 0)
        got["after_reset"] = await read_image(ctx, dut, capacity)
        assert (ctx.get(dut.count_t), ctx.get(dut.count_o)) == (new.count["famnn1"], new.count["famnn2"])
        out = await streams.transfer(ctx, dut, streams.payloads(xt=XT, xo=XO), fields=top_fields(dut))
        got["rows"] = out.rows

    sim = Simulator(ResetInserter(rst)(dut))
    sim.add_clock(streams.CLOCK_PERIOD_S)
    sim.add_testbench(tb)
    sim.run()

    def words(img):
        return dict(img.words) | {f"{c}.count": img.count[c] for c, _ in NETS}

    assert got["boot"] == words(boot)
    assert got["back"] == words(new) and got["after_reset"] == words(new)
    np.testing.assert_array_equal(np.array(got["rows"]), expected_rows(new.fixed(), XT, XO, 0x2222))


def writes_during_a_stream(dut, XT, XO, writes, rows, **gaps):
    """Stream ``XT``, ``XO`` through ``dut`` while the host makes the ``writes`` (``{net, target,
    addr, data}`` each), a dozen decisions apart. Every write waits for a quiet core: never taken
    in its request's first cycle, and no input taken from the next cycle on until it is. Each
    decision must be ``rows[k]``'s, ``k`` the writes taken before its input was accepted, and
    every era must have decisions."""
    taken, out = [], {}

    async def host(ctx):
        cycle = 0
        step = 12 * dut.interval  # then the write waits about a latency for the core to drain
        for w in writes:
            at = (taken[-1] if taken else 0) + step
            while cycle < at:
                await ctx.tick()
                cycle += 1
            ctx.set(dut.wr.payload, w)
            ctx.set(dut.wr.valid, 1)
            first = True
            while True:
                ready, i_ready = ctx.get(dut.wr.ready), ctx.get(dut.i.ready)
                # In the request's first cycle the input may still take one (before the write).
                assert first or not i_ready
                assert not (first and ready)  # the write waits for the core to be quiet
                first = False
                await ctx.tick()
                cycle += 1
                if ready:
                    break
            taken.append(cycle - 1)
            ctx.set(dut.wr.valid, 0)

    async def stream(ctx):
        out["t"] = await streams.transfer(ctx, dut, streams.payloads(xt=XT, xo=XO), fields=top_fields(dut), **gaps)

    sim = Simulator(dut)
    sim.add_clock(streams.CLOCK_PERIOD_S)
    sim.add_testbench(host)
    sim.add_testbench(stream)
    sim.run()
    t = out["t"]
    era = [sum(a > w for w in taken) for a in t.accepted]
    assert len(taken) == len(writes) and all(era.count(e) > 0 for e in range(len(writes) + 1)), era
    np.testing.assert_array_equal(np.array(t.rows), np.array([rows[e][k] for k, e in enumerate(era)]))


@pytest.mark.parametrize("parallel", [1, "all"])
@pytest.mark.parametrize(("idle", "backpressure"), [(0.0, 0.0), (0.3, 0.4)], ids=["full-rate", "idle+backpressure"])
def test_a_write_during_inference_takes_effect_between_decisions(fixed, nav_codes, parallel, idle, backpressure):
    """A stream runs while the host lowers FAMNN2's count and FAMNN1's threshold: every decision
    accepted before a write is the old model's, every one after it the new one's."""
    XT, XO = top_inputs(fixed, nav_codes, k=80)
    capacity = (16, 64)
    dut = FamnnNav(fixed=fixed, parallel=parallel, seed=0x3333, capacity=capacity)
    img = [memory.image(fixed, capacity=capacity)]
    img.append(img[0].copy())
    img[1].count["famnn2"] = 4
    theta = img[0].layouts["famnn1.theta"].pack(theta=int(fixed.spec.sum_max))  # FAMNN1: every input unfamiliar
    img.append(img[1].write("famnn1.theta", 0, theta))
    rows = [expected_rows(i.fixed(), XT, XO, 0x3333) for i in img]
    writes = [
        {"net": 1, "target": Target.COUNT, "addr": 0, "data": 4},
        {"net": 0, "target": Target.THETA, "addr": 0, "data": theta},
    ]
    writes_during_a_stream(dut, XT, XO, writes, rows, **traffic(idle, backpressure, 9))
    assert not np.array_equal(rows[0], rows[2])  # the writes change decisions


@pytest.mark.parametrize("parallel", [2, "all"])
def test_a_write_of_nn3s_tables_takes_effect_between_decisions(fixed, nav_codes, parallel):
    """A stream runs at full rate while the host writes one column of U and one of V: every
    decision accepted before a write uses the old column, every one after it the new."""
    XT, XO = top_inputs(fixed, nav_codes, k=80)
    capacity = (16, 64)
    dut = FamnnNav(fixed=fixed, parallel=parallel, seed=0x5555, capacity=capacity)
    boot = memory.image(fixed, capacity=capacity)
    rows0 = expected_rows(boot.fixed(), XT, XO, 0x5555)
    t_most = int(np.bincount(rows0[:, 1]).argmax())  # the most frequent target class, column t - 1
    obstacles = rows0[(rows0[:, 2] >= 1) & (rows0[:, 2] <= S.N_OBSTACLE_CLASSES), 2]
    o_most = int(np.bincount(obstacles).argmax())
    ww, A = fixed.spec.weight_width, fixed.spec.n_actions
    # The column makes its last action win by far: the decisions change.
    col = [0] * (A - 1) + [(1 << (ww - 2)) - 1]
    img, writes = [boot], []
    for target, (name, a) in enumerate((("nn3.u", t_most - 1), ("nn3.v", o_most - 1))):
        img.append(img[-1].write(name, a, img[-1].layouts[name].pack(**{f"a{i}": v for i, v in enumerate(col)})))
        writes.append({"net": 2, "target": target, "addr": a, "data": img[-1].words[name][a]})
    rows = [expected_rows(i.fixed(), XT, XO, 0x5555) for i in img]
    writes_during_a_stream(dut, XT, XO, writes, rows)
    assert not np.array_equal(rows[0], rows[1]) and not np.array_equal(rows[1], rows[2])


# A classifier's word is on rdata this many cycles after its read request is taken: the address
# register (reading), the read registers (waiting), the lane groups' register (picking), rdata.
CLASSIFIER_READ_CYCLES = 4


@pytest.mark.parametrize(("parallel", "capacity"), [(6, (8, 40)), (16, (16, 64))])
def test_a_classifier_read_answers_in_four_cycles_from_any_lane(fixed, parallel, capacity):
    """Every word of both classifiers read back at a P that leaves the last lane group short (6:
    groups of 4 and 2) and at P = 16 (four full groups), each answered CLASSIFIER_READ_CYCLES
    cycles after its request was taken, whatever its lane."""
    dut = FamnnNav(fixed=fixed, parallel=parallel, capacity=capacity)
    boot = memory.image(fixed, capacity=capacity)
    got, waits = {}, set()

    async def tb(ctx):
        for (c, net), C in zip(NETS, capacity):
            got[f"{c}.w"] = [await host_read(ctx, dut, net, Target.W, a, waits) for a in range(C)]
            got[f"{c}.label"] = [await host_read(ctx, dut, net, Target.LABEL, a, waits) for a in range(C)]
            got[f"{c}.count"] = await host_read(ctx, dut, net, Target.COUNT, 0, waits)

    sim = Simulator(dut)
    sim.add_clock(streams.CLOCK_PERIOD_S)
    sim.add_testbench(tb)
    sim.run()
    for c, _ in NETS:
        assert got[f"{c}.w"] == boot.words[f"{c}.w"] and got[f"{c}.label"] == boot.words[f"{c}.label"]
        assert got[f"{c}.count"] == boot.count[c]
    assert waits == {CLASSIFIER_READ_CYCLES}


def test_unmapped_host_words_read_zero_and_ignore_writes(fixed):
    """Net 3, and targets 2 and 3 of net 2, read 0; a write there changes no table; an address
    beyond a table reads 0 and is ignored."""
    dut = FamnnNav(fixed=fixed, parallel="all")
    boot = memory.image(fixed)
    got = {}

    async def tb(ctx):
        for net, target, addr in ((3, 0, 0), (2, 2, 0), (2, 3, 1), (2, 0, 6), (2, 1, 30)):
            await host_write(ctx, dut, net, target, addr, (1 << 85) - 1)
            got[net, target, addr] = await host_read(ctx, dut, net, target, addr)
        got["tables"] = [await host_read(ctx, dut, 2, t, a) for name, t in TABLES for a in range(len(boot.words[name]))]

    sim = Simulator(dut)
    sim.add_clock(streams.CLOCK_PERIOD_S)
    sim.add_testbench(tb)
    sim.run()
    assert {k: v for k, v in got.items() if k != "tables"} == dict.fromkeys(got.keys() - {"tables"}, 0)
    assert got["tables"] == boot.words["nn3.u"] + boot.words["nn3.v"]


def test_categories_beyond_the_count_never_win(fixed, nav_codes):
    """Counts lowered to 1: FAMNN1's only category wins every input; FAMNN2 answers only its first."""
    XT, XO = top_inputs(fixed, nav_codes, k=30)
    img = memory.image(fixed, capacity=(16, 64))
    img.count.update(famnn1=1, famnn2=1)
    dut = FamnnNav(fixed=fixed, parallel=3, seed=0x4444)

    async def tb(ctx):
        for _, net in NETS:
            await host_write(ctx, dut, net, Target.COUNT, 0, 1)
        out = await streams.transfer(ctx, dut, streams.payloads(xt=XT, xo=XO), fields=top_fields(dut))
        np.testing.assert_array_equal(np.array(out.rows), expected_rows(img.fixed(), XT, XO, 0x4444))
        # A count above the capacity is clamped to it.
        await host_write(ctx, dut, 0, Target.COUNT, 0, 31)
        assert await host_read(ctx, dut, 0, Target.COUNT, 0) == 16 == ctx.get(dut.count_t)
        # So is one with a bit above the count's width (host_wr_high), whatever its low bits.
        for value, want in (((1 << 40) | 3, 16), (5, 5), ((1 << 5) | 2, 16), ((1 << 84) | 1, 16)):
            await host_write(ctx, dut, 0, Target.COUNT, 0, value)
            assert await host_read(ctx, dut, 0, Target.COUNT, 0) == want == ctx.get(dut.count_t), value

    sim = Simulator(dut)
    sim.add_clock(streams.CLOCK_PERIOD_S)
    sim.add_testbench(tb)
    sim.run()


def test_capacity_and_its_errors(fixed):
    dut = FamnnNav(fixed=fixed, parallel=1)
    assert dut.capacity == (16, 64) and (dut.c1.capacity, dut.c2.capacity) == (16, 64)
    assert dut.interval == 64
    dut = FamnnNav(fixed=fixed, parallel="all", capacity=(6, 31))
    assert (dut.c1.parallel, dut.c2.parallel) == (6, 31)
    cases = [
        ((16,), TypeError, "FamnnNav capacity must be two positive integers (FAMNN1, FAMNN2), not (16,)"),
        ((16, 64.0), TypeError, "FamnnNav capacity must be two positive integers (FAMNN1, FAMNN2), not (16, 64.0)"),
        ("16,64", TypeError, "FamnnNav capacity must be two positive integers (FAMNN1, FAMNN2), not '16,64'"),
        ((5, 64), ValueError, "FamnnNav capacity of famnn1 must be at least its 6 trained categories, not 5"),
        ((16, 30), ValueError, "FamnnNav capacity of famnn2 must be at least its 31 trained categories, not 30"),
    ]
    for capacity, kind, message in cases:
        with pytest.raises(kind) as e:
            FamnnNav(fixed=fixed, capacity=capacity)
        assert str(e.value) == message
