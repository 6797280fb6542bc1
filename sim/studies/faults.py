"""The fault-injection campaign (``famnn faults``): recognition and navigation under faults.

Every fault is run on the fixed-point backend, the model the hardware implements. The
reference is the same campaign without a fault. For each fault it measures:

* recognition, on navigation vectors recorded without faults
  (:func:`famnn.sim.studies.evaluate.navigation_observations`): the accuracy of FAMNN1
  against the true target sector, of the gated FAMNN2 class against what a fault-free sensor
  detects, and the share of decisions equal to the fault-free ones (same LFSR noise);
* navigation: the outcome rates on the first ``n_worlds`` random worlds, and the share of
  runs of the four scenarios (``scenario_seeds`` noise seeds each) in which every vehicle reached
  its target.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import asdict, replace

import numpy as np
from tqdm import tqdm

from famnn.model.core import situations as S
from famnn.model.core.fixedpoint import Quantiser
from famnn.model.core.lfsr import LFSR
from famnn.model.faults import BitFlips, CategoryLost, Dropout, Fault, ReadingNoise, SensorStuck
from famnn.model.training import fixed_model_for
from famnn.sim import scenario as SC
from famnn.sim.randomworld import random_world
from famnn.sim.run import fixed_controllers, run_world, vehicle_seeds
from famnn.sim.studies.evaluate import OUTCOME_NAMES, navigation_observations


class FaultyController:
    """Wraps a controller: the sensors it is given go through ``fault.observe`` first."""

    def __init__(self, inner, fault: Fault, *, seed: int):
        self.inner, self.fault = inner, fault
        self.rng = np.random.default_rng(seed)

    def decide(self, obs):
        x_t, x_o = self.fault.observe(obs.x_t, obs.x_o, self.rng)
        return self.inner.decide(replace(obs, x_t=x_t, x_o=x_o))


KINDS = (SensorStuck, Dropout, ReadingNoise, CategoryLost, BitFlips)


def default_faults(fixed, *, detected_reading_max: float, flip_draws: int = 3, kinds=None) -> list[Fault]:
    """The campaign's faults: every kind of the issue, at a few strengths.

    ``kinds``: names of the kinds of fault to keep (of :data:`KINDS`), or None for all; the
    fault-free reference is always the first.
    """
    names = [k.__name__ for k in KINDS]
    if kinds is not None:
        bad = [k for k in kinds if k not in names]
        if bad:
            raise ValueError(f"fault kinds must be among {', '.join(names)}, not {', '.join(map(repr, bad))}")
    faults: list[Fault] = [Fault()]
    for k in range(S.N_ACTIONS):
        faults.append(SensorStuck(name=f"US{k + 1} stuck at free", sensor=k, value=1.0))
        faults.append(SensorStuck(name=f"US{k + 1} stuck at zero", sensor=k, value=0.0))
    for p in (0.05, 0.2):
        faults.append(Dropout(name=f"dropout p={p}", p=p))
    for sigma in (0.02, 0.1):
        faults.append(ReadingNoise(name=f"noise sigma={sigma}", sigma=sigma, detected_reading_max=detected_reading_max))
    for net, model_net in ((1, fixed.famnn1), (2, fixed.famnn2)):
        for j in range(model_net.n_categories):
            faults.append(CategoryLost(name=f"FAMNN{net} category {j} lost", network=net, category=j))
    for k in (1, 8, 32):
        for d in range(flip_draws):
            faults.append(BitFlips(name=f"{k} bit flip{'s' if k > 1 else ''} #{d}", k=k, seed=1000 * k + d))
    if kinds is not None:
        faults = [faults[0]] + [f for f in faults[1:] if _kind(f) in kinds]
    return faults


def _kind(f: Fault) -> str:
    return type(f).__name__


def recognition(fixed, fault: Fault, X_T, X_O, y_T, y_O, noise_int, ref_action, *, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    x_t, x_o = fault.observe(X_T, X_O, rng)
    q = Quantiser(fixed.spec)
    r = fault.model(fixed).decide_codes(q(x_t), q(x_o), noise_int)
    return {
        "t_accuracy": float(np.mean(r.t_class == y_T)),
        "o_accuracy": float(np.mean(r.o_class == y_O)),
        "decision_agreement": float(np.mean(r.action == ref_action)),
        "saturated": q.saturated,
    }


def navigation(fixed, fault: Fault, *, n_worlds: int, scenarios, scenario_seeds: int, params) -> dict:
    faulty = fault.model(fixed)

    def controllers(n, seed):
        inner = fixed_controllers(faulty, n=n, seed=seed)
        return [FaultyController(c, fault, seed=s) for c, s in zip(inner, vehicle_seeds(seed, n))]

    counts = Counter()
    for k in range(n_worlds):
        sc, _ = random_world(k, params=params)
        counts.update(run_world(sc.world(controllers(1, k)), record=False).outcomes)
    ok = total = 0
    for sc in scenarios:
        for s in range(scenario_seeds):
            r = run_world(sc.world(controllers(sc.n_vehicles, s)), record=False)
            ok += all(o == "reached" for o in r.outcomes)
            total += 1
    return {
        "random_worlds": {o: counts.get(o, 0) / max(n_worlds, 1) for o in OUTCOME_NAMES},
        "scenarios_all_reached": ok / max(total, 1),
    }


def campaign(
    model,
    *,
    faults=None,
    n_vectors: int = 20_000,
    n_worlds: int = 20,
    scenario_seeds: int = 2,
    source: str = "quantised",
    progress: bool = True,
) -> dict:
    """Run every fault; return the JSON report."""
    params = model.world_params()
    fixed = fixed_model_for(model, source=source)
    faults = faults if faults is not None else default_faults(fixed, detected_reading_max=params.detected_reading_max)
    obs = navigation_observations(
        model, n_steps=n_vectors, seed=3, params=params, progress=progress, desc="fault-free vectors"
    )
    X_T, X_O = obs["X_T"][:n_vectors], obs["X_O"][:n_vectors]
    y_T = S.target_class(obs["bearing"][:n_vectors])
    y_O = S.blocked_mask(X_O < 1.0)
    noise_int = LFSR(seed=0xACE1, bits=fixed.spec.noise_bits).draw_ints(len(X_T)) + 1
    q = Quantiser(fixed.spec)
    ref_action = fixed.decide_codes(q(X_T), q(X_O), noise_int).action
    scenarios = [SC.load(name, base=params) for name in SC.BUILTIN]
    rows = []
    for i, f in enumerate(tqdm(faults, desc="faults", disable=not progress)):
        row = {"name": f.name, "kind": _kind(f), "params": {k: v for k, v in asdict(f).items() if k != "name"}}
        row["recognition"] = recognition(fixed, f, X_T, X_O, y_T, y_O, noise_int, ref_action, seed=i)
        row["navigation"] = navigation(
            fixed, f, n_worlds=n_worlds, scenarios=scenarios, scenario_seeds=scenario_seeds, params=params
        )
        rows.append(row)
    base = rows[0] if rows and rows[0]["kind"] == "Fault" else None
    if base:
        for row in rows:
            row["delta"] = {
                "reached": row["navigation"]["random_worlds"]["reached"]
                - base["navigation"]["random_worlds"]["reached"],
                "collision": row["navigation"]["random_worlds"]["collision"]
                - base["navigation"]["random_worlds"]["collision"],
                "o_accuracy": row["recognition"]["o_accuracy"] - base["recognition"]["o_accuracy"],
                "t_accuracy": row["recognition"]["t_accuracy"] - base["recognition"]["t_accuracy"],
            }
    return {
        "n_vectors": int(len(X_T)),
        "n_worlds": n_worlds,
        "scenario_seeds": scenario_seeds,
        "backend": "fixed",
        "spec": fixed.spec.describe()["chosen"],
        "faults": rows,
        "summary": summarise(rows),
    }


def summarise(rows) -> dict:
    """Per kind of fault: the worst and the median reached rate and O accuracy."""
    out = {}
    for kind in dict.fromkeys(r["kind"] for r in rows):
        sel = [r for r in rows if r["kind"] == kind]
        reached = [r["navigation"]["random_worlds"]["reached"] for r in sel]
        coll = [r["navigation"]["random_worlds"]["collision"] for r in sel]
        oacc = [r["recognition"]["o_accuracy"] for r in sel]
        tacc = [r["recognition"]["t_accuracy"] for r in sel]
        out[kind] = {
            "count": len(sel),
            "reached_min": min(reached),
            "reached_median": float(np.median(reached)),
            "collision_max": max(coll),
            "o_accuracy_min": min(oacc),
            "t_accuracy_min": min(tacc),
            "scenarios_all_reached_min": min(r["navigation"]["scenarios_all_reached"] for r in sel),
        }
    return out


def faults_table(report: dict) -> str:
    """Per kind of fault of a :func:`campaign`: the worst and the median reached rate, the worst collision
    rate and the worst O accuracy."""
    lines = [f"{'kind':<14} {'faults':>6} {'reached min':>12} {'median':>8} {'collision max':>14} {'O acc min':>10}"]
    for kind, v in report["summary"].items():
        lines.append(
            f"{kind:<14} {v['count']:>6} {100 * v['reached_min']:>11.1f}% {100 * v['reached_median']:>7.1f}% "
            f"{100 * v['collision_max']:>13.1f}% {100 * v['o_accuracy_min']:>9.2f}%"
        )
    return "\n".join(lines)
