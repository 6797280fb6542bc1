import numpy as np
import pytest

from famnn.model.core import geometry as G
from famnn.sim import scenario as SC
from famnn.sim.run import make_controllers, run_world

SEEDS = range(20)


@pytest.mark.parametrize("name", SC.BUILTIN)
def test_every_vehicle_reaches_its_target_in_19_of_20_seeds(model, name):
    sc = SC.load(name)
    ok = 0
    for seed in SEEDS:
        r = run_world(sc.world(make_controllers(model, n=sc.n_vehicles, seed=seed)), record=False)
        ok += all(o == "reached" for o in r.outcomes)
    assert ok >= 19, f"{name}: all vehicles reached in only {ok} of 20 seeds"


def _segments_cross(p, q, a, b):
    def orient(u, v, w):
        return np.sign((v[0] - u[0]) * (w[1] - u[1]) - (v[1] - u[1]) * (w[0] - u[0]))

    return orient(p, q, a) != orient(p, q, b) and orient(a, b, p) != orient(a, b, q)


def _segment_gap(p, q, a, b):
    """Distance between segments p-q and a-b (no crossing assumed)."""
    pts = np.array([p, q])
    d1 = G.point_segment_distance(pts, np.array([a]), np.array([b])).min()
    d2 = G.point_segment_distance(np.array([a, b]), np.array([p]), np.array([q])).min()
    return min(d1, d2)


@pytest.mark.parametrize("name", SC.BUILTIN)
def test_no_scene_is_easy(name):
    """Every vehicle's straight segment crosses an obstacle, another path or an oscillation range."""
    sc = SC.load(name)
    r = sc.params.vehicle_radius_m
    ob = sc.obstacles
    x0, y0, x1, y1 = sc.arena
    boundary = {tuple(s) for s in [[x0, y0, x1, y0], [x1, y0, x1, y1], [x1, y1, x0, y1], [x0, y1, x0, y0]]}
    for i, (s, t) in enumerate(zip(sc.starts, sc.targets)):
        reasons = []
        for cx, cy, cr in ob.circles:
            if G.point_segment_distance(np.array([[cx, cy]]), s[None], t[None])[0, 0] < cr + r:
                reasons.append("circle")
        for seg in ob.segments:
            if tuple(seg) not in boundary and (
                _segments_cross(s, t, seg[:2], seg[2:]) or _segment_gap(s, t, seg[:2], seg[2:]) < r
            ):
                reasons.append("wall")
        for a, b, orad in zip(ob.osc_a, ob.osc_b, ob.osc_radius):
            if _segments_cross(s, t, a, b) or _segment_gap(s, t, a, b) < orad + r:
                reasons.append("oscillator")
        for j, (s2, t2) in enumerate(zip(sc.starts, sc.targets)):
            if j != i and _segments_cross(s, t, s2, t2):
                reasons.append("vehicle path")
        assert reasons, f"{name}: vehicle {i} could drive straight to its target"


def test_scenario_names_and_paths_resolve(tmp_path):
    assert SC.resolve("static").name == "static.toml"
    p = tmp_path / "mine.toml"
    p.write_text(SC.resolve("static").read_text())
    assert SC.load(p).name == "static"


BASE = """
arena = [0.0, 0.0, 10.0, 10.0]
[[vehicle]]
start = [1.0, 1.0]
target = [9.0, 9.0]
"""


@pytest.mark.parametrize(
    ("text", "msg"),
    [
        ("colour = 'red'\n" + BASE, "unknown key 'colour'"),
        (
            BASE + "[[circle]]\ncenter = [5.0, 5.0]\nradius = 1.0\nsize = 2\n",
            "unknown key circle[0].size (known: center, radius)",
        ),
        (BASE + "[[circle]]\ncenter = [5.0, 5.0]\nradius = 'big'\n", "circle[0].radius must be a number, not 'big'"),
        (
            BASE + "[[circle]]\ncenter = 5.0\nradius = 1.0\n",
            "circle[0].center must be a point [x, y] of two numbers, not 5.0",
        ),
        (BASE + "[[circle]]\ncenter = [5.0, 5.0]\n", "circle[0] lacks the key 'radius'"),
        (
            BASE + "[[circle]]\ncenter = [1.0, 1.5]\nradius = 0.5\n",
            "vehicle[0].start [1.0, 1.0] lies inside or touches an obstacle",
        ),
        (
            BASE + "[[circle]]\ncenter = [9.0, 9.0]\nradius = 0.5\n",
            "vehicle[0].target [9.0, 9.0] lies inside or touches an obstacle",
        ),
        (
            BASE + "[[oscillator]]\nfrom = [3.0, 5.0]\nto = [7.0, 5.0]\nradius = 0.4\nspeed = 0.3\n",
            "oscillator[0].speed 0.3 exceeds the vehicles' step_m 0.2",
        ),
        (
            BASE + "[[vehicle]]\nstart = [1.2, 1.0]\ntarget = [5.0, 9.0]\n",
            "vehicle[0] and vehicle[1] overlap at the start (0.200 m apart)",
        ),
        (BASE + "[params]\nstep_m = -1.0\n", "[params]: world step_m must be positive, not -1.0"),
        (BASE + "[params]\nwarp = 9\n", "unknown key params.warp"),
        ("arena = [0.0, 0.0, 10.0]\n", "arena must be [x0, y0, x1, y1], not [0.0, 0.0, 10.0]"),
        ("arena = [0.0, 0.0, 10.0, 10.0]\n", "a scenario needs at least one [[vehicle]]"),
        (BASE.replace("[9.0, 9.0]", "[12.0, 9.0]"), "vehicle[0].target [12.0, 9.0] lies outside the arena"),
        ("arena = [\n", "not valid TOML"),
    ],
)
def test_bad_scenarios_name_the_file_and_the_key(tmp_path, text, msg):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(SC.ScenarioError) as e:
        SC.load(p)
    assert str(e.value).startswith(f"{p}: ")
    assert msg in str(e.value)


def test_unknown_scenario_name():
    with pytest.raises(SC.ScenarioError) as e:
        SC.load("nowhere")
    assert str(e.value) == (
        "unknown scenario 'nowhere': give a path to a .toml file or one of static, vehicles, oscillating, complex"
    )
