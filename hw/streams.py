"""Valid/ready streams in the Amaranth simulator: the one stream driver of famnn's testbenches.

:func:`transfer` sends items into a component's input stream ``i`` and collects as many
results from its output stream ``o``, cycle by cycle, in one testbench: with idle cycles on
the input and back-pressure on the output when asked (:func:`bernoulli`). It records the cycle
of every transfer, so that latency and throughput come from the same run as the results.

Its users: the tests of ``tests/hw``, :func:`stream_cycles` (the cycle counts of
``famnn sweep-hw`` and ``famnn fpga-claim``), and :class:`famnn.hw.hil.AmaranthHil`. The
cocotb testbench of the generated Verilog (:mod:`famnn.hw.tb`) draws its idle and
back-pressure patterns from the same :func:`bernoulli`.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np
from amaranth.sim import Simulator

CLOCK_PERIOD_S = 1e-8


def bernoulli(p: float, seed: int):
    """An endless generator of booleans, True with probability ``p`` (0 gives never)."""
    if not 0.0 <= p < 1.0:
        raise ValueError(f"a stall probability must lie in [0, 1), not {p}")
    if p == 0.0:
        return itertools.repeat(False)
    rng = np.random.default_rng(seed)
    return (bool(rng.random() < p) for _ in itertools.count())


def payloads(**columns) -> list[dict]:
    """Stream items from arrays of rows: ``payloads(x=X)`` gives ``[{"x": [...]}, ...]``, one per row.

    Each item is what ``ctx.set`` takes for a ``StructLayout`` payload with those fields (the
    fields not named are 0).
    """
    arrays = {k: np.asarray(v).tolist() for k, v in columns.items()}
    lengths = {len(v) for v in arrays.values()}
    if len(lengths) != 1:
        raise ValueError(f"the columns have different lengths: {sorted(lengths)}")
    (count,) = lengths
    return [{k: v[r] for k, v in arrays.items()} for r in range(count)]


@dataclass
class Transfers:
    """What :func:`transfer` saw: one row per result, and the cycle of every transfer.

    ``accepted[k]`` is the cycle whose closing clock edge took input ``k``; ``delivered[k]``
    the cycle whose edge delivered result ``k``, counted from the cycle :func:`transfer` started.
    """

    rows: list = field(default_factory=list)
    accepted: list = field(default_factory=list)
    delivered: list = field(default_factory=list)

    @property
    def cycles(self) -> int:
        """Cycles from the one that accepts the first input to the one that delivers the last result,
        both included (0 for no items)."""
        return self.delivered[-1] - self.accepted[0] + 1 if self.delivered else 0


async def transfer(ctx, dut, items, *, count=None, fields=None, idle=None, backpressure=None) -> Transfers:
    """Stream ``items`` into ``dut.i`` and collect ``count`` results (one per item) from ``dut.o``.

    Parameters
    ----------
    ctx : the testbench context of :meth:`amaranth.sim.Simulator.add_testbench`
    dut : a component with ports ``i: In(stream.Signature(...))`` and ``o: Out(stream.Signature(...))``
    items : list
        Payloads of ``i``, each as ``ctx.set`` takes it (an int, or dicts and lists for a
        layout: :func:`payloads`).
    count : int, optional
        Results to collect; by default one per item.
    fields : list of signals, optional
        What to read of each result (default: the whole ``o.payload``, a ``data.Const``).
    idle : iterator of bool, optional
        For each cycle before an item is offered: True keeps ``i.valid`` low for that cycle.
        Once offered, an item stays valid until it is taken.
    backpressure : iterator of bool, optional
        For each cycle: True holds ``o.ready`` low.

    Both valid and ready are low again when it returns. An item's payload is set once, not in
    every cycle it waits.
    """
    fields = [dut.o.payload] if fields is None else list(fields)
    idle = itertools.repeat(False) if idle is None else idle
    backpressure = itertools.repeat(False) if backpressure is None else backpressure
    count = len(items) if count is None else count
    out = Transfers()
    sent, offered, cycle = 0, False, 0
    while len(out.rows) < count:
        if not offered and sent < len(items):
            if next(idle):
                ctx.set(dut.i.valid, 0)
            else:
                ctx.set(dut.i.payload, items[sent])
                ctx.set(dut.i.valid, 1)
                offered = True
        ready = not next(backpressure)
        ctx.set(dut.o.ready, int(ready))
        if offered and ctx.get(dut.i.ready):
            out.accepted.append(cycle)
            sent += 1
            offered = False
        if ready and ctx.get(dut.o.valid):
            out.rows.append(tuple(ctx.get(f) for f in fields))
            out.delivered.append(cycle)
        await ctx.tick()
        cycle += 1
        if not offered:
            ctx.set(dut.i.valid, 0)
    ctx.set(dut.i.valid, 0)
    ctx.set(dut.o.ready, 0)
    return out


def run(dut, items, *, count=None, fields=None, idle=None, backpressure=None) -> Transfers:
    """:func:`transfer` on a fresh simulation of ``dut`` (clock period 10 ns)."""
    result = {}

    async def testbench(ctx):
        result["out"] = await transfer(
            ctx, dut, items, count=count, fields=fields, idle=idle, backpressure=backpressure
        )

    sim = Simulator(dut)
    sim.add_clock(CLOCK_PERIOD_S)
    sim.add_testbench(testbench)
    sim.run()
    return result["out"]


def stream_cycles(dut, items) -> dict:
    """Cycles of a stream-in, stream-out design: the first item alone, then all of them back to back.

    Cycles are counted from the cycle that accepts the first input to the cycle that delivers
    the last result, both included; the streamed figure is the slope,
    ``(all - one) / (items - 1)``. Both are checked against the design's ``latency`` and
    ``interval`` (``matches_design``).
    """
    if len(items) < 2:
        raise ValueError(f"stream_cycles needs at least 2 items to measure a slope, not {len(items)}")
    result = {}

    async def testbench(ctx):
        for label, batch in (("one", items[:1]), ("all", items)):
            result[label] = (await transfer(ctx, dut, batch)).cycles

    sim = Simulator(dut)
    sim.add_clock(CLOCK_PERIOD_S)
    sim.add_testbench(testbench)
    sim.run()
    streamed = (result["all"] - result["one"]) / (len(items) - 1)
    return {
        "cycles_one_at_a_time": int(result["one"]),
        "cycles_streamed": float(streamed),
        "stream": len(items),
        "design_latency": dut.latency,
        "design_interval": dut.interval,
        "matches_design": result["one"] == dut.latency + 1 and streamed == dut.interval,
    }
