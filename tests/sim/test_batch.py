"""Batched worlds follow exactly the trajectories of the same worlds run one by one."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from famnn.model.noise import LFSRNoise
from famnn.sim import scenario as SC
from famnn.sim.batch import BatchWorld, LFSRBank, famnn_batch
from famnn.sim.cli import main
from famnn.sim.randomworld import random_world
from famnn.sim.run import make_controllers, run_world


def test_lfsr_bank_equals_one_lfsr_per_world():
    seeds = [1, 0xACE1, 0xFFFF, 12345]
    bank = LFSRBank(seeds, bits=8)
    one = [LFSRNoise(seed=s, bits=8) for s in seeds]
    for step in range(30):
        idx = [k for k in range(4) if (k + step) % 3]  # some worlds sit a step out
        bank.select(idx)
        got = bank.draw_ints(len(idx))
        np.testing.assert_array_equal(got, np.vstack([one[k].draw_ints(1) for k in idx]))
    with pytest.raises(ValueError, match="selected"):
        bank.draw_ints(1)


def test_batch_equals_single_runs(model):
    params = model.world_params()
    scs = [random_world(k, params=params)[0] for k in range(16)]
    singles = [
        run_world(sc.world(make_controllers(model, n=1, seed=k, noise="lfsr")), record=False)
        for k, sc in enumerate(scs)
    ]
    b = famnn_batch(model, scs, range(16))
    steps = b.run()
    assert steps == sum(int(r.steps[0]) for r in singles)
    assert b.outcomes() == [r.outcomes[0] for r in singles]
    np.testing.assert_array_equal(b.steps_taken, [r.steps[0] for r in singles])
    np.testing.assert_array_equal(b.path_length, [r.path_length[0] for r in singles])  # to the last bit


def test_batch_refuses_mixed_worlds(model):
    sc = SC.load("vehicles", base=model.world_params())
    with pytest.raises(ValueError, match="one vehicle"):
        BatchWorld([sc], controller=None)
    with pytest.raises(ValueError, match="at least one"):
        BatchWorld([], controller=None)


def test_bench_quick_writes_a_report(model, tmp_path):
    d = tmp_path / "m"
    model.save(d)
    r = CliRunner().invoke(
        main, ["bench", "--model", str(d), "--out", str(tmp_path / "b"), "--quick", "--repeats", "1"]
    )
    assert r.exit_code == 0, r.output
    rep = json.loads((tmp_path / "b" / "bench_report.json").read_text())
    v = rep["vehicle_steps_per_s"]
    # Figures are measurements, never asserted against each other (a shared machine is noisy).
    assert v["single"]["units"] > 0 and v["single"]["per_s"] > 0
    assert v["batched"]["worlds"] == 100 and v["batched"]["steps"] == 20
    assert 0 < v["batched"]["units"] <= 100 * 20  # vehicle-steps of the worlds still active
    assert rep["random_world_benchmark"]["worlds"] == 50
    assert {h["simulator"] for h in rep["hardware_simulation"]["runs"]} == {"amaranth"}
    assert "batched / single" in (tmp_path / "b" / "bench_report.txt").read_text()
