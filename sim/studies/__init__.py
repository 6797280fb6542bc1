"""Studies: the experiments that drive the world, the model and the hardware, and their figures."""
