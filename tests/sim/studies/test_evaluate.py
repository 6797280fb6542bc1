import pytest

from famnn.sim import scenario as SC
from famnn.sim.baseline import PotentialFieldController
from famnn.sim.randomworld import random_world
from famnn.sim.run import make_controllers, run_world
from famnn.sim.scenario import ScenarioError
from famnn.sim.studies import evaluate
from famnn.sim.studies.evaluate import (
    bench_worlds,
    bench_worlds_table,
    scenario_study,
    scenario_study_table,
    train_study_table,
    train_summary,
    train_table,
)
from famnn.sim.studies.jobs import Cluster


def _classifier(categories, test_accuracy, *, train_accuracy=1.0, epochs=1, test_size=300):
    return {
        "categories": categories,
        "weights": 10 * categories,
        "epochs": epochs,
        "train_accuracy": train_accuracy,
        "test_accuracy": test_accuracy,
        "test_size": test_size,
    }


def test_train_table_has_one_line_per_classifier():
    report = {"famnn1": _classifier(6, 0.88333, epochs=2), "famnn2": _classifier(31, 1.0), "seed": 1}
    assert train_table(report) == (
        "famnn1: 6 categories, 60 weights, 2 epoch(s), train 1.0000, test 0.8833 on 300 navigation situations\n"
        "famnn2: 31 categories, 310 weights, 1 epoch(s), train 1.0000, test 1.0000 on 300 navigation situations"
    )


ROWS = [
    {"seed": 0, "famnn1": _classifier(6, 0.83), "famnn2": _classifier(31, 1.0, train_accuracy=0.9996)},
    {"seed": 1, "famnn1": _classifier(7, 0.86), "famnn2": _classifier(30, 0.99)},
    {"seed": 2, "famnn1": _classifier(6, 0.90), "famnn2": _classifier(29, 0.97)},
]


def test_train_summary_gives_ranges_medians_and_the_paper_count():
    s = train_summary(ROWS)
    assert s["famnn1"] == {
        "categories_min": 6,
        "categories_median": 6.0,
        "categories_max": 7,
        "seeds_with_paper_count": 2,  # six categories (Section 4.1)
        "test_accuracy_min": 0.83,
        "test_accuracy_median": 0.86,
        "test_accuracy_max": 0.90,
    }
    assert s["famnn2"]["seeds_with_paper_count"] == 1  # thirty
    assert (s["famnn2"]["categories_min"], s["famnn2"]["categories_max"]) == (29, 31)


def test_train_study_table_is_the_markdown_of_results_md():
    assert train_study_table({"rows": ROWS[:2]}) == (
        "| seed | FAMNN1 cat. | weights | train acc. | test acc. | FAMNN2 cat. | weights | train acc. | test acc. |\n"
        "|---|---|---|---|---|---|---|---|---|\n"
        "| 0 | 6 | 60 | 1.000 | 0.8300 | 31 | 310 | 1.000 | 1.0000 |\n"
        "| 1 | 7 | 70 | 1.000 | 0.8600 | 30 | 300 | 1.000 | 0.9900 |"
    )


def test_scenario_study_counts_the_outcomes_of_every_seed(model):
    r = scenario_study(model, scenarios=["static", "vehicles"], seeds=2, backend="fixed", progress=False)
    assert (r["seeds"], r["backend"], r["noise"]) == (2, "fixed", None)
    assert list(r["scenarios"]) == ["static", "vehicles"]
    v = r["scenarios"]["vehicles"]
    assert v["vehicles"] == 4 and sum(v["vehicle_outcomes"].values()) == 2 * 4
    assert 0 <= v["seeds_all_reached"] <= 2 and v["steps_median"] > 0


def test_scenario_study_table_has_one_line_per_scenario():
    report = {
        "seeds": 20,
        "scenarios": {
            "static": {"seeds_all_reached": 20, "vehicle_outcomes": {"reached": 20}},
            "vehicles": {"seeds_all_reached": 19, "vehicle_outcomes": {"reached": 79, "collision": 1}},
        },
    }
    assert scenario_study_table(report) == (
        "static       all vehicles reached in 20/20 seeds; outcomes {'reached': 20}\n"
        "vehicles     all vehicles reached in 19/20 seeds; outcomes {'reached': 79, 'collision': 1}"
    )


FIXED_NOISE = "the fixed backend draws its noise from the LFSR: use noise='lfsr'"


@pytest.mark.parametrize(
    "kw,error,message",
    [
        (dict(seeds=0), ValueError, "scenario_study seeds must be a positive integer, not 0"),
        (dict(seeds=2.0), TypeError, "scenario_study seeds must be an integer, not 2.0"),
        (dict(seeds=True), TypeError, "scenario_study seeds must be an integer, not True"),
        (dict(seeds=1, backend="hdl"), ValueError, "scenario_study backend must be 'float' or 'fixed', not 'hdl'"),
        (dict(seeds=1, backend="fixed", noise="uniform"), ValueError, FIXED_NOISE),
        (dict(seeds=1, noise="white"), ValueError, "noise must be one of uniform, lfsr, not 'white'"),
        (
            dict(seeds=1, scenarios=["static", "nowhere"]),
            ScenarioError,
            f"unknown scenario 'nowhere': give a path to a .toml file or one of {', '.join(SC.BUILTIN)}",
        ),
    ],
)
def test_scenario_study_checks_everything_before_the_first_run(model, monkeypatch, kw, error, message):
    def no_run(*args, **kwargs):
        raise AssertionError("ran a world before checking the arguments")

    monkeypatch.setattr(evaluate, "run_world", no_run)
    with pytest.raises(error) as e:
        scenario_study(model, progress=False, **kw)
    assert str(e.value) == message


@pytest.mark.parametrize(
    "seeds,error,message",
    [
        (0, ValueError, "train_study seeds must be a positive integer, not 0"),
        ("3", TypeError, "train_study seeds must be an integer, not '3'"),
    ],
)
def test_train_study_checks_its_seeds(seeds, error, message):
    with pytest.raises(error) as e:
        evaluate.train_study(seeds=seeds)
    assert str(e.value) == message


def test_bench_worlds_table_gives_rates_and_the_median_path_ratio():
    rates = {"reached": 0.97, "collision": 0.01, "stopped": 0.0, "timeout": 0.02}
    report = {
        "famnn": {"rates": rates, "path_ratio_median": 1.0876},
        "potential_field": {"rates": dict(rates, reached=0.0, timeout=0.99), "path_ratio_median": None},
    }
    assert bench_worlds_table(report) == (
        "controller          reached  collision    stopped    timeout  path/opt\n"
        "famnn                 97.0%       1.0%       0.0%       2.0%     1.088\n"
        "potential_field        0.0%       1.0%       0.0%      99.0%         -"
    )


@pytest.mark.parametrize("backend", ["float", "fixed"])
def test_bench_worlds_batched_gives_each_worlds_single_runs(model, backend):
    """bench_worlds runs FAMNN and the potential field as batches; each world's row is its single runs'."""
    rep = bench_worlds(model, n=5, seed=2, cluster=Cluster.here(), progress=False, backend=backend)
    params = model.world_params()
    pf = PotentialFieldController(step_m=params.step_m, rays_per_sensor=params.rays_per_sensor)
    for k in range(5):
        world = 2 * 100_000 + k
        sc, L = random_world(world, params=params)
        runs = {
            "famnn": run_world(sc.world(make_controllers(model, n=1, seed=world, backend=backend)), record=False),
            "potential_field": run_world(sc.world([pf]), record=False),
        }
        for name, r in runs.items():
            assert rep[name]["worlds"][k] == {
                "world": world,
                "outcome": r.outcomes[0],
                "steps": int(r.steps[0]),
                "path_length_m": float(r.path_length[0]),
                "shortest_m": L,
            }, (name, k)
