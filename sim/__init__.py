"""The navigation world and the runner, the studies (:mod:`famnn.sim.studies`) and the command line.

Three layers live here (docs/architecture.md): the world (world, motion, batch, scenario,
randomworld, run, baseline), the studies above the hardware, and the command line on top.
"""
