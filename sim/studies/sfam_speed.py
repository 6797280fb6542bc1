"""SFAM speed against its peer (famnn bench-sfam): famnn's numpy reference, its compiled kernels, artlib.

For each data set (the paper's FAMNN1 and FAMNN2 training sets, and ``vectors`` labelled
navigation vectors of each net, seeded) and each operation (``fit``: one epoch from scratch;
``predict``: the labels of the set, by the model fitted on it), every method runs once per
round, one after the other in the same process, over ``repeats`` rounds. The report holds each
method's median time and throughput with the spread, and the ratios of the medians measured
in that run:

* ``vs_artlib``: famnn's throughput over artlib's (1.0 = as fast), for the float SFAM and for
  the integer SFAM (which artlib does not have: its float figure is the peer);
* ``vs_reference``: the compiled kernels over famnn's own numpy code.

Methods
-------
``float_reference`` / ``float_compiled``
    :class:`famnn.model.sfam.SFAM` with ``reference=True`` / by default.
``int_reference`` / ``int_compiled``
    :class:`famnn.model.fixed.IntSFAM` on the quantised inputs (quantised outside the timing).
``artlib``
    artlib's C++ ``FuzzyARTMAP`` (pip ``artlib``, the optional extra ``famnn[bench]``) through its
    public ``fit``/``predict``, as its users call it: ``FuzzyARTMAP(rho, alpha, beta)``,
    ``fit([X, 1 - X], y, match_tracking="MT+", epsilon)`` (artlib does not complement-code), one
    epoch. The report also says whether its categories, weights (bit for bit) and predictions
    equal famnn's float SFAM on every set (``agrees_with_famnn``).

Every method is run once before the rounds, so that compiling (numba's cache) and imports are
not timed. These are measurements, not tests: the machine is shared, so read the ratios of one
report, not absolute figures across reports.
"""

from __future__ import annotations

import platform
import time

import numba
import numpy as np
from tqdm import tqdm

from famnn.model.core.fixedpoint import Quantiser
from famnn.model.fixed import IntSFAM
from famnn.model.sfam import SFAM
from famnn.sim.studies.evaluate import labelled_vectors

try:  # the optional peer (famnn[bench]); without it the report says so and times famnn alone
    import artlib
    from artlib import FuzzyARTMAP
except ImportError:  # pragma: no cover - the bench extra is installed by make venv
    artlib = FuzzyARTMAP = None

METHODS = ("float_reference", "float_compiled", "int_reference", "int_compiled", "artlib")
OPERATIONS = ("fit", "predict")


def _float(net, X, y, *, reference):
    def fit():
        return SFAM(rho=net.rho, alpha=net.alpha, beta=net.beta, epsilon=net.epsilon).fit(X, y, reference=reference)

    fitted = fit()
    return fit, lambda: fitted.predict(X, reference=reference)


def _int(net, spec, Xq, y, *, reference):
    def fit():
        return IntSFAM(spec=spec, rho=net.rho, epsilon=net.epsilon).fit(Xq, y, reference=reference)

    fitted = fit()
    return fit, lambda: fitted.predict(Xq, reference=reference)


def _artlib(net, X, y):
    Xc = np.hstack([X, 1.0 - X])

    def fit():
        a = FuzzyARTMAP(rho=float(net.rho), alpha=float(net.alpha), beta=float(net.beta))
        return a.fit(Xc, y, match_tracking="MT+", epsilon=float(net.epsilon))

    fitted = fit()
    return fit, lambda: fitted.predict(Xc)


def artlib_agrees(net, X, y) -> dict:
    """Whether artlib's model of ``(X, y)`` is famnn's float SFAM: categories, weights bit for bit, predictions."""
    ours = SFAM(rho=net.rho, alpha=net.alpha, beta=net.beta, epsilon=net.epsilon).fit(X, y)
    a = FuzzyARTMAP(rho=float(net.rho), alpha=float(net.alpha), beta=float(net.beta))
    a.fit(np.hstack([X, 1.0 - X]), y, match_tracking="MT+", epsilon=float(net.epsilon))
    W = np.array(a.module_a.W)
    L = np.array([a.map[c] for c in range(len(W))])
    same_model = W.shape == ours.weights_.shape and np.array_equal(W, ours.weights_) and np.array_equal(L, ours.labels_)
    return {
        "categories": [len(W), ours.n_categories],
        "weights_and_labels": bool(same_model),
        "predictions": bool(np.array_equal(a.predict(np.hstack([X, 1.0 - X])), ours.predict(X))),
    }


def data_sets(model, data, *, vectors: int, seed: int, big=None) -> dict:
    """The timed sets: ``{name: (net_name, X, y)}``, the paper's training sets and ``vectors`` navigation vectors.

    ``big``: ``labelled_vectors(model, n=vectors, seed=seed)`` when the caller has drawn them already.
    """
    sets = {f"{k}_paper": (k, *data[k]) for k in ("famnn1", "famnn2")}
    if vectors:
        big = big if big is not None else labelled_vectors(model, n=vectors, seed=seed)
        sets.update({f"{k}_vectors": (k, *big[k]) for k in ("famnn1", "famnn2")})
    return sets


def _summary(secs: list[float], units: int) -> dict:
    s = np.asarray(secs)
    return {
        "median_s": float(np.median(s)),
        "min_s": float(s.min()),
        "max_s": float(s.max()),
        "per_s": float(units / np.median(s)),
        "units": units,
    }


def bench_sfam(
    model, data, *, vectors: int = 100_000, repeats: int = 5, seed: int = 0, progress: bool = True, big=None
) -> dict:
    """Fit and predict times of every method of :data:`METHODS` on every set, side by side: the module's report.

    ``big``: the navigation vectors, when drawn already (:func:`data_sets`).
    """
    spec = model.fixed["quantised"].spec
    q = Quantiser(spec)
    sets = data_sets(model, data, vectors=vectors, seed=seed, big=big)
    methods = METHODS if FuzzyARTMAP is not None else METHODS[:-1]
    runs, report_sets = {}, {}
    for name, (key, X, y) in tqdm(sets.items(), desc="bench-sfam: warm up", disable=not progress):
        net = getattr(model, key)
        Xq = q(X)
        made = {
            "float_reference": _float(net, X, y, reference=True),
            "float_compiled": _float(net, X, y, reference=False),
            "int_reference": _int(net, spec, Xq, y, reference=True),
            "int_compiled": _int(net, spec, Xq, y, reference=False),
        }
        if FuzzyARTMAP is not None:
            made["artlib"] = _artlib(net, X, y)
        for _, predict in made.values():
            predict()  # compiled (or loaded from numba's cache) for these arrays before the rounds
        runs[name] = made
        report_sets[name] = {
            "net": key,
            "samples": len(X),
            "inputs": X.shape[1],
            "categories": {
                "float": made["float_compiled"][0]().n_categories,
                "int": made["int_compiled"][0]().n_categories,
            },
            "artlib_agrees_with_famnn": artlib_agrees(net, X, y) if FuzzyARTMAP is not None else None,
        }
    secs = {(s, m, o): [] for s in sets for m in methods for o in OPERATIONS}
    steps = repeats * len(sets) * len(methods)
    with tqdm(total=steps, desc="bench-sfam: rounds", disable=not progress) as bar:
        for _ in range(repeats):
            for s in sets:
                for m in methods:
                    for o, fn in zip(OPERATIONS, runs[s][m]):
                        t = time.perf_counter()
                        fn()
                        secs[(s, m, o)].append(time.perf_counter() - t)
                    bar.update()
    for s, entry in report_sets.items():
        n = entry["samples"]
        entry["times"] = {m: {o: _summary(secs[(s, m, o)], n) for o in OPERATIONS} for m in methods}
        t = entry["times"]

        def ratio(a, b, o, t=t):
            return t[b][o]["median_s"] / t[a][o]["median_s"]  # a's throughput over b's

        entry["vs_reference"] = {
            kind: {o: ratio(f"{kind}_compiled", f"{kind}_reference", o) for o in OPERATIONS}
            for kind in ("float", "int")
        }
        entry["vs_artlib"] = (
            {kind: {o: ratio(f"{kind}_compiled", "artlib", o) for o in OPERATIONS} for kind in ("float", "int")}
            if "artlib" in t
            else None
        )
    return {
        "repeats": repeats,
        "vectors": vectors,
        "seed": seed,
        "methods": list(methods),
        "versions": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "numba": numba.__version__,
            "artlib": None if artlib is None else getattr(artlib, "__version__", "installed"),
        },
        "sets": report_sets,
    }


def bench_sfam_table(r: dict) -> str:
    """The human table of a :func:`bench_sfam` report: median throughputs, then the ratios of the medians."""
    methods = r["methods"]
    lines = [
        f"SFAM fit (one epoch) and predict: samples/s, medians of {r['repeats']} interleaved rounds "
        f"(numpy {r['versions']['numpy']}, numba {r['versions']['numba']}, artlib {r['versions']['artlib']})",
        "",
        f"{'set':<16}{'op':<8}" + "".join(f"{m:>17}" for m in methods),
    ]
    for s, e in r["sets"].items():
        for o in OPERATIONS:
            lines.append(f"{s:<16}{o:<8}" + "".join(f"{e['times'][m][o]['per_s']:>17,.0f}" for m in methods))
    lines += ["", "ratios of the medians (throughput over throughput; 1.0 = as fast)", ""]
    head = f"{'set':<16}{'op':<8}{'float/ref':>12}{'int/ref':>12}"
    if "artlib" in methods:
        head += f"{'float/artlib':>14}{'int/artlib':>12}"
    lines.append(head)
    for s, e in r["sets"].items():
        for o in OPERATIONS:
            row = f"{s:<16}{o:<8}{e['vs_reference']['float'][o]:>12.1f}{e['vs_reference']['int'][o]:>12.1f}"
            if e["vs_artlib"] is not None:
                row += f"{e['vs_artlib']['float'][o]:>14.1f}{e['vs_artlib']['int'][o]:>12.1f}"
            lines.append(row)
    lines.append("")
    for s, e in r["sets"].items():
        c = e["categories"]
        a = e["artlib_agrees_with_famnn"]
        agree = (
            "artlib not installed"
            if a is None
            else f"artlib equals famnn: weights and labels {a['weights_and_labels']}, predictions {a['predictions']}"
        )
        lines.append(f"{s}: {e['samples']:,} samples, {c['float']} float / {c['int']} int categories; {agree}")
    if "artlib" not in methods:
        lines.append("artlib is not installed (pip install 'famnn[bench]'): no peer figures")
    return "\n".join(lines)
