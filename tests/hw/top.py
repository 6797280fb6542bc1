"""Helpers for testbenches of the famnn_nav top: inputs, expected outputs, a full-traffic run."""

import numpy as np
from amaranth.sim import Simulator

from famnn.hw.reference import RowCodec
from tests.hw.streams import collect, drive


def top_fields(dut):
    return RowCodec(dut.spec).signals(dut.o.payload)


def top_inputs(fixed, nav_codes, k=120):
    XT, XO = nav_codes[0][:k].copy(), nav_codes[1][:k].copy()
    Q = fixed.spec.q_max
    XO[0], XO[1], XT[2] = Q, 0, 0  # gated "no obstacle", gated "all blocked", all-zero temperatures
    XT[3], XO[3] = Q, Q  # all-one inputs
    return XT, XO


def put_top(dut):
    def put(ctx, item):
        xt, xo = item
        for k in range(5):
            ctx.set(dut.i.payload.xt[k], int(xt[k]))
            ctx.set(dut.i.payload.xo[k], int(xo[k]))

    return put


def run_top(dut, XT, XO, *, idle=0.0, backpressure=0.0):
    sim = Simulator(dut)
    sim.add_clock(1e-8)
    got = []

    async def src(ctx):
        await drive(ctx, dut.i, list(zip(XT, XO)), put_top(dut), idle=idle, seed=11)

    async def sink(ctx):
        await collect(ctx, dut.o, len(XT), top_fields(dut), got, backpressure=backpressure, seed=12)

    sim.add_testbench(src)
    sim.add_testbench(sink)
    sim.run()
    return np.array(got)
