"""The learn study (famnn learn-study): frozen against lifelong learning on seeded random worlds."""

import json

import pytest

from famnn.model.learning import CLASSIFIERS, FixedLearner, OnlineLearning
from famnn.model.training import fixed_model_for
from famnn.sim.run import make_controllers, run_world
from famnn.sim.studies.evaluate import OUTCOME_NAMES, labelled_vectors, random_worlds
from famnn.sim.studies.jobs import Cluster
from famnn.sim.studies.learn import (
    accuracy,
    learn_study,
    learn_study_plan,
    learn_study_table,
    start_model,
)
from famnn.sim.studies.plots import plot_learn_study

SMALL = {"worlds": 4, "every": 2, "n_test": 200, "cluster": Cluster.here(), "progress": False}


@pytest.fixture(scope="module")
def half(model):
    return start_model(model, "half")


@pytest.fixture(scope="module")
def report(model):
    """The fixed backend's study on 4 worlds, in blocks of 2, from both starts, learning on errors."""
    return learn_study(model, backend="fixed", learn_on="errors", **SMALL)


def test_the_half_start_is_the_same_seed_on_half_the_patterns(model, half):
    assert start_model(model, "paper") is model
    t, h = model.meta["training"], half.meta["training"]
    assert (h["n_famnn1"], h["n_famnn2"]) == (t["n_famnn1"] // 2, t["n_famnn2"] // 2) == (12, 75)
    assert half.meta["seed"] == model.meta["seed"]
    assert half.famnn1.n_categories < model.famnn1.n_categories


def test_the_report_adds_up(model, report):
    assert report["worlds"] == 4 and report["backend"] == "fixed" and report["learn_on"] == "errors"
    assert report["capacity"] == {"famnn1": 16, "famnn2": 64}
    assert list(report["starts"]) == ["half", "paper"]
    for s, r in report["starts"].items():
        for ctrl in ("frozen", "learning"):
            assert sum(r[ctrl]["counts"].values()) == 4, (s, ctrl)
            assert [r["outcomes"][ctrl].count(o) for o in OUTCOME_NAMES] == list(r[ctrl]["counts"].values())
        assert [p["worlds"] for p in r["curve"]] == [0, 2, 4]
        end, tally = r["curve"][-1], r["learning"]["tally"]
        for c in CLASSIFIERS:
            assert (
                end["presented"][c]
                == tally[c]["presented"]
                == tally[c]["learnt"] + tally[c]["created"] + (tally[c]["refused"])
            )
            assert end["categories"][c] == r["learning"]["categories"][c]
            # every category the learner made came from a "created" sample, and none was lost
            assert r["learning"]["categories"][c] == r["frozen"]["categories"][c] + tally[c]["created"]
    assert report["starts"]["paper"]["training"] == {"n_famnn1": 24, "n_famnn2": 150}
    assert report["starts"]["half"]["training"] == {"n_famnn1": 12, "n_famnn2": 75}


def test_the_frozen_controller_drives_each_world_as_a_single_run(model, report):
    seeds = [0, 1]
    scs = [w[0] for w in random_worlds(model.world_params(), seeds, cluster=Cluster.here())]
    for sc, s in zip(scs, seeds):
        ctrls = make_controllers(model, n=1, seed=s, backend="fixed", noise="lfsr")
        assert (
            run_world(sc.world(ctrls), record=False).outcomes[0] == report["starts"]["paper"]["outcomes"]["frozen"][s]
        )


def test_the_learner_carries_what_it_learnt_from_world_to_world(model, report):
    """The study's learning chain is the hand-written one: one learner, the worlds in order."""
    scs = [w[0] for w in random_worlds(model.world_params(), range(4), cluster=Cluster.here())]
    learner = FixedLearner(fixed_model_for(model))
    outcomes, presented = [], 0
    for s, sc in enumerate(scs):
        ctrls = make_controllers(model, n=1, seed=s, backend="fixed", noise="lfsr", learners=[learner])
        learning = OnlineLearning([learner], learn_on="errors")
        outcomes.append(run_world(sc.world(ctrls), record=False, learning=learning).outcomes[0])
        presented += learning.tally["famnn1"]["presented"]
    r = report["starts"]["paper"]
    assert outcomes == r["outcomes"]["learning"]
    assert presented == r["learning"]["tally"]["famnn1"]["presented"] > 0
    assert {c: learner.categories(c) for c in CLASSIFIERS} == r["learning"]["categories"]
    assert accuracy(learner.state(), labelled_vectors(model, n=200, seed=0)) == r["learning"]["heldout"]


def test_learning_from_half_the_patterns_recovers_the_held_out_accuracy(report):
    r = report["starts"]["half"]
    for c in CLASSIFIERS:
        assert r["learning"]["heldout"][c]["accuracy"] > r["frozen"]["heldout"][c]["accuracy"], c
    assert r["learning"]["heldout"]["famnn1"]["accuracy"] - r["frozen"]["heldout"]["famnn1"]["accuracy"] > 0.2


def test_the_report_does_not_depend_on_the_workers(model, report):
    again = learn_study(model, backend="fixed", learn_on="errors", **{**SMALL, "cluster": Cluster(workers=2)})
    assert json.dumps(again) == json.dumps(report)


def test_a_full_memory_refuses_and_counts_and_overwrites_nothing(model, half):
    cats = fixed_model_for(half).famnn1.n_categories
    r = learn_study(model, backend="fixed", starts=("half",), capacity=(cats, 64), **SMALL)
    h = r["starts"]["half"]
    t = h["learning"]["tally"]["famnn1"]
    assert r["capacity"] == {"famnn1": cats, "famnn2": 64}
    assert t["created"] == 0 and t["refused"] > 0 and t["presented"] == t["learnt"] + t["refused"]
    assert [p["categories"]["famnn1"] for p in h["curve"]] == [cats] * 3
    assert [p["refused"]["famnn1"] for p in h["curve"]][-1] == t["refused"]


def test_the_float_backend_learns_without_a_capacity(model, half):
    r = learn_study(model, backend="float", starts=("half",), learn_on="all", **SMALL)
    h = r["starts"]["half"]
    scs = [w[0] for w in random_worlds(model.world_params(), range(4), cluster=Cluster.here())]
    for s, sc in enumerate(scs):  # the batched frozen float worlds are single runs with the LFSR noise
        ctrls = make_controllers(half, n=1, seed=s, backend="float", noise="lfsr")
        assert run_world(sc.world(ctrls), record=False).outcomes[0] == h["outcomes"]["frozen"][s]
    assert r["capacity"] is None and r["learn_on"] == "all"
    t = h["learning"]["tally"]["famnn1"]
    assert t["presented"] == t["decisions"] > 0 and t["refused"] == 0
    assert h["learning"]["categories"]["famnn1"] == h["frozen"]["categories"]["famnn1"] + t["created"]


@pytest.mark.parametrize(
    "kw,error,message",
    [
        ({"worlds": 0}, ValueError, "learn_study worlds must be an integer of at least 1, not 0"),
        ({"every": True}, TypeError, "learn_study every must be an integer, not True"),
        ({"n_test": 2.0}, TypeError, "learn_study n_test must be an integer, not 2.0"),
        ({"seed": -1}, ValueError, "learn_study seed must be an integer of at least 0, not -1"),
        ({"backend": "hdl"}, ValueError, "learn_study backend must be one of fixed, float, not 'hdl'"),
        (
            {"starts": ("half", "all")},
            ValueError,
            "learn_study starts must be some of half, paper, not ('half', 'all')",
        ),
        ({"starts": ()}, ValueError, "learn_study starts must be some of half, paper, not ()"),
        ({"learn_on": "some"}, ValueError, "learn_on must be one of all, errors, not 'some'"),
        (
            {"backend": "float", "capacity": (16, 64)},
            ValueError,
            "the float backend learns without a capacity: a capacity is for the fixed and hdl backends",
        ),
        (
            {"starts": ("paper",), "capacity": (2, 64)},
            ValueError,
            "FixedLearner capacity of famnn1 is 2, below the 6 categories the model holds",
        ),
    ],
)
def test_learn_study_refuses_bad_options_before_any_world(model, kw, error, message):
    with pytest.raises(error) as e:
        learn_study_plan(model, **kw)
    assert str(e.value) == message


def test_the_table_gives_each_start_frozen_and_learning(report):
    lines = learn_study_table(report).splitlines()
    assert lines[0] == "learn-study: 4 worlds, fixed backend, learn on errors, capacity {'famnn1': 16, 'famnn2': 64}"
    assert lines[1].split() == ["start", "controller", *OUTCOME_NAMES, "FAMNN1", "acc", "FAMNN2", "acc", "categories"]
    assert [ln.split()[:2] for ln in lines[2:6]] == [
        ["half", "frozen"],
        ["half", "learning"],
        ["paper", "frozen"],
        ["paper", "learning"],
    ]
    r = report["starts"]["half"]
    t = r["learning"]["tally"]["famnn1"]
    assert lines[6].startswith(
        f"half famnn1: {t['presented']} of {t['decisions']} samples presented ({t['created']} created, "
        f"{t['refused']} refused)"
    )
    frozen_half = lines[2].split()
    assert frozen_half[-1] == f"{r['frozen']['categories']['famnn1']}/{r['frozen']['categories']['famnn2']}"
    assert len(lines) == 10


def test_the_plot_is_reproducible(report, tmp_path):
    plot_learn_study(report, tmp_path / "a.png")
    plot_learn_study(report, tmp_path / "b.png")
    a = (tmp_path / "a.png").read_bytes()
    assert a[:8] == b"\x89PNG\r\n\x1a\n" and a == (tmp_path / "b.png").read_bytes()


def test_a_start_is_half_or_paper(model):
    with pytest.raises(ValueError) as e:
        start_model(model, "quarter")
    assert str(e.value) == "learn_study start must be one of half, paper, not 'quarter'"


def test_a_plan_runs_as_it_was_checked(model):
    plan = learn_study_plan(model, worlds=1, starts="paper", n_test=100, cluster=Cluster.here())
    assert plan.starts == ("paper",) and plan.learn_on == "all" and plan.backend == "fixed"
    with pytest.raises(TypeError) as e:
        learn_study(plan, worlds=2)
    assert str(e.value) == "learn_study of a LearnStudy takes no options, not ['worlds']"
