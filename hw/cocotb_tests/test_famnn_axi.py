"""famnn_axi under cocotbext-axi: AxiLiteMaster on ``s_axi``, AxiStreamSource on ``s_axis``,
AxiStreamSink on ``m_axis``; every decision checked against the fixed-point model.

Started by tests/hw/test_axi.py through :mod:`famnn.hw.cosim`. It reads ``FAMNN_AXI_DESC``
(famnn_axi.json), ``FAMNN_FIXED`` (the integer model), ``FAMNN_AXI_REGS`` (the generated
famnn_axi_regs.py, the driver's offsets), ``FAMNN_VECTORS`` (an .npz with ``nav_xt``/``nav_xo``
and ``random_xt``/``random_xo`` codes), ``FAMNN_AXI_COUNT`` (observations to stream),
``FAMNN_FIXED_B`` (a second integer model of the same spec, loaded over the memory window) and
``FAMNN_AXI_LOAD_COUNT`` (observations decided with it), ``FAMNN_AXI_PARITY_COUNT`` (observations
per phase of :func:`parity_upset_and_scrub`, on a core built with parity).
"""

from __future__ import annotations

import json
import logging
import os
import random
from pathlib import Path

import cocotb
import numpy as np
from cocotb.clock import Clock
from cocotb.task import bridge, resume
from cocotb.triggers import ClockCycles, ReadOnly, RisingEdge
from cocotbext.axi import (
    AxiLiteBus,
    AxiLiteMaster,
    AxiResp,
    AxiStreamBus,
    AxiStreamFrame,
    AxiStreamSink,
    AxiStreamSource,
)

from famnn.hw.axi import AxiPacking, spec_id
from famnn.hw.cocotb_tests.common import load_fixed
from famnn.hw.driver import FamnnCore, load_regs
from famnn.hw.reference import RowCodec, expected_rows
from famnn.model import memory
from famnn.model.fixed import FixedModel
from famnn.model.learning import FixedLearner
from famnn.model.noise import LFSRNoise

REGS = load_regs(os.environ["FAMNN_AXI_REGS"]) if "FAMNN_AXI_REGS" in os.environ else None


def random_pause(seed, p):
    rng = random.Random(seed)
    while True:
        yield rng.random() < p


class AxiTB:
    """Clock, aresetn and the three cocotbext-axi drivers of a famnn_axi instance."""

    def __init__(self, dut):
        self.dut = dut
        self.desc = json.loads(Path(os.environ["FAMNN_AXI_DESC"]).read_text())
        self.fixed = load_fixed()
        self.packing = AxiPacking(self.fixed.spec)
        # Drive aresetn before the first rising edge: on Icarus an undriven input is Z, and a
        # sampled X reset makes the registers X (Verilator has no X).
        dut.aresetn.value = 0
        dut.s_axis_tvalid.value = 0
        dut.m_axis_tready.value = 0
        Clock(dut.aclk, 10, unit="ns").start(start_high=False)
        kw = dict(reset_active_level=False)
        self.axil = AxiLiteMaster(AxiLiteBus.from_prefix(dut, "s_axi"), dut.aclk, dut.aresetn, **kw)
        # No tkeep: byte_size = the whole tdata gives one int per beat.
        ob, db = 8 * self.packing.obs_bytes, 8 * self.packing.dec_bytes
        self.source = AxiStreamSource(
            AxiStreamBus.from_prefix(dut, "s_axis"), dut.aclk, dut.aresetn, byte_size=ob, **kw
        )
        self.sink = AxiStreamSink(AxiStreamBus.from_prefix(dut, "m_axis"), dut.aclk, dut.aresetn, byte_size=db, **kw)
        for d in (self.axil.write_if, self.axil.read_if, self.source, self.sink):
            d.log.setLevel(logging.WARNING)

    def gaps(self, *, idle: float, backpressure: float, seed: int):
        """Random gaps in tvalid (source pauses) and tready (sink pauses); 0 clears them."""
        for drv, p, s in ((self.source, idle, seed), (self.sink, backpressure, seed + 1)):
            drv.set_pause_generator(random_pause(s, p) if p else None)
            if not p:
                drv.pause = False  # set_pause_generator(None) leaves .pause as it was

    async def reset(self, cycles: int = 5):
        self.dut.aresetn.value = 0
        await ClockCycles(self.dut.aclk, cycles)
        self.dut.aresetn.value = 1
        await ClockCycles(self.dut.aclk, 3)

    async def read(self, name: str) -> int:
        r = await self.axil.read(REGS.OFFSETS[name], 4)
        assert r.resp == AxiResp.OKAY, f"read {name}: {r.resp}"
        return int.from_bytes(r.data, "little")

    async def write(self, name: str, value: int):
        r = await self.axil.write(REGS.OFFSETS[name], int(value).to_bytes(4, "little"))
        assert r.resp == AxiResp.OKAY, f"write {name}: {r.resp}"

    async def stream(self, XT, XO, *, seed: int, saturate: float = 0.0, max_episode: int = 40):
        """Send XT, XO as episodes of random length (with some codes replaced by values above Q, at the
        rate ``saturate``), collect the decisions and check the episode boundaries (tlast). Returns the
        decision rows, the observations with a saturated code, the episodes, and the codes the core
        decides on (the sent ones clamped to Q)."""
        rng = np.random.default_rng(seed)
        spec = self.fixed.spec
        sent_xt, sent_xo = XT.astype(np.int64).copy(), XO.astype(np.int64).copy()
        # Saturation: some codes replaced by values above Q, which the core clamps to Q.
        top = 1 << (8 * self.packing.code_bytes)
        if top <= spec.q_max + 1:  # a field of n bits: nothing can saturate
            saturate = 0.0
        hit = rng.random(sent_xt.shape + (2,)) < saturate
        big = rng.integers(spec.q_max + 1, max(top, spec.q_max + 2), sent_xt.shape + (2,))
        sent_xt = np.where(hit[..., 0], big[..., 0], sent_xt)
        sent_xo = np.where(hit[..., 1], big[..., 1], sent_xo)
        n_sat = int(hit.any(axis=(1, 2)).sum())
        lengths, total = [], 0
        while total < len(XT):
            k = int(min(rng.integers(1, max_episode + 1), len(XT) - total))
            lengths.append(k)
            total += k
        starts = np.cumsum([0] + lengths)
        words = [self.packing.pack_observation(a, b) for a, b in zip(sent_xt, sent_xo)]

        async def send():
            for s, k in zip(starts, lengths):
                await self.source.send(AxiStreamFrame(words[s : s + k]))

        sender = cocotb.start_soon(send())
        got = []
        for e, k in enumerate(lengths):
            frame = await self.sink.recv()
            assert len(frame.tdata) == k, f"episode {e}: {k} observations, {len(frame.tdata)} decisions (tlast moved)"
            got += [self.packing.unpack_decision(w) for w in frame.tdata]
        await sender
        codec = RowCodec(spec)
        rows = np.array([[d[c] for c in codec.columns] for d in got], dtype=np.int64)
        Q = spec.q_max
        return rows, n_sat, len(lengths), np.minimum(sent_xt, Q), np.minimum(sent_xo, Q)


def vectors(count: int):
    z = np.load(os.environ["FAMNN_VECTORS"])
    XT = np.concatenate([z["nav_xt"], z["random_xt"]])[:count]
    XO = np.concatenate([z["nav_xo"], z["random_xo"]])[:count]
    return XT, XO


@cocotb.test(timeout_time=200, timeout_unit="us")
async def reset_holds_tready_low(dut):
    """Outputs are 0/1 from the first cycle; s_axis_tready is 0 while aresetn is low, and a master
    that holds tvalid high through the reset has nothing taken (no decision comes out)."""
    tb = AxiTB(dut)
    dut.s_axis_tvalid.value = 1
    dut.s_axis_tdata.value = 0
    dut.s_axis_tlast.value = 1
    dut.m_axis_tready.value = 1
    for _ in range(10):
        await RisingEdge(dut.aclk)
        await ReadOnly()
        for name in ("s_axis_tready", "m_axis_tvalid", "s_axi_awready", "s_axi_bvalid", "s_axi_rvalid"):
            v = getattr(dut, name).value
            assert v.is_resolvable, f"{name} is {v} during reset"
        assert int(dut.s_axis_tready.value) == 0, "s_axis_tready must be 0 while aresetn is low"
        assert int(dut.m_axis_tvalid.value) == 0
    await RisingEdge(dut.aclk)
    dut.s_axis_tvalid.value = 0
    dut.aresetn.value = 1
    await ClockCycles(dut.aclk, tb.desc["latency_cycles"] + 10)
    assert int(dut.m_axis_tvalid.value) == 0, "an observation offered during reset came out"
    assert int(dut.s_axis_tready.value) == 1


@cocotb.test(timeout_time=500, timeout_unit="us")
async def registers(dut):
    """ID, VERSION, SPEC_ID, CONFIG and SEED read as built; SEED is read-write; read-only registers
    ignore writes; the reserved offsets and unmapped addresses answer SLVERR."""
    tb = AxiTB(dut)
    await tb.reset()
    assert await tb.read("ID") == 0x46414D4E
    assert await tb.read("VERSION") == 1 << 16 | 3
    assert await tb.read("SPEC_ID") == spec_id(tb.fixed.spec)
    config = await tb.read("CONFIG")
    par = tb.desc["parallel"]
    assert config == tb.fixed.spec.n | par["famnn1"] << 8 | par["famnn2"] << 16 | tb.desc["interval_cycles"] << 24
    assert await tb.read("SEED") == tb.desc["lfsr_seed"]
    await tb.write("SEED", 0xBEEF)
    assert await tb.read("SEED") == 0xBEEF
    await tb.axil.write(REGS.OFFSETS["SEED"] + 1, b"\x12")  # one byte lane
    assert await tb.read("SEED") == 0x12EF
    await tb.write("ID", 0)
    assert await tb.read("ID") == 0x46414D4E
    assert await tb.read("CTRL") == 0  # soft_reset is a pulse and reads 0
    for name in ("DECISIONS", "UNFAMILIAR_T", "UNFAMILIAR_O", "SATURATED"):
        assert await tb.read(name) == 0, name
    assert await tb.read("REFUSED") == 0  # nothing learnt yet (and nothing ever without learn mode)
    assert await tb.read("FEATURES") == int(tb.desc["learn"]) | int(tb.desc["parity"]) << 1
    assert (await tb.read("PARITY"), await tb.read("PARITY_ERRORS")) == (0, 0)
    f1, f2 = tb.fixed.famnn1.n_categories, tb.fixed.famnn2.n_categories
    assert await tb.read("COMMITTED") == f1 | f2 << 16
    c1, c2 = tb.desc["capacity"]
    assert await tb.read("CAPACITY") == c1 | c2 << 16
    assert await tb.read("MEM_STATUS") == tb.desc["memory_word_bits"] << 8  # not busy
    base, slices, _ = REGS.MEMORIES["MEM_DATA"]
    for k in range(slices):  # the slices are plain read-write registers between commands
        await tb.axil.write(base + 4 * k, (0x01020304 * (k + 1)).to_bytes(4, "little"))
    for k in range(slices):
        assert int.from_bytes((await tb.axil.read(base + 4 * k, 4)).data, "little") == 0x01020304 * (k + 1)
    # MEM_CMD = 3: FAMNN1's threshold written (with its own value) and read back into the slices:
    # its bits, with the parity bit above them in a core built with parity.
    theta = tb.fixed.famnn1.theta
    stored = memory.image(tb.fixed, capacity=tuple(tb.desc["capacity"]), parity=tb.desc["parity"])
    stored = stored.words["famnn1.theta"][0]
    await tb.write("MEM_SEL", 2 << 16)  # net 0, target 2 (theta)
    await tb.axil.write(base, int(theta).to_bytes(4, "little"))
    for k in range(1, slices):
        await tb.axil.write(base + 4 * k, b"\xff\xff\xff\xff")
    await tb.write("MEM_CMD", 3)
    while await tb.read("MEM_STATUS") & 1:
        pass
    got = [int.from_bytes((await tb.axil.read(base + 4 * k, 4)).data, "little") for k in range(slices)]
    assert got == [stored] + [0] * (slices - 1), got  # the threshold's word, 0 above it
    if not tb.desc["parity"]:  # MEM_CMD.inject is ignored: the word reads back as written
        await tb.write("MEM_CMD", 0b111)
        while await tb.read("MEM_STATUS") & 1:
            pass
        assert int.from_bytes((await tb.axil.read(base, 4)).data, "little") == theta
        assert (await tb.read("PARITY"), await tb.read("PARITY_ERRORS")) == (0, 0)
    for addr in (base + 4 * slices, 0xFFC, 0x01C, 0x04C):  # past the slices, and holes: not decoded
        r = await tb.axil.read(addr, 4)
        assert r.resp == AxiResp.SLVERR and bytes(r.data) == b"\0\0\0\0", (hex(addr), r)
        w = await tb.axil.write(addr, b"\1\2\3\4")
        assert w.resp == AxiResp.SLVERR, (hex(addr), w)


@cocotb.test(timeout_time=1, timeout_unit="sec")
async def stream_with_gaps(dut):
    """FAMNN_AXI_COUNT observations (navigation codes, then random codes, some saturated) in
    episodes of random length, with random gaps in tvalid and tready: every decision bit-exact,
    tlast on the last decision of each episode, and the counters."""
    tb = AxiTB(dut)
    await tb.reset()
    count = int(os.environ.get("FAMNN_AXI_COUNT", "1000"))
    XT, XO = vectors(count)
    seed = tb.desc["lfsr_seed"]
    mixes = [(0.0, 0.0), (0.3, 0.3), (0.1, 0.6), (0.6, 0.1)]
    step = -(-len(XT) // len(mixes))
    for k, (idle, bp) in enumerate(mixes):
        part = slice(k * step, (k + 1) * step)
        xt, xo = XT[part], XO[part]
        if not len(xt):
            continue
        await tb.write("CTRL", 1)  # soft reset: counters cleared, LFSR from SEED
        tb.gaps(idle=idle, backpressure=bp, seed=10 + k)
        t0 = cocotb.utils.get_sim_time("ns")
        rows, n_sat, episodes, used_xt, used_xo = await tb.stream(xt, xo, seed=k, saturate=0.05)
        cycles = (cocotb.utils.get_sim_time("ns") - t0) // 10
        assert n_sat == 0 or (used_xt != xt).any() or (used_xo != xo).any()
        want = expected_rows(tb.fixed, used_xt, used_xo, seed)
        bad = np.flatnonzero((rows != want).any(axis=1))
        assert not len(bad), f"mix {k}: decision {bad[0]} got {rows[bad[0]].tolist()}, want {want[bad[0]].tolist()}"
        counters = {n: await tb.read(n) for n in ("DECISIONS", "UNFAMILIAR_T", "UNFAMILIAR_O", "SATURATED")}
        cols = RowCodec(tb.fixed.spec).columns
        assert counters == {
            "DECISIONS": len(xt),
            "UNFAMILIAR_T": int(want[:, cols.index("unfamiliar_t")].sum()),
            "UNFAMILIAR_O": int(want[:, cols.index("unfamiliar_o")].sum()),
            "SATURATED": n_sat,
        }, counters
        dut._log.info(
            f"idle {idle}, back-pressure {bp}: {len(xt)} decisions bit-exact in {episodes} episodes, {cycles} cycles, "
            f"{n_sat} saturated observations"
        )
    tb.gaps(idle=0, backpressure=0, seed=0)


@cocotb.test(timeout_time=20, timeout_unit="ms")
async def seed_and_soft_reset(dut):
    """A SEED written and a soft reset: the noise restarts from the new seed; decisions in flight
    are dropped and the counters cleared."""
    tb = AxiTB(dut)
    await tb.reset()
    XT, XO = vectors(40)
    tb.sink.pause = True  # the decisions stay inside the core
    await tb.source.send(AxiStreamFrame([tb.packing.pack_observation(a, b) for a, b in zip(XT[:5], XO[:5])]))
    await tb.source.wait()  # all five taken
    await tb.write("SEED", 0x1357)
    await tb.write("CTRL", 1)
    tb.sink.pause = False
    await ClockCycles(dut.aclk, tb.desc["latency_cycles"] + 20)
    assert tb.sink.empty(), "a decision in flight came out after the soft reset"
    assert await tb.read("DECISIONS") == 0
    rows, _, _, _, _ = await tb.stream(XT[5:], XO[5:], seed=3)
    np.testing.assert_array_equal(rows, expected_rows(tb.fixed, XT[5:], XO[5:], 0x1357))


@cocotb.test(timeout_time=20, timeout_unit="ms")
async def stalled_sink_holds_the_window_and_soft_reset_ends_it(dut):
    """With m_axis stalled, the core's FIFO full and an observation waiting, a window read stays
    busy (the core is never quiet); a soft reset drops it (busy falls) and the window works again."""
    tb = AxiTB(dut)
    await tb.reset()
    XT, XO = vectors(tb.desc["credits"] + 4)
    tb.sink.pause = True
    await tb.source.send(AxiStreamFrame([tb.packing.pack_observation(a, b) for a, b in zip(XT, XO)]))
    await ClockCycles(dut.aclk, tb.desc["latency_cycles"] + tb.desc["credits"] * tb.desc["interval_cycles"] + 20)
    await tb.write("MEM_SEL", 2 << 16)
    await tb.write("MEM_CMD", 2)
    await ClockCycles(dut.aclk, 200)
    assert await tb.read("MEM_STATUS") & 1, "the read was taken while decisions were stuck in the core"
    await tb.write("CTRL", 1)
    assert not await tb.read("MEM_STATUS") & 1, "a soft reset must end the access"
    tb.sink.pause = False
    await tb.source.wait()  # the rest of the frame, taken after the soft reset
    await ClockCycles(dut.aclk, tb.desc["latency_cycles"] + 8 * tb.desc["interval_cycles"])
    tb.sink.clear()  # their decisions, which end the frame
    core = FamnnCore(CocotbTransport(tb), REGS, spec=tb.fixed.spec)
    assert await bridge(core.read_word)("famnn1.theta", 0) == tb.fixed.famnn1.theta


class CocotbTransport:
    """famnn.hw.driver's Transport over cocotbext-axi; call it only from a ``bridge``d function."""

    def __init__(self, tb: AxiTB):
        self.tb = tb

    def read32(self, offset):
        return resume(self.tb.axil.read_dword)(offset)

    def write32(self, offset, value):
        resume(self.tb.axil.write_dword)(offset, value)

    def stream(self, words, *, beat_bytes):
        async def go():
            await self.tb.source.send(AxiStreamFrame(list(words)))
            return list((await self.tb.sink.recv()).tdata)

        return resume(go)()


@cocotb.test(timeout_time=20, timeout_unit="ms")
async def driver_over_cocotb(dut):
    """FamnnCore, plain blocking host code, runs unchanged against the simulation."""
    tb = AxiTB(dut)
    tb.gaps(idle=0.3, backpressure=0.3, seed=5)
    await tb.reset()
    XT, XO = vectors(30)
    fixed = tb.fixed

    def host_program():
        core = FamnnCore(CocotbTransport(tb), REGS, spec=fixed.spec)
        core.check()
        core.soft_reset(seed=0x2468)
        got = [core.decide(XT[0], XO[0])] + core.decide_many(XT[1:], XO[1:])
        st = core.status()
        return got, st

    got, st = await bridge(host_program)()
    cols = RowCodec(fixed.spec).columns
    rows = np.array([[d[c] for c in cols] for d in got])
    np.testing.assert_array_equal(rows, expected_rows(fixed, XT, XO, 0x2468))
    assert st["decisions"] == len(XT) and st["seed"] == 0x2468 and st["version"] == (1, 3), st
    assert st["committed"] == (fixed.famnn1.n_categories, fixed.famnn2.n_categories), st
    assert st["refused"] == (0, 0) and st["capacity"] == tuple(tb.desc["capacity"]), st
    assert st["learn_mode"] is False and st["parity_mode"] is tb.desc["parity"], st
    assert st["parity_error"] is False and st["parity_errors"] == 0, st
    assert st["n"] == fixed.spec.n and st["spec_id"] == spec_id(fixed.spec), st


def load_fixed_b() -> FixedModel:
    return FixedModel.from_dict(json.loads(Path(os.environ["FAMNN_FIXED_B"]).read_text()))


@cocotb.test(timeout_time=1, timeout_unit="sec")
async def load_a_model_and_read_it_back(dut):
    """A core built with model A: FamnnCore.load(B) over the memory window, then every word of the
    FAMNN1 and FAMNN2 memories and of NN3's tables read back equals B's image, COMMITTED has B's counts, and
    FAMNN_AXI_LOAD_COUNT observations (with gaps and back-pressure) are decided bit-exact as B
    decides them, where A decides some of them otherwise."""
    tb = AxiTB(dut)
    await tb.reset()
    a, b = tb.fixed, load_fixed_b()
    # Random codes: A and B (trained on the same situations) decide a quarter of them apart, a
    # recorded navigation trace only one in twenty.
    count = int(os.environ.get("FAMNN_AXI_LOAD_COUNT", "200"))
    z = np.load(os.environ["FAMNN_VECTORS"])
    XT, XO = z["random_xt"][:count], z["random_xo"][:count]
    assert len(XT) == count, f"FAMNN_VECTORS holds {len(XT)} random vectors, not {count}"
    seed = tb.desc["lfsr_seed"]
    differ = int((expected_rows(a, XT, XO, seed) != expected_rows(b, XT, XO, seed)).any(axis=1).sum())
    assert differ > 0, "models A and B decide these observations alike: the test could not fail"

    core = FamnnCore(CocotbTransport(tb), REGS, spec=b.spec)
    await bridge(core.check)()
    t0 = cocotb.utils.get_sim_time("ns")
    await bridge(core.load)(b)
    t1 = cocotb.utils.get_sim_time("ns")
    back = await bridge(core.read_memories)()
    t2 = cocotb.utils.get_sim_time("ns")
    st = await bridge(core.status)()
    load_cycles, read_cycles = (t1 - t0) // 10, (t2 - t1) // 10
    img = memory.image(b, capacity=tuple(tb.desc["capacity"]))
    names = [f"{c}.{t}" for c, _ in memory.CLASSIFIERS for t in ("w", "label", "theta")] + ["nn3.u", "nn3.v"]
    assert img.words["nn3.u"] != memory.image(a).words["nn3.u"], "A and B share NN3: its load is not tested"
    for name in names:
        bad = [k for k, (g, w) in enumerate(zip(back[name], img.words[name])) if g != w]
        assert len(back[name]) == len(img.words[name]) and not bad, f"{name}[{bad[:1]}] read back wrong"
    assert back["count"] == img.count, back["count"]
    assert st["committed"] == (img.count["famnn1"], img.count["famnn2"]), st
    words = sum(len(v) for k, v in back.items() if k != "count") + 2
    await tb.write("CTRL", 1)  # the LFSR from SEED again; the memories keep B
    tb.gaps(idle=0.3, backpressure=0.3, seed=21)
    rows, _, episodes, _, _ = await tb.stream(XT, XO, seed=4)
    tb.gaps(idle=0, backpressure=0, seed=0)
    want = expected_rows(b, XT, XO, seed)
    bad = np.flatnonzero((rows != want).any(axis=1))
    assert not len(bad), f"decision {bad[0]} got {rows[bad[0]].tolist()}, want B's {want[bad[0]].tolist()}"
    await bridge(core.load)(a)  # the core as built again, for the tests after this one
    dut._log.info(
        f"loaded {words} words in {load_cycles} cycles, read them back in {read_cycles} cycles; "
        f"{len(XT)} decisions of the loaded model bit-exact ({differ} differ from the built one) in {episodes} episodes"
    )


@cocotb.test(timeout_time=1, timeout_unit="sec")
async def window_write_takes_effect_between_decisions(dut):
    """A write of FAMNN1's count (1: every target is its first category's class) while observations
    stream at full rate: the decisions are those of the old memories up to one decision and of the
    new from the next on, never a mix; a read of a word in the stream changes no decision."""
    tb = AxiTB(dut)
    await tb.reset()
    # Enough observations that the stream outlasts 20 intervals, a read and a write (~300 cycles).
    XT, XO = vectors(40 + 400 // tb.desc["interval_cycles"])
    seed = tb.desc["lfsr_seed"]
    fixed = tb.fixed
    img = memory.image(fixed, capacity=tuple(tb.desc["capacity"]))
    one = img.copy()
    one.count["famnn1"] = 1
    old, new = expected_rows(fixed, XT, XO, seed), expected_rows(one.fixed(), XT, XO, seed)
    assert (old != new).any(axis=1).sum() > len(XT) // 4, "the change must show in the decisions"
    core = FamnnCore(CocotbTransport(tb), REGS, spec=fixed.spec)
    words = [tb.packing.pack_observation(a, b) for a, b in zip(XT, XO)]

    async def frames():
        await tb.source.send(AxiStreamFrame(words))
        return [tb.packing.unpack_decision(w) for w in (await tb.sink.recv()).tdata]

    cols = RowCodec(fixed.spec).columns
    got = cocotb.start_soon(frames())
    await ClockCycles(dut.aclk, 20 * tb.desc["interval_cycles"])
    read_back = await bridge(lambda: core.read_word("famnn2.w", 3))()
    assert read_back == img.words["famnn2.w"][3]
    await bridge(lambda: core.write_word("famnn1.count", 0, 1))()
    rows = np.array([[d[c] for c in cols] for d in await got])
    is_old, is_new = (rows == old).all(axis=1), (rows == new).all(axis=1)
    k = int(np.argmin(is_old)) if not is_old.all() else len(rows)
    assert 0 < k < len(rows), f"the write took effect at decision {k} of {len(rows)}"
    assert is_old[:k].all() and is_new[k:].all(), f"decisions {np.flatnonzero(~(is_old | is_new))} are a mix"
    await bridge(lambda: core.write_word("famnn1.count", 0, img.count["famnn1"]))()
    dut._log.info(f"FAMNN1's count written during a stream: decisions 0..{k - 1} old, {k}.. new")


@cocotb.test(timeout_time=1, timeout_unit="sec")
async def learn_over_axi(dut):
    """A core built with learn mode (run by tests/hw/test_axi.py on that build only): FEATURES says
    so; FamnnCore.learn presents samples to FAMNN1 and FAMNN2 (random codes and classes, until
    FAMNN1's memory is full, and labels out of range) and every result (category, created,
    refused, committed) equals FixedLearner's; REFUSED counts the refusals; every memory word
    read back equals the learnt model's image; a frame that mixes decisions and a learn command
    comes back in order, the decisions after the command decided with what it learnt."""
    tb = AxiTB(dut)
    await tb.reset()
    assert tb.desc["learn"], "run learn_over_axi on a famnn_axi built with learn=True"
    assert await tb.read("FEATURES") == 1
    fixed, spec = tb.fixed, tb.fixed.spec
    cap = tuple(tb.desc["capacity"])
    ref = FixedLearner(fixed, capacity=cap)
    core = FamnnCore(CocotbTransport(tb), REGS, spec=spec)
    rng = np.random.default_rng(int(os.environ.get("FAMNN_AXI_LEARN_SEED", "3")))
    # Random samples until FAMNN1's memory is full and refuses (with seed 3, at capacity 16, the
    # 23rd fills it); then FAMNN2, and labels out of range (31 and 0), refused before any search.
    n1 = 3 * cap[0]
    samples = [("famnn1", rng.integers(0, spec.q_max + 1, spec.m), int(rng.integers(1, 7))) for _ in range(n1)]
    samples += [("famnn2", rng.integers(0, spec.q_max + 1, spec.m), int(rng.integers(1, 31))) for _ in range(8)]
    samples += [("famnn2", rng.integers(0, spec.q_max + 1, spec.m), 31), ("famnn1", samples[0][1], 0)]
    refused = {"famnn1": 0, "famnn2": 0}
    for k, (c, x, label) in enumerate(samples):
        got = await bridge(core.learn)(c, x, label)
        want = ref.learn(c, x, label)
        assert got == want, f"sample {k} ({c}, label {label}): got {got}, want {want}"
        refused[c] += want.refused
    assert ref.categories("famnn1") == cap[0] and refused["famnn1"] >= 2 and refused["famnn2"] >= 1, refused
    assert await tb.read("REFUSED") == refused["famnn1"] | refused["famnn2"] << 16
    learnt = ref.state()
    img = memory.image(learnt, capacity=cap)
    back = await bridge(core.read_memories)()
    for name in img.words:
        if name in back:
            assert back[name] == img.words[name], f"{name} differs from the learnt model's image"
    assert back["count"] == img.count

    # In order: decisions, a learn command, decisions with what it learnt.
    XT, XO = vectors(12)
    x_new, label_new = rng.integers(0, spec.q_max + 1, spec.m), 2
    ref2 = FixedLearner(learnt, capacity=cap)
    want_learnt = ref2.learn("famnn2", x_new, label_new)
    seed = tb.desc["lfsr_seed"]
    await tb.write("CTRL", 1)  # the LFSR from SEED (CTRL.learn 0 now)
    await tb.write("CTRL", 2)  # CTRL.learn 1
    words = [tb.packing.pack_observation(a, b) for a, b in zip(XT[:6], XO[:6])]
    words.append(tb.packing.pack_observation([0] * spec.m, x_new, learn=2, o_label=label_new))
    words += [tb.packing.pack_observation(a, b) for a, b in zip(XT[6:], XO[6:])]
    tb.gaps(idle=0.3, backpressure=0.3, seed=31)
    await tb.source.send(AxiStreamFrame(words))
    beats = []
    while len(beats) < len(words):
        beats += list((await tb.sink.recv()).tdata)  # the learn result ends a frame when its beat had tlast
    tb.gaps(idle=0, backpressure=0, seed=0)
    results = [tb.packing.unpack_learn_result(w) for w in beats]
    assert len(beats) == len(words), f"{len(words)} beats sent, {len(beats)} came back"
    where = [i for i, r in enumerate(results) if r is not None]
    assert where == [6], f"learn results at {where} of {len(results)} beats, not at 6: {results}"
    r = results[6]
    assert (r["category_o"], r["outcome_o"]) == (want_learnt.category, 0 if not want_learnt.created else 1), r
    cols = RowCodec(spec).columns
    rows = np.array(
        [[d[c] for c in cols] for d in (tb.packing.unpack_decision(w) for i, w in enumerate(beats) if i != 6)]
    )
    # The LFSR advances once per decision, not per learn command: expected_rows over the 12.
    before = expected_rows(learnt, XT, XO, seed)
    after = expected_rows(ref2.state(), XT, XO, seed)
    np.testing.assert_array_equal(rows[:6], before[:6])
    np.testing.assert_array_equal(rows[6:], after[6:])
    dut._log.info(
        f"learnt {len(samples)} samples over AXI as FixedLearner ({refused['famnn1']} + {refused['famnn2']} refused), "
        f"memories read back equal; a learn command in a frame kept its place"
    )


@cocotb.test(timeout_time=1, timeout_unit="sec")
async def reset_in_the_middle_of_learning(dut):
    """A core built with learn mode: a learn command to both classifiers, and aresetn pulled low three
    cycles after its beat is taken, while the learners search. No result comes out; each classifier has
    learnt the sample wholly or not at all (its memory words and count read back equal the model's
    image before the sample or after it); the samples after the reset learn on top, result by result,
    as FixedLearner does from that model."""
    tb = AxiTB(dut)
    await tb.reset()
    assert tb.desc["learn"], "run reset_in_the_middle_of_learning on a famnn_axi built with learn=True"
    fixed, spec = tb.fixed, tb.fixed.spec
    cap = tuple(tb.desc["capacity"])
    core = FamnnCore(CocotbTransport(tb), REGS, spec=spec)
    await bridge(core.load)(fixed)  # the memories outlive a reset: a test before this one may have learnt
    rng = np.random.default_rng(17)
    before = FixedLearner(fixed, capacity=cap)
    for k in range(6):  # a few categories more, so that the searches take several passes
        c, label = ("famnn1", int(rng.integers(1, 7))) if k % 2 else ("famnn2", int(rng.integers(1, 31)))
        x = rng.integers(0, spec.q_max + 1, spec.m)
        got, want = await bridge(core.learn)(c, x, label), before.learn(c, x, label)
        assert got == want, f"sample {k} before the reset ({c}, label {label}): got {got}, want {want}"
    xt, xo = rng.integers(0, spec.q_max + 1, spec.m), rng.integers(0, spec.q_max + 1, spec.m)
    lt, lo = 2, 5
    after = FixedLearner(before.state(), capacity=cap)
    after.learn("famnn1", xt, lt)
    after.learn("famnn2", xo, lo)
    await tb.write("CTRL", 2)  # CTRL.learn
    await tb.source.send(AxiStreamFrame([tb.packing.pack_observation(xt, xo, learn=3, t_label=lt, o_label=lo)]))
    await tb.source.wait()  # the beat is taken
    await ClockCycles(dut.aclk, 3)
    await tb.reset()
    await ClockCycles(dut.aclk, 100)  # longer than any search here: an aborted result would be out by now
    assert tb.sink.empty(), "a result came out of a learn command aborted by the reset"
    back = await bridge(core.read_memories)()
    ref = FixedLearner(before.state(), capacity=cap)
    took = {}
    for c, x, label in (("famnn1", xt, lt), ("famnn2", xo, lo)):
        mine = {n: w for n, w in back.items() if n.startswith(c)}
        mine["count"] = back["count"][c]
        branches = []
        for name, lr in (("not learnt", before), ("learnt", after)):
            img = memory.image(lr.state(), capacity=cap)
            want = {n: w for n, w in img.words.items() if n.startswith(c) and n in back}
            branches.append((name, {**want, "count": img.count[c]}))
        took[c] = next((name for name, want in branches if want == mine), None)
        assert took[c] is not None, f"{c} after the reset is neither the model before the sample nor after it"
        if took[c] == "learnt":
            ref.learn(c, x, label)
    for k in range(6):
        c, label = ("famnn1", int(rng.integers(1, 7))) if k % 2 else ("famnn2", int(rng.integers(1, 31)))
        x = rng.integers(0, spec.q_max + 1, spec.m)
        got, want = await bridge(core.learn)(c, x, label), ref.learn(c, x, label)
        assert got == want, f"sample {k} after the reset ({c}, label {label}): got {got}, want {want}"
    img = memory.image(ref.state(), capacity=cap)
    back = await bridge(core.read_memories)()
    for name in img.words:
        if name in back:
            assert back[name] == img.words[name], f"{name} after the reset differs from FixedLearner's image"
    assert back["count"] == img.count
    dut._log.info(
        f"reset mid-learning: famnn1 {took['famnn1']}, famnn2 {took['famnn2']} (wholly or not at all), "
        f"no result; 6 samples after it as FixedLearner"
    )


@cocotb.test(timeout_time=1, timeout_unit="sec")
async def parity_upset_and_scrub(dut):
    """A core built with parity (run by tests/hw/test_axi.py on that build only): an upset written
    through the window (a data bit of FAMNN1's most frequent winner's weight word flipped, its
    parity bit left, with FamnnCore.write_word(inject=True)) reads back as the upset word; every
    decision of a stream (with gaps and back-pressure), its flags bit 4 included, is the integer
    model's of the upset image (the category left out of the choice); PARITY and PARITY_ERRORS
    count them. After a scrub (the word rewritten without inject) the decisions are the fault-free
    model's and unmarked, PARITY stays 1 and PARITY_ERRORS does not move (sticky); a soft reset
    clears both."""
    tb = AxiTB(dut)
    await tb.reset()
    assert tb.desc["parity"], "run parity_upset_and_scrub on a famnn_axi built with parity=True"
    fixed = tb.fixed
    n = int(os.environ.get("FAMNN_AXI_PARITY_COUNT", "100"))
    XT, XO = vectors(n)
    assert len(XT) == n, f"FAMNN_VECTORS holds {len(XT)} vectors, not {n}"
    cap = tuple(tb.desc["capacity"])
    img = memory.image(fixed, capacity=cap, parity=True)
    assert not img.parity_error()
    j = int(np.bincount(fixed.famnn1.explain(XT).category).argmax())  # FAMNN1's most frequent winner
    upset = img.flip("famnn1.w", j, 0)  # bit 0 of weight 0; the parity bit is left as it was
    assert upset.failing()["famnn1.w"] == [j] and upset.parity_error()
    seed = tb.desc["lfsr_seed"]
    noise = LFSRNoise(seed=seed, bits=fixed.spec.noise_bits).draw_ints(2 * n)
    want_upset = expected_rows(upset.fixed(), XT, XO, seed, n_int=noise[:n])
    want_clean = expected_rows(fixed, XT, XO, seed, n_int=noise[n:])
    differ = int((want_upset != expected_rows(fixed, XT, XO, seed, n_int=noise[:n])).any(axis=1).sum())
    assert differ > 0, "the upset changes no decision: the test could not fail"
    core = FamnnCore(CocotbTransport(tb), REGS, spec=fixed.spec)
    cols = RowCodec(fixed.spec).columns

    async def decide(tag):
        tb.gaps(idle=0.2, backpressure=0.2, seed=tag)
        await tb.source.send(AxiStreamFrame([tb.packing.pack_observation(a, b) for a, b in zip(XT, XO)]))
        got = [tb.packing.unpack_decision(w) for w in (await tb.sink.recv()).tdata]
        tb.gaps(idle=0, backpressure=0, seed=0)
        return np.array([[d[c] for c in cols] for d in got]), np.array([d["parity_error"] for d in got])

    word = upset.words["famnn1.w"][j]
    await bridge(lambda: core.write_word("famnn1.w", j, word, inject=bool(memory.parity(word))))()
    assert await bridge(lambda: core.read_word("famnn1.w", j))() == word
    await tb.write("CTRL", 1)  # the LFSR from SEED, the parity status cleared
    assert (await tb.read("PARITY"), await tb.read("PARITY_ERRORS")) == (0, 0)
    rows, flags = await decide(41)
    bad = np.flatnonzero((rows != want_upset).any(axis=1))
    assert not len(bad), f"upset: decision {bad[0]} got {rows[bad[0]].tolist()}, want {want_upset[bad[0]].tolist()}"
    assert flags.all(), f"upset: decisions {np.flatnonzero(flags == 0)[:5].tolist()} not marked parity_error"
    assert (await tb.read("PARITY"), await tb.read("PARITY_ERRORS")) == (1, n)
    st = await bridge(core.status)()
    assert (st["parity_mode"], st["parity_error"], st["parity_errors"]) == (True, True, n), st

    clean = img.words["famnn1.w"][j]
    await bridge(lambda: core.write_word("famnn1.w", j, clean))()  # the scrub
    assert await bridge(lambda: core.read_word("famnn1.w", j))() == clean
    rows, flags = await decide(43)
    bad = np.flatnonzero((rows != want_clean).any(axis=1))
    assert not len(bad), f"scrubbed: decision {bad[0]} got {rows[bad[0]].tolist()}, want {want_clean[bad[0]].tolist()}"
    assert not flags.any(), f"scrubbed: decisions {np.flatnonzero(flags)[:5].tolist()} marked parity_error"
    assert (await tb.read("PARITY"), await tb.read("PARITY_ERRORS")) == (1, n), "sticky until a soft reset"
    await tb.write("CTRL", 1)
    assert (await tb.read("PARITY"), await tb.read("PARITY_ERRORS")) == (0, 0)
    dut._log.info(
        f"parity: {n} decisions of the upset image bit-exact and marked ({differ} differ from the fault-free "
        f"model), {n} after the scrub bit-exact and unmarked; PARITY_ERRORS {n}, cleared by soft reset"
    )
