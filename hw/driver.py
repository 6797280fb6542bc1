"""The host driver of famnn_axi, ``FamnnCore``: one synchronous API over two transports.

* the cocotb simulation (:class:`famnn.hw.cocotb_tests.test_famnn_axi.CocotbTransport`): each call
  becomes awaited cocotbext-axi operations (``cocotb.task.resume``), the host code runs inside
  ``cocotb.task.bridge``. Tested (tests/hw/test_axi.py).
* :class:`PynqTransport`: PYNQ MMIO for the AXI4-Lite registers and an AXI DMA (simple mode) for the
  two streams, written to PYNQ 3.1's API (``pynq.Overlay``, ``DefaultIP.mmio``, ``pynq.allocate``,
  ``dma.sendchannel``/``recvchannel``). NOT run here: there is no board and no PYNQ on this machine.

Offsets come from the generated ``famnn_axi_regs.py`` (:mod:`famnn.hw.regmap`), the same file the
testbench reads; it needs nothing but Python. The memories are reached through the memory window
(MEM_SEL, MEM_CMD, MEM_STATUS, MEM_DATA; docs/ip-core.md): :meth:`FamnnCore.load` writes an
integer model's FAMNN1 and FAMNN2 words (:func:`famnn.model.memory.image`) and
:meth:`FamnnCore.read_memories` reads them back. :meth:`FamnnCore.learn` sends a learn command to
a core built with learn mode (``famnn verilog --learn-mode``).
"""

from __future__ import annotations

import importlib.util
import types
from collections.abc import Sequence
from typing import Protocol

import numpy as np

from famnn.hw.axi import AxiPacking, spec_id
from famnn.model import memory
from famnn.model.core import situations as S
from famnn.model.core.fixedpoint import FixedSpec
from famnn.model.learning import Learnt

COUNTERS = ("DECISIONS", "UNFAMILIAR_T", "UNFAMILIAR_O", "SATURATED")

# MEM_SEL.net and .target: the encoding of famnn.hw.top's host port and famnn.hw.sfam.Target
# (copied, so that a board needs no Amaranth): a memory name "<net>.<target>".
NETS = {"famnn1": 0, "famnn2": 1, "nn3": 2}
TARGETS = {"w": 0, "label": 1, "theta": 2, "count": 3}
NN3_TARGETS = {"u": 0, "v": 1}


class Transport(Protocol):
    def read32(self, offset: int) -> int: ...

    def write32(self, offset: int, value: int) -> None: ...

    def stream(self, words: Sequence[int], *, beat_bytes: int) -> list[int]:
        """Send the observation beats ``words`` as one frame (tlast on the last) and return the
        frame of decision beats that comes back (as many, tlast on the last)."""


class FamnnCore:
    """famnn_axi seen from the host.

    Parameters
    ----------
    transport : Transport
    regs : module or namespace
        The generated ``famnn_axi_regs`` (``OFFSETS``, ``FIELDS``).
    spec : FixedSpec
        The spec the core was built for; :meth:`check` compares it with SPEC_ID.
    """

    def __init__(self, transport: Transport, regs, *, spec: FixedSpec):
        if not isinstance(spec, FixedSpec):
            raise TypeError(f"FamnnCore spec must be a FixedSpec, not {spec!r}")
        self.t, self.regs, self.spec = transport, regs, spec
        self.packing = AxiPacking(spec)
        self._word_width = None

    def _read(self, name: str) -> int:
        return self.t.read32(self.regs.OFFSETS[name])

    def _field(self, reg: str, field: str, value: int) -> int:
        lsb, width, _sw, _reset = self.regs.FIELDS[(reg, field)]
        return (value >> lsb) & ((1 << width) - 1)

    def check(self) -> None:
        """Raise if the core is not famnn_axi, or was built for another FixedSpec."""
        ident, want = self._read("ID"), self.regs.FIELDS[("ID", "id")][3]
        if ident != want:
            raise RuntimeError(f"FamnnCore: ID reads {ident:#010x}, not famnn_axi's {want:#010x}")
        got, expected = self._read("SPEC_ID"), spec_id(self.spec)
        if got != expected:
            raise RuntimeError(f"FamnnCore: SPEC_ID reads {got:#010x}, but the spec given has {expected:#010x}")

    def status(self) -> dict:
        """Version, configuration, the counters, the learners' counts, the capacities, whether
        the core was built with learn mode and with parity, and the parity status: ``parity_error``
        (PARITY.error, sticky) and ``parity_errors`` (PARITY_ERRORS), both 0 without parity."""
        v, c, f = self._read("VERSION"), self._read("CONFIG"), self._read("FEATURES")
        return {
            "version": (self._field("VERSION", "major", v), self._field("VERSION", "minor", v)),
            "spec_id": self._read("SPEC_ID"),
            "n": self._field("CONFIG", "n", c),
            "parallel": (self._field("CONFIG", "p1", c), self._field("CONFIG", "p2", c)),
            "interval": self._field("CONFIG", "interval", c),
            "seed": self._read("SEED"),
            **{name.lower(): self._read(name) for name in COUNTERS},
            "committed": self._pair("COMMITTED", "t", "o"),
            "refused": self._pair("REFUSED", "t", "o"),
            "capacity": self.capacity(),
            "learn_mode": bool(self._field("FEATURES", "learn", f)),
            "parity_mode": bool(self._field("FEATURES", "parity", f)),
            "parity_error": bool(self._field("PARITY", "error", self._read("PARITY"))),
            "parity_errors": self._read("PARITY_ERRORS"),
        }

    def _pair(self, reg: str, a: str, b: str) -> tuple[int, int]:
        v = self._read(reg)
        return self._field(reg, a, v), self._field(reg, b, v)

    def capacity(self) -> tuple[int, int]:
        """``(C1, C2)``: the categories FAMNN1's and FAMNN2's memories hold (CAPACITY)."""
        return self._pair("CAPACITY", "c1", "c2")

    # -- the memory window ------------------------------------------------------------------------

    def _select(self, name: str, address: int) -> None:
        net, _, target = name.partition(".")
        targets = NN3_TARGETS if net == "nn3" else TARGETS
        if net not in NETS or target not in targets:
            names = [f"{c}.{t}" for c in NETS for t in (NN3_TARGETS if c == "nn3" else TARGETS)]
            raise ValueError(f"FamnnCore memory must be one of {', '.join(names)}, not {name!r}")
        if isinstance(address, bool) or not isinstance(address, (int, np.integer)) or not 0 <= address < 1 << 16:
            raise ValueError(f"FamnnCore address must be an integer in [0, 65535], not {address!r}")
        value = 0
        for field, v in (("addr", int(address)), ("target", targets[target]), ("net", NETS[net])):
            value |= v << self.regs.FIELDS[("MEM_SEL", field)][0]
        self.t.write32(self.regs.OFFSETS["MEM_SEL"], value)

    def _command(self, *, write: bool = False, read: bool = False, inject: bool = False, polls: int = 1000) -> None:
        value = 0
        for field, v in (("write", write), ("read", read), ("inject", inject)):
            value |= int(v) << self.regs.FIELDS[("MEM_CMD", field)][0]
        self.t.write32(self.regs.OFFSETS["MEM_CMD"], value)
        for _ in range(polls):
            if not self._field("MEM_STATUS", "busy", self._read("MEM_STATUS")):
                return
        raise RuntimeError(f"FamnnCore: MEM_STATUS.busy still 1 after {polls} reads (a stalled m_axis holds it)")

    @property
    def word_width(self) -> int:
        """Bits of a memory word (MEM_STATUS.width, read once)."""
        if self._word_width is None:
            self._word_width = self._field("MEM_STATUS", "width", self._read("MEM_STATUS"))
        return self._word_width

    @property
    def word_slices(self) -> int:
        """MEM_DATA slices that hold a memory word: ``ceil(width / 32)``."""
        return -(-self.word_width // 32)

    def write_word(self, name: str, address: int, word: int, *, inject: bool = False) -> None:
        """Write ``word`` to ``(name, address)`` (``famnn1.w``, ``famnn2.label``, ``famnn1.count``, ...:
        :mod:`famnn.model.memory`'s names, and ``count``); taken between two decisions. A core built
        with parity stores the word's parity bit as it computes it from the data (the bit given in
        ``word`` is not used); ``inject`` stores it inverted (MEM_CMD.inject), so that every read of
        the word fails its check: an upset, to test. A core without parity ignores ``inject``."""
        if not isinstance(inject, bool):
            raise TypeError(f"FamnnCore inject must be a bool, not {inject!r}")
        slices, width = self.word_slices, self.word_width
        if isinstance(word, bool) or not isinstance(word, (int, np.integer)) or not 0 <= word < 1 << width:
            raise ValueError(f"FamnnCore word must be an integer in [0, 2^{width}), not {word!r}")
        self._select(name, address)
        base = self.regs.MEMORIES["MEM_DATA"][0]
        for k in range(slices):
            self.t.write32(base + 4 * k, (int(word) >> (32 * k)) & 0xFFFF_FFFF)
        self._command(write=True, inject=inject)

    def read_word(self, name: str, address: int) -> int:
        """The word at ``(name, address)``, read between two decisions."""
        slices = self.word_slices
        self._select(name, address)
        self._command(read=True)
        base = self.regs.MEMORIES["MEM_DATA"][0]
        return sum(self.t.read32(base + 4 * k) << (32 * k) for k in range(slices))

    def load(self, fixed) -> None:
        """Write the FAMNN1 and FAMNN2 memories of the integer model ``fixed`` (a FixedModel of the
        core's spec): for each classifier the count 0, every weight word (the norm as the image has
        it) and label word of the capacity (0 beyond its categories), the threshold, then its
        count; then NN3's tables ``nn3.u`` and ``nn3.v``. Decisions taken meanwhile see the
        classifier empty (count 0) until its count is written, and NN3's columns as written so far."""
        if getattr(fixed, "spec", None) is None or not hasattr(fixed, "famnn1"):
            raise TypeError(f"FamnnCore load needs a FixedModel, not {fixed!r}")
        if spec_id(fixed.spec) != spec_id(self.spec):
            raise ValueError(
                f"FamnnCore load needs a model of the core's spec (SPEC_ID {spec_id(self.spec):#010x}), "
                f"not one with SPEC_ID {spec_id(fixed.spec):#010x}"
            )
        img = memory.image(fixed, capacity=self.capacity())
        for c, _ in memory.CLASSIFIERS:
            self.write_word(f"{c}.count", 0, 0)
            for name in (f"{c}.w", f"{c}.label", f"{c}.theta"):
                for address, word in enumerate(img.words[name]):
                    self.write_word(name, address, word)
            self.write_word(f"{c}.count", 0, img.count[c])
        for name in ("nn3.u", "nn3.v"):
            for address, word in enumerate(img.words[name]):
                self.write_word(name, address, word)

    def learn(self, classifier: str, x, label: int) -> Learnt:
        """One learn command (a core built with learn mode, FEATURES.learn): ``classifier``
        ("famnn1" or "famnn2") learns the codes ``x`` (M values) as class ``label``, as
        :class:`famnn.model.learning.FixedLearner` does. Sets CTRL.learn, sends the command as a
        frame of one beat and decodes the learn result that comes back; ``committed`` is read
        from COMMITTED after it. The category of a refused sample is -1."""
        if classifier not in ("famnn1", "famnn2"):
            raise ValueError(f"FamnnCore classifier must be 'famnn1' or 'famnn2', not {classifier!r}")
        x = np.asarray(x)
        if x.shape != (self.spec.m,):
            raise ValueError(f"FamnnCore learn needs x of shape ({self.spec.m},), not {x.shape}")
        net = NETS[classifier]
        zeros = [0] * self.spec.m
        ctrl = self.regs.FIELDS[("CTRL", "learn")][0]
        self.t.write32(self.regs.OFFSETS["CTRL"], 1 << ctrl)
        word = self.packing.pack_observation(
            x if net == 0 else zeros,
            zeros if net == 0 else x,
            learn=1 << net,
            t_label=label if net == 0 else 0,
            o_label=label if net == 1 else 0,
        )
        (out,) = self.t.stream([word], beat_bytes=self.packing.obs_bytes)
        r = self.packing.unpack_learn_result(out)
        if r is None:
            raise RuntimeError("FamnnCore: a learn command came back as a decision (FEATURES.learn is 0?)")
        side = "t" if net == 0 else "o"
        outcome = r[f"outcome_{side}"]
        committed = self._pair("COMMITTED", "t", "o")[net]
        return Learnt(
            category=-1 if outcome == 2 else r[f"category_{side}"],
            created=outcome == 1,
            refused=outcome == 2,
            committed=committed,
        )

    def read_memories(self) -> dict:
        """Every word of the FAMNN1 and FAMNN2 memories and NN3's tables: ``{name: [words]}`` for
        ``famnn1.w``, ``famnn1.label``, ``famnn1.theta`` (and famnn2's), ``nn3.u`` and ``nn3.v``,
        and ``count``: ``{"famnn1": k1, "famnn2": k2}``, as :func:`famnn.model.memory.image` lays
        them out."""
        depth = dict(zip(("famnn1", "famnn2"), self.capacity()))
        out, count = {}, {}
        for c, _ in memory.CLASSIFIERS:
            for t, n in (("w", depth[c]), ("label", depth[c]), ("theta", 1)):
                out[f"{c}.{t}"] = [self.read_word(f"{c}.{t}", a) for a in range(n)]
            count[c] = self.read_word(f"{c}.count", 0)
        for name, depth in (("nn3.u", S.N_TARGET_CLASSES), ("nn3.v", S.N_OBSTACLE_CLASSES)):
            out[name] = [self.read_word(name, a) for a in range(depth)]
        out["count"] = count
        return out

    def soft_reset(self, *, seed: int | None = None) -> None:
        """Reset the core (decisions in flight are dropped) and clear the counters; with ``seed``, the
        LFSR restarts from it."""
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, int) or not 1 <= seed <= 0xFFFF:
                raise ValueError(f"FamnnCore seed must be an integer in [1, 65535], not {seed!r}")
            self.t.write32(self.regs.OFFSETS["SEED"], seed)
        self.t.write32(self.regs.OFFSETS["CTRL"], 1 << self.regs.FIELDS[("CTRL", "soft_reset")][0])

    def decide_many(self, XT, XO) -> list[dict]:
        """The decisions of one episode: rows of codes ``XT``, ``XO`` (k x M), sent as one frame."""
        XT, XO = np.asarray(XT), np.asarray(XO)
        if XT.shape != XO.shape or XT.ndim != 2 or XT.shape[1] != self.spec.m or len(XT) == 0:
            raise ValueError(
                f"FamnnCore needs XT and XO of one shape (k, {self.spec.m}), k >= 1, not {XT.shape}, {XO.shape}"
            )
        words = [self.packing.pack_observation(xt, xo) for xt, xo in zip(XT, XO)]
        out = self.t.stream(words, beat_bytes=self.packing.obs_bytes)
        if len(out) != len(words):
            raise RuntimeError(f"FamnnCore: {len(words)} observations gave {len(out)} decisions")
        return [self.packing.unpack_decision(w) for w in out]

    def decide(self, xt, xo) -> dict:
        """The decision for one observation (codes ``xt``, ``xo``), as a frame of one beat."""
        return self.decide_many([xt], [xo])[0]


class PynqTransport:
    """PYNQ: ``overlay.<core>.mmio`` for the registers, ``overlay.<dma>`` (AXI DMA, simple mode, no
    scatter-gather) for the streams. UNTESTED here: no board, no PYNQ installed.

    API as in PYNQ 3.1: ``DefaultIP.mmio`` is ``pynq.MMIO`` with ``read(offset=0, length=4) -> int`` and
    ``write(offset, data)``, offsets 4-aligned; ``pynq.allocate(shape, dtype)`` returns a physically
    contiguous ``PynqBuffer``; ``dma.sendchannel/recvchannel.transfer(buffer)`` then ``.wait()``. The
    S2MM (receive) side completes on tlast, which famnn_axi returns with the last decision of a frame;
    the DMA's buffer-length register (Vivado, "Width of Buffer Length Register", 14 bits by default,
    so 16 KiB) bounds a frame to 16384 / 32 = 512 beats unless it is widened. The memory window
    (:meth:`FamnnCore.load`, :meth:`FamnnCore.read_memories`) uses MMIO only: MEM_DATA at 0x800 lies
    in the 4 KiB that famnn_axi's 12-bit ``s_axi`` address spans, the range Vivado's
    ``assign_bd_address`` gives it and PYNQ maps.
    """

    def __init__(self, overlay, *, core: str = "famnn_axi_0", dma: str = "axi_dma_0"):
        self.mmio = getattr(overlay, core).mmio
        self.dma = getattr(overlay, dma)

    def read32(self, offset: int) -> int:
        return int(self.mmio.read(offset))

    def write32(self, offset: int, value: int) -> None:
        self.mmio.write(offset, int(value))

    def stream(self, words: Sequence[int], *, beat_bytes: int) -> list[int]:
        from pynq import allocate  # only on the board: PYNQ is not a dependency of famnn

        lanes = beat_bytes // 4
        send = allocate(shape=(len(words), lanes), dtype=np.uint32)
        recv = allocate(shape=(len(words), lanes), dtype=np.uint32)
        try:
            for r, w in enumerate(words):
                send[r] = [(int(w) >> (32 * k)) & 0xFFFF_FFFF for k in range(lanes)]
            self.dma.recvchannel.transfer(recv)  # arm S2MM first, so no decision waits on it
            self.dma.sendchannel.transfer(send)
            self.dma.sendchannel.wait()
            self.dma.recvchannel.wait()
            return [sum(int(x) << (32 * k) for k, x in enumerate(row)) for row in recv]
        finally:
            send.freebuffer()
            recv.freebuffer()


def load_regs(path) -> types.ModuleType:
    """The generated ``famnn_axi_regs.py`` at ``path``, as a module."""

    spec = importlib.util.spec_from_file_location("famnn_axi_regs", str(path))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod
