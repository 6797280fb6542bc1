import json
from pathlib import Path

import click
import pytest
from click.testing import CliRunner

from famnn.hw import cosim
from famnn.model.bundle import TrainedModel
from famnn.sim.cli import Command, CommaSeparated, HdlOptions, OptionError, Parallel, Width, main, user_errors
from famnn.sim.scenario import ScenarioError
from famnn.sim.studies import evaluate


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
    assert r.exit_code == 2 and r.output.endswith("\nError: --parallel must be a positive integer or 'all', not '0'\n")
    r = runner.invoke(main, ["synth", str(tmp_path / "nothing")])
    assert r.exit_code == 1 and "no Verilog here" in r.output


NOISE_REFUSED = "the fixed backend draws its noise from the LFSR: use noise='lfsr'"
VCD_REFUSED = "--vcd and --fst record the simulated hardware: use them with --backend hdl"


# -- the option types --------------------------------------------------------------------------


@pytest.mark.parametrize("text,value", [("1", 1), ("31", 31), ("all", "all"), (" 4", 4), (4, 4)])
def test_parallel_reads_a_positive_integer_or_all(text, value):
    assert Parallel().convert(text, None, None) == value


@pytest.mark.parametrize("text", ["0", "-1", "x", "", "1.5", "ALL", "1,2"])
def test_parallel_refuses_anything_else(text):
    with pytest.raises(OptionError) as e:
        Parallel().convert(text, None, None)
    assert e.value.format_message() == f"the value must be a positive integer or 'all', not {text!r}"


@pytest.mark.parametrize("text,value", [("2", 2), ("16", 16), (10, 10)])
def test_width_reads_an_integer_in_2_16(text, value):
    assert Width().convert(text, None, None) == value


@pytest.mark.parametrize("text", ["1", "17", "x", "", "8.0"])
def test_width_refuses_anything_else(text):
    with pytest.raises(OptionError, match=r"^the value must be an integer in \[2, 16\], not "):
        Width().convert(text, None, None)


@pytest.mark.parametrize(
    "item,text,value",
    [
        (Parallel(), "1,2,4,8,16,all", (1, 2, 4, 8, 16, "all")),
        (Parallel(), "all", ("all",)),
        (Parallel(), (1, "all"), (1, "all")),
        (Width(), "8, 10,,12", (8, 10, 12)),
    ],
)
def test_comma_separated_reads_a_tuple(item, text, value):
    assert CommaSeparated(item).convert(text, None, None) == value


@pytest.mark.parametrize(
    "item,text,message",
    [
        (Parallel(), "1,0", "the value must be comma-separated positive integers or 'all', not '1,0'"),
        (Parallel(), ",", "the value must be comma-separated positive integers or 'all', not ','"),
        (Width(), "8,x", "the value must be comma-separated integers in [2, 16], not '8,x'"),
    ],
)
def test_comma_separated_refuses_a_bad_item_or_none(item, text, message):
    with pytest.raises(OptionError) as e:
        CommaSeparated(item).convert(text, None, None)
    assert e.value.format_message() == message


@pytest.mark.parametrize(
    "args,message",
    [
        (["verilog", "--parallel", "x"], "--parallel must be a positive integer or 'all', not 'x'"),
        (["verilog", "--bits", "17"], "--bits must be an integer in [2, 16], not '17'"),
        (["run", "static", "--parallel", "0"], "--parallel must be a positive integer or 'all', not '0'"),
        (["compare", "static", "--bits", "1"], "--bits must be an integer in [2, 16], not '1'"),
        (["sweep-hw", "--bits", "8,x"], "--bits must be comma-separated integers in [2, 16], not '8,x'"),
        (["sweep-hw", "--parallel", "1,0"], "--parallel must be comma-separated positive integers or 'all', not '1,0'"),
        (["fpga-claim", "--parallel", "x"], "--parallel must be comma-separated positive integers or 'all', not 'x'"),
        (["sweep-bits", "--min-bits", "1"], "--min-bits must be an integer in [2, 16], not '1'"),
        (["run", "static", "--backend", "fixed", "--noise", "uniform"], NOISE_REFUSED),
        (["scenario-study", "--backend", "fixed", "--noise", "uniform"], NOISE_REFUSED),
        (["run", "static", "--vcd", "w.vcd"], VCD_REFUSED),
        (["compare", "static", "--fst", "w.fst"], VCD_REFUSED),
        (["run", "static", "--learn-on", "errors"], "--learn-on says how --learn learns: use it with --learn"),
        (
            ["run", "static", "--learn", "--capacity", "16,64"],
            "the float backend learns without a capacity: a capacity is for the fixed and hdl backends",
        ),
        (
            ["learn-study", "--backend", "float", "--capacity", "16,64"],
            "the float backend learns without a capacity: a capacity is for the fixed and hdl backends",
        ),
        (["learn-study", "--start", "all"], "learn_study starts must be some of half, paper, not ('all',)"),
        (
            ["learn-study", "--capacity", "2,64"],
            "FixedLearner capacity of famnn1 is 2, below the 4 categories the model holds",
        ),
        (
            ["verilog", "--capacity", "2,64"],
            "FamnnNav capacity of famnn1 must be at least its 6 trained categories, not 2",
        ),
        (
            ["verilog", "--learn-mode"],
            "FamnnNav learn needs at least two blocks per classifier (parallel below the capacity 16, 64), "
            "not parallel='all'",
        ),
    ],
)
def test_a_bad_option_prints_the_usage_and_one_line(model_dir, tmp_path, args, message):
    cmd, *rest = args
    r = CliRunner().invoke(main, [cmd, "--model", str(model_dir), "--out", str(tmp_path / "o"), *rest])
    assert r.exit_code == 2, r.output
    assert r.output.startswith(f"Usage: main {cmd} ") and r.output.endswith(f"\nError: {message}\n")
    assert not (tmp_path / "o").exists()  # refused before any work


def test_a_bad_file_prints_one_line(model_dir, tmp_path):
    runner = CliRunner()
    r = runner.invoke(main, ["bench-worlds", "--model", str(tmp_path), "--out", str(tmp_path / "o")])
    assert r.exit_code == 1
    assert (
        r.output == f"Error: {tmp_path / 'model.json'}: no model file here (train one with 'famnn train --out DIR')\n"
    )
    bad = tmp_path / "bad.toml"
    bad.write_text("name = 3\n")
    args = ["--model", str(model_dir), "--out", str(tmp_path / "o")]
    for cmd in (["run", str(bad)], ["compare", str(bad)], ["scenario-study", "static", str(bad)]):
        r = runner.invoke(main, [*cmd, *args])
        assert r.exit_code == 1 and r.output == f"Error: {bad}: name must be a string, not 3\n", r.output
    assert not (tmp_path / "o").exists()  # scenario-study loads every scenario before the first run


@pytest.mark.parametrize("error", [ValueError("a bug"), RuntimeError("a bug"), KeyError("a bug")])
def test_a_bug_keeps_its_traceback(model_dir, tmp_path, monkeypatch, error):
    def broken(*args, **kwargs):
        raise error

    monkeypatch.setattr(evaluate, "bench_worlds", broken)
    r = CliRunner().invoke(main, ["bench-worlds", "--model", str(model_dir), "--out", str(tmp_path)])
    assert r.exception is error and r.exit_code == 1 and "Error:" not in r.output


def test_user_errors_names_the_generic_errors_of_a_block():
    with pytest.raises(click.UsageError, match="^refused$"):
        with user_errors(usage=ValueError):
            raise ValueError("refused")
    with pytest.raises(click.ClickException, match="^no tool$") as e:
        with user_errors(failure=RuntimeError):
            raise RuntimeError("no tool")
    assert not isinstance(e.value, click.UsageError)
    with pytest.raises(click.ClickException, match="^f.toml: bad$") as e:  # a file error even where usage is named
        with user_errors(usage=ValueError):
            raise ScenarioError("f.toml: bad")
    assert not isinstance(e.value, click.UsageError)
    with pytest.raises(TypeError, match="^a bug$"):
        with user_errors(usage=ValueError, failure=RuntimeError):
            raise TypeError("a bug")


# -- every command shares one definition of each option ----------------------------------------


def _params(name):
    return {
        cmd: p for cmd, c in main.commands.items() for p in c.params if isinstance(p, click.Option) and name in p.opts
    }


def test_every_command_maps_the_errors():
    assert all(type(c) is Command for c in main.commands.values())


@pytest.mark.parametrize(
    "name,commands",
    [
        ("--model", 14),
        ("--out", 17),
        ("--source", 6),
        ("--noise", 2),
        ("--n-test", 3),
        ("--world", 2),
        ("--workers", 11),
        ("--scheduler", 11),
        ("--hdl-sim", 4),
        ("--capacity", 4),
    ],
)
def test_a_shared_option_is_the_same_everywhere(name, commands):
    # famnn formal's --model is optional (it adds famnn_nav's contracts): a different option by design
    found = {cmd: p for cmd, p in _params(name).items() if (cmd, name) != ("formal", "--model")}
    assert len(found) == commands
    shape = {
        (p.name, p.default, p.help, p.required, p.multiple, p.type.__class__, repr(p.type)) for p in found.values()
    }
    assert len(shape) == 1, shape


def test_bits_and_parallel_are_checked_alike_everywhere():
    bits = _params("--bits")
    assert sorted(bits) == ["compare", "fpga-claim", "learn-study", "run", "sweep-hw", "verilog"]
    assert {p.help for cmd, p in bits.items() if cmd != "sweep-hw"} == {bits["run"].help}
    parallel = _params("--parallel")
    assert sorted(parallel) == ["bench-worlds", "compare", "fpga-claim", "run", "sweep-hw", "train", "verilog"]
    for cmd, p in [*bits.items(), *parallel.items()]:
        item = p.type.item if isinstance(p.type, CommaSeparated) else p.type
        assert type(item) is (Width if p.name == "bits" else Parallel), cmd
    lists = [(p.name, cmd) for cmd, p in [*bits.items(), *parallel.items()] if isinstance(p.type, CommaSeparated)]
    assert sorted(lists) == [("bits", "sweep-hw"), ("parallel", "fpga-claim"), ("parallel", "sweep-hw")]


def test_the_hdl_options_reach_a_command_as_one(model_dir, tmp_path, monkeypatch):
    got = {}

    def session(self, backend, model, *, bits, source, capacity=None):
        got.update(hdl=self, backend=backend, bits=bits, source=source, capacity=capacity)
        raise click.ClickException("stop here")

    monkeypatch.setattr(HdlOptions, "session", session)
    args = ["--model", str(model_dir), "--out", str(tmp_path), "--backend", "hdl", "--bits", "8", "--parallel", "all"]
    r = CliRunner().invoke(main, ["run", "static", *args, "--hdl-sim", "verilator", "--vcd", str(tmp_path / "w.vcd")])
    assert r.exit_code == 1 and r.output == "Error: stop here\n"
    assert got == {
        "hdl": HdlOptions("verilator", "all", tmp_path / "w.vcd", None, Path("build/hil")),
        "backend": "hdl",
        "bits": 8,
        "source": "quantised",
        "capacity": None,
    }
    assert got["hdl"].waveform == tmp_path / "w.vcd"
    # a learning run's --capacity is famnn_nav's too: its Verilog is built at the learner's capacity
    r = CliRunner().invoke(main, ["run", "static", *args, "--hdl-sim", "icarus", "--learn", "--capacity", "12,40"])
    assert r.exit_code == 1 and r.output == "Error: stop here\n"
    assert got["capacity"] == (12, 40)


def test_learn_study_writes_its_report_table_and_figure(model_dir, tmp_path):
    out = tmp_path / "ls"
    args = ["learn-study", "--model", str(model_dir), "--out", str(out), "--worlds", "2", "--every", "1"]
    r = CliRunner().invoke(main, [*args, "--n-test", "100", "--start", "half", "--workers", "1"])
    assert r.exit_code == 0, r.output
    report = json.loads((out / "learn_study.json").read_text())
    assert report["worlds"] == 2 and list(report["starts"]) == ["half"] and report["learn_on"] == "all"
    table = (out / "learn_study.txt").read_text()
    assert table.startswith("learn-study: 2 worlds, fixed backend, learn on all") and table in r.output + "\n"
    assert (out / "learn_study.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"report: {out / 'learn_study.json'}\n" in r.output


def test_run_learn_writes_the_learned_model_and_the_learning_columns(model_dir, tmp_path):
    out = tmp_path / "learn"
    args = ["run", "static", "--model", str(model_dir), "--out", str(out), "--backend", "fixed"]
    r = CliRunner().invoke(main, [*args, "--learn", "--learn-on", "errors", "--capacity", "16,64"])
    assert r.exit_code == 0, r.output
    head = (out / "trace.csv").read_text().splitlines()[0].split(",")
    assert head[-8:] == [f"{k}_{c}" for c in ("t", "o") for k in ("label", "learn", "category", "categories")]
    section = json.loads((out / "summary.json").read_text())["learning"]
    assert section["learn_on"] == "errors" and section["capacity"] == {"famnn1": 16, "famnn2": 64}
    learned = TrainedModel.load(out)
    assert learned.meta["learning"][-1]["learn_on"] == "errors"


# -- famnn train --backend hdl: the integer model learnt by the simulated hardware learner --------------

TRAIN = ["train", "--no-figures", "--n-test", "100"]
COCOTB_BUILD = Path(__file__).resolve().parents[2] / "build" / "cocotb"  # shared with tests/hw/test_cocotb.py


@pytest.mark.parametrize(
    "sim,parallel",
    [
        pytest.param("amaranth", "1", id="amaranth-P1"),
        pytest.param("amaranth", "5", id="amaranth-P5"),
        pytest.param("verilator", "1", id="verilator-P1"),
        pytest.param("icarus", "1", id="icarus-P1"),
    ],
)
def test_train_on_the_hardware_learner_writes_the_model_famnn_train_writes(model, tmp_path, sim, parallel):
    """The trained integer model that the simulated learner learns (and the host port reads back) is
    ``famnn train``'s, key for key; the float part is the same float training; meta records the hardware."""
    if sim != "amaranth" and cosim.unavailable(sim):
        pytest.skip(f"{sim}: {cosim.unavailable(sim)}")
    out = tmp_path / "m"
    args = [*TRAIN, "--out", str(out), "--backend", "hdl", "--hdl-sim", sim, "--parallel", parallel]
    r = CliRunner().invoke(main, [*args, "--hdl-build", str(COCOTB_BUILD)])
    assert r.exit_code == 0, r.output
    got = json.loads((out / "model.json").read_text())["payload"]
    want = json.loads(json.dumps(model.to_payload()))
    assert got["fixed"]["trained"] == want["fixed"]["trained"]
    assert {k: v for k, v in got.items() if k != "meta"} == {k: v for k, v in want.items() if k != "meta"}
    hw = got["meta"].pop("hdl_training")
    assert got["meta"] == want["meta"]
    P = int(parallel)
    assert hw == {"simulator": sim, "parallel": P, "capacity": {"famnn1": 16, "famnn2": 64}}
    rep = json.loads((out / "train_report.json").read_text())["hdl_training"]
    assert rep["equal_to_fixed"] is True
    c1, c2 = rep["classifiers"]["famnn1"], rep["classifiers"]["famnn2"]
    assert (c1["samples"], c1["categories"], c2["samples"], c2["categories"]) == (24, 6, 150, 31)
    assert c1["outcomes"]["refused"] == c2["outcomes"]["refused"] == 0
    if P == 1:  # the cycles of docs/learning-hw.md (python -m famnn.hw.learner)
        assert (c1["cycles_total"], c2["cycles_total"]) == (247, 5132)
    line = next(ln for ln in r.output.splitlines() if ln.startswith("hdl training on"))
    assert line.startswith(f"hdl training on {sim} (P={P}): famnn1 24 samples -> 6 categories in ")
    assert line.endswith("equal to IntSFAM's: yes")


@pytest.mark.parametrize(
    "flag,value", [("--hdl-sim", "verilator"), ("--parallel", "4"), ("--capacity", "16,64"), ("--hdl-build", "b")]
)
def test_train_refuses_hardware_options_without_the_hdl_backend(tmp_path, flag, value):
    r = CliRunner().invoke(main, [*TRAIN, "--out", str(tmp_path / "o"), flag, value])
    assert r.exit_code == 2, r.output
    assert r.output.endswith(f"\nError: {flag} says how --backend hdl trains: use it with --backend hdl\n")
    assert not (tmp_path / "o").exists()


def test_train_on_hardware_refuses_a_memory_too_small(tmp_path):
    """FAMNN1's 24 samples need 6 categories: a learner of 4 refuses 5 of them, and nothing is written."""
    r = CliRunner().invoke(main, [*TRAIN, "--out", str(tmp_path / "o"), "--backend", "hdl", "--capacity", "4,64"])
    assert r.exit_code == 1, r.output
    assert r.output.endswith(
        "Error: the hardware learner of famnn1 (capacity 4) refused 5 of its 24 training samples: its memory is "
        "full, so its model would not be SFAM's; give a larger --capacity\n"
    )
    assert not (tmp_path / "o").exists()


def test_train_on_hardware_refuses_a_bad_parallel(tmp_path):
    r = CliRunner().invoke(main, [*TRAIN, "--out", str(tmp_path / "o"), "--backend", "hdl", "--parallel", "0"])
    assert r.exit_code == 2 and r.output.endswith("Error: --parallel must be a positive integer or 'all', not '0'\n")


def test_train_refuses_the_native_simulator(tmp_path):
    r = CliRunner().invoke(main, [*TRAIN, "--out", str(tmp_path / "m"), "--backend", "hdl", "--hdl-sim", "native"])
    assert r.exit_code == 2
    assert "--hdl-sim native runs famnn_nav only; train on the learner with amaranth, verilator or icarus" in r.output
    assert not (tmp_path / "m").exists()


def test_parity_is_a_flag_of_verilog_and_seu_map_only():
    parity = _params("--parity")
    assert sorted(parity) == ["seu-map", "verilog"]
    for p in parity.values():
        assert p.is_flag and p.default is False and p.secondary_opts == ["--no-parity"]
    assert len(main.commands["seu-map"].params) == 9 and len(main.commands["verilog"].params) == 12


def test_timing_is_a_flag_of_sweep_hw_only():
    timing = _params("--timing")
    assert sorted(timing) == ["sweep-hw"]
    (p,) = timing.values()
    assert p.is_flag and p.default is False and p.secondary_opts == ["--no-timing"]
    assert len(main.commands["sweep-hw"].params) == 8


def test_cli_verilog_learn_mode_builds_both_tops_with_learning(model_dir, tmp_path):
    """--learn-mode reaches famnn_axi too: its description says learn, as FEATURES will."""
    out = tmp_path / "v"
    args = ["verilog", "--model", str(model_dir), "--out", str(out), "--parallel", "8", "--learn-mode", "--no-lint"]
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 0, r.output
    assert json.loads((out / "famnn_nav.json").read_text())["learn"] is True
    assert json.loads((out / "famnn_axi.json").read_text())["learn"] is True


def test_cli_verilog_parity_builds_both_tops_with_parity(model_dir, tmp_path):
    """--parity reaches famnn_axi too: its description says parity, as FEATURES.parity will."""
    out = tmp_path / "v"
    args = ["verilog", "--model", str(model_dir), "--out", str(out), "--parallel", "8", "--parity", "--no-lint"]
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 0, r.output
    assert "parity" in json.loads((out / "famnn_nav.json").read_text())
    assert json.loads((out / "famnn_axi.json").read_text())["parity"] is True
    assert json.loads((out / "famnn_axi.json").read_text())["memory_word_bits"] == 115  # n = 10, with parity


def test_target_is_an_option_of_verilog_only():
    target = _params("--target")
    assert sorted(target) == ["verilog"]
    (p,) = target.values()
    assert p.default == "generic" and list(p.type.choices) == ["generic", "ecp5"]


def test_nn3_products_is_an_option_of_verilog_only():
    from famnn.hw.dsp import STYLES

    products = _params("--nn3-products")
    assert sorted(products) == ["verilog"]
    (p,) = products.values()
    assert p.default == "dsp" and tuple(p.type.choices) == STYLES


def test_verilog_writes_nn3_products_in_the_fabric(model_dir, tmp_path):
    out = tmp_path / "v"
    args = ["verilog", "--model", str(model_dir), "--out", str(out), "--parallel", "2", "--target", "ecp5"]
    r = CliRunner().invoke(main, [*args, "--nn3-products", "fabric", "--no-lint"])
    assert r.exit_code == 0, r.output
    assert json.loads((out / "famnn_nav.json").read_text())["nn3_products"] == "fabric"
    text = (out / "famnn_nav.v").read_text()
    muls = [m.split("endmodule", 1)[0] for m in text.split("module \\famnn_nav.nn3.mul")[1:]]
    assert len(muls) == 5 and not any("MULT18X18D" in m for m in muls)
    assert "MULT18X18D" in text  # the classifiers' are still there


def test_the_seed_timeout_help_names_the_librarys_default():
    from famnn.hw.timing import SEED_TIMEOUT_S

    (p,) = _params("--seed-timeout").values()
    assert p.default is None and f"default {SEED_TIMEOUT_S:.0f}: famnn.hw.timing.SEED_TIMEOUT_S" in p.help
