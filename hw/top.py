"""The top, ``famnn_nav``: X_T and X_O in, the navigation decision out, through valid/ready streams."""

from __future__ import annotations

import math

from amaranth import Cat, Const, Module, Mux, Signal, unsigned
from amaranth.lib import data, stream, wiring
from amaranth.lib.fifo import SyncFIFO
from amaranth.lib.wiring import In, Out

from famnn.hw.lfsr import NoiseLFSR
from famnn.hw.nn3 import NN3
from famnn.hw.pipeline import OutputRegister, Pipeline, SkidBuffer, parallel_lanes
from famnn.hw.sfam import FAMNNClassifier, input_layout
from famnn.model.core import lfsr as L
from famnn.model.core import situations as S
from famnn.model.core.fixedpoint import FixedSpec
from famnn.model.fixed import FixedModel

# FAMNN2's side-band tag: the two gating bits of its input (docs/hardware.md).
GATE_WIDTH = 2


def _user(user_width: int) -> dict:
    if isinstance(user_width, bool) or not isinstance(user_width, int):
        raise TypeError(f"famnn_nav user_width must be a non-negative integer, not {user_width!r}")
    if user_width < 0:
        raise ValueError(f"famnn_nav user_width must be a non-negative integer, not {user_width!r}")
    return {"user": unsigned(user_width)} if user_width else {}


def nav_input_layout(spec: FixedSpec, user_width: int = 0) -> data.StructLayout:
    """famnn_nav's input: the quantised X_T and X_O, and ``user_width`` side-band bits (none by
    default) that come out unchanged with the decision (famnn_axi's ``tlast``)."""
    return data.StructLayout(
        {
            "xt": data.ArrayLayout(unsigned(spec.n), spec.m),
            "xo": data.ArrayLayout(unsigned(spec.n), spec.m),
            **_user(user_width),
        }
    )


def nav_output_layout(spec: FixedSpec, user_width: int = 0) -> data.StructLayout:
    """famnn_nav's output: the decision and every intermediate value a trace compares, then the
    input's side-band bits (``user``, when ``user_width`` > 0)."""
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
            **_user(user_width),
        }
    )


class NavFork(wiring.Component):
    """The fork of famnn_nav: one input to FAMNN1 and FAMNN2, taken by both in the same cycle.

    Ports
    -----
    i : In(stream.Signature(nav_input_layout)) - ``{xt, xo}``
    famnn1 : Out(stream.Signature(input_layout(tag user_width))) - ``x = xt``; ``tag`` the input's
        ``user`` bits, carried through FAMNN1 to the decision
    famnn2 : Out(stream.Signature(input_layout(tag 2))) - ``x = xo``; ``tag`` the gating bits:
        bit 0 "no obstacle" (every X_O code is Q: all cones free), bit 1 "all blocked" (none is)

    ``i.ready = famnn1.ready & famnn2.ready``, and each output is valid only when the other is
    ready, so an input goes to both or to neither. Combinational, latency 0.
    """

    latency = 0

    def __init__(self, *, spec: FixedSpec, user_width: int = 0):
        self.spec, self.user_width = spec, user_width
        super().__init__(
            {
                "i": In(stream.Signature(nav_input_layout(spec, user_width))),
                "famnn1": Out(stream.Signature(input_layout(spec, user_width))),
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
        if self.user_width:
            m.d.comb += t.payload.tag.eq(self.i.payload.user)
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
    user_width : int
        Side-band bits of each input, returned with its decision (default 0: no ``user`` field).
    seed_port : bool
        False (the default): reset loads ``seed`` into the LFSR. True: a port ``lfsr_seed``
        gives the state that reset loads (``seed`` when it is 0), as famnn_axi's SEED register.

    Ports
    -----
    i : In(stream.Signature(nav_input_layout)) - ``{xt: 5 x n, xo: 5 x n[, user]}``
    o : Out(stream.Signature(nav_output_layout)) - ``{action, t_class, o_class, stop,
        unfamiliar_t, unfamiliar_o, a: 5 x activation_width, noise: 5 x noise_width[, user]}``
    lfsr_seed : In(16) - the LFSR's reset state (only with ``seed_port``)

    ``noise`` is ``N_int = v + 1``. The LFSR advances once per decision, when both
    classifiers' results are joined.

    Structure
    ---------
    ``i`` -> :class:`~famnn.hw.pipeline.SkidBuffer` -> (credit gate) -> :class:`NavFork` ->
    FAMNN1 and FAMNN2 (:class:`~famnn.hw.sfam.FAMNNClassifier`) -> the join (the earlier
    classifier's result waits in a register for the later one) -> a stage of the classes, flags and
    noise (:class:`~famnn.hw.lfsr.NoiseLFSR`) -> :class:`~famnn.hw.nn3.NN3`'s three stages -> a
    FIFO of :attr:`credits` entries -> :class:`~famnn.hw.pipeline.OutputRegister` -> ``o``.

    Streams and stalls (issue 14)
    -----------------------------
    Everything between the skid buffer and the FIFO runs free: it never stalls, so no ready
    signal fans out to its registers. Instead the input is admitted on credit: an input enters
    only while fewer than :attr:`credits` decisions are in flight or queued, so the FIFO always
    has room for what comes out. The credit flag is a register, ``i.ready`` is the skid buffer's
    register (and low while reset is high), and ``o.ready`` reaches only the output register, the
    FIFO's read side and the credit counter: no port-to-port path is combinational.

    Timing
    ------
    ``B1 = ceil(C1 / P1)``, ``B2 = ceil(C2 / P2)``. Both classifiers start together on
    each accepted input and have the same pipeline depth ``D`` (the deeper one's), so
    they finish ``B2 - B1`` cycles apart.

    * latency: ``max(B1, B2) + D + 8`` cycles from the accepting cycle to the first cycle the
      decision is valid (:attr:`latency`): the skid buffer 1, the classifier ``B + D + 1``, the
      join register 1, NN3 3, the FIFO 1 and the output register 1;
    * throughput: one decision every ``max(B1, B2)`` cycles (:attr:`interval`), so one
      per clock when ``P`` covers every category.
    """

    def __init__(
        self, *, fixed: FixedModel, parallel="all", seed: int = 0xACE1, user_width: int = 0, seed_port: bool = False
    ):
        C1, C2 = fixed.famnn1.n_categories, fixed.famnn2.n_categories
        p1 = parallel_lanes(parallel, C1, owner="FamnnNav")
        p2 = parallel_lanes(parallel, C2, owner="FamnnNav")
        self.seed = L.check_seed(seed)
        _user(user_width)
        spec = fixed.spec
        self.fixed, self.spec, self.parallel, self.user_width = fixed, spec, parallel, user_width
        depth = max(
            FAMNNClassifier.min_depth(p1, math.ceil(C1 / p1)), FAMNNClassifier.min_depth(p2, math.ceil(C2 / p2))
        )
        self.c1 = FAMNNClassifier(
            spec=spec, net=fixed.famnn1, n_classes=S.N_TARGET_CLASSES, parallel=p1, tag_width=user_width, depth=depth
        )
        self.c2 = FAMNNClassifier(
            spec=spec, net=fixed.famnn2, n_classes=S.N_OBSTACLE_CLASSES, parallel=p2, tag_width=GATE_WIDTH, depth=depth
        )
        self.nn3 = NN3(spec=spec, U=fixed.nn3.U, V=fixed.nn3.V, pipelined=True)
        self.lfsr = NoiseLFSR(spec=spec, seed=self.seed, loadable=seed_port)
        ports = {
            "i": In(stream.Signature(nav_input_layout(spec, user_width))),
            "o": Out(stream.Signature(nav_output_layout(spec, user_width))),
        }
        if seed_port:
            ports["lfsr_seed"] = In(L.WIDTH, init=self.seed)
        super().__init__(ports)

    @property
    def interval(self) -> int:
        return max(self.c1.interval, self.c2.interval)

    @property
    def latency(self) -> int:
        # The skid buffer, the slower classifier, the join register, NN3's registers, the FIFO,
        # the output register.
        return (
            SkidBuffer.latency
            + max(self.c1.latency, self.c2.latency)
            + 1
            + self.nn3.latency
            + 1
            + OutputRegister.latency
        )

    @property
    def credits(self) -> int:
        """Decisions that may be in flight or queued at once: enough for one input every
        :attr:`interval` cycles over the whole latency, and the FIFO's depth."""
        inner = self.latency - SkidBuffer.latency
        return -(-(inner + 2) // self.interval) + 1

    def elaborate(self, platform):
        m = Module()
        spec = self.spec
        m.submodules.skid = skid = SkidBuffer(layout=self.i.payload.shape())
        m.submodules.fork = fork = NavFork(spec=spec, user_width=self.user_width)
        m.submodules.famnn1 = c1 = self.c1
        m.submodules.famnn2 = c2 = self.c2
        m.submodules.lfsr = rng = self.lfsr
        m.submodules.nn3 = nn3 = self.nn3
        out_layout = self.o.payload.shape()
        width = out_layout.size
        m.submodules.queue = queue = SyncFIFO(width=width, depth=self.credits)
        m.submodules.result = result = OutputRegister(layout=out_layout)
        wiring.connect(m, wiring.flipped(self.i), skid.i)
        wiring.connect(m, fork.famnn1, c1.i)
        wiring.connect(m, fork.famnn2, c2.i)
        wiring.connect(m, result.o, wiring.flipped(self.o))

        # Credits: an input enters the fork only while a FIFO entry is sure to be free for it.
        credit = Signal(name="credit_q")  # 0 at reset
        count = Signal(range(self.credits + 1), name="in_flight")
        m.d.comb += [
            fork.i.payload.eq(skid.o.payload),
            fork.i.valid.eq(skid.o.valid & credit),
            skid.o.ready.eq(fork.i.ready & credit),
        ]
        took = fork.i.valid & fork.i.ready
        gave = self.o.valid & self.o.ready
        nxt = Signal.like(count, name="in_flight_next")
        m.d.comb += nxt.eq(count + took - gave)
        m.d.sync += [count.eq(nxt), credit.eq(nxt < self.credits)]

        # The join: the classifiers never stall (their results are always taken); the one that
        # finishes first holds its result in a register until the other's arrives, which is
        # always before its own next result (both take each input in the same cycle, and the next
        # input only when the slower one has issued all its blocks).
        m.d.comb += [c1.o.ready.eq(1), c2.o.ready.eq(1)]
        if c1.latency == c2.latency:
            t, o, fire = c1.o.payload, c2.o.payload, c2.o.valid
        else:
            early, late = (c1, c2) if c1.latency < c2.latency else (c2, c1)
            held = Signal.like(early.o.payload, name="early_held")
            with m.If(early.o.valid):
                m.d.sync += held.eq(early.o.payload)
            t, o = (held, c2.o.payload) if early is c1 else (c1.o.payload, held)
            fire = late.o.valid

        # After the join: J (classes, flags, noise) -> NN3's three stages -> the FIFO.
        m.d.comb += [rng.advance.eq(fire), nn3.en.eq(1)]
        if rng.loadable:
            m.d.comb += rng.reset_seed.eq(self.lfsr_seed)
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
                "user": unsigned(max(1, self.user_width)),
            }
        )
        pipe = Pipeline(m, en=Const(1))
        stage = pipe.register(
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
                "user": t.tag if self.user_width else 0,
            },
        )
        m.d.comb += [nn3.t_class.eq(stage.t_class), nn3.o_class.eq(stage.o_class), nn3.noise.eq(stage.noise)]
        for k in range(1, nn3.latency + 1):
            stage = pipe.register(f"j{k}", side, stage)

        p = Signal(out_layout, name="decision")
        m.d.comb += [
            p.action.eq(nn3.action),
            p.t_class.eq(stage.t_class),
            p.o_class.eq(stage.o_class),
            p.stop.eq(nn3.stop),
            p.unfamiliar_t.eq(stage.unfamiliar_t),
            p.unfamiliar_o.eq(stage.unfamiliar_o),
            p.a.eq(nn3.a),
        ]
        m.d.comb += [p.noise[a].eq(stage.noise[a] + 1) for a in range(spec.n_actions)]
        if self.user_width:
            m.d.comb += p.user.eq(stage.user)
        # The FIFO never refuses: the credits keep it from filling (w_rdy is not needed).
        m.d.comb += [
            queue.w_en.eq(stage.valid),
            queue.w_data.eq(p.as_value()),
            result.i.valid.eq(queue.r_rdy),
            result.i.payload.eq(queue.r_data),
            queue.r_en.eq(result.i.ready),
        ]
        return m
