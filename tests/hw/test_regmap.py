"""famnn_axi's register map from one SystemRDL source (famnn.hw.regmap): the RegMap walk, the C header,
the Python offsets and docs/registers.md agree, and what the decoder cannot do is refused."""

import importlib.util
import shutil
import subprocess
from pathlib import Path

import pytest

from famnn.hw import regmap
from famnn.hw.axi import regmap_parameters

DOCS = Path(__file__).resolve().parents[2] / "docs" / "registers.md"


@pytest.fixture(scope="module")
def views(tmp_path_factory):
    out = tmp_path_factory.mktemp("views")
    return out, regmap.generate_all(out, parameters=regmap_parameters(0xACE1))


def test_walk(views):
    _out, rm = views
    assert rm.name == "famnn_axi" and rm.data_width == 32
    assert rm.memories == (regmap.MemWindow("MEM_DATA", 0x800, 8, 32, rm.memories[0].desc),)
    offsets = {r.name: r.offset for r in rm.registers}
    assert offsets == {
        "ID": 0x0, "VERSION": 0x4, "SPEC_ID": 0x8, "CONFIG": 0xC, "CTRL": 0x10, "SEED": 0x14,
        "DECISIONS": 0x20, "UNFAMILIAR_T": 0x24, "UNFAMILIAR_O": 0x28, "SATURATED": 0x2C,
        "REFUSED": 0x30, "COMMITTED": 0x34, "CAPACITY": 0x38, "FEATURES": 0x3C,
        "MEM_SEL": 0x40, "MEM_CMD": 0x44, "MEM_STATUS": 0x48, "PARITY": 0x50, "PARITY_ERRORS": 0x54,
    }  # fmt: skip
    regs = {r.name: {f.name: f for f in r.fields} for r in rm.registers}
    assert regs["CTRL"]["soft_reset"].singlepulse and regs["CTRL"]["soft_reset"].sw == "rw"
    assert (regs["SEED"]["seed"].width, regs["SEED"]["seed"].reset) == (16, 0xACE1)
    assert all(f.hw == "w" and f.sw == "r" for r in ("DECISIONS", "SATURATED") for f in regs[r].values())
    sel = regs["MEM_SEL"]
    assert [(f.lsb, f.width) for f in (sel["addr"], sel["target"], sel["net"])] == [(0, 16), (16, 2), (24, 2)]
    assert all(f.singlepulse and f.sw == "rw" for f in regs["MEM_CMD"].values())
    assert all(f.hw == "w" and f.sw == "r" for r in ("REFUSED", "COMMITTED", "MEM_STATUS") for f in regs[r].values())
    assert (regs["CTRL"]["learn"].lsb, regs["CTRL"]["learn"].sw, regs["CTRL"]["learn"].singlepulse) == (1, "rw", False)
    assert regs["FEATURES"]["learn"].hw == "w"
    assert (regs["FEATURES"]["parity"].lsb, regs["FEATURES"]["parity"].hw) == (1, "w")
    assert (regs["MEM_CMD"]["inject"].lsb, regs["MEM_CMD"]["inject"].singlepulse) == (2, True)
    assert (regs["PARITY"]["error"].lsb, regs["PARITY"]["error"].width) == (0, 1)
    assert (regs["PARITY_ERRORS"]["count"].width, regs["PARITY_ERRORS"]["count"].sw) == (32, "r")


def test_the_seed_parameter_reaches_the_reset_value():
    rm = regmap.load(parameters=regmap_parameters(0x1234))
    (seed,) = [f for r in rm.registers if r.name == "SEED" for f in r.fields]
    assert seed.reset == 0x1234


def test_python_offsets_module(views):
    out, rm = views
    spec = importlib.util.spec_from_file_location("regs", out / "famnn_axi_regs.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.OFFSETS == {r.name: r.offset for r in rm.registers}
    assert mod.FIELDS[("CTRL", "soft_reset")] == (0, 1, "rw", 0)
    assert mod.MEMORIES == {"MEM_DATA": (0x800, 8, 32)}


@pytest.mark.skipif(not shutil.which("cc"), reason="no C compiler")
def test_c_header_offsets_match(views, tmp_path):
    out, rm = views
    prog = tmp_path / "offsets.c"
    prog.write_text(
        '#include <stdio.h>\n#include <stddef.h>\n#include "famnn_axi.h"\nint main(void) {\n'
        + "".join(f'  printf("{r.name} %zu\\n", offsetof(famnn_axi_t, {r.name}));\n' for r in rm.registers)
        + '  printf("SEED.seed %d %d\\n", FAMNN_AXI__SEED__SEED_bp, FAMNN_AXI__SEED__SEED_bw);\n  return 0;\n}\n'
    )
    exe = tmp_path / "offsets"
    subprocess.run(["cc", "-std=c11", "-Wall", "-Werror", "-I", str(out), str(prog), "-o", str(exe)], check=True)
    out_lines = subprocess.run([exe], capture_output=True, text=True).stdout.splitlines()
    lines = dict(line.split(" ", 1) for line in out_lines)
    assert {k: int(v) for k, v in lines.items() if "." not in k} == {r.name: r.offset for r in rm.registers}
    assert lines["SEED.seed"] == "0 16"


def test_docs_registers_md_is_the_generated_one(views):
    """docs/registers.md is peakrdl-markdown's output for the build seed 0xACE1: regenerate it with
    famnn.hw.regmap.generate_all when the RDL changes (this test fails until then)."""
    out, rm = views
    md = (out / "registers.md").read_text()
    assert DOCS.read_text() == md
    for r in rm.registers:
        assert f"### {r.name} register" in md


def test_unsupported_property_is_refused(tmp_path):
    rdl = tmp_path / "bad.rdl"
    rdl.write_text("addrmap bad { reg { field { sw = rw; hw = r; rclr; } f[7:0] = 0; } R @ 0; };\n")
    with pytest.raises(ValueError) as e:
        regmap.load(rdl)
    assert str(e.value) == "field R.f: onread = OnReadType.rclr is not supported"


def test_both_writers_is_refused(tmp_path):
    rdl = tmp_path / "bad.rdl"
    rdl.write_text("addrmap bad { reg { field { sw = rw; hw = w; } f[7:0] = 0; } R @ 0; };\n")
    with pytest.raises(ValueError) as e:
        regmap.load(rdl)
    assert str(e.value) == "field R.f: software and hardware both write it; the decoder supports one writer"
