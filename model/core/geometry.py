"""Vectorised 2-D geometry: ray casting against discs and capsules, distances.

Every function broadcasts. Rays are origins ``o (..., 2)`` and unit directions
``d (..., 2)``; an obstacle table has a trailing ``(K, 2)`` (centres, segment
ends) whose leading axes broadcast against the rays': one table shared by
every ray, or one per vehicle, or one obstacle per ray bundle. A hit distance
is ``inf`` when the ray misses, and 0 when the origin is already inside the
shape.
"""

from __future__ import annotations

import numpy as np


def _dot(a, b):
    """Dot products over the last axis, broadcasting the others."""
    return np.einsum("...c,...c->...", a, b)


def ray_discs(o, d, centres, radii):
    """Distance along rays ``o + t d`` to discs; result shape ``o.shape[:-1] + (K,)``.

    ``o`` and ``d`` are (..., 2); ``centres`` (..., K, 2) and ``radii`` (..., K), each
    broadcastable against ``o.shape[:-1] + (K, 2)`` and ``o.shape[:-1] + (K,)``.

    Notes
    -----
    The hit solves ``|o + t d - c|^2 = r^2`` for ``|d| = 1``: with ``f = o - c``,
    ``t = -f.d -+ sqrt((f.d)^2 - (f.f - r^2))``; the near root, clipped at 0.
    """
    f = o[..., None, :] - centres  # (..., K, 2)
    b = _dot(f, d[..., None, :])
    c = _dot(f, f) - np.asarray(radii) ** 2
    disc = b * b - c
    sq = np.sqrt(np.maximum(disc, 0.0))
    t_near = -b - sq
    t_far = -b + sq
    hit = (disc >= 0.0) & (t_far >= 0.0)
    return np.where(hit, np.maximum(t_near, 0.0), np.inf)


def point_segment_distance(p, a, b):
    """Distance from points ``p (..., 2)`` to segments ``a-b (..., S, 2)``: shape ``p.shape[:-1] + (S,)``."""
    ab = b - a
    L2 = np.maximum(_dot(ab, ab), 1e-300)
    ap = p[..., None, :] - a
    s = np.clip(_dot(ap, ab) / L2, 0.0, 1.0)
    closest = a + s[..., None] * ab
    return np.linalg.norm(p[..., None, :] - closest, axis=-1)


def ray_capsules(o, d, a, b, radius):
    """Distance along rays to capsules (segments ``a-b (..., S, 2)`` inflated by ``radius``).

    Shape ``o.shape[:-1] + (S,)``. The capsule is the union of the two end
    discs and the rectangle between them.
    """
    r = float(radius)
    t_ends = np.minimum(ray_discs(o, d, a, r), ray_discs(o, d, b, r))
    ab = b - a
    L = np.linalg.norm(ab, axis=-1)
    u = ab / np.maximum(L, 1e-300)[..., None]
    n = np.stack([-u[..., 1], u[..., 0]], axis=-1)
    best = t_ends
    oo, dd = o[..., None, :], d[..., None, :]
    denom_n = _dot(dd, n)
    for sign in (1.0, -1.0):
        p = a + sign * r * n  # a point of the offset line
        # Solve o + t d on the line (x - p) . n = 0.
        num = _dot(p, n) - _dot(oo, n)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = num / denom_n  # inf or nan where the ray runs parallel to the side
            hitp = oo + t[..., None] * dd
            s = _dot(hitp - a, u)
        ok = (t >= 0.0) & (s >= 0.0) & (s <= L) & np.isfinite(t)
        best = np.minimum(best, np.where(ok, t, np.inf))
    inside = point_segment_distance(o, a, b) <= r
    return np.where(inside, 0.0, best)


def surface_distance(p, discs, segments):
    """Distance (n,) from points ``p (n, 2)`` to the nearest disc surface or segment.

    ``discs`` (..., K, 3) holds x, y, r and ``segments`` (..., S, 4) holds ax, ay, bx, by,
    each shared by the points (2-D) or one table per point (3-D). Negative inside a disc;
    ``inf`` with no obstacle.
    """
    gap = np.full(len(p), np.inf)
    if discs.shape[-2]:
        dc = np.linalg.norm(p[:, None, :] - discs[..., :2], axis=-1) - discs[..., 2]
        gap = np.minimum(gap, dc.min(axis=1))
    if segments.shape[-2]:
        gap = np.minimum(gap, point_segment_distance(p, segments[..., :2], segments[..., 2:]).min(axis=1))
    return gap
