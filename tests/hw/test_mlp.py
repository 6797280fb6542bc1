# amaranth: UnusedElaboratable=no
# (Amaranth's own linter option, as in its test suite: the error tests build refused components.)
"""MLPClassifier (the back-propagation baselines in hardware) against IntMLP, bit for bit."""

import numpy as np
import pytest

from famnn.hw import streams
from famnn.hw.mlp import MLPClassifier, MLPLayer
from famnn.model.core.fixedpoint import FixedSpec
from famnn.model.mlp import MLP, IntMLP, MLPConfig
from tests.hw.conftest import TRAFFIC, corner_inputs, measure_timing, run_classifier


@pytest.fixture(scope="module")
def baselines(trained):
    _, data = trained
    spec = FixedSpec()
    return {
        key: IntMLP(MLP(MLPConfig(hidden=h, learning_rate=0.2)).fit(*data[key]), spec)
        for key, h in (("famnn1", 5), ("famnn2", 15))
    }


def run_mlp(dut, X, **traffic):
    return run_classifier(dut, X, fields=lambda p: (p.label, p.index), **traffic)


def inputs(spec, nav_codes, n_random=40):
    rng = np.random.default_rng(3)
    return np.concatenate(
        [corner_inputs(spec), rng.integers(0, spec.q_max + 1, size=(n_random, 5)), nav_codes[1][:40], nav_codes[0][:20]]
    )


@pytest.mark.parametrize("parallel", [1, 4, "all"])
@pytest.mark.parametrize("idle,backpressure", TRAFFIC)
def test_nn2_is_bit_exact_with_the_integer_model(baselines, nav_codes, parallel, idle, backpressure):
    net = baselines["famnn2"]
    X = inputs(net.spec, nav_codes)
    got = run_mlp(MLPClassifier(net=net, parallel=parallel), X, idle=idle, backpressure=backpressure)
    np.testing.assert_array_equal(got[:, 1], net.predict_index(X))
    np.testing.assert_array_equal(got[:, 0], net.predict(X))


@pytest.mark.parametrize("parallel", [1, 2, "all"])
def test_nn1_is_bit_exact_with_the_integer_model(baselines, nav_codes, parallel):
    net = baselines["famnn1"]
    X = inputs(net.spec, nav_codes)
    got = run_mlp(MLPClassifier(net=net, parallel=parallel), X, backpressure=0.3)
    np.testing.assert_array_equal(got[:, 0], net.predict(X))


@pytest.mark.parametrize("parallel", [1, 2, 4, "all"])
def test_latency_and_throughput_follow_the_formulas(baselines, parallel):
    dut = MLPClassifier(net=baselines["famnn2"], parallel=parallel)
    accepted, delivered = measure_timing(dut, 12)
    assert delivered[0] - accepted[0] == dut.latency
    # The hidden layer runs ahead until the stream between the layers is full; then the slower layer sets the pace.
    assert np.all(np.diff(accepted[-6:]) == dut.interval)
    assert np.all(np.diff(delivered) == dut.interval)


def test_ties_and_argmax_go_to_the_lowest_index():
    """Two identical output neurons: the lower index must win, within a block and across blocks."""
    W = [[1, 2], [3, 3], [3, 3], [0, 1], [3, 3]]
    B = [0, 0, 0, 0, 0]
    X = [[1, 1], [0, 2], [2, 0], [0, 0]]
    expect = np.argmax(np.array(X) @ np.array(W).T + B, axis=1)
    for P in (1, 2, 3, 5):
        layer = MLPLayer(W=W, B=B, in_width=2, in_max=3, parallel=P, mode="argmax")
        out = streams.run(layer, streams.payloads(x=X), fields=[layer.o.payload.index])
        assert [r[0] for r in out.rows] == expect.tolist(), P


def test_parameter_errors(baselines):
    net = baselines["famnn1"]
    cases = [
        (
            lambda: MLPClassifier(net=net, parallel=0),
            ValueError,
            "MLPClassifier parallel must be a positive integer or 'all', not 0",
        ),
        (
            lambda: MLPClassifier(net=net, parallel="x"),
            ValueError,
            "MLPClassifier parallel must be a positive integer or 'all', not 'x'",
        ),
        (
            lambda: MLPLayer(W=[[1]], B=[0], in_width=2, in_max=3, parallel=2, mode="argmax"),
            ValueError,
            "MLPLayer parallel must be an integer in [1, 1] (the neurons), not 2",
        ),
        (
            lambda: MLPLayer(W=[[1]], B=[0], in_width=2, in_max=3, parallel=None, mode="argmax"),
            TypeError,
            "MLPLayer parallel must be an integer in [1, 1] (the neurons), not None",
        ),
        (
            lambda: MLPLayer(W=[[1]], B=[0], in_width=2, in_max=3, parallel=1, mode="relu"),
            ValueError,
            "MLPLayer mode must be 'sigmoid' or 'argmax', not 'relu'",
        ),
        (
            lambda: MLPLayer(W=[[1]], B=[0], in_width=2, in_max=3, parallel=1, mode="sigmoid", rom=[0, 1], rom_bits=3),
            ValueError,
            "MLPLayer in sigmoid mode needs a ROM of 2^rom_bits = 8 entries, not 2",
        ),
        (
            lambda: MLPLayer(W=[[1]], B=[0], in_width=2, in_max=3, parallel=1, mode="sigmoid", rom_bits=3),
            ValueError,
            "MLPLayer in sigmoid mode needs a ROM of 2^rom_bits = 8 entries, not none",
        ),
    ]
    for build, kind, message in cases:
        with pytest.raises(kind) as e:
            build()
        assert str(e.value) == message
