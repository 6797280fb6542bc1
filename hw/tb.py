"""A cocotb testbench for the generated ``famnn_nav`` Verilog.

The pieces follow the usual shape of a cocotb verification environment:

* :class:`PayloadCodec` packs and unpacks the stream payloads from the bit
  fields that ``famnn verilog`` writes into ``famnn_nav.json``;
* :class:`StreamDriver` drives a valid/ready input stream, with an *idle*
  generator deciding when ``valid`` drops between items;
* :class:`StreamMonitor` drives ``ready`` of an output stream from a
  *back-pressure* generator and records every transfer;
* :class:`FamnnNavTB` owns clock, reset, driver and monitor, and runs a batch
  of vectors through the design.

Timing discipline: inputs change on the falling edge of ``clk`` and handshakes
are sampled in the read-only phase after it, so a transfer is counted for the
rising edge that follows. This holds on every simulator (Verilator and Icarus
order their callbacks differently around the rising edge).

A driver waiting for ``ready``, and a monitor whose ``ready`` stays high waiting for
``valid``, do not wake on every falling edge: after a sample of 0 they wait for the
signal to rise (:func:`next_sample_after_rise`) and sample at the first falling edge
where it can be 1. They see the same values at the same edges as a sample on every
edge (every input changes at a falling edge, so an output changes only there or
after a rising edge), at a few Python wake-ups per transfer instead of two a cycle:
Python, not the simulator, was most of a cocotb run's time.

This module imports cocotb and runs inside the simulator process only.
"""

from __future__ import annotations

import itertools

import cocotb
import numpy as np
from cocotb.clock import Clock
from cocotb.triggers import FallingEdge, ReadOnly, RisingEdge

from famnn.hw.reference import RowCodec
from famnn.hw.streams import bernoulli
from famnn.model.core.fixedpoint import FixedSpec

CLOCK_NS = 10


class PayloadCodec:
    """Pack named fields into a payload integer and back, from ``famnn_nav.json``'s field list."""

    def __init__(self, fields: list[dict]):
        self.fields = {f["name"]: (f["lsb"], f["width"]) for f in fields}

    def pack(self, values: dict) -> int:
        word = 0
        for name, v in values.items():
            lsb, width = self.fields[name]
            v = int(v)
            if not 0 <= v < (1 << width):
                raise ValueError(f"field {name} is {width} bits wide; {v} does not fit")
            word |= v << lsb
        return word

    def unpack(self, word: int) -> dict:
        return {name: (word >> lsb) & ((1 << width) - 1) for name, (lsb, width) in self.fields.items()}


def sim_cycle() -> int:
    """The clock cycle of the current simulation time (cycle k spans [k, k+1) periods)."""
    return int(cocotb.utils.get_sim_time("ns") // CLOCK_NS)


def stalls(p: float, seed: int):
    """The idle or back-pressure generator of :func:`famnn.hw.streams.bernoulli` (``p``, ``seed``), or
    None for ``p`` = 0: the same traffic, and :class:`StreamMonitor` then waits on ``valid`` instead
    of sampling every cycle."""
    return None if p == 0 else bernoulli(p, seed)


async def next_sample_after_rise(clk, signal):
    """Wait from a read-only sample where ``signal`` was 0 to the next falling edge of ``clk`` at which it
    can be 1, ready for the next :class:`~cocotb.triggers.ReadOnly` sample.

    Only the testbench's inputs, written at falling edges, and the design's registers, at rising edges,
    move an output. A rise while ``clk`` is low came from an input written at this falling edge, so this
    edge's sample sees it; a rise while ``clk`` is high (a register) shows at the next falling edge. A
    glitch that falls again before the sample is seen as 0 there, and the caller waits again.
    """
    await RisingEdge(signal)
    if int(clk.value):
        await FallingEdge(clk)


class StreamDriver:
    """Drives ``valid`` and ``payload`` of a valid/ready stream into the design.

    ``accepted_at`` lists, per item, the cycle whose closing rising edge took it.
    """

    def __init__(self, clk, valid, ready, payload, codec: PayloadCodec):
        self.clk, self.valid, self.ready, self.payload, self.codec = clk, valid, ready, payload, codec
        self.valid.value = 0
        self.sent = 0
        self.accepted_at = []

    async def send(self, items, idle=None):
        """Send each item (a field dict); ``idle`` yields True for each cycle ``valid`` stays low first."""
        idle = idle if idle is not None else itertools.repeat(False)
        for item in items:
            while next(idle):
                await FallingEdge(self.clk)
                self.valid.value = 0
            await FallingEdge(self.clk)
            self.payload.value = self.codec.pack(item)
            self.valid.value = 1
            while True:
                await ReadOnly()
                if int(self.ready.value):
                    break
                await next_sample_after_rise(self.clk, self.ready)
            self.sent += 1
            self.accepted_at.append(sim_cycle())
        await FallingEdge(self.clk)
        self.valid.value = 0


class StreamMonitor:
    """Drives ``ready`` of an output stream and records each transfer's unpacked payload (and, with
    ``extra``, the values of those signals in the same cycle).

    ``received_at`` lists, per transfer, the cycle whose closing rising edge completed it.
    """

    def __init__(self, clk, valid, ready, payload, codec: PayloadCodec, *, extra=None):
        self.clk, self.valid, self.ready, self.payload, self.codec = clk, valid, ready, payload, codec
        self.extra = dict(extra or {})  # name -> handle: signals recorded beside each transfer's payload
        self.ready.value = 0
        self.received_at = []

    async def receive(self, count: int, backpressure=None) -> list[dict]:
        """Record ``count`` transfers; ``backpressure`` yields True for each cycle ``ready`` is held low
        (None: ``ready`` stays high, and the monitor wakes only when ``valid`` can be 1)."""
        out = []
        if backpressure is None and count:
            await FallingEdge(self.clk)
            self.ready.value = 1
            await ReadOnly()
            while True:
                if int(self.valid.value):
                    self._record(out)
                    if len(out) == count:
                        break
                    await FallingEdge(self.clk)  # valid may stay high for the next transfer
                else:
                    await next_sample_after_rise(self.clk, self.valid)
                await ReadOnly()
        while len(out) < count:
            await FallingEdge(self.clk)
            take = not next(backpressure)
            self.ready.value = int(take)
            await ReadOnly()
            if take and int(self.valid.value):
                self._record(out)
        await FallingEdge(self.clk)
        self.ready.value = 0
        return out

    def _record(self, out: list):
        got = self.codec.unpack(int(self.payload.value))
        got.update({name: int(h.value) for name, h in self.extra.items()})
        out.append(got)
        self.received_at.append(sim_cycle())


class ClockedTB:
    """What every testbench here does to a design with ``clk`` and a synchronous ``rst``: start
    the clock once and reset (FamnnNavTB: it reloads the LFSR seed; LearnerTB: it aborts the
    command in flight)."""

    clock = None

    async def start(self):
        """Start the clock and reset the design."""
        if self.clock is None:
            self.clock = Clock(self.dut.clk, CLOCK_NS, unit="ns")
            self.clock.start(start_high=False)
        await self.reset()

    async def reset(self, cycles: int = 2):
        """Hold ``rst`` for ``cycles`` rising edges."""
        await FallingEdge(self.dut.clk)
        self.dut.rst.value = 1
        for _ in range(cycles):
            await RisingEdge(self.dut.clk)
        await FallingEdge(self.dut.clk)
        self.dut.rst.value = 0


class FamnnNavTB(ClockedTB):
    """Clock, reset, a driver on ``i`` and a monitor on ``o`` of a famnn_nav instance.

    ``dut`` is the simulator's top-level handle (``famnn_nav`` itself, or the
    ``famnn_hil`` wrapper whose ``nav`` instance is the design); ``desc`` is
    the parsed ``famnn_nav.json``. ``rows`` (a :class:`~famnn.hw.reference.RowCodec`) names the
    columns of what :meth:`run` returns; they must be the fields ``desc`` gives the output payload
    (with parity, then ``parity_error``: :attr:`columns`). Host accesses go through :meth:`write`
    and :meth:`read`.
    """

    def __init__(self, dut, desc: dict):
        self.dut, self.desc = dut, desc
        self.nav = dut.nav if hasattr(dut, "world_step") else dut
        ports = desc["ports"]
        self.icodec = PayloadCodec(ports["i__payload"]["fields"])
        self.ocodec = PayloadCodec(ports["o__payload"]["fields"])
        self.rows = RowCodec(FixedSpec(**desc["spec"]["chosen"]))
        self.parity = "parity" in desc
        self.columns = self.rows.columns + (("parity_error",) if self.parity else ())
        if tuple(self.ocodec.fields) != self.columns:
            raise RuntimeError(
                f"famnn_nav.json gives the output payload the fields {list(self.ocodec.fields)}, but this "
                f"famnn's output layout has {list(self.rows.columns)}: generate the design again"
            )
        self.driver = StreamDriver(dut.clk, dut.i__valid, dut.i__ready, dut.i__payload, self.icodec)
        self.monitor = StreamMonitor(dut.clk, dut.o__valid, dut.o__ready, dut.o__payload, self.ocodec)
        self.clock = None
        if hasattr(dut, "wr__payload"):
            rdata = [{"name": "data", "lsb": 0, "width": ports["rdata__payload"]["width"]}]
            self.wdriver = StreamDriver(
                dut.clk, dut.wr__valid, dut.wr__ready, dut.wr__payload, PayloadCodec(ports["wr__payload"]["fields"])
            )
            self.rdriver = StreamDriver(
                dut.clk, dut.rd__valid, dut.rd__ready, dut.rd__payload, PayloadCodec(ports["rd__payload"]["fields"])
            )
            self.rmonitor = StreamMonitor(
                dut.clk, dut.rdata__valid, dut.rdata__ready, dut.rdata__payload, PayloadCodec(rdata)
            )

    async def write(self, words):
        """Host writes, each a dict of the write payload's fields (``net``, ``target``, ``addr``,
        ``data``, with parity ``inject``)."""
        await self.wdriver.send(list(words))

    async def read(self, requests) -> list[int]:
        """Host reads, each a dict ``{net, target, addr}``: one word each, in order."""
        out = []
        for r in requests:
            await self.rdriver.send([r])
            (got,) = await self.rmonitor.receive(1)
            out.append(got["data"])
        return out

    async def start(self):
        """Hold the host port idle (a simulator such as Icarus leaves an undriven input at z), then
        start the clock and reset the design."""
        for name in ("wr__valid", "wr__payload", "rd__valid", "rd__payload", "rdata__ready"):
            if hasattr(self.dut, name):
                getattr(self.dut, name).value = 0
        await super().start()

    @property
    def cycle(self) -> int:
        return sim_cycle()

    @property
    def lfsr_state(self) -> int:
        return int(self.nav.lfsr.state.value)

    @lfsr_state.setter
    def lfsr_state(self, value: int):
        self.nav.lfsr.state.value = int(value)

    def items(self, XT, XO) -> list[dict]:
        out = []
        for xt, xo in zip(XT, XO):
            d = {f"xt[{k}]": xt[k] for k in range(len(xt))}
            d.update({f"xo[{k}]": xo[k] for k in range(len(xo))})
            out.append(d)
        return out

    async def run(self, XT, XO, *, idle=None, backpressure=None) -> np.ndarray:
        """Send every (xt, xo) row and collect as many decisions.

        Returns an integer array with one row per decision and one column per output field
        (:attr:`columns`). ``last_cycles`` is set to the cycles from the first accepted input
        to the last delivered output, both included.
        """
        items = self.items(XT, XO)
        self.driver.accepted_at, self.monitor.received_at = [], []
        sender = cocotb.start_soon(self.driver.send(items, idle))
        got = await self.monitor.receive(len(items), backpressure)
        await sender
        # Cycles from the one that accepts the first input to the one that delivers the last output.
        self.last_cycles = self.monitor.received_at[-1] - self.driver.accepted_at[0] + 1 if items else 0
        return np.array([self.row(g) for g in got], dtype=np.int64).reshape(len(got), len(self.columns))

    def row(self, g: dict) -> list[int]:
        """One unpacked output payload as a row, by field name."""
        return [g[c] for c in self.columns]


class LearnerTB(ClockedTB):
    """Clock, reset and the five streams of an ``sfam_learner`` (:class:`famnn.hw.learner.SFAMLearner`).

    ``desc`` is the parsed ``sfam_learner.json`` (:func:`famnn.hw.learning.describe_learner`): the ports'
    bit fields. Commands go through ``i``/``o`` (:meth:`commands`), host accesses through ``wr`` and
    ``rd``/``rdata`` (:meth:`write`, :meth:`read`), with the same timing discipline as :class:`FamnnNavTB`.
    """

    def __init__(self, dut, desc: dict):
        self.dut, self.desc = dut, desc
        p = desc["ports"]
        self.m = desc["config"]["spec"]["m"]
        codec = {k: PayloadCodec(p[f"{k}__payload"]["fields"]) for k in ("i", "o", "wr", "rd")}
        codec["rdata"] = PayloadCodec([{"name": "data", "lsb": 0, "width": p["rdata__payload"]["width"]}])
        self.driver = StreamDriver(dut.clk, dut.i__valid, dut.i__ready, dut.i__payload, codec["i"])
        self.monitor = StreamMonitor(
            dut.clk, dut.o__valid, dut.o__ready, dut.o__payload, codec["o"], extra={"count": dut.count}
        )
        self.wdriver = StreamDriver(dut.clk, dut.wr__valid, dut.wr__ready, dut.wr__payload, codec["wr"])
        self.rdriver = StreamDriver(dut.clk, dut.rd__valid, dut.rd__ready, dut.rd__payload, codec["rd"])
        self.rmonitor = StreamMonitor(dut.clk, dut.rdata__valid, dut.rdata__ready, dut.rdata__payload, codec["rdata"])
        self.clock = None

    def item(self, x, label, learn) -> dict:
        d = {f"x[{k}]": int(x[k]) for k in range(self.m)}
        d.update({"label": int(label), "learn": int(learn)})
        return d

    async def commands(self, items, *, idle=None, backpressure=None):
        """Send ``(x, label, learn)`` commands and collect their results.

        Returns ``(rows, cycles)``: per command ``(category, label, outcome, unfamiliar, count)``, ``count``
        the committed categories in the cycle its result is delivered, and the cycles from its acceptance
        to its result, both included.
        """
        self.driver.accepted_at, self.monitor.received_at = [], []
        sender = cocotb.start_soon(self.driver.send([self.item(*it) for it in items], idle))
        got = await self.monitor.receive(len(items), backpressure)
        await sender
        rows = [(g["category"], g["label"], g["outcome"], g["unfamiliar"], g["count"]) for g in got]
        cycles = [d - a + 1 for a, d in zip(self.driver.accepted_at, self.monitor.received_at)]
        return rows, cycles

    async def write(self, words):
        """Host writes ``(target, addr, data)``."""
        await self.wdriver.send([{"target": t, "addr": a, "data": d} for t, a, d in words])

    async def read(self, addresses) -> list[int]:
        """Host reads ``(target, addr)``: one word each, in order."""
        out = []
        for t, a in addresses:
            await self.rdriver.send([{"target": t, "addr": a}])
            (got,) = await self.rmonitor.receive(1)
            out.append(got["data"])
        return out

    async def status(self) -> tuple[int, int]:
        """``count`` and ``refused`` now."""
        await FallingEdge(self.dut.clk)
        await ReadOnly()
        return int(self.dut.count.value), int(self.dut.refused.value)
