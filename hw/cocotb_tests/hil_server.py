"""The simulator side of hardware in the loop: serve decisions to famnn.hw.hil.CocotbHil over a Unix socket.

Protocol (pickled tuples over ``multiprocessing.connection``):
``("decide", xt_rows, xo_rows, lfsr_state, step, vehicle)`` -> ``("ok", rows, lfsr_state, cycles)``;
``("close",)`` -> ``("closed",)``, and the test ends. An exception is answered with
``("error", text, None, None)`` and fails the test.
"""

from __future__ import annotations

import os
import traceback
from multiprocessing.connection import Listener

import cocotb
import numpy as np

from famnn.hw.cocotb_tests.common import load_desc
from famnn.hw.tb import FamnnNavTB

AUTHKEY = b"famnn-hil"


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
                    _, xt, xo, state, step, vehicle = msg
                    dut.world_step.value = step
                    dut.vehicle.value = vehicle
                    tb.lfsr_state = state
                    rows = await tb.run(np.array(xt), np.array(xo))
                    conn.send(("ok", rows.tolist(), tb.lfsr_state, tb.last_cycles))
                except Exception:
                    conn.send(("error", traceback.format_exc(), None, None))
                    raise
