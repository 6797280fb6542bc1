"""Running a world to the end, and the trace / summary files it writes."""

from __future__ import annotations

import copy
import csv
import io
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from famnn.model.controller import FloatController
from famnn.model.core.fixedpoint import FixedSpec
from famnn.model.core.io import atomic_write_text
from famnn.model.core.lfsr import seed_from, seeds_from
from famnn.model.core.seeds import child_words
from famnn.model.fixed import FixedController, FixedModel
from famnn.model.learning import LEARN_ON, FixedLearner, FloatLearner, OnlineLearning
from famnn.model.noise import LFSRNoise, UniformNoise
from famnn.model.training import fixed_model_for
from famnn.sim.world import World

TRACE_COLUMNS = (
    ["step", "vehicle", "x", "y", "heading_deg"]
    + [f"xt{k}" for k in range(1, 6)]
    + [f"xo{k}" for k in range(1, 6)]
    + ["t_class", "o_class"]
    + [f"a{k}" for k in range(1, 6)]
    + [f"n{k}" for k in range(1, 6)]
    + ["action", "stop", "unfamiliar_t", "unfamiliar_o"]
)
# A learning run's rows go on with what each classifier did with the row's sample
# (famnn.model.learning.Presentation): the online label, the action, the category, the count after the step.
LEARN_COLUMNS = [f"{k}_{c}" for c in ("t", "o") for k in ("label", "learn", "category", "categories")]


def vehicle_seeds(seed: int, n: int) -> list[int]:
    """Independent noise seeds for ``n`` vehicles of one run."""
    return [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(n)]


def first_vehicle_seeds(seeds) -> np.ndarray:
    """``vehicle_seeds(s, 1)[0]`` for each of many run seeds, at once (:mod:`famnn.model.core.seeds`)."""
    return child_words(seeds, 0)


def first_vehicle_lfsr_states(seeds) -> np.ndarray:
    """The LFSR state of vehicle 0 of a run with each of many seeds: ``lfsr_sources(1, s)[0].lfsr.state``, at once."""
    return seeds_from(first_vehicle_seeds(seeds))


BACKENDS = ("float", "fixed", "hdl")
NOISES = ("uniform", "lfsr")


def lfsr_sources(n: int, seed: int, *, bits: int, beta: float = 1.0):
    """One LFSR noise source per vehicle; vehicle k of any backend gets the same one for a seed."""
    return [LFSRNoise(seed=seed_from(s), bits=bits, beta=beta) for s in vehicle_seeds(seed, n)]


def fixed_controllers(fixed, *, n: int, seed: int):
    """Fixed-point controllers for ``n`` vehicles of one run, each with its LFSR."""
    return [FixedController(fixed, noise=src) for src in lfsr_sources(n, seed, bits=fixed.spec.noise_bits)]


def noise_for(backend: str, noise: str | None = None) -> str:
    """The noise source of ``backend``: ``noise``, or the backend's default when it is None.

    Refuses an unknown backend or noise, and a fixed or hdl backend with any noise but the LFSR.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, not {backend!r}")
    noise = noise or ("uniform" if backend == "float" else "lfsr")
    if noise not in NOISES:
        raise ValueError(f"noise must be one of {', '.join(NOISES)}, not {noise!r}")
    if backend in ("fixed", "hdl") and noise != "lfsr":
        raise ValueError(f"the {backend} backend draws its noise from the LFSR: use noise='lfsr'")
    return noise


def make_controllers(
    model,
    *,
    n: int,
    seed: int,
    backend: str = "float",
    noise: str | None = None,
    spec=None,
    fixed_source: str = "quantised",
    hdl=None,
    learners=None,
):
    """One controller per vehicle, each with its own noise stream.

    The "hdl" backend needs ``hdl``, an open hardware session (:class:`famnn.hw.hil.HilSession`):
    its ``controllers(lfsr_seeds=...)`` makes one controller per vehicle, each starting from the
    LFSR state the fixed backend gives that vehicle. The world layer asks the session for them
    rather than importing the hardware layer.

    ``noise`` is "uniform" (numpy, float backend only) or "lfsr" (the hardware
    generator, scaled to (0, 1] for the float backend). The default is
    "uniform" for float and "lfsr" for fixed. With "lfsr", vehicle ``k`` of
    two runs with the same seed gets the same LFSR seed in either backend.

    ``learners`` (:func:`make_learners`, one per vehicle): vehicle ``k`` decides with the model
    that ``learners[k]`` learns, so what it learns counts from its next decision. The hdl
    backend's controllers decide with the session's memories, which its learner writes. The
    noise streams are those of a run without learning.
    """
    noise = noise_for(backend, noise)
    if backend == "hdl":
        if hdl is None:
            raise ValueError("the hdl backend needs an open hardware session (famnn.hw.hil.open_session)")
        return hdl.controllers(
            lfsr_seeds=[src.lfsr.state for src in lfsr_sources(n, seed, bits=hdl.fixed.spec.noise_bits)]
        )
    if learners is None:
        return _controllers(model, None, n=n, seed=seed, backend=backend, noise=noise, spec=spec, source=fixed_source)
    if len(learners) != n:
        raise ValueError(f"make_controllers needs one learner per vehicle: {len(learners)} for {n} vehicles")
    made = {}  # vehicle k of the controllers on each distinct learner's model
    for lr in learners:
        if id(lr) not in made:
            m, f = (lr.model, None) if backend == "float" else (model, lr.fixed)
            made[id(lr)] = _controllers(
                m, f, n=n, seed=seed, backend=backend, noise=noise, spec=spec, source=fixed_source
            )
    return [made[id(lr)][k] for k, lr in enumerate(learners)]


def _controllers(model, fixed, *, n, seed, backend, noise, spec, source):
    """The float or fixed controllers of ``n`` vehicles on ``model`` (and, for fixed, the integer model ``fixed``)."""
    if noise == "uniform":
        return [FloatController(model, noise=UniformNoise(seed=s, beta=model.nn3.beta)) for s in vehicle_seeds(seed, n)]
    fixed = fixed if fixed is not None else fixed_model_for(model, spec=spec, source=source)
    if backend == "float":
        sources = lfsr_sources(n, seed, bits=fixed.spec.noise_bits, beta=model.nn3.beta)
        return [FloatController(model, noise=src) for src in sources]
    return fixed_controllers(fixed, n=n, seed=seed)


# -- learning in the loop (docs/learning.md) ---------------------------------------------------

SHARES = ("fleet", "vehicle")
HDL_CANNOT_LEARN = (
    "the hdl backend's session on this simulator has no learner: a learning run writes what the hardware "
    "learner learns into famnn_nav's memories through the session's host port (HilSession.learner, issue 13); "
    "learn with --hdl-sim amaranth, verilator, icarus or native, or with --backend float or fixed"
)


@dataclass(frozen=True)
class LearnOptions:
    """How a run learns (docs/learning.md).

    Attributes
    ----------
    learn_on : "all" or "errors"
        Present every input, or only those the classifier misclassifies or finds unfamiliar
        (:class:`famnn.model.learning.OnlineLearning`).
    share : "fleet" or "vehicle"
        "fleet": the vehicles of a run learn one model, each step's samples in vehicle order
        after the step's decisions (the hdl backend's one hardware instance); "vehicle": each
        vehicle learns its own copy of the starting model.
    capacity : (C1, C2), {"famnn1": C1, "famnn2": C2} or None
        The integer learners' category memories (None: the hardware's defaults, 16 and 64); the
        float learner has no capacity.
    """

    learn_on: str = "all"
    share: str = "fleet"
    capacity: tuple | dict | None = None

    def check(self, backend: str, *, hdl_can_learn: bool = False) -> None:
        """Refuse options that cannot be, before any work (ValueError). ``hdl_can_learn``: the hardware
        session has a learner."""
        if self.learn_on not in LEARN_ON:
            raise ValueError(f"learn_on must be one of {', '.join(LEARN_ON)}, not {self.learn_on!r}")
        if self.share not in SHARES:
            raise ValueError(f"learning share must be one of {', '.join(SHARES)}, not {self.share!r}")
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, not {backend!r}")
        if backend == "float" and self.capacity is not None:
            raise ValueError(
                "the float backend learns without a capacity: a capacity is for the fixed and hdl backends"
            )
        if backend == "hdl":
            if not hdl_can_learn:
                raise ValueError(HDL_CANNOT_LEARN)
            if self.share != "fleet":
                raise ValueError(
                    "the hdl backend simulates one hardware instance for every vehicle: they learn one model "
                    "(share='fleet')"
                )

    def describe(self) -> dict:
        cap = self.capacity
        if cap is not None and not isinstance(cap, dict):
            cap = dict(zip(("famnn1", "famnn2"), cap))
        return {"learn_on": self.learn_on, "share": self.share, "capacity": cap}


def make_learners(
    model,
    *,
    n: int,
    backend: str = "float",
    options: LearnOptions = LearnOptions(),
    spec=None,
    fixed_source: str = "quantised",
    hdl=None,
) -> list:
    """One learner per vehicle (:mod:`famnn.model.learning`): the same object for all with share "fleet".

    float: :class:`~famnn.model.learning.FloatLearner` on a copy of ``model``; fixed:
    :class:`~famnn.model.learning.FixedLearner` on a copy of its integer model at ``spec`` from
    ``fixed_source``; hdl: the hardware session's ``hdl.learner(capacity=...)``. The model given
    is never changed.
    """
    options.check(backend, hdl_can_learn=bool(getattr(hdl, "can_learn", False)))
    if backend == "hdl":
        if hdl is None:
            raise ValueError("the hdl backend needs an open hardware session (famnn.hw.hil.open_session)")
        return [hdl.learner(capacity=options.capacity)] * n

    def one():
        if backend == "float":
            return FloatLearner(model)
        return FixedLearner(fixed_model_for(model, spec=spec, source=fixed_source), capacity=options.capacity)

    return [one()] * n if options.share == "fleet" else [one() for _ in range(n)]


def learning_run(model, *, n: int, seed: int, backend: str = "float", options: LearnOptions = LearnOptions(), **kw):
    """The controllers and the learning controller of a run that learns: ``(controllers, OnlineLearning)``.

    ``kw`` are :func:`make_controllers`' ``noise``, ``spec``, ``fixed_source`` and ``hdl``.
    """
    noise_for(backend, kw.get("noise"))
    learners = make_learners(
        model,
        n=n,
        backend=backend,
        options=options,
        spec=kw.get("spec"),
        fixed_source=kw.get("fixed_source", "quantised"),
        hdl=kw.get("hdl"),
    )
    controllers = make_controllers(model, n=n, seed=seed, backend=backend, learners=learners, **kw)
    return controllers, OnlineLearning(learners, learn_on=options.learn_on)


def learned_models(model, learning: OnlineLearning, *, source: str = "quantised", note: dict | None = None) -> dict:
    """The models a run has learnt, as files to write: ``{folder: TrainedModel}``.

    One model ("" : OUT/model.json) when the fleet shares it, else one per vehicle ("veh1",
    "veh2", ...). A float learner's model replaces FAMNN1 and FAMNN2 and keeps only its quantised
    integer model, quantised again ("trained" would be that of the training sets, not of what was
    learnt); an integer learner's replaces the integer model ``source`` and leaves the float
    one as it started. ``note`` is appended to the model's ``meta["learning"]`` list.
    """
    out = {}
    for k, lr in enumerate(learning.models):
        state = lr.state()
        if isinstance(state, FixedModel):
            m = copy.copy(model)
            m.fixed = {**model.fixed, source: state}
        else:
            m = copy.copy(state)
            spec = model.fixed["quantised"].spec if "quantised" in model.fixed else FixedSpec()
            m.fixed = {"quantised": FixedModel.quantised(state, spec)}
        m.meta = {**copy.deepcopy(model.meta), "learning": [*model.meta.get("learning", []), dict(note or {})]}
        out["" if learning.fleet else f"veh{k + 1}"] = m
    return out


def write_learned(
    out: Path, model, learning: OnlineLearning, options: LearnOptions, *, source: str, note: dict
) -> dict:
    """Write the learned model(s) into ``out`` (:func:`learned_models`); return the summary's ``learning``
    section: the options (with the learners' capacity), :meth:`OnlineLearning.summary` and the files written."""
    section = {**options.describe(), **learning.summary()}
    note = {**note, **{k: section[k] for k in ("learn_on", "share", "capacity")}}
    files = []
    for folder, m in learned_models(model, learning, source=source, note=note).items():
        files.append(str(m.save(Path(out) / folder).relative_to(out)))
    return {**section, "model_files": files}


def learning_lines(section: dict) -> list[str]:
    """What a learning run did, one line per classifier, from the summary's ``learning`` section."""
    lines = []
    for c in ("famnn1", "famnn2"):
        t = section[c]
        cats = ", ".join(f"{m[c]['start']} -> {m[c]['end']}" for m in section["models"])
        lines.append(
            f"{c}: {t['presented']} of {t['decisions']} samples presented (learn on {section['learn_on']}): "
            f"{t['learnt']} learnt, {t['created']} created, {t['refused']} refused; categories {cats}"
        )
    lines.append(f"learned model: {', '.join(section['model_files'])}")
    return lines


@dataclass
class RunResult:
    outcomes: list
    steps: np.ndarray
    path_length: np.ndarray
    paths: list  # per vehicle, (k, 2) positions including the start
    rows: list = field(default_factory=list)
    osc_paths: np.ndarray | None = None
    saturated: list = field(default_factory=list)  # per vehicle: readings the quantiser saturated (fixed only)
    columns: list = field(default_factory=lambda: list(TRACE_COLUMNS))  # of the rows

    def summary(self, **extra) -> dict:
        return {
            **extra,
            "vehicles": [
                {
                    "vehicle": i,
                    "outcome": o,
                    "steps": int(self.steps[i]),
                    "path_length_m": round(float(self.path_length[i]), 6),
                    **(
                        {"saturated_readings": self.saturated[i]}
                        if self.saturated and self.saturated[i] is not None
                        else {}
                    ),
                }
                for i, o in enumerate(self.outcomes)
            ],
            "all_reached": all(o == "reached" for o in self.outcomes),
        }


def run_world(world: World, *, record: bool = True, learning: OnlineLearning | None = None) -> RunResult:
    """Step ``world`` until no vehicle is active; record a trace row per vehicle-step.

    ``learning``: after each step's decisions, present the step's samples
    (:meth:`~famnn.model.learning.OnlineLearning.learn_step`); the rows then go on with
    :data:`LEARN_COLUMNS`.
    """
    rows = []
    paths = [[p.copy()] for p in world.pos]
    osc = [world.obstacles.oscillator_positions(0)]
    while not world.done():
        step = world.step_index
        pos0, head0 = world.pos.copy(), np.degrees(world.heading.copy())
        act, obs, decs = world.step()
        learnt = learning.learn_step(act, obs, decs) if learning is not None else None
        for k, v in enumerate(act):
            paths[v].append(world.pos[v].copy())
            if record:
                d = decs[k]
                rows.append(
                    [step, int(v), pos0[v, 0], pos0[v, 1], head0[v]]
                    + obs.x_t[k].tolist()
                    + obs.x_o[k].tolist()
                    + [int(d.t_class[0]), int(d.o_class[0])]
                    + d.activations[0].tolist()
                    + d.noise[0].tolist()
                    + [int(d.action[0]), int(d.stop[0]), int(d.unfamiliar_t[0]), int(d.unfamiliar_o[0])]
                    + ([x for p in learnt[k] for x in asdict(p).values()] if learnt is not None else [])
                )
        osc.append(world.obstacles.oscillator_positions(world.step_index))
    return RunResult(
        outcomes=world.outcomes(),
        steps=world.steps_taken.copy(),
        path_length=world.path_length.copy(),
        paths=[np.array(p) for p in paths],
        rows=rows,
        osc_paths=np.array(osc),
        saturated=[getattr(getattr(c, "quantiser", None), "saturated", None) for c in world.controllers],
        columns=list(TRACE_COLUMNS) + (LEARN_COLUMNS if learning is not None else []),
    )


def trace_csv(rows, columns=TRACE_COLUMNS) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([f"{x:.17g}" if isinstance(x, float) else x for x in r])
    return buf.getvalue()


def write_outputs(out: Path, result: RunResult, scenario, *, seed: int, backend: str, extra: dict | None = None):
    """Write trace.csv and summary.json into ``out``; ``extra`` joins the summary. Returns the summary.

    The trajectory figure is a study's (:func:`famnn.sim.studies.plots.plot_trajectories`).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "trace.csv", trace_csv(result.rows, result.columns))
    summary = result.summary(scenario=scenario.name, seed=seed, backend=backend, **(extra or {}))
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    return summary
