"""famnn.hw.learning: learner sessions, and the hardware Learner against FixedLearner, sample by sample."""

import numpy as np
import pytest

from famnn.hw import cosim
from famnn.hw.learning import HardwareLearner, LearnerConfig, open_learner
from famnn.model.learning import FixedLearner, OnlineLearning
from famnn.sim.run import make_controllers, run_world, trace_csv
from famnn.sim.scenario import load
from tests.hw.test_cocotb import ROOT

SIMS = [pytest.param("amaranth", id="amaranth"), pytest.param("verilator", id="verilator")]


def available(sim):
    if sim != "amaranth" and cosim.unavailable(sim):
        pytest.skip(f"{sim}: {cosim.unavailable(sim)}")


def random_samples(spec, seed, n):
    """Codes near the model's inputs and labels over the whole label field: some out of range."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        c = ("famnn1", "famnn2")[k % 2]
        hi = 7 if c == "famnn1" else 31  # 3- and 5-bit label fields: 0 and 7 / 31 are out of range
        out.append((c, rng.integers(0, spec.q_max + 1, size=spec.m), int(rng.integers(0, hi + 1))))
    return out


@pytest.mark.parametrize("sim", SIMS)
def test_the_hardware_learner_equals_the_fixed_learner_sample_by_sample(fixed, sim):
    """Random samples, out-of-range labels among them, into a memory that fills: every Learnt, every
    count and the learnt model equal FixedLearner's."""
    available(sim)
    ref = FixedLearner(fixed)  # the default capacity, 16 and 64: the learners of famnn train --backend hdl
    with HardwareLearner(fixed, simulator=sim, root=ROOT) as hw:
        assert hw.capacity == ref.capacity == {"famnn1": 16, "famnn2": 64}
        got, want = [], []
        for c, x, label in random_samples(fixed.spec, 4, 200):
            got.append((c, hw.learn(c, x, label), hw.categories(c)))
            want.append((c, ref.learn(c, x, label), ref.categories(c)))
        assert got == want
        actions = {lr.action for _, lr, _ in got}
        assert actions == {"learnt", "created", "refused"}
        assert hw.state().to_dict() == ref.state().to_dict()
        for c in ("famnn1", "famnn2"):
            assert getattr(hw.state(), c).n_refused_ == getattr(ref.state(), c).n_refused_ > 0


@pytest.mark.parametrize("sim", SIMS)
def test_a_learning_run_with_the_hardware_learner_has_the_fixed_learners_trace(model, fixed, sim):
    """The vehicles scene, fixed decisions, learn on all: learnt by the simulated learner or by IntSFAM,
    the traces (decisions, learning columns, categories) and the learnt models are identical."""
    available(sim)
    sc = load("vehicles")
    runs = {}
    for name in ("fixed", "hdl"):
        lr = FixedLearner(fixed) if name == "fixed" else HardwareLearner(fixed, simulator=sim, root=ROOT)
        learners = [lr] * sc.n_vehicles
        learning = OnlineLearning(learners)
        ctrls = make_controllers(model, n=sc.n_vehicles, seed=1, backend="fixed", learners=learners)
        result = run_world(sc.world(ctrls), learning=learning)
        runs[name] = (trace_csv(result.rows), learning.summary(), lr.state().to_dict())
        if name == "hdl":
            lr.close()
    assert runs["hdl"] == runs["fixed"]
    summary = runs["fixed"][1]
    assert summary["famnn1"]["presented"] > 100 and summary["famnn1"]["created"] + summary["famnn2"]["created"] > 0


def test_the_hardware_learner_checks_its_arguments(fixed):
    with pytest.raises(ValueError, match=r"^HardwareLearner capacity of famnn2 is 8, below the 31 categories"):
        HardwareLearner(fixed, capacity=(8, 8))
    with HardwareLearner(fixed) as hw:
        with pytest.raises(ValueError, match=r"^HardwareLearner classifier must be 'famnn1' or 'famnn2', not 'nn3'$"):
            hw.learn("nn3", np.zeros(5, dtype=np.int64), 1)


def test_a_session_loads_and_reads_back_a_model(fixed):
    """load() writes an IntSFAM through the host port; read_model() gives it back, key for key."""
    net = fixed.famnn2
    config = LearnerConfig.for_net(net, capacity=40, n_classes=30, parallel=3)
    with open_learner(config) as s:
        s.load(net)
        assert s.status() == (net.n_categories, 0)
        back = s.read_model(rho=net.rho, epsilon=net.epsilon, epochs=net.n_epochs_)
    assert back.to_dict() == net.to_dict()


def test_open_learner_refuses_an_unknown_simulator(fixed):
    config = LearnerConfig.for_net(fixed.famnn1, capacity=16, n_classes=6)
    with pytest.raises(ValueError, match=r"^learner simulator must be one of amaranth, verilator, icarus, not 'xsim'$"):
        open_learner(config, simulator="xsim")
