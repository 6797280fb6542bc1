"""famnn.hw.learning: learner sessions, and the hardware Learner against FixedLearner, sample by sample."""

import numpy as np
import pytest
from hypothesis import given, settings

from famnn.hw import cosim
from famnn.hw.learner import Outcome, Target
from famnn.hw.learning import HardwareLearner, LearnerConfig, Result, open_learner
from famnn.model.core.fixedpoint import FixedSpec
from famnn.model.fixed import IntSFAM
from famnn.model.learning import FixedLearner, OnlineLearning
from famnn.sim.run import make_controllers, run_world, trace_csv
from famnn.sim.scenario import load
from tests.hw.test_cocotb import ROOT
from tests.strategies import learner_streams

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


@pytest.fixture(scope="module")
def verilator_session(trained):
    """One Verilator session of FAMNN1's learner (C = 16, K = 6, P = 1: famnn train's build) for many examples."""
    available("verilator")
    model, _ = trained
    config = LearnerConfig.for_net(
        IntSFAM(spec=FixedSpec(), rho=model.famnn1.rho, epsilon=model.famnn1.epsilon), capacity=16, n_classes=6
    )
    with open_learner(config, simulator="verilator", root=ROOT) as s:
        yield s


@settings(max_examples=40, deadline=None)
@given(learner_streams())
def test_hypothesis_streams_on_verilator(verilator_session, case):
    """Hypothesis streams (duplicates, ties, labels 0 and 7 out of range, memories that fill) with a
    run-time theta written through the host port, under idle cycles and back-pressure: every result and
    count, the memories and the refusal counter equal IntSFAM's."""
    s = verilator_session
    X, y, rho = case
    C, theta = s.config.capacity, s.config.spec.vigilance_threshold(rho)
    s.reset()  # clears the refusal counter; the memories are cleared through the host port
    s.write([(Target.W, j, 0) for j in range(C)] + [(Target.LABEL, j, 0) for j in range(C)])
    s.write([(Target.THETA, 0, theta), (Target.COUNT, 0, 0)])
    got = s.commands(X, y, idle=0.2, backpressure=0.3)
    net = IntSFAM(spec=s.config.spec, rho=0.0, capacity=C, n_classes=6)
    net.theta, net.step = theta, s.config.step
    want = []
    for k in range(len(X)):
        h = []
        net.partial_fit(X[k : k + 1], y[k : k + 1], history=h)
        (_, J, created) = h[0]
        outcome = Outcome.REFUSED if J < 0 else Outcome.COMMITTED if created else Outcome.ACCEPTED
        want.append(Result(max(J, 0), int(y[k]), outcome, 0, net.n_categories))
    assert got == want
    W, L, norms = s.read_memories()
    assert np.array_equal(W, net.weights_) and np.array_equal(L, net.labels_)
    assert np.array_equal(norms, net.weights_.sum(axis=1))
    assert s.status() == (net.n_categories, net.n_refused_)


def test_sessions_that_share_a_build_keep_their_own_log_and_results(fixed):
    """Two Verilator sessions of one configuration (one build folder), open at once: each runs with its own
    log and results file, both serve, both close without error, and a clean close leaves neither file.

    cocotb's runner truncates the log and deletes the results file before it starts a simulator; with one
    name per folder, a session that started as another ended deleted that one's results (make test, stop 25)."""
    available("verilator")
    config = LearnerConfig.for_net(fixed.famnn1, capacity=16, n_classes=6)
    a = open_learner(config, simulator="verilator", root=ROOT)
    b = open_learner(config, simulator="verilator", root=ROOT)
    try:
        assert a.build_dir == b.build_dir and a.log != b.log
        assert a.log.exists() and b.log.exists()
        assert a.status() == b.status() == (0, 0)
    finally:
        a.close()
        b.close()
    assert not any(p.exists() for p in (a.log, a._xml, b.log, b._xml))
