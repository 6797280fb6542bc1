"""What lifelong learning changes on the random worlds (famnn learn-study, docs/learning.md).

Two controllers drive the same seeded random worlds (those of ``famnn bench-worlds``), each world
with the same LFSR noise:

* the **frozen** controller, the starting model as it is;
* the **lifelong learner**, the same starting model going on learning online
  (:class:`famnn.model.learning.OnlineLearning`). It drives the worlds one after another; each
  world is a new episode, and the model it has learnt is carried over to the next.

"Over time" is the number of worlds driven. Every ``every`` worlds the learner's FAMNN1 and
FAMNN2 are measured on one fixed held-out set of labelled navigation vectors
(:func:`famnn.sim.studies.evaluate.labelled_vectors`), and the outcomes of that block of worlds
are counted for both controllers.

Each starting point is a model: "paper", the model given (``famnn train`` trains on the paper's
24 and 150 patterns), and "half", the same seed and configuration trained on half the patterns
(12 and 75 by default): a controller that starts out knowing too little.

The frozen controller's worlds are independent, so they run batched
(:class:`famnn.sim.batch.BatchWorld`, which follows the trajectory a single run follows with the
same noise); the learner's are one chain per start. The blocks of both run as jobs on a dask
``cluster`` (:mod:`famnn.sim.studies.jobs`): the frozen blocks all at once, then the learning
chains one block per start at a time, in order, so the report does not depend on the cluster.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, replace

import numpy as np
from tqdm import tqdm

from famnn.model.core.fixedpoint import Quantiser
from famnn.model.fixed import FixedModel
from famnn.model.learning import CLASSIFIERS, LEARN_ON, TALLY, OnlineLearning
from famnn.model.training import fixed_model_for, train, training_config
from famnn.sim.batch import famnn_batch, fixed_batch
from famnn.sim.run import LearnOptions, make_controllers, make_learners, run_world
from famnn.sim.studies.evaluate import OUTCOME_NAMES, labelled_vectors, random_worlds
from famnn.sim.studies.jobs import Campaign, Cluster

STARTS = ("half", "paper")
BACKENDS = ("fixed", "float")


def start_model(model, start: str):
    """The starting model ``start``: "paper", ``model`` itself; "half", ``model``'s seed and training
    configuration with half the training patterns of each classifier."""
    if start == "paper":
        return model
    if start != "half":
        raise ValueError(f"learn_study start must be one of {', '.join(STARTS)}, not {start!r}")
    cfg = training_config(model)
    cfg = replace(cfg, n_famnn1=cfg.n_famnn1 // 2, n_famnn2=cfg.n_famnn2 // 2)
    half, _ = train(seed=model.meta["seed"], config=cfg, world_params=model.world_params())
    return half


def accuracy(state, heldout: dict) -> dict:
    """FAMNN1's and FAMNN2's accuracy and unfamiliar share on ``heldout`` (:func:`labelled_vectors`), for a
    TrainedModel (float) or a FixedModel (integer: the vectors quantised first)."""
    out = {}
    for c in CLASSIFIERS:
        X, y = heldout[c]
        if isinstance(state, FixedModel):
            X = Quantiser(state.spec)(X)
        p = getattr(state, c).explain(X)
        out[c] = {"accuracy": float(np.mean(p.labels == y)), "unfamiliar_share": float(np.mean(p.unfamiliar))}
    return out


def _frozen_block(job) -> dict:
    """The frozen controller on a block of worlds, batched: each world's outcome and steps."""
    model, backend, spec, source, scenarios, seeds = job
    if backend == "float":
        b = famnn_batch(model, scenarios, seeds)
    else:
        b = fixed_batch(fixed_model_for(model, spec=spec, source=source), scenarios, seeds)
    b.run()
    return {"outcomes": b.outcomes(), "steps": b.steps_taken.tolist()}


def _learning_block(job) -> dict:
    """The lifelong learner on a block of worlds, one after another: outcomes, steps, the block's
    tallies, and the learner with what it has learnt (carried to the next block)."""
    model, backend, learner, learn_on, scenarios, seeds, heldout = job
    outcomes, steps = [], []
    tally = {c: Counter() for c in CLASSIFIERS}
    for sc, s in zip(scenarios, seeds):
        ctrls = make_controllers(model, n=1, seed=s, backend=backend, noise="lfsr", learners=[learner])
        learning = OnlineLearning([learner], learn_on=learn_on)
        r = run_world(sc.world(ctrls), record=False, learning=learning)
        outcomes.append(r.outcomes[0])
        steps.append(int(r.steps[0]))
        for c in CLASSIFIERS:
            tally[c].update(learning.tally[c])
    return {
        "outcomes": outcomes,
        "steps": steps,
        "tally": {c: dict(t) for c, t in tally.items()},
        "learner": learner,
        "accuracy": accuracy(learner.state(), heldout),
        "categories": {c: learner.categories(c) for c in CLASSIFIERS},
    }


def _rates(outcomes) -> dict:
    c = Counter(outcomes)
    n = max(len(outcomes), 1)
    return {o: c.get(o, 0) / n for o in OUTCOME_NAMES}


def _check(name: str, value, *, least: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"learn_study {name} must be an integer, not {value!r}")
    if value < least:
        raise ValueError(f"learn_study {name} must be an integer of at least {least}, not {value!r}")
    return int(value)


@dataclass(frozen=True)
class LearnStudy:
    """A learn study checked and set up (:func:`learn_study_plan`): the starting models and their
    learners, the worlds and the held-out vectors; :func:`learn_study` runs it."""

    model: object
    worlds: int
    backend: str
    starts: tuple
    learn_on: str
    every: int
    n_test: int
    seed: int
    spec: object
    source: str
    cluster: Cluster | None
    models: dict
    learners: dict


def learn_study_plan(
    model,
    *,
    worlds: int = 1000,
    backend: str = "fixed",
    starts=STARTS,
    learn_on: str = "all",
    every: int = 50,
    n_test: int = 10_000,
    seed: int = 0,
    capacity=None,
    spec=None,
    source: str = "quantised",
    cluster: Cluster | None = None,
) -> LearnStudy:
    """Check the options of :func:`learn_study` and train the starting models and their learners.

    Every mistake in the options is found here, before the worlds are driven: TypeError for a
    wrong kind, ValueError for a bad value (including a ``capacity`` below the categories a
    starting model holds).
    """
    worlds = _check("worlds", worlds, least=1)
    every = _check("every", every, least=1)
    n_test = _check("n_test", n_test, least=1)
    if cluster is not None and not isinstance(cluster, Cluster):
        raise TypeError(f"learn_study cluster must be a famnn.sim.studies.jobs.Cluster or None, not {cluster!r}")
    seed = _check("seed", seed, least=0)
    if backend not in BACKENDS:
        raise ValueError(f"learn_study backend must be one of {', '.join(BACKENDS)}, not {backend!r}")
    if isinstance(starts, str):
        starts = (starts,)
    starts = tuple(dict.fromkeys(starts))
    if not starts or any(s not in STARTS for s in starts):
        raise ValueError(f"learn_study starts must be some of {', '.join(STARTS)}, not {starts!r}")
    if learn_on not in LEARN_ON:
        raise ValueError(f"learn_on must be one of {', '.join(LEARN_ON)}, not {learn_on!r}")
    options = LearnOptions(learn_on=learn_on, capacity=capacity)
    options.check(backend)
    models = {s: start_model(model, s) for s in starts}
    learners = {
        s: make_learners(models[s], n=1, backend=backend, options=options, spec=spec, fixed_source=source)[0]
        for s in starts
    }
    return LearnStudy(
        model=model,
        worlds=worlds,
        backend=backend,
        starts=starts,
        learn_on=learn_on,
        every=every,
        n_test=n_test,
        seed=seed,
        spec=spec,
        source=source,
        cluster=cluster,
        models=models,
        learners=learners,
    )


def learn_study(model, *, progress: bool = True, **options) -> dict:
    """Frozen against lifelong learning on ``worlds`` random worlds, from each starting model (learn_study.json).

    ``model`` is a TrainedModel, or a :class:`LearnStudy` from :func:`learn_study_plan` (then no
    ``options``).

    Parameters
    ----------
    model : TrainedModel
        The model given: the "paper" start, and the seed and configuration of the "half" one.
    worlds : int
        Random worlds ``seed * 100_000 + k``, ``k < worlds`` (as ``famnn bench-worlds``).
    backend : "fixed" or "float"
        The fixed backend learns with the hardware's ``capacity`` (:class:`~famnn.model.learning.FixedLearner`).
    starts : subset of ("half", "paper")
    learn_on : "all" or "errors"
    every : int
        Worlds per block: the held-out accuracy is measured, and outcomes counted, per block.
    n_test : int
        Held-out vectors per classifier (:func:`~famnn.sim.studies.evaluate.labelled_vectors`, seed ``seed``).
    capacity : (C1, C2) or None
        The fixed learner's memories (None: the hardware's defaults, 16 and 64).
    spec, source
        The integer model (fixed backend): its :class:`~famnn.model.core.fixedpoint.FixedSpec` and source.
    cluster : Cluster or None
        Where the blocks run (None: a local cluster of 2 processes); the report does not depend on it.

    Returns
    -------
    dict
        Per start: the frozen and the learning controller's outcome counts and rates over all
        worlds, the classifiers' held-out accuracy (frozen; learning at the end), the learner's
        tallies (:meth:`~famnn.model.learning.OnlineLearning.summary`), the paired outcomes
        (frozen -> learning, per world), the ``curve`` (one point per block, and the start) and
        every world's outcome under both.
    """
    plan = model if isinstance(model, LearnStudy) else learn_study_plan(model, **options)
    if isinstance(model, LearnStudy) and options:
        raise TypeError(f"learn_study of a LearnStudy takes no options, not {sorted(options)}")
    model, backend, starts, learn_on, spec, source = (
        plan.model,
        plan.backend,
        plan.starts,
        plan.learn_on,
        plan.spec,
        plan.source,
    )
    worlds, every, seed = plan.worlds, plan.every, plan.seed
    models, learners = plan.models, dict(plan.learners)
    heldout = labelled_vectors(model, n=plan.n_test, seed=seed)
    seeds = [seed * 100_000 + k for k in range(worlds)]
    blocks = [range(i, min(i + every, worlds)) for i in range(0, worlds, every)]
    learnt = {s: [] for s in starts}
    with Campaign(plan.cluster) as campaign:
        scs = [w[0] for w in random_worlds(model.world_params(), seeds, campaign=campaign)]
        frozen_jobs = [
            (models[s], backend, spec, source, scs[blk.start : blk.stop], seeds[blk.start : blk.stop])
            for blk in blocks
            for s in starts
        ]
        done = campaign.run(_frozen_block, frozen_jobs, desc="learn-study frozen blocks", progress=progress)
        frozen = {s: done[i :: len(starts)] for i, s in enumerate(starts)}
        with tqdm(total=len(starts) * worlds, desc="learn-study learning worlds", disable=not progress) as bar:
            for blk in blocks:  # each chain's blocks in order: block b learns from where b - 1 stopped
                jobs = [
                    (
                        models[s],
                        backend,
                        learners[s],
                        learn_on,
                        scs[blk.start : blk.stop],
                        seeds[blk.start : blk.stop],
                        heldout,
                    )
                    for s in starts
                ]
                for s, r in zip(starts, campaign.run(_learning_block, jobs, desc="learn-study block", progress=False)):
                    learners[s] = r.pop("learner")
                    learnt[s].append(r)
                bar.update(len(starts) * len(blk))

    report = {
        "worlds": worlds,
        "seed": seed,
        "backend": backend,
        "noise": "lfsr",
        "learn_on": learn_on,
        "capacity": learners[starts[0]].capacity,
        "every": every,
        "heldout": {
            "n_test": plan.n_test,
            "famnn1": len(heldout["famnn1"][1]),
            "famnn2": len(heldout["famnn2"][1]),
            "source": f"labelled_vectors(model, n={plan.n_test}, seed={seed}): navigation in random worlds "
            f"{10**6 + 1000 * seed} and up",
        },
        "starts": {},
    }
    for s in starts:
        report["starts"][s] = _start_report(models[s], frozen[s], learnt[s], blocks, heldout, backend, spec, source)
    return report


def _start_report(model, frozen_blocks, learnt_blocks, blocks, heldout, backend, spec, source) -> dict:
    state = model if backend == "float" else fixed_model_for(model, spec=spec, source=source)
    acc0 = accuracy(state, heldout)
    cats0 = {c: getattr(state, c).n_categories for c in CLASSIFIERS}
    fro = [o for r in frozen_blocks for o in r["outcomes"]]
    lea = [o for r in learnt_blocks for o in r["outcomes"]]
    tally = {c: Counter({k: 0 for k in TALLY}) for c in CLASSIFIERS}
    curve = [
        {
            "worlds": 0,
            "accuracy": {c: acc0[c]["accuracy"] for c in CLASSIFIERS},
            "categories": cats0,
            "presented": {c: 0 for c in CLASSIFIERS},
            "created": {c: 0 for c in CLASSIFIERS},
            "refused": {c: 0 for c in CLASSIFIERS},
        }
    ]
    for blk, fr, lr in zip(blocks, frozen_blocks, learnt_blocks):
        for c in CLASSIFIERS:
            tally[c].update(lr["tally"][c])
        curve.append(
            {
                "worlds": blk.stop,
                "accuracy": {c: lr["accuracy"][c]["accuracy"] for c in CLASSIFIERS},
                "categories": lr["categories"],
                "presented": {c: tally[c]["presented"] for c in CLASSIFIERS},
                "created": {c: tally[c]["created"] for c in CLASSIFIERS},
                "refused": {c: tally[c]["refused"] for c in CLASSIFIERS},
                "block": {"frozen": _rates(fr["outcomes"]), "learning": _rates(lr["outcomes"])},
            }
        )
    end = learnt_blocks[-1]
    paired = Counter(f"{a}->{b}" for a, b in zip(fro, lea) if a != b)
    return {
        "training": {"n_famnn1": model.meta["training"]["n_famnn1"], "n_famnn2": model.meta["training"]["n_famnn2"]},
        "frozen": {
            "counts": {o: fro.count(o) for o in OUTCOME_NAMES},
            "rates": _rates(fro),
            "steps": int(sum(st for r in frozen_blocks for st in r["steps"])),
            "categories": cats0,
            "heldout": acc0,
        },
        "learning": {
            "counts": {o: lea.count(o) for o in OUTCOME_NAMES},
            "rates": _rates(lea),
            "steps": int(sum(st for r in learnt_blocks for st in r["steps"])),
            "categories": end["categories"],
            "heldout": end["accuracy"],
            "tally": {c: dict(tally[c]) for c in CLASSIFIERS},
        },
        "paired": dict(sorted(paired.items())),
        "curve": curve,
        "outcomes": {"frozen": fro, "learning": lea},
    }


def learn_study_table(report: dict) -> str:
    """Per start, the frozen and the learning controller: outcome rates, held-out accuracy, categories;
    then what the learner presented, created and refused, and how often its unfamiliar flags fired."""
    head = f"{'start':<7}{'controller':<11}" + "".join(f"{o:>10}" for o in OUTCOME_NAMES)
    head += f"{'FAMNN1 acc':>12}{'FAMNN2 acc':>12}{'categories':>12}"
    lines = [
        f"learn-study: {report['worlds']} worlds, {report['backend']} backend, learn on {report['learn_on']}, "
        f"capacity {report['capacity']}",
        head,
    ]
    for s, r in report["starts"].items():
        for name in ("frozen", "learning"):
            x = r[name]
            lines.append(
                f"{s:<7}{name:<11}"
                + "".join(f"{100 * x['rates'][o]:>9.1f}%" for o in OUTCOME_NAMES)
                + "".join(f"{100 * x['heldout'][c]['accuracy']:>11.2f}%" for c in CLASSIFIERS)
                + f"{x['categories']['famnn1']:>6}/{x['categories']['famnn2']:<5}"
            )
    for s, r in report["starts"].items():
        for c in CLASSIFIERS:
            t = r["learning"]["tally"][c]
            d = max(t["decisions"], 1)
            lines.append(
                f"{s} {c}: {t['presented']} of {t['decisions']} samples presented ({t['created']} created, "
                f"{t['refused']} refused); misclassified {100 * t['misclassified'] / d:.2f}%, "
                f"unfamiliar {100 * t['unfamiliar'] / d:.3f}% ({t['unfamiliar_only']} correct but unfamiliar)"
            )
    return "\n".join(lines)
