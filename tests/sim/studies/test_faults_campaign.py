import json

from click.testing import CliRunner

from famnn.model.faults import BitFlips, CategoryLost, Dropout, Fault, SensorStuck
from famnn.sim.cli import main
from famnn.sim.studies.faults import campaign, default_faults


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
