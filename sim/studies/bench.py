"""Benchmarks (famnn bench): SFAM throughput, navigation speed, hardware-simulation speed.

Every figure is the median of ``repeats`` runs measured side by side in one
process, with the spread (min, max). These are measurements, not tests: the
machines are shared and noisy, so compare ratios within one report.
"""

from __future__ import annotations

import math
import time
from collections import Counter

import numpy as np
from tqdm import tqdm

from famnn.hw import cosim, native
from famnn.hw.hil import AmaranthHil, CocotbHil, NativeHil
from famnn.hw.pipeline import parallel_lanes
from famnn.hw.reference import expected_rows
from famnn.hw.top import check_capacity
from famnn.model.core.fixedpoint import Quantiser
from famnn.model.fixed import IntSFAM
from famnn.sim.baseline import PotentialFieldController
from famnn.sim.batch import BatchWorld, famnn_batch
from famnn.sim.run import make_controllers, run_world
from famnn.sim.studies.evaluate import labelled_vectors, navigation_observations, random_worlds
from famnn.sim.studies.jobs import Campaign
from famnn.sim.studies.sfam_speed import bench_sfam


def timed(fn, repeats: int) -> dict:
    """Run ``fn() -> work units`` ``repeats`` times: median, min and max of units per second."""
    rates, secs, cpu = [], [], []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        units = fn()
        dt = time.perf_counter() - t
        cpu.append(units / max(time.process_time() - c, 1e-9))
        rates.append(units / dt)
        secs.append(dt)
    return {
        "per_s": float(np.median(rates)),
        "per_cpu_s": float(np.median(cpu)),
        "min_per_s": float(np.min(rates)),
        "max_per_s": float(np.max(rates)),
        "median_s": float(np.median(secs)),
        "units": units,
        "repeats": repeats,
    }


def sfam_throughput(model, data, *, n_vectors: int, repeats: int, seed: int = 0, big=None) -> dict:
    """Training and prediction, on the paper's sets and on ``n_vectors`` labelled navigation vectors.

    The navigation vectors carry the classes of the training rules (T from the target bearing,
    O from the readings); FAMNN2's are the vectors with some but not all cones blocked, the only
    ones it sees in the controller.
    """
    fixed = model.fixed["quantised"]
    q = Quantiser(fixed.spec)
    big = big if big is not None else labelled_vectors(model, n=n_vectors, seed=seed)
    out = {}
    for key in ("famnn1", "famnn2"):
        net, X, y = getattr(model, key), *data[key]
        inet = getattr(fixed, key)

        def train_float(net=net, X=X, y=y):
            type(net)(rho=net.rho, alpha=net.alpha, beta=net.beta, epsilon=net.epsilon).fit(X, y)
            return len(X)

        def train_fixed(net=net, X=X, y=y):
            IntSFAM(spec=fixed.spec, rho=net.rho, epsilon=net.epsilon).fit(q(X), y)
            return len(X)

        Xb, yb = big[key]
        Xbq = q(Xb)
        grown = {}

        def train_float_big(net=net, Xb=Xb, yb=yb, grown=grown):
            grown["float"] = type(net)(rho=net.rho, alpha=net.alpha, beta=net.beta, epsilon=net.epsilon).fit(Xb, yb)
            return len(Xb)

        def train_fixed_big(net=net, Xbq=Xbq, yb=yb, grown=grown):
            grown["fixed"] = IntSFAM(spec=fixed.spec, rho=net.rho, epsilon=net.epsilon).fit(Xbq, yb)
            return len(Xbq)

        out[key] = {
            "training_set": len(X),
            "categories": net.n_categories,
            "train_float_samples": timed(train_float, repeats),
            "train_fixed_samples": timed(train_fixed, repeats),
            "train_float_vectors": timed(train_float_big, repeats),
            "train_fixed_vectors": timed(train_fixed_big, repeats),
            "categories_after_vectors": {k: v.n_categories for k, v in grown.items()},
            "predict_float_paper_set": timed(lambda net=net, X=X: len(net.predict(X)), repeats),
            "predict_fixed_paper_set": timed(lambda inet=inet, X=X: len(inet.predict(q(X))), repeats),
            "predict_float_vectors": timed(lambda net=net, Xb=Xb: len(net.predict(Xb)), repeats),
            "predict_fixed_vectors": timed(lambda inet=inet, Xbq=Xbq: len(inet.predict(Xbq)), repeats),
            "vectors": len(Xb),
        }
    return out


BATCH_THREADS = 2  # the batched figures' threads (famnn_batch threads=): one per core of the 2-core machine


def navigation_speed(
    model, *, single_worlds: int, batch_worlds: int, batch_steps: int, repeats: int, campaign: Campaign
) -> dict:
    """Vehicle-steps per second: one world at a time in a Python loop, and many worlds advanced together.

    The worlds are generated on the open ``campaign``'s cluster, outside the timed runs. The
    batched figures step the worlds on :data:`BATCH_THREADS` threads (``famnn_batch(threads=)``,
    the set-up included); ``*_one_thread`` are the same runs on one thread, timed beside them.
    """
    params = model.world_params()
    worlds = random_worlds(params, range(max(single_worlds, batch_worlds)), campaign=campaign)
    scs = [w[0] for w in worlds]

    def single():
        steps = 0
        for k, sc in enumerate(scs[:single_worlds]):
            r = run_world(sc.world(make_controllers(model, n=1, seed=k, noise="lfsr")), record=False)
            steps += int(r.steps.sum())
        return steps

    def batched(threads):
        return famnn_batch(model, scs[:batch_worlds], range(batch_worlds), threads=threads).run(steps=batch_steps)

    def batched_to_the_end(threads):
        return famnn_batch(model, scs[:batch_worlds], range(batch_worlds), threads=threads).run()

    out = {"single": {**timed(single, repeats), "worlds": single_worlds}}
    for name, fn, extra in (
        ("batched", batched, {"steps": batch_steps}),
        ("batched_to_the_end", batched_to_the_end, {}),
    ):
        for threads, key in ((BATCH_THREADS, name), (1, f"{name}_one_thread")):
            out[key] = {
                **timed(lambda fn=fn, threads=threads: fn(threads), repeats),
                "threads": threads,
                "worlds": batch_worlds,
                **extra,
            }
    return out


def random_world_benchmark(model, *, n: int, campaign: Campaign, hdl: NativeHil | None = None) -> dict:
    """The random-world benchmark (FAMNN and the potential field) over ``n`` worlds, batched; timed parts.

    The worlds are generated on the open ``campaign``'s cluster (``generate_worlds`` times that).
    With ``hdl`` (a :class:`~famnn.hw.hil.NativeHil`), FAMNN also runs on the native HDL, batched
    (``hdl_native``): its seconds, the benchmark's total with it in FAMNN's place, and whether every
    world's outcome, steps and path length equal the fixed backend's batch (run too, untimed).
    """
    params = model.world_params()
    t0 = time.perf_counter()
    worlds = random_worlds(params, range(n), campaign=campaign)
    t1 = time.perf_counter()
    scs = [w[0] for w in worlds]
    fam = famnn_batch(model, scs, range(n))
    fam_steps = fam.run()
    t2 = time.perf_counter()
    apf = BatchWorld(scs, PotentialFieldController(step_m=params.step_m, rays_per_sensor=params.rays_per_sensor))
    apf_steps = apf.run()
    t3 = time.perf_counter()
    out = {
        "worlds": n,
        "seconds": {"generate_worlds": t1 - t0, "famnn": t2 - t1, "potential_field": t3 - t2, "total": t3 - t0},
        "vehicle_steps": {"famnn": fam_steps, "potential_field": apf_steps},
        "outcomes": {"famnn": dict(Counter(fam.outcomes())), "potential_field": dict(Counter(apf.outcomes()))},
        "noise": "lfsr (batched worlds give each world the LFSR stream a single run with noise='lfsr' gives it)",
    }
    if hdl is not None:
        h = out["hdl_native"] = hdl_world_benchmark(model, scs, hdl)
        h["total_s"] = (t1 - t0) + h["seconds"] + (t3 - t2)  # generation + FAMNN on the HDL + potential field
    return out


def hdl_world_benchmark(model, scenarios, hdl: NativeHil) -> dict:
    """FAMNN on the native HDL over the batch of ``scenarios`` (world ``k`` seeded ``k``), timed, and checked
    world by world against the fixed backend's batch (outcome, steps, path length: equal, not close)."""
    n = len(scenarios)
    d0, c0 = hdl.decisions, hdl.cycles
    t = time.perf_counter()
    b = hdl.batch(scenarios, range(n))
    steps = b.run()
    secs = time.perf_counter() - t
    f = famnn_batch(model, scenarios, range(n), backend="fixed")
    f.run()
    same = (
        b.outcomes() == f.outcomes()
        and np.array_equal(b.steps_taken, f.steps_taken)
        and np.array_equal(b.path_length, f.path_length)
    )
    return {
        "parallel": hdl.parallel,
        "seconds": secs,
        "vehicle_steps": steps,
        "decisions": hdl.decisions - d0,
        "cycles": hdl.cycles - c0,
        "outcomes": dict(Counter(b.outcomes())),
        "identical_to_fixed": bool(same),
    }


def hardware_simulation(model, *, decisions: int, repeats: int, parallel=(1, 4), verilator: bool = True) -> dict:
    """Decisions and clock cycles per second of hardware in the loop, per simulator and P."""
    fixed = model.fixed["quantised"]
    q = Quantiser(fixed.spec)
    obs = navigation_observations(model, n_steps=decisions, seed=3, params=model.world_params())
    XT, XO = q(obs["X_T"][:decisions]), q(obs["X_O"][:decisions])
    out = []
    sims = ["amaranth"] + (["verilator"] if verilator and not cosim.unavailable("verilator") else [])
    for sim in sims:
        for P in parallel:
            t = time.perf_counter()
            s = AmaranthHil(fixed, parallel=P) if sim == "amaranth" else CocotbHil(fixed, parallel=P, simulator=sim)
            setup = time.perf_counter() - t
            with s:
                state = 0xACE1

                def one_at_a_time(s=s):
                    nonlocal state
                    for k in range(len(XT)):
                        _, state, _ = s.decide(XT[k : k + 1], XO[k : k + 1], state)
                    return len(XT)

                def streamed(s=s):
                    s.decide(XT, XO, 0xACE1)
                    return len(XT)

                hil = timed(one_at_a_time, repeats)
                cyc = s.stats()["cycles_per_decision"]
                stream = timed(streamed, repeats)
                _, _, stream_cycles = s.decide(XT, XO, 0xACE1)
                # Clock cycles simulated per second while streaming: the cycles of one streamed batch,
                # from the first accept to the last output, at the measured median rate.
                stream["cycles"] = stream_cycles
                stream["cycles_per_s"] = stream_cycles * stream["per_s"] / len(XT)
            out.append(
                {
                    "simulator": sim,
                    "parallel": P,
                    "setup_s": setup,
                    "cycles_per_decision_in_the_loop": cyc,
                    "hil_decisions": hil,
                    "streamed_decisions": stream,
                    "interval_cycles": _interval(fixed, P),
                }
            )
    return {"runs": out, "decisions": decisions}


def native_speed(model, *, decisions: int, repeats: int, parallel=("all", 1), root="build/hil") -> dict:
    """The native harness: streamed decisions per second (wall and per CPU second) at each P, medians.

    ``decisions`` recorded navigation observations are streamed in one call, from one LFSR state
    (``streamed``), and as one decision per vehicle, each from its own state (``vehicles``, the batch's
    pattern); one at a time (``one_at_a_time``, the single world's pattern, 1/20 of them). The rows are
    checked against the fixed model (``equal_to_fixed``). The library is built first if need be (not timed).
    """
    fixed = model.fixed["quantised"]
    q = Quantiser(fixed.spec)
    obs = navigation_observations(model, n_steps=decisions, seed=3, params=model.world_params())
    XT, XO = q(obs["X_T"][:decisions]), q(obs["X_O"][:decisions])
    states = np.random.default_rng(5).integers(1, 1 << 16, len(XT))
    few = max(len(XT) // 20, 1)
    out = {}
    for P in parallel:
        t = time.perf_counter()
        with NativeHil(fixed, parallel=P, root=root) as s:
            setup = time.perf_counter() - t
            rows, _, cycles = s.decide(XT, XO, 0xACE1)

            def one_at_a_time(s=s):
                state = 0xACE1
                for k in range(few):
                    _, state, _ = s.decide(XT[k : k + 1], XO[k : k + 1], state)
                return few

            stream = timed(lambda s=s: len(s.decide(XT, XO, 0xACE1)[0]), repeats)
            out[f"P{P}"] = {
                "parallel": P,
                "setup_s": setup,
                "streamed": stream | {"cycles": cycles, "cycles_per_s": cycles * stream["per_s"] / len(XT)},
                "vehicles": timed(lambda s=s: len(s.decide_vehicles(XT, XO, states)[0]), repeats),
                "one_at_a_time": timed(one_at_a_time, repeats),
                "equal_to_fixed": bool(np.array_equal(rows, expected_rows(fixed, XT, XO, 0xACE1))),
            }
    first = out[f"P{parallel[0]}"]
    return {
        "decisions_per_s": first["streamed"]["per_s"],
        "decisions_per_cpu_s": first["streamed"]["per_cpu_s"],
        "parallel": parallel[0],
        "decisions": len(XT),
        "by_parallel": out,
    }


def sfam_vs_artlib(model, data, *, vectors: int, repeats: int, big=None) -> dict | None:
    """famnn's SFAM throughput over artlib's, per net, from :func:`famnn.sim.studies.sfam_speed.bench_sfam`
    run here: ``fit_ratio`` and ``predict_ratio`` are the smallest over the paper set and the ``vectors``
    navigation vectors and over famnn's float and integer SFAM (every cell is in ``cells``). None without artlib.
    """
    r = bench_sfam(model, data, vectors=vectors, repeats=repeats, progress=False, big=big)
    if "artlib" not in r["methods"]:
        return None
    out = {}
    for key in ("famnn1", "famnn2"):
        cells = {
            f"{name}.{kind}.{op}": e["vs_artlib"][kind][op]
            for name, e in r["sets"].items()
            if e["net"] == key
            for kind in ("float", "int")
            for op in ("fit", "predict")
        }
        out[key] = {
            "fit_ratio": min(v for k, v in cells.items() if k.endswith(".fit")),
            "predict_ratio": min(v for k, v in cells.items() if k.endswith(".predict")),
            "cells": cells,
        }
    out["versions"], out["repeats"], out["vectors"] = r["versions"], repeats, vectors
    return out


def _interval(fixed, P):
    """One decision every max(B1, B2) cycles over the capacities (famnn.hw.top.FamnnNav.interval), without
    building a design."""
    C = check_capacity(None, fixed)
    return max(math.ceil(c / parallel_lanes(P, c, owner="bench")) for c in C)


def bench(model, data, *, repeats: int = 3, quick: bool = False, cluster=None, progress: bool = True) -> dict:
    """Every figure of ``famnn bench``; the random worlds are generated on ``cluster`` (one campaign for all)."""
    with Campaign(cluster) as c:
        return _bench(model, data, repeats=repeats, quick=quick, campaign=c, progress=progress)


def _bench(model, data, *, repeats: int, quick: bool, campaign: Campaign, progress: bool) -> dict:
    # The native harness (minutes to build at P = all, then cached): not in --quick, nor without Verilator.
    use_native = not quick and native.unavailable() is None
    nv = 10_000 if quick else 100_000
    big = labelled_vectors(model, n=nv, seed=0)  # drawn once, for both SFAM parts
    parts = {
        "sfam": lambda: sfam_throughput(model, data, n_vectors=nv, repeats=repeats, big=big),
        # the peer on the same 100,000 vectors (--quick: the paper's sets only)
        "sfam_vs_artlib": lambda: sfam_vs_artlib(
            model, data, vectors=0 if quick else nv, repeats=repeats, big=None if quick else big
        ),
        "vehicle_steps_per_s": lambda: navigation_speed(
            model,
            single_worlds=3 if quick else 20,
            batch_worlds=100 if quick else 1000,
            batch_steps=20 if quick else 60,
            repeats=repeats,
            campaign=campaign,
        ),
        "hardware_simulation": lambda: hardware_simulation(
            model, decisions=30 if quick else 300, repeats=repeats, verilator=not quick
        ),
    }
    report = {"repeats": repeats, "quick": quick}
    for name, fn in tqdm(parts.items(), desc="bench", disable=not progress):
        report[name] = fn()
    report["hardware_simulation"]["native"] = (
        native_speed(model, decisions=50_000, repeats=repeats) if use_native else None
    )
    n = 50 if quick else 1000
    if use_native:
        with NativeHil(model.fixed["quantised"], parallel="all") as hdl:
            report["random_world_benchmark"] = random_world_benchmark(model, n=n, campaign=campaign, hdl=hdl)
    else:
        report["random_world_benchmark"] = random_world_benchmark(model, n=n, campaign=campaign)
    report["command"] = (
        "famnn bench --model M --out D"
        + (f" --repeats {repeats}" if repeats != 3 else "")
        + (" --quick" if quick else "")
    )
    return report


SFAM_FIGURES = (  # the timed figures of sfam_throughput, in the order of the table
    "train_float_samples",
    "train_fixed_samples",
    "train_float_vectors",
    "train_fixed_vectors",
    "predict_float_paper_set",
    "predict_fixed_paper_set",
    "predict_float_vectors",
    "predict_fixed_vectors",
)


def bench_table(r: dict) -> str:
    """The human table of a :func:`bench` report (bench_report.txt): medians and [min .. max] per figure."""

    def f(x):
        return f"{x['per_s']:>12,.0f}/s  [{x['min_per_s']:,.0f} .. {x['max_per_s']:,.0f}]"

    lines = [f"medians of {r['repeats']} runs [min .. max]", "", "SFAM"]
    for key, v in r["sfam"].items():
        lines.append(f"  {key} ({v['categories']} categories, paper set {v['training_set']}, {v['vectors']:,} vectors)")
        for k in SFAM_FIGURES:
            lines.append(f"    {k:<26}{f(v[k])}")
        grown = v["categories_after_vectors"]
        lines.append(f"    categories after training on the vectors: float {grown['float']}, fixed {grown['fixed']}")
    n = r["vehicle_steps_per_s"]
    lines += [
        "",
        "navigation (vehicle-steps)",
        f"  single, {n['single']['worlds']} worlds one by one  {f(n['single'])}",
        f"  batched, {n['batched']['worlds']} worlds x {n['batched']['steps']} steps, {n['batched']['threads']} threads"
        f"  {f(n['batched'])}",
        f"  batched to the end, {n['batched_to_the_end']['worlds']} worlds  {f(n['batched_to_the_end'])}",
        f"  batched, one thread  {f(n['batched_one_thread'])}",
        f"  batched to the end, one thread  {f(n['batched_to_the_end_one_thread'])}",
        f"  batched / single: {n['batched']['per_s'] / n['single']['per_s']:.1f}x; "
        f"{n['batched']['threads']} threads / one: {n['batched']['per_s'] / n['batched_one_thread']['per_s']:.2f}x; "
        f"batched per CPU second {n['batched']['per_cpu_s']:,.0f}",
    ]
    b = r["random_world_benchmark"]
    s = b["seconds"]
    lines += [
        "",
        f"random-world benchmark, {b['worlds']} worlds: {s['total']:.1f} s "
        f"(generate {s['generate_worlds']:.1f} s, FAMNN {s['famnn']:.1f} s, potential field "
        f"{s['potential_field']:.1f} s)",
        f"  outcomes: {b['outcomes']}",
    ]
    h = b.get("hdl_native")
    if h is not None:
        lines += [
            f"  FAMNN on the native HDL (P={h['parallel']}): {h['seconds']:.1f} s for {h['decisions']:,} decisions "
            f"({h['decisions'] / h['seconds']:,.0f}/s), benchmark total {h['total_s']:.1f} s; "
            f"world by world identical to the fixed backend: {h['identical_to_fixed']}",
        ]
    lines += ["", "hardware in the loop"]
    for h in r["hardware_simulation"]["runs"]:
        lines.append(
            f"  {h['simulator']:<10} P={h['parallel']:<4} {h['cycles_per_decision_in_the_loop']:.0f} cycles/decision: "
            f"one at a time {h['hil_decisions']['per_s']:,.0f}/s, streamed {h['streamed_decisions']['per_s']:,.0f}/s "
            f"(interval {h['interval_cycles']}, {h['streamed_decisions']['cycles_per_s']:,.0f} cycles/s); "
            f"setup {h['setup_s']:.1f} s"
        )
    nat = r["hardware_simulation"].get("native")
    if nat is not None:
        for v in nat["by_parallel"].values():
            lines.append(
                f"  native     P={v['parallel']:<4} streamed {f(v['streamed'])} ({v['streamed']['per_cpu_s']:,.0f} per "
                f"CPU s, {v['streamed']['cycles_per_s']:,.0f} cycles/s); vehicles {v['vehicles']['per_s']:,.0f}/s; "
                f"one at a time {v['one_at_a_time']['per_s']:,.0f}/s; equal to fixed: {v['equal_to_fixed']}"
            )
    a = r.get("sfam_vs_artlib")
    lines += ["", "SFAM against artlib (throughput over artlib's; the smallest over sets and float/int)"]
    if a is None:
        lines.append("  artlib is not installed (pip install 'famnn[bench]')")
    else:
        for key in ("famnn1", "famnn2"):
            lines.append(f"  {key}: fit {a[key]['fit_ratio']:.2f}x, predict {a[key]['predict_ratio']:.2f}x")
    lines += ["", f"command: {r['command']}"]
    return "\n".join(lines)
