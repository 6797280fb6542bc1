"""The back-propagation baselines: training, the integer model's widths and ROM, errors."""

import numpy as np
import pytest

from famnn.model.core.fixedpoint import FixedSpec, Quantiser
from famnn.model.mlp import MLP, IntMLP, MLPConfig, sigmoid


@pytest.fixture(scope="module")
def nets(trained):
    _, data = trained
    return {
        key: MLP(MLPConfig(hidden=h, learning_rate=0.2)).fit(*data[key]) for key, h in (("famnn1", 5), ("famnn2", 15))
    }


def test_the_paper_sizes_train_to_the_desired_result(trained, nets):
    _, data = trained
    for key, weights in (("famnn1", 55), ("famnn2", 525)):
        net = nets[key]
        assert net.n_weights == {"weights": weights, "biases": 0}
        assert net.n_epochs_ is not None and net.history_[-1] == 1.0
        np.testing.assert_array_equal(net.predict(data[key][0]), data[key][1])


def test_round_trip(nets):
    for net in nets.values():
        back = MLP.from_dict(net.to_dict())
        X = np.random.default_rng(0).random((50, 5))
        np.testing.assert_array_equal(back.predict(X), net.predict(X))


def test_integer_model_widths_and_rom(nets):
    spec = FixedSpec(n=8)
    for net in nets.values():
        im = IntMLP(net, spec)
        top = (1 << (spec.n - 1)) - 1
        assert np.abs(im.W1).max() <= top and np.abs(im.W2).max() <= top
        # the largest weight uses the range: one more fraction bit would not fit
        assert np.abs(net.W1).max() * 2.0 ** (im.f1 + 1) > top + 0.5
        assert len(im.rom) == 1 << spec.n and np.all(np.diff(im.rom) >= 0)
        assert im.rom[0] == 0 and im.rom[-1] == spec.q_max
        # saturation: sums far outside the ROM's range read its end entries
        assert im.address([-(1 << 40), 1 << 40]).tolist() == [0, len(im.rom) - 1]
        lo, hi = im.sum_bounds()[0]
        X = np.random.default_rng(1).integers(0, spec.q_max + 1, (500, 5))
        acc = X @ im.W1.T + im.B1
        assert lo <= acc.min() and acc.max() <= hi


def test_integer_model_follows_the_float_one(trained, nets):
    _, data = trained
    for key, net in nets.items():
        X = data[key][0]
        im = IntMLP(net, FixedSpec())
        h_float = sigmoid(X @ net.W1.T + net.b1)
        h_int = im.hidden_codes(Quantiser(im.spec)(X)) / im.spec.q_max
        assert np.abs(h_float - h_int).max() < 0.02


def test_errors(nets):
    with pytest.raises(ValueError, match="hidden"):
        MLP(MLPConfig(hidden=0))
    with pytest.raises(ValueError, match="config"):
        MLP(MLPConfig(hidden=3, learning_rate=0))
    with pytest.raises(ValueError, match="fit needs"):
        MLP(MLPConfig(hidden=3)).fit(np.zeros((3, 5)), np.zeros(2))
    with pytest.raises(ValueError, match="non-finite"):
        MLP(MLPConfig(hidden=3)).fit(np.full((2, 5), np.nan), np.zeros(2))
    with pytest.raises(ValueError, match="fitted"):
        IntMLP(MLP(MLPConfig(hidden=3)), FixedSpec())
    with pytest.raises(ValueError, match="rom_bits"):
        IntMLP(nets["famnn1"], FixedSpec(), rom_bits=1)
