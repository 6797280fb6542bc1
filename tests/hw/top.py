"""Helpers for testbenches of the famnn_nav top: inputs, the fields of a decision, a run under traffic."""

import numpy as np

from famnn.hw import streams
from famnn.hw.reference import RowCodec
from tests.hw.conftest import traffic


def top_fields(dut):
    return RowCodec(dut.spec).signals(dut.o.payload)


def top_inputs(fixed, nav_codes, k=120):
    XT, XO = nav_codes[0][:k].copy(), nav_codes[1][:k].copy()
    Q = fixed.spec.q_max
    XO[0], XO[1], XT[2] = Q, 0, 0  # gated "no obstacle", gated "all blocked", all-zero temperatures
    XT[3], XO[3] = Q, Q  # all-one inputs
    return XT, XO


def run_top(dut, XT, XO, *, idle=0.0, backpressure=0.0):
    """The decisions of ``dut`` for the rows of XT, XO: one row each, one column per output field
    (:attr:`famnn.hw.reference.RowCodec.columns`)."""
    fields = top_fields(dut)
    out = streams.run(dut, streams.payloads(xt=XT, xo=XO), fields=fields, **traffic(idle, backpressure, 11))
    return np.array(out.rows, dtype=np.int64).reshape(len(XT), len(fields))
