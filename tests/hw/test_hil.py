"""Hardware in the loop: the hdl backend's traces equal the fixed backend's, field for field."""

import json
import re
from contextlib import nullcontext
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from famnn.hw import cosim
from famnn.hw.hil import AmaranthHil, CocotbHil, open_session
from famnn.hw.reference import expected_rows
from famnn.model.faults import flip_bits
from famnn.sim import scenario as SC
from famnn.sim.cli import main
from famnn.sim.run import HDL_CANNOT_LEARN, LearnOptions, learning_run, make_controllers, run_world, trace_csv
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
    assert st["cycles_per_decision"] == 81 + 1  # latency at P=1 (capacity 64), plus the accepting cycle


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
        assert s.stats()["cycles_per_decision"] == 81 + 1  # latency at P=1 (capacity 64), plus the accepting cycle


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


# -- famnn run --learn on the hdl backend (issue 13, item 4) -----------------------------------------


def learning_trace(model, fixed, name, backend, *, capacity=None, codes=None):
    """A run of ``name`` that learns on every input: (trace, learning summary, learnt model, learner,
    and on hdl the session's decisions on ``codes`` after the run)."""
    sc = SC.load(name, base=model.world_params())
    session = AmaranthHil(fixed, parallel=4) if backend == "hdl" else nullcontext()
    with session as s:
        options = LearnOptions(capacity=capacity)
        ctrls, learning = learning_run(model, n=sc.n_vehicles, seed=0, backend=backend, options=options, hdl=s)
        result = run_world(sc.world(ctrls), learning=learning)
        (lr,) = learning.models
        after = s.decide(*codes, 0xACE1)[0] if backend == "hdl" else None
        return trace_csv(result.rows), learning.summary(), lr.state().to_dict(), lr, after


@pytest.mark.parametrize(
    ("name", "capacity"), [("static", (12, 40)), pytest.param("vehicles", None, marks=pytest.mark.slow)]
)
def test_a_learning_run_on_the_hdl_backend_has_the_fixed_backends_trace(model, fixed, nav_codes, name, capacity):
    """The hardware learner learns each sample and writes the category into famnn_nav's memories through
    the host port; famnn_nav decides with them. The trace (decisions, learning columns, categories), the
    learning summary and the learnt model equal the fixed backend's; the learning changed the model, and
    after the run famnn_nav decides as the learnt model does."""
    XT, XO = nav_codes[0][:200], nav_codes[1][:200]
    f = learning_trace(model, fixed, name, "fixed", capacity=capacity)
    h = learning_trace(model, fixed, name, "hdl", capacity=capacity, codes=(XT, XO))
    assert h[0] == f[0]
    assert h[1:3] == f[1:3]
    summary, lr, after = h[1], h[3], h[4]
    assert summary["famnn1"]["presented"] > 0 and summary["famnn1"]["created"] + summary["famnn2"]["created"] > 0
    assert lr.session.dut.capacity == (tuple(capacity) if capacity else (16, 64))
    assert lr.stats()["famnn_nav_host"]["writes"] > 0
    learnt = lr.state()
    assert learnt.to_dict() != fixed.to_dict()
    np.testing.assert_array_equal(after, expected_rows(learnt, XT, XO, 0xACE1))


def test_cli_run_learns_on_the_hdl_backend_as_on_the_fixed_one(model_dir, tmp_path):
    cli = CliRunner()
    out = {}
    for backend in ("fixed", "hdl"):
        args = ["run", "static", "--model", str(model_dir), "--out", str(tmp_path / backend), "--backend", backend]
        r = cli.invoke(main, [*args, "--learn"])
        assert r.exit_code == 0, r.output
        out[backend] = (tmp_path / backend / "trace.csv").read_text()
    assert out["hdl"] == out["fixed"]
    learnt = [json.loads((tmp_path / b / "model.json").read_text())["payload"]["fixed"] for b in ("fixed", "hdl")]
    assert learnt[0] == learnt[1]
    r = cli.invoke(main, [*args, "--learn", "--hdl-sim", "verilator"])
    assert r.exit_code == 2 and r.output.endswith(f"Error: {HDL_CANNOT_LEARN}\n")
