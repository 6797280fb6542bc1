"""Fixed against float: the same start, the same noise, measured (famnn compare, famnn sweep-bits)."""

from __future__ import annotations

import numpy as np
from tqdm import tqdm

from famnn.model.controller import float_decision
from famnn.model.core.fixedpoint import FixedSpec, Quantiser
from famnn.model.core.lfsr import LFSR
from famnn.model.fixed import FixedModel
from famnn.model.training import TrainingConfig, fixed_model_for, train, training_data
from famnn.sim import scenario as SC
from famnn.sim.run import TRACE_COLUMNS, fixed_controllers, make_controllers, run_world
from famnn.sim.studies.evaluate import navigation_observations

ACTION = TRACE_COLUMNS.index("action")
T_CLASS = TRACE_COLUMNS.index("t_class")
O_CLASS = TRACE_COLUMNS.index("o_class")
XT = slice(TRACE_COLUMNS.index("xt1"), TRACE_COLUMNS.index("xt5") + 1)
XO = slice(TRACE_COLUMNS.index("xo1"), TRACE_COLUMNS.index("xo5") + 1)
NOISE = slice(TRACE_COLUMNS.index("n1"), TRACE_COLUMNS.index("n5") + 1)


def compare_traces(ref, other, ref_rows, other_rows, *, label: str = "fixed") -> dict:
    """Step-by-step comparison of two runs of one scenario (``ref`` is the float run, ``other`` ``label``'s)."""
    a = {(r[0], r[1]): r for r in ref_rows}
    b = {(r[0], r[1]): r for r in other_rows}
    common = sorted(set(a) & set(b))
    same = [a[k][ACTION] == b[k][ACTION] for k in common]
    diverge = [k[0] for k, s in zip(common, same) if not s]
    n_veh = len(ref.paths)
    first_per_vehicle = []
    for v in range(n_veh):
        ks = [k[0] for k, s in zip(common, same) if k[1] == v and not s]
        first_per_vehicle.append(min(ks) if ks else None)
    gaps = []
    for p, q in zip(ref.paths, other.paths):
        k = min(len(p), len(q))
        gaps.append(float(np.max(np.linalg.norm(p[:k] - q[:k], axis=1))) if k else 0.0)
    return {
        "first_divergence_step": min(diverge) if diverge else None,
        "first_divergence_step_per_vehicle": first_per_vehicle,
        "identical_decision_share": float(np.mean(same)) if same else 1.0,
        "compared_steps": len(common),
        "outcomes": [{"vehicle": v, "float": ref.outcomes[v], label: other.outcomes[v]} for v in range(n_veh)],
        "max_position_gap": max(gaps) if gaps else 0.0,
        "max_position_gap_per_vehicle": gaps,
    }


def same_input_agreement(fixed: FixedModel, rows) -> dict:
    """Decide with the fixed model on exactly the float trace's inputs and noise, and compare.

    This isolates quantisation from trajectory divergence: every float step is
    replayed through the integer model.
    """
    if not rows:
        return {"t_class": 1.0, "o_class": 1.0, "action": 1.0, "steps": 0}
    R = np.array(rows, dtype=object)
    q = Quantiser(fixed.spec)
    xt = q(np.array(R[:, XT], dtype=float))
    xo = q(np.array(R[:, XO], dtype=float))
    n_int = np.rint(np.array(R[:, NOISE], dtype=float) * fixed.spec.noise_max).astype(np.int64)
    r = fixed.decide_codes(xt, xo, n_int)
    return {
        "t_class": float(np.mean(r.t_class == R[:, T_CLASS].astype(int))),
        "o_class": float(np.mean(r.o_class == R[:, O_CLASS].astype(int))),
        "action": float(np.mean(r.action == R[:, ACTION].astype(int))),
        "steps": len(rows),
    }


def compare_scenario(
    model, scenario, *, seed: int, spec: FixedSpec, source: str = "quantised", backend: str = "fixed", hdl=None
):
    """Run float (LFSR noise) and ``backend`` (fixed, or hdl on the open session ``hdl``) from the same
    start with the same noise. The report's figures mean the same for either backend."""
    if backend not in ("fixed", "hdl"):
        raise ValueError(f"compare float against 'fixed' or 'hdl', not {backend!r}")
    fixed = hdl.fixed if backend == "hdl" else fixed_model_for(model, spec=spec, source=source)
    kw = dict(n=scenario.n_vehicles, seed=seed, noise="lfsr", spec=fixed.spec, fixed_source=source)
    ref = run_world(scenario.world(make_controllers(model, backend="float", **kw)))
    fix = run_world(scenario.world(make_controllers(model, backend=backend, hdl=hdl, **kw)))
    report = {"scenario": scenario.name, "seed": seed, **compare_traces(ref, fix, ref.rows, fix.rows, label=backend)}
    report["backend"] = backend
    report["same_input_agreement"] = same_input_agreement(fixed, ref.rows)
    report["spec"] = fixed.spec.describe()
    report["fixed_source"] = source
    if hdl is not None:
        report["hdl"] = hdl.stats()
    return ref, fix, report


def hdl_lines(stats: dict, *, waveform=None) -> list[str]:
    """What a run on the hdl backend reports: its simulator, P, cycles and speed, and the waveform file."""
    lines = [
        f"hdl ({stats['simulator']}, P={stats['parallel']}): {stats['decisions']} decisions, "
        f"{stats['cycles_per_decision']:.1f} cycles each, {stats['decisions_per_s']:.0f} decisions/s"
    ]
    if waveform:
        lines.append(f"waveform: {waveform} (markers: world_step, vehicle)")
    return lines


def compare_table(report: dict, *, waveform=None) -> str:
    """The summary of a :func:`compare_scenario` report: divergence, agreement, hdl speed, outcomes.

    ``waveform``: the waveform file of an hdl run, named after its speed.
    """
    label = report["backend"]
    sia = report["same_input_agreement"]
    lines = [
        f"first divergence step: {report['first_divergence_step']}; identical decisions: "
        f"{100 * report['identical_decision_share']:.2f} % of {report['compared_steps']} steps; "
        f"max position gap {report['max_position_gap']:.3f} m",
        f"on the float trace's own inputs: decisions {100 * sia['action']:.2f} %, "
        f"T {100 * sia['t_class']:.2f} %, O {100 * sia['o_class']:.2f} %",
    ]
    if "hdl" in report:
        lines += hdl_lines(report["hdl"], waveform=waveform)
    lines += [f"Veh{o['vehicle'] + 1}: float {o['float']}, {label} {o[label]}" for o in report["outcomes"]]
    return "\n".join(lines)


def float_decisions(model, X_T, X_O, noise):
    """The float model's classes and decisions on arrays, with given noise (n, 5) floats."""
    d = float_decision(model, X_T, X_O, noise)
    return d.t_class, d.o_class, d.action


def decision_agreement(model, widths, *, n_vectors: int, seed: int = 0, params=None, progress=False) -> dict:
    """Decision agreement of the quantised model with float, per width, on navigation vectors."""
    obs = navigation_observations(model, n_steps=n_vectors, seed=seed, params=params, progress=progress)
    X_T, X_O = obs["X_T"][:n_vectors], obs["X_O"][:n_vectors]
    base = FixedSpec()
    n_int = LFSR(seed=0xACE1, bits=base.noise_bits).draw_ints(len(X_T)) + 1
    _, _, fa = float_decisions(model, X_T, X_O, n_int / float(base.noise_max))
    out = {}
    for n in widths:
        spec = FixedSpec(n=n, weight_frac=base.weight_frac, noise_bits=base.noise_bits)
        q = Quantiser(spec)
        r = FixedModel.quantised(model, spec).decide_codes(q(X_T), q(X_O), n_int)
        out[n] = float(np.mean(r.action == fa))
    return out


def sweep_bits(
    model,
    *,
    widths,
    n_vectors: int = 100_000,
    scenario_seeds: int = 5,
    sources=("quantised", "trained"),
    seed: int = 0,
    train_seeds: int = 0,
    progress: bool = True,
) -> dict:
    """Agreement with float, scenario outcomes and memory for each input width ``n``.

    With ``train_seeds = K > 0`` it also measures the decision agreement of
    models trained with seeds 0..K-1 (same configuration), and names the
    smallest ``n`` that reaches 99.9 % for all of them.
    """
    obs = navigation_observations(
        model, n_steps=n_vectors, seed=seed, params=model.world_params(), progress=progress, desc="navigation vectors"
    )
    X_T, X_O = obs["X_T"][:n_vectors], obs["X_O"][:n_vectors]
    data = training_data(model) if "trained" in sources else None
    world = model.world_params()
    scenarios = [SC.load(name, base=world) for name in SC.BUILTIN]
    rows = []
    base = FixedSpec()
    lfsr = LFSR(seed=0xACE1, bits=base.noise_bits)
    n_int = lfsr.draw_ints(len(X_T)) + 1
    ft, fo, fa = float_decisions(model, X_T, X_O, n_int / float(base.noise_max))
    for n in tqdm(widths, desc="widths", disable=not progress):
        spec = FixedSpec(n=n, weight_frac=base.weight_frac, noise_bits=base.noise_bits)
        q = Quantiser(spec)
        xt, xo = q(X_T), q(X_O)
        for source in sources:
            fixed = (
                FixedModel.quantised(model, spec) if source == "quantised" else FixedModel.trained(model, data, spec)
            )
            r = fixed.decide_codes(xt, xo, n_int)
            scen = {}
            for sc in scenarios:
                ok = 0
                for s in range(scenario_seeds):
                    res = run_world(sc.world(fixed_controllers(fixed, n=sc.n_vehicles, seed=s)), record=False)
                    ok += all(o == "reached" for o in res.outcomes)
                scen[sc.name] = ok
            rows.append(
                {
                    "n": n,
                    "source": source,
                    "t_agreement": float(np.mean(r.t_class == ft)),
                    "o_agreement": float(np.mean(r.o_class == fo)),
                    "decision_agreement": float(np.mean(r.action == fa)),
                    "famnn1_categories": fixed.famnn1.n_categories,
                    "famnn2_categories": fixed.famnn2.n_categories,
                    "scenarios_all_reached": scen,
                    "scenario_seeds": scenario_seeds,
                    "memory_bits": fixed.memory_bits(),
                }
            )
    best = {}
    for source in sources:
        ok = [r["n"] for r in rows if r["source"] == source and r["decision_agreement"] >= 0.999]
        best[source] = min(ok) if ok else None
    report = {
        "n_vectors": int(len(X_T)),
        "worlds": obs["worlds"],
        "noise_bits": base.noise_bits,
        "weight_frac": base.weight_frac,
        "rows": rows,
        "smallest_n_at_999": best,
    }
    if train_seeds:
        cfg = dict(model.meta["training"])
        cfg.pop("nn3_schedule")
        cfg["obstacle_radius_m"] = tuple(cfg["obstacle_radius_m"])
        per_seed = {}
        for ts in tqdm(range(train_seeds), desc="training seeds", disable=not progress):
            m, _ = train(seed=ts, config=TrainingConfig(**cfg), world_params=world)
            per_seed[ts] = decision_agreement(m, widths, n_vectors=n_vectors, seed=ts, params=world)
        ok = [n for n in widths if all(per_seed[ts][n] >= 0.999 for ts in per_seed)]
        report["training_seeds"] = {
            "decision_agreement": per_seed,
            "smallest_n_at_999_for_all": min(ok) if ok else None,
        }
    return report


def sweep_bits_table(report: dict) -> str:
    """The table of a :func:`sweep_bits` report: agreement, memory and scenarios per width and source."""
    lines = [f"{'n':>3} {'source':<10} {'T agree':>9} {'O agree':>9} {'decisions':>10} {'memory bits':>12}  scenarios"]
    for r in report["rows"]:
        lines.append(
            f"{r['n']:>3} {r['source']:<10} {100 * r['t_agreement']:>8.3f}% {100 * r['o_agreement']:>8.3f}% "
            f"{100 * r['decision_agreement']:>9.3f}% {r['memory_bits']['total']:>12}  {r['scenarios_all_reached']}"
        )
    lines.append(f"smallest n with decision agreement >= 99.9 %: {report['smallest_n_at_999']}")
    if "training_seeds" in report:
        ts = report["training_seeds"]
        for seed, row in ts["decision_agreement"].items():
            lines.append(f"training seed {seed}: " + ", ".join(f"n={n}: {100 * a:.3f}%" for n, a in row.items()))
        lines.append(f"smallest n at 99.9 % for every training seed: {ts['smallest_n_at_999_for_all']}")
    return "\n".join(lines)
