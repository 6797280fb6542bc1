import json

import pytest
from click.testing import CliRunner

from famnn.model.faults import BitFlips, CategoryLost, Dropout, Fault, SensorStuck
from famnn.sim.cli import main
from famnn.sim.studies.faults import KINDS, campaign, default_faults, faults_table


def test_campaign_measures_against_the_fault_free_run(model):
    faults = [
        Fault(),
        SensorStuck(name="US3 stuck at free", sensor=2, value=1.0),
        Dropout(name="all lost", p=1.0),
        CategoryLost(name="lost", network=1, category=0),
        BitFlips(name="flips", k=4, seed=1),
    ]
    r = campaign(model, faults=faults, n_vectors=2000, n_worlds=3, scenario_seeds=1, progress=False)
    rows = {row["name"]: row for row in r["faults"]}
    base = rows["none"]
    assert base["recognition"]["decision_agreement"] == 1.0 and base["delta"]["reached"] == 0.0
    # Every reading lost: every cone reads free, so FAMNN2's class is "no obstacle" wherever one was seen.
    assert rows["all lost"]["recognition"]["o_accuracy"] < base["recognition"]["o_accuracy"] - 0.2
    assert rows["US3 stuck at free"]["recognition"]["o_accuracy"] < base["recognition"]["o_accuracy"]
    assert set(r["summary"]) == {"Fault", "SensorStuck", "Dropout", "CategoryLost", "BitFlips"}
    for row in r["faults"]:
        assert abs(sum(row["navigation"]["random_worlds"].values()) - 1.0) < 1e-9


def test_default_faults_cover_every_kind(model):
    f = default_faults(model.fixed["quantised"], detected_reading_max=0.5, flip_draws=2)
    kinds = {type(x).__name__ for x in f}
    assert kinds == {"Fault", "SensorStuck", "Dropout", "ReadingNoise", "CategoryLost", "BitFlips"}
    assert len([x for x in f if isinstance(x, CategoryLost)]) == 6 + 31
    assert len({x.name for x in f}) == len(f)


def test_faults_command(model, tmp_path):
    model.save(tmp_path / "m")
    r = CliRunner().invoke(
        main,
        [
            "faults",
            "--model",
            str(tmp_path / "m"),
            "--out",
            str(tmp_path / "f"),
            "--worlds",
            "2",
            "--scenario-seeds",
            "0",
            "--vectors",
            "300",
            "--kind",
            "SensorStuck",
        ],
    )
    assert r.exit_code == 0, r.output
    rep = json.loads((tmp_path / "f" / "faults_report.json").read_text())
    assert [x["kind"] for x in rep["faults"]] == ["Fault"] + ["SensorStuck"] * 10
    assert (tmp_path / "f" / "faults.png").stat().st_size > 0


def test_default_faults_keep_the_kinds_asked_for(model):
    fixed = model.fixed["quantised"]
    f = default_faults(fixed, detected_reading_max=0.5, kinds=["Dropout", "BitFlips"])
    assert [type(x).__name__ for x in f] == ["Fault"] + ["Dropout"] * 2 + ["BitFlips"] * 9
    assert [k.__name__ for k in KINDS] == ["SensorStuck", "Dropout", "ReadingNoise", "CategoryLost", "BitFlips"]
    assert default_faults(fixed, detected_reading_max=0.5, kinds=[]) == [Fault()]
    with pytest.raises(ValueError) as e:
        default_faults(fixed, detected_reading_max=0.5, kinds=["Dropout", "Fire", "Flood"])
    assert str(e.value) == (
        "fault kinds must be among SensorStuck, Dropout, ReadingNoise, CategoryLost, BitFlips, not 'Fire', 'Flood'"
    )


def test_the_command_offers_every_kind():
    (kind,) = [p for p in main.commands["faults"].params if p.name == "kinds"]
    assert list(kind.type.choices) == [k.__name__ for k in KINDS]


def test_faults_table_gives_the_worst_case_per_kind():
    summary = {
        "Fault": {
            "count": 1,
            "reached_min": 1.0,
            "reached_median": 1.0,
            "collision_max": 0.0,
            "o_accuracy_min": 0.99667,
        },
        "BitFlips": {
            "count": 9,
            "reached_min": 0.85,
            "reached_median": 0.95,
            "collision_max": 0.05,
            "o_accuracy_min": 0.5,
        },
    }
    assert faults_table({"summary": summary}).splitlines() == [
        "kind           faults  reached min   median  collision max  O acc min",
        "Fault               1       100.0%   100.0%           0.0%     99.67%",
        "BitFlips            9        85.0%    95.0%           5.0%     50.00%",
    ]
