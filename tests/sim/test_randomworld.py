"""World generation compiled: the occupancy grid and the shortest-path doubles of the numpy/scipy reference."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from famnn.model.core import geometry as G
from famnn.model.core.params import WorldParams
from famnn.sim import randomworld as R
from famnn.sim.world import Obstacles, rect_segments

SPEC = R.RandomWorldSpec()
PARAMS = WorldParams()
ARENA = (0.0, 0.0, SPEC.arena_m, SPEC.arena_m)


def reference_occupancy(obstacles, *, inflate, grid_m):
    occ, xs, ys = R.occupancy(obstacles, ARENA, inflate=inflate, grid_m=grid_m)
    P = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    ref = (G.surface_distance(P, obstacles.circles, obstacles.segments) < inflate).reshape(occ.shape)
    np.testing.assert_array_equal(R.occupancy(obstacles, ARENA, inflate=inflate, grid_m=grid_m, reference=True)[0], ref)
    return occ, ref


def obstacles(circles, segments=None):
    return Obstacles(
        circles=np.array(circles, dtype=float).reshape(-1, 3),
        segments=rect_segments(*ARENA) if segments is None else np.array(segments, dtype=float).reshape(-1, 4),
        osc_a=np.zeros((0, 2)),
        osc_b=np.zeros((0, 2)),
        osc_radius=np.zeros(0),
        osc_speed=np.zeros(0),
        osc_phase=np.zeros(0),
    )


def both_lengths(obs, start, target, grid_m=SPEC.grid_m):
    kw = dict(inflate=PARAMS.vehicle_radius_m, grid_m=grid_m)
    return (
        R.shortest_path_length(obs, ARENA, start, target, **kw),
        R.shortest_path_length_reference(obs, ARENA, start, target, **kw),
    )


def test_an_empty_arena_is_the_octile_distance():
    got, ref = both_lengths(obstacles([]), (2.0, 2.0), (18.0, 10.0))
    assert got == ref
    xs = ys = np.arange(SPEC.grid_m / 2, SPEC.arena_m, SPEC.grid_m)
    (sy, sx), (ty, tx) = R._cell((2.0, 2.0), xs, ys, SPEC.grid_m), R._cell((18.0, 10.0), xs, ys, SPEC.grid_m)
    dy, dx = abs(ty - sy), abs(tx - sx)
    assert got == pytest.approx(SPEC.grid_m * (abs(dx - dy) + min(dx, dy) * np.sqrt(2)), rel=1e-12)


def test_a_wall_with_no_gap_has_no_path():
    wall = [[10.0, 0.0, 10.0, 20.0], *rect_segments(*ARENA).tolist()]
    assert both_lengths(obstacles([], wall), (2.0, 2.0), (18.0, 18.0)) == (np.inf, np.inf)


def test_a_start_or_target_in_an_obstacle_has_no_path():
    obs = obstacles([[2.0, 2.0, 1.0]])
    assert both_lengths(obs, (2.0, 2.0), (18.0, 18.0)) == (np.inf, np.inf)
    assert both_lengths(obs, (18.0, 18.0), (2.0, 2.0)) == (np.inf, np.inf)


def test_no_corner_cutting_through_a_diagonal_gap():
    """Two discs touching diagonally: the 8-connected search may not slip between them."""
    obs = obstacles([[10.0, 10.0, 1.0], [11.6, 11.6, 1.0], [8.4, 8.4, 1.0]])
    got, ref = both_lengths(obs, (3.0, 17.0), (17.0, 3.0))
    assert got == ref and np.isfinite(got)


def test_the_same_point_is_length_zero():
    assert both_lengths(obstacles([]), (5.0, 5.0), (5.0, 5.0)) == (0.0, 0.0)


@pytest.mark.parametrize("seed", range(12))
def test_random_worlds_give_the_reference_grid_and_length(seed):
    sc, L = R.random_world(seed, spec=SPEC, params=PARAMS)
    occ, ref = reference_occupancy(sc.obstacles, inflate=PARAMS.vehicle_radius_m, grid_m=SPEC.grid_m)
    np.testing.assert_array_equal(occ, ref)
    got, want = both_lengths(sc.obstacles, sc.starts[0], sc.targets[0])
    assert got == want == L  # the same double


@pytest.mark.parametrize("grid_m", [0.25, 0.5])
def test_coarser_grids_give_the_reference_length(grid_m):
    """Coarse grids make many equal-length paths: the value must not depend on the order cells settle in."""
    rng = np.random.default_rng(11)
    for _ in range(5):
        c = np.c_[rng.uniform(2, 18, (15, 2)), rng.uniform(0.3, 1.5, 15)]
        got, ref = both_lengths(obstacles(c), (1.5, 1.5), (18.5, 18.5), grid_m=grid_m)
        assert got == ref


@pytest.mark.parametrize("seed", [0, 5, 9])
def test_the_reference_generator_draws_the_same_world(seed):
    sc, L = R.random_world(seed, spec=SPEC, params=PARAMS)
    ref, Lr = R.random_world(seed, spec=SPEC, params=PARAMS, reference=True)
    assert L == Lr
    for f in ("circles", "segments", "osc_a", "osc_b", "osc_radius", "osc_speed", "osc_phase"):
        np.testing.assert_array_equal(getattr(sc.obstacles, f), getattr(ref.obstacles, f))
    np.testing.assert_array_equal(sc.starts, ref.starts)
    np.testing.assert_array_equal(sc.headings_deg, ref.headings_deg)


# -- the occupancy grid marked obstacle by obstacle ------------------------------------------------


def test_cells_at_the_edge_of_an_obstacle_box_are_marked_as_the_reference_marks_them():
    """Discs and segments whose inflated edge falls on cell centres, beyond the arena, and degenerate ones."""
    g = SPEC.grid_m
    circles = [[5.05, 5.05, 0.5 - PARAMS.vehicle_radius_m + 1e-15], [-0.4, 10.0, 0.6], [19.95, 19.95, 0.0]]
    segments = [[3.0, 3.0, 3.0, 3.0], [2.0, 17.0, 9.0, 12.5], [0.05, 8.0, 0.05 + 4 * g, 8.0], [25.0, 25.0, 30.0, 30.0]]
    occ, ref = reference_occupancy(obstacles(circles, segments), inflate=PARAMS.vehicle_radius_m, grid_m=g)
    np.testing.assert_array_equal(occ, ref)
    assert occ.any()


@settings(max_examples=25, deadline=None)
@given(
    circles=st.lists(
        st.tuples(st.floats(-2.0, 22.0), st.floats(-2.0, 22.0), st.floats(0.0, 3.0)), min_size=0, max_size=6
    ),
    segments=st.lists(st.tuples(*[st.floats(-2.0, 22.0)] * 4), min_size=0, max_size=4),
    inflate=st.floats(0.0, 1.0),
    grid_m=st.sampled_from([0.1, 0.25, 0.5]),
)
def test_the_occupancy_grid_is_the_references_on_drawn_obstacles(circles, segments, inflate, grid_m):
    occ, ref = reference_occupancy(obstacles(circles, segments), inflate=inflate, grid_m=grid_m)
    np.testing.assert_array_equal(occ, ref)
