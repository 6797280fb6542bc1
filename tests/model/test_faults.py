import numpy as np
import pytest

from famnn.model.faults import (
    BitFlips,
    CategoryLost,
    Dropout,
    Fault,
    ReadingNoise,
    SensorStuck,
    flip_bits,
    weight_memory_bits,
)

X_T = np.full((4, 5), 0.5)
X_O = np.array([[1.0, 0.2, 0.45, 1.0, 0.0]] * 4)


def test_sensor_faults():
    rng = np.random.default_rng(0)
    _, x = SensorStuck(sensor=1, value=1.0).observe(X_T, X_O, rng)
    assert x[:, 1].tolist() == [1.0] * 4 and np.array_equal(x[:, [0, 2, 3, 4]], X_O[:, [0, 2, 3, 4]])
    _, x = SensorStuck(sensor=0, value=0.0).observe(X_T, X_O, rng)
    assert x[:, 0].tolist() == [0.0] * 4
    assert np.array_equal(Dropout(p=0.0).observe(X_T, X_O, rng)[1], X_O)
    assert (Dropout(p=1.0).observe(X_T, X_O, rng)[1] == 1.0).all()
    assert np.array_equal(ReadingNoise(sigma=0.0).observe(X_T, X_O, rng)[1], X_O)
    _, x = ReadingNoise(sigma=0.5).observe(X_T, np.repeat(X_O, 200, axis=0), rng)
    assert (x[:, [0, 3]] == 1.0).all()  # free stays free
    hit = x[:, [1, 2, 4]]
    assert ((hit == 1.0) | ((hit >= 0.0) & (hit < 0.5))).all()  # detected stays in [0, 0.5) or goes beyond range
    assert np.array_equal(X_O, np.array([[1.0, 0.2, 0.45, 1.0, 0.0]] * 4))  # the input is not modified


def test_category_lost(model):
    fixed = model.fixed["quantised"]
    f = CategoryLost(network=2, category=3).model(fixed)
    assert f.famnn2.n_categories == fixed.famnn2.n_categories - 1
    np.testing.assert_array_equal(f.famnn2.weights_, np.delete(fixed.famnn2.weights_, 3, axis=0))
    assert fixed.famnn2.n_categories == 31  # the original is untouched
    assert Fault().model(fixed) is fixed


def test_bit_flips(model):
    fixed = model.fixed["quantised"]
    spec = fixed.spec
    bits = weight_memory_bits(fixed)
    assert len(bits) == (6 + 31) * 10 * spec.n + 5 * 36 * spec.weight_width
    one = flip_bits(fixed, [("famnn1", (0, 0), 3)])
    assert one.famnn1.weights_[0, 0] == fixed.famnn1.weights_[0, 0] ^ 8
    sign = flip_bits(fixed, [("U", (2, 1), spec.weight_width - 1)])
    assert sign.nn3.U[2, 1] == fixed.nn3.U[2, 1] - (1 << (spec.weight_width - 1)) * (
        1 if fixed.nn3.U[2, 1] >= 0 else -1
    )
    back = flip_bits(sign, [("U", (2, 1), spec.weight_width - 1)])
    np.testing.assert_array_equal(back.nn3.U, fixed.nn3.U)
    a, b = BitFlips(k=8, seed=4).draw(fixed), BitFlips(k=8, seed=4).draw(fixed)
    assert a == b and len(set(a)) == 8
    flipped = BitFlips(k=8, seed=4).model(fixed)
    diff = sum(
        int(np.sum(x != y))
        for x, y in (
            (flipped.famnn1.weights_, fixed.famnn1.weights_),
            (flipped.famnn2.weights_, fixed.famnn2.weights_),
            (flipped.nn3.U, fixed.nn3.U),
            (flipped.nn3.V, fixed.nn3.V),
        )
    )
    assert 1 <= diff <= 8


@pytest.mark.parametrize("k", [1, 5])
def test_bit_flips_keep_codes_in_their_widths(model, k):
    fixed = model.fixed["quantised"]
    for seed in range(20):
        f = BitFlips(k=k, seed=seed).model(fixed)
        for net in (f.famnn1, f.famnn2):
            assert net.weights_.min() >= 0 and net.weights_.max() <= fixed.spec.q_max
        lim = 1 << (fixed.spec.weight_width - 1)
        assert -lim <= f.nn3.U.min() and f.nn3.U.max() < lim and -lim <= f.nn3.V.min() and f.nn3.V.max() < lim
