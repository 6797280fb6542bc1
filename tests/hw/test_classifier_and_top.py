"""FAMNNClassifier and the famnn_nav top against the integer model, with idle cycles,
back-pressure, a reset in the middle of a stream, and measured latency and throughput."""

import numpy as np
import pytest
from amaranth import Signal
from amaranth.hdl import ResetInserter
from amaranth.sim import Simulator

from famnn.hw.famnn import FAMNNClassifier, FamnnNav
from famnn.hw.reference import expected_rows
from famnn.model.core.fixedpoint import FixedSpec, Quantiser
from famnn.model.fixed import FixedModel, IntNN3, IntSFAM
from tests.hw.conftest import corner_inputs
from tests.hw.streams import collect, drive
from tests.hw.top import put_top, run_top, top_fields, top_inputs

TRAFFIC = [
    pytest.param(0.0, 0.0, id="full-rate"),
    pytest.param(0.3, 0.0, id="idle"),
    pytest.param(0.0, 0.4, id="backpressure"),
    pytest.param(0.3, 0.4, id="idle+backpressure"),
]


def run_classifier(dut, X, *, idle=0.0, backpressure=0.0, fields=lambda p: (p.label, p.category, p.unfamiliar)):
    """Stream ``X`` through a classifier; one row of ``fields(o.payload)`` per result."""
    sim = Simulator(dut)
    sim.add_clock(1e-8)
    got = []

    def put(ctx, x):
        for k in range(len(x)):
            ctx.set(dut.i.payload.x[k], int(x[k]))

    async def src(ctx):
        await drive(ctx, dut.i, X, put, idle=idle, seed=5)

    async def sink(ctx):
        await collect(ctx, dut.o, len(X), fields(dut.o.payload), got, backpressure=backpressure, seed=6)

    sim.add_testbench(src)
    sim.add_testbench(sink)
    sim.run()
    return np.array(got).reshape(len(X), -1)


def measure_timing(dut, cycles, setup=None):
    """Cycles at which inputs were accepted and at which a result was valid, at full rate."""
    sim = Simulator(dut)
    sim.add_clock(1e-8)
    accepted, delivered = [], []

    async def tb(ctx):
        ctx.set(dut.o.ready, 1)
        ctx.set(dut.i.valid, 1)
        if setup:
            setup(ctx)
        for cycle in range(cycles):
            _, _, iv, ir, ov = await ctx.tick().sample(dut.i.valid, dut.i.ready, dut.o.valid)
            if iv and ir:
                accepted.append(cycle)
            if ov:
                delivered.append(cycle)

    sim.add_testbench(tb)
    sim.run()
    return accepted, delivered


def expect(net, X):
    e = net.explain(np.asarray(X))
    return np.stack([e.labels, e.category, e.unfamiliar.astype(int)], axis=1)


@pytest.mark.parametrize("parallel", [1, 3, 31])
@pytest.mark.parametrize(("idle", "backpressure"), TRAFFIC)
def test_famnn2_on_corners_random_and_a_navigation_trace(fixed, nav_codes, parallel, idle, backpressure):
    net = fixed.famnn2
    rng = np.random.default_rng(parallel)
    X = np.concatenate([corner_inputs(fixed.spec), rng.integers(0, fixed.spec.q_max + 1, (60, 5)), nav_codes[1][:80]])
    dut = FAMNNClassifier(spec=fixed.spec, net=net, n_classes=30, parallel=parallel)
    np.testing.assert_array_equal(run_classifier(dut, X, idle=idle, backpressure=backpressure), expect(net, X))


def test_ties_go_to_the_lowest_index():
    # Three identical categories with different labels: every input ties, category 0 wins.
    spec = FixedSpec(n=4)
    net = IntSFAM(spec=spec, rho=0.0)
    net.weights_ = np.array([[2, 3, 4, 5, 6, 9, 8, 7, 6, 5]] * 3, dtype=np.int64)
    net.labels_ = np.array([4, 2, 6])
    X = corner_inputs(spec)
    for parallel in (1, 2, 3):
        got = run_classifier(FAMNNClassifier(spec=spec, net=net, n_classes=6, parallel=parallel), X)
        assert (got[:, 1] == 0).all() and (got[:, 0] == 4).all()
        np.testing.assert_array_equal(got, expect(net, X))


def test_a_single_category():
    spec = FixedSpec(n=5)
    net = IntSFAM(spec=spec, rho=0.9).fit(np.array([[10, 20, 30, 31, 0]]), [3])
    X = np.concatenate([corner_inputs(spec), [[10, 20, 30, 31, 0]]])
    got = run_classifier(FAMNNClassifier(spec=spec, net=net, n_classes=6, parallel=1), X)
    np.testing.assert_array_equal(got, expect(net, X))
    assert got[-1, 2] == 0 and got[0, 2] == 1  # the learnt input is familiar, all-zero is not


@pytest.mark.parametrize("parallel", [1, 16, 64])
def test_the_largest_category_count(parallel):
    # 64 categories, more than FAMNN2 ever grows (30-32 over 20 seeds), from random data at rho = 0.9.
    spec = FixedSpec(n=6)
    rng = np.random.default_rng(9)
    Xtr = rng.integers(0, 64, (400, 5))
    net = IntSFAM(spec=spec, rho=0.9).fit(Xtr, rng.integers(1, 31, 400))
    net.weights_, net.labels_ = net.weights_[:64], net.labels_[:64]
    assert net.n_categories == 64
    X = np.concatenate([corner_inputs(spec), rng.integers(0, 64, (40, 5))])
    got = run_classifier(FAMNNClassifier(spec=spec, net=net, n_classes=30, parallel=parallel), X, backpressure=0.3)
    np.testing.assert_array_equal(got, expect(net, X))


@pytest.mark.parametrize(("parallel", "pad"), [(1, 0), (2, 0), (3, 0), (6, 0), (2, 3)])
def test_latency_and_throughput_follow_the_formulas(fixed, parallel, pad):
    net = fixed.famnn1
    B = -(-net.n_categories // parallel)
    depth = FAMNNClassifier.min_depth(parallel, B) + pad
    dut = FAMNNClassifier(spec=fixed.spec, net=net, n_classes=6, parallel=parallel, depth=depth)
    B = -(-net.n_categories // parallel)
    assert dut.latency == B + depth + 1 and dut.interval == B
    accepted, delivered = measure_timing(dut, 12 * B + depth + 4)
    assert delivered[0] - accepted[0] == dut.latency  # latency in cycles
    assert np.all(np.diff(accepted[:10]) == B) and np.all(np.diff(delivered[:10]) == B)


def test_parameter_errors(fixed):
    with pytest.raises(ValueError) as e:
        FAMNNClassifier(spec=fixed.spec, net=fixed.famnn1, n_classes=6, parallel=7)
    assert str(e.value) == "FAMNNClassifier parallel must be an integer in [1, 6] (the categories), not 7"
    with pytest.raises(ValueError) as e:
        FAMNNClassifier(spec=fixed.spec, net=fixed.famnn1, n_classes=6, parallel=4, depth=6)
    assert str(e.value) == "FAMNNClassifier depth must be an integer >= 10 for parallel=4, not 6"
    with pytest.raises(ValueError) as e:
        FamnnNav(fixed=fixed, parallel=0)
    assert str(e.value) == "FamnnNav parallel must be a positive integer or 'all', not 0"


# -- the top -----------------------------------------------------------------------------


@pytest.mark.parametrize("parallel", [1, 5, "all"])
@pytest.mark.parametrize(("idle", "backpressure"), TRAFFIC)
def test_top_is_bit_exact_with_the_fixed_model(fixed, nav_codes, parallel, idle, backpressure):
    XT, XO = top_inputs(fixed, nav_codes)
    dut = FamnnNav(fixed=fixed, parallel=parallel, seed=0x1234)
    got = run_top(dut, XT, XO, idle=idle, backpressure=backpressure)
    np.testing.assert_array_equal(got, expected_rows(fixed, XT, XO, 0x1234))


@pytest.mark.parametrize("parallel", [1, 4, 6, 16, "all"])
def test_top_latency_and_one_decision_per_clock_at_full_parallelism(fixed, parallel):
    dut = FamnnNav(fixed=fixed, parallel=parallel)

    def setup(ctx):
        for k in range(5):
            ctx.set(dut.i.payload.xo[k], 3)

    accepted, delivered = measure_timing(dut, 8 * dut.interval + dut.latency + 2, setup)
    assert delivered[0] - accepted[0] == dut.latency
    assert np.all(np.diff(delivered[:6]) == dut.interval)
    if parallel == "all":
        # Both classifiers have 31 and 6 lanes: 5 tree levels, depth 3 + 2 * 5 = 13.
        assert dut.interval == 1 and dut.latency == 1 + 13 + 1 + 1 + 2 + 1


@pytest.mark.parametrize("parallel", [2, "all"])
def test_reset_in_the_middle_of_a_stream(fixed, nav_codes, parallel):
    XT, XO = top_inputs(fixed, nav_codes, k=60)
    rst = Signal()
    dut = FamnnNav(fixed=fixed, parallel=parallel, seed=0x0F0F)
    sim = Simulator(ResetInserter(rst)(dut))
    sim.add_clock(1e-8)
    got = []

    async def tb(ctx):
        put = put_top(dut)
        ctx.set(dut.o.ready, 1)
        # Part of a stream, then a reset while inputs and results are in flight.
        for item in list(zip(XT, XO))[:7]:
            put(ctx, item)
            ctx.set(dut.i.valid, 1)
            await ctx.tick().until(dut.i.ready)
        ctx.set(dut.i.valid, 0)
        ctx.set(rst, 1)
        await ctx.tick()
        ctx.set(rst, 0)
        assert ctx.get(dut.o.valid) == 0
        # After the reset: the LFSR starts again from its seed, nothing old comes out.
        for item in zip(XT, XO):
            put(ctx, item)
            ctx.set(dut.i.valid, 1)
            while True:
                _, _, ready, ov, *vals = await ctx.tick().sample(dut.i.ready, dut.o.valid, *top_fields(dut))
                if ov:
                    got.append(tuple(vals))
                if ready:
                    break
        ctx.set(dut.i.valid, 0)
        while len(got) < len(XT):
            _, _, ov, *vals = await ctx.tick().sample(dut.o.valid, *top_fields(dut))
            if ov:
                got.append(tuple(vals))

    sim.add_testbench(tb)
    sim.run()
    np.testing.assert_array_equal(np.array(got), expected_rows(fixed, XT, XO, 0x0F0F))


def test_top_with_other_widths_and_the_trained_model(model, trained):
    _, data = trained
    for n in (6, 12):
        spec = FixedSpec(n=n)
        fx = FixedModel.trained(model, data, spec)
        assert isinstance(fx.nn3, IntNN3)
        q = Quantiser(spec)
        rng = np.random.default_rng(n)
        XT = q(rng.random((40, 5)))
        XO = q(np.where(rng.random((40, 5)) < 0.5, rng.random((40, 5)) * 0.5, 1.0))
        got = run_top(FamnnNav(fixed=fx, parallel=8, seed=77), XT, XO, backpressure=0.2)
        np.testing.assert_array_equal(got, expected_rows(fx, XT, XO, 77))
