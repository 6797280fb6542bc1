"""The geometry and sensing kernels, compiled (numba): the arithmetic of :mod:`.geometry`, to the last bit.

:mod:`famnn.model.core.geometry` states the geometry as broadcasting numpy expressions, and
:func:`famnn.model.core.sensors.free_distances_reference` the sensing built on it. Those are the
readable reference. This module computes the same numbers one vehicle (or point) at a time in
compiled loops, for the world, the batched worlds, training and the random-world generator:

* every value is computed with the same operations in the same order as the reference: a
  two-component dot product is ``x0 * y0 + x1 * y1`` and a norm ``sqrt(x0 * x0 + x1 * x1)``,
  as numpy's einsum and ``linalg.norm`` compute them; ``max``/``min`` are numpy's ``maximum``/
  ``minimum`` (:func:`_max`, :func:`_min`);
* numba's fastmath is off (its default), so no multiply-add is fused; ``error_model="numpy"``
  makes a float division by zero give inf or nan as in numpy, on which the capsule's side test
  relies (a ray parallel to a side);
* cos, sin and sqrt are libm's, which equal numpy's on every value tested (numpy's arctan2 and
  exp do not: the target bearing's arctan2 stays a numpy call in :mod:`.sensors`).

Quantities that do not depend on the ray are computed once per (vehicle, obstacle) pair where the
reference computes them per ray (``f = o - c`` and ``f.f - R^2`` of a disc, the capsule's side
offsets): the same double either way. ``tests/model/core/test_kernels.py`` pins every kernel to
the reference bit for bit (corner cases, seeded random scenes, property tests).

Every kernel releases the GIL (``nogil``), so independent batches can run on threads.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# Shared by every kernel of the project: cached compilation (numba writes the machine code
# beside the module, or in NUMBA_CACHE_DIR), no GIL, numpy's float semantics. fastmath stays off.
JIT = dict(cache=True, nogil=True, error_model="numpy")


@njit(inline="always", **JIT)
def _max(a, b):
    """``np.maximum(a, b)`` of two floats: nan if either is."""
    return a if (a >= b or a != a) else b


@njit(inline="always", **JIT)
def _min(a, b):
    """``np.minimum(a, b)`` of two floats: nan if either is."""
    return a if (a <= b or a != a) else b


@njit(inline="always", **JIT)
def _ray_disc(f0, f1, c, dx, dy):
    """:func:`.geometry.ray_discs` for one ray ``(dx, dy)``, given ``f = o - centre`` and ``c = f.f - R^2``."""
    b = f0 * dx + f1 * dy
    disc = b * b - c
    sq = np.sqrt(_max(disc, 0.0))
    hit = (disc >= 0.0) & (-b + sq >= 0.0)  # no branch: the ray loops vectorise
    return _max(-b - sq, 0.0) if hit else np.inf


@njit(inline="always", **JIT)
def point_segment(px, py, ax, ay, bx, by):
    """:func:`.geometry.point_segment_distance` of one point and one segment."""
    abx = bx - ax
    aby = by - ay
    L2 = _max(abx * abx + aby * aby, 1e-300)
    apx = px - ax
    apy = py - ay
    s = _min(_max((apx * abx + apy * aby) / L2, 0.0), 1.0)
    qx = px - (ax + s * abx)
    qy = py - (ay + s * aby)
    return np.sqrt(qx * qx + qy * qy)


@njit(**JIT)
def cast_rays(pos, heading, ray_rel, discs, disc_rows, segments, seg_rows, present, rs, reach, out):
    """Free distances ``out`` (n, 5, R) of n vehicles: :func:`.sensors.free_distances_reference`, compiled.

    Parameters
    ----------
    pos, heading : (n, 2) and (n,) poses.
    ray_rel : (5, R) ray angles relative to the heading (:func:`.sensors.ray_angles`).
    discs : (T, K, 3) disc tables (x, y, r); vehicle i reads table ``disc_rows[i]``.
    segments : (T2, S, 4) segment tables; vehicle i reads table ``seg_rows[i]``.
    present : (n, K) bool, which discs vehicle i sees; an empty (0, 0) array: all of them.
    rs, reach : the sense radius and the broad phase's cut.

    Notes
    -----
    Each vehicle is :func:`cast_vehicle`, which the batched step (:mod:`famnn.sim.batch`) calls too.
    """
    nq = ray_rel.shape[0] * ray_rel.shape[1]
    dx = np.empty(nq)
    dy = np.empty(nq)
    t = np.empty(nq)
    for i in range(pos.shape[0]):
        cast_vehicle(
            pos[i, 0], pos[i, 1], heading[i], ray_rel, discs, disc_rows[i], present, i,
            segments, seg_rows[i], rs, reach, dx, dy, t, out, i,
        )  # fmt: skip


@njit(inline="always", **JIT)
def cast_vehicle(ox, oy, h, ray_rel, discs, row, present, pi, segments, srow, rs, reach, dx, dy, t, out, oi):
    """The free distances of one vehicle at ``(ox, oy)`` heading ``h``, into ``out[oi]`` (5, R).

    It reads disc table ``discs[row]`` (seeing disc k where ``present[pi, k]``, or every disc when
    ``present`` is empty) and segment table ``segments[srow]``; ``dx``, ``dy``, ``t`` are scratch
    of 5 R. The one ray caster of the project: :func:`cast_rays` and the batched step call it.

    Notes
    -----
    The rays' directions are computed only once an obstacle is within reach: with none, every ray
    is free (inf) whatever its direction.

    Broad phase per (vehicle, obstacle) pair as the reference: a disc whose inflated surface
    (``|c - o| - (r + rs)``), or a segment whose distance less ``rs``, is farther than ``reach``
    is not cast. A segment the vehicle's disc overlaps (distance ``<= rs``) reads 0 on every ray.
    Each ray keeps the minimum over the obstacles cast, which is the reference's whatever the order.
    """
    n_cones, R = ray_rel.shape
    nq = n_cones * R
    K = discs.shape[1]
    S = segments.shape[1]
    every = present.shape[0] == 0
    for q in range(nq):
        t[q] = np.inf
    aimed = False  # the ray directions, computed when the first obstacle is within reach
    for k in range(K):
        if not every and not present[pi, k]:
            continue
        cx = discs[row, k, 0]
        cy = discs[row, k, 1]
        Rk = discs[row, k, 2] + rs
        ex = cx - ox
        ey = cy - oy
        if not np.sqrt(ex * ex + ey * ey) - Rk <= reach:
            continue
        if not aimed:
            _aim(h, ray_rel, dx, dy)
            aimed = True
        f0 = ox - cx
        f1 = oy - cy
        c = (f0 * f0 + f1 * f1) - Rk * Rk
        for q in range(nq):
            t[q] = _min(t[q], _ray_disc(f0, f1, c, dx[q], dy[q]))
    for k in range(S):
        ax = segments[srow, k, 0]
        ay = segments[srow, k, 1]
        bx = segments[srow, k, 2]
        by = segments[srow, k, 3]
        dist = point_segment(ox, oy, ax, ay, bx, by)
        if not dist - rs <= reach:
            continue
        if dist <= rs:  # the vehicle's disc overlaps the capsule's core: nothing is free
            for q in range(nq):
                t[q] = _min(t[q], 0.0)
            continue
        if not aimed:
            _aim(h, ray_rel, dx, dy)
            aimed = True
        # :func:`.geometry.ray_capsules`: the two end discs, then the two sides of the core.
        fa0 = ox - ax
        fa1 = oy - ay
        ca = (fa0 * fa0 + fa1 * fa1) - rs * rs
        fb0 = ox - bx
        fb1 = oy - by
        cb = (fb0 * fb0 + fb1 * fb1) - rs * rs
        abx = bx - ax
        aby = by - ay
        L = np.sqrt(abx * abx + aby * aby)
        Lm = _max(L, 1e-300)
        ux = abx / Lm
        uy = aby / Lm
        nx = -uy
        ny = ux
        on = ox * nx + oy * ny
        rp = 1.0 * rs  # the side offsets (sign * r) * n, sign = +1 and -1
        rm = -1.0 * rs
        num_p = ((ax + rp * nx) * nx + (ay + rp * ny) * ny) - on
        num_m = ((ax + rm * nx) * nx + (ay + rm * ny) * ny) - on
        for q in range(nq):
            ddx = dx[q]
            ddy = dy[q]
            best = _min(_ray_disc(fa0, fa1, ca, ddx, ddy), _ray_disc(fb0, fb1, cb, ddx, ddy))
            denom = ddx * nx + ddy * ny
            for num in (num_p, num_m):
                tt = num / denom  # inf or nan where the ray runs parallel to the side
                s = ((ox + tt * ddx) - ax) * ux + ((oy + tt * ddy) - ay) * uy
                ok = (tt >= 0.0) & (s >= 0.0) & (s <= L) & np.isfinite(tt)
                best = _min(best, tt if ok else np.inf)
            t[q] = _min(t[q], best)
    for q in range(nq):
        out[oi, q // R, q % R] = t[q]


@njit(inline="always", **JIT)
def _aim(h, ray_rel, dx, dy):
    """The world directions ``(cos, sin)`` of the rays at ``h + ray_rel`` (:func:`.sensors.ray_directions`)."""
    R = ray_rel.shape[1]
    for q in range(dx.shape[0]):
        a = h + ray_rel[q // R, q % R]
        dx[q] = np.cos(a)
        dy[q] = np.sin(a)


@njit(**JIT)
def surface_gaps(p, discs, disc_rows, segments, seg_rows, out):
    """:func:`.geometry.surface_distance` of points ``p`` (n, 2), compiled, into ``out`` (n,).

    ``discs`` (T, K, 3) and ``segments`` (T2, S, 4) are tables; point i reads table
    ``disc_rows[i]`` and ``seg_rows[i]``. Negative inside a disc; inf with no obstacle.
    """
    for i in range(p.shape[0]):
        out[i] = surface_gap(p[i, 0], p[i, 1], discs, disc_rows[i], segments, seg_rows[i])


@njit(inline="always", **JIT)
def surface_gap(px, py, discs, row, segments, srow):
    """:func:`.geometry.surface_distance` of one point to disc table ``discs[row]`` and segment table
    ``segments[srow]``: the one clearance of the project (:func:`surface_gaps` and the batched step)."""
    K = discs.shape[1]
    S = segments.shape[1]
    dmin = np.inf
    for k in range(K):
        ex = px - discs[row, k, 0]
        ey = py - discs[row, k, 1]
        dmin = _min(dmin, np.sqrt(ex * ex + ey * ey) - discs[row, k, 2])
    gap = _min(np.inf, dmin) if K else np.inf
    smin = np.inf
    for k in range(S):
        smin = _min(
            smin,
            point_segment(
                px, py, segments[srow, k, 0], segments[srow, k, 1], segments[srow, k, 2], segments[srow, k, 3]
            ),
        )
    if S:
        gap = _min(gap, smin)
    return gap


def surface_distance(p, discs, segments, *, rows=None) -> np.ndarray:
    """:func:`.geometry.surface_distance` by :func:`surface_gaps`: distance (n,) from points ``p`` (n, 2)
    to the nearest disc surface or segment.

    ``discs`` (K, 3) and ``segments`` (S, 4) are shared by the points, or hold one table per
    point (3-D); with ``rows`` (n,), one table per world, point ``i`` reading table ``rows[i]``.
    """
    p = np.ascontiguousarray(p, dtype=float).reshape(-1, 2)
    n = len(p)
    out = np.empty(n)
    dt, dr = table_rows(discs, 3, n, rows)
    st, sr = table_rows(segments, 4, n, rows)
    surface_gaps(p, dt, dr, st, sr, out)
    return out


def table_rows(tables, width: int, n: int, rows=None) -> tuple[np.ndarray, np.ndarray]:
    """Obstacle tables as a contiguous (T, K, width) array, with the table row each of n vehicles reads.

    ``tables`` is None (no obstacle), one table (K, width) for all, one per vehicle
    (n, K, width), or, with ``rows`` (n,), one per world (W, K, width).
    """
    if tables is None:
        return np.zeros((1, 0, width)), np.zeros(n, dtype=np.int64)
    tables = np.ascontiguousarray(tables, dtype=float)
    if rows is not None:
        return tables, np.ascontiguousarray(rows, dtype=np.int64)
    if tables.ndim == 2 or len(tables) == 1:
        return tables.reshape(1, -1, width), np.zeros(n, dtype=np.int64)
    if len(tables) != n:
        raise ValueError(f"one obstacle table per vehicle is needed; got {len(tables)} for {n} vehicles")
    return tables, np.arange(n, dtype=np.int64)


@njit(**JIT)
def read_cones(
    t, pos, target, heading, atan, action_rad, sensor_range, gate_lo, gated, detected_max, rays, x_o, x_t, bearing, dist
):
    """:func:`.sensors.readings_reference`, compiled, but for the arctan2 (``atan``, numpy's).

    From the free distances ``t`` (n, 5, R): the capped ``rays``, ``x_o`` (n, 5), the target's
    ``dist`` (n,), ``bearing`` (n,) in degrees and ``x_t`` (n, 5); each vehicle is :func:`read_vehicle`.
    """
    for i in range(t.shape[0]):
        b, d = read_vehicle(
            t, i, pos[i, 0], pos[i, 1], target[i, 0], target[i, 1], heading[i], atan[i], action_rad,
            sensor_range, gate_lo, gated, detected_max, rays, i, x_o, x_t, i,
        )  # fmt: skip
        bearing[i] = b
        dist[i] = d


@njit(inline="always", **JIT)
def read_vehicle(
    t, ti, ox, oy, tx, ty, h, atan, action_rad, sensor_range, gate_lo, gated, detected_max, rays, ri, x_o, x_t, xi
):
    """The readings of one vehicle from its free distances ``t[ti]`` (5, R): ``rays[ri]``, ``x_o[xi]``,
    ``x_t[xi]``; returns (bearing in degrees, target distance). The one reading of the project
    (:func:`read_cones` and the batched step).

    The reference's operations in its order: ``degrees(atan - heading) + 90`` wrapped by
    ``mod 360``, then ``clip((1 + cos(theta_k - radians(bearing))) / 2, 0, 1)``.
    """
    n_cones = t.shape[1]
    R = t.shape[2]
    dx = tx - ox
    dy = ty - oy
    d = np.sqrt(dx * dx + dy * dy)
    gate = sensor_range
    if gated:
        gate = _min(_max(d, gate_lo), sensor_range)
    for c in range(n_cones):
        near = np.inf
        for r in range(R):
            v = _min(t[ti, c, r], sensor_range)
            rays[ri, c, r] = v
            near = _min(near, v)
        x_o[xi, c] = detected_max * near / sensor_range if near < gate else 1.0
    b = np.mod(np.degrees(atan - h) + 90.0, 360.0)
    phi = np.radians(b)
    for c in range(n_cones):
        x_t[xi, c] = _min(_max((1.0 + np.cos(action_rad[c] - phi)) / 2.0, 0.0), 1.0)
    return b, d
