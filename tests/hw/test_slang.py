"""pyslang (a strict SystemVerilog front end) parses and elaborates the generated famnn_nav.v and famnn_axi.v
with no error and no warning beyond the waived kinds of Yosys's style; `make lint` runs this file."""

import pytest

from famnn.hw.build import SLANG_WAIVERS, generate, generate_axi, slang_diagnostics, slang_lint


@pytest.fixture(scope="module")
def verilog(fixed, tmp_path_factory):
    d = tmp_path_factory.mktemp("v")
    generate(fixed, d, parallel=4)
    generate_axi(fixed, d, parallel=4)
    return d


@pytest.fixture(scope="module")
def verilog_parity(fixed, tmp_path_factory):
    d = tmp_path_factory.mktemp("vp")
    generate_axi(fixed, d, parallel=4, parity=True)
    return d


@pytest.mark.parametrize("top", ["famnn_nav", "famnn_axi"])
def test_slang_finds_nothing_beyond_the_waivers(verilog, top):
    found = slang_lint(verilog / f"{top}.v")
    assert found == [], found[:5]


def test_slang_finds_nothing_in_famnn_axi_with_parity(verilog_parity):
    found = slang_lint(verilog_parity / "famnn_axi.v")
    assert found == [], found[:5]


def test_slang_can_fail(tmp_path):
    bad = tmp_path / "bad.v"
    bad.write_text("module bad(input a, output b);\n  assign b = c;\n  nothere u ();\nendmodule\n")
    found = slang_lint(bad)
    assert [d["severity"] for d in found] == ["error", "error"], found
    assert {d["option"] for d in slang_diagnostics(bad)} <= {"", *SLANG_WAIVERS}
