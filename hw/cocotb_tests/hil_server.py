"""The simulator side of hardware in the loop: serve decisions to famnn.hw.hil.CocotbHil over a Unix socket.

Protocol (pickled tuples over ``multiprocessing.connection``):
``("decide", xt_rows, xo_rows, lfsr_state, step, vehicle)`` -> ``("ok", rows, lfsr_state, cycles)``;
``("write", words)`` -> ``("ok", cycles, None, None)``: host writes through famnn_nav's ``wr`` port, each word a
``(net, target, addr, data)`` tuple, ``cycles`` from the cycle the first is offered to the one the last is taken;
``("close",)`` -> ``("closed",)``, and the test ends. An exception is answered with
``("error", text, None, None)`` and fails the test.
"""

from __future__ import annotations

import os
import traceback
from multiprocessing.connection import Listener

import cocotb
import numpy as np
from cocotb.triggers import FallingEdge

from famnn.hw.cocotb_tests.common import load_desc
from famnn.hw.tb import FamnnNavTB, sim_cycle

AUTHKEY = b"famnn-hil"


async def host_write(tb: FamnnNavTB, words) -> int:
    """Write ``(net, target, addr, data)`` words through ``wr``; the cycles, counted as AmaranthHil counts them
    (one per word when ``wr.ready`` is high, more while famnn_nav is busy)."""
    await FallingEdge(tb.dut.clk)
    start = sim_cycle()  # the driver offers the first word at the next falling edge, in cycle start + 1
    tb.wdriver.accepted_at = []
    await tb.write([{"net": n, "target": t, "addr": a, "data": d} for n, t, a, d in words])
    return tb.wdriver.accepted_at[-1] - start if words else 0


@cocotb.test()
async def serve(dut):
    tb = FamnnNavTB(dut, load_desc())
    dut.world_step.value = 0
    dut.vehicle.value = 0
    await tb.start()
    with Listener(os.environ["FAMNN_HIL_ADDRESS"], family="AF_UNIX", authkey=AUTHKEY) as listener:
        with listener.accept() as conn:
            while True:
                msg = conn.recv()
                if msg[0] == "close":
                    conn.send(("closed",))
                    return
                try:
                    if msg[0] == "write":
                        conn.send(("ok", await host_write(tb, msg[1]), None, None))
                        continue
                    _, xt, xo, state, step, vehicle = msg
                    dut.world_step.value = step
                    dut.vehicle.value = vehicle
                    tb.lfsr_state = state
                    rows = await tb.run(np.array(xt), np.array(xo))
                    conn.send(("ok", rows.tolist(), tb.lfsr_state, tb.last_cycles))
                except Exception:
                    conn.send(("error", traceback.format_exc(), None, None))
                    raise
