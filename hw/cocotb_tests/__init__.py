"""cocotb test modules; they run inside the simulator, started by :mod:`famnn.hw.cosim`."""
