"""The labels of an observation: the one teacher of training and of online learning.

The training sets of Section 4.1 (:mod:`famnn.model.training`) and lifelong learning in the
loop (:mod:`famnn.model.learning`) label an input by the same rules, here, so that the two
cannot drift apart (docs/learning.md):

* **T** (FAMNN1): the target-location class of the true target bearing,
  ``target_class(bearing)``, 1..6 (the six 60-degree areas of :mod:`famnn.model.core.situations`).
* **O** (FAMNN2): what the sensors detect, the bit mask of the cones that read less than 1.0
  (``blocked_mask(x_o < 1.0)``). Masks 1..30 are FAMNN2's classes; 0 (every cone free) and 31
  (every cone blocked) are gated before FAMNN2 (:func:`famnn.model.controller.gate_obstacles`),
  so such an observation gives FAMNN2 nothing to learn.

The labels come from the float readings and the true bearing, that is from the world, never
from a backend: the float, fixed and hdl backends are taught the same classes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from famnn.model.core import situations as S


def target_label(bearing_deg) -> np.ndarray:
    """FAMNN1's label T1..T6 (1-based) of target bearings in the vehicle frame (any shape)."""
    return S.target_class(bearing_deg)


def obstacle_label(x_o) -> np.ndarray:
    """FAMNN2's label of readings X_O (..., 5): the mask of the cones that detect something, 0..31.

    A cone detects something when its reading is below 1.0 (a free cone reads exactly 1.0,
    :mod:`famnn.model.core.sensors`). 0 and 31 are gated (:func:`learnable_obstacle`).
    """
    return S.blocked_mask(np.asarray(x_o, dtype=float) < 1.0)


def learnable_obstacle(o_label) -> np.ndarray:
    """True where an O label is one of FAMNN2's classes 1..30, False where it is gated (0 or 31)."""
    o = np.asarray(o_label)
    return (o > S.NO_OBSTACLE) & (o < S.ALL_BLOCKED)


@dataclass(frozen=True)
class Labels:
    """The labels of n observations.

    Attributes
    ----------
    t : (n,) int array, the T label 1..6 of each.
    o : (n,) int array, the O label 0..31 of each.
    o_learnable : (n,) bool array, True where ``o`` is a FAMNN2 class (1..30).
    """

    t: np.ndarray
    o: np.ndarray
    o_learnable: np.ndarray


def observation_labels(obs) -> Labels:
    """The labels of an :class:`~famnn.model.core.sensors.Observation`: T from its true target
    bearing, O from its readings."""
    o = obstacle_label(obs.x_o)
    return Labels(t=target_label(obs.target_bearing_deg), o=o, o_learnable=learnable_obstacle(o))
