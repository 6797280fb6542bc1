"""One source for famnn_axi's register map: a SystemRDL file, compiled once into plain data.

The file is ``hw/rdl/famnn_axi.rdl`` (:data:`RDL`). :func:`load` runs systemrdl-compiler and walks
its elaborated model into a :class:`RegMap` (registers, fields, memory windows). Everything else
is made from that object or from the same compiled tree:

- the Amaranth AXI4-Lite decoder (:class:`famnn.hw.axil.AxiLiteRegisters`) takes a :class:`RegMap`;
- the C header comes from peakrdl-cheader (:func:`write_c_header`);
- the markdown docs (docs/registers.md) come from peakrdl-markdown (:func:`write_markdown`);
- the Python driver's offsets are a generated module of constants (:func:`write_python_offsets`),
  so a PYNQ board needs no systemrdl-compiler.

Only the SystemRDL subset that the Amaranth decoder implements is accepted; any other property
is refused here with the register and field named, so the RTL can never silently disagree with
the docs.
"""

from __future__ import annotations

import dataclasses
import json
import tempfile
from pathlib import Path

from peakrdl_cheader.exporter import CHeaderExporter
from peakrdl_markdown import MarkdownExporter
from systemrdl import RDLCompiler
from systemrdl.node import AddrmapNode, FieldNode, MemNode, RegNode
from systemrdl.rdltypes import AccessType, OnWriteType

from famnn.model.core.io import write_if_changed

RDL = Path(__file__).resolve().parent / "rdl" / "famnn_axi.rdl"


@dataclasses.dataclass(frozen=True)
class Field:
    name: str
    lsb: int
    width: int
    sw: str  # "r", "w", "rw"
    hw: str  # "r" (hardware reads a software value), "w" (hardware drives it), "na" (constant)
    reset: int
    singlepulse: bool
    desc: str

    @property
    def mask(self) -> int:
        return ((1 << self.width) - 1) << self.lsb


@dataclasses.dataclass(frozen=True)
class Register:
    name: str
    offset: int
    width: int
    fields: tuple[Field, ...]
    desc: str


@dataclasses.dataclass(frozen=True)
class MemWindow:
    name: str
    offset: int
    entries: int
    width: int
    desc: str

    @property
    def size(self) -> int:
        return self.entries * self.width // 8


@dataclasses.dataclass(frozen=True)
class RegMap:
    name: str
    size: int
    data_width: int
    registers: tuple[Register, ...]
    memories: tuple[MemWindow, ...]

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self), indent=2)


def compile_rdl(path=RDL, *, top: str | None = None, parameters: dict | None = None) -> AddrmapNode:
    """Compile and elaborate ``path`` with the top's ``parameters``; return the top addrmap node."""
    rdlc = RDLCompiler()
    rdlc.compile_file(str(path))
    return rdlc.elaborate(top, parameters=dict(parameters or {})).top


_ACCESS = {AccessType.r: "r", AccessType.w: "w", AccessType.rw: "rw", AccessType.na: "na"}


def _field(reg: RegNode, f: FieldNode) -> Field:
    where = f"{reg.inst_name}.{f.inst_name}"
    sw = _ACCESS.get(f.get_property("sw"))
    hw = _ACCESS.get(f.get_property("hw"))
    if sw not in ("r", "w", "rw"):
        raise ValueError(f"field {where}: sw access {f.get_property('sw')} is not supported (r, w, rw)")
    if hw not in ("r", "w", "na"):
        raise ValueError(f"field {where}: hw access {f.get_property('hw')} is not supported (r, w, na)")
    if sw == "r" and hw == "r":
        raise ValueError(f"field {where}: sw = r with hw = r is a constant; write hw = na")
    if "w" in sw and hw == "w":
        raise ValueError(f"field {where}: software and hardware both write it; the decoder supports one writer")
    for prop, allowed in (("onread", (None,)), ("onwrite", (None, OnWriteType.woset))):
        if f.get_property(prop) not in allowed:
            raise ValueError(f"field {where}: {prop} = {f.get_property(prop)} is not supported")
    for prop in ("counter", "intr", "swmod", "swacc", "rclr", "hwclr", "hwset", "we", "wel"):
        if f.get_property(prop, default=False):
            raise ValueError(f"field {where}: property {prop} is not supported by the Amaranth decoder")
    reset = f.get_property("reset")
    if reset is not None and not isinstance(reset, int):
        raise ValueError(f"field {where}: reset must be a constant, not {reset!r}")
    return Field(
        name=f.inst_name,
        lsb=f.lsb,
        width=f.width,
        sw=sw,
        hw=hw,
        reset=reset or 0,
        singlepulse=bool(f.get_property("singlepulse")),
        desc=f.get_property("desc") or "",
    )


def from_node(top: AddrmapNode) -> RegMap:
    """Walk an elaborated addrmap into a :class:`RegMap` (flat: registers and memories at the top)."""
    registers, memories = [], []
    data_width = None
    for node in top.children(unroll=True):
        if isinstance(node, RegNode):
            if node.is_array or node.external:
                raise ValueError(f"register {node.inst_name}: arrays and external registers are not supported")
            width = node.get_property("regwidth")
            data_width = data_width or width
            if width != data_width or node.get_property("accesswidth") != width:
                raise ValueError(f"register {node.inst_name}: regwidth and accesswidth must both be {data_width}")
            registers.append(
                Register(
                    name=node.inst_name,
                    offset=node.address_offset,
                    width=width,
                    fields=tuple(_field(node, f) for f in node.fields()),
                    desc=node.get_property("desc") or "",
                )
            )
        elif isinstance(node, MemNode):
            if not node.external:
                raise ValueError(f"mem {node.inst_name}: SystemRDL memories are always external; got {node}")
            memories.append(
                MemWindow(
                    name=node.inst_name,
                    offset=node.address_offset,
                    entries=node.get_property("mementries"),
                    width=node.get_property("memwidth"),
                    desc=node.get_property("desc") or "",
                )
            )
        else:
            raise ValueError(f"{node.inst_name}: {type(node).__name__} is not supported; flatten it into the top")
    return RegMap(
        name=top.inst_name,
        size=top.size,
        data_width=data_width or 32,
        registers=tuple(registers),
        memories=tuple(memories),
    )


def load(path=RDL, *, top: str | None = None, parameters: dict | None = None) -> RegMap:
    """The :class:`RegMap` of ``path`` (by default famnn_axi's) with the top's ``parameters``."""
    return from_node(compile_rdl(path, top=top, parameters=parameters))


# --- writers -----------------------------------------------------------------


def write_c_header(top: AddrmapNode, path) -> None:
    CHeaderExporter().export(top, str(path))


def write_markdown(top: AddrmapNode, path) -> None:
    MarkdownExporter().export(top, str(path))


def python_offsets(regmap: RegMap) -> str:
    """A dependency-free module for the driver: OFFSETS, FIELDS (lsb, width), MEMORIES (offset, entries)."""
    lines = [
        f'"""Register offsets of {regmap.name}; generated from SystemRDL by famnn.hw.regmap. Do not edit."""',
        "",
        f"SIZE = {regmap.size:#x}",
        "OFFSETS = {",
        *(f"    {r.name!r}: {r.offset:#05x}," for r in regmap.registers),
        "}",
        "FIELDS = {  # (register, field): (lsb, width, sw access, reset)",
        *(
            f"    ({r.name!r}, {f.name!r}): ({f.lsb}, {f.width}, {f.sw!r}, {f.reset:#x}),"
            for r in regmap.registers
            for f in r.fields
        ),
        "}",
        "MEMORIES = {  # name: (offset, entries, width)",
        *(f"    {m.name!r}: ({m.offset:#05x}, {m.entries}, {m.width})," for m in regmap.memories),
        "}",
        "",
    ]
    return "\n".join(lines)


def generate_all(out_dir, *, path=RDL, parameters: dict | None = None) -> RegMap:
    """Write every view of ``path`` into ``out_dir``: the C header ``<name>.h``, ``registers.md``,
    ``<name>_regs.py`` and ``<name>.regmap.json``; return the :class:`RegMap`.

    A file is replaced only when its content changes (simulator builds go by timestamps).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    top = compile_rdl(path, parameters=parameters)
    regmap = from_node(top)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        write_c_header(top, tmp / f"{regmap.name}.h")
        write_markdown(top, tmp / "registers.md")
        views = {
            f"{regmap.name}.h": (tmp / f"{regmap.name}.h").read_text(),
            "registers.md": (tmp / "registers.md").read_text(),
            f"{regmap.name}_regs.py": python_offsets(regmap),
            f"{regmap.name}.regmap.json": regmap.to_json() + "\n",
        }
    for name, text in views.items():
        write_if_changed(out / name, text)
    return regmap
