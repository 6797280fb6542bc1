import numpy as np
import pytest

from famnn.model.core import situations as S
from famnn.model.nn3 import NN3, TrialSchedule, association_weight


def test_equation_3_limits_and_values():
    # t = 0 gives -P; t -> inf gives alpha - P.
    assert association_weight(activation=1.0, t=0, tau=5.0, alpha=5.0, P=7.0) == pytest.approx(-7.0)
    assert association_weight(activation=1.0, t=1e9, tau=5.0, alpha=5.0, P=0.0) == pytest.approx(5.0)
    assert association_weight(activation=1.0, t=8, tau=5.0, alpha=5.0, P=9.0) == pytest.approx(-5 * np.exp(-1.6) - 4)


def test_weights_follow_the_schedule():
    nn3 = NN3().fit()
    a = 1 - np.exp(-8 / 5)
    # Target ahead (T2): A3 points at the target, A2 and A4 are 30 degrees off.
    assert nn3.U[2, 1] == pytest.approx(5 * a)
    assert nn3.U[1, 1] == pytest.approx(5 * (1 - np.exp(-(8 / 5) * S.temperature(90.0)[1])))
    assert nn3.U[1, 1] < nn3.U[2, 1]
    assert nn3.U[0, 1] == pytest.approx(-7 + 5 * a)  # unfavourable: P1
    # O1 blocks A1 only: A1 dissociated with P2, A2 (its neighbour) less reinforced than A3..A5.
    assert nn3.V[0, 0] == pytest.approx(-9 + 5 * a)
    assert nn3.V[1, 0] < nn3.V[2, 0] == pytest.approx(5 * a)
    assert (np.sign(nn3.U) > 0).astype(int).T.tolist() == S.favourable_matrix().tolist()


def test_obstacle_precedence_margins():
    m = NN3().fit().precedence_margin()
    assert m["blocked_max"] < 0 < m["free_min"]


def test_a_blocked_direction_is_never_decided_while_one_is_free():
    nn3 = NN3().fit()
    rng = np.random.default_rng(1)
    t = np.repeat(np.arange(1, 7), 30 * 50)
    o = np.tile(np.repeat(np.arange(1, 31), 50), 6)
    noise = 1.0 - rng.random((len(t), 5))  # (0, 1]
    action = nn3.decide(nn3.activations(t, o, noise))
    blocked = S.mask_to_blocked(o)
    assert not blocked[np.arange(len(t)), action - 1].any()


def test_the_property_fails_with_a_long_schedule():
    # Trained to saturation (U -> 5, V_blocked -> -4) a blocked direction's sum is +1:
    # the property is a consequence of the schedule, not of the constants alone.
    m = NN3(schedule=TrialSchedule(n_trials=100)).fit().precedence_margin()
    assert m["blocked_max"] > 0


def test_without_obstacles_only_favourable_actions_win():
    nn3 = NN3().fit()
    rng = np.random.default_rng(2)
    for t in range(1, 7):
        noise = 1.0 - rng.random((500, 5))
        act = nn3.decide(nn3.activations(np.full(500, t), np.zeros(500, int), noise))
        assert set(np.unique(act)) <= set(np.flatnonzero(S.favourable_matrix()[t - 1]) + 1)


@pytest.mark.parametrize(
    ("kwargs", "exc", "msg"),
    [
        ({"P1": 4.0}, ValueError, "NN3 needs P2 > P1 > alpha (Section 4.1.3); got P2=9.0, P1=4.0, alpha=5.0"),
        ({"beta": 0.0}, ValueError, "NN3 beta must be positive and finite, not 0.0"),
        ({"alpha": "5"}, TypeError, "NN3 alpha must be a real number, not '5'"),
    ],
)
def test_nn3_errors(kwargs, exc, msg):
    with pytest.raises(exc) as e:
        NN3(**kwargs)
    assert str(e.value) == msg


def test_schedule_errors():
    with pytest.raises(ValueError) as e:
        TrialSchedule(n_trials=0)
    assert str(e.value) == "NN3 n_trials must be a positive integer, not 0"
    with pytest.raises(ValueError) as e:
        TrialSchedule(tau=0.0)
    assert str(e.value) == "NN3 tau must be positive, not 0.0"
