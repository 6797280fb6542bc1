"""MLPClassifier (the back-propagation baselines in hardware) against IntMLP, bit for bit."""

import numpy as np
import pytest
from amaranth.sim import Simulator

from famnn.hw.mlp import MLPClassifier, MLPLayer
from famnn.model.core.fixedpoint import FixedSpec
from famnn.model.mlp import MLP, IntMLP, MLPConfig
from tests.hw.conftest import corner_inputs
from tests.hw.streams import collect, drive
from tests.hw.test_classifier_and_top import TRAFFIC, measure_timing, run_classifier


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
    accepted, delivered = measure_timing(dut, 12 * dut.interval + dut.latency + 4)
    assert delivered[0] - accepted[0] == dut.latency
    # The hidden layer runs ahead until the stream between the layers is full; then the slower layer sets the pace.
    assert np.all(np.diff(accepted[-6:]) == dut.interval)
    assert np.all(np.diff(delivered) == dut.interval)


def test_ties_and_argmax_go_to_the_lowest_index():
    """Two identical output neurons: the lower index must win, within a block and across blocks."""
    W = [[1, 2], [3, 3], [3, 3], [0, 1], [3, 3]]
    B = [0, 0, 0, 0, 0]
    X = [[1, 1], [0, 2], [2, 0], [0, 0]]
    for P in (1, 2, 3, 5):
        layer = MLPLayer(W=W, B=B, in_width=2, in_max=3, parallel=P, mode="argmax")
        sim = Simulator(layer)
        sim.add_clock(1e-8)
        got = []

        def put(ctx, x, layer=layer):
            for k in range(2):
                ctx.set(layer.i.payload.x[k], x[k])

        async def src(ctx, layer=layer, put=put):
            await drive(ctx, layer.i, X, put)

        async def sink(ctx, layer=layer, got=got):
            await collect(ctx, layer.o, len(X), (layer.o.payload.index,), got)

        sim.add_testbench(src)
        sim.add_testbench(sink)
        sim.run()
        expect = np.argmax(np.array(X) @ np.array(W).T + B, axis=1)
        assert [g[0] for g in got] == expect.tolist(), P


def test_parameter_errors(baselines):
    net = baselines["famnn1"]
    with pytest.raises(ValueError, match="parallel"):
        MLPClassifier(net=net, parallel=0)
    with pytest.raises(ValueError, match="parallel"):
        MLPLayer(W=[[1]], B=[0], in_width=2, in_max=3, parallel=2, mode="argmax")
    with pytest.raises(ValueError, match="mode"):
        MLPLayer(W=[[1]], B=[0], in_width=2, in_max=3, parallel=1, mode="relu")
    with pytest.raises(ValueError, match="ROM"):
        MLPLayer(W=[[1]], B=[0], in_width=2, in_max=3, parallel=1, mode="sigmoid", rom=[0, 1], rom_bits=3)
