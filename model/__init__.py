"""The model layer: SFAM, NN3, the fixed-point model, the controller contract, training, the model file.

Below it is :mod:`famnn.model.core` (situations, fixed-point spec, LFSR, sensor model, file
I/O); docs/architecture.md has the layers.
"""
