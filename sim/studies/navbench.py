"""Navigation speed, compiled against the numpy reference, side by side in one run (famnn bench-nav).

Three figures of issue 15 (item 2), each timed for the numpy reference path and the compiled
path in the same rounds (one of each per round, in turn, so both see the same machine load):

* ``generate``: random worlds per second, one process (:func:`famnn.sim.randomworld.random_world`
  with ``reference`` True and False);
* ``batched``: vehicle-steps per second of ``worlds`` worlds over ``steps`` steps, the batch's
  set-up included, as ``famnn bench`` times it (:func:`famnn.sim.batch.famnn_batch` with
  ``reference`` True and False; the compiled path also stepped in parts, ``compiled_in_parts``,
  as before the one-call step, and on ``threads`` threads);
* ``to_the_end``: the same worlds run until every world is done.

After the runs to the end, the two paths' outcomes, steps and path lengths are compared
(``identical``); a difference is an error, not a figure. Then the 1,000-world benchmark
(:func:`famnn.sim.studies.bench.random_world_benchmark`: generation on 2 processes, FAMNN and
the potential field batched) is timed once, compiled.

The figures are medians over ``repeats`` rounds with min and max; the ratio is compiled over
reference, of the medians. A shared machine is noisy: compare the ratios, not the absolute figures.
"""

from __future__ import annotations

import os
import time

import numpy as np
from tqdm import tqdm

from famnn.sim.batch import famnn_batch
from famnn.sim.randomworld import random_world
from famnn.sim.studies.bench import random_world_benchmark, random_worlds
from famnn.sim.studies.jobs import Campaign, Cluster


def _stats(rates: list[float], secs: list[float], units, cpu_rates: list[float] | None = None) -> dict:
    return {
        "per_s": float(np.median(rates)),
        **({"per_cpu_s": float(np.median(cpu_rates))} if cpu_rates else {}),
        "min_per_s": float(np.min(rates)),
        "max_per_s": float(np.max(rates)),
        "median_s": float(np.median(secs)),
        "units": units,
        "repeats": len(rates),
    }


def _time(fn, cpu=None):
    """``fn()``'s units and wall seconds; with a list ``cpu``, its units per CPU second appended to it."""
    t, c = time.perf_counter(), time.process_time()
    units = fn()
    if cpu is not None:
        cpu.append(units / max(time.process_time() - c, 1e-9))
    return units, time.perf_counter() - t


def _check_positive_int(name, value):
    if isinstance(value, bool) or not isinstance(value, int):
        raise TypeError(f"bench_nav {name} must be a positive integer, not {value!r}")
    if value < 1:
        raise ValueError(f"bench_nav {name} must be a positive integer, not {value!r}")


def _batch(model, scs, seeds, *, one_call=True, **kw):
    """``famnn_batch(model, scs, seeds, **kw)``; ``one_call`` False: stepped in parts (sense, decide, move,
    settle: the compiled path before the one-call step), not by ``BatchWorld.compiled_step``."""
    b = famnn_batch(model, scs, seeds, **kw)
    for part in getattr(b, "parts", [b]):
        part.one_call_step = one_call
    return b


def bench_nav(
    model,
    *,
    worlds: int = 1000,
    steps: int = 60,
    generate: int = 40,
    repeats: int = 5,
    threads: int = 2,
    benchmark: int = 1000,
    cluster: Cluster | None = None,
    progress: bool = True,
) -> dict:
    """Time the navigation of ``worlds`` random worlds by the reference and the compiled path, side by side.

    Parameters
    ----------
    worlds, steps : the batch and the steps of the ``batched`` figure.
    generate : worlds generated per round for the ``generate`` figure.
    repeats : rounds; every figure is the median over them.
    threads : the compiled batch is also timed cut into this many threads (1: not).
    benchmark : worlds of the 1,000-world benchmark timed once at the end (0: skip it).
    cluster : where the random worlds are generated (:class:`famnn.sim.studies.jobs.Cluster`;
        None: a local cluster of 2 processes); the benchmark's generation time is measured on it.

    Returns
    -------
    dict, the JSON report (see the module's docstring).
    """
    for name, v in (("worlds", worlds), ("steps", steps), ("generate", generate), ("repeats", repeats)):
        _check_positive_int(name, v)
    _check_positive_int("threads", threads)
    if isinstance(benchmark, bool) or not isinstance(benchmark, int) or benchmark < 0:
        raise ValueError(f"bench_nav benchmark must be a non-negative integer, not {benchmark!r}")
    params = model.world_params()
    scs = [w[0] for w in random_worlds(params, range(worlds), cluster=cluster)]
    seeds = range(worlds)
    # Compile (or load from numba's cache) every kernel before any timing.
    famnn_batch(model, scs[:4], range(len(scs[:4]))).run(steps=3)
    random_world(0, params=params)

    paths = {
        "reference": dict(reference=True),
        "compiled_in_parts": dict(reference=False, one_call=False),
        "compiled": dict(reference=False),
    }
    if threads > 1:
        paths[f"compiled_{threads}_threads"] = dict(reference=False, threads=threads)
    gen = {"reference": ([], []), "compiled": ([], [])}
    bat = {k: ([], [], []) for k in paths}
    end = {k: ([], [], []) for k in paths}
    units = {}
    finals = {}
    for r in tqdm(range(repeats), desc="bench-nav rounds", disable=not progress):
        lo = 10_000 + r * generate  # fresh worlds each round, the same for both paths
        for name in gen:
            ref = name == "reference"
            n, dt = _time(
                lambda ref=ref, lo=lo: len(
                    [random_world(k, params=params, reference=ref) for k in range(lo, lo + generate)]
                )
            )
            gen[name][0].append(n / dt)
            gen[name][1].append(dt)
        for name, kw in paths.items():
            n, dt = _time(lambda kw=kw: _batch(model, scs, seeds, **kw).run(steps=steps), bat[name][2])
            bat[name][0].append(n / dt)
            bat[name][1].append(dt)
            units[("batched", name)] = n
        for name, kw in paths.items():
            holder = {}

            def to_the_end(kw=kw, holder=holder):
                b = _batch(model, scs, seeds, **kw)
                holder["b"] = b
                return b.run()

            n, dt = _time(to_the_end, end[name][2])
            end[name][0].append(n / dt)
            end[name][1].append(dt)
            units[("to_the_end", name)] = n
            b = holder["b"]
            finals[name] = (b.outcomes(), b.steps_taken.tolist(), b.path_length.tolist())
        first = finals["reference"]
        for name, f in finals.items():
            if f != first:
                raise AssertionError(f"bench_nav: the {name} path's worlds differ from the reference's")

    def figure(rounds, key, extra):
        out = {
            name: {**_stats(rounds[name][0], rounds[name][1], units.get((key, name)), rounds[name][2]), **extra}
            for name in rounds
        }
        for name in rounds:
            if name != "reference":
                out[name]["ratio_to_reference"] = out[name]["per_s"] / out["reference"]["per_s"]
        return out

    report = {
        "repeats": repeats,
        "cpus": os.cpu_count(),
        "load_average": list(os.getloadavg()),
        "generate": {
            name: {**_stats(*gen[name], generate), "ms_per_world": 1000 * float(np.median(gen[name][1])) / generate}
            for name in gen
        },
        "batched": figure(bat, "batched", {"worlds": worlds, "steps": steps}),
        "to_the_end": figure(end, "to_the_end", {"worlds": worlds}),
        "identical": True,
        "outcomes": {o: finals["compiled"][0].count(o) for o in sorted(set(finals["compiled"][0]))},
    }
    report["generate"]["compiled"]["ratio_to_reference"] = (
        report["generate"]["compiled"]["per_s"] / report["generate"]["reference"]["per_s"]
    )
    if benchmark:
        with Campaign(cluster) as campaign:
            report["random_world_benchmark"] = random_world_benchmark(model, n=benchmark, campaign=campaign)
    return report


def bench_nav_table(r: dict) -> str:
    """The human table of a :func:`bench_nav` report: medians, [min .. max], ratio to the reference."""

    def row(label, x, unit):
        ratio = f"  x{x['ratio_to_reference']:.2f}" if "ratio_to_reference" in x else ""
        cpu = f"  ({x['per_cpu_s']:,.0f} per CPU s)" if "per_cpu_s" in x else ""
        return (
            f"  {label:<26}{x['per_s']:>12,.0f} {unit}/s  [{x['min_per_s']:,.0f} .. {x['max_per_s']:,.0f}]{ratio}{cpu}"
        )

    b, e, g = r["batched"], r["to_the_end"], r["generate"]
    some = next(iter(b.values()))
    lines = [
        f"medians of {r['repeats']} rounds [min .. max], ratio compiled / reference; "
        f"load average {r['load_average'][0]:.1f} on {r['cpus']} CPUs",
        "",
        f"world generation, one process ({g['compiled']['units']} worlds a round)",
        *(row(k, v, "worlds") + f"  ({v['ms_per_world']:.1f} ms a world)" for k, v in g.items()),
        "",
        f"batched, {some['worlds']} worlds x {some['steps']} steps, set-up included",
        *(row(k, v, "vehicle-steps") for k, v in b.items()),
        "",
        f"batched to the end, {some['worlds']} worlds",
        *(row(k, v, "vehicle-steps") for k, v in e.items()),
        f"  every path gives the reference's worlds (outcomes, steps, path lengths): {r['identical']}",
        f"  outcomes: {r['outcomes']}",
    ]
    if "random_world_benchmark" in r:
        w = r["random_world_benchmark"]
        s = w["seconds"]
        lines += [
            "",
            f"random-world benchmark, {w['worlds']} worlds, compiled: {s['total']:.1f} s "
            f"(generate {s['generate_worlds']:.1f} s on 2 processes, FAMNN {s['famnn']:.1f} s, "
            f"potential field {s['potential_field']:.1f} s)",
        ]
    return "\n".join(lines)
