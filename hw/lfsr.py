"""The hardware noise: the 16-bit LFSR of :mod:`famnn.model.core.lfsr`, one leap per decision."""

from __future__ import annotations

from amaranth import Cat, Module, Mux, ResetSignal, Signal, unsigned
from amaranth.lib import data, wiring
from amaranth.lib.wiring import In, Out

from famnn.model.core import lfsr as L
from famnn.model.core.fixedpoint import FixedSpec


class NoiseLFSR(wiring.Component):
    """The 16-bit LFSR of :mod:`famnn.model.core.lfsr`, leaping ``5 k`` shifts per decision.

    Parameters
    ----------
    spec : FixedSpec
        ``k = noise_bits`` bits per value, ``n_actions`` values per decision.
    seed : int in [1, 65535]
        The reset state.
    loadable : bool
        False (the default): reset loads ``seed``. True: reset loads the port ``reset_seed``
        (``seed`` when it is 0, which would lock the LFSR), so a host can set it at run time.

    Ports
    -----
    noise : Out(ArrayLayout(unsigned(k), 5)) - the values ``v`` of the current decision (A1 first)
    advance : In(1) - move to the next decision's state at the next clock edge
    reset_seed : In(16) - the state a reset loads (only with ``loadable``)

    The five values and the next state are XOR networks of the current state
    (:func:`famnn.model.core.lfsr.leap_masks`), so a decision costs one clock: latency 0 for the
    values, one decision per clock. Reset loads ``seed``.
    """

    latency = 0

    def __init__(self, *, spec: FixedSpec, seed: int, loadable: bool = False):
        self.seed = L.check_seed(seed)
        self.spec, self.loadable = spec, bool(loadable)
        ports = {"noise": Out(data.ArrayLayout(unsigned(spec.noise_bits), spec.n_actions)), "advance": In(1)}
        if self.loadable:
            ports["reset_seed"] = In(L.WIDTH, init=self.seed)
        super().__init__(ports)
        # The only state a decision leaves behind; testbenches that play several vehicles on one
        # instance save and restore it (hw/hil.py). Loadable, reset loads it from reset_seed.
        self.state = Signal(L.WIDTH, init=self.seed, name="state", reset_less=self.loadable)

    def elaborate(self, platform):
        m = Module()
        k, A = self.spec.noise_bits, self.spec.n_actions
        state = self.state
        outs, nxt = L.leap_masks(A * k)
        par = lambda mask: (state & mask).xor()  # noqa: E731
        for a in range(A):
            bits = outs[a * k : (a + 1) * k]  # MSB first
            m.d.comb += self.noise[a].eq(Cat(*[par(bits[k - 1 - j]) for j in range(k)]))
        if self.loadable:
            with m.If(ResetSignal()):
                m.d.sync += state.eq(Mux(self.reset_seed == 0, self.seed, self.reset_seed))
            with m.Elif(self.advance):
                m.d.sync += state.eq(Cat(*[par(mask) for mask in nxt]))
            return m
        with m.If(self.advance):
            m.d.sync += state.eq(Cat(*[par(mask) for mask in nxt]))
        return m
