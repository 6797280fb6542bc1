"""tests/hw/objcache.py: Verilator's runtime objects compile once for every cocotb build folder."""

import stat

import pytest

from tests.hw import objcache

FAKE_CXX = """#!/bin/sh
# a stand-in compiler: counts its calls, writes the object (its arguments) and the .d beside it
echo "$@" >> "{calls}"
while [ "$#" -gt 0 ]; do
  if [ "$1" = "-o" ]; then out="$2"; fi
  shift
done
echo "object $out" > "$out"
echo "${{out%.o}}.o: deps" > "${{out%.o}}.d"
"""


@pytest.fixture
def setup(tmp_path, monkeypatch):
    root = tmp_path / "verilator"
    (root / "include").mkdir(parents=True)
    for name in (*objcache.RUNTIME, "other.cpp"):
        (root / "include" / name).write_text(f"// {name}\n")
    calls = tmp_path / "calls.txt"
    cxx = tmp_path / "cxx"
    cxx.write_text(FAKE_CXX.format(calls=calls))
    cxx.chmod(cxx.stat().st_mode | stat.S_IXUSR)
    monkeypatch.setenv("VERILATOR_ROOT", str(root))
    monkeypatch.setenv("FAMNN_OBJCACHE_DIR", str(tmp_path / "cache"))

    def compile_in(folder, source, *flags):
        d = tmp_path / folder
        d.mkdir(exist_ok=True)
        monkeypatch.chdir(d)
        obj = source.rsplit("/", 1)[-1].replace(".cpp", ".o")
        src = source if source.startswith("/") else str(root / "include" / source)
        assert objcache.main([str(cxx), *flags, "-MMD", "-c", "-o", obj, src]) == 0
        return (d / obj).read_text(), (d / obj.replace(".o", ".d")).read_text()

    def n_calls():
        return len(calls.read_text().splitlines()) if calls.exists() else 0

    return compile_in, n_calls, tmp_path


def test_a_runtime_object_compiles_once_for_every_build_folder(setup):
    compile_in, n_calls, _ = setup
    first = compile_in("build_a", "verilated_vpi.cpp", "-O1")
    assert n_calls() == 1
    assert compile_in("build_b", "verilated_vpi.cpp", "-O1") == first  # the object and its .d, from the cache
    assert n_calls() == 1


def test_another_command_or_source_compiles_again(setup):
    compile_in, n_calls, _ = setup
    compile_in("build_a", "verilated.cpp", "-O1")
    compile_in("build_b", "verilated.cpp", "-Os")  # other flags: another entry
    compile_in("build_c", "verilated_threads.cpp", "-O1")
    assert n_calls() == 3
    compile_in("build_d", "verilated.cpp", "-Os")
    assert n_calls() == 3


def test_a_changed_runtime_source_compiles_again(setup):
    compile_in, n_calls, tmp_path = setup
    compile_in("build_a", "verilated.cpp", "-O1")
    (tmp_path / "verilator" / "include" / "verilated.cpp").write_text("// a new Verilator\n")
    compile_in("build_b", "verilated.cpp", "-O1")
    assert n_calls() == 2


def test_a_changed_runtime_header_compiles_again(setup):
    compile_in, n_calls, tmp_path = setup
    (tmp_path / "verilator" / "include" / "vltstd").mkdir()
    header = tmp_path / "verilator" / "include" / "vltstd" / "vpi_user.h"
    header.write_text("// one Verilator\n")
    compile_in("build_a", "verilated_vpi.cpp", "-O1")
    compile_in("build_b", "verilated_vpi.cpp", "-O1")
    assert n_calls() == 1
    header.write_text("// another Verilator, its .cpp unchanged\n")
    compile_in("build_c", "verilated_vpi.cpp", "-O1")
    assert n_calls() == 2


def test_other_sources_always_compile(setup, tmp_path):
    compile_in, n_calls, _ = setup
    design = tmp_path / "Vtop___024root__0.cpp"
    design.write_text("// the design\n")
    for folder in ("build_a", "build_b"):
        compile_in(folder, str(design), "-O1")  # the design's own files
        compile_in(folder, "other.cpp", "-O1")  # not one of the runtime's four
    assert n_calls() == 4


def test_without_a_cache_folder_it_only_runs_the_compiler(setup, monkeypatch):
    compile_in, n_calls, tmp_path = setup
    monkeypatch.delenv("FAMNN_OBJCACHE_DIR")
    compile_in("build_a", "verilated.cpp", "-O1")
    compile_in("build_b", "verilated.cpp", "-O1")
    assert n_calls() == 2 and not (tmp_path / "cache").exists()
