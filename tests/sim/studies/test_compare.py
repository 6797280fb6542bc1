import json

import numpy as np
import pytest
from click.testing import CliRunner

from famnn.model.core.fixedpoint import FixedSpec
from famnn.sim import scenario as SC
from famnn.sim.cli import main
from famnn.sim.run import make_controllers, run_world
from famnn.sim.studies.compare import compare_scenario, compare_table, compare_traces, hdl_lines, sweep_bits_table


@pytest.mark.parametrize("name", SC.BUILTIN)
def test_fixed_agrees_with_float_on_the_four_scenarios(model, name):
    sc = SC.load(name)
    same_outcomes = 0
    for seed in range(5):
        ref, fix, rep = compare_scenario(model, sc, seed=seed, spec=FixedSpec())
        same_outcomes += all(o["fixed"] == o["float"] for o in rep["outcomes"])
        # Replayed on the float run's own inputs and noise, the integer model decides the same.
        assert rep["same_input_agreement"]["action"] >= 0.995, rep["same_input_agreement"]
        assert rep["same_input_agreement"]["o_class"] >= 0.999, rep["same_input_agreement"]
    assert same_outcomes >= 4, f"{name}: float and fixed outcomes differ in {5 - same_outcomes} of 5 seeds"


def test_float_and_fixed_share_the_noise_sequence(model):
    sc = SC.load("static")
    kw = dict(n=1, seed=4, noise="lfsr")
    a = run_world(sc.world(make_controllers(model, backend="float", **kw)))
    b = run_world(sc.world(make_controllers(model, backend="fixed", **kw)))
    k = min(len(a.rows), len(b.rows))
    na = np.array([r[22:27] for r in a.rows[:k]], dtype=float)
    nb = np.array([r[22:27] for r in b.rows[:k]], dtype=float)
    np.testing.assert_array_equal(na, nb)
    assert np.all((na * 256) == np.round(na * 256)) and na.min() > 0


def test_compare_traces_finds_the_first_divergence():
    class R:
        def __init__(self, paths, outcomes):
            self.paths, self.outcomes = paths, outcomes

    row = lambda step, action: [step, 0] + [0.0] * 25 + [action, 0, 0, 0]  # noqa: E731
    a = [row(0, 3), row(1, 3), row(2, 2), row(3, 3)]
    b = [row(0, 3), row(1, 3), row(2, 4), row(3, 3)]
    p = np.zeros((5, 2))
    q = p.copy()
    q[3:] = [[0.3, 0.4], [0.6, 0.8]]
    rep = compare_traces(R([p], ["reached"]), R([q], ["timeout"]), a, b)
    assert rep["first_divergence_step"] == 2 and rep["identical_decision_share"] == 0.75
    assert rep["max_position_gap"] == pytest.approx(1.0)
    assert rep["outcomes"] == [{"vehicle": 0, "float": "reached", "fixed": "timeout"}]


def test_compare_and_run_commands(model, tmp_path):
    model.save(tmp_path / "m")
    runner = CliRunner()
    out = tmp_path / "cmp"
    r = runner.invoke(
        main, ["compare", "oscillating", "--model", str(tmp_path / "m"), "--out", str(out), "--bits", "6"]
    )
    assert r.exit_code == 0, r.output
    rep = json.loads((out / "compare_report.json").read_text())
    assert set(rep) >= {"first_divergence_step", "identical_decision_share", "outcomes", "max_position_gap"}
    assert rep["spec"]["chosen"]["n"] == 6
    assert (out / "trace_float.csv").exists() and (out / "trace_fixed.csv").exists() and (out / "compare.png").exists()
    r = runner.invoke(
        main, ["run", "static", "--model", str(tmp_path / "m"), "--out", str(tmp_path / "f"), "--backend", "fixed"]
    )
    assert r.exit_code == 0, r.output
    assert json.loads((tmp_path / "f" / "summary.json").read_text())["backend"] == "fixed"
    r = runner.invoke(
        main,
        [
            "run",
            "static",
            "--model",
            str(tmp_path / "m"),
            "--out",
            str(tmp_path / "g"),
            "--backend",
            "fixed",
            "--noise",
            "uniform",
        ],
    )
    assert r.exit_code == 2 and "the fixed backend draws its noise from the LFSR" in r.output


def _compare_report(backend="fixed", **extra):
    return {
        "first_divergence_step": 57,
        "identical_decision_share": 0.9876,
        "compared_steps": 131,
        "max_position_gap": 0.31249,
        "same_input_agreement": {"action": 1.0, "t_class": 0.99237, "o_class": 0.995},
        "outcomes": [{"vehicle": 0, "float": "reached", backend: "timeout"}],
        "backend": backend,
        **extra,
    }


HDL_STATS = {
    "simulator": "verilator",
    "parallel": 4,
    "decisions": 134,
    "cycles_per_decision": 24.0,
    "decisions_per_s": 78.8,
}


def test_compare_table_summarises_the_report():
    assert compare_table(_compare_report()) == (
        "first divergence step: 57; identical decisions: 98.76 % of 131 steps; max position gap 0.312 m\n"
        "on the float trace's own inputs: decisions 100.00 %, T 99.24 %, O 99.50 %\n"
        "Veh1: float reached, fixed timeout"
    )


def test_compare_table_names_the_hdl_speed_and_the_waveform():
    table = compare_table(_compare_report("hdl", hdl=HDL_STATS), waveform="w.vcd").splitlines()
    assert table[2:] == [
        "hdl (verilator, P=4): 134 decisions, 24.0 cycles each, 79 decisions/s",
        "waveform: w.vcd (markers: world_step, vehicle)",
        "Veh1: float reached, hdl timeout",
    ]
    assert hdl_lines(HDL_STATS) == table[2:3]


def test_sweep_bits_table_gives_a_row_per_width_and_source():
    row = {
        "n": 6,
        "source": "quantised",
        "t_agreement": 0.996,
        "o_agreement": 0.999,
        "decision_agreement": 0.99649,
        "memory_bits": {"total": 5453},
        "scenarios_all_reached": {"static": 1},
    }
    report = {"rows": [row], "smallest_n_at_999": {"quantised": 7}}
    header = f"{'n':>3} {'source':<10} {'T agree':>9} {'O agree':>9} {'decisions':>10} {'memory bits':>12}  scenarios"
    assert sweep_bits_table(report).splitlines() == [
        header,
        "  6 quantised    99.600%   99.900%    99.649%         5453  {'static': 1}",
        "smallest n with decision agreement >= 99.9 %: {'quantised': 7}",
    ]
    report["training_seeds"] = {"decision_agreement": {0: {6: 0.9965, 7: 1.0}}, "smallest_n_at_999_for_all": 7}
    assert sweep_bits_table(report).splitlines()[3:] == [
        "training seed 0: n=6: 99.650%, n=7: 100.000%",
        "smallest n at 99.9 % for every training seed: 7",
    ]
