"""Logic depth of a synthesised Xilinx netlist, register to register, at bit level.

Yosys' ``ltp`` works on whole cells. It does not know the mapped Xilinx flip-flops (FDRE...)
as registers, so it counts paths through them. It also reports false loops inside CARRY4
chains. This pass reads the netlist that ``write_json`` gives and follows single bits:

* sources: flip-flop outputs, top-level inputs, constants;
* sinks: flip-flop inputs, top-level outputs, the inputs of a DSP48E1 that reach one of its
  registers (a registered input port, or any data input when MREG or PREG is used; the DSP
  then counts one level);
* a block RAM (RAMB18E1/RAMB36E1) is synchronous: its inputs are sinks, its outputs
  sources, and its clock-to-out counts one level (as a DSP48E1's output register);
* a LUT, MUXF7/8, CARRY4 or DSP48E1 on the path counts one level. A CARRY4 output
  depends only on the carry-chain bits below it. A DSP48E1 output depends on its
  unregistered data ports. INV and buffers count zero.

The result is the largest number of levels on any path, which is a logic-depth proxy for Fmax
where no timing analyser is at hand. The histogram of cell types on the worst path comes with it.
"""

from __future__ import annotations

import sys
from collections import Counter

LEVEL = ("LUT1", "LUT2", "LUT3", "LUT4", "LUT5", "LUT6", "MUXF7", "MUXF8", "CARRY4", "DSP48E1")
PASS = ("INV", "BUFG", "IBUF", "OBUF", "BUF")
DSP_REG = {"A": "AREG", "B": "BREG", "C": "CREG", "D": "DREG"}


def _is_ff(cell_type: str) -> bool:
    return cell_type.startswith("FD")


def _is_bram(cell_type: str) -> bool:
    return cell_type.startswith("RAMB")


def _param_set(cell: dict, name: str) -> bool:
    return str(cell["parameters"].get(name, "0")).strip("0") != ""


def _registered(cell: dict, port: str) -> bool:
    """Whether a DSP48E1 data port goes through its input register (AREG/BREG/CREG/DREG != 0)."""
    reg = DSP_REG.get(port)
    return bool(reg) and _param_set(cell, reg)


def _dsp_output_registered(cell: dict) -> bool:
    """A DSP48E1 with its multiplier (MREG) or output (PREG) register starts a new path at P."""
    return _param_set(cell, "MREG") or _param_set(cell, "PREG")


def logic_depth(netlist: dict, top: str) -> dict:
    mod = netlist["modules"][top]
    driver = {}  # bit -> (cell name, output port, index)
    for name, c in mod["cells"].items():
        for port, d in c.get("port_directions", {}).items():
            if d == "output":
                for k, b in enumerate(c["connections"].get(port, [])):
                    if isinstance(b, int):
                        driver[b] = (name, port, k)

    def deps(name, port, k):
        c = mod["cells"][name]
        t, conn = c["type"], c["connections"]
        if t == "CARRY4":
            bits = conn.get("CI", []) + conn.get("CYINIT", [])
            bits += conn.get("S", [])[: k + 1] + conn.get("DI", [])[: k + 1]
            return bits
        if t == "DSP48E1":
            bits = []
            for q, dirn in c["port_directions"].items():
                if dirn != "input" or q == "CLK" or q.startswith("CE") or q.startswith("RST"):
                    continue
                if not _registered(c, q):
                    bits += conn.get(q, [])
            return bits
        return [b for q, dirn in c["port_directions"].items() if dirn == "input" for b in conn.get(q, [])]

    memo = {}
    sys.setrecursionlimit(max(10000, sys.getrecursionlimit()))

    def depth(bit):
        if not isinstance(bit, int) or bit not in driver:
            return 0, None
        if bit in memo:
            return memo[bit]
        memo[bit] = (0, None)  # a combinational loop would end here rather than recurse forever
        name, port, k = driver[bit]
        t = mod["cells"][name]["type"]
        if _is_ff(t):
            memo[bit] = (0, None)
            return memo[bit]
        if _is_bram(t) or (t == "DSP48E1" and _dsp_output_registered(mod["cells"][name])):
            memo[bit] = (1, None)  # the clock-to-out of a block RAM, or the DSP post-register stage
            return memo[bit]
        best, via = 0, None
        for b in deps(name, port, k):
            d, _ = depth(b)
            if d > best or via is None:
                best, via = d, b
        w = 1 if t in LEVEL else 0
        memo[bit] = (best + w, via)
        return memo[bit]

    sinks, dsp_sinks = [], []
    for c in mod["cells"].values():
        t = c["type"]
        if _is_ff(t) or _is_bram(t):
            sinks += [
                b
                for q, d in c["port_directions"].items()
                if d == "input" and q not in ("C", "CLKARDCLK", "CLKBWRCLK")
                for b in c["connections"][q]
            ]
        elif t == "DSP48E1":
            regd = _dsp_output_registered(c)
            for q, d in c["port_directions"].items():
                if d == "input" and q in ("A", "B", "C", "D") and (regd or _registered(c, q)):
                    dsp_sinks.extend(c["connections"].get(q, []))
    for p in mod["ports"].values():
        if p["direction"] == "output":
            sinks += p["bits"]
    worst, end = 0, None
    # A DSP input that reaches a register inside the DSP counts the DSP as one more level.
    for b, extra in [(b, 0) for b in sinks] + [(b, 1) for b in dsp_sinks]:
        d = depth(b)[0] + extra
        if d > worst:
            worst, end = d, b
    kinds = Counter()
    path = []
    b = end
    while isinstance(b, int) and b in driver:
        name, _, _ = driver[b]
        t = mod["cells"][name]["type"]
        if _is_ff(t):
            break
        if t in LEVEL or _is_bram(t):
            kinds[t] += 1
            path.append(f"{t} {name}")
        b = memo.get(b, (0, None))[1]
    return {"levels": worst, "path_cells": dict(kinds), "path": path[::-1]}
