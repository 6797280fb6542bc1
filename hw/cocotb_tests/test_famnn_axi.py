"""famnn_axi under cocotbext-axi: AxiLiteMaster on ``s_axi``, AxiStreamSource on ``s_axis``,
AxiStreamSink on ``m_axis``; every decision checked against the fixed-point model.

Started by tests/hw/test_axi.py through :mod:`famnn.hw.cosim`. It reads ``FAMNN_AXI_DESC``
(famnn_axi.json), ``FAMNN_FIXED`` (the integer model), ``FAMNN_AXI_REGS`` (the generated
famnn_axi_regs.py, the driver's offsets), ``FAMNN_VECTORS`` (an .npz with ``nav_xt``/``nav_xo``
and ``random_xt``/``random_xo`` codes) and ``FAMNN_AXI_COUNT`` (observations to stream).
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
    assert await tb.read("VERSION") == 1 << 16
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
    for addr in (0x030, 0x034, 0x800, 0xFFC):  # REFUSED, COMMITTED, memory window: reserved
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
    assert st["decisions"] == len(XT) and st["seed"] == 0x2468 and st["version"] == (1, 0), st
    assert st["n"] == fixed.spec.n and st["spec_id"] == spec_id(fixed.spec), st
