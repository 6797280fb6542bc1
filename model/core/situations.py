"""The paper's situations, actions and the temperature field.

Everything is in the vehicle frame, in degrees measured anticlockwise from
the vehicle's right: 90 is straight ahead, 30 front-right, 150 front-left
(Section 3.1, Figure 1).

Fixed by the paper
    five actions A1..A5 towards 30, 60, 90, 120, 150 degrees; five sensor cones
    15-45, ..., 135-165; six target-location classes T1..T6; thirty
    obstacle-avoidance classes O1..O30.

Chosen by this project (see docs/choices.md)
    * the six target areas are six 60-degree sectors centred on 30, 90, 150,
      210, 270 and 330 degrees (``TARGET_AREA_CENTRES_DEG``);
    * the favourable actions of each area (``favourable_actions``);
    * the temperature ``t_k = (1 + cos(theta_k - phi)) / 2``;
    * the obstacle class of a set of blocked directions is its bit mask:
      O_j blocks direction k (1-based) iff bit k-1 of j is set. Mask 0 is
      "no obstacle" and mask 31 "all blocked"; neither is an FAMNN2 class,
      both are gated before NN3.
"""

from __future__ import annotations

import numpy as np

ACTION_DEG = np.array([30.0, 60.0, 90.0, 120.0, 150.0])
N_ACTIONS = 5
SENSOR_HALF_WIDTH_DEG = 15.0
N_TARGET_CLASSES = 6
N_OBSTACLE_CLASSES = 30
NO_OBSTACLE = 0
ALL_BLOCKED = 31

TARGET_AREA_CENTRES_DEG = np.array([30.0, 90.0, 150.0, 210.0, 270.0, 330.0])
TARGET_AREA_NAMES = ("front-right", "ahead", "front-left", "rear-left", "behind", "rear-right")


def wrap_deg(a):
    """Wrap angles to [0, 360)."""
    return np.mod(a, 360.0)


def angle_gap_deg(a, b):
    """Unsigned angle between two directions, in [0, 180]."""
    d = np.abs(wrap_deg(np.asarray(a, dtype=float) - np.asarray(b, dtype=float)))
    return np.minimum(d, 360.0 - d)


def temperature(bearing_deg) -> np.ndarray:
    """Temperature-field vector X_T for target bearings ``bearing_deg`` (any shape).

    Notes
    -----
    ``t_k = (1 + cos(theta_k - phi)) / 2`` with ``theta_k`` the action
    directions and ``phi`` the bearing of the target in the vehicle frame.
    It is the directional derivative of a field that peaks at the target,
    mapped to [0, 1]; it depends on the bearing only, never on the distance.
    Returns shape ``bearing.shape + (5,)``.
    """
    phi = np.radians(np.asarray(bearing_deg, dtype=float))[..., None]
    theta = np.radians(ACTION_DEG)
    return np.clip((1.0 + np.cos(theta - phi)) / 2.0, 0.0, 1.0)


def target_class(bearing_deg) -> np.ndarray:
    """Target-location class T1..T6 (1-based) of target bearings, by nearest area centre."""
    gaps = angle_gap_deg(np.asarray(bearing_deg, dtype=float)[..., None], TARGET_AREA_CENTRES_DEG)
    return np.argmin(gaps, axis=-1) + 1


def favourable_actions(area_centre_deg: float, *, cone_deg: float = 30.0) -> np.ndarray:
    """Z vector (Figure 8) for a target seen at ``area_centre_deg``.

    An action is favourable when it points within ``cone_deg`` of the target;
    when none does (target behind), the actions nearest to the target are
    favourable, which turns the vehicle around. Returns a 0/1 int array of 5.
    """
    gaps = angle_gap_deg(ACTION_DEG, area_centre_deg)
    limit = max(cone_deg, float(gaps.min())) + 1e-9
    return (gaps <= limit).astype(int)


def favourable_matrix(*, cone_deg: float = 30.0) -> np.ndarray:
    """Z for all six areas, shape (6, 5)."""
    return np.stack([favourable_actions(c, cone_deg=cone_deg) for c in TARGET_AREA_CENTRES_DEG])


def blocked_mask(blocked) -> np.ndarray:
    """Obstacle class (bit mask 0..31) of boolean blocked vectors (..., 5)."""
    blocked = np.asarray(blocked, dtype=bool)
    return (blocked * (1 << np.arange(N_ACTIONS))).sum(axis=-1)


def mask_to_blocked(mask) -> np.ndarray:
    """Boolean (..., 5) blocked directions of obstacle classes (bit masks)."""
    mask = np.asarray(mask, dtype=np.int64)
    return ((mask[..., None] >> np.arange(N_ACTIONS)) & 1).astype(bool)
