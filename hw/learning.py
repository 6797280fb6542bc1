"""The simulated SFAM learner as a service: sessions, training on the hardware, and a hardware Learner.

A *learner session* owns one simulated :class:`famnn.hw.learner.SFAMLearner` and talks to it
only through its ports, as a host on a board would:

* :class:`AmaranthLearnerSession` - the Amaranth simulator, in this process;
* :class:`CocotbLearnerSession` - the learner's generated Verilog under cocotb (Verilator, or
  Icarus), in a simulator process that serves requests over a Unix socket
  (:mod:`famnn.hw.cocotb_tests.learner_server`). The Verilog is built once per
  :class:`LearnerConfig` (its folder is named by :meth:`LearnerConfig.tag`) and reused.

Both answer the same calls: :meth:`LearnerSession.commands` streams samples (learn or classify)
through ``i``/``o`` and returns, per command, the result and the category count after it;
:meth:`~LearnerSession.write` and :meth:`~LearnerSession.read` use the host port (``wr``,
``rd``/``rdata``) with the words of :mod:`famnn.model.memory`; :meth:`~LearnerSession.reset`
pulses the synchronous reset. :meth:`~LearnerSession.load` writes an :class:`IntSFAM` into the
memories and :meth:`~LearnerSession.read_model` reads the memories back into one.

On top of them:

* :func:`train_fixed_on_hardware`: the integer "trained" model (``FixedModel.trained``) learnt by
  streaming the quantised training sets through the simulated learner, FAMNN1 then FAMNN2, and
  read back through the host port (``famnn train --backend hdl``, docs/learning-hw.md);
* :class:`HardwareLearner`: the :class:`famnn.model.learning.Learner` of the hdl backend, one
  learner session per classifier, booted from an integer model through the host port.
"""

from __future__ import annotations

import copy
import json
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from contextlib import ExitStack
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from amaranth import ClockDomain, Module
from amaranth.back import verilog
from amaranth.sim import Simulator
from tqdm import tqdm

from famnn.hw import cosim
from famnn.hw.build import ports
from famnn.hw.learner import Outcome, SFAMLearner, Target
from famnn.hw.streams import CLOCK_PERIOD_S, bernoulli, transfer
from famnn.model.core.fixedpoint import FixedSpec, Quantiser
from famnn.model.core.io import write_if_changed
from famnn.model.fixed import FixedModel, IntNN3, IntSFAM
from famnn.model.learning import CLASSIFIERS, N_CLASSES, Learnt
from famnn.model.memory import layouts

LEARNER_TOP = "sfam_learner"
SIMULATORS = ("amaranth", *cosim.SIMULATORS)
AUTHKEY = b"famnn-learner"
DEFAULT_CAPACITY = {"famnn1": 16, "famnn2": 64}


class HardwareTrainingError(RuntimeError):
    """The simulated learner could not learn what was asked (a full memory), or disagrees with IntSFAM."""


@dataclass(frozen=True)
class LearnerConfig:
    """Everything the generated learner depends on: its spec, capacity, classes, threshold at reset,
    match-tracking step and categories per clock. One Verilog build per configuration."""

    spec: FixedSpec
    capacity: int
    n_classes: int
    theta: int
    step: int
    parallel: int = 1

    @classmethod
    def for_net(cls, net: IntSFAM, *, capacity: int, n_classes: int, parallel=1) -> LearnerConfig:
        """The learner that learns like ``net``: its threshold and step, ``capacity`` categories, ``parallel``
        of them per clock (``"all"``, or a number clamped to the capacity)."""
        P = capacity if parallel == "all" else min(int(parallel), int(capacity))
        return cls(
            spec=net.spec, capacity=int(capacity), n_classes=int(n_classes), theta=net.theta, step=net.step, parallel=P
        )

    def component(self) -> SFAMLearner:
        return SFAMLearner(
            spec=self.spec,
            capacity=self.capacity,
            n_classes=self.n_classes,
            theta=self.theta,
            step=self.step,
            parallel=self.parallel,
        )

    def tag(self) -> str:
        """The name of this configuration's build folder."""
        s = self.spec
        return (
            f"C{self.capacity}-K{self.n_classes}-theta{self.theta}-step{self.step}-P{self.parallel}-n{s.n}-m{s.m}"
            f"-sw{s.sum_width}"
        )

    def to_dict(self) -> dict:
        d = asdict(self)
        d["spec"] = self.spec.describe()["chosen"]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> LearnerConfig:
        return cls(**{**d, "spec": FixedSpec(**d["spec"])})


def describe_learner(config: LearnerConfig, component: SFAMLearner | None = None) -> dict:
    """The learner's ports (with their bit fields) and its configuration: what a testbench packs payloads by."""
    dut = component or config.component()
    return {
        "top": LEARNER_TOP,
        "clock": "clk, rising edge",
        "reset": "rst, synchronous, active high; aborts the command in flight, keeps the memories and count",
        "config": config.to_dict(),
        "data_width": dut.data_width,
        "word_width": dut.word_width,
        "outcomes": {o.name: o.value for o in Outcome},
        "targets": {t.name: t.value for t in Target},
        "ports": ports(dut),
    }


def generate_learner(config: LearnerConfig, directory: Path) -> dict:
    """Write sfam_learner.v and sfam_learner.json into ``directory`` (only when they change); the description."""
    directory = Path(directory)
    dut = config.component()
    write_if_changed(directory / f"{LEARNER_TOP}.v", verilog.convert(dut, name=LEARNER_TOP, emit_src=False))
    desc = describe_learner(config, dut)
    write_if_changed(directory / f"{LEARNER_TOP}.json", json.dumps(desc, indent=2) + "\n")
    return desc


def learner_build_dir(root: Path, config: LearnerConfig, *, sim: str) -> Path:
    return Path(root) / f"{sim}-{LEARNER_TOP}-{config.tag()}"


@dataclass(frozen=True)
class Result:
    """One command's result, as ``o`` delivers it, and the committed categories after it."""

    category: int
    label: int
    outcome: Outcome
    unfamiliar: int
    count: int


def _items(X, y, learn) -> list[tuple[list[int], int, int]]:
    X = np.asarray(X, dtype=np.int64)
    y = np.zeros(len(X), dtype=np.int64) if y is None else np.asarray(y, dtype=np.int64)
    if X.ndim != 2 or len(y) != len(X):
        raise ValueError(f"learner commands take codes (n, M) and n labels; got {X.shape} and {y.shape}")
    return [([int(v) for v in X[k]], int(y[k]), int(learn)) for k in range(len(X))]


class LearnerSession:
    """One simulated SFAMLearner, driven through its ports; the common part of both simulators.

    ``cycles`` counts the cycles of the commands (from the cycle that accepts each to the one that
    delivers its result, both included), ``seconds`` the wall time spent in the simulator.
    """

    simulator = "?"

    def __init__(self, config: LearnerConfig):
        self.config = config
        self.layout_w = layouts(config.spec, capacity=(config.capacity, config.capacity))["famnn1.w"]
        self.commands_run = 0
        self.cycles = 0
        self.seconds = 0.0

    # -- the ports ----------------------------------------------------------------------------
    def commands(self, X, y=None, *, learn: bool = True, idle: float = 0.0, backpressure: float = 0.0, seed: int = 5):
        """Stream the codes ``X`` (n, M) with labels ``y`` through ``i``; one :class:`Result` per command.

        ``learn``: learn each sample (else classify it); ``idle`` / ``backpressure``: the share of cycles
        with ``i.valid`` / ``o.ready`` held low (:func:`famnn.hw.streams.bernoulli`, seeds ``seed``, ``seed + 1``).
        """
        items = _items(X, y, learn)
        if not items:
            return []
        t = time.perf_counter()
        rows, cycles = self._commands(items, float(idle), float(backpressure), int(seed))
        self.seconds += time.perf_counter() - t
        self.commands_run += len(items)
        self.cycles += int(sum(cycles))
        self.last_cycles = list(cycles)
        return [Result(c, lab, Outcome(o), u, n) for c, lab, o, u, n in rows]

    def write(self, words):
        """Host writes ``(target, addr, data)``, in order (taken between commands)."""
        words = [(Target(t).value, int(a), int(d)) for t, a, d in words]
        t = time.perf_counter()
        self._write(words)
        self.seconds += time.perf_counter() - t

    def read(self, addresses) -> list[int]:
        """Host reads ``(target, addr)``, in order: the raw words."""
        addresses = [(Target(t).value, int(a)) for t, a in addresses]
        t = time.perf_counter()
        out = self._read(addresses)
        self.seconds += time.perf_counter() - t
        return [int(v) for v in out]

    def reset(self, cycles: int = 2):
        """Hold the synchronous reset for ``cycles`` clock edges."""
        self._reset(int(cycles))

    def status(self) -> tuple[int, int]:
        """The ``count`` and ``refused`` outputs now."""
        return tuple(int(v) for v in self._status())

    # -- words of famnn.model.memory ------------------------------------------------------------
    def pack(self, weights, norm=None) -> int:
        w = [int(v) for v in weights]
        return self.layout_w.pack(**{f"w{i}": v for i, v in enumerate(w)}, norm=sum(w) if norm is None else int(norm))

    def load(self, net: IntSFAM):
        """Write ``net``'s categories, labels, threshold and count through the host port (its stored norms
        if it has them)."""
        if net.n_categories > self.config.capacity:
            raise ValueError(
                f"the learner holds {self.config.capacity} categories, fewer than the {net.n_categories} to load"
            )
        norms = net.weights_.sum(axis=1) if net.norms_ is None else net.norms_
        words = [(Target.W, j, self.pack(w, nm)) for j, (w, nm) in enumerate(zip(net.weights_, norms))]
        words += [(Target.LABEL, j, int(v)) for j, v in enumerate(net.labels_)]
        words += [(Target.THETA, 0, int(net.theta)), (Target.COUNT, 0, net.n_categories)]
        self.write(words)

    def read_memories(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The committed categories read back through the host port: weights (count, 2M), labels, norms."""
        (count,) = self.read([(Target.COUNT, 0)])
        raw = self.read([(Target.W, j) for j in range(count)] + [(Target.LABEL, j) for j in range(count)])
        M2 = 2 * self.config.spec.m
        rows = [self.layout_w.unpack(w) for w in raw[:count]]
        W = np.array([[r[f"w{i}"] for i in range(M2)] for r in rows], dtype=np.int64).reshape(count, M2)
        norms = np.array([r["norm"] for r in rows], dtype=np.int64)
        return W, np.array(raw[count:], dtype=np.int64), norms

    def read_model(self, *, rho: float, epsilon: float, epochs: int = 1) -> IntSFAM:
        """The memories as an :class:`IntSFAM` of ``rho`` and ``epsilon`` (no capacity or classes set, as
        ``FixedModel.trained`` makes it). A stored norm that is not its weights' sum is kept (``norms_``)."""
        W, L, norms = self.read_memories()
        net = IntSFAM(spec=self.config.spec, rho=rho, epsilon=epsilon)
        net.weights_, net.labels_ = W, L
        net.norms_ = None if np.array_equal(norms, W.sum(axis=1)) else norms
        net.n_epochs_ = int(epochs)
        return net

    def stats(self) -> dict:
        return {
            "simulator": self.simulator,
            "config": self.config.to_dict(),
            "commands": self.commands_run,
            "cycles": self.cycles,
            "cycles_per_command": self.cycles / self.commands_run if self.commands_run else None,
            "seconds": self.seconds,
        }

    def close(self):
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class AmaranthLearnerSession(LearnerSession):
    """The learner in the Amaranth simulator, stepped one request at a time (``vcd``: a VCD of the session)."""

    simulator = "amaranth"

    def __init__(self, config: LearnerConfig, *, vcd=None):
        super().__init__(config)
        self.dut = dut = config.component()
        top = Module()
        top.domains.sync = self._cd = ClockDomain("sync")
        top.submodules.learner = dut
        self._request = None
        self._answer = None
        self._sim = Simulator(top)
        self._sim.add_clock(CLOCK_PERIOD_S)
        self._sim.add_testbench(self._testbench, background=True)
        self._vcd = None
        if vcd is not None:
            Path(vcd).parent.mkdir(parents=True, exist_ok=True)
            self._vcd = self._sim.write_vcd(str(vcd))
            self._vcd.__enter__()
        self._status()  # start the simulation: the testbench runs up to its first request

    async def _testbench(self, ctx):
        dut = self.dut
        p = dut.o.payload
        while True:
            if self._request is None:
                await ctx.tick()
                continue
            kind, args = self._request
            self._request = None
            if kind == "commands":
                items, idle, bp, seed = args
                payloads = [{"x": x, "label": lab, "learn": learn} for x, lab, learn in items]
                t = await transfer(
                    ctx,
                    dut,
                    payloads,
                    fields=[p.category, p.label, p.outcome, p.unfamiliar, dut.count],
                    idle=bernoulli(idle, seed),
                    backpressure=bernoulli(bp, seed + 1),
                )
                rows = [(int(c), int(lab), Outcome(o).value, int(u), int(n)) for c, lab, o, u, n in t.rows]
                self._answer = (rows, [d - a + 1 for a, d in zip(t.accepted, t.delivered)])
            elif kind == "write":
                for target, addr, data in args:
                    ctx.set(dut.wr.payload, {"target": Target(target), "addr": addr, "data": data})
                    ctx.set(dut.wr.valid, 1)
                    await ctx.tick().until(dut.wr.ready)
                ctx.set(dut.wr.valid, 0)
                self._answer = None, None
            elif kind == "read":
                back = []
                ctx.set(dut.rdata.ready, 1)
                for target, addr in args:
                    ctx.set(dut.rd.payload, {"target": Target(target), "addr": addr})
                    ctx.set(dut.rd.valid, 1)
                    await ctx.tick().until(dut.rd.ready)
                    ctx.set(dut.rd.valid, 0)
                    (word,) = await ctx.tick().sample(dut.rdata.payload).until(dut.rdata.valid)
                    back.append(int(word))
                ctx.set(dut.rdata.ready, 0)
                self._answer = back, None
            elif kind == "reset":
                ctx.set(self._cd.rst, 1)
                await ctx.tick().repeat(args)
                ctx.set(self._cd.rst, 0)
                self._answer = None, None
            elif kind == "status":
                self._answer = (ctx.get(dut.count), ctx.get(dut.refused)), None

    def _call(self, kind, args=None):
        self._request = (kind, args)
        while self._answer is None:
            self._sim.advance()
        answer, self._answer = self._answer, None
        return answer

    def _commands(self, items, idle, backpressure, seed):
        return self._call("commands", (items, idle, backpressure, seed))

    def _write(self, words):
        self._call("write", words)

    def _read(self, addresses):
        return self._call("read", addresses)[0]

    def _reset(self, cycles):
        self._call("reset", cycles)

    def _status(self):
        return self._call("status")[0]

    def close(self):
        if self._vcd is not None:
            self._vcd.__exit__(None, None, None)
            self._vcd = None


class CocotbLearnerSession(LearnerSession):
    """The learner's Verilog under cocotb, in a simulator process that serves requests.

    ``root``: the folder of build folders; this configuration's is :func:`learner_build_dir`, and a second
    session of the same configuration reuses its compiled model. ``build_seconds``: the time the build took
    (short when it was reused).
    """

    def __init__(self, config: LearnerConfig, *, simulator="verilator", root="build/hil", startup_timeout_s=900.0):
        super().__init__(config)
        if simulator not in cosim.SIMULATORS:
            raise ValueError(f"cocotb simulator must be one of {', '.join(cosim.SIMULATORS)}, not {simulator!r}")
        self.simulator = simulator
        d = learner_build_dir(Path(root), config, sim=simulator)
        generate_learner(config, d)
        self.directory = d
        self.build_dir = (d / "sim_build").resolve()
        t = time.perf_counter()
        self._runner = cosim.build(simulator, [d / f"{LEARNER_TOP}.v"], self.build_dir, top=LEARNER_TOP)
        self.build_seconds = time.perf_counter() - t
        self.log, self._xml = cosim.session_files(self.build_dir, "learner_server")
        self._tmp = tempfile.TemporaryDirectory(prefix="famnn-learner-")
        self.address = str(Path(self._tmp.name) / "socket")
        env = {"FAMNN_LEARNER_DESC": (d / f"{LEARNER_TOP}.json").resolve(), "FAMNN_LEARNER_ADDRESS": self.address}
        self._result = {}
        self._thread = threading.Thread(target=self._serve, args=(env,), daemon=True)
        self._thread.start()
        self._conn = self._connect(startup_timeout_s)

    def _serve(self, env):
        try:
            self._result["tests"] = cosim.run(
                self._runner,
                top=LEARNER_TOP,
                module="learner_server",
                build_dir=self.build_dir,
                extra_env=env,
                log=self.log,
                xml=self._xml,
            )
        except BaseException as e:  # reported by close() / the next call
            self._result["error"] = e

    def _connect(self, timeout_s):
        return cosim.connect_server(
            self.address,
            authkey=AUTHKEY,
            thread=self._thread,
            simulator=self.simulator,
            name="learner simulator",
            timeout_s=timeout_s,
            failure=self._failure,
        )

    def _failure(self, what: str) -> str:
        return cosim.server_failure(self.log, self._result.get("error", ""), what)

    def _call(self, *msg):
        try:
            self._conn.send(msg)
            kind, answer = self._conn.recv()
        except (EOFError, OSError):
            raise RuntimeError(self._failure("the learner simulator process stopped")) from None
        if kind != "ok":
            raise RuntimeError(f"the learner server answered {kind}: {answer}")
        return answer

    def _commands(self, items, idle, backpressure, seed):
        rows, cycles = self._call("commands", items, idle, backpressure, seed)
        return [tuple(r) for r in rows], cycles

    def _write(self, words):
        self._call("write", words)

    def _read(self, addresses):
        return self._call("read", addresses)

    def _reset(self, cycles):
        self._call("reset", cycles)

    def _status(self):
        return self._call("status")

    def close(self):
        if getattr(self, "_conn", None) is not None:
            try:
                self._conn.send(("close",))
                self._conn.recv()
            except (EOFError, OSError):
                pass
            self._conn.close()
            self._conn = None
        if getattr(self, "_thread", None) is not None:
            self._thread.join()
            self._thread = None
            tests = self._result.get("tests")
            if tests is None or tests[1]:
                raise RuntimeError(self._failure("the learner server test failed"))
            cosim.remove_session_files(self.log, self._xml)  # kept when the session failed
        if getattr(self, "_tmp", None) is not None:
            self._tmp.cleanup()
            self._tmp = None


def open_learner(config: LearnerConfig, *, simulator: str = "amaranth", root="build/hil") -> LearnerSession:
    """A session on ``simulator`` ("amaranth", "verilator" or "icarus") of the learner ``config`` describes."""
    if simulator not in SIMULATORS:
        raise ValueError(f"learner simulator must be one of {', '.join(SIMULATORS)}, not {simulator!r}")
    if simulator == "amaranth":
        return AmaranthLearnerSession(config)
    return CocotbLearnerSession(config, simulator=simulator, root=root)


def _capacity(capacity) -> dict:
    if capacity is None:
        return dict(DEFAULT_CAPACITY)
    if isinstance(capacity, dict):
        return {c: int(capacity[c]) for c in CLASSIFIERS}
    return dict(zip(CLASSIFIERS, (int(v) for v in capacity), strict=True))


def train_fixed_on_hardware(
    model, data, *, simulator="amaranth", parallel=1, capacity=None, root="build/hil", progress: bool = False
) -> tuple[FixedModel, dict]:
    """``FixedModel.trained`` learnt by the simulated hardware learner: ``(model, report)``.

    For FAMNN1 then FAMNN2: a learner with the float net's vigilance and match-tracking step
    (:class:`LearnerConfig`), ``capacity[c]`` categories (default 16 and 64) and ``parallel`` of them per
    clock, starts empty; the quantised training set streams through it ``epochs`` times (the float
    net's ``n_epochs_``, as ``FixedModel.trained`` fits), and the memories are read back through the
    host port. NN3 is the float one quantised, as in ``FixedModel.trained``.

    Raises :class:`HardwareTrainingError` when the learner refuses a sample (its memory is full): the
    model would then not be the one SFAM learns. ``progress``: a tqdm bar over the samples.
    """
    cap = _capacity(capacity)
    spec = FixedSpec()
    q = Quantiser(spec)
    sets = []
    for c in CLASSIFIERS:
        f = getattr(model, c)
        X, y = data[c]
        ref = IntSFAM(spec=spec, rho=f.rho, epsilon=f.epsilon)
        sets.append(
            (
                c,
                f,
                q(X),
                np.asarray(y, dtype=np.int64),
                LearnerConfig.for_net(ref, capacity=cap[c], n_classes=N_CLASSES[c], parallel=parallel),
            )
        )
    total = sum(len(X) * f.n_epochs_ for _, f, X, _, _ in sets)
    nets, report = {}, {"simulator": simulator, "parallel": parallel, "capacity": cap, "classifiers": {}}
    with ExitStack() as stack:
        # Both learners open (and build) at once: two simulator processes start side by side.
        t0 = time.perf_counter()
        with ThreadPoolExecutor(len(sets)) as pool:
            futures = [pool.submit(open_learner, config, simulator=simulator, root=root) for *_, config in sets]
        for fut in futures:  # every session that opened is closed, even when another failed
            if fut.exception() is None:
                stack.enter_context(fut.result())
        sessions = [fut.result() for fut in futures]
        open_seconds = time.perf_counter() - t0
        bar = stack.enter_context(
            tqdm(total=total, desc=f"train on {simulator}", unit="sample", disable=not progress, leave=False)
        )
        for (c, f, Xq, y, config), s in zip(sets, sessions):
            results, cycles = [], []
            for _ in range(f.n_epochs_):
                for k in range(len(Xq)):  # one command at a time: the bar moves with the hardware
                    results += s.commands(Xq[k : k + 1], y[k : k + 1])
                    cycles += s.last_cycles
                    bar.update(1)
            _, refused = s.status()
            if refused:
                raise HardwareTrainingError(
                    f"the hardware learner of {c} (capacity {config.capacity}) refused {refused} of its "
                    f"{len(results)} training samples: its memory is full, so its model would not be SFAM's; "
                    f"give a larger --capacity"
                )
            nets[c] = s.read_model(rho=f.rho, epsilon=f.epsilon, epochs=f.n_epochs_)
            cyc = np.asarray(cycles)
            report["classifiers"][c] = {
                "config": config.to_dict(),
                "samples": len(results),
                "categories": nets[c].n_categories,
                "outcomes": {o.name.lower(): sum(r.outcome == o for r in results) for o in Outcome},
                "cycles_total": int(cyc.sum()),
                "cycles_per_sample": {
                    "mean": float(cyc.mean()),
                    "median": float(np.median(cyc)),
                    "max": int(cyc.max()),
                },
                "build_seconds": getattr(s, "build_seconds", 0.0),
                "simulate_seconds": s.stats()["seconds"],
            }
        report["open_seconds"] = open_seconds
    fixed = FixedModel(
        spec=spec,
        famnn1=nets["famnn1"],
        famnn2=nets["famnn2"],
        nn3=IntNN3.from_float(model.nn3, spec),
        source="trained",
    )
    return fixed, report


class HardwareLearner:
    """The :class:`famnn.model.learning.Learner` of the simulated hardware: one SFAMLearner per classifier.

    Parameters
    ----------
    fixed : famnn.model.fixed.FixedModel
        The starting integer model. Each classifier's learner is generated empty (one build per
        :class:`LearnerConfig`, whatever the model) and booted with the model's categories through the
        host port (weights, stored norms, labels, theta, count).
    capacity : (C1, C2), {"famnn1": C1, "famnn2": C2} or None
        The learners' memories (default 16 and 64, :data:`famnn.model.memory.DEFAULT_CAPACITY`).
    simulator : "amaranth", "verilator" or "icarus"
    parallel : int or "all"
        The categories each learner compares per clock (clamped to its capacity).
    root : folder of the cocotb build folders.

    Notes
    -----
    :meth:`learn` sends one learn command and answers from the learner's result and its count. The
    learner then reads back, through the host port, the word and label of the category that learnt
    (nothing for a refused sample), and keeps them in :attr:`fixed`: a copy of the starting model
    whose FAMNN1 and FAMNN2 hold exactly the words of the hardware's memories. :meth:`state` returns
    it; a controller that decides with it decides with what the hardware learnt. The copy's
    ``capacity``, ``n_classes``, ``n_epochs_`` and ``n_refused_`` follow :class:`~famnn.model.learning.FixedLearner`'s,
    so a learnt model written by either is the same file.
    """

    def __init__(self, fixed, *, capacity=None, simulator: str = "amaranth", parallel=1, root="build/hil"):
        lay = layouts(fixed.spec, capacity=capacity)
        self.capacity = {c: lay[f"{c}.w"].depth for c in CLASSIFIERS}
        self.fixed = copy.deepcopy(fixed)
        self.sessions = {}
        self._closed_stats = {}
        for c in CLASSIFIERS:
            net = getattr(self.fixed, c)
            if net.n_categories > self.capacity[c]:
                raise ValueError(
                    f"HardwareLearner capacity of {c} is {self.capacity[c]}, "
                    f"below the {net.n_categories} categories the model holds"
                )
            net.capacity, net.n_classes = self.capacity[c], N_CLASSES[c]
        configs = {
            c: LearnerConfig.for_net(
                getattr(self.fixed, c), capacity=self.capacity[c], n_classes=N_CLASSES[c], parallel=parallel
            )
            for c in CLASSIFIERS
        }
        # Both learners open (and build) at once: under cocotb, two simulator processes start side by side.
        with ThreadPoolExecutor(len(configs)) as pool:
            futures = {c: pool.submit(open_learner, cfg, simulator=simulator, root=root) for c, cfg in configs.items()}
        try:
            for c, fut in futures.items():  # every session that opened is closed, even when another failed
                if fut.exception() is None:
                    self.sessions[c] = fut.result()
            for c, fut in futures.items():
                fut.result()
                self.sessions[c].load(getattr(self.fixed, c))
        except BaseException:
            self.close()
            raise

    def _session(self, classifier):
        if classifier not in CLASSIFIERS:
            raise ValueError(f"HardwareLearner classifier must be 'famnn1' or 'famnn2', not {classifier!r}")
        return self.sessions[classifier]

    def learn(self, classifier: str, x, label: int) -> Learnt:
        s = self._session(classifier)
        net = getattr(self.fixed, classifier)
        x = np.asarray(x, dtype=np.int64).reshape(1, -1)
        (r,) = s.commands(x, np.array([label], dtype=np.int64))
        refused, created = r.outcome == Outcome.REFUSED, r.outcome == Outcome.COMMITTED
        net.n_epochs_ += 1  # as IntSFAM.partial_fit counts one epoch per call
        if refused:
            net.n_refused_ += 1
        else:
            J = r.category
            word, lab = s.read([(Target.W, J), (Target.LABEL, J)])
            f = s.layout_w.unpack(word)
            w = np.array([f[f"w{i}"] for i in range(2 * net.spec.m)], dtype=np.int64)
            if f["norm"] != int(w.sum()):
                raise RuntimeError(
                    f"the {classifier} learner stored the norm {f['norm']} for category {J}, "
                    f"not the sum {int(w.sum())} of its weights"
                )
            if created:
                if J != net.n_categories:
                    raise RuntimeError(f"the {classifier} learner committed category {J}, not {net.n_categories}")
                net.weights_ = np.vstack([net.weights_, w[None]])
                net.labels_ = np.append(net.labels_, np.int64(lab))
            else:
                net.weights_ = net.weights_.copy()
                net.weights_[J] = w
            net.norms_ = None
        if r.count != net.n_categories:
            raise RuntimeError(f"the {classifier} learner counts {r.count} categories, its memories {net.n_categories}")
        return Learnt(category=-1 if refused else r.category, created=created, refused=refused, committed=r.count)

    def categories(self, classifier: str) -> int:
        self._session(classifier)  # checks the name
        return getattr(self.fixed, classifier).n_categories

    def state(self):
        return self.fixed

    def stats(self) -> dict:
        """Each classifier's session statistics; after :meth:`close`, those they had when it closed them."""
        if not self.sessions:
            return dict(self._closed_stats)
        return {c: s.stats() for c, s in self.sessions.items()}

    def close(self):
        if self.sessions:
            self._closed_stats = self.stats()
        for s in self.sessions.values():
            s.close()
        self.sessions = {}

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
