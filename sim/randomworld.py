"""Seeded random worlds for the navigation benchmark (docs/benchmark.md).

The generator, with its defaults (``RandomWorldSpec``):

* a square arena of ``arena_m`` with walls round it;
* one vehicle starting in the lower-left corner box and a target in the
  upper-right one (``corner_box_m`` square, ``margin_m`` from the walls),
  with a random initial heading;
* ``n_circles`` static discs of radius uniform in ``radius_m``, centres
  uniform over the arena, none closer than ``clear_m`` to the start or the
  target;
* ``n_oscillators`` discs oscillating horizontally or vertically (even odds)
  over an amplitude uniform in ``osc_amplitude_m``, at a speed that is a
  fraction ``osc_speed_fraction`` of the vehicle's step, whose whole sweep
  stays ``clear_m`` from the start and the target;
* a path is guaranteed: the static obstacles, inflated by the vehicle radius,
  are rasterised at ``grid_m``, and a world without an 8-connected path from
  start to target is drawn again. The same grid gives the shortest
  collision-free path length, the yardstick of path lengths. Moving obstacles
  do not enter the path check: they sweep, they do not wall off.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from famnn.model.core import geometry as G
from famnn.model.core import kernels as K
from famnn.model.core.kernels import JIT
from famnn.model.core.params import WorldParams
from famnn.sim.scenario import Scenario
from famnn.sim.world import Obstacles, rect_segments


@dataclass(frozen=True)
class RandomWorldSpec:
    arena_m: float = 20.0
    n_circles: int = 12
    radius_m: tuple = (0.4, 1.2)
    n_oscillators: int = 2
    osc_radius_m: tuple = (0.3, 0.5)
    osc_amplitude_m: tuple = (2.0, 5.0)
    osc_speed_fraction: tuple = (0.3, 0.6)
    margin_m: float = 1.0
    corner_box_m: float = 3.0
    clear_m: float = 1.0
    grid_m: float = 0.1
    max_tries: int = 200


def occupancy(obstacles: Obstacles, arena, *, inflate: float, grid_m: float, reference: bool = False):
    """Boolean grid (ny, nx) of cells whose centre is within ``inflate`` of a static obstacle.

    ``reference``: the distances by numpy (:func:`famnn.model.core.geometry.surface_distance`), not the kernel.
    """
    x0, y0, x1, y1 = arena
    xs = np.arange(x0 + grid_m / 2, x1, grid_m)
    ys = np.arange(y0 + grid_m / 2, y1, grid_m)
    if reference:
        P = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
        gap = G.surface_distance(P, obstacles.circles, obstacles.segments)
        return (gap < inflate).reshape(len(ys), len(xs)), xs, ys
    occ = np.zeros((len(ys), len(xs)), dtype=np.bool_)
    circles = np.ascontiguousarray(obstacles.circles, dtype=float).reshape(-1, 3)
    segments = np.ascontiguousarray(obstacles.segments, dtype=float).reshape(-1, 4)
    _occupy(xs, ys, circles, segments, float(inflate), float(grid_m), occ)
    return occ, xs, ys


@njit(**JIT)
def _occupy(xs, ys, circles, segments, inflate, grid_m, occ):
    """Mark in ``occ`` (ny, nx) the cells whose centre lies within ``inflate`` of a circle or a segment.

    A cell is occupied when its gap to the nearest obstacle (:func:`famnn.model.core.geometry.surface_distance`)
    is below ``inflate``, which is when its gap to some obstacle is: so each obstacle marks the
    cells of its bounding box, widened by ``inflate`` and two cells, with the gap computed as
    :func:`famnn.model.core.kernels.surface_gap` computes it (the same doubles, so the same grid;
    tests/sim/test_randomworld.py), and the cells beyond the box, which cannot be that close, are
    never computed.
    """
    nx = len(xs)
    ny = len(ys)
    for k in range(circles.shape[0]):
        cx = circles[k, 0]
        cy = circles[k, 1]
        r = circles[k, 2]
        w = r + inflate
        i0, i1 = _span(xs[0], grid_m, nx, cx - w, cx + w)
        j0, j1 = _span(ys[0], grid_m, ny, cy - w, cy + w)
        for j in range(j0, j1):
            ey = ys[j] - cy
            for i in range(i0, i1):
                ex = xs[i] - cx
                if np.sqrt(ex * ex + ey * ey) - r < inflate:
                    occ[j, i] = True
    for k in range(segments.shape[0]):
        ax = segments[k, 0]
        ay = segments[k, 1]
        bx = segments[k, 2]
        by = segments[k, 3]
        i0, i1 = _span(xs[0], grid_m, nx, min(ax, bx) - inflate, max(ax, bx) + inflate)
        j0, j1 = _span(ys[0], grid_m, ny, min(ay, by) - inflate, max(ay, by) + inflate)
        for j in range(j0, j1):
            for i in range(i0, i1):
                if K.point_segment(xs[i], ys[j], ax, ay, bx, by) < inflate:
                    occ[j, i] = True


@njit(inline="always", **JIT)
def _span(first, grid_m, n, lo, hi):
    """The cell indices [i0, i1) of a grid of ``n`` centres from ``first`` every ``grid_m`` that cover
    [lo, hi], widened by two cells each side (the centres are arange's, not exact multiples)."""
    if not (lo <= hi):  # nan: every cell
        return 0, n
    a = np.floor((lo - first) / grid_m) - 2.0
    b = np.ceil((hi - first) / grid_m) + 3.0
    i0 = 0 if a < 0.0 else (n if a > n else int(a))
    i1 = 0 if b < 0.0 else (n if b > n else int(b))
    return i0, i1


def _neighbour_pairs(free, idx, dy, dx):
    """Index pairs of free cells (y, x) and (y + dy, x + dx), with dy >= 0, no corner cutting."""
    ny, nx = free.shape
    ys, yd = slice(0, ny - dy), slice(dy, ny)
    xs, xd = slice(max(0, -dx), nx - max(0, dx)), slice(max(0, dx), nx - max(0, -dx))
    ok = free[ys, xs] & free[yd, xd]
    if dy and dx:
        ok &= free[ys, xd] & free[yd, xs]
    return idx[ys, xs][ok], idx[yd, xd][ok]


def _cell(p, xs, ys, grid_m):
    """The grid cell (row, column) of point ``p``, clipped to the grid."""
    ny, nx = len(ys), len(xs)
    return int(np.clip(round((p[1] - ys[0]) / grid_m), 0, ny - 1)), int(
        np.clip(round((p[0] - xs[0]) / grid_m), 0, nx - 1)
    )


def shortest_path_length(obstacles: Obstacles, arena, start, target, *, inflate: float, grid_m: float) -> float:
    """Length of the shortest 8-connected grid path between free cells, or inf.

    A step to one of the 4 side neighbours costs ``grid_m``, to one of the 4 diagonal ones
    ``sqrt(2) * grid_m``, and a diagonal step may not cut a corner (both cells beside it must be
    free). The search is :func:`_grid_dijkstra`, compiled; it returns the double scipy's sparse
    Dijkstra returns (:func:`shortest_path_length_reference`): both give each cell the minimum,
    over its settled neighbours, of ``d[u] + w``, and float addition is monotone, so the value
    does not depend on the order cells are settled in (tests/sim/test_randomworld.py).
    """
    occ, xs, ys = occupancy(obstacles, arena, inflate=inflate, grid_m=grid_m)
    s, t = _cell(start, xs, ys, grid_m), _cell(target, xs, ys, grid_m)
    if occ[s] or occ[t]:
        return float("inf")
    return float(_grid_dijkstra(~occ, s[0], s[1], t[0], t[1], 1.0 * grid_m, np.sqrt(2) * grid_m))


@njit(inline="always", **JIT)
def _heap_push(keys, cells, n, key, cell):
    """Push (key, cell) onto the binary min-heap of ``n`` entries in ``keys``/``cells``; return the new size."""
    i = n
    while i > 0:
        parent = (i - 1) >> 1
        if keys[parent] <= key:
            break
        keys[i] = keys[parent]
        cells[i] = cells[parent]
        i = parent
    keys[i] = key
    cells[i] = cell
    return n + 1


@njit(inline="always", **JIT)
def _heap_drop(keys, cells, n):
    """Remove the top of the heap of ``n`` entries (read it first); return the new size."""
    n -= 1
    key = keys[n]
    cell = cells[n]
    i = 0
    while True:
        c = 2 * i + 1
        if c >= n:
            break
        if c + 1 < n and keys[c + 1] < keys[c]:
            c += 1
        if keys[c] >= key:
            break
        keys[i] = keys[c]
        cells[i] = cells[c]
        i = c
    keys[i] = key
    cells[i] = cell
    return n


@njit(**JIT)
def _grid_dijkstra(free, sy, sx, ty, tx, side, diagonal):
    """Dijkstra over the free cells of ``free`` (ny, nx) from (sy, sx) to (ty, tx); inf without a path.

    A binary heap in two arrays, with lazy deletion: a cell is pushed each time its distance
    improves (at most once per incoming edge, 8 per cell) and skipped when popped settled. The
    grid is copied with a border of blocked cells, and cells are flat indices, so a neighbour is an
    offset and needs no bounds check.

    Any order of settling cells with equal keys gives every cell the same double: a cell's
    distance is the minimum of ``d[u] + w`` over its neighbours settled before it, and ``d + w > d``.
    """
    ny, nx = free.shape
    W = nx + 2
    ok = np.zeros((ny + 2) * W, dtype=np.bool_)
    for y in range(ny):
        for x in range(nx):
            ok[(y + 1) * W + x + 1] = free[y, x]
    N = ok.shape[0]
    dist = np.full(N, np.inf)
    done = np.zeros(N, dtype=np.bool_)
    keys = np.empty(8 * ny * nx + 1)
    cells = np.empty(8 * ny * nx + 1, dtype=np.int64)
    s = (sy + 1) * W + sx + 1
    t = (ty + 1) * W + tx + 1
    dist[s] = 0.0
    n = _heap_push(keys, cells, 0, 0.0, s)
    sides = (-W, -1, 1, W)
    while n > 0:
        d = keys[0]
        k = cells[0]
        n = _heap_drop(keys, cells, n)
        if done[k]:
            continue
        done[k] = True
        if k == t:
            return d
        nd = d + side
        for o in sides:
            v = k + o
            if ok[v] and not done[v] and nd < dist[v]:
                dist[v] = nd
                n = _heap_push(keys, cells, n, nd, v)
        nd = d + diagonal
        for oy in (-W, W):
            for ox in (-1, 1):
                v = k + oy + ox
                # no corner cutting: both cells beside the diagonal step must be free
                if ok[v] and not done[v] and ok[k + ox] and ok[k + oy] and nd < dist[v]:
                    dist[v] = nd
                    n = _heap_push(keys, cells, n, nd, v)
    return np.inf


def shortest_path_length_reference(
    obstacles: Obstacles, arena, start, target, *, inflate: float, grid_m: float
) -> float:
    """:func:`shortest_path_length` by numpy and scipy's sparse Dijkstra: the reference of the compiled search."""
    occ, xs, ys = occupancy(obstacles, arena, inflate=inflate, grid_m=grid_m, reference=True)
    ny, nx = occ.shape
    idx = np.arange(ny * nx).reshape(ny, nx)
    free = ~occ
    rows, cols, w = [], [], []
    for dy, dx, cost in ((0, 1, 1.0), (1, 0, 1.0), (1, 1, np.sqrt(2)), (1, -1, np.sqrt(2))):
        ia, ib = _neighbour_pairs(free, idx, dy, dx)
        rows.append(ia)
        cols.append(ib)
        w.append(np.full(len(ia), cost * grid_m))
    r, c, ww = np.concatenate(rows), np.concatenate(cols), np.concatenate(w)
    graph = coo_matrix(
        (np.concatenate([ww, ww]), (np.concatenate([r, c]), np.concatenate([c, r]))), shape=(ny * nx,) * 2
    ).tocsr()

    s, t = _cell(start, xs, ys, grid_m), _cell(target, xs, ys, grid_m)
    if occ[s] or occ[t]:
        return float("inf")
    d = dijkstra(graph, indices=idx[s], min_only=True)
    return float(d[idx[t]])


def random_world(
    seed: int, *, spec: RandomWorldSpec | None = None, params: WorldParams | None = None, reference: bool = False
):
    """One random world as a :class:`Scenario`, and its shortest path length.

    ``reference``: the path check by numpy and scipy (:func:`shortest_path_length_reference`); the
    same world and the same length, slower (``famnn bench-nav`` times both).
    """
    spec = spec or RandomWorldSpec()
    params = params or WorldParams()
    rng = np.random.default_rng(seed)
    A = spec.arena_m
    arena = (0.0, 0.0, A, A)
    lo, hi = spec.margin_m, spec.margin_m + spec.corner_box_m
    for _ in range(spec.max_tries):
        start = rng.uniform(lo, hi, 2)
        target = A - rng.uniform(lo, hi, 2)
        circles = []
        while len(circles) < spec.n_circles:
            r = rng.uniform(*spec.radius_m)
            c = rng.uniform(0.0, A, 2)
            if min(np.linalg.norm(c - start), np.linalg.norm(c - target)) - r >= spec.clear_m + params.vehicle_radius_m:
                circles.append([*c, r])
        osc_a, osc_b, osc_r = [], [], []
        while len(osc_a) < spec.n_oscillators:
            r = rng.uniform(*spec.osc_radius_m)
            amp = rng.uniform(*spec.osc_amplitude_m)
            c = rng.uniform(r + 0.5, A - r - 0.5, 2)
            axis = np.array([1.0, 0.0]) if rng.random() < 0.5 else np.array([0.0, 1.0])
            a = np.clip(c - axis * amp / 2, r + 0.3, A - r - 0.3)
            b = np.clip(c + axis * amp / 2, r + 0.3, A - r - 0.3)
            seg_a, seg_b = a[None], b[None]
            need = spec.clear_m + r + params.vehicle_radius_m
            if G.point_segment_distance(np.array([start, target]), seg_a, seg_b).min() >= need:
                osc_a.append(a)
                osc_b.append(b)
                osc_r.append(r)
        speed = rng.uniform(*spec.osc_speed_fraction, size=len(osc_a)) * params.step_m
        obstacles = Obstacles(
            circles=np.array(circles, dtype=float).reshape(-1, 3),
            segments=rect_segments(0.0, 0.0, A, A),
            osc_a=np.array(osc_a, dtype=float).reshape(-1, 2),
            osc_b=np.array(osc_b, dtype=float).reshape(-1, 2),
            osc_radius=np.array(osc_r, dtype=float),
            osc_speed=speed,
            osc_phase=rng.uniform(0.0, 1.0, size=len(osc_a)),
        )
        search = shortest_path_length_reference if reference else shortest_path_length
        L = search(obstacles, arena, start, target, inflate=params.vehicle_radius_m, grid_m=spec.grid_m)
        if np.isfinite(L):
            sc = Scenario(
                name=f"random-{seed}",
                description="seeded random world",
                arena=arena,
                params=params,
                obstacles=obstacles,
                starts=start[None],
                targets=target[None],
                headings_deg=np.array([rng.uniform(0.0, 360.0)]),
                source=f"random_world({seed})",
            )
            return sc, L
    raise RuntimeError(f"random world {seed}: no world with a path in {spec.max_tries} draws")
