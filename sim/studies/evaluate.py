"""Measuring the classifiers and the navigation (famnn train, train-study, bench-worlds, scenario-study).

Each study returns its JSON report and renders its table from that report alone:
:func:`train_report` and :func:`train_table` (``famnn train``), :func:`train_study` and
:func:`train_study_table`, :func:`bench_worlds` and :func:`bench_worlds_table`,
:func:`scenario_study` and :func:`scenario_study_table`.

Test situations come from navigation itself: the trained controller drives
seeded random worlds (:mod:`famnn.sim.randomworld`, seeds from ``10**6`` up, apart
from the benchmark's), and every vehicle-step gives one X_T with the class of
the true target bearing, and, where some but not all cones detect something,
one X_O with the class of what the sensors detect. So the test distribution is
the one the sensors produce during navigation, including the range gate.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
from tqdm import tqdm

from famnn.model.core.params import WorldParams
from famnn.model.labels import learnable_obstacle, obstacle_label, target_label
from famnn.model.training import famnn1_training_set, famnn2_training_set, train
from famnn.sim import scenario as SC
from famnn.sim.baseline import PotentialFieldController
from famnn.sim.randomworld import RandomWorldSpec, random_world
from famnn.sim.run import make_controllers, noise_for, run_world
from famnn.sim.studies.jobs import Campaign, run_jobs

TEST_SEED_BASE = 10**6
WORLDS_PER_JOB = 10  # random worlds generated per job


def navigation_observations(
    model,
    *,
    n_steps: int,
    n_detected: int = 0,
    seed: int = 0,
    params=None,
    progress: bool = False,
    desc: str = "navigation samples",
):
    """Observations of vehicles driven by ``model``'s float controller in random worlds.

    Runs worlds until at least ``n_steps`` vehicle-steps and ``n_detected`` of
    them with some but not all cones blocked are recorded. Returns X_T, X_O,
    the true target bearings and the number of worlds used.
    """
    xt, xo, bt = [], [], []
    steps = detected = 0
    k = 0
    bar = tqdm(total=n_steps, desc=desc, disable=not progress, leave=False)
    while steps < n_steps or detected < n_detected:
        sc, _ = random_world(TEST_SEED_BASE + 1000 * seed + k, params=params)
        k += 1
        world = sc.world(make_controllers(model, n=sc.n_vehicles, seed=TEST_SEED_BASE + k))
        while not world.done():
            act, obs, _ = world.step()
            xt.append(obs.x_t)
            xo.append(obs.x_o)
            bt.append(obs.target_bearing_deg)
            detected += int(learnable_obstacle(obstacle_label(obs.x_o)).sum())
            bar.update(min(len(obs.x_t), max(n_steps - steps, 0)))
            steps += len(obs.x_t)
    bar.close()
    return {"X_T": np.concatenate(xt), "X_O": np.concatenate(xo), "bearing": np.concatenate(bt), "worlds": k}


def navigation_samples(model, *, n_t: int, n_o: int, seed: int = 0, params=None, progress: bool = False):
    """Draw ``n_t`` (X_T, T) and ``n_o`` (X_O, O) pairs from navigation in random worlds."""
    obs = navigation_observations(model, n_steps=n_t, n_detected=n_o, seed=seed, params=params, progress=progress)
    X_O = obs["X_O"][learnable_obstacle(obstacle_label(obs["X_O"]))][:n_o]
    bearing = obs["bearing"][:n_t]
    return {
        "X_T": obs["X_T"][:n_t],
        "y_T": target_label(bearing),
        "bearing": bearing,
        "X_O": X_O,
        "y_O": obstacle_label(X_O),
        "worlds": obs["worlds"],
    }


def classifier_report(model, data, *, n_test: int = 10_000, seed: int = 0, progress: bool = False) -> dict:
    """The figures of train_report.json for FAMNN1 and FAMNN2."""
    samples = navigation_samples(
        model, n_t=n_test, n_o=n_test, seed=seed, params=model.world_params(), progress=progress
    )
    rng = np.random.default_rng(TEST_SEED_BASE + seed)
    X1u, y1u, _ = famnn1_training_set(rng, n=n_test, arena_m=model.meta.get("training", {}).get("arena_m", 20.0))
    cfg = model.meta.get("training", {})
    # Drawing FAMNN2 configurations is rejection sampling (some classes are
    # rarely seen by exactly their cones), so this secondary set is smaller.
    X2u, y2u = famnn2_training_set(
        rng,
        n=min(n_test, 2000),
        world_params=model.world_params(),
        radius_range=tuple(cfg.get("obstacle_radius_m", (0.1, 0.5))),
        balanced=False,
    )
    out = {}
    for key, net, (Xtr, ytr), Xte, yte, Xalt, yalt, alt in (
        ("famnn1", model.famnn1, data["famnn1"], samples["X_T"], samples["y_T"], X1u, y1u, "uniform_bearing"),
        ("famnn2", model.famnn2, data["famnn2"], samples["X_O"], samples["y_O"], X2u, y2u, "training_distribution"),
    ):
        pe = net.explain(Xte)
        out[key] = {
            "categories": net.n_categories,
            "epochs": net.n_epochs_,
            "weights": int(net.weights_.size),
            "train_accuracy": net.score(Xtr, ytr),
            "test_accuracy": float(np.mean(pe.labels == yte)),
            "test_size": int(len(yte)),
            "test_source": "navigation in random worlds (famnn.sim.studies.evaluate.navigation_samples)",
            "test_unfamiliar_share": float(np.mean(pe.unfamiliar)),
            f"test_accuracy_{alt}": net.score(Xalt, yalt),
        }
    out["test_worlds"] = samples["worlds"]
    return out


CLASSIFIERS = ("famnn1", "famnn2")
PAPER_CATEGORIES = {"famnn1": 6, "famnn2": 30}  # the category counts of the paper's Section 4.1


def train_report(model, data, *, n_test: int = 10_000, seed: int = 0, progress: bool = False) -> dict:
    """train_report.json: :func:`classifier_report`, the NN3 precedence margins and the training seed."""
    report = classifier_report(model, data, n_test=n_test, seed=seed, progress=progress)
    report["nn3"] = {"precedence_margin": model.nn3.precedence_margin()}
    report["seed"] = seed
    return report


def train_table(report: dict) -> str:
    """One line per classifier of a :func:`train_report`."""
    lines = []
    for k in CLASSIFIERS:
        r = report[k]
        lines.append(
            f"{k}: {r['categories']} categories, {r['weights']} weights, {r['epochs']} epoch(s), train "
            f"{r['train_accuracy']:.4f}, test {r['test_accuracy']:.4f} on {r['test_size']} navigation situations"
        )
    return "\n".join(lines)


def _check_seeds(study: str, seeds) -> None:
    if isinstance(seeds, bool) or not isinstance(seeds, (int, np.integer)):
        raise TypeError(f"{study} seeds must be an integer, not {seeds!r}")
    if seeds < 1:
        raise ValueError(f"{study} seeds must be a positive integer, not {seeds!r}")


def _train_seed(job) -> dict:
    seed, n_test, world = job
    model, data = train(seed=seed, world_params=WorldParams(**world))
    rep = classifier_report(model, data, n_test=n_test, seed=seed)
    return {"seed": seed, "famnn1": rep["famnn1"], "famnn2": rep["famnn2"]}


def train_study(
    *, seeds: int, n_test: int = 10_000, world: dict | None = None, cluster=None, progress: bool = True
) -> dict:
    """Train with seeds ``0..seeds-1`` and measure each as ``famnn train`` does (train_study.json).

    ``world`` holds the overridden :class:`~famnn.model.core.params.WorldParams` fields (the
    report records them as given). The report's ``rows`` hold each seed's FAMNN1 and FAMNN2
    figures of :func:`classifier_report`, its ``summary`` is :func:`train_summary`. One job per
    seed on ``cluster`` (:class:`famnn.sim.studies.jobs.Cluster`).
    """
    _check_seeds("train_study", seeds)
    world = dict(world or {})
    WorldParams(**world)  # refused here, before any job
    jobs = [(s, n_test, world) for s in range(seeds)]
    rows = run_jobs(_train_seed, jobs, cluster=cluster, desc="seeds", name=lambda j: f"seed {j[0]}", progress=progress)
    return {"seeds": seeds, "n_test": n_test, "world": world, "summary": train_summary(rows), "rows": rows}


def train_summary(rows) -> dict:
    """Per classifier over the seeds' ``rows``: the range and median of the category count and of the
    test accuracy, and the number of seeds that learn the paper's category count."""
    summary = {}
    for k in CLASSIFIERS:
        cats = np.array([r[k]["categories"] for r in rows])
        acc = np.array([r[k]["test_accuracy"] for r in rows])
        summary[k] = {
            "categories_min": int(cats.min()),
            "categories_median": float(np.median(cats)),
            "categories_max": int(cats.max()),
            "seeds_with_paper_count": int(np.sum(cats == PAPER_CATEGORIES[k])),
            "test_accuracy_min": float(acc.min()),
            "test_accuracy_median": float(np.median(acc)),
            "test_accuracy_max": float(acc.max()),
        }
    return summary


def train_study_table(report: dict) -> str:
    """The Markdown table of a :func:`train_study` (train_study.md, the table of docs/results.md)."""
    lines = [
        "| seed | FAMNN1 cat. | weights | train acc. | test acc. | FAMNN2 cat. | weights | train acc. | test acc. |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in report["rows"]:
        a, b = r["famnn1"], r["famnn2"]
        lines.append(
            f"| {r['seed']} | {a['categories']} | {a['weights']} | {a['train_accuracy']:.3f} "
            f"| {a['test_accuracy']:.4f} | {b['categories']} | {b['weights']} | {b['train_accuracy']:.3f} "
            f"| {b['test_accuracy']:.4f} |"
        )
    return "\n".join(lines)


def _scenario_run(shared, job) -> dict:
    model, loaded, backend, noise = shared
    k, seed = job
    sc = loaded[k]
    ctrls = make_controllers(model, n=sc.n_vehicles, seed=seed, backend=backend, noise=noise)
    r = run_world(sc.world(ctrls), record=False)
    return {"outcomes": list(r.outcomes), "steps": int(r.steps.max())}


def scenario_study(
    model,
    *,
    scenarios=SC.BUILTIN,
    seeds: int,
    backend: str = "float",
    noise: str | None = None,
    cluster=None,
    progress: bool = True,
) -> dict:
    """Run each scenario for noise seeds ``0..seeds-1`` and count the outcomes (scenario_study.json).

    ``scenarios`` are names or .toml paths (:func:`famnn.sim.scenario.load`); every one is loaded,
    and the backend ("float" or "fixed") and noise checked, before the first run. Per scenario: the seeds in which every
    vehicle reached its target, the count of each vehicle outcome, and the median of the runs'
    lengths in steps. One job per run on ``cluster`` (:class:`famnn.sim.studies.jobs.Cluster`).
    """
    _check_seeds("scenario_study", seeds)
    if backend not in ("float", "fixed"):
        raise ValueError(f"scenario_study backend must be 'float' or 'fixed', not {backend!r}")
    noise_for(backend, noise)
    loaded = [SC.load(name, base=model.world_params()) for name in scenarios]
    jobs = [(k, seed) for k in range(len(loaded)) for seed in range(seeds)]
    runs = run_jobs(
        _scenario_run,
        jobs,
        cluster=cluster,
        desc="scenario runs",
        shared=(model, loaded, backend, noise),
        name=lambda j: f"{loaded[j[0]].name}, seed {j[1]}",
        progress=progress,
    )
    report = {"seeds": seeds, "backend": backend, "noise": noise, "scenarios": {}}
    for k, sc in enumerate(loaded):
        mine = runs[k * seeds : (k + 1) * seeds]
        outcomes = Counter(o for r in mine for o in r["outcomes"])
        report["scenarios"][sc.name] = {
            "vehicles": sc.n_vehicles,
            "seeds_all_reached": sum(all(o == "reached" for o in r["outcomes"]) for r in mine),
            "vehicle_outcomes": dict(outcomes),
            "steps_median": float(np.median([r["steps"] for r in mine])),
        }
    return report


def scenario_study_table(report: dict) -> str:
    """One line per scenario of a :func:`scenario_study`."""
    return "\n".join(
        f"{name:<12} all vehicles reached in {r['seeds_all_reached']}/{report['seeds']} seeds; "
        f"outcomes {r['vehicle_outcomes']}"
        for name, r in report["scenarios"].items()
    )


OUTCOME_NAMES = ("reached", "collision", "stopped", "timeout")


def _bench_world(shared, k) -> dict:
    model, seed, spec, params, backend = shared
    world = seed * 100_000 + k
    sc, L = random_world(world, spec=spec, params=params)
    ctrls = {
        "potential_field": [PotentialFieldController(step_m=params.step_m, rays_per_sensor=params.rays_per_sensor)]
    }
    if backend != "hdl":  # the hdl backend drives every world in one batch, in the main process
        ctrls = {"famnn": make_controllers(model, n=1, seed=world, backend=backend)} | ctrls
    out = {"scenario": sc} if backend == "hdl" else {}
    for name, c in ctrls.items():
        r = run_world(sc.world(c), record=False)
        out[name] = _world_row(world, r.outcomes[0], r.steps[0], r.path_length[0], L)
    return out


def _world_row(world, outcome, steps, path_length, shortest) -> dict:
    return {
        "world": world,
        "outcome": outcome,
        "steps": int(steps),
        "path_length_m": float(path_length),
        "shortest_m": shortest,
    }


def bench_worlds(
    model,
    *,
    n: int,
    seed: int = 0,
    spec: RandomWorldSpec | None = None,
    params=None,
    cluster=None,
    progress: bool = True,
    backend: str = "float",
    hdl=None,
):
    """Run FAMNN (on ``backend``) and the potential-field baseline on the same ``n`` random worlds.

    One job per world on ``cluster`` (:class:`famnn.sim.studies.jobs.Cluster`). The "hdl" backend
    needs ``hdl``, a session that steps a batch (:meth:`famnn.hw.hil.NativeHil.batch`): the jobs
    generate the worlds and run the baseline, then every world's FAMNN runs in one batch through
    the simulated hardware, world ``k`` with the noise its single run would have.
    """
    if backend not in ("float", "fixed", "hdl"):
        raise ValueError(f"bench_worlds backend must be one of float, fixed, hdl, not {backend!r}")
    if backend == "hdl" and not callable(getattr(hdl, "batch", None)):
        raise ValueError(
            f"bench_worlds runs the hdl backend as a batch of worlds: it needs a native session "
            f"(famnn.hw.hil.NativeHil, --hdl-sim native), not {type(hdl).__name__}"
        )
    spec = spec or RandomWorldSpec()
    params = params or model.world_params()
    runs = run_jobs(
        _bench_world,
        range(n),
        cluster=cluster,
        desc="random worlds",
        shared=(model, seed, spec, params, backend),
        name=lambda k: f"world {seed * 100_000 + k}",
        progress=progress,
    )
    if backend == "hdl":
        seeds = [r["potential_field"]["world"] for r in runs]
        b = hdl.batch([r.pop("scenario") for r in runs], seeds)
        b.run()
        for r, o, st, pl in zip(runs, b.outcomes(), b.steps_taken, b.path_length):
            r["famnn"] = _world_row(r["potential_field"]["world"], o, st, pl, r["potential_field"]["shortest_m"])
    per = {name: [r[name] for r in runs] for name in ("famnn", "potential_field")}
    report = {
        "n_worlds": n,
        "seed": seed,
        "backend": backend,
        "spec": {k: getattr(spec, k) for k in spec.__dataclass_fields__},
    }
    if backend == "hdl":
        report["hdl"] = hdl.stats()
    for name, rows in per.items():
        c = Counter(r["outcome"] for r in rows)
        ratios = [r["path_length_m"] / r["shortest_m"] for r in rows if r["outcome"] == "reached"]
        report[name] = {
            "rates": {o: c.get(o, 0) / n for o in OUTCOME_NAMES},
            "counts": {o: c.get(o, 0) for o in OUTCOME_NAMES},
            "path_ratio_median": float(np.median(ratios)) if ratios else None,
            "path_ratio_mean": float(np.mean(ratios)) if ratios else None,
            "path_ratio_p90": float(np.percentile(ratios, 90)) if ratios else None,
            "worlds": rows,
        }
    return report


def bench_worlds_table(report: dict) -> str:
    """Outcome rates and the median path ratio of each controller of a :func:`bench_worlds`."""
    lines = [f"{'controller':<16}" + "".join(f"{o:>11}" for o in OUTCOME_NAMES) + f"{'path/opt':>10}"]
    for name in ("famnn", "potential_field"):
        r = report[name]
        med = r["path_ratio_median"]
        lines.append(
            f"{name:<16}"
            + "".join(f"{100 * r['rates'][o]:>10.1f}%" for o in OUTCOME_NAMES)
            + (f"{med:>10.3f}" if med is not None else f"{'-':>10}")
        )
    return "\n".join(lines)


def labelled_vectors(model, *, n: int, seed: int) -> dict:
    """Navigation vectors with their true classes (:mod:`famnn.model.labels`): T from the target
    bearing, O from the readings."""
    obs = navigation_observations(model, n_steps=n, n_detected=n, seed=seed, params=model.world_params())
    mask = obstacle_label(obs["X_O"])
    det = learnable_obstacle(mask)  # FAMNN2 and NN2 see only these: the others are gated
    return {
        "famnn1": (obs["X_T"][:n], target_label(obs["bearing"][:n])),
        "famnn2": (obs["X_O"][det][:n], mask[det][:n]),
    }


def _worlds(params, seeds) -> list:
    return [random_world(k, params=params) for k in seeds]


def random_worlds(params, seeds, *, cluster=None, campaign: Campaign | None = None, progress: bool = False) -> list:
    """The random worlds of ``seeds`` (:func:`famnn.sim.randomworld.random_world`) with their shortest paths.

    Generated as jobs of :data:`WORLDS_PER_JOB` worlds, on ``cluster`` or on the open ``campaign``.
    """
    kw = dict(desc="random worlds", shared=params, chunk=WORLDS_PER_JOB, name=str, progress=progress)
    if campaign is not None:
        return campaign.run(_worlds, list(seeds), **kw)
    return run_jobs(_worlds, list(seeds), cluster=cluster, **kw)
