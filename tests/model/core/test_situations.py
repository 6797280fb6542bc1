import numpy as np
import pytest

from famnn.model.core import situations as S


def test_temperature_matches_its_formula():
    # Target straight ahead: t_k = (1 + cos(theta_k - 90)) / 2.
    expected = [(1 + np.cos(np.radians(a - 90))) / 2 for a in (30, 60, 90, 120, 150)]
    np.testing.assert_allclose(S.temperature(90.0), expected)
    np.testing.assert_allclose(S.temperature(90.0), [0.75, 0.9330127, 1.0, 0.9330127, 0.75], rtol=1e-7)
    # Target directly behind: the coldest at 90.
    np.testing.assert_allclose(S.temperature(270.0), [0.25, 0.0669873, 0.0, 0.0669873, 0.25], atol=1e-7)
    assert S.temperature(np.zeros((3, 4))).shape == (3, 4, 5)


@pytest.mark.parametrize(
    ("bearing", "cls"),
    [
        (30, 1),
        (0.1, 1),
        (59.9, 1),
        (60.1, 2),
        (90, 2),
        (150, 3),
        (210, 4),
        (270, 5),
        (330, 6),
        (359.9, 6),
        (-30, 6),
        (240.1, 5),
    ],
)
def test_target_classes_are_60_degree_sectors(bearing, cls):
    assert S.target_class(bearing) == cls


def test_favourable_actions():
    Z = S.favourable_matrix()
    assert Z.tolist() == [
        [1, 1, 0, 0, 0],  # front-right
        [0, 1, 1, 1, 0],  # ahead
        [0, 0, 0, 1, 1],  # front-left
        [0, 0, 0, 0, 1],  # rear-left: turn left
        [1, 0, 0, 0, 1],  # behind: either way round
        [1, 0, 0, 0, 0],  # rear-right: turn right
    ]


def test_obstacle_classes_are_bit_masks():
    masks = np.arange(32)
    assert np.array_equal(S.blocked_mask(S.mask_to_blocked(masks)), masks)
    assert S.mask_to_blocked(21).tolist() == [True, False, True, False, True]  # O21: 30, 90, 150
    assert S.blocked_mask([False, True, False, False, False]) == 2
