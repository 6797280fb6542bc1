"""famnn sweep-hw: every point built, synthesised and simulated; Pareto marks; the cache; the command."""

import json

from click.testing import CliRunner

from famnn.sim.cli import main
from famnn.sim.studies.jobs import Cluster
from famnn.sim.studies.sweep import pareto, sweep_hw, sweep_table, write_sweep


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


def test_a_small_sweep_measures_every_point(model_dir, tmp_path):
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


def test_the_timing_column_is_filled_from_nextpnr(model_dir, tmp_path, monkeypatch):
    """--timing: each point's row gets famnn timing's Fmax and critical path, and the table a column.
    nextpnr and its Yosys run are replaced by a stand-in that writes a recorded nextpnr report (P = 4,
    n = 10, seed 1); the point's Xilinx synthesis and its simulation are real."""
    import subprocess
    from pathlib import Path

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
        model_dir, tmp_path, parallel=(3,), widths=(6,), cluster=Cluster.here(), progress=False, timing=True
    )
    (row,) = report["rows"]
    assert calls == ["synth_ecp5", "nextpnr"] and report["timing"]
    t = row["timing"]
    assert t["fmax_mhz"] == 91.12 and t["seeds"] == [1] and not t["meets_goal"] and t["goal_mhz"] == 100.0
    assert t["critical_path"]["total_ns"] == 10.974 and t["critical_path"]["start"].startswith("dut.famnn2.")
    table = sweep_table(report)
    assert "Fmax ECP5 MHz (seed 1) | critical path |" in table.splitlines()[0]
    assert "| 91.12 | 10.974 ns," in table
    # a second run keeps the report of unchanged Verilog; without --timing there is no column
    again = sweep_hw(
        model_dir, tmp_path, parallel=(3,), widths=(6,), cluster=Cluster.here(), progress=False, timing=True
    )
    assert again["rows"][0]["seconds"]["timing_cached"] and calls == ["synth_ecp5", "nextpnr"]
    plain = sweep_hw(model_dir, tmp_path, parallel=(3,), widths=(6,), cluster=Cluster.here(), progress=False)
    assert plain["rows"][0]["timing"] is None and "Fmax" not in sweep_table(plain)
