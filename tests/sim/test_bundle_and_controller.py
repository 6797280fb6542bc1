import hashlib
import json
import os

import numpy as np
import pytest

from famnn.model.bundle import ModelFileError, TrainedModel
from famnn.model.controller import FloatController
from famnn.model.core import situations as S
from famnn.model.core.io import atomic_write_text
from famnn.model.core.sensors import Observation
from famnn.model.fixed import FixedController
from famnn.model.noise import LFSRNoise, UniformNoise


def test_model_file_round_trip_is_exact(model, tmp_path):
    path = model.save(tmp_path)
    back = TrainedModel.load(tmp_path)
    np.testing.assert_array_equal(back.famnn1.weights_, model.famnn1.weights_)
    np.testing.assert_array_equal(back.famnn2.labels_, model.famnn2.labels_)
    np.testing.assert_array_equal(back.nn3.V, model.nn3.V)
    assert json.loads(path.read_text())["version"] == 2


def test_corrupted_truncated_and_foreign_files_are_refused(model, tmp_path):
    path = model.save(tmp_path)
    text = path.read_text()
    doc = json.loads(text)
    doc["payload"]["famnn1"]["weights"][0][0] = 0.123
    path.write_text(json.dumps(doc))
    with pytest.raises(ModelFileError, match="checksum mismatch: the file was modified or corrupted"):
        TrainedModel.load(path)
    path.write_text(text[: len(text) // 2])
    with pytest.raises(ModelFileError, match=r"not valid JSON \(truncated or corrupted\?\)"):
        TrainedModel.load(path)
    doc = json.loads(text)
    doc["version"] = 99
    path.write_text(json.dumps(doc))
    with pytest.raises(ModelFileError) as e:
        TrainedModel.load(path)
    assert str(e.value) == f"{path}: model format version 99 is not supported (this reads 1, 2)"
    with pytest.raises(ModelFileError, match="no model file here"):
        TrainedModel.load(tmp_path / "none")


def _obs(x_t, x_o):
    x_t, x_o = np.atleast_2d(x_t), np.atleast_2d(x_o)
    n = len(x_t)
    return Observation(
        x_t=x_t,
        x_o=x_o,
        rays=np.full((n, 5, 7), 2.0),
        target_bearing_deg=np.zeros(n),
        target_distance_m=np.ones(n),
        range_m=2.0,
    )


def test_float_controller_gating(model):
    c = FloatController(model, noise=UniformNoise(seed=3))
    ahead = S.temperature(90.0)
    d = c.decide(_obs([ahead, ahead], [[1.0] * 5, [0.1] * 5]))
    assert d.o_class.tolist() == [0, 31]
    assert d.stop.tolist() == [False, True] and d.action[1] == 0 and d.turn_deg[1] == 0
    assert d.t_class[0] == 2 and d.action[0] in (2, 3, 4)
    np.testing.assert_array_equal(d.activations[1], 0.0)


def test_float_controller_avoids_the_class_it_recognises(model):
    c = FloatController(model, noise=UniformNoise(seed=4))
    rng = np.random.default_rng(0)
    masks = rng.integers(1, 31, 2000)
    x_o = np.where(S.mask_to_blocked(masks), rng.uniform(0.05, 0.45, (2000, 5)), 1.0)
    d = c.decide(_obs(S.temperature(rng.uniform(0, 360, 2000)), x_o))
    blocked = S.mask_to_blocked(d.o_class)
    assert not blocked[np.arange(2000), d.action - 1].any()
    assert np.mean(d.o_class == masks) > 0.97


def test_noise_source_is_reproducible_and_in_range():
    a, b = UniformNoise(seed=7).draw(1000), UniformNoise(seed=7).draw(1000)
    np.testing.assert_array_equal(a, b)
    assert a.min() > 0.0 and a.max() <= 1.0


def test_version_1_files_are_still_read(model, tmp_path):
    payload = model.to_payload()
    del payload["fixed"]
    digest = hashlib.sha256(json.dumps(payload, sort_keys=True, separators=(",", ":")).encode()).hexdigest()
    (tmp_path / "model.json").write_text(
        json.dumps({"format": "famnn-model", "version": 1, "sha256": digest, "payload": payload})
    )
    back = TrainedModel.load(tmp_path)
    assert back.fixed == {} and back.famnn2.n_categories == model.famnn2.n_categories


def _rewrite(path, mutate):
    doc = json.loads(path.read_text())
    mutate(doc["payload"])
    doc["sha256"] = hashlib.sha256(
        json.dumps(doc["payload"], sort_keys=True, separators=(",", ":")).encode()
    ).hexdigest()
    path.write_text(json.dumps(doc))


@pytest.mark.parametrize(
    ("mutate", "msg"),
    [
        (lambda p: p["famnn1"].update(weights=[[0.5] * 9]), "bad model contents: SFAM weights must be (n, 2M)"),
        (lambda p: p["nn3"].update(U=[[1.0] * 6] * 4), "bad model contents: NN3 U must be 5x6 and V 5x30"),
        (lambda p: p.pop("famnn2"), "bad model contents: 'famnn2'"),
        (
            lambda p: p["fixed"]["quantised"]["famnn2"]["weights"][0].__setitem__(0, 2000),
            "bad model contents: IntSFAM weights must lie in [0, 1023] for n=10",
        ),
        (
            lambda p: p["fixed"]["quantised"]["spec"].update(n=40),
            "bad model contents: FixedSpec n must lie in [2, 16], not 40",
        ),
    ],
)
def test_wrong_shapes_and_values_in_a_model_file(model, tmp_path, mutate, msg):
    path = model.save(tmp_path)
    _rewrite(path, mutate)
    with pytest.raises(ModelFileError) as e:
        TrainedModel.load(path)
    assert str(e.value).startswith(f"{path}: ") and msg in str(e.value)


def test_an_interrupted_write_leaves_no_file(tmp_path, monkeypatch):
    target = tmp_path / "report.json"
    atomic_write_text(target, "old\n")

    def boom(src, dst):
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(KeyboardInterrupt):
        atomic_write_text(target, "new\n")
    assert target.read_text() == "old\n"  # the old file is intact, not half-written
    assert [p.name for p in tmp_path.iterdir()] == ["report.json"]  # and no temporary is left


def test_fixed_backend_counts_saturated_readings(model):
    c = FixedController(model.fixed["quantised"], noise=LFSRNoise(seed=1, bits=8))
    x_o = np.array([[np.nan, -0.2, 1.5, np.inf, 0.3]])
    d = c.decide(_obs(S.temperature(90.0), x_o))
    assert c.quantiser.saturated == 4
    assert d.raw["xo_q"].tolist() == [[0, 0, 1023, 1023, 307]]
    with pytest.raises(ValueError, match="SFAM input must be finite"):
        FloatController(model, noise=UniformNoise(seed=1)).decide(_obs(S.temperature(90.0), x_o))
