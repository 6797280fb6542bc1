"""famnn_nav generated with --parity on Verilator or Icarus: errors injected through the host port
(``inject``), decisions, the per-decision flag, the sticky flag and the counter bit-exact with the
integer model of the same memory image (:mod:`famnn.model.memory`).

Vectors come from ``FAMNN_VECTORS`` (``nav_xt``, ``nav_xo``), the design from ``FAMNN_DESC``.
"""

from __future__ import annotations

import os

import cocotb
import numpy as np
from cocotb.triggers import FallingEdge, ReadOnly

from famnn.hw.cocotb_tests.common import load_desc, load_fixed
from famnn.hw.reference import expected_rows
from famnn.hw.sfam import Target
from famnn.hw.tb import FamnnNavTB
from famnn.model import memory
from famnn.model.noise import LFSRNoise

NETS = {"famnn1": 0, "famnn2": 1}
TARGET = {"w": Target.W.value, "label": Target.LABEL.value, "theta": Target.THETA.value}


def plan(fixed, capacity, XT):
    """(name, image, changed words): each image differs from the one before in the words listed."""
    base = memory.image(fixed, capacity=capacity, parity=True)
    par = {name: base.layouts[name].field("parity").lsb for name in memory.PROTECTED}
    j = int(np.bincount(fixed.famnn1.explain(XT).category).argmax())  # FAMNN1's most frequent winner
    flips = [
        ("w parity bit", ("famnn1.w", j, par["famnn1.w"])),
        ("label data bit", ("famnn2.label", 3, 0)),
        ("norm MSB", ("famnn2.w", 7, par["famnn2.w"] - 1)),
        ("theta data bit", ("famnn1.theta", 0, 4)),
    ]
    out, img = [("boot", base, [])], base
    for name, f in flips:
        img = img.flip(*f)
        out.append((name, img, [f[:2]]))
    out.append(("scrub", base, [f[:2] for _, f in flips]))
    return out


@cocotb.test()
async def injected_errors(dut):
    """Four single-bit upsets written one after another through the host port, then a scrub."""
    desc, fixed = load_desc(), load_fixed()
    assert "parity" in desc, "generate famnn_nav with parity (cosim.prepare(..., parity=True))"
    tb = FamnnNavTB(dut, desc)
    await tb.start()
    z = np.load(os.environ["FAMNN_VECTORS"])
    XT, XO = z["nav_xt"][:100], z["nav_xo"][:100]
    capacity = (desc["capacity"]["famnn1"], desc["capacity"]["famnn2"])
    steps = plan(fixed, capacity, XT)
    n, seed = len(XT), desc["lfsr_seed"]
    noise = LFSRNoise(seed=seed, bits=fixed.spec.noise_bits).draw_ints(n * len(steps))
    count = 0
    for k, (name, img, changed) in enumerate(steps):
        words = []
        for mem, addr in changed:
            c, kind = mem.split(".")
            w = img.words[mem][addr]
            words.append({"net": NETS[c], "target": TARGET[kind], "addr": addr, "data": w, "inject": memory.parity(w)})
        await tb.write(words)
        back = await tb.read([{k2: v for k2, v in w.items() if k2 in ("net", "target", "addr")} for w in words])
        assert back == [img.words[mem][addr] for mem, addr in changed], name
        got = await tb.run(XT, XO)
        want = expected_rows(img.fixed(), XT, XO, seed, n_int=noise[k * n : (k + 1) * n])
        msg = tb.rows.first_mismatch(got[:, :-1], want)
        assert msg is None, f"{name}: {msg}"
        assert (got[:, -1] == img.parity_error()).all(), f"{name}: parity_error {got[:, -1].tolist()}"
        count += n * img.parity_error()
        await FallingEdge(dut.clk)
        await ReadOnly()
        status = (int(dut.parity_error.value), int(dut.parity_errors.value))
        assert status == (int(count > 0), count), f"{name}: status {status}, want {(int(count > 0), count)}"
        dut._log.info(f"{name}: {n} decisions bit-exact, parity_error {int(img.parity_error())}, count {count}")
