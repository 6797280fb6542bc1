"""famnn fpga-claim: the comparison logic, the cycle counter, and one baseline built end to end."""

import numpy as np
import pytest
from click.testing import CliRunner

from famnn.hw.mlp import MLPClassifier
from famnn.hw.sfam import FAMNNClassifier
from famnn.hw.streams import payloads, stream_cycles
from famnn.model.core.fixedpoint import Quantiser
from famnn.model.mlp import IntMLP
from famnn.sim.cli import main
from famnn.sim.studies.claim import build_design, compare, recognition, train_baselines
from famnn.sim.studies.evaluate import labelled_vectors


@pytest.fixture(scope="module")
def baselines(trained):
    return train_baselines(trained[1])


def _design(network, parallel, **res):
    base = {"LUT": 0, "FF": 0, "DSP48E1": 0, "BRAM": 0, "LUT_fabric_only": 0, "FF_fabric_only": 0}
    return {
        "network": network,
        "parallel": parallel,
        "cycles_streamed": 1,
        "cycles_one_at_a_time": 2,
        "logic_levels": 3,
        **base,
        **res,
    }


def test_compare_names_the_smaller_design_per_resource():
    designs = [
        _design("famnn1", 1, LUT=100, FF=50, DSP48E1=4, BRAM=0, LUT_fabric_only=900, FF_fabric_only=60),
        _design("nn1", 1, LUT=80, FF=50, DSP48E1=10, BRAM=1, LUT_fabric_only=1800, FF_fabric_only=70),
    ]
    (c,) = compare(designs)
    assert c["pair"] == "FAMNN1 vs NN1" and c["parallel"] == 1
    assert c["resources"]["LUT"]["smaller"] == "nn1"
    assert c["resources"]["FF"]["smaller"] == "equal"
    assert c["resources"]["DSP48E1"] == {"famnn1": 4, "nn1": 10, "smaller": "famnn1", "ratio_baseline_to_famnn": 2.5}
    assert c["resources"]["BRAM"]["ratio_baseline_to_famnn"] is None  # FAMNN uses none: no ratio
    assert c["famnn_smaller_on"] == ["DSP48E1", "BRAM", "LUT_fabric_only", "FF_fabric_only"]
    assert c["baseline_smaller_on"] == ["LUT"]


def test_stream_cycles_measures_both_kinds(trained, baselines):
    model, _ = trained
    fixed = model.fixed["quantised"]
    X = np.random.default_rng(0).integers(0, fixed.spec.q_max + 1, size=(8, 5))
    sfam = stream_cycles(FAMNNClassifier(spec=fixed.spec, net=fixed.famnn2, n_classes=30, parallel=4), payloads(x=X))
    assert sfam["matches_design"] and sfam["cycles_streamed"] == 8
    mlp = stream_cycles(MLPClassifier(net=IntMLP(baselines["nn2"], fixed.spec), parallel=1), payloads(x=X))
    assert mlp["matches_design"] and mlp["cycles_streamed"] == 30


def test_recognition_is_measured_on_labelled_vectors(trained, baselines):
    model, data = trained
    fixed = model.fixed["quantised"]
    ints = {k: IntMLP(v, fixed.spec) for k, v in baselines.items()}
    vec = labelled_vectors(model, n=300, seed=0)
    assert len(vec["famnn1"][0]) == 300 and len(vec["famnn2"][0]) == 300
    assert set(np.unique(vec["famnn2"][1])) <= set(range(1, 31))
    rec = recognition(model, fixed, baselines, ints, data, vec)
    assert rec["famnn1"]["training_set"]["nn1_float"] == 1.0  # trained to the desired result
    assert rec["famnn2"]["training_set"]["famnn2_float"] == 1.0
    # FAMNN2 on its own training set, quantised: what the fixed model says, computed here
    q = Quantiser(fixed.spec)
    X, y = data["famnn2"]
    assert rec["famnn2"]["training_set"]["famnn2_fixed"] == (fixed.famnn2.predict(q(X)) == y).mean()


def test_nn1_builds_lints_synthesises_and_keeps_its_timing(trained, baselines, tmp_path):
    model, _ = trained
    spec = model.fixed["quantised"].spec
    net = IntMLP(baselines["nn1"], spec)
    X = np.random.default_rng(1).integers(0, spec.q_max + 1, size=(8, 5))
    d = build_design(
        {
            "name": "nn1_p1",
            "kind": "mlp",
            "network": "nn1",
            "net": net,
            "parallel": 1,
            "n_classes": 6,
            "out": str(tmp_path),
            "vectors": X,
        }
    )
    assert d["lint_clean"], d["lint_messages"]
    assert d["matches_design"]
    assert d["DSP48E1"] > 0 and d["BRAM"] >= 1  # multipliers in DSP48E1, the sigmoid ROM in block RAM
    assert d["fabric_only"]["DSP48E1"] == 0 and d["fabric_only"]["BRAM"] == 0
    assert d["LUT_fabric_only"] > d["LUT"]
    assert (tmp_path / "nn1_p1" / "synth_report_fabric_only.json").exists()


def test_command_errors(model_dir, tmp_path):
    cli = CliRunner()
    r = cli.invoke(main, ["fpga-claim", "--model", str(model_dir), "--out", str(tmp_path), "--parallel", "x"])
    assert r.exit_code == 2 and "positive integer" in r.output
    r = cli.invoke(main, ["fpga-claim", "--model", str(tmp_path / "none"), "--out", str(tmp_path)])
    assert r.exit_code == 1
