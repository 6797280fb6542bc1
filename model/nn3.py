"""NN3: the two association stages and their coordination (Section 3.3, eqs. 1-5).

``A_i = g(sum_j1 T_j1 U_ij1 + sum_j2 O_j2 V_ij2) * N_i``        (1)
``g(x) = x if x > 0 else 0``                                   (2)
``M_ij(t) = -alpha exp(-(A_i C_j / tau) t) + (alpha - P)``      (3)
``P = P1 if Z_i = 0 else 0`` (target association)              (4)
``P = P2 on collision else 0`` (obstacle association)          (5)

The paper fixes beta = 1, alpha = 5, P1 = 7, P2 = 9. It leaves the trial
schedule behind (3) open; this project's schedule (``TrialSchedule``) is:

* every action is tried ``n_trials`` times in every situation, so ``t`` in (3)
  is the trial count and the weight after the last trial is kept;
* ``C_j = 1`` for the situation being trained;
* ``A_i`` in the exponent is the activation of the tried action during the
  trial, graded by how good its consequence is:

  - target stage: a favourable action's activation is the temperature of its
    direction, ``(1 + cos(theta_i - phi_j)) / 2`` (1 when it points at the
    target), so the action nearest the target is the most reinforced
    (Figure 10(a)); unfavourable actions are tried at full activation 1;
  - obstacle stage: a free action next to a blocked direction is tried at
    ``neighbour_activation`` (it grazes the obstacle), any other at 1.

With the defaults (n_trials = 8, tau = 5) the weights satisfy

* ``max U + max V_blocked < 0``: a blocked direction's sum is never positive,
  so ``g`` makes its activation 0, whatever the target says;
* ``min U + min V_free > 0``: a free direction's sum is always positive.

With noise on (0, beta] this means NN3 never decides a direction that the
obstacle class marks blocked while one is free; :meth:`NN3.precedence_margin`
measures both margins and the tests pin them (docs/nn3.md).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from famnn.model.core import situations as S


@dataclass(frozen=True)
class TrialSchedule:
    """The trial-and-error schedule behind eq. (3): a project choice."""

    n_trials: int = 8
    tau: float = 5.0
    cone_deg: float = 30.0
    neighbour_activation: float = 0.75

    def __post_init__(self):
        if isinstance(self.n_trials, bool) or not isinstance(self.n_trials, int) or self.n_trials < 1:
            raise ValueError(f"NN3 n_trials must be a positive integer, not {self.n_trials!r}")
        if not self.tau > 0:
            raise ValueError(f"NN3 tau must be positive, not {self.tau!r}")
        if not 0 < self.neighbour_activation <= 1:
            raise ValueError(f"NN3 neighbour_activation must lie in (0, 1], not {self.neighbour_activation!r}")


def association_weight(*, activation, t, tau, alpha, P):
    """Eq. (3): ``-alpha exp(-(A C / tau) t) + (alpha - P)`` with ``C = 1``."""
    return -alpha * np.exp(-(np.asarray(activation) / tau) * t) + (alpha - np.asarray(P))


def column_sums(U, V, t_class, o_class) -> np.ndarray:
    """``U[:, T] + V[:, O]`` for one-hot T (1..6) and O (0 = none, 1..30): (n, 5).

    Shared by the float and the integer NN3, so both select columns the same way. A class
    without a column (O = 0 or 31, or a T or O outside its range, which only an upset label
    can give) contributes nothing, as in the hardware, whose tables have no such address.
    """
    t_class = np.atleast_1d(np.asarray(t_class, dtype=np.int64))
    o_class = np.atleast_1d(np.asarray(o_class, dtype=np.int64))
    x = np.zeros((len(t_class), U.shape[0]), dtype=np.result_type(U, V))
    has_t = (t_class >= 1) & (t_class <= U.shape[1])
    x[has_t] = U[:, t_class[has_t] - 1].T
    has_o = (o_class >= 1) & (o_class <= S.N_OBSTACLE_CLASSES)
    x[has_o] += V[:, o_class[has_o] - 1].T
    return x


class NN3:
    """Decision network: U (5 x 6) for target classes, V (5 x 30) for obstacle classes.

    Parameters
    ----------
    beta : float
        Noise bound: ``N_i`` lies on (0, beta]. The paper uses 1.
    alpha, P1, P2 : float
        Constants of eqs. (3)-(5); the paper uses 5, 7 and 9 and requires
        ``P2 > P1 > alpha``.
    schedule : TrialSchedule
        The trial schedule (project choice).
    """

    def __init__(self, *, beta=1.0, alpha=5.0, P1=7.0, P2=9.0, schedule: TrialSchedule | None = None):
        for name, v in (("beta", beta), ("alpha", alpha), ("P1", P1), ("P2", P2)):
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise TypeError(f"NN3 {name} must be a real number, not {v!r}")
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"NN3 {name} must be positive and finite, not {v!r}")
        if not P2 > P1 > alpha:
            raise ValueError(f"NN3 needs P2 > P1 > alpha (Section 4.1.3); got P2={P2!r}, P1={P1!r}, alpha={alpha!r}")
        self.beta, self.alpha, self.P1, self.P2 = float(beta), float(alpha), float(P1), float(P2)
        self.schedule = schedule or TrialSchedule()
        self.U = None
        self.V = None

    # -- trial and error -----------------------------------------------------
    def fit(self):
        """Run both association stages (target with O = 0, obstacle with T = 0)."""
        s = self.schedule
        U = np.empty((S.N_ACTIONS, S.N_TARGET_CLASSES))
        Z = S.favourable_matrix(cone_deg=s.cone_deg)
        for j, centre in enumerate(S.TARGET_AREA_CENTRES_DEG):
            temp = S.temperature(centre)
            for i in range(S.N_ACTIONS):
                fav = Z[j, i] == 1
                act = temp[i] if fav else 1.0
                U[i, j] = association_weight(
                    activation=act, t=s.n_trials, tau=s.tau, alpha=self.alpha, P=0.0 if fav else self.P1
                )
        V = np.empty((S.N_ACTIONS, S.N_OBSTACLE_CLASSES))
        for j in range(S.N_OBSTACLE_CLASSES):
            blocked = S.mask_to_blocked(j + 1)
            for i in range(S.N_ACTIONS):
                if blocked[i]:
                    act, P = 1.0, self.P2  # collision
                else:
                    near = (i > 0 and blocked[i - 1]) or (i < S.N_ACTIONS - 1 and blocked[i + 1])
                    act, P = (s.neighbour_activation if near else 1.0), 0.0
                V[i, j] = association_weight(activation=act, t=s.n_trials, tau=s.tau, alpha=self.alpha, P=P)
        self.U, self.V = U, V
        return self

    # -- recall ------------------------------------------------------------------
    def preactivation(self, t_class, o_class) -> np.ndarray:
        """``sum_j1 T_j1 U_ij1 + sum_j2 O_j2 V_ij2`` for one-hot T and O.

        ``t_class`` is 1..6; ``o_class`` is 0 (no obstacle: O = 0) or 1..30.
        Returns (n, 5).
        """
        return column_sums(self.U, self.V, t_class, o_class)

    def activations(self, t_class, o_class, noise) -> np.ndarray:
        """Eq. (1): ``g(pre) * N`` with ``noise`` (n, 5) on (0, beta]."""
        return np.maximum(self.preactivation(t_class, o_class), 0.0) * np.asarray(noise)

    @staticmethod
    def decide(A) -> np.ndarray:
        """The most activated action, 1..5; ties go to the lowest index."""
        return np.argmax(np.asarray(A), axis=-1) + 1

    def precedence_margin(self) -> dict:
        """Both margins of the obstacle-precedence property over all T and O classes.

        ``blocked_max`` is the largest pre-activation of a blocked direction
        (it must be <= 0 for a blocked direction never to be decided), and
        ``free_min`` the smallest pre-activation of a free direction (it must
        be > 0, so that some free direction always has a positive activation).
        """
        blocked_max, free_min = -np.inf, np.inf
        for t in range(1, S.N_TARGET_CLASSES + 1):
            for o in range(0, S.N_OBSTACLE_CLASSES + 1):
                pre = self.preactivation(t, o)[0]
                blk = S.mask_to_blocked(o)
                if blk.any():
                    blocked_max = max(blocked_max, float(pre[blk].max()))
                if o > 0:
                    free_min = min(free_min, float(pre[~blk].min()))
        return {"blocked_max": blocked_max, "free_min": free_min}

    # -- persistence -------------------------------------------------------------
    def to_dict(self) -> dict:
        return {
            "beta": self.beta,
            "alpha": self.alpha,
            "P1": self.P1,
            "P2": self.P2,
            "schedule": asdict(self.schedule),
            "U": self.U.tolist(),
            "V": self.V.tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict) -> NN3:
        net = cls(beta=d["beta"], alpha=d["alpha"], P1=d["P1"], P2=d["P2"], schedule=TrialSchedule(**d["schedule"]))
        net.U = np.asarray(d["U"], dtype=float)
        net.V = np.asarray(d["V"], dtype=float)
        if net.U.shape != (S.N_ACTIONS, S.N_TARGET_CLASSES) or net.V.shape != (S.N_ACTIONS, S.N_OBSTACLE_CLASSES):
            raise ValueError(f"NN3 U must be 5x6 and V 5x30; got U {net.U.shape}, V {net.V.shape}")
        return net
