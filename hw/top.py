"""The top, ``famnn_nav``: X_T and X_O in, the navigation decision out, through valid/ready streams."""

from __future__ import annotations

import math

from amaranth import Cat, Module, Mux, Signal, unsigned
from amaranth.lib import data, stream, wiring
from amaranth.lib.wiring import In, Out

from famnn.hw.lfsr import NoiseLFSR
from famnn.hw.nn3 import NN3
from famnn.hw.pipeline import Join, OutputRegister, Pipeline, parallel_lanes
from famnn.hw.sfam import FAMNNClassifier, input_layout
from famnn.model.core import lfsr as L
from famnn.model.core import situations as S
from famnn.model.core.fixedpoint import FixedSpec
from famnn.model.fixed import FixedModel

# FAMNN2's side-band tag: the two gating bits of its input (docs/hardware.md).
GATE_WIDTH = 2


def nav_input_layout(spec: FixedSpec) -> data.StructLayout:
    """famnn_nav's input: the quantised X_T and X_O."""
    return data.StructLayout(
        {
            "xt": data.ArrayLayout(unsigned(spec.n), spec.m),
            "xo": data.ArrayLayout(unsigned(spec.n), spec.m),
        }
    )


def nav_output_layout(spec: FixedSpec) -> data.StructLayout:
    """famnn_nav's output: the decision and every intermediate value a trace compares."""
    return data.StructLayout(
        {
            "action": unsigned(3),
            "t_class": unsigned(3),
            "o_class": unsigned(5),
            "stop": 1,
            "unfamiliar_t": 1,
            "unfamiliar_o": 1,
            "a": data.ArrayLayout(unsigned(spec.activation_width), spec.n_actions),
            "noise": data.ArrayLayout(unsigned(spec.noise_width), spec.n_actions),
        }
    )


class NavFork(wiring.Component):
    """The fork of famnn_nav: one input to FAMNN1 and FAMNN2, taken by both in the same cycle.

    Ports
    -----
    i : In(stream.Signature(nav_input_layout)) - ``{xt, xo}``
    famnn1 : Out(stream.Signature(input_layout(tag 1))) - ``x = xt``
    famnn2 : Out(stream.Signature(input_layout(tag 2))) - ``x = xo``; ``tag`` the gating bits:
        bit 0 "no obstacle" (every X_O code is Q: all cones free), bit 1 "all blocked" (none is)

    ``i.ready = famnn1.ready & famnn2.ready``, and each output is valid only when the other is
    ready, so an input goes to both or to neither. Combinational, latency 0.
    """

    latency = 0

    def __init__(self, *, spec: FixedSpec):
        self.spec = spec
        super().__init__(
            {
                "i": In(stream.Signature(nav_input_layout(spec))),
                "famnn1": Out(stream.Signature(input_layout(spec))),
                "famnn2": Out(stream.Signature(input_layout(spec, GATE_WIDTH))),
            }
        )

    def elaborate(self, platform):
        m = Module()
        xo = self.i.payload.xo
        free = Cat(*[xo[k] == self.spec.q_max for k in range(self.spec.m)])
        t, o = self.famnn1, self.famnn2
        m.d.comb += [
            self.i.ready.eq(t.ready & o.ready),
            t.valid.eq(self.i.valid & o.ready),
            o.valid.eq(self.i.valid & t.ready),
            t.payload.x.eq(self.i.payload.xt),
            o.payload.x.eq(xo),
            o.payload.tag.eq(Cat(free.all(), ~free.any())),
        ]
        return m


class FamnnNav(wiring.Component):
    """The top, ``famnn_nav``: one navigation decision per input, through valid/ready streams.

    Parameters
    ----------
    fixed : FixedModel
        Weights, labels, thresholds and the spec.
    parallel : int or "all"
        Categories compared per clock in each classifier (capped at its category count).
    seed : int
        The LFSR's reset state (1..65535).

    Ports
    -----
    i : In(stream.Signature(nav_input_layout)) - ``{xt: 5 x n, xo: 5 x n}``
    o : Out(stream.Signature(nav_output_layout)) - ``{action, t_class, o_class, stop,
        unfamiliar_t, unfamiliar_o, a: 5 x activation_width, noise: 5 x noise_width}``

    ``noise`` is ``N_int = v + 1``. The LFSR advances once per decision, when both
    classifiers' results are joined.

    Structure
    ---------
    ``i`` -> :class:`NavFork` -> FAMNN1 and FAMNN2 (:class:`~famnn.hw.sfam.FAMNNClassifier`)
    -> :class:`~famnn.hw.pipeline.Join` -> a stage of the classes, flags and noise
    (:class:`~famnn.hw.lfsr.NoiseLFSR`) -> :class:`~famnn.hw.nn3.NN3`'s two stages ->
    :class:`~famnn.hw.pipeline.OutputRegister` -> ``o``; each arrow a ``wiring.connect``
    of streams, up to the join.

    Timing
    ------
    ``B1 = ceil(C1 / P1)``, ``B2 = ceil(C2 / P2)``. Both classifiers start together on
    each accepted input and have the same pipeline depth ``D`` (the deeper one's), so
    they finish ``B2 - B1`` cycles apart. After the join come a register of the classes
    and noise, NN3's two registers, and the output register.

    * latency: ``max(B1, B2) + D + 5`` cycles from the accepting cycle to the first
      cycle the decision is valid (:attr:`latency`);
    * throughput: one decision every ``max(B1, B2)`` cycles (:attr:`interval`), so one
      per clock when ``P`` covers every category.
    """

    def __init__(self, *, fixed: FixedModel, parallel="all", seed: int = 0xACE1):
        C1, C2 = fixed.famnn1.n_categories, fixed.famnn2.n_categories
        p1 = parallel_lanes(parallel, C1, owner="FamnnNav")
        p2 = parallel_lanes(parallel, C2, owner="FamnnNav")
        self.seed = L.check_seed(seed)
        spec = fixed.spec
        self.fixed, self.spec, self.parallel = fixed, spec, parallel
        depth = max(
            FAMNNClassifier.min_depth(p1, math.ceil(C1 / p1)), FAMNNClassifier.min_depth(p2, math.ceil(C2 / p2))
        )
        self.c1 = FAMNNClassifier(spec=spec, net=fixed.famnn1, n_classes=S.N_TARGET_CLASSES, parallel=p1, depth=depth)
        self.c2 = FAMNNClassifier(
            spec=spec, net=fixed.famnn2, n_classes=S.N_OBSTACLE_CLASSES, parallel=p2, tag_width=GATE_WIDTH, depth=depth
        )
        self.nn3 = NN3(spec=spec, U=fixed.nn3.U, V=fixed.nn3.V, pipelined=True)
        self.lfsr = NoiseLFSR(spec=spec, seed=self.seed)
        super().__init__(
            {
                "i": In(stream.Signature(nav_input_layout(spec))),
                "o": Out(stream.Signature(nav_output_layout(spec))),
            }
        )

    @property
    def interval(self) -> int:
        return max(self.c1.interval, self.c2.interval)

    @property
    def latency(self) -> int:
        # The slower classifier, then the join register, NN3's registers, the output register.
        return max(self.c1.latency, self.c2.latency) + 1 + self.nn3.latency + OutputRegister.latency

    def elaborate(self, platform):
        m = Module()
        spec = self.spec
        m.submodules.fork = fork = NavFork(spec=spec)
        m.submodules.famnn1 = c1 = self.c1
        m.submodules.famnn2 = c2 = self.c2
        m.submodules.join = join = Join(a=c1.o.payload.shape(), b=c2.o.payload.shape())
        m.submodules.lfsr = rng = self.lfsr
        m.submodules.nn3 = nn3 = self.nn3
        m.submodules.result = result = OutputRegister(layout=self.o.payload.shape())
        wiring.connect(m, wiring.flipped(self.i), fork.i)
        wiring.connect(m, fork.famnn1, c1.i)
        wiring.connect(m, fork.famnn2, c2.i)
        wiring.connect(m, c1.o, join.a)
        wiring.connect(m, c2.o, join.b)
        wiring.connect(m, result.o, wiring.flipped(self.o))

        # After the join: J (classes, flags, noise) -> NN3's two stages -> the output register.
        stall = Signal()
        fire = join.o.valid & join.o.ready
        m.d.comb += [join.o.ready.eq(~stall), rng.advance.eq(fire), nn3.en.eq(~stall)]
        t, o = join.o.payload.a, join.o.payload.b
        gated_none, gated_all = o.tag[0], o.tag[1]
        o_class = Signal(5)
        m.d.comb += o_class.eq(Mux(gated_none, S.NO_OBSTACLE, Mux(gated_all, S.ALL_BLOCKED, o.label)))
        side = data.StructLayout(
            {
                "valid": 1,
                "t_class": unsigned(3),
                "o_class": unsigned(5),
                "unfamiliar_t": 1,
                "unfamiliar_o": 1,
                "noise": rng.noise.shape(),
            }
        )
        pipe = Pipeline(m, en=~stall)
        j0 = pipe.register(
            "j0",
            side,
            {
                "valid": fire,
                "t_class": t.label,
                "o_class": o_class,
                "unfamiliar_t": t.unfamiliar,
                # FAMNN2's flag only means something when FAMNN2 decided (not gated).
                "unfamiliar_o": o.unfamiliar & ~gated_none & ~gated_all,
                "noise": rng.noise,
            },
        )
        j1 = pipe.register("j1", side, j0)
        j2 = pipe.register("j2", side, j1)
        m.d.comb += [nn3.t_class.eq(j0.t_class), nn3.o_class.eq(j0.o_class), nn3.noise.eq(j0.noise)]

        p = result.i.payload
        m.d.comb += [
            result.i.valid.eq(j2.valid),
            stall.eq(j2.valid & ~result.i.ready),
            p.action.eq(nn3.action),
            p.t_class.eq(j2.t_class),
            p.o_class.eq(j2.o_class),
            p.stop.eq(nn3.stop),
            p.unfamiliar_t.eq(j2.unfamiliar_t),
            p.unfamiliar_o.eq(j2.unfamiliar_o),
            p.a.eq(nn3.a),
        ]
        m.d.comb += [p.noise[a].eq(j2.noise[a] + 1) for a in range(spec.n_actions)]
        return m
