"""The sensing kernel: its broad phase and its table layouts change no reading, to the last bit."""

import numpy as np
import pytest

from famnn.model.core.params import WorldParams
from famnn.model.core.sensors import free_distances, ray_angles, sense

P = WorldParams()


def scene(seed, n=6, k=10, s=6):
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-4, 4, (n, 2))
    heading = rng.uniform(0, 2 * np.pi, n)
    discs = np.c_[rng.uniform(-6, 6, (k, 2)), rng.uniform(0.1, 0.8, k)]
    segments = rng.uniform(-6, 6, (s, 4))
    segments[0] = [-6.0, -3.0, 6.0, -3.0]  # axis-aligned, as arena walls are
    return pos, heading, discs, segments


def bits(x):
    return np.asarray(x, dtype=float).view(np.uint64)


@pytest.mark.parametrize("seed", range(5))
def test_the_broad_phase_changes_no_reading(seed):
    pos, heading, discs, segments = scene(seed)
    near = free_distances(P, pos, heading, discs=discs, segments=segments)
    every = free_distances(P, pos, heading, discs=discs, segments=segments, reach=np.inf)
    assert (every <= near).all()  # cutting pairs can only lose hits beyond the reach
    R = P.sensor_range_m
    np.testing.assert_array_equal(bits(np.minimum(near, R)), bits(np.minimum(every, R)))
    assert np.isfinite(every).sum() > np.isfinite(near).sum() > 0  # the cut did drop far pairs


@pytest.mark.parametrize("seed", range(3))
def test_a_shared_table_reads_as_one_table_per_vehicle(seed):
    """The world shares one obstacle table; a batch has one per world: the same numbers give the same bits."""
    pos, heading, discs, segments = scene(seed)
    n = len(pos)
    shared = free_distances(P, pos, heading, discs=discs, segments=segments)
    per = free_distances(P, pos, heading, discs=np.tile(discs, (n, 1, 1)), segments=np.tile(segments, (n, 1, 1)))
    np.testing.assert_array_equal(bits(shared), bits(per))
    one = [free_distances(P, pos[i : i + 1], heading[i : i + 1], discs=discs, segments=segments) for i in range(n)]
    np.testing.assert_array_equal(bits(shared), bits(np.concatenate(one)))


def test_present_hides_a_disc_from_one_vehicle_only():
    pos = np.array([[0.0, 0.0], [0.0, 3.0]])
    heading = np.radians([90.0, -90.0])
    disc = np.array([[0.0, 1.5, 0.2]])  # between the two, straight ahead of both
    present = np.array([[True], [False]])
    t = free_distances(P, pos, heading, discs=disc, present=present)
    assert t[0, 2, 3] == pytest.approx(1.5 - 0.2 - P.sense_radius_m)
    assert np.isinf(t[1]).all()


def test_no_obstacle_reads_free_and_the_target_sets_x_t():
    obs = sense(P, np.zeros((1, 2)), np.radians([90.0]), np.array([[-3.0, 3.0]]))
    assert obs.x_o.tolist() == [[1.0] * 5]
    assert obs.rays.shape == (1, 5, P.rays_per_sensor) and (obs.rays == P.sensor_range_m).all()
    assert obs.target_bearing_deg[0] == pytest.approx(135.0)


def test_ray_angles_span_each_cone():
    a = np.degrees(ray_angles(7))
    np.testing.assert_allclose(a[:, 0] + 90, [15, 45, 75, 105, 135])
    np.testing.assert_allclose(a[:, -1] + 90, [45, 75, 105, 135, 165])
