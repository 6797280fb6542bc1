"""The native harness (famnn.hw.native): verilated famnn_nav behind a C++ driver equals the fixed model.

make test builds one small configuration (P = 1, about a minute the first time, then reused from
build/hil); P = all takes minutes to build and is marked slow.
"""

import copy
import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from famnn.hw import cosim, native
from famnn.hw.hil import NativeHil, open_session
from famnn.hw.reference import expected_rows
from famnn.model.faults import flip_bits
from famnn.model.noise import LFSRNoise
from famnn.sim import scenario as SC
from famnn.sim.batch import famnn_batch
from famnn.sim.cli import main
from famnn.sim.randomworld import random_world
from famnn.sim.run import make_controllers, run_world
from tests.hw.conftest import corner_inputs

ROOT = Path(__file__).resolve().parents[2] / "build" / "hil"
FIELDS = ("pos", "heading", "status", "steps_taken", "path_length", "blocked_run")


def needs_verilator():
    reason = native.unavailable()
    if reason:
        pytest.skip(reason)


@pytest.fixture(scope="module")
def p1(fixed):
    needs_verilator()
    with NativeHil(fixed, parallel=1, root=ROOT, progress=False) as s:
        yield s


@pytest.fixture(scope="module")
def desc(p1):
    return json.loads((p1.build_dir / "famnn_nav.json").read_text())


# -- the wrapper: generic over famnn_nav's ports ------------------------------------------------


def test_the_wrapper_finds_the_streams_and_holds_every_other_input_at_zero(desc):
    d = copy.deepcopy(desc)
    d["ports"]["host__addr"] = {"direction": "in", "width": 8}
    d["ports"]["host__we"] = {"direction": "in", "width": 1}
    d["ports"]["host__rdata"] = {"direction": "out", "width": 16}
    v = native.wrapper_verilog(d)
    assert ".host__addr(8'd0)" in v and ".host__we(1'd0)" in v and ".host__rdata()" in v
    assert ".i__payload(pay_q), .i__valid(val_q), .i__ready(nav_ready)" in v
    assert ".o__payload(out_payload), .o__valid(out_valid), .o__ready(1'b1)" in v
    # Renamed stream ports (e.g. behind register slices) are found by their payload fields.
    renamed = copy.deepcopy(desc)
    renamed["ports"] = {k.replace("i__", "s_obs__"): p for k, p in desc["ports"].items()}
    assert native.streams(renamed) == ("s_obs__", "o__")
    assert ".s_obs__payload(pay_q)" in native.wrapper_verilog(renamed)


def test_the_wrapper_puts_a_register_slice_before_the_host_write_stream(desc):
    """famnn_nav's wr stream reaches the driver (famnn_write) through a slice; rd/rdata stay held idle. A
    famnn_nav without a wr stream gets a wrapper without one."""
    v = native.wrapper_verilog(desc)
    ww = desc["ports"]["wr__payload"]["width"]
    assert native.write_stream(desc) == "wr__"
    assert f"input wire [{ww - 1}:0] wr_payload" in v and "output wire wr_ready" in v
    assert ".wr__payload(wr_q), .wr__valid(wr_v), .wr__ready(nav_wr_ready)" in v
    assert "assign wr_ready = !wr_v || nav_wr_ready;" in v and "if (wr_valid) wr_q <= wr_payload;" in v
    assert ".rd__valid(1'd0)" in v and ".rdata__ready(1'd0)" in v
    bare = copy.deepcopy(desc)
    bare["ports"] = {k: p for k, p in desc["ports"].items() if not k.startswith("wr__")}
    assert native.write_stream(bare) is None and "wr_" not in native.wrapper_verilog(bare)


def test_the_wrapper_refuses_a_top_without_exactly_one_observation_stream(desc):
    none = copy.deepcopy(desc)
    none["ports"] = {k: p for k, p in desc["ports"].items() if not k.startswith("i__")}
    with pytest.raises(ValueError) as e:
        native.streams(none)
    assert str(e.value) == (
        "famnn_nav must have one observation (xt[0]...) stream, not 0: [] among its ports "
        "['count_o', 'count_t', 'o__payload', 'o__ready', 'o__valid', 'rd__payload', 'rd__ready', 'rd__valid', "
        "'rdata__payload', 'rdata__ready', 'rdata__valid', 'wr__payload', 'wr__ready', 'wr__valid']"
    )
    two = copy.deepcopy(desc)
    two["ports"].update({k.replace("i__", "j__"): p for k, p in desc["ports"].items() if k.startswith("i__")})
    with pytest.raises(ValueError, match=r"^famnn_nav must have one observation \(xt\[0\]...\) stream, not 2: "):
        native.streams(two)


def test_a_missing_verilator_is_a_clear_error(fixed, monkeypatch, tmp_path):
    reason = "Verilator needs a C++ compiler (c++, g++ or clang++) on PATH"
    monkeypatch.setattr(cosim, "unavailable", lambda sim: reason)
    with pytest.raises(RuntimeError) as e:
        native.build_native(fixed, parallel=1, root=tmp_path)
    assert str(e.value) == (
        "cannot build the native harness: Verilator needs a C++ compiler (c++, g++ or clang++) on PATH"
    )
    assert not any(tmp_path.iterdir())  # refused before any work


def test_the_native_harness_writes_no_waveforms(fixed):
    with pytest.raises(ValueError) as e:
        open_session(fixed, simulator="native", vcd="x.vcd")
    assert str(e.value) == "the native harness writes no waveforms: use --hdl-sim verilator (or amaranth) for them"


# -- decisions: the fixed model's, bit for bit -------------------------------------------------


def random_codes(spec, n, seed):
    """Random codes with free cones (the sensor maximum) in 40 % of the places, plus corners."""
    rng = np.random.default_rng(seed)
    Q = spec.q_max
    XT = rng.integers(0, Q + 1, (n, 5))
    XO = np.where(rng.random((n, 5)) < 0.4, Q, rng.integers(0, Q + 1, (n, 5)))
    C = corner_inputs(spec)
    return np.concatenate([C, XT]), np.concatenate([C[::-1], XO])


def check_decisions(s, fixed, nav_codes):
    XT, XO = random_codes(fixed.spec, 3000, seed=11)
    XT, XO = np.concatenate([nav_codes[0], XT]), np.concatenate([nav_codes[1], XO])
    # streamed at full rate from one LFSR state: the design's noise sequence
    rows, state, cycles = s.decide(XT, XO, 0xBEEF)
    np.testing.assert_array_equal(rows, expected_rows(fixed, XT, XO, 0xBEEF))
    noise = LFSRNoise(seed=0xBEEF, bits=fixed.spec.noise_bits)
    noise.draw_ints(len(XT))
    assert state == noise.lfsr.state
    assert cycles == s.nav.decide(XT[:1], XO[:1], 1)[2] + (len(XT) - 1) * s.nav.interval  # no lost cycle
    # one at a time (the input idles while each decision goes through)
    for k in range(0, 40):
        r, st, _ = s.decide(XT[k : k + 1], XO[k : k + 1], 0x1234 + k)
        np.testing.assert_array_equal(r, expected_rows(fixed, XT[k : k + 1], XO[k : k + 1], 0x1234 + k))
    # one vehicle per row, each from its own state
    states = np.random.default_rng(3).integers(1, 1 << 16, len(XT))
    sources = [LFSRNoise(seed=int(v), bits=fixed.spec.noise_bits) for v in states]
    n_int = np.array([src.draw_ints(1)[0] for src in sources])
    rows, after, _ = s.decide_vehicles(XT, XO, states)
    np.testing.assert_array_equal(rows, expected_rows(fixed, XT, XO, 0, n_int=n_int))
    np.testing.assert_array_equal(after, [src.lfsr.state for src in sources])


def test_native_decisions_equal_the_fixed_model_at_p1(p1, fixed, nav_codes):
    check_decisions(p1, fixed, nav_codes)


@pytest.mark.slow
def test_native_decisions_equal_the_fixed_model_at_p_all(fixed, nav_codes):
    needs_verilator()
    with NativeHil(fixed, parallel="all", root=ROOT, progress=False) as s:
        check_decisions(s, fixed, nav_codes)


def test_an_empty_batch_takes_no_cycle(p1):
    rows, state, cycles = p1.decide(np.zeros((0, 5), dtype=np.int64), np.zeros((0, 5), dtype=np.int64), 0xACE1)
    assert rows.shape == (0, 16) and state == 0xACE1 and cycles == 0


# -- worlds: the fixed backend's, world by world -------------------------------------------------


def check_batch(s, model, n=10):
    params = model.world_params()
    scs = [random_world(k, params=params)[0] for k in range(n)]
    a, b = s.batch(scs, range(n)), famnn_batch(model, scs, range(n), backend="fixed")
    while True:
        act = a.step()
        np.testing.assert_array_equal(act, b.step())
        for f in FIELDS:
            np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
        np.testing.assert_array_equal(a.noise.state, b.noise.state)
        if len(act) == 0:
            break
    assert "reached" in a.outcomes()


def test_a_native_batch_of_worlds_follows_the_fixed_batch_at_every_step(p1, model):
    check_batch(p1, model)


@pytest.mark.slow
def test_a_native_batch_of_worlds_follows_the_fixed_batch_at_p_all(model):
    needs_verilator()
    with NativeHil(model.fixed["quantised"], parallel="all", root=ROOT, progress=False) as s:
        check_batch(s, model, n=40)


def test_native_runs_equal_fixed_runs_on_the_paper_scenarios(p1, model):
    for name in ("vehicles", "complex"):
        sc = SC.load(name, base=model.world_params())
        f = run_world(sc.world(make_controllers(model, n=sc.n_vehicles, seed=2, backend="fixed")))
        h = run_world(sc.world(make_controllers(model, n=sc.n_vehicles, seed=2, backend="hdl", hdl=p1)))
        assert h.rows == f.rows and h.outcomes == f.outcomes, name
    assert p1.stats()["simulator"] == "native"


def test_cli_run_on_the_native_hdl_writes_the_fixed_trace(p1, model_dir, tmp_path):
    cli = CliRunner()
    base = ["run", "static", "--model", str(model_dir), "--seed", "4"]
    r = cli.invoke(main, [*base, "--out", str(tmp_path / "f"), "--backend", "fixed"])
    assert r.exit_code == 0, r.output
    hdl = ["--backend", "hdl", "--hdl-sim", "native", "--parallel", "1", "--hdl-build", str(ROOT)]
    r = cli.invoke(main, [*base, "--out", str(tmp_path / "h"), *hdl])
    assert r.exit_code == 0, r.output
    assert "hdl (native, P=1)" in r.output
    assert (tmp_path / "h" / "trace.csv").read_text() == (tmp_path / "f" / "trace.csv").read_text()


def test_bench_worlds_on_the_native_hdl_equals_the_fixed_backend_world_by_world(p1, model_dir, tmp_path):
    cli = CliRunner()
    base = ["bench-worlds", "--model", str(model_dir), "--n", "5", "--seed", "1", "--workers", "1"]
    r = cli.invoke(main, [*base, "--out", str(tmp_path / "f"), "--backend", "fixed"])
    assert r.exit_code == 0, r.output
    hdl = ["--backend", "hdl", "--hdl-sim", "native", "--parallel", "1", "--hdl-build", str(ROOT)]
    r = cli.invoke(main, [*base, "--out", str(tmp_path / "h"), *hdl])
    assert r.exit_code == 0, r.output
    f, h = (json.loads((tmp_path / d / "bench_worlds.json").read_text()) for d in ("f", "h"))
    assert h["backend"] == "hdl" and h["hdl"]["simulator"] == "native" and h["hdl"]["decisions"] > 0
    assert h["famnn"]["worlds"] == f["famnn"]["worlds"] and h["potential_field"] == f["potential_field"]


def test_bench_worlds_refuses_the_hdl_backend_off_the_native_harness(model_dir, tmp_path):
    args = ["bench-worlds", "--model", str(model_dir), "--out", str(tmp_path), "--backend", "hdl"]
    r = CliRunner().invoke(main, [*args, "--hdl-sim", "amaranth"])
    assert r.exit_code == 2
    assert r.output.endswith(
        "\nError: bench-worlds runs the hdl backend as one batch of worlds on --hdl-sim native, not amaranth\n"
    )


def test_a_faulty_design_is_caught(fixed, nav_codes):
    """The comparison can fail: a library built from a damaged model (every NN3 U sign bit flipped) differs."""
    needs_verilator()
    w = fixed.spec.weight_width
    bad = flip_bits(fixed, [("U", idx, w - 1) for idx in np.ndindex(fixed.nn3.U.shape)])
    XT, XO = nav_codes
    with NativeHil(bad, parallel=1, root=ROOT, progress=False) as s:
        rows, _, _ = s.decide(XT, XO, 0xACE1)
    assert not np.array_equal(rows, expected_rows(fixed, XT, XO, 0xACE1))
    np.testing.assert_array_equal(rows, expected_rows(bad, XT, XO, 0xACE1))  # the damaged model's own decisions
