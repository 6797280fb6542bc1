"""Named scenarios for famnn_nav: every output bit-exact with the fixed-point model.

Vectors come from ``FAMNN_VECTORS`` (an .npz that :func:`famnn.hw.cosim` callers write):
``corners_*``, ``random_*`` (at least 10,000) and ``nav_*`` (codes the world produced).
"""

from __future__ import annotations

import os

import cocotb
import numpy as np
from cocotb.triggers import ClockCycles, FallingEdge, ReadOnly

from famnn.hw.cocotb_tests.common import load_desc, load_fixed
from famnn.hw.reference import expected_rows
from famnn.hw.tb import FamnnNavTB, stalls


def vectors(name: str):
    z = np.load(os.environ["FAMNN_VECTORS"])
    return z[f"{name}_xt"], z[f"{name}_xo"]


async def check(dut, name: str, *, idle: float = 0.0, backpressure: float = 0.0, limit: int | None = None):
    desc, fixed = load_desc(), load_fixed()
    tb = FamnnNavTB(dut, desc)
    await tb.start()
    XT, XO = vectors(name)
    if limit is not None:
        XT, XO = XT[:limit], XO[:limit]
    t0 = tb.cycle
    got = await tb.run(XT, XO, idle=stalls(idle, 1), backpressure=stalls(backpressure, 2))
    cycles = tb.cycle - t0
    want = expected_rows(fixed, XT, XO, desc["lfsr_seed"])
    msg = tb.rows.first_mismatch(got, want)
    assert msg is None, f"{name} (idle {idle}, back-pressure {backpressure}): {msg}"
    dut._log.info(
        f"{name}: {len(XT)} decisions bit-exact in {cycles} cycles (idle {idle}, back-pressure {backpressure})"
    )


@cocotb.test()
async def corners(dut):
    """Gated 'no obstacle' and 'all blocked', all-zero and all-one inputs, one-hot lanes, extremes."""
    await check(dut, "corners")


@cocotb.test()
async def random_full_rate(dut):
    """Every random vector back to back, ready always high."""
    await check(dut, "random")


@cocotb.test()
async def random_idle(dut):
    """Random vectors with valid dropped on half the cycles."""
    await check(dut, "random", idle=0.5, limit=2000)


@cocotb.test()
async def random_backpressure(dut):
    """Random vectors with ready dropped on half the cycles: the pipeline must stall, not drop."""
    await check(dut, "random", backpressure=0.5, limit=2000)


@cocotb.test()
async def navigation_idle_and_backpressure(dut):
    """Codes the world produced, with both valid and ready toggling at random."""
    await check(dut, "nav", idle=0.3, backpressure=0.3)


@cocotb.test()
async def reset_mid_stream(dut):
    """Reset with decisions in flight: the streams clear and the LFSR restarts from its seed."""
    desc, fixed = load_desc(), load_fixed()
    tb = FamnnNavTB(dut, desc)
    await tb.start()
    XT, XO = vectors("random")
    sender = cocotb.start_soon(tb.driver.send(tb.items(XT[:40], XO[:40])))
    await ClockCycles(dut.clk, 25)
    sender.cancel()
    await FallingEdge(dut.clk)
    dut.i__valid.value = 0  # the source stops with the reset; a stale valid would be a new transfer
    await tb.reset()
    await ReadOnly()
    assert int(dut.o__valid.value) == 0, "o.valid is high right after reset"
    got = await tb.run(XT[40:140], XO[40:140])
    msg = tb.rows.first_mismatch(got, expected_rows(fixed, XT[40:140], XO[40:140], desc["lfsr_seed"]))
    assert msg is None, f"after a reset mid-stream: {msg}"
