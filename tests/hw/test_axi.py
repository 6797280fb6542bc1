"""famnn_axi (famnn.hw.axi): the AXI4-Stream packing, the generated Verilog's interface attributes,
and the cocotbext-axi testbench on Verilator and Icarus (every decision against the fixed model)."""

import copy
import json
import re
from pathlib import Path

import numpy as np
import pytest

from famnn.hw import cosim, regmap
from famnn.hw.axi import AxiPacking, FamnnAxi, regmap_parameters, spec_id
from famnn.hw.axil import port_attributes
from famnn.hw.build import generate_axi, lint
from famnn.model.core.fixedpoint import FixedSpec, Quantiser
from famnn.model.fixed import IntNN3
from famnn.model.training import fixed_model_for, train
from famnn.sim.studies.evaluate import navigation_observations
from tests.hw.test_cocotb import write_vectors

ROOT = Path(__file__).resolve().parents[2] / "build" / "cocotb"


def test_packing_is_byte_aligned_and_documented():
    pk = AxiPacking(FixedSpec(n=10))
    assert (pk.obs_bytes, pk.dec_bytes, pk.code_bytes) == (32, 32, 2)
    assert [(f.name, f.byte, f.bytes) for f in pk.obs_fields[:2]] == [("xt0", 0, 2), ("xt1", 2, 2)]
    assert [(f.name, f.byte) for f in pk.dec_fields[:5]] == [
        ("action", 0), ("t_class", 1), ("o_class", 2), ("flags", 3), ("a0", 4)
    ]  # fmt: skip
    assert {(f.name, f.byte, f.bytes) for f in pk.dec_fields[-5:]} == {(f"v{k}", 24 + k, 1) for k in range(5)}
    assert AxiPacking(FixedSpec(n=8)).obs_bytes == 16  # 10 one-byte codes, rounded up to 16


def test_packing_round_trips_an_observation_and_a_decision():
    pk = AxiPacking(FixedSpec(n=10))
    word = pk.pack_observation([1, 2, 3, 4, 1023], [5, 6, 7, 8, 9])
    assert word & 0xFFFF == 1 and (word >> 64) & 0xFFFF == 1023 and (word >> 144) & 0xFFFF == 9
    dec = 3 | 2 << 8 | 31 << 16 | 0b101 << 24 | 12345 << 32 | 255 << (8 * 24)
    d = pk.unpack_decision(dec)
    assert (d["action"], d["t_class"], d["o_class"], d["stop"], d["unfamiliar_t"], d["unfamiliar_o"]) == (
        3, 2, 31, 1, 0, 1
    )  # fmt: skip
    assert d["a[0]"] == 12345 and d["noise[0]"] == 256


def test_packing_of_a_learn_command_and_of_a_learn_result():
    pk = AxiPacking(FixedSpec(n=10))
    assert [(f.name, f.byte) for f in pk.learn_fields] == [("learn", 20), ("t_label", 21), ("o_label", 22)]
    word = pk.pack_observation([0] * 5, [7] * 5, learn=2, o_label=30)
    assert (word >> 160) & 0xFF == 2 and (word >> 176) & 0xFF == 30 and (word >> 80) & 0xFFFF == 7
    assert AxiPacking(FixedSpec(n=8)).learn_fields[0].byte == 10
    assert pk.unpack_learn_result(0b1000 << 24 | 1 << 8 | 2 | 12 << 48 | 5 << 32) == {
        "outcome_t": 2, "outcome_o": 1, "category_t": 5, "category_o": 12
    }  # fmt: skip
    assert pk.unpack_learn_result(0b0111 << 24) is None  # a decision


def test_packing_refuses_a_code_wider_than_its_field():
    with pytest.raises(ValueError) as e:
        AxiPacking(FixedSpec(n=10)).pack_observation([65536, 0, 0, 0, 0], [0] * 5)
    assert str(e.value) == "AxiPacking xt0 must lie in [0, 65535], not 65536"


def test_spec_id_tells_specs_apart():
    assert spec_id(FixedSpec(n=10)) == spec_id(FixedSpec(n=10))
    assert spec_id(FixedSpec(n=10)) != spec_id(FixedSpec(n=8))


def test_generated_famnn_axi_has_xilinx_ports_and_attributes_and_lints(fixed, tmp_path):
    d = generate_axi(fixed, tmp_path, parallel=4)
    text = (tmp_path / "famnn_axi.v").read_text()
    attrs = port_attributes(text, "famnn_axi")
    assert attrs["s_axi_awaddr"]["X_INTERFACE_INFO"] == "xilinx.com:interface:aximm:1.0 S_AXI AWADDR"
    assert attrs["s_axi_bresp"]["X_INTERFACE_INFO"] == "xilinx.com:interface:aximm:1.0 S_AXI BRESP"
    assert attrs["s_axi_rresp"]["X_INTERFACE_INFO"] == "xilinx.com:interface:aximm:1.0 S_AXI RRESP"
    assert "TDATA_NUM_BYTES 32" in attrs["m_axis_tdata"]["X_INTERFACE_PARAMETER"]
    assert attrs["aclk"]["X_INTERFACE_INFO"] == "xilinx.com:signal:clock:1.0 aclk CLK"
    assert "POLARITY ACTIVE_LOW" in attrs["aresetn"]["X_INTERFACE_PARAMETER"]
    assert not any(p.startswith(("clk", "rst")) or "__" in p for p in d["ports"])
    for name in ("famnn_axi.h", "registers.md", "famnn_axi_regs.py", "famnn_axi.regmap.json", "famnn_axi.md"):
        assert (tmp_path / name).stat().st_size > 0, name
    r = lint(tmp_path / "famnn_axi.v", top="famnn_axi")
    assert r.returncode == 0, r.stderr[-3000:]


def test_generation_is_reproducible(fixed, tmp_path):
    generate_axi(fixed, tmp_path / "a", parallel=4)
    generate_axi(fixed, tmp_path / "b", parallel=4)
    for f in sorted((tmp_path / "a").iterdir()):
        assert f.read_bytes() == (tmp_path / "b" / f.name).read_bytes(), f.name


# -- cocotbext-axi on both simulators ---------------------------------------------------------------

# Icarus's time goes to vvp deciding (tests/hw/test_cocotb.py), so it gets fewer observations: 200 in
# stream_with_gaps (each of the four gap mixes still ends two to four episodes), 50 after the load (of
# which models A and B decide some apart, or the test fails) and 50 per parity phase.
N_QUICK = {"verilator": 1500, "icarus": 200}
N_LOAD = {"verilator": 400, "icarus": 50}  # observations decided by the loaded model B
# The cocotb tests of a build without learn mode: all but learn_over_axi.
INFERENCE_TESTS = [
    "reset_holds_tready_low",
    "registers",
    "stream_with_gaps",
    "seed_and_soft_reset",
    "driver_over_cocotb",
    "load_a_model_and_read_it_back",
    "window_write_takes_effect_between_decisions",
    "stalled_sink_holds_the_window_and_soft_reset_ends_it",
]
CASES = [
    pytest.param("verilator", 4, 10, N_QUICK["verilator"], id="verilator-P4-n10"),
    pytest.param("icarus", 4, 8, N_QUICK["icarus"], id="icarus-P4-n8"),
    pytest.param("verilator", "all", 10, 10_000, id="verilator-Pall-n10-10k", marks=pytest.mark.slow),
    pytest.param("icarus", "all", 10, 10_000, id="icarus-Pall-n10-10k", marks=pytest.mark.slow),
]


@pytest.fixture(scope="module")
def model_b():
    """Model B: trained with another seed (1), so its FAMNN1/FAMNN2 weights differ from the
    default model's (seed 0); NN3 is trained without a seed and is the same (the test gives B
    another NN3: :func:`with_other_nn3`)."""
    return train(seed=1)[0]


def with_other_nn3(fixed):
    """``fixed`` with NN3's actions in reverse order in U and V's columns rotated by one, so that a
    load must write NN3's tables too (NN3 is trained without a seed: A and B share it)."""
    fixed = copy.deepcopy(fixed)
    fixed.nn3 = IntNN3(spec=fixed.spec, U=fixed.nn3.U[::-1].copy(), V=np.roll(fixed.nn3.V, 1, axis=1))
    return fixed


@pytest.mark.parametrize("sim,parallel,n,count", CASES)
def test_cocotb_famnn_axi(model, model_b, sim, parallel, n, count):
    reason = cosim.unavailable(sim)
    if reason:
        pytest.skip(f"{sim} testbench skipped: {reason}")
    fixed = fixed_model_for(model, spec=FixedSpec(n=n))
    fixed_b = with_other_nn3(fixed_model_for(model_b, spec=FixedSpec(n=n)))
    d = cosim.build_dir_for(ROOT, sim=sim, top="famnn_axi", parallel=parallel, n=n)
    cosim.prepare_axi(fixed, d, parallel=parallel, seed=0x4321)
    (d / "fixed_b.json").write_text(json.dumps(fixed_b.to_dict(), sort_keys=True) + "\n")
    obs = navigation_observations(model, n_steps=400, seed=7, params=model.world_params())
    q = Quantiser(fixed.spec)
    write_vectors(d / "vectors.npz", fixed.spec, (q(obs["X_T"][:400]), q(obs["X_O"][:400])))
    runner = cosim.build(sim, [d / "famnn_axi.v"], d / "sim_build", top="famnn_axi")
    env = {
        **cosim.axi_env(d),
        "FAMNN_VECTORS": (d / "vectors.npz").resolve(),
        "FAMNN_AXI_COUNT": count,
        "FAMNN_FIXED_B": (d / "fixed_b.json").resolve(),
        "FAMNN_AXI_LOAD_COUNT": N_LOAD[sim],
    }
    tests, failed, xml = cosim.run(runner, top="famnn_axi", module="test_famnn_axi", build_dir=d / "sim_build",
                                   extra_env=env, testcase=INFERENCE_TESTS)  # fmt: skip
    log = (d / "sim_build" / "test_famnn_axi.log").read_text()
    failures = f"{failed} of {tests} cocotb tests failed; see {xml}\n{log[-4000:]}"
    assert tests == len(INFERENCE_TESTS) and failed == 0, failures
    decided = sum(int(w) for w in re.findall(r"(\d+) decisions bit-exact in", log))
    assert decided == count, log[-3000:]
    loaded = re.findall(r"(\d+) decisions of the loaded model bit-exact", log)
    assert loaded == [str(N_LOAD[sim])], log[-3000:]


LEARN_CASES = [
    pytest.param("verilator", 4, 10, id="verilator-P4-n10-learn"),
    pytest.param("icarus", 4, 8, id="icarus-P4-n8-learn"),
]


LEARN_TESTS = ["registers", "learn_over_axi", "reset_in_the_middle_of_learning"]


@pytest.mark.parametrize("sim,parallel,n", LEARN_CASES)
def test_cocotb_famnn_axi_learns_over_axi(model, sim, parallel, n):
    """famnn_axi built with learn mode: the registers, learn_over_axi (FamnnCore.learn against
    FixedLearner, the memories read back, a learn command in order among decisions), and a reset in
    the middle of a learn command."""
    reason = cosim.unavailable(sim)
    if reason:
        pytest.skip(f"{sim} testbench skipped: {reason}")
    fixed = fixed_model_for(model, spec=FixedSpec(n=n))
    d = cosim.build_dir_for(ROOT, sim=sim, top="famnn_axi_learn", parallel=parallel, n=n)
    cosim.prepare_axi(fixed, d, parallel=parallel, seed=0x4321, learn=True)
    obs = navigation_observations(model, n_steps=400, seed=7, params=model.world_params())
    q = Quantiser(fixed.spec)
    write_vectors(d / "vectors.npz", fixed.spec, (q(obs["X_T"][:400]), q(obs["X_O"][:400])), n_random=100)
    runner = cosim.build(sim, [d / "famnn_axi.v"], d / "sim_build", top="famnn_axi")
    env = {**cosim.axi_env(d), "FAMNN_VECTORS": (d / "vectors.npz").resolve()}
    tests, failed, xml = cosim.run(runner, top="famnn_axi", module="test_famnn_axi", build_dir=d / "sim_build",
                                   extra_env=env, testcase=LEARN_TESTS)  # fmt: skip
    log = (d / "sim_build" / "test_famnn_axi.log").read_text()
    assert tests == len(LEARN_TESTS) and failed == 0, (
        f"{failed} of {tests} cocotb tests failed; see {xml}\n{log[-4000:]}"
    )
    assert "a learn command in a frame kept its place" in log, log[-3000:]
    assert "(wholly or not at all), no result; 6 samples after it as FixedLearner" in log, log[-3000:]


PARITY_CASES = [
    pytest.param("verilator", 4, 10, 300, id="verilator-P4-n10-parity"),
    pytest.param("icarus", 4, 8, 50, id="icarus-P4-n8-parity"),
]


@pytest.mark.parametrize("sim,parallel,n,count", PARITY_CASES)
def test_cocotb_famnn_axi_parity_upset_and_scrub(model, sim, parallel, n, count):
    """famnn_axi built with parity: the registers (VERSION, FEATURES.parity, PARITY, PARITY_ERRORS at
    0), and parity_upset_and_scrub (an upset injected through the window, decisions and their flag
    against the integer model of the upset image, the counter, the sticky flag, the scrub)."""
    reason = cosim.unavailable(sim)
    if reason:
        pytest.skip(f"{sim} testbench skipped: {reason}")
    fixed = fixed_model_for(model, spec=FixedSpec(n=n))
    d = cosim.build_dir_for(ROOT, sim=sim, top="famnn_axi_parity", parallel=parallel, n=n)
    cosim.prepare_axi(fixed, d, parallel=parallel, seed=0x4321, parity=True)
    obs = navigation_observations(model, n_steps=400, seed=7, params=model.world_params())
    q = Quantiser(fixed.spec)
    write_vectors(d / "vectors.npz", fixed.spec, (q(obs["X_T"][:400]), q(obs["X_O"][:400])), n_random=100)
    runner = cosim.build(sim, [d / "famnn_axi.v"], d / "sim_build", top="famnn_axi")
    env = {**cosim.axi_env(d), "FAMNN_VECTORS": (d / "vectors.npz").resolve(), "FAMNN_AXI_PARITY_COUNT": count}
    tests, failed, xml = cosim.run(runner, top="famnn_axi", module="test_famnn_axi", build_dir=d / "sim_build",
                                   extra_env=env, testcase=["registers", "parity_upset_and_scrub"])  # fmt: skip
    log = (d / "sim_build" / "test_famnn_axi.log").read_text()
    assert tests == 2 and failed == 0, f"{failed} of {tests} cocotb tests failed; see {xml}\n{log[-4000:]}"
    assert f"parity: {count} decisions of the upset image bit-exact and marked" in log, log[-3000:]


def test_famnn_axi_passes_parity_to_famnn_nav_and_marks_flags_bit_4(fixed, tmp_path):
    plain = generate_axi(fixed, tmp_path / "plain", parallel=4)
    d = generate_axi(fixed, tmp_path / "parity", parallel=4, parity=True)
    assert (plain["parity"], d["parity"]) == (False, True)
    assert d["memory_word_bits"] == plain["memory_word_bits"] + 1  # a weight word with its parity bit
    r = lint(tmp_path / "parity" / "famnn_axi.v", top="famnn_axi")
    assert r.returncode == 0, r.stderr[-3000:]
    flags = {f.name: f for f in AxiPacking(fixed.spec).dec_fields}["flags"]
    assert flags.width == 5 and "4 parity_error" in flags.meaning
    assert AxiPacking(fixed.spec).unpack_decision(0b10001 << 24)["parity_error"] == 1
    assert AxiPacking(fixed.spec).unpack_decision(0b01111 << 24)["parity_error"] == 0


def test_famnn_axi_refuses_parity_with_learn_as_famnn_nav_does(fixed, tmp_path):
    rm = regmap.load(parameters=regmap_parameters(0xACE1))
    with pytest.raises(ValueError) as e:
        FamnnAxi(fixed=fixed, regmap=rm, parallel=4, parity=True, learn=True)
    assert str(e.value) == "FamnnNav parity and learn exclude each other: the learner does not generate parity yet"


def test_generated_files_are_readable_by_other_users(fixed, tmp_path):
    generate_axi(fixed, tmp_path, parallel=4)
    modes = {f.name: f.stat().st_mode & 0o777 for f in tmp_path.iterdir()}
    assert set(modes.values()) == {0o644}, modes


def _regmap_with(tmp_path, old: str, new: str):
    rdl = tmp_path / "famnn_axi.rdl"
    text = regmap.RDL.read_text()
    assert old in text
    rdl.write_text(text.replace(old, new))
    return regmap.load(rdl, parameters=regmap_parameters(0xACE1))


def test_famnn_axi_refuses_a_window_too_narrow_for_its_words(fixed, tmp_path):
    rm = _regmap_with(tmp_path, "mementries = 8;", "mementries = 2;")
    with pytest.raises(ValueError) as e:
        FamnnAxi(fixed=fixed, regmap=rm, parallel=4)
    assert str(e.value) == "FamnnAxi memory words must fit the 2 MEM_DATA slices (64 bits), not 114 bits (n = 10)"


def test_famnn_axi_needs_the_memory_window(fixed, tmp_path):
    rm = _regmap_with(tmp_path, "} MEM_DATA @ 0x800;", "} OTHER @ 0x800;")
    with pytest.raises(ValueError) as e:
        FamnnAxi(fixed=fixed, regmap=rm, parallel=4)
    assert str(e.value) == "FamnnAxi regmap must have the memory window MEM_DATA, not ['OTHER']"
