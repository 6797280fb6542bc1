"""The top, ``famnn_nav``: X_T and X_O in, the navigation decision out, through valid/ready streams."""

from __future__ import annotations

import math
import numbers

from amaranth import Array, Cat, Const, Module, Mux, ResetSignal, Signal, unsigned
from amaranth.lib import data, stream, wiring
from amaranth.lib.fifo import SyncFIFO
from amaranth.lib.wiring import In, Out

from famnn.hw.dsp import check_style, check_target
from famnn.hw.learner import SFAMLearner
from famnn.hw.lfsr import NoiseLFSR
from famnn.hw.nn3 import NN3
from famnn.hw.pipeline import OutputRegister, Pipeline, SkidBuffer, parallel_lanes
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


# famnn_nav's host port: the ``net`` of an access (two bits).
NET_FAMNN1, NET_FAMNN2, NET_NN3 = 0, 1, 2


def host_word_width(c1: FAMNNClassifier, c2: FAMNNClassifier, nn3: NN3) -> int:
    """Bits of famnn_nav's host data: the widest word of the classifiers' and NN3's memories."""
    return max(c1.data_width, c2.data_width, nn3.word_width)


def host_write_layout(c1: FAMNNClassifier, c2: FAMNNClassifier, nn3: NN3) -> data.StructLayout:
    """famnn_nav's host write: ``{net, target, addr, data}``; ``net`` 0 is FAMNN1, 1 FAMNN2 (the
    rest is SFAMLearner's and FAMNNClassifier's write), 2 NN3 (``target`` 0 ``nn3.u``, 1 ``nn3.v``);
    ``data`` as wide as the widest word (:func:`host_word_width`)."""
    wr, _ = host_layouts(
        index_width=max(c1.index_width, c2.index_width, 5),
        data_width=host_word_width(c1, c2, nn3),
        parity=c1.parity,
    )
    return data.StructLayout({"net": 2, **wr.members})


def host_read_layout(c1: FAMNNClassifier, c2: FAMNNClassifier) -> data.StructLayout:
    """famnn_nav's host read request: ``{net, target, addr}``."""
    _, rd = host_layouts(index_width=max(c1.index_width, c2.index_width, 5), data_width=1)
    return data.StructLayout({"net": 2, **rd.members})


def _user(user_width: int) -> dict:
    if isinstance(user_width, bool) or not isinstance(user_width, int):
        raise TypeError(f"famnn_nav user_width must be a non-negative integer, not {user_width!r}")
    if user_width < 0:
        raise ValueError(f"famnn_nav user_width must be a non-negative integer, not {user_width!r}")
    return {"user": unsigned(user_width)} if user_width else {}


def nav_input_layout(spec: FixedSpec, user_width: int = 0, *, learn: bool = False) -> data.StructLayout:
    """famnn_nav's input: the quantised X_T and X_O, and ``user_width`` side-band bits (none by
    default) that come out unchanged with the decision (famnn_axi's ``tlast``); with ``learn``,
    also ``learn_t``/``learn_o`` (FAMNN1 learns ``xt`` with label ``t_label``, FAMNN2 ``xo`` with
    ``o_label``) and the labels. A command with neither learn bit is an inference."""
    fields = {
        "xt": data.ArrayLayout(unsigned(spec.n), spec.m),
        "xo": data.ArrayLayout(unsigned(spec.n), spec.m),
        **_user(user_width),
    }
    if learn:
        fields |= {
            "learn_t": 1,
            "learn_o": 1,
            "t_label": unsigned(S.N_TARGET_CLASSES.bit_length()),
            "o_label": unsigned(S.N_OBSTACLE_CLASSES.bit_length()),
        }
    return data.StructLayout(fields)


def nav_output_layout(spec: FixedSpec, user_width: int = 0, *, parity: bool = False) -> data.StructLayout:
    """famnn_nav's output: the decision and every intermediate value a trace compares, with
    ``parity`` the flag ``parity_error`` (a word read for this decision failed its parity check),
    then the input's side-band bits (``user``, when ``user_width`` > 0)."""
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
            **({"parity_error": 1} if parity else {}),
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
        The weights, labels, thresholds and the spec the core boots with.
    parallel : int or "all"
        Categories compared per clock in each classifier (capped at its capacity).
    seed : int
        The LFSR's reset state (1..65535).
    capacity : (int, int), optional
        ``(C1, C2)``, the categories FAMNN1's and FAMNN2's memories hold, each at least its
        trained categories; default :data:`DEFAULT_CAPACITY` (16, 64).
    learn : bool
        The learn-mode top: learn commands on ``i``, an :class:`~famnn.hw.learner.SFAMLearner`
        per classifier owning its memories, results on ``lo`` (needs two blocks or more per
        classifier, so not ``parallel="all"``).
    user_width : int
        Side-band bits of each input, returned with its decision (default 0: no ``user`` field).
    seed_port : bool
        False (the default): reset loads ``seed`` into the LFSR. True: a port ``lfsr_seed``
        gives the state that reset loads (``seed`` when it is 0), as famnn_axi's SEED register.
    parity : bool
        A parity bit per word of the classifiers' memories and thresholds, generated on every
        host write and checked at every read (docs/hardware.md, "Parity per memory word"): a
        category whose weight or label word fails is left out of the choice, a failing
        threshold is used as read, and the decision is marked. Not with ``learn``.
    target : "generic" or "ecp5"
        Where the classifiers' multipliers keep their registers (:class:`~famnn.hw.dsp.Multiplier`):
        in the fabric (the default, for Xilinx, whose synthesis packs them into the DSP48E1) or
        inside ECP5 MULT18X18D blocks (``famnn verilog --target ecp5``, what ``famnn timing``
        measures). The behaviour and the latency are the same.
    nn3_products : "dsp" or "fabric"
        NN3's five products in multiplier blocks (the default) or in adders
        (:class:`~famnn.hw.dsp.Multiplier` ``style``; ``famnn verilog --nn3-products``): at P = all
        the classifiers' 156 products fill the LFE5U-85F's 156 MULT18X18D, so that point fits the
        ECP5 only with ``"fabric"``. The behaviour and the latency are the same.

    Ports
    -----
    i : In(stream.Signature(nav_input_layout)) - ``{xt: 5 x n, xo: 5 x n[, user][, learn_t,
        learn_o, t_label, o_label]}``
    o : Out(stream.Signature(nav_output_layout)) - ``{action, t_class, o_class, stop,
        unfamiliar_t, unfamiliar_o, a: 5 x activation_width, noise: 5 x noise_width[, user]}``
    wr : In(stream.Signature(host_write_layout)) - ``{net, target: Target, addr, data}``: a host
        write of a raw memory word of FAMNN1 (``net = 0``), FAMNN2 (``net = 1``) or NN3
        (``net = 2``: ``target`` 0 ``nn3.u`` at ``addr = t - 1``, 1 ``nn3.v`` at ``o - 1``; NN3's
        words carry no parity bit); net 3, and targets 2 and 3 of net 2, read 0 and ignore writes
    rd : In(stream.Signature(host_read_layout)) - ``{net, target, addr}``: a host read request
    rdata : Out(stream.Signature(data)) - the word read
    count_t, count_o : Out - FAMNN1's and FAMNN2's committed categories
    lo : Out(stream) ``{t, o}`` - the learners' results of a learn command (``learn`` only)
    refused_t, refused_o : Out(32) - the learners' refused samples (``learn`` only)
    lfsr_seed : In(16) - the LFSR's reset state (only with ``seed_port``)
    parity_error : Out(1) - with ``parity``: some decision since reset was marked (sticky); the
        decision itself carries ``parity_error`` in ``o``, and ``wr`` gains ``inject`` (store
        the word with its parity bit inverted, to test); ``rdata`` returns the word with its
        parity bit
    parity_errors : Out(32) - with ``parity``: the decisions marked since reset (saturating)

    ``noise`` is ``N_int = v + 1``. The LFSR advances once per decision, when both
    classifiers' results are joined.

    Host accesses
    -------------
    ``target`` and the words are those of :class:`famnn.hw.learner.SFAMLearner`'s host port
    (:class:`~famnn.hw.sfam.Target`, :mod:`famnn.model.memory`). An access takes effect between
    decisions, at ``i``: every input ``i`` accepted before the cycle the access is taken is
    decided (or learnt) with the old contents, every input after it with the new. To keep that
    order the access waits for a *quiet* core:

    * a request (``wr.valid`` or ``rd.valid``) closes ``i`` from the next cycle on (``host_hold``,
      a register: ``i.ready`` is the skid buffer's register and'ed with it);
    * the access is taken once the skid buffer is empty (what it held has been admitted, on
      credit as ever), neither classifier holds an input (every input it took has reached its
      output register, where the memories, the count and the threshold have all been read) and,
      in learn mode, no learn command is running;
    * an access to NN3's tables (net 2) also waits until neither classifier's output register
      holds a result: NN3 looks its classes up in the tables in the next cycle.

    Decisions past that point (the join's register, NN3's stages, the FIFO, the output register)
    have read everything they need and are not waited for, so back-pressure on ``o`` holds a host access
    back only when the FIFO is full and an input is still waiting in the skid buffer. A host that
    holds ``rd.valid`` high while leaving ``rdata`` untaken stalls the inputs.

    Structure
    ---------
    ``i`` -> :class:`~famnn.hw.pipeline.SkidBuffer` -> (credit gate) -> :class:`NavFork` ->
    FAMNN1 and FAMNN2 (:class:`~famnn.hw.sfam.FAMNNClassifier`, weights and labels in
    memories) -> the join (the earlier classifier's result waits in a register for the later
    one) -> a stage of the classes, flags and noise (:class:`~famnn.hw.lfsr.NoiseLFSR`) ->
    :class:`~famnn.hw.nn3.NN3`'s four stages -> a FIFO of :attr:`credits` entries ->
    :class:`~famnn.hw.pipeline.OutputRegister` -> ``o``. In learn mode a learn command leaves
    the skid buffer for the learners instead of the fork.

    Streams and stalls (issue 14)
    -----------------------------
    Everything between the skid buffer and the FIFO runs free: it never stalls, so no ready
    signal fans out to its registers. Instead the input is admitted on credit: an input enters
    only while fewer than :attr:`credits` decisions are in flight or queued, so the FIFO always
    has room for what comes out. The credit flag is a register, ``i.ready`` is the skid buffer's
    register (and low while reset is high), and ``o.ready`` reaches only the output register, the
    FIFO's read side and the credit counter: no path from ``i`` or ``o`` to the other is
    combinational.

    Timing
    ------
    ``B1 = ceil(C1 / P1)``, ``B2 = ceil(C2 / P2)`` over the capacities. Both classifiers start
    together on each accepted input and have the same pipeline depth ``D`` (the deeper one's), so
    they finish ``B2 - B1`` cycles apart.

    * latency: ``max(B1, B2) + D + 10`` cycles from the accepting cycle to the first cycle the
      decision is valid (:attr:`latency`): the skid buffer 1, the classifier ``B + D + 1``, the
      join register 1, NN3 5, the FIFO 1 and the output register 1;
    * throughput: one decision every ``max(B1, B2)`` cycles (:attr:`interval`), so one
      per clock when ``P`` covers every category.
    """

    def __init__(
        self,
        *,
        fixed: FixedModel,
        parallel="all",
        seed: int = 0xACE1,
        capacity=None,
        learn: bool = False,
        user_width: int = 0,
        seed_port: bool = False,
        parity: bool = False,
        target: str = "generic",
        nn3_products: str = "dsp",
    ):
        try:
            self.target = check_target(target, owner="FamnnNav")
            self.nn3_products = check_style(nn3_products, owner="FamnnNav nn3_products")
            C1, C2 = check_capacity(capacity, fixed)
            if not isinstance(learn, bool):
                raise TypeError(f"FamnnNav learn must be a bool, not {learn!r}")
            if not isinstance(parity, bool):
                raise TypeError(f"FamnnNav parity must be a bool, not {parity!r}")
            if parity and learn:
                raise ValueError(
                    "FamnnNav parity and learn exclude each other: the learner does not generate parity yet"
                )
            p1 = parallel_lanes(parallel, C1, owner="FamnnNav")
            p2 = parallel_lanes(parallel, C2, owner="FamnnNav")
            if learn and min(math.ceil(C1 / p1), math.ceil(C2 / p2)) < 2:
                raise ValueError(
                    f"FamnnNav learn needs at least two blocks per classifier (parallel below the capacity "
                    f"{C1}, {C2}), not parallel={parallel!r}"
                )
            self.seed = L.check_seed(seed)
            _user(user_width)
        except (TypeError, ValueError):
            self._MustUse__silence = True  # refused: never to be elaborated
            raise
        spec = fixed.spec
        self.fixed, self.spec, self.parallel, self.capacity = fixed, spec, parallel, (C1, C2)
        self.learn, self.user_width, self.parity = learn, user_width, parity
        depth = max(
            FAMNNClassifier.min_depth(p1, math.ceil(C1 / p1)), FAMNNClassifier.min_depth(p2, math.ceil(C2 / p2))
        )
        self.l1 = self.l2 = None
        if learn:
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
            tag_width=user_width,
            depth=depth,
            capacity=C1,
            host=not learn,
            learner=self.l1,
            parity=parity,
            target=target,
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
            parity=parity,
            target=target,
        )
        self.nn3 = NN3(
            spec=spec,
            U=fixed.nn3.U,
            V=fixed.nn3.V,
            pipelined=True,
            tables=True,
            target=target,
            products=nn3_products,
        )
        self.lfsr = NoiseLFSR(spec=spec, seed=self.seed, loadable=seed_port)
        ports = {
            "i": In(stream.Signature(nav_input_layout(spec, user_width, learn=learn))),
            "o": Out(stream.Signature(nav_output_layout(spec, user_width, parity=parity))),
        }
        if learn:
            l2_result = self.l2.o.payload.shape()
            ports |= {
                "lo": Out(stream.Signature(data.StructLayout({"t": self.l1.o.payload.shape(), "o": l2_result}))),
                "refused_t": Out(32),
                "refused_o": Out(32),
            }
        ports |= {
            "wr": In(stream.Signature(host_write_layout(self.c1, self.c2, self.nn3))),
            "rd": In(stream.Signature(host_read_layout(self.c1, self.c2))),
            "rdata": Out(stream.Signature(unsigned(host_word_width(self.c1, self.c2, self.nn3)))),
            "count_t": Out(self.c1.count.shape()),
            "count_o": Out(self.c2.count.shape()),
        }
        if seed_port:
            ports["lfsr_seed"] = In(L.WIDTH, init=self.seed)
        if parity:
            ports |= {"parity_error": Out(1), "parity_errors": Out(32)}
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
        wiring.connect(m, fork.famnn1, c1.i)
        wiring.connect(m, fork.famnn2, c2.i)
        wiring.connect(m, result.o, wiring.flipped(self.o))

        # A host request closes the input from the next cycle on (a register: no path from the
        # host port to i.ready is combinational); the access waits for a quiet core.
        hold = Signal(name="host_hold")
        m.d.sync += hold.eq(self.wr.valid | self.rd.valid)
        m.d.comb += [
            skid.i.payload.eq(self.i.payload),
            skid.i.valid.eq(self.i.valid & ~hold),
            self.i.ready.eq(skid.i.ready & ~hold),
        ]

        # Credits: an input enters the fork only while a FIFO entry is sure to be free for it.
        credit = Signal(name="credit_q")  # 0 at reset
        count = Signal(range(self.credits + 1), name="in_flight")
        sp = skid.o.payload
        m.d.comb += [fork.i.payload.xt.eq(sp.xt), fork.i.payload.xo.eq(sp.xo)]
        if self.user_width:
            m.d.comb += fork.i.payload.user.eq(sp.user)
        if not self.learn:
            m.d.comb += [fork.i.valid.eq(skid.o.valid & credit), skid.o.ready.eq(fork.i.ready & credit)]
            quiet = hold & ~skid.o.valid  # and, inside each classifier, no input in it
            # NN3 reads its tables one cycle after a classifier's result leaves its output
            # register: a write waits until no result is there either.
            tables_ok = c1.wr.ready & c2.wr.ready & ~c1.o.valid & ~c2.o.valid
            self._host(m, c1, c2, ok=quiet, tables_ok=tables_ok)
        else:
            self._learn(m, skid, fork, c1, c2, credit, hold)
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

        # After the join: J (classes, flags, noise) -> NN3's four stages -> the FIFO.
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
                **({"perr": 1} if self.parity else {}),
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
                # Every input goes through both classifiers, so both marks count, gated or not.
                **({"perr": t.parity_error | o.parity_error} if self.parity else {}),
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
        if self.parity:
            # The status: sticky flag and count of the decisions marked since reset. The count
            # saturates; its "full" is a register, so that no 32-bit compare precedes the adder.
            flag, errors = Signal(name="parity_flag"), Signal(32, name="parity_count")
            full = Signal(name="parity_count_full")
            m.d.comb += [p.parity_error.eq(stage.perr), self.parity_error.eq(flag), self.parity_errors.eq(errors)]
            with m.If(stage.valid & stage.perr):
                m.d.sync += flag.eq(1)
                with m.If(~full):
                    m.d.sync += [errors.eq(errors + 1), full.eq(errors == 0xFFFF_FFFE)]
        # The FIFO never refuses: the credits keep it from filling (w_rdy is not needed).
        m.d.comb += [
            queue.w_en.eq(stage.valid),
            queue.w_data.eq(p.as_value()),
            result.i.valid.eq(queue.r_rdy),
            result.i.payload.eq(queue.r_data),
            queue.r_en.eq(result.i.ready),
        ]
        return m

    def _learn(self, m, skid, fork, c1, c2, credit, hold):
        """Learn mode: a command with a learn bit leaves the skid buffer for the learners, once
        neither classifier holds an input; an inference goes to the fork on credit."""
        l1, l2 = self.l1, self.l2
        m.submodules.learn1, m.submodules.learn2 = l1, l2  # after the classifiers, which read their memories
        p = skid.o.payload
        sw = self.spec.sum_width
        # The classifiers' thresholds: copies of the learners', written with them by the host.
        theta = [Signal(sw, init=c.net.theta, reset_less=True, name=f"theta{k + 1}") for k, c in enumerate((c1, c2))]
        for c, lr, th in ((c1, l1, theta[0]), (c2, l2, theta[1])):
            m.d.comb += [c.committed.eq(lr.count), c.threshold.eq(th)]
        m.d.comb += [self.refused_t.eq(l1.refused), self.refused_o.eq(l2.refused)]
        empty = ~c1.busy & ~c2.busy  # no input in a classifier reads the memories or the thresholds
        learn = p.learn_t | p.learn_o
        cmd = Signal(self.i.payload.shape())
        need = Signal(2)  # the learners still to be given the command
        got = Signal(2)  # the learners whose result has been taken
        res = Signal(self.lo.payload.shape())
        with m.FSM(name="learn_fsm") as fsm:
            with m.State("IDLE"):
                m.d.comb += [
                    fork.i.valid.eq(skid.o.valid & ~learn & credit),
                    skid.o.ready.eq(Mux(learn, empty, fork.i.ready & credit)),
                ]
                with m.If(skid.o.valid & learn & empty):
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
        # The host waits for the commands taken before it: the skid buffer empty, no learn running.
        quiet = hold & ~skid.o.valid & fsm.ongoing("IDLE") & empty
        self._host(m, l1, l2, ok=quiet, tables_ok=~c1.o.valid & ~c2.o.valid)
        w = self.wr.payload
        for k, th in enumerate(theta):
            with m.If(self.wr.valid & self.wr.ready & (w.net == k) & (w.target == Target.THETA)):
                m.d.sync += th.eq(w.data[:sw])

    def _host(self, m, c1, c2, *, ok, tables_ok):
        """Route the host port to the classifier (or learner) ``net`` names, or to NN3's tables
        (net 2, when ``tables_ok``), when ``ok``; one read outstanding at a time. Net 3, and
        targets 2 and 3 of net 2, read as 0 and ignore writes."""
        m.d.comb += [self.count_t.eq(c1.count), self.count_o.eq(c2.count)]
        w, r = self.wr.payload, self.rd.payload
        nn3 = self.nn3
        busy = Signal(name="host_read_busy")  # a read was taken and its word not yet delivered on rdata
        for k, c in enumerate((c1, c2)):
            mine_w, mine_r = w.net == k, r.net == k
            m.d.comb += [
                c.wr.valid.eq(self.wr.valid & mine_w & ok),
                c.wr.payload.target.eq(w.target),
                c.wr.payload.addr.eq(w.addr),
                c.wr.payload.data.eq(w.data),
                *([c.wr.payload.inject.eq(w.inject)] if self.parity else []),
                c.rd.valid.eq(self.rd.valid & mine_r & ~busy & ok),
                c.rd.payload.target.eq(r.target),
                c.rd.payload.addr.eq(r.addr),
                c.rdata.ready.eq(self.rdata.ready),
            ]
        # NN3's tables (net 2; net 3 reads 0): read into a register, held until taken.
        # No access is taken while reset is high: reset does not clear the tables.
        t_ok = ok & tables_ok & ~ResetSignal()
        t_word = Signal(nn3.word_width, name="tables_rdata")
        t_valid = Signal(name="tables_rdata_valid")
        t_w = self.wr.valid & (w.net >= NET_NN3) & t_ok
        # A write of the tables taken is made in the next cycle, from registers, so that the
        # tables' write enables are a register, not the reset and the gates of the take (ECP5's
        # critical path at P = 4, issue 14). No decision reads the tables in that cycle
        # (``tables_ok``: the classifiers hold no input and no result); a read taken then reads
        # in the cycle after (``tables_reading``). Reset-less: a write taken lands.
        t_wen = Signal(name="tables_wr_en", reset_less=True)
        t_wtable = Signal(name="tables_wr_table", reset_less=True)
        t_waddr = Signal.like(w.addr, name="tables_wr_addr", reset_less=True)
        t_wdata = Signal(nn3.word_width, name="tables_wr_data", reset_less=True)
        m.d.sync += [
            t_wen.eq(t_w & (w.net == NET_NN3) & (w.target.as_value() < 2)),
            t_wtable.eq(w.target.as_value()[0]),
            t_waddr.eq(w.addr),
            t_wdata.eq(w.data),
        ]
        m.d.comb += [nn3.w_en.eq(t_wen), nn3.w_table.eq(t_wtable), nn3.w_addr.eq(t_waddr), nn3.w_data.eq(t_wdata)]
        ready_w = Array([c1.wr.ready & ok, c2.wr.ready & ok, t_ok, t_ok])[w.net]
        ready_r = Array([c1.rd.ready & ok, c2.rd.ready & ok, t_ok, t_ok])[r.net] & ~busy
        m.d.comb += [
            self.wr.ready.eq(ready_w),
            self.rd.ready.eq(ready_r),
            self.rdata.valid.eq(c1.rdata.valid | c2.rdata.valid | t_valid),
            self.rdata.payload.eq(Mux(t_valid, t_word, Mux(c2.rdata.valid, c2.rdata.payload, c1.rdata.payload))),
        ]
        # A read taken is looked up in the next cycle, from registers (``tables_reading``), so
        # that the gates of the take (the skid buffer, the classifiers' outputs) do not reach the
        # read register's enable through the tables' LUTRAM (ECP5's critical path at P = 1,
        # issue 14). Reads of the tables are in order with writes: a write taken in that cycle
        # writes at its end.
        t_reading = Signal(name="tables_reading")
        t_live, t_table, t_addr = Signal(), Signal(), Signal.like(r.addr, name="tables_raddr")
        m.d.comb += [nn3.r_table.eq(t_table), nn3.r_addr.eq(t_addr)]
        m.d.sync += t_reading.eq(self.rd.valid & self.rd.ready & (r.net >= NET_NN3))
        with m.If(self.rd.valid & self.rd.ready & (r.net >= NET_NN3)):
            m.d.sync += [
                t_live.eq((r.net == NET_NN3) & (r.target.as_value() < 2)),
                t_table.eq(r.target.as_value()[0]),
                t_addr.eq(r.addr),
            ]
        with m.If(t_reading):
            m.d.sync += [t_valid.eq(1), t_word.eq(Mux(t_live, nn3.r_data, 0))]
        with m.If(t_valid & self.rdata.ready):
            m.d.sync += t_valid.eq(0)
        with m.If(self.rd.valid & self.rd.ready):
            m.d.sync += busy.eq(1)
        with m.If(self.rdata.valid & self.rdata.ready):
            m.d.sync += busy.eq(0)
