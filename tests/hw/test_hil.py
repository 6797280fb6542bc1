"""Hardware in the loop: the hdl backend's traces equal the fixed backend's, field for field."""

import json
import re
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from famnn.hw import cosim
from famnn.hw.hil import AmaranthHil, CocotbHil, open_session
from famnn.model.faults import flip_bits
from famnn.sim import scenario as SC
from famnn.sim.cli import main
from famnn.sim.run import make_controllers, run_world
from famnn.sim.studies.compare import compare_scenario

SCENARIOS = ("static", "vehicles", "oscillating", "complex")


def run(model, name, backend, session=None, seed=0):
    sc = SC.load(name, base=model.world_params())
    return run_world(sc.world(make_controllers(model, n=sc.n_vehicles, seed=seed, backend=backend, hdl=session)))


@pytest.fixture(scope="module")
def fixed_runs(model):
    return {name: run(model, name, "fixed") for name in SCENARIOS}


def assert_same_trace(a, b, name):
    assert len(a.rows) == len(b.rows), name
    for ra, rb in zip(a.rows, b.rows):
        assert ra == rb, f"{name}: step {ra[0]} vehicle {ra[1]} differs:\n{ra}\n{rb}"
    assert a.outcomes == b.outcomes


def test_amaranth_hil_equals_fixed_on_the_paper_scenarios(model, fixed, fixed_runs):
    with AmaranthHil(fixed, parallel=1) as s:
        for name in SCENARIOS:
            assert_same_trace(fixed_runs[name], run(model, name, "hdl", s), name)
        st = s.stats()
    assert st["decisions"] == sum(len(r.rows) for r in fixed_runs.values())
    assert st["cycles_per_decision"] == 78 + 1  # latency at P=1 (capacity 64), plus the accepting cycle


def test_amaranth_hil_fully_parallel(model, fixed, fixed_runs):
    with AmaranthHil(fixed, parallel="all") as s:
        assert_same_trace(fixed_runs["static"], run(model, "static", "hdl", s), "static")
        assert s.stats()["cycles_per_decision"] == s.dut.latency + 1


def test_verilator_hil_equals_fixed_on_the_paper_scenarios(model, fixed, fixed_runs, tmp_path):
    reason = cosim.unavailable("verilator")
    if reason:
        pytest.skip(reason)
    with CocotbHil(fixed, parallel=1, simulator="verilator", root=cosim_root()) as s:
        for name in SCENARIOS:
            assert_same_trace(fixed_runs[name], run(model, name, "hdl", s), name)
        assert s.stats()["cycles_per_decision"] == 78 + 1  # latency at P=1 (capacity 64), plus the accepting cycle


def test_icarus_hil(model, fixed, fixed_runs):
    reason = cosim.unavailable("icarus")
    if reason:
        pytest.skip(f"Icarus hardware-in-the-loop skipped: {reason}")
    with CocotbHil(fixed, parallel=1, simulator="icarus", root=cosim_root()) as s:
        assert_same_trace(fixed_runs["static"], run(model, "static", "hdl", s), "static")


def cosim_root():
    return Path(__file__).resolve().parents[2] / "build" / "hil"


def test_a_faulty_design_is_caught(model, fixed, fixed_runs):
    """The comparison can fail: hardware built from a damaged weight memory leaves the fixed trace."""
    w = fixed.spec.weight_width
    bad = flip_bits(fixed, [("U", idx, w - 1) for idx in np.ndindex(fixed.nn3.U.shape)])  # every U sign bit
    with AmaranthHil(bad, parallel=1) as s:
        r = run(model, "complex", "hdl", s)
    assert r.rows != fixed_runs["complex"].rows


def test_compare_reports_the_same_figures_for_hdl_as_for_fixed(model, fixed):
    sc = SC.load("vehicles", base=model.world_params())
    _, _, rf = compare_scenario(model, sc, seed=0, spec=fixed.spec)
    with AmaranthHil(fixed, parallel=1) as s:
        _, _, rh = compare_scenario(model, sc, seed=0, spec=fixed.spec, backend="hdl", hdl=s)
    for key in (
        "first_divergence_step",
        "first_divergence_step_per_vehicle",
        "identical_decision_share",
        "compared_steps",
        "max_position_gap",
        "max_position_gap_per_vehicle",
        "same_input_agreement",
    ):
        assert rf[key] == rh[key], key
    assert [o["fixed"] for o in rf["outcomes"]] == [o["hdl"] for o in rh["outcomes"]]
    assert rh["backend"] == "hdl" and rh["hdl"]["decisions"] > 0


def test_vcd_marks_every_decision(model, fixed, tmp_path):
    vcd = tmp_path / "w" / "hil.vcd"
    with open_session(fixed, simulator="amaranth", parallel=1, vcd=vcd) as s:
        r = run(model, "static", "hdl", s)
    text = vcd.read_text()
    code = re.search(r"\$var \w+ 32 (\S+) world_step", text).group(1)
    changes = re.findall(rf"^b([01]+) {re.escape(code)}$", text, re.M)
    assert len({int(c, 2) for c in changes}) == len(r.rows)  # one marker value per decision step
    assert (tmp_path / "w" / "hil.gtkw").exists()


def test_cli_run_and_compare_on_the_hdl_backend(model_dir, tmp_path):
    cli = CliRunner()
    r = cli.invoke(main, ["run", "static", "--model", str(model_dir), "--out", str(tmp_path / "h"), "--backend", "hdl"])
    assert r.exit_code == 0, r.output
    summary = json.loads((tmp_path / "h" / "summary.json").read_text())
    assert summary["backend"] == "hdl" and summary["hdl"]["simulator"] == "amaranth" and summary["all_reached"]
    f = cli.invoke(
        main, ["run", "static", "--model", str(model_dir), "--out", str(tmp_path / "f"), "--backend", "fixed"]
    )
    assert f.exit_code == 0
    assert (tmp_path / "h" / "trace.csv").read_text() == (tmp_path / "f" / "trace.csv").read_text()
    c = cli.invoke(
        main,
        [
            "compare",
            "static",
            "--model",
            str(model_dir),
            "--out",
            str(tmp_path / "c"),
            "--backend",
            "hdl",
            "--parallel",
            "4",
        ],
    )
    assert c.exit_code == 0, c.output
    assert "identical decisions: 100.00 %" in c.output and (tmp_path / "c" / "trace_hdl.csv").exists()


@pytest.mark.parametrize(
    "args,message",
    [
        (["--backend", "fixed", "--vcd", "x.vcd"], "use them with --backend hdl"),
        (["--backend", "hdl", "--fst", "x.fst"], "VCD only"),
        (["--backend", "hdl", "--vcd", "a.vcd", "--fst", "b.fst"], "one waveform format"),
        (["--backend", "hdl", "--parallel", "0"], "positive integer"),
    ],
)
def test_cli_refuses_bad_hdl_options(model_dir, tmp_path, args, message):
    r = CliRunner().invoke(main, ["run", "static", "--model", str(model_dir), "--out", str(tmp_path), *args])
    assert r.exit_code != 0 and message in r.output, r.output


def test_unavailable_simulator_is_a_clear_error(model_dir, tmp_path, monkeypatch):
    monkeypatch.setattr(cosim.shutil, "which", lambda name: None)
    r = CliRunner().invoke(
        main,
        ["run", "static", "--model", str(model_dir), "--out", str(tmp_path), "--backend", "hdl", "--hdl-sim", "icarus"],
    )
    assert r.exit_code != 0 and "Icarus Verilog is not installed" in r.output, r.output
    assert np.all([not (tmp_path / f).exists() for f in ("trace.csv", "summary.json")])
