"""The compiled kernels give the numpy reference's numbers to the last bit.

:func:`famnn.model.core.sensors.free_distances` (the kernel :func:`~famnn.model.core.kernels.cast_rays`)
against :func:`~famnn.model.core.sensors.free_distances_reference`, and
:func:`famnn.model.core.kernels.surface_distance` against :func:`famnn.model.core.geometry.surface_distance`:
corner cases by name (rays grazing a disc or a capsule, rays parallel to a side, a vehicle inside
an obstacle, degenerate segments, the broad phase's edge), then seeded random scenes and property tests.
"""

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from famnn.model.core import geometry as G
from famnn.model.core import kernels as K
from famnn.model.core.params import WorldParams
from famnn.model.core.sensors import free_distances, free_distances_reference, ray_angles, readings, readings_reference

P = WorldParams()
RS = P.sense_radius_m


def bits(x):
    return np.ascontiguousarray(x, dtype=float).view(np.uint64)


def same_readings(pos, heading, discs=None, segments=None, present=None, reach=None):
    got = free_distances(P, pos, heading, discs=discs, segments=segments, present=present, reach=reach)
    ref = free_distances_reference(P, pos, heading, discs=discs, segments=segments, present=present, reach=reach)
    np.testing.assert_array_equal(bits(got), bits(ref))
    return got


def ray_world_direction(heading, cone, ray):
    a = heading + ray_angles(P.rays_per_sensor)[cone, ray]
    return np.array([np.cos(a), np.sin(a)])


# -- corner cases -------------------------------------------------------------------------------


@pytest.mark.parametrize("side", [-1.0, 1.0])
@pytest.mark.parametrize("nudge", [-1e-12, 0.0, 1e-12])
def test_a_ray_grazing_a_disc(side, nudge):
    """A disc whose inflated surface touches one ray's line: the discriminant sits at 0, either side of it."""
    heading = 0.3
    d = ray_world_direction(heading, 2, 1)
    n = np.array([-d[1], d[0]])
    r = 0.5
    centre = 3.0 * d + side * (r + RS + nudge) * n
    got = same_readings(np.zeros((1, 2)), np.array([heading]), discs=np.array([[*centre, r]]))
    assert np.isfinite(got).any()  # the disc is in view of the neighbouring rays


@pytest.mark.parametrize("nudge", [-1e-12, 0.0, 1e-12])
def test_a_ray_grazing_a_capsule_end_and_side(nudge):
    """A segment along a ray, offset by the sense radius: the ray runs along the capsule's side."""
    heading = 0.0
    d = ray_world_direction(heading, 2, 0)
    n = np.array([-d[1], d[0]])
    a = 2.0 * d + (RS + nudge) * n
    b = 5.0 * d + (RS + nudge) * n
    same_readings(np.zeros((1, 2)), np.array([heading]), segments=np.array([[*a, *b]]))


@pytest.mark.parametrize("heading", [0.0, np.pi / 2, np.pi, 1.5 * np.pi])
def test_rays_parallel_to_axis_aligned_walls(heading):
    """Arena walls are axis-aligned: a ray along one divides by zero (inf or nan), which must not count."""
    walls = np.array([[0.0, 0.0, 20.0, 0.0], [20.0, 0.0, 20.0, 20.0], [20.0, 20.0, 0.0, 20.0], [0.0, 20.0, 0.0, 0.0]])
    pos = np.array([[1.0, 1.0], [10.0, 10.0], [19.0, 1.0], [1.0, 19.0]])
    same_readings(pos, np.full(4, heading), segments=walls)


def test_a_vehicle_inside_a_disc_and_overlapping_a_segment():
    discs = np.array([[0.0, 0.0, 1.0]])
    segments = np.array([[3.0, -1.0, 3.0, 1.0]])
    pos = np.array([[0.2, 0.1], [3.0 - RS / 2, 0.0], [3.0 - RS, 0.0]])  # inside; overlapping; just touching
    got = same_readings(pos, np.zeros(3), discs=discs, segments=segments)
    assert (got[0] == 0.0).all() and (got[1] == 0.0).all()


def test_a_zero_length_segment_is_a_disc():
    same_readings(np.array([[0.0, 0.0]]), np.array([0.0]), segments=np.array([[2.0, 0.1, 2.0, 0.1]]))


def test_an_obstacle_at_the_edge_of_the_broad_phase():
    """Discs whose inflated surface lies at the reach, and a hair either side of it."""
    reach = P.sensor_range_m + RS
    r = 0.4
    dist = np.array([reach - 1e-9, reach, reach + 1e-9]) + r + RS
    discs = np.c_[dist, np.zeros(3), np.full(3, r)]
    for k in range(3):
        same_readings(np.zeros((1, 2)), np.array([0.0]), discs=discs[k : k + 1])


def test_no_obstacle_and_present_masks():
    pos = np.array([[0.0, 0.0], [1.0, 0.0]])
    got = same_readings(pos, np.zeros(2))
    assert np.isinf(got).all()
    discs = np.array([[0.0, 0.0, 0.3], [1.0, 0.0, 0.3], [2.0, 0.0, 0.3]])
    present = np.array([[False, True, True], [True, False, True]])  # a vehicle does not see itself
    same_readings(pos, np.zeros(2), discs=discs, present=present)


def test_one_table_per_world_by_rows():
    """A batch passes (W, K, 3) tables and the row each vehicle reads: the gathered tables' readings."""
    rng = np.random.default_rng(7)
    discs = np.c_[rng.uniform(-5, 5, (4, 6, 2)), rng.uniform(0.2, 0.8, (4, 6, 1))]
    segments = rng.uniform(-5, 5, (4, 3, 4))
    rows = np.array([3, 0, 0, 2])
    pos, heading = rng.uniform(-3, 3, (4, 2)), rng.uniform(0, 2 * np.pi, 4)
    got = free_distances(P, pos, heading, discs=discs, segments=segments, rows=rows)
    ref = free_distances_reference(P, pos, heading, discs=discs[rows], segments=segments[rows])
    np.testing.assert_array_equal(bits(got), bits(ref))


def test_one_table_per_vehicle_must_match_the_vehicles():
    with pytest.raises(ValueError, match="one obstacle table per vehicle is needed; got 3 for 2 vehicles"):
        free_distances(P, np.zeros((2, 2)), np.zeros(2), discs=np.zeros((3, 1, 3)))
    with pytest.raises(ValueError, match="free_distances needs one heading per position; got 3 for 2"):
        free_distances(P, np.zeros((2, 2)), np.zeros(3))


# -- seeded random scenes -----------------------------------------------------------------------


def scene(rng, n, k, s):
    pos = rng.uniform(-4, 4, (n, 2))
    heading = rng.uniform(0, 2 * np.pi, n)
    discs = np.c_[rng.uniform(-6, 6, (k, 2)), rng.uniform(0.1, 0.8, k)]
    segments = rng.uniform(-6, 6, (s, 4))
    if s:
        segments[0] = [-6.0, -3.0, 6.0, -3.0]  # axis-aligned, as arena walls are
    return pos, heading, discs, segments


@pytest.mark.parametrize("seed", range(8))
def test_random_scenes_read_the_same_bits(seed):
    rng = np.random.default_rng(seed)
    pos, heading, discs, segments = scene(rng, 40, 14, 6)
    same_readings(pos, heading, discs=discs, segments=segments)
    same_readings(pos, heading, discs=discs, segments=segments, reach=np.inf)
    # headings on the axes, where the walls' sides are parallel to rays
    same_readings(pos, np.round(heading / (np.pi / 2)) * (np.pi / 2), discs=discs, segments=segments)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 6),
    k=st.integers(0, 5),
    s=st.integers(0, 4),
)
def test_property_free_distances_equal_the_reference(seed, n, k, s):
    rng = np.random.default_rng(seed)
    pos, heading, discs, segments = scene(rng, n, k, s)
    same_readings(pos, heading, discs=discs if k else None, segments=segments if s else None)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(0, 5), s=st.integers(0, 4))
def test_property_surface_distance_equals_the_reference(seed, k, s):
    rng = np.random.default_rng(seed)
    p = rng.uniform(-7, 7, (30, 2))
    discs = np.c_[rng.uniform(-6, 6, (k, 2)), rng.uniform(0.1, 0.8, k)]
    segments = rng.uniform(-6, 6, (s, 4))
    np.testing.assert_array_equal(
        bits(K.surface_distance(p, discs, segments)), bits(G.surface_distance(p, discs, segments))
    )


def test_surface_distance_at_corners_and_per_world_tables():
    """Points on a disc's surface, at a segment's ends, on a degenerate segment; then tables by rows."""
    discs = np.array([[0.0, 0.0, 1.0], [5.0, 5.0, 0.5]])
    segments = np.array([[2.0, -1.0, 2.0, 1.0], [4.0, 4.0, 4.0, 4.0]])
    p = np.array([[1.0, 0.0], [0.0, 0.0], [2.0, 1.0], [2.0, 3.0], [4.0, 4.0], [5.5, 5.0], [1e6, 1e6]])
    np.testing.assert_array_equal(
        bits(K.surface_distance(p, discs, segments)), bits(G.surface_distance(p, discs, segments))
    )
    assert np.isinf(K.surface_distance(p, np.zeros((0, 3)), np.zeros((0, 4)))).all()
    tables = np.stack([discs, discs[::-1] + 1.0])
    segs = np.stack([segments, segments + 0.5])
    rows = np.array([1, 0, 1, 1, 0, 0, 1])
    np.testing.assert_array_equal(
        bits(K.surface_distance(p, tables, segs, rows=rows)), bits(G.surface_distance(p, tables[rows], segs[rows]))
    )


# -- readings ------------------------------------------------------------------------------------


def same_observation(p, t, pos, target, heading):
    got = readings(p, t, pos, target, heading)
    ref = readings_reference(p, t, pos, target, heading)
    for f in ("x_t", "x_o", "rays", "target_bearing_deg", "target_distance_m"):
        np.testing.assert_array_equal(bits(getattr(got, f)), bits(getattr(ref, f)), err_msg=f)
    return got


@pytest.mark.parametrize("gate", [True, False])
def test_readings_at_their_corners(gate):
    """Free, touching and capped rays; the target on the vehicle, straight ahead, behind; the gate's edges."""
    p = dataclasses.replace(P, gate_at_target=gate)
    R, n_r = p.sensor_range_m, p.rays_per_sensor
    t = np.full((6, 5, n_r), np.inf)
    t[1] = 0.0  # touching
    t[2] = R  # exactly at the range
    t[3, :, 0] = np.nextafter(R, 0)  # a hair inside it
    lo = 2 * p.step_m + p.reach_radius_m
    t[4] = lo  # at the gate's lower edge
    t[5, 2] = 1.0
    pos = np.zeros((6, 2))
    target = np.array([[0.0, 0.0], [0.0, 5.0], [0.0, -5.0], [lo, 0.0], [np.nextafter(lo, 0), 0.0], [-3.0, 1e-300]])
    heading = np.array([0.0, np.pi / 2, np.pi / 2, 0.0, 2 * np.pi - 1e-16, np.pi])
    got = same_observation(p, t, pos, target, heading)
    assert (got.x_o[0] == 1.0).all() and (got.x_o[1] == 0.0).all()


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 12), gate=st.booleans())
def test_property_observations_equal_the_reference(seed, n, gate):
    p = dataclasses.replace(P, gate_at_target=gate)
    rng = np.random.default_rng(seed)
    t = rng.uniform(0, 1.5 * p.sensor_range_m, (n, 5, p.rays_per_sensor))
    t[rng.random(t.shape) < 0.3] = np.inf
    pos, target = rng.uniform(-10, 10, (n, 2)), rng.uniform(-10, 10, (n, 2))
    same_observation(p, t, pos, target, rng.uniform(-4 * np.pi, 4 * np.pi, n))
