"""The learners of lifelong learning and the learning controller of a run (famnn.model.learning),
driven by famnn.sim.run."""

import numpy as np
import pytest

from famnn.model.core.fixedpoint import Quantiser
from famnn.model.learning import CREATED, LEARNT, REFUSED, FixedLearner, FloatLearner, Learnt, OnlineLearning
from famnn.model.training import fixed_model_for
from famnn.sim.run import LearnOptions, make_controllers, make_learners, run_world
from famnn.sim.scenario import load


@pytest.fixture(scope="module")
def fixed(model):
    return fixed_model_for(model)


def _far_code(net):
    """An input code no category of ``net`` accepts at its vigilance: its row of complement codes
    is far from every weight (all inputs at the opposite corner of the box of the first category)."""
    q = int(net.weights_.max())
    return np.full(net.weights_.shape[1] // 2, q, dtype=np.int64)


def test_learnt_names_its_action():
    assert Learnt(category=3, created=True, refused=False, committed=4).action == CREATED
    assert Learnt(category=-1, created=False, refused=True, committed=4).action == REFUSED
    assert Learnt(category=1, created=False, refused=False, committed=4).action == LEARNT


def test_the_fixed_learner_learns_a_copy_with_the_hardware_capacity(fixed, nav_readings):
    w0 = fixed.famnn1.weights_.copy()
    lr = FixedLearner(fixed)
    assert lr.capacity == {"famnn1": 16, "famnn2": 64}
    assert (lr.fixed.famnn1.capacity, lr.fixed.famnn1.n_classes) == (16, 6)
    assert (lr.fixed.famnn2.capacity, lr.fixed.famnn2.n_classes) == (64, 30)
    X = Quantiser(fixed.spec)(nav_readings[0][:40])
    actions = []
    for x in X:
        before = lr.fixed.famnn1.weights_.copy()
        label = 1 + int(x[0]) % 6
        r = lr.learn("famnn1", x, label)
        W = lr.fixed.famnn1.weights_
        I = np.concatenate([x, fixed.spec.q_max - x])
        assert r.committed == lr.categories("famnn1") == len(W) <= 16
        actions.append(r.action)
        if r.refused:
            assert r.category == -1 and (W == before).all()
            continue
        assert lr.fixed.famnn1.labels_[r.category] == label
        if r.created:
            assert r.category == len(before) and len(W) == len(before) + 1
            assert (W[-1] == I).all()
        else:
            assert len(W) == len(before)
            others = np.arange(len(W)) != r.category
            assert (W[others] == before[others]).all()  # only the category that learnt changed
            assert (W[r.category] <= before[r.category]).all()  # w <- min(I, w)
    assert set(actions) == {LEARNT, CREATED, REFUSED}  # the stream fills the memory of 16
    assert lr.fixed.famnn1.n_refused_ == actions.count(REFUSED)
    assert (fixed.famnn1.weights_ == w0).all()  # the model given is untouched


def test_a_full_memory_refuses_and_overwrites_nothing(fixed):
    n = fixed.famnn1.n_categories
    lr = FixedLearner(fixed, capacity=(n, 64))
    net = lr.fixed.famnn1
    W, L = net.weights_.copy(), net.labels_.copy()
    refused = 0
    for label in range(1, 7):  # some label no category near the far corner has: refused, or learnt
        r = lr.learn("famnn1", _far_code(net), label)
        assert not r.created and r.committed == n
        refused += r.refused
        if r.refused:
            assert r.category == -1 and r.action == REFUSED
    assert refused > 0 and net.n_refused_ == refused
    if refused == 6:
        assert (net.weights_ == W).all() and (net.labels_ == L).all()


def test_a_label_outside_the_classes_is_refused(fixed):
    lr = FixedLearner(fixed)
    x = Quantiser(fixed.spec)(np.full((1, 5), 0.5))[0]
    W = lr.fixed.famnn1.weights_.copy()
    r = lr.learn("famnn1", x, 7)
    assert r.refused and r.category == -1 and r.committed == fixed.famnn1.n_categories
    assert (lr.fixed.famnn1.weights_ == W).all() and lr.fixed.famnn1.n_refused_ == 1


def test_the_fixed_learner_refuses_a_capacity_below_the_model(fixed):
    with pytest.raises(ValueError) as e:
        FixedLearner(fixed, capacity=(2, 64))
    assert (
        str(e.value)
        == f"FixedLearner capacity of famnn1 is 2, below the {fixed.famnn1.n_categories} categories the model holds"
    )


@pytest.mark.parametrize("make", [lambda m, f: FloatLearner(m), lambda m, f: FixedLearner(f)])
def test_a_learner_names_its_classifiers(model, fixed, make):
    lr = make(model, fixed)
    with pytest.raises(ValueError) as e:
        lr.learn("famnn3", np.zeros(5), 1)
    assert str(e.value) == f"{type(lr).__name__} classifier must be 'famnn1' or 'famnn2', not 'famnn3'"


def test_the_float_learner_learns_a_copy_and_then_classifies_the_sample_by_its_label(model, nav_readings):
    lr = FloatLearner(model)
    assert lr.capacity is None and lr.state() is not model
    n0 = model.famnn1.n_categories
    for x in nav_readings[0][:30]:
        label = 1 + int(10 * x[2]) % 6
        r = lr.learn("famnn1", x, label)
        assert not r.refused and r.committed == lr.categories("famnn1")
        assert lr.model.famnn1.explain(x.reshape(1, -1)).labels[0] == label  # fast learning: it is now learnt
    assert model.famnn1.n_categories == n0


def test_online_learning_checks_its_options(model):
    with pytest.raises(ValueError) as e:
        OnlineLearning([FloatLearner(model)], learn_on="often")
    assert str(e.value) == "learn_on must be one of all, errors, not 'often'"
    with pytest.raises(ValueError) as e:
        OnlineLearning([])
    assert str(e.value) == "OnlineLearning needs one learner per vehicle, not none"


@pytest.mark.parametrize("learn_on", ["all", "errors"])
def test_online_learning_presents_what_learn_on_says(model, learn_on):
    sc = load("vehicles")
    learners = make_learners(model, n=sc.n_vehicles, backend="fixed", options=LearnOptions(learn_on=learn_on))
    ctrls = make_controllers(model, n=sc.n_vehicles, seed=1, backend="fixed", learners=learners)
    learning = OnlineLearning(learners, learn_on=learn_on)
    r = run_world(sc.world(ctrls), learning=learning)
    assert learning.fleet and len(learning.models) == 1
    t1, t2 = learning.tally["famnn1"], learning.tally["famnn2"]
    if learn_on == "all":
        assert t1["presented"] == t1["decisions"] == len(r.rows)
    else:
        assert t1["presented"] == t1["misclassified"] + t1["unfamiliar_only"] < t1["decisions"]
    assert t2["decisions"] + t2["gated"] == t1["decisions"]
    for t in (t1, t2):
        assert t["presented"] == t[LEARNT] + t[CREATED] + t[REFUSED]
    s = learning.summary()
    end = s["models"][0]
    assert end["famnn1"]["end"] == end["famnn1"]["start"] + t1[CREATED] == learners[0].categories("famnn1")


def test_each_vehicle_learns_its_own_copy_with_share_vehicle(model):
    sc = load("vehicles")
    opts = LearnOptions(share="vehicle")
    learners = make_learners(model, n=sc.n_vehicles, backend="float", options=opts)
    assert len({id(lr) for lr in learners}) == sc.n_vehicles
    learning = OnlineLearning(learners)
    run_world(sc.world(make_controllers(model, n=sc.n_vehicles, seed=1, learners=learners)), learning=learning)
    assert not learning.fleet and len(learning.summary()["models"]) == sc.n_vehicles
