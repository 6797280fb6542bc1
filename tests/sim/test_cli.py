import json

from click.testing import CliRunner

from famnn.sim.cli import main


def test_train_run_and_bench(tmp_path):
    runner = CliRunner()
    m = tmp_path / "model"
    r = runner.invoke(main, ["train", "--out", str(m), "--n-test", "300", "--seed", "1"])
    assert r.exit_code == 0, r.output
    rep = json.loads((m / "train_report.json").read_text())
    for k in ("famnn1", "famnn2"):
        assert set(rep[k]) >= {"categories", "epochs", "weights", "train_accuracy", "test_accuracy"}
        assert rep[k]["weights"] == 10 * rep[k]["categories"] and rep[k]["test_size"] == 300
    assert (m / "association.png").stat().st_size > 0 and (m / "boxes_famnn2.png").exists()

    out = tmp_path / "run"
    r = runner.invoke(main, ["run", "vehicles", "--model", str(m), "--out", str(out), "--seed", "3"])
    assert r.exit_code == 0, r.output
    summary = json.loads((out / "summary.json").read_text())
    assert len(summary["vehicles"]) == 4
    lines = (out / "trace.csv").read_text().splitlines()
    assert lines[0].startswith("step,vehicle,x,y,heading_deg,xt1")
    assert len(lines) - 1 == sum(v["steps"] for v in summary["vehicles"])
    assert (out / "trajectory.png").exists()

    b = tmp_path / "bench"
    r = runner.invoke(main, ["bench-worlds", "--model", str(m), "--out", str(b), "--n", "3"])
    assert r.exit_code == 0, r.output
    rep = json.loads((b / "bench_worlds.json").read_text())
    assert sum(rep["famnn"]["counts"].values()) == 3 and sum(rep["potential_field"]["counts"].values()) == 3


def test_mistakes_print_usage_or_an_error_not_a_traceback(tmp_path, model):
    runner = CliRunner()
    r = runner.invoke(main, ["run"])
    assert r.exit_code == 2 and "Usage:" in r.output and "Traceback" not in r.output
    model.save(tmp_path / "m")
    r = runner.invoke(main, ["run", "nowhere", "--model", str(tmp_path / "m"), "--out", str(tmp_path / "o")])
    assert r.exit_code == 1 and "Error: unknown scenario 'nowhere'" in r.output
    r = runner.invoke(main, ["run", "static", "--model", str(tmp_path), "--out", str(tmp_path / "o")])
    assert r.exit_code == 1 and "no model file here" in r.output
    r = runner.invoke(main, ["train", "--out", str(tmp_path), "--n-test", "5"])
    assert r.exit_code == 2 and "Invalid value for '--n-test'" in r.output


def test_world_overrides_are_checked(tmp_path):
    runner = CliRunner()
    r = runner.invoke(main, ["train", "--out", str(tmp_path), "--world", "warp=9"])
    assert r.exit_code == 2 and "'warp=9': expected KEY=VALUE with KEY one of step_m" in r.output
    r = runner.invoke(main, ["train", "--out", str(tmp_path), "--world", "detected_reading_max=2"])
    assert r.exit_code == 2 and "world detected_reading_max must lie in (0, 1], not 2.0" in r.output
    r = runner.invoke(main, ["train", "--out", str(tmp_path), "--world", "max_steps=x"])
    assert r.exit_code == 2 and "'max_steps=x': 'x' is not a valid int" in r.output


def test_study_and_hardware_commands(model, tmp_path):
    m = tmp_path / "m"
    model.save(m)
    runner = CliRunner()
    r = runner.invoke(
        main,
        [
            "sweep-bits",
            "--model",
            str(m),
            "--out",
            str(tmp_path / "sw"),
            "--min-bits",
            "6",
            "--max-bits",
            "7",
            "--vectors",
            "1000",
            "--scenario-seeds",
            "1",
        ],
    )
    assert r.exit_code == 0, r.output
    rep = json.loads((tmp_path / "sw" / "sweep_bits.json").read_text())
    assert [(row["n"], row["source"]) for row in rep["rows"]] == [
        (6, "quantised"),
        (6, "trained"),
        (7, "quantised"),
        (7, "trained"),
    ]
    assert (tmp_path / "sw" / "sweep_bits.png").exists() and "smallest n" in r.output
    r = runner.invoke(
        main, ["sweep-bits", "--model", str(m), "--out", str(tmp_path / "x"), "--min-bits", "9", "--max-bits", "8"]
    )
    assert r.exit_code == 2 and "--min-bits 9 is above --max-bits 8" in r.output

    r = runner.invoke(
        main,
        [
            "scenario-study",
            "--model",
            str(m),
            "--out",
            str(tmp_path / "ss"),
            "--seeds",
            "1",
            "--backend",
            "fixed",
            "static",
        ],
    )
    assert r.exit_code == 0, r.output
    ss = json.loads((tmp_path / "ss" / "scenario_study.json").read_text())
    assert ss["backend"] == "fixed" and set(ss["scenarios"]) == {"static"}

    r = runner.invoke(main, ["train-study", "--seeds", "1", "--n-test", "100", "--out", str(tmp_path / "ts")])
    assert r.exit_code == 0, r.output
    assert json.loads((tmp_path / "ts" / "train_study.json").read_text())["rows"][0]["seed"] == 0
    assert (tmp_path / "ts" / "train_study.md").read_text().startswith("| seed |")

    r = runner.invoke(main, ["verilog", "--model", str(m), "--out", str(tmp_path / "v"), "--parallel", "31"])
    assert r.exit_code == 0, r.output
    assert "Verilator lint clean" in r.output and (tmp_path / "v" / "famnn_nav.v").exists()
    r = runner.invoke(main, ["verilog", "--model", str(m), "--out", str(tmp_path / "v"), "--parallel", "0"])
    assert r.exit_code == 2 and "'0': give a positive integer or 'all'" in r.output
    r = runner.invoke(main, ["synth", str(tmp_path / "nothing")])
    assert r.exit_code == 1 and "no Verilog here" in r.output
