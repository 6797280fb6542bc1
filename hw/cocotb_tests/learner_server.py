"""The simulator side of a learner session: serve famnn.hw.learning.CocotbLearnerSession over a Unix socket.

Protocol (pickled tuples over ``multiprocessing.connection``), each answered ``("ok", answer)``:
``("commands", items, idle, backpressure, seed)`` -> ``(rows, cycles)`` (:meth:`LearnerTB.commands`);
``("write", words)`` -> None; ``("read", addresses)`` -> words; ``("reset", cycles)`` -> None;
``("status",)`` -> ``(count, refused)``; ``("close",)`` -> ``("closed", None)``, and the test ends.
An exception is answered ``("error", text)`` and fails the test.
"""

from __future__ import annotations

import os
import traceback
from multiprocessing.connection import Listener

import cocotb

from famnn.hw.cocotb_tests.common import load_learner_desc
from famnn.hw.tb import LearnerTB, stalls

AUTHKEY = b"famnn-learner"


async def answer(tb: LearnerTB, msg):
    kind = msg[0]
    if kind == "commands":
        _, items, idle, backpressure, seed = msg
        return await tb.commands(items, idle=stalls(idle, seed), backpressure=stalls(backpressure, seed + 1))
    if kind == "write":
        return await tb.write(msg[1])
    if kind == "read":
        return await tb.read(msg[1])
    if kind == "reset":
        return await tb.reset(msg[1])
    if kind == "status":
        return await tb.status()
    raise ValueError(f"unknown learner request {kind!r}")


@cocotb.test()
async def serve(dut):
    tb = LearnerTB(dut, load_learner_desc())
    await tb.start()
    with Listener(os.environ["FAMNN_LEARNER_ADDRESS"], family="AF_UNIX", authkey=AUTHKEY) as listener:
        with listener.accept() as conn:
            while True:
                msg = conn.recv()
                if msg[0] == "close":
                    conn.send(("closed", None))
                    return
                try:
                    conn.send(("ok", await answer(tb, msg)))
                except Exception:
                    conn.send(("error", traceback.format_exc()))
                    raise
