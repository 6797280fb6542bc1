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
