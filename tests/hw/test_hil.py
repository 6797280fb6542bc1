"""Hardware in the loop: the hdl backend's traces equal the fixed backend's, field for field."""

import dataclasses
import json
import re
from contextlib import nullcontext
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from famnn.hw import cosim
from famnn.hw.hil import SESSIONS, AmaranthHil, CocotbHil, HilSession, NativeHil, open_session
from famnn.hw.reference import expected_rows
from famnn.model.faults import flip_bits
from famnn.sim import scenario as SC
from famnn.sim.cli import main
from famnn.sim.run import HDL_CANNOT_LEARN, LearnOptions, learning_run, make_controllers, run_world, trace_csv
from famnn.sim.studies.compare import compare_scenario
from tests.hw.test_cocotb import ROOT as COCOTB_ROOT

SCENARIOS = ("static", "vehicles", "oscillating", "complex")


def run(model, name, backend, session=None, seed=0, max_steps=None):
    sc = SC.load(name, base=model.world_params())
    if max_steps is not None:
        sc = dataclasses.replace(sc, params=dataclasses.replace(sc.params, max_steps=max_steps))
    return run_world(sc.world(make_controllers(model, n=sc.n_vehicles, seed=seed, backend=backend, hdl=session)))


@pytest.fixture(scope="module")
def fixed_runs(model):
    return {name: run(model, name, "fixed") for name in SCENARIOS}


def assert_same_trace(a, b, name):
    assert len(a.rows) == len(b.rows), name
    for ra, rb in zip(a.rows, b.rows):
        assert ra == rb, f"{name}: step {ra[0]} vehicle {ra[1]} differs:\n{ra}\n{rb}"
    assert a.outcomes == b.outcomes


@pytest.mark.slow
def test_amaranth_hil_equals_fixed_on_the_paper_scenarios(model, fixed, fixed_runs):
    with AmaranthHil(fixed, parallel=1) as s:
        for name in SCENARIOS:
            assert_same_trace(fixed_runs[name], run(model, name, "hdl", s), name)
        st = s.stats()
    assert st["decisions"] == sum(len(r.rows) for r in fixed_runs.values())
    assert st["cycles_per_decision"] == 86 + 1  # latency at P=1 (capacity 64), plus the accepting cycle


# The Amaranth simulator takes about 50 ms a decision at P = 1: `make test` runs the two one-vehicle paper
# scenarios on it (265 of the 1,175 decisions), test-slow all four (above). All four run in `make test` on
# famnn_nav's Verilog under Verilator (test_verilator_hil_equals_fixed_on_the_paper_scenarios), and
# `vehicles` runs on the Amaranth simulator through compare (test_compare_reports_the_same_figures_...).
def test_amaranth_hil_equals_fixed_on_the_one_vehicle_paper_scenarios(model, fixed, fixed_runs):
    names = ("static", "oscillating")
    with AmaranthHil(fixed, parallel=1) as s:
        for name in names:
            assert sc_vehicles(model, name) == 1, name
            assert_same_trace(fixed_runs[name], run(model, name, "hdl", s), name)
        st = s.stats()
        assert st["decisions"] == sum(len(fixed_runs[name].rows) for name in names)
        # one vehicle: each decision is a transfer of its own, famnn_nav's latency plus the accepting cycle
        assert st["cycles_per_decision"] == s.dut.latency + 1


def sc_vehicles(model, name):
    return SC.load(name, base=model.world_params()).n_vehicles


# P = all in the Amaranth simulator: the whole of `static` (134 steps) took 43 s of a 34-minute serial run;
# `make test` runs its first 60 steps, test-slow the whole run.
@pytest.mark.parametrize("max_steps", [60, pytest.param(None, id="whole", marks=pytest.mark.slow)])
def test_amaranth_hil_fully_parallel(model, fixed, fixed_runs, max_steps):
    want = fixed_runs["static"] if max_steps is None else run(model, "static", "fixed", max_steps=max_steps)
    with AmaranthHil(fixed, parallel="all") as s:
        assert_same_trace(want, run(model, "static", "hdl", s, max_steps=max_steps), "static")
        assert s.stats()["cycles_per_decision"] == s.dut.latency + 1


def test_verilator_hil_equals_fixed_on_the_paper_scenarios(model, fixed, fixed_runs, tmp_path):
    reason = cosim.unavailable("verilator")
    if reason:
        pytest.skip(reason)
    with CocotbHil(fixed, parallel=1, simulator="verilator", root=cosim_root()) as s:
        for name in SCENARIOS:
            assert_same_trace(fixed_runs[name], run(model, name, "hdl", s), name)
        assert s.stats()["cycles_per_decision"] == 86 + 1  # latency at P=1 (capacity 64), plus the accepting cycle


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


# The Amaranth simulator writing a VCD took 34 s for the 134 steps of `static`, 10 s for 40 (at load 4):
# `make test` marks the first 40 steps, test-slow the whole run.
@pytest.mark.parametrize("max_steps", [40, pytest.param(None, id="whole", marks=pytest.mark.slow)])
def test_vcd_marks_every_decision(model, fixed, tmp_path, max_steps):
    vcd = tmp_path / "w" / "hil.vcd"
    with open_session(fixed, simulator="amaranth", parallel=1, vcd=vcd) as s:
        r = run(model, "static", "hdl", s, max_steps=max_steps)
    assert len(r.rows) == (max_steps or 134)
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


def test_cli_run_learns_under_icarus_at_a_capacity_as_on_the_fixed_backend(model_dir, tmp_path):
    """``--hdl-sim icarus --learn --capacity 12,40``: famnn_nav's Verilog is built at the learner's capacity
    (its own build folder), and the trace and the learnt model equal the fixed backend's."""
    reason = cosim.unavailable("icarus")
    if reason:
        pytest.fail(f"icarus is part of this machine's toolchain: {reason}")
    cli = CliRunner()
    build = tmp_path / "b"
    hdl = ["--hdl-sim", "icarus", "--hdl-build", str(build)]
    for backend, extra in (("fixed", []), ("hdl", hdl)):
        args = ["run", "static", "--model", str(model_dir), "--out", str(tmp_path / backend), "--backend", backend]
        r = cli.invoke(main, [*args, *extra, "--learn", "--capacity", "12,40"])
        assert r.exit_code == 0, r.output
    assert (tmp_path / "hdl" / "trace.csv").read_text() == (tmp_path / "fixed" / "trace.csv").read_text()
    learnt = [json.loads((tmp_path / b / "model.json").read_text())["payload"]["fixed"] for b in ("fixed", "hdl")]
    assert learnt[0] == learnt[1]
    summary = json.loads((tmp_path / "hdl" / "summary.json").read_text())
    assert summary["hdl"]["simulator"] == "icarus" and summary["learning"]["capacity"] == {"famnn1": 12, "famnn2": 40}
    assert (build / "icarus-famnn_hil-P1-n10-C12-40").is_dir()
    assert sorted(p.name for p in build.glob("icarus-sfam_learner-C*")) == [
        "icarus-sfam_learner-C12-K6-theta2046-step1-P1-n10-m5-sw14",
        "icarus-sfam_learner-C40-K30-theta1279-step1-P1-n10-m5-sw14",
    ]


def test_cli_run_learns_on_the_native_harness_as_on_the_fixed_backend(model_dir, tmp_path):
    """``famnn run --hdl-sim native --learn``: famnn_nav's library with its host-write slice, the learner's
    Verilog under Verilator (both under --hdl-build, here the cocotb builds' folder); the trace and the
    learnt model equal the fixed backend's."""
    cli = CliRunner()
    hdl = ["--hdl-sim", "native", "--hdl-build", str(COCOTB_ROOT)]
    for backend, extra in (("fixed", []), ("hdl", hdl)):
        args = ["run", "static", "--model", str(model_dir), "--out", str(tmp_path / backend), "--backend", backend]
        r = cli.invoke(main, [*args, *extra, "--learn"])
        assert r.exit_code == 0, r.output
    assert (tmp_path / "hdl" / "trace.csv").read_text() == (tmp_path / "fixed" / "trace.csv").read_text()
    learnt = [json.loads((tmp_path / b / "model.json").read_text())["payload"]["fixed"] for b in ("fixed", "hdl")]
    assert learnt[0] == learnt[1]
    summary = json.loads((tmp_path / "hdl" / "summary.json").read_text())
    assert summary["hdl"]["simulator"] == "native"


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


def learning_trace(model, fixed, name, backend, *, capacity=None, codes=None, session=None, max_steps=None):
    """A run of ``name`` that learns on every input: (trace, learning summary, learnt model, learner,
    and on hdl the session's decisions on ``codes`` after the run). ``session``: the hdl backend's
    (default an AmaranthHil at P = 4); ``max_steps``: a shorter run."""
    sc = SC.load(name, base=model.world_params())
    if max_steps is not None:
        sc = dataclasses.replace(sc, params=dataclasses.replace(sc.params, max_steps=max_steps))
    if backend != "hdl":
        session = nullcontext()
    elif session is None:
        session = AmaranthHil(fixed, parallel=4)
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


@pytest.mark.parametrize("sim", [*cosim.SIMULATORS, "native"])
def test_a_learning_run_on_verilog_has_the_fixed_backends_trace(model, fixed, nav_codes, sim):
    """The same check on famnn_nav's Verilog under cocotb (the learner's Verilog on the same simulator) and
    on the native harness (the learner's Verilog under Verilator): the learner learns each sample, the
    category goes into famnn_nav through the session's host writes (the HIL server's, the native driver's
    famnn_write), and the trace (categories included), the summary and the learnt model equal the fixed
    backend's. A short run (40 steps) at the default capacity, whose learner builds famnn train's share."""
    reason = cosim.unavailable("verilator" if sim == "native" else sim)
    if reason:
        pytest.fail(f"{sim} is part of this machine's toolchain: {reason}")
    XT, XO = nav_codes[0][:50], nav_codes[1][:50]
    f = learning_trace(model, fixed, "static", "fixed", max_steps=40)
    if sim == "native":
        session = NativeHil(fixed, parallel=1, root=cosim_root(), learner_root=COCOTB_ROOT, progress=False)
    else:
        session = CocotbHil(fixed, parallel=1, simulator=sim, root=cosim_root(), learner_root=COCOTB_ROOT)
    h = learning_trace(model, fixed, "static", "hdl", codes=(XT, XO), session=session, max_steps=40)
    assert h[0] == f[0]
    assert h[1:3] == f[1:3]
    summary, lr, after = h[1], h[3], h[4]
    assert summary["famnn1"]["created"] + summary["famnn2"]["created"] > 0
    assert lr.sessions == {}, "the session closes the learner it made (its simulators end with it)"
    learners = {c: lr.stats()[c]["simulator"] for c in ("famnn1", "famnn2")}
    assert set(learners.values()) == {"verilator" if sim == "native" else sim}
    assert lr.stats()["famnn_nav_host"]["writes"] > 0
    assert lr.stats()["famnn_nav_host"]["cycles"] >= lr.stats()["famnn_nav_host"]["writes"]
    learnt = lr.state()
    assert learnt.to_dict() != fixed.to_dict()
    np.testing.assert_array_equal(after, expected_rows(learnt, XT, XO, 0xACE1))


@pytest.mark.parametrize("cls, name", [(CocotbHil, "verilator"), (NativeHil, "native")])
def test_a_session_refuses_a_learner_of_another_capacity(fixed, cls, name):
    """famnn_nav's Verilog is built when the session opens: the learner must have its capacity (checked
    before any learner is built)."""
    s = cls.__new__(cls)  # no build: learner() checks before it opens anything
    s.fixed, s.capacity = fixed, (16, 64)
    if cls is CocotbHil:
        s.simulator = "verilator"
    with pytest.raises(ValueError) as e:
        s.learner(capacity=(12, 40))
    assert str(e.value) == (
        f"the {name} session's famnn_nav holds capacity (16, 64), its learner asks for (12, 40): "
        "open the session with capacity=(12, 40)"
    )


def test_a_session_without_a_learner_is_refused(model, fixed):
    """Every session of famnn.hw.hil learns; one without (HilSession's default) is refused by its learner()
    and, before any work, by a learning run."""
    s = HilSession(fixed, 1)
    with pytest.raises(ValueError) as e:
        s.learner()
    assert str(e.value) == (
        "the ? hdl session has no learner: a learning run writes what the hardware learner learns into "
        "famnn_nav's memories through the session's host port"
    )
    with pytest.raises(ValueError) as e:
        learning_run(model, n=1, seed=0, backend="hdl", options=LearnOptions(), hdl=s)
    assert str(e.value) == HDL_CANNOT_LEARN
    assert all(cls.can_learn for cls in SESSIONS.values())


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
