"""The top, ``famnn_nav``: X_T and X_O in, the navigation decision out, through valid/ready streams."""

from __future__ import annotations

import math
import numbers

from amaranth import Cat, Module, Mux, Signal, unsigned
from amaranth.lib import data, stream, wiring
from amaranth.lib.wiring import In, Out

from famnn.hw.learner import SFAMLearner
from famnn.hw.lfsr import NoiseLFSR
from famnn.hw.nn3 import NN3
from famnn.hw.pipeline import Join, OutputRegister, Pipeline, parallel_lanes
from famnn.hw.sfam import FAMNNClassifier, Target, host_layouts, input_layout
from famnn.model import memory
from famnn.model.core import lfsr as L
from famnn.model.core import situations as S
from famnn.model.core.fixedpoint import FixedSpec
from famnn.model.fixed import FixedModel

# FAMNN2's side-band tag: the two gating bits of its input (docs/hardware.md).
GATE_WIDTH = 2

# The classifiers' capacities when none is given: famnn.model.memory's (FAMNN1, FAMNN2).
DEFAULT_CAPACITY = (memory.DEFAULT_CAPACITY["famnn1"], memory.DEFAULT_CAPACITY["famnn2"])


def check_capacity(capacity, fixed: FixedModel, *, owner: str = "FamnnNav") -> tuple[int, int]:
    """``(C1, C2)`` from a ``capacity`` argument: two integers, each at least its classifier's
    trained categories (None: :data:`DEFAULT_CAPACITY`, raised to the trained count if below)."""
    trained = (fixed.famnn1.n_categories, fixed.famnn2.n_categories)
    if capacity is None:
        return tuple(max(c, t) for c, t in zip(DEFAULT_CAPACITY, trained))
    message = f"{owner} capacity must be two positive integers (FAMNN1, FAMNN2), not {capacity!r}"
    if not isinstance(capacity, (tuple, list)) or len(capacity) != 2:
        raise TypeError(message)
    for c in capacity:
        if isinstance(c, bool) or not isinstance(c, numbers.Integral):
            raise TypeError(message)
    for name, c, t in zip(("famnn1", "famnn2"), capacity, trained):
        if c < max(t, 1):
            raise ValueError(f"{owner} capacity of {name} must be at least its {t} trained categories, not {c}")
    return int(capacity[0]), int(capacity[1])


def host_write_layout(c1: FAMNNClassifier, c2: FAMNNClassifier) -> data.StructLayout:
    """famnn_nav's host write: ``{net, target, addr, data}``; ``net`` 0 is FAMNN1, 1 is FAMNN2,
    the rest is SFAMLearner's and FAMNNClassifier's write, as wide as the wider classifier's."""
    wr, _ = host_layouts(index_width=max(c1.index_width, c2.index_width), data_width=max(c1.data_width, c2.data_width))
    return data.StructLayout({"net": 1, **wr.members})


def host_read_layout(c1: FAMNNClassifier, c2: FAMNNClassifier) -> data.StructLayout:
    """famnn_nav's host read request: ``{net, target, addr}``."""
    _, rd = host_layouts(index_width=max(c1.index_width, c2.index_width), data_width=1)
    return data.StructLayout({"net": 1, **rd.members})


def nav_input_layout(spec: FixedSpec, *, learn: bool = False) -> data.StructLayout:
    """famnn_nav's input: the quantised X_T and X_O; with ``learn``, also ``learn_t``/``learn_o``
    (FAMNN1 learns ``xt`` with label ``t_label``, FAMNN2 ``xo`` with ``o_label``) and the labels.
    A command with neither learn bit is an inference."""
    fields = {
        "xt": data.ArrayLayout(unsigned(spec.n), spec.m),
        "xo": data.ArrayLayout(unsigned(spec.n), spec.m),
    }
    if learn:
        fields |= {
            "learn_t": 1,
            "learn_o": 1,
            "t_label": unsigned(S.N_TARGET_CLASSES.bit_length()),
            "o_label": unsigned(S.N_OBSTACLE_CLASSES.bit_length()),
        }
    return data.StructLayout(fields)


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
        The weights, labels, thresholds and the spec the core boots with.
    parallel : int or "all"
        Categories compared per clock in each classifier (capped at its capacity).
    seed : int
        The LFSR's reset state (1..65535).
    capacity : (int, int), optional
        ``(C1, C2)``, the categories FAMNN1's and FAMNN2's memories hold, each at least its
        trained categories; default :data:`DEFAULT_CAPACITY` (16, 64).

    Ports
    -----
    i : In(stream.Signature(nav_input_layout)) - ``{xt: 5 x n, xo: 5 x n}``
    o : Out(stream.Signature(nav_output_layout)) - ``{action, t_class, o_class, stop,
        unfamiliar_t, unfamiliar_o, a: 5 x activation_width, noise: 5 x noise_width}``
    wr : In(stream.Signature(host_write_layout)) - ``{net, target: Target, addr, data}``: a host
        write of a raw memory word of FAMNN1 (``net = 0``) or FAMNN2 (``net = 1``)
    rd : In(stream.Signature(host_read_layout)) - ``{net, target, addr}``: a host read request
    rdata : Out(stream.Signature(data)) - the word read
    count_t, count_o : Out - FAMNN1's and FAMNN2's committed categories

    ``noise`` is ``N_int = v + 1``. The LFSR advances once per decision, when both
    classifiers' results are joined.

    Host accesses
    -------------
    ``target`` and the words are those of :class:`famnn.hw.learner.SFAMLearner`'s host port
    (:class:`~famnn.hw.sfam.Target`, :mod:`famnn.model.memory`). An access takes effect
    between decisions: while ``wr.valid`` or ``rd.valid`` is high, ``i`` accepts nothing, and
    the classifier takes the access once it issues no block of an earlier input. So each
    decision reads the memories either wholly before or wholly after a write. A host that holds
    ``rd.valid`` high while leaving ``rdata`` untaken stalls the decisions.

    Structure
    ---------
    ``i`` -> :class:`NavFork` -> FAMNN1 and FAMNN2 (:class:`~famnn.hw.sfam.FAMNNClassifier`,
    weights and labels in memories) -> :class:`~famnn.hw.pipeline.Join` -> a stage of the
    classes, flags and noise (:class:`~famnn.hw.lfsr.NoiseLFSR`) -> :class:`~famnn.hw.nn3.NN3`'s
    two stages -> :class:`~famnn.hw.pipeline.OutputRegister` -> ``o``; each arrow a
    ``wiring.connect`` of streams, up to the join.

    Timing
    ------
    ``B1 = ceil(C1 / P1)``, ``B2 = ceil(C2 / P2)`` over the capacities. Both classifiers start
    together on each accepted input and have the same pipeline depth ``D`` (the deeper
    one's), so they finish ``B2 - B1`` cycles apart. After the join come a register of the
    classes and noise, NN3's two registers, and the output register.

    * latency: ``max(B1, B2) + D + 5`` cycles from the accepting cycle to the first cycle the
      decision is valid (:attr:`latency`);
    * throughput: one decision every ``max(B1, B2)`` cycles (:attr:`interval`), so one per
      clock when ``P`` covers every category.
    """

    def __init__(self, *, fixed: FixedModel, parallel="all", seed: int = 0xACE1, capacity=None, learn: bool = False):
        C1, C2 = check_capacity(capacity, fixed)
        if not isinstance(learn, bool):
            raise TypeError(f"FamnnNav learn must be a bool, not {learn!r}")
        self.learn = learn
        p1 = parallel_lanes(parallel, C1, owner="FamnnNav")
        p2 = parallel_lanes(parallel, C2, owner="FamnnNav")
        self.seed = L.check_seed(seed)
        spec = fixed.spec
        self.fixed, self.spec, self.parallel, self.capacity = fixed, spec, parallel, (C1, C2)
        depth = max(
            FAMNNClassifier.min_depth(p1, math.ceil(C1 / p1)), FAMNNClassifier.min_depth(p2, math.ceil(C2 / p2))
        )
        self.l1 = self.l2 = None
        if learn:
            if min(math.ceil(C1 / p1), math.ceil(C2 / p2)) < 2:
                raise ValueError(
                    f"FamnnNav learn needs at least two blocks per classifier (parallel below the capacity "
                    f"{C1}, {C2}), not parallel={parallel!r}"
                )
            self.l1, self.l2 = (
                SFAMLearner(
                    spec=spec,
                    capacity=C,
                    n_classes=K,
                    theta=net.theta,
                    step=net.step,
                    parallel=P,
                    weights=net.weights_,
                    labels=net.labels_,
                    norms=getattr(net, "norms_", None),
                )
                for net, K, C, P in (
                    (fixed.famnn1, S.N_TARGET_CLASSES, C1, p1),
                    (fixed.famnn2, S.N_OBSTACLE_CLASSES, C2, p2),
                )
            )
        self.c1 = FAMNNClassifier(
            spec=spec,
            net=fixed.famnn1,
            n_classes=S.N_TARGET_CLASSES,
            parallel=p1,
            depth=depth,
            capacity=C1,
            host=not learn,
            learner=self.l1,
        )
        self.c2 = FAMNNClassifier(
            spec=spec,
            net=fixed.famnn2,
            n_classes=S.N_OBSTACLE_CLASSES,
            parallel=p2,
            tag_width=GATE_WIDTH,
            depth=depth,
            capacity=C2,
            host=not learn,
            learner=self.l2,
        )
        self.nn3 = NN3(spec=spec, U=fixed.nn3.U, V=fixed.nn3.V, pipelined=True)
        self.lfsr = NoiseLFSR(spec=spec, seed=self.seed)
        super().__init__(
            {
                "i": In(stream.Signature(nav_input_layout(spec, learn=learn))),
                "o": Out(stream.Signature(nav_output_layout(spec))),
                **(
                    {
                        "lo": Out(
                            stream.Signature(
                                data.StructLayout({"t": self.l1.o.payload.shape(), "o": self.l2.o.payload.shape()})
                            )
                        ),
                        "refused_t": Out(32),
                        "refused_o": Out(32),
                    }
                    if learn
                    else {}
                ),
                "wr": In(stream.Signature(host_write_layout(self.c1, self.c2))),
                "rd": In(stream.Signature(host_read_layout(self.c1, self.c2))),
                "rdata": Out(stream.Signature(unsigned(max(self.c1.data_width, self.c2.data_width)))),
                "count_t": Out(self.c1.count.shape()),
                "count_o": Out(self.c2.count.shape()),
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
        # Host accesses between decisions: no input is taken while one waits.
        host = self.wr.valid | self.rd.valid
        m.d.comb += [fork.i.payload.xt.eq(self.i.payload.xt), fork.i.payload.xo.eq(self.i.payload.xo)]
        if not self.learn:
            m.d.comb += [fork.i.valid.eq(self.i.valid & ~host), self.i.ready.eq(fork.i.ready & ~host)]
            self._host(m, c1, c2, ok=1)
        else:
            self._learn(m, fork, c1, c2, host)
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

    def _learn(self, m, fork, c1, c2, host):
        """Learn mode: a command with a learn bit goes to the learners, between decisions."""
        l1, l2 = self.l1, self.l2
        m.submodules.learn1, m.submodules.learn2 = l1, l2  # after the classifiers, which read their memories
        p = self.i.payload
        sw = self.spec.sum_width
        # The classifiers' thresholds: copies of the learners', written with them by the host.
        theta = [Signal(sw, init=c.net.theta, reset_less=True, name=f"theta{k + 1}") for k, c in enumerate((c1, c2))]
        for c, lr, th in ((c1, l1, theta[0]), (c2, l2, theta[1])):
            m.d.comb += [c.committed.eq(lr.count), c.threshold.eq(th)]
        m.d.comb += [self.refused_t.eq(l1.refused), self.refused_o.eq(l2.refused)]
        empty = ~c1.busy & ~c2.busy  # no decision reads the memories or the thresholds
        learn = p.learn_t | p.learn_o
        cmd = Signal(self.i.payload.shape())
        need = Signal(2)  # the learners still to be given the command
        got = Signal(2)  # the learners whose result has been taken
        res = Signal(self.lo.payload.shape())
        with m.FSM(name="learn_fsm") as fsm:
            with m.State("IDLE"):
                m.d.comb += fork.i.valid.eq(self.i.valid & ~learn & ~host)
                m.d.comb += self.i.ready.eq(Mux(learn, empty & ~host, fork.i.ready & ~host))
                with m.If(self.i.valid & learn & empty & ~host):
                    m.d.sync += [cmd.eq(p), need.eq(Cat(p.learn_t, p.learn_o)), got.eq(~Cat(p.learn_t, p.learn_o))]
                    m.d.sync += res.eq(0)
                    m.next = "LEARN"
            with m.State("LEARN"):
                for k, (lr, x, label) in enumerate(((l1, cmd.xt, cmd.t_label), (l2, cmd.xo, cmd.o_label))):
                    m.d.comb += [
                        lr.i.valid.eq(need[k]),
                        lr.i.payload.x.eq(x),
                        lr.i.payload.label.eq(label),
                        lr.i.payload.learn.eq(1),
                        lr.o.ready.eq(~got[k]),
                    ]
                    with m.If(lr.i.valid & lr.i.ready):
                        m.d.sync += need[k].eq(0)
                    with m.If(lr.o.valid & ~got[k]):
                        m.d.sync += [got[k].eq(1), (res.t if k == 0 else res.o).eq(lr.o.payload)]
                with m.If(got.all()):
                    m.next = "RESULT"
            with m.State("RESULT"):
                m.d.comb += [self.lo.valid.eq(1), self.lo.payload.eq(res)]
                with m.If(self.lo.ready):
                    m.next = "IDLE"
        ok = fsm.ongoing("IDLE") & empty  # the host first: a learn command waits for it
        self._host(m, l1, l2, ok=ok)
        w = self.wr.payload
        for k, th in enumerate(theta):
            with m.If(self.wr.valid & self.wr.ready & (w.net == k) & (w.target == Target.THETA)):
                m.d.sync += th.eq(w.data[:sw])

    def _host(self, m, c1, c2, *, ok):
        """Route the host port to the classifier (or learner) ``net`` names, when ``ok``; one read
        outstanding at a time."""
        m.d.comb += [self.count_t.eq(c1.count), self.count_o.eq(c2.count)]
        w, r = self.wr.payload, self.rd.payload
        busy = Signal()  # a read was taken and its word not yet delivered on rdata
        for k, c in enumerate((c1, c2)):
            mine_w, mine_r = w.net == k, r.net == k
            m.d.comb += [
                c.wr.valid.eq(self.wr.valid & mine_w & ok),
                c.wr.payload.target.eq(w.target),
                c.wr.payload.addr.eq(w.addr),
                c.wr.payload.data.eq(w.data),
                c.rd.valid.eq(self.rd.valid & mine_r & ~busy & ok),
                c.rd.payload.target.eq(r.target),
                c.rd.payload.addr.eq(r.addr),
                c.rdata.ready.eq(self.rdata.ready),
            ]
        m.d.comb += [
            self.wr.ready.eq(Mux(w.net, c2.wr.ready, c1.wr.ready) & ok),
            self.rd.ready.eq(Mux(r.net, c2.rd.ready, c1.rd.ready) & ~busy & ok),
            self.rdata.valid.eq(c1.rdata.valid | c2.rdata.valid),
            self.rdata.payload.eq(Mux(c2.rdata.valid, c2.rdata.payload, c1.rdata.payload)),
        ]
        with m.If(self.rd.valid & self.rd.ready):
            m.d.sync += busy.eq(1)
        with m.If(self.rdata.valid & self.rdata.ready):
            m.d.sync += busy.eq(0)
