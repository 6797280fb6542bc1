"""Running a world to the end, and the trace / summary files it writes."""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from famnn.model.controller import FloatController
from famnn.model.core.io import atomic_write_text
from famnn.model.core.lfsr import seed_from
from famnn.model.fixed import FixedController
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


def vehicle_seeds(seed: int, n: int) -> list[int]:
    """Independent noise seeds for ``n`` vehicles of one run."""
    return [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(n)]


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
    """
    noise = noise_for(backend, noise)
    if backend == "hdl":
        if hdl is None:
            raise ValueError("the hdl backend needs an open hardware session (famnn.hw.hil.open_session)")
        return hdl.controllers(
            lfsr_seeds=[src.lfsr.state for src in lfsr_sources(n, seed, bits=hdl.fixed.spec.noise_bits)]
        )
    if noise == "uniform":
        return [FloatController(model, noise=UniformNoise(seed=s, beta=model.nn3.beta)) for s in vehicle_seeds(seed, n)]
    fixed = fixed_model_for(model, spec=spec, source=fixed_source)
    if backend == "float":
        sources = lfsr_sources(n, seed, bits=fixed.spec.noise_bits, beta=model.nn3.beta)
        return [FloatController(model, noise=src) for src in sources]
    return fixed_controllers(fixed, n=n, seed=seed)


@dataclass
class RunResult:
    outcomes: list
    steps: np.ndarray
    path_length: np.ndarray
    paths: list  # per vehicle, (k, 2) positions including the start
    rows: list = field(default_factory=list)
    osc_paths: np.ndarray | None = None
    saturated: list = field(default_factory=list)  # per vehicle: readings the quantiser saturated (fixed only)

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


def run_world(world: World, *, record: bool = True) -> RunResult:
    """Step ``world`` until no vehicle is active; record a trace row per vehicle-step."""
    rows = []
    paths = [[p.copy()] for p in world.pos]
    osc = [world.obstacles.oscillator_positions(0)]
    while not world.done():
        step = world.step_index
        pos0, head0 = world.pos.copy(), np.degrees(world.heading.copy())
        act, obs, decs = world.step()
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
    )


def trace_csv(rows) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(TRACE_COLUMNS)
    for r in rows:
        w.writerow([f"{x:.17g}" if isinstance(x, float) else x for x in r])
    return buf.getvalue()


def write_outputs(out: Path, result: RunResult, scenario, *, seed: int, backend: str, extra: dict | None = None):
    """Write trace.csv and summary.json into ``out``; ``extra`` joins the summary. Returns the summary.

    The trajectory figure is a study's (:func:`famnn.sim.studies.plots.plot_trajectories`).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "trace.csv", trace_csv(result.rows))
    summary = result.summary(scenario=scenario.name, seed=seed, backend=backend, **(extra or {}))
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    return summary
