"""Measuring the classifiers and the navigation (train_report.json, bench-worlds).

Test situations come from navigation itself: the trained controller drives
seeded random worlds (:mod:`sim.randomworld`, seeds from ``10**6`` up, apart
from the benchmark's), and every vehicle-step gives one X_T with the class of
the true target bearing, and, where some but not all cones detect something,
one X_O with the class of what the sensors detect. So the test distribution is
the one the sensors produce during navigation, including the range gate.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
from tqdm import tqdm

from model import situations as S
from model.training import famnn1_training_set, famnn2_training_set
from sim.baseline import PotentialFieldController
from sim.randomworld import RandomWorldSpec, random_world
from sim.run import make_controllers, run_world

TEST_SEED_BASE = 10**6


def navigation_samples(model, *, n_t: int, n_o: int, seed: int = 0, params=None, progress: bool = False):
    """Draw ``n_t`` (X_T, T) and ``n_o`` (X_O, O) pairs from navigation in random worlds."""
    xt, bt, xo = [], [], []
    have_t = have_o = 0
    k = 0
    bar = tqdm(total=n_t + n_o, desc="navigation samples", disable=not progress, leave=False)
    while have_t < n_t or have_o < n_o:
        sc, _ = random_world(TEST_SEED_BASE + 1000 * seed + k, params=params)
        k += 1
        world = sc.world(make_controllers(model, n=sc.n_vehicles, seed=TEST_SEED_BASE + k))
        while not world.done():
            act, obs, _ = world.step()
            if obs is None:
                break
            xt.append(obs.x_t)
            bt.append(obs.target_bearing_deg)
            m = S.blocked_mask(obs.x_o < 1.0)
            keep = (m > 0) & (m < S.ALL_BLOCKED)
            xo.append(obs.x_o[keep])
            new_t, new_o = len(obs.x_t), int(keep.sum())
            bar.update(min(new_t, max(n_t - have_t, 0)) + min(new_o, max(n_o - have_o, 0)))
            have_t += new_t
            have_o += new_o
    bar.close()
    X_T = np.concatenate(xt)[:n_t]
    bearing = np.concatenate(bt)[:n_t]
    X_O = np.concatenate(xo)[:n_o]
    return {
        "X_T": X_T,
        "y_T": S.target_class(bearing),
        "bearing": bearing,
        "X_O": X_O,
        "y_O": S.blocked_mask(X_O < 1.0),
        "worlds": k,
    }


def classifier_report(model, data, *, n_test: int = 10_000, seed: int = 0, progress: bool = False) -> dict:
    """The figures of train_report.json for FAMNN1 and FAMNN2."""
    samples = navigation_samples(model, n_t=n_test, n_o=n_test, seed=seed, params=_params(model), progress=progress)
    rng = np.random.default_rng(TEST_SEED_BASE + seed)
    X1u, y1u, _ = famnn1_training_set(rng, n=n_test, arena_m=model.meta.get("training", {}).get("arena_m", 20.0))
    cfg = model.meta.get("training", {})
    # Drawing FAMNN2 configurations is rejection sampling (some classes are
    # rarely seen by exactly their cones), so this secondary set is smaller.
    X2u, y2u = famnn2_training_set(
        rng,
        n=min(n_test, 2000),
        world_params=_params(model),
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
            "test_source": "navigation in random worlds (sim.evaluate.navigation_samples)",
            "test_unfamiliar_share": float(np.mean(pe.unfamiliar)),
            f"test_accuracy_{alt}": net.score(Xalt, yalt),
        }
    out["test_worlds"] = samples["worlds"]
    return out


def _params(model):
    from sim.world import WorldParams

    w = model.meta.get("world")
    return WorldParams(**w) if w else WorldParams()


OUTCOME_NAMES = ("reached", "collision", "stopped", "timeout")


def bench_worlds(
    model, *, n: int, seed: int = 0, spec: RandomWorldSpec | None = None, params=None, progress: bool = True
):
    """Run FAMNN (float) and the potential-field baseline on the same ``n`` random worlds."""
    spec = spec or RandomWorldSpec()
    params = params or _params(model)
    per = {"famnn": [], "potential_field": []}
    for k in tqdm(range(n), desc="random worlds", disable=not progress):
        sc, L = random_world(seed * 100_000 + k, spec=spec, params=params)
        ctrls = {
            "famnn": make_controllers(model, n=1, seed=seed * 100_000 + k),
            "potential_field": [PotentialFieldController(step_m=params.step_m, rays_per_sensor=params.rays_per_sensor)],
        }
        for name, c in ctrls.items():
            r = run_world(sc.world(c), record=False)
            per[name].append(
                {
                    "world": seed * 100_000 + k,
                    "outcome": r.outcomes[0],
                    "steps": int(r.steps[0]),
                    "path_length_m": float(r.path_length[0]),
                    "shortest_m": L,
                }
            )
    report = {"n_worlds": n, "seed": seed, "spec": {k: getattr(spec, k) for k in spec.__dataclass_fields__}}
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
