"""The hardware layer: Amaranth components that mirror the fixed-point model bit for bit.

* :mod:`famnn.hw.pipeline` - the pipeline vocabulary (lanes, stages, the reduce tree, the output
  register) that every component is written in;
* :mod:`famnn.hw.sfam`, :mod:`famnn.hw.nn3`, :mod:`famnn.hw.lfsr`, :mod:`famnn.hw.top` - the
  components, up to the top ``famnn_nav``; :mod:`famnn.hw.mlp` - the back-propagation baselines;
* :mod:`famnn.hw.streams` - valid/ready streams in the Amaranth simulator;
* :mod:`famnn.hw.build` - Verilog generation, Verilator lint and Yosys synthesis;
* :mod:`famnn.hw.cosim`, :mod:`famnn.hw.tb` - cocotb cosimulation; :mod:`famnn.hw.hil` - hardware
  in the loop.

It imports the model and core layers only (docs/architecture.md).
"""
