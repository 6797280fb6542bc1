# amaranth: UnusedElaboratable=no
# (Amaranth's own linter option, as in its test suite: the error tests build refused components.)
"""famnn.hw.sfam: each component the classifier is built from, then FAMNNClassifier itself, against
the integer model, with idle cycles, back-pressure and measured latency and throughput."""

import numpy as np
import pytest
from amaranth import Module
from amaranth.lib import wiring
from amaranth.lib.wiring import In, Out
from amaranth.sim import Simulator

from famnn.hw import streams
from famnn.hw.sfam import ChoiceCompare, ComplementCoder, CrossProducts, FAMNNClassifier, MinSum, VigilanceTest
from famnn.model.core.fixedpoint import FixedSpec
from famnn.model.fixed import IntSFAM, choice_beats
from tests.hw.conftest import TRAFFIC, corner_inputs, measure_timing, run_classifier

SPEC = FixedSpec(n=6)


def run_comb(dut, check):
    sim = Simulator(dut)

    async def tb(ctx):
        await check(ctx)

    sim.add_testbench(tb)
    sim.run()


def test_complement_coder():
    dut = ComplementCoder(spec=SPEC)
    rows = [[0] * 5, [63] * 5, [0, 63, 1, 62, 31], list(np.random.default_rng(0).integers(0, 64, 5))]

    async def check(ctx):
        for x in rows:
            ctx.set(dut.x, [int(v) for v in x])
            assert [ctx.get(dut.i[k]) for k in range(10)] == [int(v) for v in x] + [63 - int(v) for v in x]

    run_comb(dut, check)


MINSUM_CASES = [(np.zeros(10), np.zeros(10)), (np.full(10, 63), np.full(10, 63)), (np.zeros(10), np.full(10, 63))]


def minsum_cases(k=200):
    rng = np.random.default_rng(1)
    return MINSUM_CASES + [(rng.integers(0, 64, 10), rng.integers(0, 64, 10)) for _ in range(k)]


def test_min_sum_against_numpy():
    dut = MinSum(spec=SPEC)
    assert dut.latency == 0 and "en" not in dut.signature.members

    async def check(ctx):
        for i, w in minsum_cases():
            ctx.set(dut.i, [int(v) for v in i])
            ctx.set(dut.w, [int(v) for v in w])
            assert ctx.get(dut.s) == int(np.minimum(i, w).sum())

    run_comb(dut, check)


def test_pipelined_min_sum_as_the_classifier_uses_it():
    """The register after the minima loads only when en is high: S follows one enabled cycle later."""
    dut = MinSum(spec=SPEC, pipelined=True)
    assert dut.latency == 1
    cases = minsum_cases(60)

    async def tb(ctx):
        held = None
        for n, (i, w) in enumerate(cases):
            ctx.set(dut.i, [int(v) for v in i])
            ctx.set(dut.w, [int(v) for v in w])
            en = n % 3 != 2  # every third cycle disabled: S must hold
            ctx.set(dut.en, en)
            await ctx.tick()
            if en:
                held = int(np.minimum(i, w).sum())
            assert ctx.get(dut.s) == held, n

    sim = Simulator(dut)
    sim.add_clock(streams.CLOCK_PERIOD_S)
    sim.add_testbench(tb)
    sim.run()


def test_split_min_sum_registers_the_partial_sums():
    """With split, the partial sums are a second register: S follows two enabled cycles later, and holds
    while en is low; split without pipelined is refused."""
    dut = MinSum(spec=SPEC, pipelined=True, split=True)
    assert dut.latency == 2
    cases = minsum_cases(60)

    async def tb(ctx):
        queue = []  # the sums loaded into the minima register, not yet out of the second register
        out = None
        for n, (i, w) in enumerate(cases):
            ctx.set(dut.i, [int(v) for v in i])
            ctx.set(dut.w, [int(v) for v in w])
            en = n % 3 != 2
            ctx.set(dut.en, en)
            await ctx.tick()
            if en:
                queue.append(int(np.minimum(i, w).sum()))
                if len(queue) > 2:
                    queue.pop(0)
                out = queue[0] if len(queue) == 2 else None
            if out is not None:
                assert ctx.get(dut.s) == out, n

    sim = Simulator(dut)
    sim.add_clock(streams.CLOCK_PERIOD_S)
    sim.add_testbench(tb)
    sim.run()
    with pytest.raises(ValueError) as e:
        MinSum(spec=SPEC, split=True)
    assert str(e.value) == "MinSum split needs pipelined=True: its register is a pipeline stage"


class Choice(wiring.Component):
    """CrossProducts into ChoiceCompare, as the classifier wires them (without its register)."""

    def __init__(self, spec):
        self.spec = spec
        s = spec.sum_width
        super().__init__({"s_a": In(s), "w_a": In(s), "s_b": In(s), "w_b": In(s), "a_beats_b": Out(1), "tie": Out(1)})

    def elaborate(self, platform):
        m = Module()
        m.submodules.cross = cross = CrossProducts(spec=self.spec)
        m.submodules.choice = choice = ChoiceCompare(spec=self.spec)
        m.d.comb += [
            cross.s_a.eq(self.s_a),
            cross.w_a.eq(self.w_a),
            cross.s_b.eq(self.s_b),
            cross.w_b.eq(self.w_b),
            choice.x_a.eq(cross.x_a),
            choice.x_b.eq(cross.x_b),
            choice.s_a.eq(self.s_a),
            choice.s_b.eq(self.s_b),
            self.a_beats_b.eq(choice.a_beats_b),
            self.tie.eq(choice.tie),
        ]
        return m


def test_cross_products_and_choice_compare_against_the_model():
    dut = Choice(SPEC)
    top = SPEC.sum_max
    rng = np.random.default_rng(2)
    # Named: equal choices with different S, the same category twice, zero sizes, the widest values.
    cases = [(3, 6, 2, 4), (2, 4, 3, 6), (5, 5, 5, 5), (0, 0, 0, 7), (top, top, top - 1, top - 1), (0, 0, 0, 0)]
    cases += [(top, top, top, top), (1, top, 0, top)]
    for _ in range(300):
        wa, wb = rng.integers(0, top + 1, 2)
        cases.append((int(rng.integers(0, wa + 1)), int(wa), int(rng.integers(0, wb + 1)), int(wb)))

    async def check(ctx):
        for sa, wa, sb, wb in cases:
            for port, v in zip((dut.s_a, dut.w_a, dut.s_b, dut.w_b), (sa, wa, sb, wb)):
                ctx.set(port, v)
            assert ctx.get(dut.a_beats_b) == int(choice_beats(sa, wa, sb, wb)), (sa, wa, sb, wb)
            tie = sa * wb == sb * wa and sa == sb
            assert ctx.get(dut.tie) == int(tie), (sa, wa, sb, wb)

    run_comb(dut, check)


def test_vigilance_threshold_boundary():
    theta = SPEC.vigilance_threshold(0.4)
    dut = VigilanceTest(spec=SPEC, theta=theta)

    async def check(ctx):
        for s, want in ((theta - 1, 0), (theta, 1), (theta + 1, 1), (0, 0), (SPEC.sum_max, 1)):
            ctx.set(dut.s, s)
            assert ctx.get(dut.resonant) == want

    run_comb(dut, check)


def test_vigilance_test_refuses_a_bad_theta():
    with pytest.raises(ValueError) as e:
        VigilanceTest(spec=SPEC, theta=631)
    assert str(e.value) == "VigilanceTest theta must lie in [0, 630], not 631"
    with pytest.raises(TypeError) as e:
        VigilanceTest(spec=SPEC, theta=0.5)
    assert str(e.value) == "VigilanceTest theta must be an integer or None, not 0.5"


def test_choice_compare_ties_rule_lower_index_wins():
    """``a_first`` (with ``index_width``): a beats b, or a full tie and ``j_a < j_b``."""
    dut = ChoiceCompare(spec=SPEC, index_width=3)
    # (x_a, x_b, s_a, s_b, j_a, j_b, a_first)
    cases = [(7, 5, 1, 9, 6, 0, 1), (5, 7, 9, 1, 0, 6, 0), (4, 4, 3, 2, 5, 1, 1), (4, 4, 2, 3, 1, 5, 0)]
    cases += [(4, 4, 3, 3, 1, 5, 1), (4, 4, 3, 3, 5, 1, 0), (4, 4, 3, 3, 2, 2, 0)]

    async def check(ctx):
        for *values, want in cases:
            for port, v in zip((dut.x_a, dut.x_b, dut.s_a, dut.s_b, dut.j_a, dut.j_b), values):
                ctx.set(port, v)
            assert ctx.get(dut.a_first) == want, values

    run_comb(dut, check)
    assert "j_a" not in ChoiceCompare(spec=SPEC).signature.members


def test_choice_compare_refuses_a_bad_index_width():
    with pytest.raises(ValueError) as e:
        ChoiceCompare(spec=SPEC, index_width=0)
    assert str(e.value) == "ChoiceCompare index_width must be a positive integer or None, not 0"
    with pytest.raises(TypeError) as e:
        ChoiceCompare(spec=SPEC, index_width=2.0)
    assert str(e.value) == "ChoiceCompare index_width must be a positive integer or None, not 2.0"


def test_vigilance_test_threshold_holds_a_raised_threshold():
    """With a match-tracking step the threshold input holds up to ``sum_max + step``: a threshold
    above every match is never met (a port of ``sum_width`` bits would wrap it to a small one)."""
    step = 400  # sum_max = 630 (10 bits); 630 + 400 = 1030 needs 11
    dut = VigilanceTest(spec=SPEC, theta=None, step=step)
    assert dut.threshold_max == SPEC.sum_max + step and len(dut.threshold) == 11
    assert len(VigilanceTest(spec=SPEC, theta=None).threshold) == SPEC.sum_width

    async def check(ctx):
        for s, thr, want in ((SPEC.sum_max, SPEC.sum_max + step, 0), (SPEC.sum_max, SPEC.sum_max + 1, 0), (7, 7, 1)):
            ctx.set(dut.s, s)
            ctx.set(dut.threshold, thr)
            assert ctx.get(dut.resonant) == want, (s, thr)

    run_comb(dut, check)


def test_vigilance_test_refuses_a_bad_step():
    with pytest.raises(ValueError) as e:
        VigilanceTest(spec=SPEC, theta=None, step=-1)
    assert str(e.value) == "VigilanceTest step must be a non-negative integer, not -1"
    with pytest.raises(TypeError) as e:
        VigilanceTest(spec=SPEC, theta=None, step=True)
    assert str(e.value) == "VigilanceTest step must be a non-negative integer, not True"


# -- the classifier --------------------------------------------------------------------------------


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


@pytest.mark.parametrize("parallel", [16, 11])
def test_famnn2_with_two_and_three_blocks(fixed, nav_codes, parallel):
    # 31 categories: B = 2 (two accumulators, one pair in the combine) and B = 3 (three, one block
    # each); the winner may be in any accumulator.
    net = fixed.famnn2
    rng = np.random.default_rng(parallel)
    X = np.concatenate([corner_inputs(fixed.spec), rng.integers(0, fixed.spec.q_max + 1, (60, 5)), nav_codes[1][:80]])
    dut = FAMNNClassifier(spec=fixed.spec, net=net, n_classes=30, parallel=parallel)
    assert dut.blocks == {16: 2, 11: 3}[parallel]
    got = run_classifier(dut, X, idle=0.2, backpressure=0.2)
    np.testing.assert_array_equal(got, expect(net, X))
    assert len(set(got[:, 1] // parallel)) == dut.blocks  # a winner from every block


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
    assert dut.latency == B + depth + 1 and dut.interval == B
    accepted, delivered = measure_timing(dut, 12)
    assert delivered[0] - accepted[0] == dut.latency  # latency in cycles
    assert np.all(np.diff(accepted[:10]) == B) and np.all(np.diff(delivered[:10]) == B)


def test_parameter_errors(fixed):
    net = fixed.famnn1
    cases = [
        (dict(parallel=7), ValueError, "FAMNNClassifier parallel must be an integer in [1, 6] (the capacity), not 7"),
        (dict(parallel=0), ValueError, "FAMNNClassifier parallel must be an integer in [1, 6] (the capacity), not 0"),
        (
            dict(parallel="all"),
            TypeError,
            "FAMNNClassifier parallel must be an integer in [1, 6] (the capacity), not 'all'",
        ),
        (dict(parallel=4, depth=6), ValueError, "FAMNNClassifier depth must be an integer >= 20 for parallel=4, not 6"),
        (
            dict(parallel=4, depth=10.0),
            TypeError,
            "FAMNNClassifier depth must be an integer >= 20 for parallel=4, not 10.0",
        ),
        (
            dict(parallel=1, capacity=5),
            ValueError,
            "FAMNNClassifier capacity must be an integer >= 6 (the net's categories), not 5",
        ),
        (
            dict(parallel=1, capacity=8.0),
            TypeError,
            "FAMNNClassifier capacity must be an integer >= 6 (the net's categories), not 8.0",
        ),
        (
            dict(parallel=9, capacity=8),
            ValueError,
            "FAMNNClassifier parallel must be an integer in [1, 8] (the capacity), not 9",
        ),
        (dict(parallel=1, host=1), TypeError, "FAMNNClassifier host must be a bool, not 1"),
        (dict(parallel=1, target="xc7"), ValueError, "FAMNNClassifier target must be one of generic, ecp5, not 'xc7'"),
    ]
    for kwargs, kind, message in cases:
        with pytest.raises(kind) as e:
            FAMNNClassifier(spec=fixed.spec, net=net, n_classes=6, **kwargs)
        assert str(e.value) == message
    other = FixedSpec(n=8)
    with pytest.raises(ValueError) as e:
        FAMNNClassifier(spec=other, net=net, n_classes=6, parallel=1)
    assert str(e.value) == f"FAMNNClassifier net was made for {fixed.spec!r}, not for spec {other!r}"
