"""famnn bench-nav: its report's structure and its parameter checks (figures are measured, never asserted)."""

import json

import pytest
from click.testing import CliRunner

from famnn.sim.cli import main
from famnn.sim.studies.navbench import bench_nav, bench_nav_table


def test_bench_nav_writes_a_report_with_both_paths(model_dir, tmp_path):
    args = ["--worlds", "6", "--steps", "3", "--generate", "1", "--repeats", "2", "--benchmark", "4", "--workers", "1"]
    r = CliRunner().invoke(main, ["bench-nav", "--model", str(model_dir), "--out", str(tmp_path / "b"), *args])
    assert r.exit_code == 0, r.output
    rep = json.loads((tmp_path / "b" / "bench_nav.json").read_text())
    assert rep["repeats"] == 2 and rep["identical"] is True
    for figure in ("batched", "to_the_end"):
        assert set(rep[figure]) == {"reference", "compiled_in_parts", "compiled", "compiled_2_threads"}
        for name, x in rep[figure].items():
            assert x["repeats"] == 2 and x["min_per_s"] <= x["per_s"] <= x["max_per_s"]
            assert ("ratio_to_reference" in x) == (name != "reference")
            assert x["per_cpu_s"] > 0
    assert rep["batched"]["compiled"]["worlds"] == 6 and rep["batched"]["compiled"]["steps"] == 3
    assert 0 < rep["batched"]["compiled"]["units"] <= 6 * 3
    assert rep["to_the_end"]["compiled"]["units"] == rep["to_the_end"]["reference"]["units"]
    assert sum(rep["outcomes"].values()) == 6
    assert set(rep["generate"]) == {"reference", "compiled"}
    assert rep["random_world_benchmark"]["worlds"] == 4
    text = (tmp_path / "b" / "bench_nav.txt").read_text()
    assert "compiled_2_threads" in text and "random-world benchmark, 4 worlds" in text


def test_bench_nav_without_threads_or_benchmark(model, tmp_path):
    rep = bench_nav(model, worlds=3, steps=2, generate=1, repeats=1, threads=1, benchmark=0, progress=False)
    assert set(rep["batched"]) == {"reference", "compiled_in_parts", "compiled"}
    assert "random_world_benchmark" not in rep
    assert "random-world benchmark" not in bench_nav_table(rep)


@pytest.mark.parametrize(
    "kw, error, message",
    [
        ({"worlds": 0}, ValueError, "bench_nav worlds must be a positive integer, not 0"),
        ({"steps": 1.5}, TypeError, "bench_nav steps must be a positive integer, not 1.5"),
        ({"repeats": True}, TypeError, "bench_nav repeats must be a positive integer, not True"),
        ({"threads": 0}, ValueError, "bench_nav threads must be a positive integer, not 0"),
        ({"generate": -2}, ValueError, "bench_nav generate must be a positive integer, not -2"),
        ({"benchmark": -1}, ValueError, "bench_nav benchmark must be a non-negative integer, not -1"),
    ],
)
def test_bench_nav_checks_its_parameters(model, kw, error, message):
    with pytest.raises(error) as e:
        bench_nav(model, progress=False, **kw)
    assert str(e.value) == message
