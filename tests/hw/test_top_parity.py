# amaranth: UnusedElaboratable=no
"""famnn_nav with parity (FamnnNav(parity=True), famnn verilog --parity): errors injected through the
host port, decisions, the per-decision flag, the sticky flag and the counter, against the integer
model of the same memory image (famnn.model.memory), bit-exact."""

import numpy as np
import pytest
from amaranth.sim import Simulator

from famnn.hw import streams
from famnn.hw.reference import RowCodec, expected_rows
from famnn.hw.sfam import FAMNNClassifier, Target
from famnn.hw.top import FamnnNav
from famnn.model import memory
from famnn.model.core import situations as S
from famnn.model.noise import LFSRNoise
from tests.hw.top import top_inputs

NETS = {"famnn1": 0, "famnn2": 1}
TARGET = {"w": Target.W, "label": Target.LABEL, "theta": Target.THETA}
SEED = 0x3333


async def host_write(ctx, dut, net, target, addr, word):
    """Write a word of famnn.model.memory's image as stored: its data, and ``inject`` when the
    word fails its parity check (the hardware then stores the parity bit inverted)."""
    ctx.set(dut.wr.payload, {"net": net, "target": target, "addr": addr, "data": word, "inject": memory.parity(word)})
    ctx.set(dut.wr.valid, 1)
    await ctx.tick().until(dut.wr.ready)
    ctx.set(dut.wr.valid, 0)


async def host_read(ctx, dut, net, target, addr) -> int:
    ctx.set(dut.rd.payload, {"net": net, "target": target, "addr": addr})
    ctx.set(dut.rd.valid, 1)
    await ctx.tick().until(dut.rd.ready)
    ctx.set(dut.rd.valid, 0)
    ctx.set(dut.rdata.ready, 1)
    while not ctx.get(dut.rdata.valid):
        await ctx.tick()
    word = ctx.get(dut.rdata.payload)
    await ctx.tick()
    ctx.set(dut.rdata.ready, 0)
    return word


def phases(fixed, capacity, XT):
    """(name, image, changed words) in order: each image differs from the one before in the words listed."""
    img = memory.image(fixed, capacity=capacity, parity=True)
    out = [("boot", img, [])]

    def step(name, img, flips):
        changed = []
        for mem, addr, bit in flips:
            img = img.flip(mem, addr, bit)
            changed.append((mem, addr))
        out.append((name, img, changed))
        return img

    j = int(np.bincount(fixed.famnn1.explain(XT).category).argmax())  # FAMNN1's most frequent winner
    base = img
    parity_bit = {name: lay.field("parity").lsb for name, lay in img.layouts.items() if name in memory.PROTECTED}
    img = step("w parity bit", img, [("famnn1.w", j, parity_bit["famnn1.w"])])
    img = step("label data bit", img, [("famnn2.label", 3, 0)])
    img = step("norm data bit", img, [("famnn2.w", 7, parity_bit["famnn2.w"] - 1)])
    img = step("theta data bit", img, [("famnn1.theta", 0, 4)])
    # Repair: the host writes the words again (a scrub); the decisions are the fault-free ones.
    changed = sorted({(m, a) for _, _, ch in out for m, a in ch})
    out.append(("scrub", base, changed))
    img = base
    img = step("every famnn1 label", img, [("famnn1.label", a, 1) for a in range(img.count["famnn1"])])
    return out


@pytest.mark.parametrize(("parallel", "capacity"), [(1, (8, 40)), (4, (16, 64)), ("all", (8, 40))])
def test_injected_errors_give_the_integer_models_decisions_flags_and_count(fixed, nav_codes, parallel, capacity):
    XT, XO = top_inputs(fixed, nav_codes, k=40)
    plan = phases(fixed, capacity, XT)
    dut = FamnnNav(fixed=fixed, parallel=parallel, seed=SEED, capacity=capacity, parity=True)
    codec = RowCodec(fixed.spec)
    got = []

    async def tb(ctx):
        for name, img, changed in plan:
            for mem, addr in changed:
                c, kind = mem.split(".")
                await host_write(ctx, dut, NETS[c], TARGET[kind], addr, img.words[mem][addr])
            for mem, addr in changed:
                c, kind = mem.split(".")
                assert await host_read(ctx, dut, NETS[c], TARGET[kind], addr) == img.words[mem][addr], (name, mem)
            fields = [*codec.signals(dut.o.payload), dut.o.payload.parity_error]
            out = await streams.transfer(ctx, dut, streams.payloads(xt=XT, xo=XO), fields=fields)
            got.append((np.array(out.rows, dtype=np.int64), ctx.get(dut.parity_error), ctx.get(dut.parity_errors)))

    sim = Simulator(dut)
    sim.add_clock(streams.CLOCK_PERIOD_S)
    sim.add_testbench(tb)
    sim.run()

    n = len(XT)
    noise = LFSRNoise(seed=SEED, bits=fixed.spec.noise_bits).draw_ints(n * len(plan))
    count = 0
    for k, ((name, img, _), (rows, flag, errors)) in enumerate(zip(plan, got)):
        want = expected_rows(img.fixed(), XT, XO, SEED, n_int=noise[k * n : (k + 1) * n])
        np.testing.assert_array_equal(rows[:, :-1], want, err_msg=name)
        assert (rows[:, -1] == img.parity_error()).all(), name
        count += n * img.parity_error()
        assert (flag, errors) == (int(count > 0), count), name
    # The phases did what they say: some decisions changed by an exclusion, the scrub restored them.
    assert [img.parity_error() for _, img, _ in plan] == [False, True, True, True, True, False, True]
    assert not np.array_equal(got[1][0], got[0][0])
    np.testing.assert_array_equal(got[-1][0][:, 1], 0)  # every FAMNN1 category excluded: class 0


def test_the_boot_words_carry_their_parity_and_the_flag_is_low(fixed, nav_codes):
    capacity = (8, 40)
    dut = FamnnNav(fixed=fixed, parallel=4, seed=SEED, capacity=capacity, parity=True)
    img = memory.image(fixed, capacity=capacity, parity=True)
    got = {}

    async def tb(ctx):
        for c, net in NETS.items():
            for kind in ("w", "label", "theta"):
                mem = f"{c}.{kind}"
                got[mem] = [await host_read(ctx, dut, net, TARGET[kind], a) for a in range(len(img.words[mem]))]
        got["status"] = (ctx.get(dut.parity_error), ctx.get(dut.parity_errors))

    sim = Simulator(dut)
    sim.add_clock(streams.CLOCK_PERIOD_S)
    sim.add_testbench(tb)
    sim.run()
    assert got.pop("status") == (0, 0)
    assert got == {k: v for k, v in img.words.items() if k in memory.PROTECTED}


def test_without_parity_the_ports_are_unchanged(fixed):
    plain, prot = FamnnNav(fixed=fixed, parallel=4), FamnnNav(fixed=fixed, parallel=4, parity=True)
    assert "parity_error" not in plain.signature.members and "inject" not in plain.wr.payload.shape().members
    assert "parity_error" not in plain.o.payload.shape().members
    assert prot.o.payload.shape()["parity_error"].width == 1 and "inject" in prot.wr.payload.shape().members
    assert len(prot.rdata.payload) == len(plain.rdata.payload) + 1  # a W word with its parity bit


@pytest.mark.parametrize(
    ("kw", "error", "message"),
    [
        ({"parity": 1}, TypeError, "FamnnNav parity must be a bool, not 1"),
        (
            {"parity": True, "learn": True, "parallel": 1},
            ValueError,
            "FamnnNav parity and learn exclude each other: the learner does not generate parity yet",
        ),
    ],
)
def test_famnn_nav_refuses_a_bad_parity(fixed, kw, error, message):
    with pytest.raises(error) as e:
        FamnnNav(fixed=fixed, **kw)
    assert str(e.value) == message


def test_a_classifier_refuses_parity_without_its_host_port(fixed):
    with pytest.raises(TypeError) as e:
        FAMNNClassifier(spec=fixed.spec, net=fixed.famnn1, n_classes=S.N_TARGET_CLASSES, parallel=1, parity="yes")
    assert str(e.value) == "FAMNNClassifier parity must be a bool, not 'yes'"
    with pytest.raises(ValueError) as e:
        FAMNNClassifier(spec=fixed.spec, net=fixed.famnn1, n_classes=S.N_TARGET_CLASSES, parallel=1, parity=True)
    assert str(e.value) == (
        "FAMNNClassifier parity needs host=True: the words are written with their parity bit by the "
        "host port (the learner does not generate parity)"
    )
