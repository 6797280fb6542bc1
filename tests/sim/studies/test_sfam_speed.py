"""famnn bench-sfam (famnn.sim.studies.sfam_speed): the report's structure and its ratios, on small sets.

No figure is checked against a speed: speed belongs to the benchmark command, not to tests.
"""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from famnn.sim.cli import main
from famnn.sim.studies.sfam_speed import METHODS, OPERATIONS, bench_sfam, bench_sfam_table


@pytest.fixture(scope="module")
def report(trained):
    model, data = trained
    return bench_sfam(model, data, vectors=0, repeats=2, progress=False)


def test_every_method_is_timed_on_every_set_for_both_operations(report):
    assert report["methods"] == list(METHODS)  # artlib is installed with the bench extra (make venv)
    assert set(report["sets"]) == {"famnn1_paper", "famnn2_paper"}
    for e in report["sets"].values():
        for m in METHODS:
            for o in OPERATIONS:
                t = e["times"][m][o]
                assert 0 < t["min_s"] <= t["median_s"] <= t["max_s"]
                assert t["per_s"] == pytest.approx(e["samples"] / t["median_s"])


def test_the_ratios_are_those_of_the_medians_of_the_same_run(report):
    for e in report["sets"].values():
        t = e["times"]
        for kind in ("float", "int"):
            for o in OPERATIONS:
                c = t[f"{kind}_compiled"][o]["median_s"]
                assert e["vs_reference"][kind][o] == t[f"{kind}_reference"][o]["median_s"] / c
                assert e["vs_artlib"][kind][o] == t["artlib"][o]["median_s"] / c


def test_artlib_learns_famnns_float_sfam_on_the_paper_sets(report, model):
    assert report["sets"]["famnn1_paper"]["categories"]["float"] == model.famnn1.n_categories
    assert report["sets"]["famnn2_paper"]["categories"]["float"] == model.famnn2.n_categories
    for e in report["sets"].values():
        a = e["artlib_agrees_with_famnn"]
        assert a["weights_and_labels"] and a["predictions"]
        assert a["categories"][0] == a["categories"][1]


def test_the_table_names_every_set_and_method(report):
    table = bench_sfam_table(report)
    for name in (*report["sets"], *METHODS, "float/artlib"):
        assert name in table


def test_the_command_writes_json_table_and_plot(model_dir, tmp_path):
    out = tmp_path / "b"
    r = CliRunner().invoke(
        main, ["bench-sfam", "--model", str(model_dir), "--out", str(out), "--repeats", "1", "--vectors", "300"]
    )
    assert r.exit_code == 0, r.output
    rep = json.loads((out / "sfam_speed.json").read_text())
    assert set(rep["sets"]) == {"famnn1_paper", "famnn2_paper", "famnn1_vectors", "famnn2_vectors"}
    assert rep["sets"]["famnn1_vectors"]["samples"] == 300
    assert (out / "sfam_speed.png").stat().st_size > 0
    assert (out / "sfam_speed.txt").read_text().startswith("SFAM fit (one epoch) and predict")
    assert np.isfinite(rep["sets"]["famnn2_vectors"]["vs_artlib"]["float"]["fit"])


def test_a_bad_count_is_refused_by_the_command(model_dir, tmp_path):
    r = CliRunner().invoke(main, ["bench-sfam", "--model", str(model_dir), "--out", str(tmp_path), "--repeats", "0"])
    assert r.exit_code == 2
    assert "Invalid value for '--repeats': 0 is not in the range x>=1." in r.output
