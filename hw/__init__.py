"""The hardware layer: Amaranth components that mirror the fixed-point model bit for bit.

Also Verilog generation, Verilator lint and Yosys synthesis (:mod:`famnn.hw.build`), cocotb
cosimulation (:mod:`famnn.hw.cosim`, :mod:`famnn.hw.tb`) and hardware in the loop
(:mod:`famnn.hw.hil`). It imports the model and core layers only (docs/architecture.md).
"""
