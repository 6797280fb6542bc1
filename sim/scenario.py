"""Scenario files: a TOML description of one world (docs/scenarios.md).

A scenario is a name or a path. Names are the files shipped in
``sim/scenarios/``: ``static``, ``vehicles``, ``oscillating``, ``complex``.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, fields, replace
from pathlib import Path

import numpy as np

from famnn.model.core import geometry as G
from famnn.model.core.params import WorldParams
from famnn.sim.world import Obstacles, World, rect_segments

SCENARIO_DIR = Path(__file__).parent / "scenarios"
BUILTIN = ("static", "vehicles", "oscillating", "complex")


class ScenarioError(ValueError):
    """A scenario file that cannot be used; the message names the file, the key and the rule."""


@dataclass
class Scenario:
    name: str
    description: str
    arena: tuple
    params: WorldParams
    obstacles: Obstacles
    starts: np.ndarray
    targets: np.ndarray
    headings_deg: np.ndarray
    source: str = ""

    @property
    def n_vehicles(self) -> int:
        return len(self.starts)

    def world(self, controllers) -> World:
        return World(
            obstacles=self.obstacles,
            starts=self.starts,
            targets=self.targets,
            headings_deg=self.headings_deg,
            controllers=controllers,
            params=self.params,
        )


_TOP = {"name", "description", "arena", "boundary_walls", "params", "circle", "rect", "wall", "oscillator", "vehicle"}
_TABLES = {
    "circle": {"center": "point", "radius": "positive"},
    "rect": {"min": "point", "max": "point"},
    "wall": {"from": "point", "to": "point"},
    "oscillator": {"from": "point", "to": "point", "radius": "positive", "speed": "positive", "phase": "fraction"},
    "vehicle": {"start": "point", "target": "point", "heading_deg": "real"},
}
_OPTIONAL = {("oscillator", "phase"), ("vehicle", "heading_deg")}


def resolve(name_or_path) -> Path:
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        if not p.exists():
            raise ScenarioError(f"{p}: no such scenario file")
        return p
    if str(name_or_path) in BUILTIN:
        return SCENARIO_DIR / f"{name_or_path}.toml"
    raise ScenarioError(
        f"unknown scenario {str(name_or_path)!r}: give a path to a .toml file or one of {', '.join(BUILTIN)}"
    )


def _is_real(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)


def _value(src, where, key, kind, v):
    if kind == "point":
        if not (isinstance(v, list) and len(v) == 2 and all(_is_real(c) for c in v)):
            raise ScenarioError(f"{src}: {where}.{key} must be a point [x, y] of two numbers, not {v!r}")
        return [float(c) for c in v]
    if not _is_real(v):
        raise ScenarioError(f"{src}: {where}.{key} must be a number, not {v!r}")
    v = float(v)
    if kind == "positive" and v <= 0:
        raise ScenarioError(f"{src}: {where}.{key} must be positive, not {v!r}")
    if kind == "fraction" and not 0 <= v <= 1:
        raise ScenarioError(f"{src}: {where}.{key} must lie in [0, 1], not {v!r}")
    return v


def _params(src, table, base: WorldParams) -> WorldParams:
    if not isinstance(table, dict):
        raise ScenarioError(f"{src}: [params] must be a table, not {table!r}")
    known = {f.name for f in fields(WorldParams)}
    for k in table:
        if k not in known:
            raise ScenarioError(f"{src}: unknown key params.{k} (known: {', '.join(sorted(known))})")
    try:
        return replace(base, **table)
    except (TypeError, ValueError) as e:
        raise ScenarioError(f"{src}: [params]: {e}") from None


def parse(doc: dict, *, src: str, base: WorldParams | None = None) -> Scenario:
    """Build a :class:`Scenario` from a parsed TOML document, checking every key.

    The world's parameters are ``base`` (by default :class:`WorldParams`'s
    defaults; ``famnn run`` passes the ones the model was trained with) with
    the file's ``[params]`` on top.
    """
    for k in doc:
        if k not in _TOP:
            raise ScenarioError(f"{src}: unknown key {k!r} (known: {', '.join(sorted(_TOP))})")
    name = doc.get("name", Path(src).stem)
    if not isinstance(name, str):
        raise ScenarioError(f"{src}: name must be a string, not {name!r}")
    arena = doc.get("arena")
    if not (isinstance(arena, list) and len(arena) == 4 and all(_is_real(c) for c in arena)):
        raise ScenarioError(f"{src}: arena must be [x0, y0, x1, y1], not {arena!r}")
    x0, y0, x1, y1 = map(float, arena)
    if not (x1 > x0 and y1 > y0):
        raise ScenarioError(f"{src}: arena must have x1 > x0 and y1 > y0, not {arena!r}")
    params = _params(src, doc.get("params", {}), base or WorldParams())
    items = {}
    for tname, spec in _TABLES.items():
        rows = doc.get(tname, [])
        if not isinstance(rows, list):
            raise ScenarioError(f"{src}: {tname} must be an array of tables ([[{tname}]]), not {rows!r}")
        out = []
        for i, row in enumerate(rows):
            where = f"{tname}[{i}]"
            if not isinstance(row, dict):
                raise ScenarioError(f"{src}: {where} must be a table")
            for k in row:
                if k not in spec:
                    raise ScenarioError(f"{src}: unknown key {where}.{k} (known: {', '.join(spec)})")
            vals = {}
            for k, kind in spec.items():
                if k not in row:
                    if (tname, k) in _OPTIONAL:
                        continue
                    raise ScenarioError(f"{src}: {where} lacks the key {k!r}")
                vals[k] = _value(src, where, k, kind, row[k])
            out.append(vals)
        items[tname] = out
    if not items["vehicle"]:
        raise ScenarioError(f"{src}: a scenario needs at least one [[vehicle]]")
    segs = [rect_segments(*r["min"], *r["max"]) for r in items["rect"]]
    segs += [np.array([[*w["from"], *w["to"]]]) for w in items["wall"]]
    if doc.get("boundary_walls", True):
        segs.append(rect_segments(x0, y0, x1, y1))
    osc = items["oscillator"]
    for i, o in enumerate(osc):
        if o["speed"] > params.step_m:
            raise ScenarioError(
                f"{src}: oscillator[{i}].speed {o['speed']} exceeds the vehicles' step_m {params.step_m}:"
                " the paper's obstacles are no faster than the vehicles"
            )
    obstacles = Obstacles(
        circles=np.array([[*c["center"], c["radius"]] for c in items["circle"]], dtype=float).reshape(-1, 3),
        segments=np.concatenate(segs).reshape(-1, 4) if segs else np.zeros((0, 4)),
        osc_a=np.array([o["from"] for o in osc], dtype=float).reshape(-1, 2),
        osc_b=np.array([o["to"] for o in osc], dtype=float).reshape(-1, 2),
        osc_radius=np.array([o["radius"] for o in osc], dtype=float),
        osc_speed=np.array([o["speed"] for o in osc], dtype=float),
        osc_phase=np.array([o.get("phase", 0.0) for o in osc], dtype=float),
    )
    starts = np.array([v["start"] for v in items["vehicle"]])
    targets = np.array([v["target"] for v in items["vehicle"]])
    headings = []
    for s, t, v in zip(starts, targets, items["vehicle"]):
        d = t - s
        headings.append(v.get("heading_deg", float(np.degrees(np.arctan2(d[1], d[0])))))
    sc = Scenario(
        name=name,
        description=str(doc.get("description", "")),
        arena=(x0, y0, x1, y1),
        params=params,
        obstacles=obstacles,
        starts=starts,
        targets=targets,
        headings_deg=np.array(headings),
        source=src,
    )
    _check_placement(sc)
    return sc


def _check_placement(sc: Scenario):
    """Refuse starts or targets outside the arena or inside obstacles, and overlapping vehicles."""
    src = sc.source
    r = sc.params.vehicle_radius_m
    x0, y0, x1, y1 = sc.arena
    for what, pts in (("start", sc.starts), ("target", sc.targets)):
        for i, p in enumerate(pts):
            if not (x0 + r <= p[0] <= x1 - r and y0 + r <= p[1] <= y1 - r):
                raise ScenarioError(f"{src}: vehicle[{i}].{what} {p.tolist()} lies outside the arena {list(sc.arena)}")
        for i, g in enumerate(static_gap(sc.obstacles, pts, radius=r)):
            if g < 0:
                raise ScenarioError(
                    f"{src}: vehicle[{i}].{what} {pts[i].tolist()} lies inside or touches an obstacle"
                    f" (vehicle radius {r} m)"
                )
    d = np.linalg.norm(sc.starts[:, None] - sc.starts[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    if sc.n_vehicles > 1 and d.min() < 2 * r:
        i, j = np.unravel_index(np.argmin(d), d.shape)
        raise ScenarioError(f"{src}: vehicle[{i}] and vehicle[{j}] overlap at the start ({d[i, j]:.3f} m apart)")


def static_gap(ob: Obstacles, pts, *, radius: float, step: int = 0) -> np.ndarray:
    """Clearance of discs of ``radius`` at ``pts`` (n, 2) from the obstacles (vehicles ignored)."""
    pts = np.asarray(pts, dtype=float).reshape(-1, 2)
    return G.surface_distance(pts, ob.discs(step), ob.segments) - radius


def load(name_or_path, *, base: WorldParams | None = None) -> Scenario:
    path = resolve(name_or_path)
    try:
        doc = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{path}: not valid TOML: {e}") from None
    except UnicodeDecodeError as e:
        raise ScenarioError(f"{path}: not a text file: {e}") from None
    return parse(doc, src=str(path), base=base)
