import numpy as np
import pytest

from famnn.model.core.params import WorldParams
from famnn.sim.world import Obstacles, World

P = WorldParams()  # range 2 m, sense radius 0.2 + 0.15, detected readings scaled by 0.5


def world_with(obstacles, *, target=(0.0, 100.0), heading=90.0, params=P):
    return World(
        obstacles=obstacles,
        starts=[[0.0, 0.0]],
        targets=[target],
        headings_deg=[heading],
        controllers=[None],
        params=params,
    )


def test_disc_straight_ahead():
    w = world_with(Obstacles(circles=np.array([[0.0, 1.5, 0.2]])))
    obs = w.sense()
    # Centre ray: 1.5 - 0.2 - 0.35 = 0.95 m of free travel.
    assert obs.rays[0, 2, 3] == pytest.approx(0.95)
    # Edge rays of cones 2 and 4 (15 degrees off the disc's bearing) also hit the inflated disc:
    # t = D cos 15 - sqrt(R^2 - D^2 sin^2 15), R = 0.55, D = 1.5.
    d15 = 1.5 * np.cos(np.radians(15)) - np.sqrt(0.55**2 - (1.5 * np.sin(np.radians(15))) ** 2)
    assert obs.rays[0, 1, -1] == pytest.approx(d15)
    expected = [1.0, 0.5 * d15 / 2, 0.5 * 0.95 / 2, 0.5 * d15 / 2, 1.0]
    np.testing.assert_allclose(obs.x_o[0], expected)


def test_wall_ahead_gives_each_cone_its_nearest_ray():
    w = world_with(Obstacles(segments=np.array([[-5.0, 1.0, 5.0, 1.0]])))
    obs = w.sense()
    side = 1.0 - 0.35  # the inflated wall's near side
    # Cone 1 (15-45 degrees): the nearest ray is at 45 degrees; cone 3: straight up.
    near = [side / np.sin(np.radians(a)) for a in (45, 75, 90, 75, 45)]
    np.testing.assert_allclose(obs.rays[0].min(axis=1), near)
    np.testing.assert_allclose(obs.x_o[0], 0.5 * np.array(near) / 2)


def test_heading_rotates_the_cones():
    # Disc at bearing -18.4 degrees (right, slightly behind) of a vehicle facing north; its
    # inflated radius 0.55 spans +-20.3 degrees, up to 1.9 degrees: below cone 1 (15-45), unseen.
    ob = Obstacles(circles=np.array([[1.5, -0.5, 0.2]]))
    assert world_with(ob).sense().x_o[0].tolist() == [1.0] * 5
    # Facing north-east, it spans bearings 6.3..46.9 degrees: cones 1 and 2 see it.
    x = world_with(ob, heading=45.0).sense().x_o[0]
    assert (x < 1.0).tolist() == [True, True, False, False, False]


def test_out_of_range_reads_free():
    w = world_with(Obstacles(circles=np.array([[0.0, 2.6, 0.2]])))  # free travel 2.05 > 2
    assert w.sense().x_o[0].tolist() == [1.0] * 5


def test_range_gate_at_the_target():
    ob = Obstacles(circles=np.array([[0.0, 1.5, 0.2]]))  # free travel 0.95 ahead
    assert world_with(ob, target=(0.0, 1.0)).sense().x_o[0][2] < 1.0  # gate 1.0 > 0.95
    assert world_with(ob, target=(0.0, 0.9)).sense().x_o[0].tolist() == [1.0] * 5  # gate 0.9
    # The gate never drops below 2 steps + reach radius = 0.8 m.
    close = Obstacles(circles=np.array([[0.0, 1.2, 0.2]]))  # free travel 0.65
    assert world_with(close, target=(0.0, 0.1)).sense().x_o[0][2] < 1.0
    off = WorldParams(gate_at_target=False)
    assert world_with(ob, target=(0.0, 0.9), params=off).sense().x_o[0][2] < 1.0


def test_other_vehicles_are_obstacles():
    w = World(
        obstacles=Obstacles(),
        starts=[[0.0, 0.0], [0.0, 1.5]],
        targets=[[0, 100], [0, -100]],
        headings_deg=[90.0, -90.0],
        controllers=[None, None],
        params=P,
    )
    x = w.sense().x_o
    # Each sees the other straight ahead: free travel 1.5 - 0.2 - 0.35.
    assert x[0, 2] == pytest.approx(0.5 * 0.95 / 2) and x[1, 2] == pytest.approx(0.5 * 0.95 / 2)


def test_temperature_and_bearing():
    w = world_with(Obstacles(), target=(-3.0, 3.0))  # north-west, vehicle facing north
    obs = w.sense()
    assert obs.target_bearing_deg[0] == pytest.approx(135.0)
    assert obs.target_distance_m[0] == pytest.approx(np.hypot(3, 3))
    np.testing.assert_allclose(obs.x_t[0], (1 + np.cos(np.radians(np.array([30, 60, 90, 120, 150]) - 135))) / 2)
