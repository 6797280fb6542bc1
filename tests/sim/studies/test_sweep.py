"""famnn sweep-hw: every point built, synthesised and simulated; Pareto marks; the cache; the command."""

import copy
import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from famnn.hw.learner import Outcome, SFAMLearner, learning_cycles
from famnn.hw.top import FamnnNav
from famnn.model.core.fixedpoint import Quantiser
from famnn.model.fixed import IntSFAM
from famnn.sim.cli import main
from famnn.sim.studies import sweep
from famnn.sim.studies.jobs import Cluster
from famnn.sim.studies.sweep import (
    learn_command_cycles,
    pareto,
    sweep_hw,
    sweep_table,
    timing_nn3_products,
    write_sweep,
)


def test_pareto_marks_dominated_points_per_width():
    rows = [
        {"n": 8, "LUT": 100, "cycles_streamed": 10},
        {"n": 8, "LUT": 200, "cycles_streamed": 5},
        {"n": 8, "LUT": 250, "cycles_streamed": 5},  # dominated by the one above
        {"n": 8, "LUT": 100, "cycles_streamed": 10},  # equal to the first: neither dominates
        {"n": 10, "LUT": 300, "cycles_streamed": 20},  # worse than all of n=8, but alone in its width
    ]
    pareto(rows)
    assert [r["pareto"] for r in rows] == [True, True, False, True, True]


def test_a_small_sweep_measures_every_point(model_dir, tmp_path, monkeypatch):
    report = sweep_hw(model_dir, tmp_path, parallel=(1, 3), widths=(6,), cluster=Cluster.here(), progress=False)
    rows = report["rows"]
    assert [(r["parallel"], r["n"]) for r in rows] == [(1, 6), (3, 6)]
    for r in rows:
        assert r["LUT"] > 0 and r["FF"] > 0 and r["logic_levels"] > 0 and r["BRAM"] == 0
        assert r["matches_design"], r
        assert not r["seconds"]["synth_cached"]
    one, three = rows
    # three lanes cost area and save cycles: the measured interval falls from 64 (FAMNN2's capacity) to 22
    assert three["LUT"] > one["LUT"]
    assert one["cycles_streamed"] == 64 and three["cycles_streamed"] == 22
    assert one["cycles_one_at_a_time"] > three["cycles_one_at_a_time"]
    assert all(r["pareto"] for r in rows)
    write_sweep(report, tmp_path)
    assert json.loads((tmp_path / "sweep_hw.json").read_text())["rows"][0]["LUT"] == one["LUT"]
    assert (tmp_path / "sweep_hw.png").stat().st_size > 10_000
    assert "| 6 | 3 |" in sweep_table(report)
    # a second run reuses the synthesis of unchanged Verilog, with the same figures
    again = sweep_hw(model_dir, tmp_path, parallel=(1,), widths=(6,), cluster=Cluster.here(), progress=False)["rows"][0]
    assert again["seconds"]["synth_cached"] and again["LUT"] == one["LUT"]
    check_the_timing_column_is_filled_from_nextpnr(model_dir, tmp_path, monkeypatch)


def test_only_p_all_puts_nn3s_products_in_the_fabric_for_ecp5():
    """P = all's classifiers take the LFE5U-85F's 156 MULT18X18D; every other point keeps NN3's in them."""
    assert [timing_nn3_products(P) for P in (1, 2, 4, 8, 16, "all")] == ["dsp"] * 5 + ["fabric"]


def test_command_refuses_bad_lists(model_dir, tmp_path):
    cli = CliRunner()
    r = cli.invoke(main, ["sweep-hw", "--model", str(model_dir), "--out", str(tmp_path), "--bits", "8,x"])
    assert r.exit_code == 2 and "comma-separated integers" in r.output
    r = cli.invoke(main, ["sweep-hw", "--model", str(model_dir), "--out", str(tmp_path), "--bits", "1"])
    assert r.exit_code == 2 and "[2, 16]" in r.output
    r = cli.invoke(main, ["sweep-hw", "--model", str(model_dir), "--out", str(tmp_path), "--parallel", "0"])
    assert r.exit_code == 2 and "positive integer" in r.output
    r = cli.invoke(main, ["sweep-hw", "--model", str(tmp_path / "none"), "--out", str(tmp_path)])
    assert r.exit_code == 1


# The cycles the learn-mode top adds to the learner's (docs/learning-hw.md: it takes the command into
# its skid buffer and a register, hands it to the learner, and registers the result).
TOP_LEARN_OVERHEAD = 4


@pytest.mark.parametrize("parallel", [1, 4])
def test_learn_cycles_through_the_top_are_the_learners_plus_a_constant(trained, parallel):
    """sweep-hw's learn cycles, one command at a time through FamnnNav(learn=True), on FAMNN1's training
    set: every sample takes the standalone learner's cycles plus the same overhead. (Streamed, the top's
    skid buffer takes the next command early, and its wait would count too.)"""
    model, data = trained
    fixed = model.fixed["quantised"]
    X, y = Quantiser(fixed.spec)(data["famnn1"][0]), np.asarray(data["famnn1"][1])
    f = fixed.famnn1
    net = IntSFAM(spec=fixed.spec, rho=f.rho, epsilon=f.epsilon, capacity=16, n_classes=6).fit(X[:1], y[:1])
    boot = copy.deepcopy(fixed)
    boot.famnn1 = net
    dut = FamnnNav(fixed=boot, parallel=parallel, capacity=(16, 64), learn=True)
    zero = [0] * fixed.spec.m
    items = [
        {"xt": [int(v) for v in x], "xo": zero, "learn_t": 1, "learn_o": 0, "t_label": int(c), "o_label": 0}
        for x, c in zip(X[1:], y[1:])
    ]
    top, _ = learn_command_cycles(dut, items, dut.lo.payload.t)
    alone = SFAMLearner(
        spec=fixed.spec,
        capacity=16,
        n_classes=6,
        theta=net.theta,
        step=net.step,
        parallel=parallel,
        weights=net.weights_,
        labels=net.labels_,
    )
    want = np.array(learning_cycles(alone, X[1:], y[1:])["cycles"]) + TOP_LEARN_OVERHEAD
    np.testing.assert_array_equal(top, want)
    assert len(set(top)) > 3  # the set has searches of several lengths


@pytest.mark.parametrize("parallel", [1, 4])
def test_the_worst_learn_case_through_the_top_is_measured(model, parallel):
    """FAMNN2 full (64 identical categories of label 1, epsilon = 0 so match tracking keeps the twins'
    equal match) and a sample of label 2 that all resonate with: 65 passes, then a refusal, in
    6 + 65 (ceil(64/P) + 2) cycles through the learn-mode top (the learner's worst case plus 4)."""
    fixed = model.fixed["quantised"]
    spec = fixed.spec
    w = np.concatenate([np.full(spec.m, 200), np.full(spec.m, spec.q_max - 600)])
    net = IntSFAM(spec=spec, rho=0.2, epsilon=0.0, capacity=64, n_classes=30)
    net.weights_, net.labels_ = np.tile(w, (64, 1)), np.ones(64, dtype=np.int64)
    boot = copy.deepcopy(fixed)
    boot.famnn2 = net
    dut = FamnnNav(fixed=boot, parallel=parallel, capacity=(16, 64), learn=True)
    zero = [0] * spec.m
    item = {"xt": zero, "xo": [400] * spec.m, "learn_t": 0, "learn_o": 1, "t_label": 0, "o_label": 2}
    cycles, outcomes = learn_command_cycles(dut, [item], dut.lo.payload.o)
    assert outcomes == [Outcome.REFUSED]
    assert cycles == [6 + 65 * (-(-64 // parallel) + 2)]  # 4,296 at P = 1, 1,176 at P = 4


def check_the_timing_column_is_filled_from_nextpnr(model_dir, tmp_path, monkeypatch):
    """--timing: each point's row gets famnn timing's Fmax and critical path, and the table a column.
    nextpnr and its Yosys run are replaced by a stand-in that writes a recorded nextpnr report (P = 4,
    n = 10, seed 1); the point's Xilinx synthesis (cached by the small sweep before it) and its
    simulation are real. The point is P = 1 at n = 6 (the recorded report does not depend on it). As a
    test of its own, with its own synthesis, this took 37 s of a 34-minute serial run."""
    recorded = (Path(__file__).parents[2] / "hw" / "data" / "nextpnr_report_P4_n10_seed1.json").read_text()
    real, calls = subprocess.run, []

    def fake_run(cmd, *args, cwd=None, **kw):
        cmd = [str(c) for c in cmd]
        if "nextpnr" in Path(cmd[0]).name:
            calls.append("nextpnr")
            (Path(cwd) / cmd[cmd.index("--report") + 1]).write_text(recorded)
            return subprocess.CompletedProcess(cmd, 0, "", "")
        if any("synth_ecp5" in c for c in cmd):
            calls.append("synth_ecp5")
            return subprocess.CompletedProcess(cmd, 0, "", "")
        return real(cmd, *args, cwd=cwd, **kw)

    monkeypatch.setattr(subprocess, "run", fake_run)
    report = sweep_hw(
        model_dir, tmp_path, parallel=(1,), widths=(6,), cluster=Cluster.here(), progress=False, timing=True
    )
    (row,) = report["rows"]
    assert calls == ["synth_ecp5", "nextpnr"] and report["timing"]
    # nextpnr times the point written again for ECP5 beside it (famnn.hw.dsp's MULT18X18D registers)
    assert json.loads((Path(row["directory"]) / "ecp5" / "famnn_nav.json").read_text())["target"] == "ecp5"
    t = row["timing"]
    assert t["nn3_products"] == "dsp"  # in the fabric only at P = all (timing_nn3_products)
    assert t["fmax_mhz"] == 91.12 and t["seeds"] == [1] and not t["meets_goal"] and t["goal_mhz"] == 100.0
    assert t["critical_path"]["total_ns"] == 10.974 and t["critical_path"]["start"].startswith("dut.famnn2.")
    table = sweep_table(report)
    assert "Fmax ECP5 MHz (seed 1) | critical path |" in table.splitlines()[0]
    assert "| 91.12 | 10.974 ns," in table
    # a second run keeps the report of unchanged Verilog; without --timing there is no column
    again = sweep_hw(
        model_dir, tmp_path, parallel=(1,), widths=(6,), cluster=Cluster.here(), progress=False, timing=True
    )
    assert again["rows"][0]["seconds"]["timing_cached"] and calls == ["synth_ecp5", "nextpnr"]
    plain = sweep_hw(model_dir, tmp_path, parallel=(1,), widths=(6,), cluster=Cluster.here(), progress=False)
    assert plain["rows"][0]["timing"] is None and "Fmax" not in sweep_table(plain)

    # a point whose place and route gives no figure keeps its other figures and says why
    def no_seed_finished(d, seeds):
        raise RuntimeError(f"no nextpnr seed of {d} finished within 1800 s (seeds 1):\nmore")

    monkeypatch.setattr(sweep, "place_and_route", no_seed_finished)
    (Path(row["directory"]) / "ecp5" / "timing_report.json").unlink()  # not the cached report
    failed = sweep_hw(
        model_dir, tmp_path, parallel=(1,), widths=(6,), cluster=Cluster.here(), progress=False, timing=True
    )
    (r,) = failed["rows"]
    assert r["timing"] is None and r["timing_error"].startswith("no nextpnr seed of ")
    assert r["LUT"] == plain["rows"][0]["LUT"]
    assert "| no figure | no nextpnr seed of " in sweep_table(failed) and "more" not in sweep_table(failed)
