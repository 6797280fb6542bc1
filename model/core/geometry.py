"""Vectorised 2-D geometry: ray casting against discs and capsules, distances.

Every function broadcasts: rays are given as origins ``o (..., 2)`` and unit
directions ``d (..., 2)``; obstacles as arrays. A hit distance is ``inf`` when
the ray misses, and 0 when the origin is already inside the shape.
"""

from __future__ import annotations

import numpy as np


def ray_discs(o, d, centres, radii):
    """Distance along rays ``o + t d`` to discs; result shape ``o.shape[:-1] + (K,)``.

    ``o`` and ``d`` are (..., 2); ``centres`` (K, 2) and ``radii`` (K,) or
    broadcastable against ``o.shape[:-1] + (K,)``.
    """
    f = o[..., None, :] - centres  # (..., K, 2)
    b = np.einsum("...kc,...c->...k", f, d)
    c = np.einsum("...kc,...kc->...k", f, f) - np.asarray(radii) ** 2
    disc = b * b - c
    sq = np.sqrt(np.maximum(disc, 0.0))
    t_near = -b - sq
    t_far = -b + sq
    hit = (disc >= 0.0) & (t_far >= 0.0)
    return np.where(hit, np.maximum(t_near, 0.0), np.inf)


def point_segment_distance(p, a, b):
    """Distance from points ``p (..., 2)`` to segments ``a, b (S, 2)``: shape ``(..., S)``."""
    ab = b - a
    L2 = np.maximum(np.einsum("sc,sc->s", ab, ab), 1e-300)
    ap = p[..., None, :] - a
    s = np.clip(np.einsum("...sc,sc->...s", ap, ab) / L2, 0.0, 1.0)
    closest = a + s[..., None] * ab
    return np.linalg.norm(p[..., None, :] - closest, axis=-1)


def ray_capsules(o, d, a, b, radius):
    """Distance along rays to capsules (segments ``a-b`` inflated by ``radius``).

    Shape ``o.shape[:-1] + (S,)``. The capsule is the union of the two end
    discs and the rectangle between them.
    """
    if len(a) == 0:
        return np.full(o.shape[:-1] + (0,), np.inf)
    r = float(radius)
    t_ends = np.minimum(ray_discs(o, d, a, np.full(len(a), r)), ray_discs(o, d, b, np.full(len(b), r)))
    ab = b - a
    L = np.linalg.norm(ab, axis=1)
    u = ab / np.maximum(L, 1e-300)[:, None]
    n = np.stack([-u[:, 1], u[:, 0]], axis=1)
    best = t_ends
    denom_n = np.einsum("...c,sc->...s", d, n)  # d . n
    for sign in (1.0, -1.0):
        p = a + sign * r * n  # a point of the offset line
        # Solve o + t d on the line (x - p) . n = 0.
        num = np.einsum("sc,sc->s", p, n) - np.einsum("...c,sc->...s", o, n)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = num / denom_n  # inf or nan where the ray runs parallel to the side
            hitp = o[..., None, :] + t[..., None] * d[..., None, :]
            s = np.einsum("...sc,sc->...s", hitp - a, u)
        ok = (t >= 0.0) & (s >= 0.0) & (s <= L) & np.isfinite(t)
        best = np.minimum(best, np.where(ok, t, np.inf))
    inside = point_segment_distance(o, a, b) <= r
    return np.where(inside, 0.0, best)
