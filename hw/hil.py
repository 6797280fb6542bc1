"""Hardware in the loop: the world's decisions computed by the simulated famnn_nav.

A *session* owns one simulated instance of the hardware and answers
``decide(xt_codes, xo_codes, lfsr_state)`` by streaming the codes through it
and reading the decisions back. Two sessions exist:

* :class:`AmaranthHil` - the Amaranth simulator, in this process;
* :class:`CocotbHil` - the generated Verilog under cocotb (Verilator, or
  Icarus when installed), in a simulator process that serves requests over a
  Unix socket (:mod:`famnn.hw.cocotb_tests.hil_server`);
* :class:`NativeHil` - the generated Verilog verilated into a shared library with
  a C++ driver (:mod:`famnn.hw.native`), called through ctypes: no Python per
  clock. It also steps a whole batch of worlds (:meth:`NativeHil.batch`), one
  decision per vehicle streamed through the one instance.

:class:`HdlController` is the world's controller on top of a session, one per
vehicle. Every vehicle runs the same controller, so a run with several
vehicles shares one simulated instance: before each decision the testbench
loads the vehicle's LFSR state into the instance's one state register
(``lfsr.state``) and after it reads the advanced state back. Between two
decisions the pipeline is empty and the LFSR is the only state the design
keeps, so this is exactly equivalent to one instance per vehicle, at the cost
of one instance.

Waveforms: ``world_step`` and ``vehicle`` are set before each decision (in the
Amaranth VCD as extra traces; in Verilog through the ``famnn_hil`` wrapper's
two marker inputs), so a viewer can jump from step to step.
"""

from __future__ import annotations

import tempfile
import threading
import time
from contextlib import ExitStack
from pathlib import Path

import numpy as np
from amaranth import Signal
from amaranth.lib import wiring
from amaranth.sim import Simulator

from famnn.hw import cosim
from famnn.hw.learning import HardwareLearner
from famnn.hw.native import NativeNav, build_native
from famnn.hw.reference import RowCodec
from famnn.hw.sfam import Target
from famnn.hw.streams import CLOCK_PERIOD_S, payloads, transfer
from famnn.hw.top import FamnnNav
from famnn.model.controller import Decision
from famnn.model.core.fixedpoint import Quantiser
from famnn.model.fixed import fixed_decision
from famnn.model.learning import CLASSIFIERS
from famnn.model.memory import layouts
from famnn.sim.batch import BatchWorld
from famnn.sim.run import first_vehicle_lfsr_states

SIMULATORS = ("amaranth", "verilator", "icarus", "native")
AUTHKEY = b"famnn-hil"


class HilSession:
    """The common part: statistics, the learners it made, and the context-manager protocol."""

    simulator = "?"
    # Whether :meth:`learner` gives a learner whose learning the session's decisions follow.
    can_learn = False

    def __init__(self, fixed, parallel):
        self.fixed, self.parallel = fixed, parallel
        self.codec = RowCodec(fixed.spec)
        self.decisions = 0
        self.cycles = 0
        self.seconds = 0.0
        self._learners = []

    def _owned(self, learner):
        """``learner``, closed with this session: its simulators (a cocotb learner's) end with it."""
        self._learners.append(learner)
        return learner

    def _close_learners(self):
        while self._learners:
            self._learners.pop().close()

    def decide(self, xt_q, xo_q, state: int, *, step: int = 0, vehicle: int = 0):
        """Decide rows (n, 5) of codes from LFSR ``state``: (rows, new state, cycles).

        The rows are famnn_nav's outputs, one column per output field (``self.codec.columns``).
        """
        xt_q, xo_q = np.asarray(xt_q, dtype=np.int64), np.asarray(xo_q, dtype=np.int64)
        t = time.perf_counter()
        rows, state, cycles = self._decide(xt_q, xo_q, int(state), int(step), int(vehicle))
        self.seconds += time.perf_counter() - t
        self.decisions += len(xt_q)
        self.cycles += cycles
        return rows, state, cycles

    def controllers(self, *, lfsr_seeds) -> list[HdlController]:
        """One :class:`HdlController` per vehicle on this session, vehicle ``k`` starting from ``lfsr_seeds[k]``.

        The world's runner (:func:`famnn.sim.run.make_controllers`) asks the session for its
        controllers, so that the world layer never imports the hardware.
        """
        return [HdlController(self, lfsr_seed=s, vehicle=k) for k, s in enumerate(lfsr_seeds)]

    def learner(self, *, capacity=None):
        """The learner of a run that learns on this session (``famnn run --backend hdl --learn``)."""
        raise ValueError(
            f"the {self.simulator} hdl session has no learner: a learning run writes what the hardware learner "
            f"learns into famnn_nav's memories through the session's host port"
        )

    def stats(self) -> dict:
        s = self.seconds or float("nan")
        return {
            "simulator": self.simulator,
            "parallel": self.parallel,
            "decisions": self.decisions,
            "cycles": self.cycles,
            "cycles_per_decision": self.cycles / self.decisions if self.decisions else None,
            "decisions_per_s": self.decisions / s if self.decisions else None,
            "cycles_per_s": self.cycles / s if self.decisions else None,
        }

    def close(self):
        self._close_learners()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class AmaranthHil(HilSession):
    """famnn_nav in the Amaranth simulator, stepped one request at a time.

    ``vcd``: write a VCD (and a GTKWave save file beside it) of the whole run.
    """

    simulator = "amaranth"
    can_learn = True

    def __init__(self, fixed, *, parallel="all", vcd=None, capacity=None):
        super().__init__(fixed, parallel)
        self._vcd = vcd
        self._sim = None
        self._stack = ExitStack()
        self.dut = FamnnNav(fixed=fixed, parallel=parallel, capacity=capacity)

    def _start(self):
        """The simulator of :attr:`dut` (and its VCD writer), made on the first request."""
        if self._sim is not None:
            return
        dut = self.dut
        self.world_step = Signal(32, name="world_step")
        self.vehicle = Signal(16, name="vehicle")
        self._fields = self.codec.signals(dut.o.payload)
        self._request = None
        self._answer = None
        self._sim = Simulator(dut)
        self._sim.add_clock(CLOCK_PERIOD_S)
        self._sim.add_testbench(self._testbench, background=True)
        vcd = self._vcd
        if vcd is not None:
            vcd = Path(vcd)
            vcd.parent.mkdir(parents=True, exist_ok=True)
            traces = [
                self.world_step,
                self.vehicle,
                dut.i.valid,
                dut.i.ready,
                dut.i.payload,
                dut.o.valid,
                dut.o.ready,
                dut.o.payload,
                dut.lfsr.state,
                dut.wr.valid,
                dut.wr.ready,
                dut.wr.payload,
            ]
            self._stack.enter_context(self._sim.write_vcd(str(vcd), str(vcd.with_suffix(".gtkw")), traces=traces))

    def learner(self, *, capacity=None) -> NavLearner:
        """A :class:`NavLearner` that writes what it learns into this session's famnn_nav.

        famnn_nav is made again at the learner's capacity if it differs (before any decision)."""
        lr = NavLearner(self, capacity=capacity)
        want = tuple(lr.capacity[c] for c in CLASSIFIERS)
        if want != self.dut.capacity:
            if self._sim is not None:
                lr.close()
                raise ValueError(
                    f"the hdl session has run famnn_nav with capacity {self.dut.capacity}: ask for its learner "
                    f"(capacity {want}) before the first decision"
                )
            for obj in (self.dut, *vars(self.dut).values()):  # never elaborated: replaced
                if isinstance(obj, wiring.Component):
                    obj._MustUse__silence = True
            self.dut = FamnnNav(fixed=self.fixed, parallel=self.parallel, capacity=want)
        return self._owned(lr)

    def host_write(self, words) -> int:
        """Write ``(net, target, addr, data)`` words through famnn_nav's host port; the cycles it took."""
        self._start()
        self._request = ("write", list(words))
        while self._answer is None:
            self._sim.advance()
        answer, self._answer = self._answer, None
        return answer

    async def _testbench(self, ctx):
        dut = self.dut
        while True:
            if self._request is None:
                await ctx.tick()
                continue
            request, self._request = self._request, None
            if request[0] == "write":
                cycles = 0
                for net, target, addr, data in request[1]:
                    ctx.set(dut.wr.payload, {"net": net, "target": target, "addr": addr, "data": data})
                    ctx.set(dut.wr.valid, 1)
                    while True:
                        ready = ctx.get(dut.wr.ready)  # the write is taken on this edge
                        await ctx.tick()
                        cycles += 1
                        if ready:
                            break
                    ctx.set(dut.wr.valid, 0)
                self._answer = cycles
                continue
            _, XT, XO, state, step, vehicle = request
            ctx.set(self.world_step, step)
            ctx.set(self.vehicle, vehicle)
            ctx.set(dut.lfsr.state, state)
            out = await transfer(ctx, dut, payloads(xt=XT, xo=XO), fields=self._fields)
            self._answer = (np.array(out.rows, dtype=np.int64), int(ctx.get(dut.lfsr.state)), out.cycles)

    def _decide(self, XT, XO, state, step, vehicle):
        self._start()
        self._request = ("decide", XT, XO, state, step, vehicle)
        while self._answer is None:
            self._sim.advance()
        answer, self._answer = self._answer, None
        return answer

    def close(self):
        self._close_learners()
        self._stack.close()


class CocotbHil(HilSession):
    """famnn_nav's Verilog under cocotb, in a simulator process that serves decisions and host writes.

    ``waves``: "vcd" or "fst" (Verilator), "fst" (Icarus); ``wave_path``: where to copy the dump when
    the session closes. ``root``: the folder of build folders (one per parametrisation).
    ``capacity``: ``(C1, C2)`` of famnn_nav's memories (None: 16, 64); a learning run's learner must
    have the same (:meth:`learner`). ``learner_root``: the build folders of the learner's Verilog
    (default ``root``).
    """

    can_learn = True

    def __init__(
        self,
        fixed,
        *,
        parallel=1,
        simulator="verilator",
        root="build/hil",
        waves=None,
        wave_path=None,
        startup_timeout_s: float = 900.0,
        capacity=None,
        learner_root=None,
    ):
        super().__init__(fixed, parallel)
        if simulator not in cosim.SIMULATORS:
            raise ValueError(f"cocotb simulator must be one of {', '.join(cosim.SIMULATORS)}, not {simulator!r}")
        if waves == "vcd" and simulator == "icarus":
            raise ValueError("cocotb's Icarus flow writes FST waveforms: use --fst")
        self.simulator = simulator
        self.waves, self.wave_path = waves, Path(wave_path) if wave_path else None
        self.capacity = capacity_pair(fixed, capacity)
        self.learner_root = Path(learner_root or root)
        d = cosim.build_dir_for(
            Path(root),
            sim=simulator,
            top=cosim.HIL_TOP,
            parallel=parallel,
            n=fixed.spec.n,
            waves=waves,
            capacity=None if self.capacity == capacity_pair(fixed, None) else self.capacity,
        )
        cosim.prepare(fixed, d, parallel=parallel, hil=True, capacity=self.capacity)
        self.build_dir = (d / "sim_build").resolve()
        t = time.perf_counter()
        self._runner = cosim.build(
            simulator, cosim.sources(d, hil=True), self.build_dir, top=cosim.HIL_TOP, waves=waves
        )
        self.build_seconds = time.perf_counter() - t
        self.log, self._xml = cosim.session_files(self.build_dir, "hil_server")
        self._tmp = tempfile.TemporaryDirectory(prefix="famnn-hil-")
        self.address = str(Path(self._tmp.name) / "socket")
        env = {**cosim.model_env(d), "FAMNN_HIL_ADDRESS": self.address}
        self._result = {}
        self._thread = threading.Thread(target=self._serve, args=(env,), daemon=True)
        self._thread.start()
        self._conn = self._connect(startup_timeout_s)

    def _serve(self, env):
        args = []
        if self.waves and self.simulator == "verilator":
            args = ["--trace-file", str(self.build_dir / f"hil.{self.waves}")]
        try:
            self._result["tests"] = cosim.run(
                self._runner,
                top=cosim.HIL_TOP,
                module="hil_server",
                build_dir=self.build_dir,
                extra_env=env,
                waves=bool(self.waves),
                test_args=args,
                log=self.log,
                xml=self._xml,
            )
        except BaseException as e:  # reported by close() / the next decide()
            self._result["error"] = e

    def _connect(self, timeout_s):
        return cosim.connect_server(
            self.address,
            authkey=AUTHKEY,
            thread=self._thread,
            simulator=self.simulator,
            name="simulator",
            timeout_s=timeout_s,
            failure=self._failure,
        )

    def _failure(self, what: str) -> str:
        return cosim.server_failure(self.log, self._result.get("error", ""), what)

    def _call(self, *msg):
        try:
            self._conn.send(msg)
            kind, *answer = self._conn.recv()
        except (EOFError, OSError):
            raise RuntimeError(self._failure("the simulator process stopped")) from None
        if kind != "ok":
            raise RuntimeError(f"the HIL server answered {kind}: {answer[0]}")
        return answer

    def _decide(self, XT, XO, state, step, vehicle):
        rows, state, cycles = self._call("decide", XT.tolist(), XO.tolist(), state, step, vehicle)
        return np.array(rows, dtype=np.int64).reshape(len(XT), len(self.codec.columns)), state, cycles

    def host_write(self, words) -> int:
        """Write ``(net, target, addr, data)`` words through famnn_nav's host port; the cycles it took."""
        words = [(int(n), int(Target(t).value), int(a), int(d)) for n, t, a, d in words]
        return self._call("write", words)[0]

    def learner(self, *, capacity=None) -> NavLearner:
        """A :class:`NavLearner` on this session's simulator (the learner's Verilog, built under
        ``learner_root``) that writes what it learns into this session's famnn_nav.

        famnn_nav is built when the session opens, so ``capacity`` must be the session's."""
        want = capacity_pair(self.fixed, capacity)
        if want != self.capacity:
            raise ValueError(
                f"the {self.simulator} session's famnn_nav holds capacity {self.capacity}, its learner asks for "
                f"{want}: open the session with capacity={want}"
            )
        return self._owned(NavLearner(self, capacity=capacity, simulator=self.simulator, root=self.learner_root))

    def close(self):
        self._close_learners()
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
                raise RuntimeError(self._failure("the HIL server test failed"))
            cosim.remove_session_files(self.log, self._xml)  # kept when the session failed
            if self.waves and self.wave_path:
                # Verilator writes where --trace-file says; cocotb's Icarus flow writes <top>.fst.
                src = self.build_dir / (
                    f"hil.{self.waves}" if self.simulator == "verilator" else f"{cosim.HIL_TOP}.fst"
                )
                self.wave_path.parent.mkdir(parents=True, exist_ok=True)
                src.replace(self.wave_path)
        if getattr(self, "_tmp", None) is not None:
            self._tmp.cleanup()
            self._tmp = None


class NativeHil(HilSession):
    """famnn_nav's Verilog verilated into a shared library with a C++ driver (:mod:`famnn.hw.native`).

    The library is built once per configuration under ``root`` (minutes at P = all, with a progress
    bar) and reused. ``decide`` streams a vehicle's rows from its LFSR state; ``decide_vehicles`` and
    :meth:`batch` stream one decision per vehicle, each from its own state, at full rate.
    ``capacity``: ``(C1, C2)`` of famnn_nav's memories (None: 16, 64); a learning run's learner must
    have the same (:meth:`learner`). ``learner_root``: the build folders of that learner (default ``root``).
    """

    simulator = "native"
    can_learn = True

    def __init__(
        self, fixed, *, parallel="all", root="build/hil", progress: bool = True, capacity=None, learner_root=None
    ):
        super().__init__(fixed, parallel)
        self.capacity = capacity_pair(fixed, capacity)
        self.learner_root = Path(learner_root or root)
        t = time.perf_counter()
        self.library = build_native(fixed, parallel=parallel, root=root, progress=progress, capacity=self.capacity)
        self.build_dir = self.library.parent
        self.build_seconds = time.perf_counter() - t
        self.nav = NativeNav(self.library, fixed.spec)

    def _decide(self, XT, XO, state, step, vehicle):
        return self.nav.decide(XT, XO, state)

    def host_write(self, words) -> int:
        """Write ``(net, target, addr, data)`` words through famnn_nav's host port; the cycles it took."""
        return self.nav.write((int(n), int(Target(t).value), int(a), int(d)) for n, t, a, d in words)

    def learner(self, *, capacity=None) -> NavLearner:
        """A :class:`NavLearner` whose learners are the learner's Verilog under Verilator (cocotb, built
        under ``learner_root``): the native harness runs famnn_nav only. famnn_nav is built when the
        session opens, so ``capacity`` must be the session's."""
        want = capacity_pair(self.fixed, capacity)
        if want != self.capacity:
            raise ValueError(
                f"the native session's famnn_nav holds capacity {self.capacity}, its learner asks for "
                f"{want}: open the session with capacity={want}"
            )
        return self._owned(NavLearner(self, capacity=capacity, simulator="verilator", root=self.learner_root))

    def decide_vehicles(self, xt_q, xo_q, states):
        """Rows (n, 5) of codes, row ``k`` a vehicle's from LFSR ``states[k]``: (rows, new states, cycles)."""
        t = time.perf_counter()
        rows, states, cycles = self.nav.decide_vehicles(xt_q, xo_q, states)
        self.seconds += time.perf_counter() - t
        self.decisions += len(rows)
        self.cycles += cycles
        return rows, states, cycles

    def batch(self, scenarios, seeds) -> BatchWorld:
        """A BatchWorld of single-vehicle ``scenarios`` decided by this instance, world ``k`` seeded ``seeds[k]``.

        World ``k`` starts from the LFSR state ``make_controllers(..., n=1, seed=seeds[k], backend="hdl")``
        gives its single run, so it follows the fixed backend's trajectory (tests/hw/test_native.py).
        """
        states = VehicleStates(first_vehicle_lfsr_states(np.asarray(list(seeds), dtype=np.int64)))
        return BatchWorld(list(scenarios), HdlBatchController(self, states), noise=states)

    def close(self):
        self._close_learners()
        if getattr(self, "nav", None) is not None:
            self.nav.close()
            self.nav = None


class VehicleStates:
    """Every world's LFSR state for :class:`HdlBatchController`; ``select(idx)`` names the worlds deciding next.

    The batch calls ``select`` with its active worlds before each step's decisions (as it does a noise bank).
    """

    def __init__(self, states):
        self.state = np.array(states, dtype=np.int64)
        self.idx = np.arange(len(self.state))

    def select(self, idx):
        self.idx = np.asarray(idx, dtype=np.int64)


class HdlBatchController:
    """The hdl backend over a batch: quantise every active vehicle's readings, stream them through a
    :class:`NativeHil` in one call, each from its world's LFSR state. The Decision matches
    FixedController's; ``raw`` adds ``cycles`` (of the whole step's stream)."""

    def __init__(self, session: NativeHil, states: VehicleStates):
        self.session, self.states = session, states
        self.quantiser = Quantiser(session.fixed.spec)

    def decide(self, obs) -> Decision:
        xt_q, xo_q = self.quantiser(obs.x_t), self.quantiser(obs.x_o)
        idx = self.states.idx
        if len(idx) != len(xt_q):
            raise ValueError(f"decide for {len(xt_q)} vehicles, but {len(idx)} are selected")
        rows, new, cycles = self.session.decide_vehicles(xt_q, xo_q, self.states.state[idx])
        self.states.state[idx] = new
        spec = self.session.fixed.spec
        return fixed_decision(self.session.codec.decision(rows), spec, xt_q=xt_q, xo_q=xo_q, cycles=cycles)


def capacity_pair(fixed, capacity) -> tuple[int, int]:
    """``capacity`` (None, a pair or a dict, as :func:`famnn.model.memory.layouts` takes it) as ``(C1, C2)``."""
    lay = layouts(fixed.spec, capacity=capacity)
    return tuple(lay[f"{c}.w"].depth for c in CLASSIFIERS)


class NavLearner(HardwareLearner):
    """The hardware learner of a run that learns on a session with a host port (Amaranth or cocotb).

    A :class:`~famnn.hw.learning.HardwareLearner` (one simulated SFAMLearner per classifier, booted
    with the session's model, on ``simulator``: the session's own) that, after each sample it learns,
    writes the category that learnt it into the session's famnn_nav through its host port
    (``session.host_write``): the word (weights and norm, as the
    learner stored it and the read-back checked), the label and the committed count. So the
    decisions of the session's controllers are those of the learnt model from the next decision
    on, as the fixed backend's are of :class:`~famnn.model.learning.FixedLearner`'s.
    A refused sample writes nothing. The host writes wait for a quiet famnn_nav
    (:class:`~famnn.hw.top.FamnnNav`, "Host accesses"), which it is between two decisions.
    """

    def __init__(self, session: HilSession, *, capacity=None, simulator: str = "amaranth", root="build/hil"):
        super().__init__(session.fixed, capacity=capacity, simulator=simulator, root=root)
        self.session = session
        self._layouts = layouts(session.fixed.spec, capacity=self.capacity)
        self.host_writes = 0
        self.host_cycles = 0

    def learn(self, classifier: str, x, label: int):
        r = super().learn(classifier, x, label)
        if not r.refused:
            net, J = getattr(self.fixed, classifier), r.category
            w = net.weights_[J]
            word = self._layouts[f"{classifier}.w"].pack(
                **{f"w{i}": int(v) for i, v in enumerate(w)}, norm=int(w.sum())
            )
            lab = self._layouts[f"{classifier}.label"].pack(label=int(net.labels_[J]))
            k = CLASSIFIERS.index(classifier)
            words = [(k, Target.W, J, word), (k, Target.LABEL, J, lab), (k, Target.COUNT, 0, r.committed)]
            self.host_cycles += self.session.host_write(words)
            self.host_writes += len(words)
        return r

    def stats(self) -> dict:
        return super().stats() | {"famnn_nav_host": {"writes": self.host_writes, "cycles": self.host_cycles}}


# The session class of each simulator (open_session's choice).
SESSIONS = {"amaranth": AmaranthHil, "verilator": CocotbHil, "icarus": CocotbHil, "native": NativeHil}


def open_session(
    fixed, *, simulator="amaranth", parallel="all", vcd=None, fst=None, root="build/hil", capacity=None
) -> HilSession:
    """A session on ``simulator`` with optional waveforms (``vcd`` / ``fst``: output paths).

    ``capacity``: famnn_nav's memories, ``(C1, C2)`` (None: 16, 64); a learning run's learner must have
    the same."""
    if simulator not in SIMULATORS:
        raise ValueError(f"HDL simulator must be one of {', '.join(SIMULATORS)}, not {simulator!r}")
    if vcd and fst:
        raise ValueError("ask for one waveform format: --vcd or --fst")
    if simulator == "native":
        if vcd or fst:
            raise ValueError("the native harness writes no waveforms: use --hdl-sim verilator (or amaranth) for them")
        return NativeHil(fixed, parallel=parallel, root=root, capacity=capacity)
    if simulator == "amaranth":
        if fst:
            raise ValueError("the Amaranth simulator writes VCD only: use --vcd, or --hdl-sim verilator for FST")
        return AmaranthHil(fixed, parallel=parallel, vcd=vcd, capacity=capacity)
    waves = "vcd" if vcd else "fst" if fst else None
    return CocotbHil(
        fixed,
        parallel=parallel,
        simulator=simulator,
        root=root,
        waves=waves,
        wave_path=vcd or fst,
        capacity=capacity,
    )


class HdlController:
    """The hdl backend: quantise like the fixed backend, then let the simulated hardware decide.

    ``lfsr_seed`` is the vehicle's LFSR state before its first decision (the fixed backend's seed for the
    same vehicle). The Decision matches FixedController's field for field; ``raw`` adds ``cycles``.
    """

    def __init__(self, session: HilSession, *, lfsr_seed: int, vehicle: int = 0):
        spec = session.fixed.spec
        self.session, self.vehicle, self.state = session, vehicle, int(lfsr_seed)
        self.quantiser = Quantiser(spec)
        self.calls = 0

    def decide(self, obs) -> Decision:
        spec = self.session.fixed.spec
        xt_q, xo_q = self.quantiser(obs.x_t), self.quantiser(obs.x_o)
        rows, self.state, cycles = self.session.decide(xt_q, xo_q, self.state, step=self.calls, vehicle=self.vehicle)
        self.calls += 1
        return fixed_decision(self.session.codec.decision(rows), spec, xt_q=xt_q, xo_q=xo_q, cycles=cycles)
