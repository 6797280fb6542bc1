"""Bit flips in the simulated hardware's weight memories decide as the fixed model with the same flips."""

import numpy as np
import pytest

from famnn.hw.reference import expected_rows
from famnn.hw.top import FamnnNav
from famnn.model.faults import BitFlips, CategoryLost, flip_bits
from tests.hw.top import run_top, top_inputs


@pytest.mark.parametrize("k, seed", [(1, 0), (8, 1), (32, 2), (200, 3)])
def test_random_bit_flips(fixed, nav_codes, k, seed):
    flipped = BitFlips(k=k, seed=seed).model(fixed)
    XT, XO = top_inputs(fixed, nav_codes, k=80)
    got = run_top(FamnnNav(fixed=flipped, parallel=5, seed=0x2222), XT, XO, backpressure=0.2)
    np.testing.assert_array_equal(got, expected_rows(flipped, XT, XO, 0x2222))


def test_sign_and_top_bits_of_every_table(fixed, nav_codes):
    spec = fixed.spec
    flips = [
        ("famnn1", (0, 0), spec.n - 1),
        ("famnn2", (3, 7), spec.n - 1),
        ("famnn2", (30, 0), 0),
        ("U", (2, 1), spec.weight_width - 1),
        ("V", (0, 5), spec.weight_width - 1),
        ("V", (4, 29), 0),
    ]
    flipped = flip_bits(fixed, flips)
    XT, XO = top_inputs(fixed, nav_codes, k=80)
    got = run_top(FamnnNav(fixed=flipped, parallel="all", seed=0x3333), XT, XO)
    want = expected_rows(flipped, XT, XO, 0x3333)
    np.testing.assert_array_equal(got, want)
    assert not np.array_equal(want, expected_rows(fixed, XT, XO, 0x3333))  # the flips do change decisions


def test_a_lost_category(fixed, nav_codes):
    lost = CategoryLost(network=2, category=5).model(fixed)
    XT, XO = top_inputs(fixed, nav_codes, k=60)
    got = run_top(FamnnNav(fixed=lost, parallel=4, seed=9), XT, XO, idle=0.2)
    np.testing.assert_array_equal(got, expected_rows(lost, XT, XO, 9))
