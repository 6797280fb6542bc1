import numpy as np
import pytest

from famnn.model.controller import FloatController
from famnn.model.core.params import WorldParams
from famnn.model.noise import UniformNoise
from famnn.sim.motion import COLLISION, REACHED, STOPPED, TIMEOUT
from famnn.sim.run import run_world
from famnn.sim.world import Obstacles, OscillatorPaths, World, oscillator_positions, rect_segments


def single(obstacles, controller, *, start=(0.0, 0.0), target=(0.0, 100.0), heading=90.0, **params):
    return World(
        obstacles=obstacles,
        starts=[start],
        targets=[target],
        headings_deg=[heading],
        controllers=[controller],
        params=WorldParams(**params),
    )


def test_straight_into_a_wall_collides_on_the_fifth_step(fixed_action):
    w = single(Obstacles(segments=np.array([[-5.0, 1.1, 5.0, 1.1]])), fixed_action(3))
    r = run_world(w)
    # y = 0.2 k; the disc (r = 0.2) touches y = 1.1 first at y = 1.0, the fifth step.
    assert r.outcomes == ["collision"] and r.steps[0] == 5
    assert w.status[0] == COLLISION


def test_actions_turn_the_heading(fixed_action):
    w = single(Obstacles(), fixed_action(1), max_steps=1)
    w.step()
    # A1 is 30 degrees in the vehicle frame: a 60-degree turn to the right.
    assert np.degrees(w.heading[0]) == pytest.approx(30.0)
    np.testing.assert_allclose(w.pos[0], 0.2 * np.array([np.cos(np.radians(30)), np.sin(np.radians(30))]))


def test_reached_and_timeout(fixed_action):
    r = run_world(single(Obstacles(), fixed_action(3), target=(0.0, 1.9)))
    assert r.outcomes == ["reached"] and r.steps[0] == 8  # y = 1.6 is the first within 0.4 m of 1.9
    r = run_world(single(Obstacles(), fixed_action(3), max_steps=3))
    assert r.outcomes == ["timeout"] and r.steps[0] == 3


@pytest.mark.parametrize(("policy", "turned"), [("stop", 0.0), ("rotate", 90.0)])
def test_a_boxed_in_vehicle_stops(model, policy, turned):
    box = Obstacles(segments=rect_segments(-0.5, -0.5, 0.5, 0.5))
    ctrl = FloatController(model, noise=UniformNoise(seed=0))
    w = single(box, ctrl, blocked_policy=policy, stop_patience=4)
    act, obs, dec = w.step()
    assert dec[0].stop[0] and dec[0].o_class[0] == 31 and dec[0].action[0] == 0
    assert np.degrees(w.heading[0]) % 360 == pytest.approx((90.0 + turned) % 360)
    np.testing.assert_array_equal(w.pos[0], [0.0, 0.0])
    r = run_world(w)
    assert r.outcomes == ["stopped"] and w.status[0] == STOPPED and r.steps[0] == 4


def test_oscillator_triangle_wave():
    ob = Obstacles(
        osc_a=np.array([[0.0, 0.0]]),
        osc_b=np.array([[2.0, 0.0]]),
        osc_radius=np.array([0.3]),
        osc_speed=np.array([0.5]),
        osc_phase=np.array([0.25]),
    )
    xs = [ob.oscillator_positions(k)[0, 0] for k in range(8)]
    np.testing.assert_allclose(xs, [0.5, 1.0, 1.5, 2.0, 1.5, 1.0, 0.5, 0.0])


def test_oscillator_paths_give_oscillator_positions_to_the_bit_step_after_step():
    rng = np.random.default_rng(5)
    a = rng.uniform(-10, 10, (40, 3, 2))
    b = a + rng.uniform(-4, 4, (40, 3, 2))
    b[0, 0] = a[0, 0]  # a zero-length path (the clamp of its length)
    speed, phase = rng.uniform(0, 0.7, (40, 3)), rng.uniform(0, 1.5, (40, 3))
    paths = OscillatorPaths(a, b, speed, phase)
    table = np.full((40, 5, 3), np.nan)  # the batch's disc table: the paths fill a view of it
    for step in [*range(0, 300, 7), 10**6 + 3]:
        paths.into(step, table[:, 2:, :2])
        assert np.array_equal(table[:, 2:, :2], oscillator_positions(a, b, speed, phase, step))
        assert np.isnan(table[:, :2]).all() and np.isnan(table[:, 2:, 2]).all()  # nothing else written
        rows = np.array([39, 0, 7])  # the batch's tail: some worlds only
        got = paths.at_rows(step, rows)
        assert np.array_equal(got, oscillator_positions(a[rows], b[rows], speed[rows], phase[rows], step))


def test_vehicles_colliding_with_each_other(fixed_action):
    w = World(
        obstacles=Obstacles(),
        starts=[[0.0, 0.0], [0.0, 1.0]],
        targets=[[0, 100], [0, -100]],
        headings_deg=[90.0, -90.0],
        controllers=[fixed_action(3), fixed_action(3)],
        params=WorldParams(),
    )
    r = run_world(w)
    assert r.outcomes == ["collision", "collision"] and list(r.steps) == [2, 2]


def test_reached_vehicles_leave_the_world(fixed_action):
    w = World(
        obstacles=Obstacles(),
        starts=[[0.0, 0.0], [0.0, 3.0]],
        targets=[[0, 0.8], [0, -100]],
        headings_deg=[90.0, -90.0],
        controllers=[fixed_action(3), fixed_action(3)],
        params=WorldParams(max_steps=40),
    )
    run_world(w)
    assert w.status[0] == REACHED and w.status[1] == TIMEOUT


@pytest.mark.parametrize(
    ("kwargs", "exc", "msg"),
    [
        ({"step_m": 0}, ValueError, "world step_m must be positive, not 0"),
        ({"step_m": "a"}, TypeError, "world step_m must be a real number, not 'a'"),
        ({"max_steps": 0}, ValueError, "world max_steps must be a positive integer, not 0"),
        ({"blocked_policy": "fly"}, ValueError, "world blocked_policy must be 'stop' or 'rotate', not 'fly'"),
        ({"remove_reached": 1}, TypeError, "world remove_reached must be a bool, not 1"),
        ({"detected_reading_max": 1.5}, ValueError, "world detected_reading_max must lie in (0, 1], not 1.5"),
        (
            {"sensor_range_m": 0.1},
            ValueError,
            "world sensor_range_m (0.1) must exceed step_m (0.2): a vehicle must see at least one step ahead",
        ),
    ],
)
def test_world_parameter_errors(kwargs, exc, msg):
    with pytest.raises(exc) as e:
        WorldParams(**kwargs)
    assert str(e.value) == msg
