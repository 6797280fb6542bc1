"""The sensor model: five ultrasonic cones and the target sensor, as the controller sees them.

One kernel senses for the navigation world, the batched worlds and training: given the
vehicles' poses and the obstacles as discs and segments, it casts each cone's rays
(:func:`free_distances`) and turns the free distances into an :class:`Observation`
(:func:`readings`). The world frame has angles anticlockwise from +x; the vehicle frame has
90 degrees straight ahead (Figure 1).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from famnn.model.core import geometry as G
from famnn.model.core import kernels as K
from famnn.model.core import situations as S
from famnn.model.core.params import WorldParams


@dataclass
class Observation:
    """What the sensors give one or more vehicles (n rows).

    Attributes
    ----------
    x_t : (n, 5) temperature vector X_T in [0, 1].
    x_o : (n, 5) normalised distance vector X_O in [0, 1]; 1.0 means free.
    rays : (n, 5, R) free distance along each ray of each cone, in metres.
    target_bearing_deg : (n,) target bearing in the vehicle frame (90 = ahead).
    target_distance_m : (n,) distance to the target.
    range_m : the sensor range.
    """

    x_t: np.ndarray
    x_o: np.ndarray
    rays: np.ndarray
    target_bearing_deg: np.ndarray
    target_distance_m: np.ndarray
    range_m: float

    def row(self, k: int) -> Observation:
        """The observation of vehicle ``k`` alone (one row)."""
        return Observation(
            x_t=self.x_t[k : k + 1],
            x_o=self.x_o[k : k + 1],
            rays=self.rays[k : k + 1],
            target_bearing_deg=self.target_bearing_deg[k : k + 1],
            target_distance_m=self.target_distance_m[k : k + 1],
            range_m=self.range_m,
        )


def cone_offsets_deg(rays_per_sensor: int) -> np.ndarray:
    """Angles (R,) of a cone's rays from its axis, spread evenly across the 30-degree cone."""
    return np.linspace(-S.SENSOR_HALF_WIDTH_DEG, S.SENSOR_HALF_WIDTH_DEG, rays_per_sensor)


def ray_angles(rays_per_sensor: int) -> np.ndarray:
    """Ray angles (5, R) in radians in the vehicle frame, relative to straight ahead."""
    return np.radians(S.ACTION_DEG[:, None] - 90.0 + cone_offsets_deg(rays_per_sensor)[None, :])


def ray_directions(heading, rays_per_sensor: int) -> np.ndarray:
    """Unit directions (n, 5, R, 2) in the world frame of the rays of vehicles heading ``heading`` (n,) radians."""
    ang = np.asarray(heading)[:, None, None] + ray_angles(rays_per_sensor)[None]
    return np.stack([np.cos(ang), np.sin(ang)], axis=-1)


def _min_into(t, v, tp):
    """t[v[i]] = min(t[v[i]], tp[i]) for pairs sorted by vehicle ``v``."""
    starts = np.flatnonzero(np.r_[True, v[1:] != v[:-1]])
    rows = v[starts]
    t[rows] = np.minimum(t[rows], np.minimum.reduceat(tp, starts, axis=0))


def free_distances(p: WorldParams, pos, heading, *, discs=None, segments=None, present=None, reach=None, rows=None):
    """Free travel (n, 5, R) of the sensing disc of each vehicle along each of its rays.

    Parameters
    ----------
    p : the sensor model's parameters (range, sense radius, rays per cone).
    pos : (n, 2) vehicle positions; ``heading`` (n,) their headings in radians.
    discs : (K, 3) or (n, K, 3) discs x, y, r: static circles, oscillators, other vehicles;
        one table for every vehicle, or one per vehicle.
    segments : (S, 4) or (n, S, 4) segments ax, ay, bx, by (walls, rectangle sides).
    present : (n, K) which discs each vehicle sees (default: all); a vehicle does not see itself.
    reach : the broad phase's cut (default ``sensor_range_m + sense_radius_m``); ``inf`` casts
        every pair.
    rows : (n,) ints, optional. With it, ``discs`` (W, K, 3) and ``segments`` (W, S, 4) hold one
        table per world, and vehicle ``i`` reads table ``rows[i]`` (a batch senses its active
        worlds without gathering their tables).

    Returns
    -------
    t : (n, 5, R) the distance each ray's vehicle could travel before its disc, inflated by the
        clearance, touches an obstacle; ``inf`` when nothing is in the way.

    Notes
    -----
    Broad phase: an obstacle whose inflated surface is farther than ``reach`` from the vehicle
    cannot shorten a reading (readings are capped at the sensor range), so rays are cast only
    for the (vehicle, obstacle) pairs within reach, and each vehicle takes the minimum over its
    pairs. The narrow phase is the same arithmetic for every pair, so the readings do not depend
    on which other pairs were cast, to the last bit.

    The rays are cast by the compiled kernel :func:`famnn.model.core.kernels.cast_rays`, which
    computes what :func:`free_distances_reference` computes, to the last bit.
    """
    pos = np.ascontiguousarray(pos, dtype=float).reshape(-1, 2)
    n = len(pos)
    heading = np.ascontiguousarray(heading, dtype=float).reshape(-1)
    if len(heading) != n:
        raise ValueError(f"free_distances needs one heading per position; got {len(heading)} for {n}")
    rs = p.sense_radius_m
    reach = p.sensor_range_m + rs if reach is None else float(reach)
    discs, disc_rows = K.table_rows(discs, 3, n, rows)
    segments, seg_rows = K.table_rows(segments, 4, n, rows)
    if present is None:
        present = _EVERY
    else:
        present = np.ascontiguousarray(np.broadcast_to(present, (n, discs.shape[1])), dtype=np.bool_)
    out = np.empty((n, 5, p.rays_per_sensor))
    K.cast_rays(
        pos, heading, _ray_rel(p.rays_per_sensor), discs, disc_rows, segments, seg_rows, present, rs, reach, out
    )
    return out


_EVERY = np.zeros((0, 0), dtype=np.bool_)


@functools.cache
def _ray_rel(rays_per_sensor: int) -> np.ndarray:
    r = ray_angles(rays_per_sensor)
    r.flags.writeable = False
    return r


def free_distances_reference(p: WorldParams, pos, heading, *, discs=None, segments=None, present=None, reach=None):
    """:func:`free_distances` in numpy: the readable reference that the compiled kernel is pinned to.

    The same parameters and result as :func:`free_distances` (without ``rows``); the kernel
    (:func:`famnn.model.core.kernels.cast_rays`) gives the same bits (tests/model/core/test_kernels.py).

    Parameters
    ----------
    p : the sensor model's parameters (range, sense radius, rays per cone).
    pos : (n, 2) vehicle positions; ``heading`` (n,) their headings in radians.
    discs : (K, 3) or (n, K, 3) discs x, y, r: static circles, oscillators, other vehicles;
        one table for every vehicle, or one per vehicle.
    segments : (S, 4) or (n, S, 4) segments ax, ay, bx, by (walls, rectangle sides).
    present : (n, K) which discs each vehicle sees (default: all); a vehicle does not see itself.
    reach : the broad phase's cut (default ``sensor_range_m + sense_radius_m``); ``inf`` casts
        every pair.

    Returns
    -------
    t : (n, 5, R) the distance each ray's vehicle could travel before its disc, inflated by the
        clearance, touches an obstacle; ``inf`` when nothing is in the way.

    Notes
    -----
    Broad phase: an obstacle whose inflated surface is farther than ``reach`` from the vehicle
    cannot shorten a reading (readings are capped at the sensor range), so rays are cast only
    for the (vehicle, obstacle) pairs within reach, and each vehicle takes the minimum over its
    pairs. The narrow phase is the same arithmetic for every pair, so the readings do not depend
    on which other pairs were cast, to the last bit.
    """
    pos = np.asarray(pos, dtype=float).reshape(-1, 2)
    n = len(pos)
    d = ray_directions(heading, p.rays_per_sensor)
    origin = np.broadcast_to(pos[:, None, None, :], d.shape)
    rs = p.sense_radius_m
    reach = p.sensor_range_m + rs if reach is None else reach
    t = np.full(d.shape[:-1], np.inf)
    if discs is not None and discs.shape[-2]:
        discs = np.broadcast_to(discs, (n,) + discs.shape[-2:])
        radii = discs[..., 2] + rs
        surface = np.linalg.norm(discs[..., :2] - pos[:, None, :], axis=-1) - radii
        near = surface <= reach
        if present is not None:
            near &= present
        v, k = np.nonzero(near)  # the (vehicle, disc) pairs worth casting, by vehicle
        if len(v):
            tp = G.ray_discs(origin[v], d[v], discs[v, k, None, None, None, :2], radii[v, k, None, None, None])
            _min_into(t, v, tp[..., 0])
    if segments is not None and segments.shape[-2]:
        segments = np.broadcast_to(segments, (n,) + segments.shape[-2:])
        ds = G.point_segment_distance(pos, segments[..., :2], segments[..., 2:]) - rs
        v, k = np.nonzero(ds <= reach)
        if len(v):
            s = segments[v, k, None, None, None]  # (P, 1, 1, 1, 4)
            tp = G.ray_capsules(origin[v], d[v], s[..., :2], s[..., 2:], rs)
            _min_into(t, v, tp[..., 0])
    return t


def readings(p: WorldParams, t, pos, target, heading) -> Observation:
    """The Observation of vehicles at ``pos`` from their rays' free distances ``t`` (n, 5, R).

    Caps the rays at the sensor range, turns the nearest echo of each cone into
    X_O (1.0 when free or gated beyond the target), and the target bearing into X_T.
    Computed by :func:`famnn.model.core.kernels.read_cones`, to the last bit
    :func:`readings_reference`; the bearing's arctan2 stays numpy's (numba's libm atan2
    differs from numpy's SIMD loop in the last bit on some values).
    """
    t = np.ascontiguousarray(t, dtype=float)
    pos = np.ascontiguousarray(pos, dtype=float).reshape(-1, 2)
    target = np.ascontiguousarray(np.broadcast_to(target, pos.shape), dtype=float)
    heading = np.ascontiguousarray(np.broadcast_to(heading, (len(pos),)), dtype=float)
    n = len(pos)
    delta = target - pos
    atan = np.arctan2(delta[:, 1], delta[:, 0])
    rays, x_o, x_t = np.empty_like(t), np.empty((n, t.shape[1])), np.empty((n, t.shape[1]))
    bearing, dist = np.empty(n), np.empty(n)
    K.read_cones(
        t,
        pos,
        target,
        heading,
        atan,
        _action_rad(),
        float(p.sensor_range_m),
        float(2 * p.step_m + p.reach_radius_m),
        bool(p.gate_at_target),
        float(p.detected_reading_max),
        rays,
        x_o,
        x_t,
        bearing,
        dist,
    )
    return Observation(
        x_t=x_t, x_o=x_o, rays=rays, target_bearing_deg=bearing, target_distance_m=dist, range_m=p.sensor_range_m
    )


@functools.cache
def _action_rad() -> np.ndarray:
    a = np.radians(S.ACTION_DEG).astype(float)
    a.flags.writeable = False
    return a


def readings_reference(p: WorldParams, t, pos, target, heading) -> Observation:
    """:func:`readings` in numpy: the readable reference that the compiled kernel is pinned to.

    Caps the rays at the sensor range, turns the nearest echo of each cone into
    X_O (1.0 when free or gated beyond the target), and the target bearing into X_T.
    """
    rays = np.minimum(t, p.sensor_range_m)
    near = rays.min(axis=-1)
    delta = target - pos
    dist = np.linalg.norm(delta, axis=1)
    gate = np.full(len(pos), p.sensor_range_m)
    if p.gate_at_target:
        gate = np.clip(dist, 2 * p.step_m + p.reach_radius_m, p.sensor_range_m)
    x_o = np.where(near < gate[:, None], p.detected_reading_max * near / p.sensor_range_m, 1.0)
    bearing = S.wrap_deg(np.degrees(np.arctan2(delta[:, 1], delta[:, 0]) - heading) + 90.0)
    return Observation(
        x_t=S.temperature(bearing),
        x_o=x_o,
        rays=rays,
        target_bearing_deg=bearing,
        target_distance_m=dist,
        range_m=p.sensor_range_m,
    )


def sense(p: WorldParams, pos, heading, target, *, discs=None, segments=None, present=None, rows=None) -> Observation:
    """The Observation of vehicles at ``pos`` heading ``heading`` (radians) towards ``target``.

    ``discs``, ``segments``, ``present`` and ``rows`` are those of :func:`free_distances`.
    """
    t = free_distances(p, pos, heading, discs=discs, segments=segments, present=present, rows=rows)
    return readings(p, t, pos, target, heading)
