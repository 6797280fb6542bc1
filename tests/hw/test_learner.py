# amaranth: UnusedElaboratable=no
"""The hardware SFAM learner against IntSFAM, sample by sample and memory word by memory word."""

import numpy as np
import pytest
from amaranth import ClockDomain, Module
from amaranth.back import verilog
from amaranth.sim import Simulator
from hypothesis import given, settings
from hypothesis import strategies as st

from famnn.hw import streams
from famnn.hw.learner import Outcome, SFAMLearner, Target, learn_latency, learning_cycles
from famnn.hw.reference import tracking_steps
from famnn.model import memory
from famnn.model.core.fixedpoint import FixedSpec, Quantiser
from famnn.model.fixed import IntSFAM
from tests.strategies import labelled_codes

SPEC = FixedSpec()

TRAFFIC = [
    pytest.param(0.0, 0.0, id="full-rate"),
    pytest.param(0.3, 0.0, id="idle"),
    pytest.param(0.0, 0.4, id="backpressure"),
    pytest.param(0.3, 0.4, id="idle+backpressure"),
]


def learner_for(net: IntSFAM, *, capacity: int, n_classes: int, boot: bool = False, parallel: int = 1) -> SFAMLearner:
    kw = dict(weights=net.weights_, labels=net.labels_) if boot else {}
    return SFAMLearner(
        spec=net.spec, capacity=capacity, n_classes=n_classes, theta=net.theta, step=net.step, parallel=parallel, **kw
    )


def simulate(dut, X, y, *, learn=1, idle=0.0, backpressure=0.0, seed=5, host=None):
    """Stream ``(X, y)`` through ``dut``; the results, the memories, the count and the refusals.

    ``host``: an async function of ``(ctx, dut)`` run before the samples (host writes and reads).
    """
    items = [{"x": [int(v) for v in X[k]], "label": int(y[k]), "learn": learn} for k in range(len(X))]
    p = dut.o.payload
    out = {}

    async def testbench(ctx):
        if host is not None:
            out["host"] = await host(ctx, dut)
        t = await streams.transfer(
            ctx,
            dut,
            items,
            fields=[p.category, p.label, p.outcome, p.unfamiliar],
            idle=streams.bernoulli(idle, seed),
            backpressure=streams.bernoulli(backpressure, seed + 1),
        )
        out["rows"] = [(int(c), int(lab), Outcome(o), int(u)) for c, lab, o, u in t.rows]
        out["cycles"] = [d - a + 1 for a, d in zip(t.accepted, t.delivered)]
        out["words"], out["labels"] = dut.contents(ctx)
        out["count"] = ctx.get(dut.count)
        out["refused"] = ctx.get(dut.refused)

    sim = Simulator(dut)
    sim.add_clock(streams.CLOCK_PERIOD_S)
    sim.add_testbench(testbench)
    # a watchdog: every search ends within C + 1 passes of C + 3 cycles, so a hang fails the test
    budget = (len(X) + 1) * (dut.capacity + 1) * (dut.capacity + 4) * 4 + 20_000

    async def watchdog(ctx):
        for _ in range(budget):
            if "rows" in out:
                return
            await ctx.tick()
        raise AssertionError(f"the learner did not answer every command within {budget} cycles")

    sim.add_testbench(watchdog)
    sim.run()
    return out


def expected_rows(history, y):
    """IntSFAM's history as the learner's results: (category, label, outcome, unfamiliar)."""
    out = []
    for k, J, created in history:
        if J < 0:
            out.append((0, int(y[k]), Outcome.REFUSED, 0))
        else:
            out.append((J, int(y[k]), Outcome.COMMITTED if created else Outcome.ACCEPTED, 0))
    return out


def expected_words(net: IntSFAM, capacity: int):
    """The words of ``famnn.model.memory``'s weight memory that ``net`` fills, and its labels (a
    label word is the label alone, at bit 0)."""
    lw = memory.layouts(net.spec, capacity=(capacity, capacity))["famnn1.w"]
    words = [lw.pack(**{f"w{i}": int(v) for i, v in enumerate(row)}, norm=int(row.sum())) for row in net.weights_]
    labels = [int(v) for v in net.labels_]
    pad = [0] * (capacity - net.n_categories)
    return words + pad, labels + pad


def check_against(net: IntSFAM, out, history, X, y, capacity):
    assert out["rows"] == expected_rows(history, y)
    words, labels = expected_words(net, capacity)
    assert out["words"] == words
    assert out["labels"] == labels
    assert out["count"] == net.n_categories
    assert out["refused"] == net.n_refused_


def random_stream(seed, n, *, n_classes, bad_labels=True):
    rng = np.random.default_rng(seed)
    X = rng.integers(0, SPEC.q_max + 1, size=(n, SPEC.m))
    # a few near-duplicates, so that existing categories accept and the weights move
    X[n // 2 :] = np.clip(X[: n - n // 2] + rng.integers(-40, 41, size=(n - n // 2, SPEC.m)), 0, SPEC.q_max)
    hi = (1 << max(1, n_classes.bit_length())) - 1 if bad_labels else n_classes
    lo = 0 if bad_labels else 1
    y = rng.integers(lo, hi + 1, size=n)
    return X, y


# -- against IntSFAM, sample by sample -------------------------------------------------------------


@pytest.mark.parametrize("parallel", [1, 5])
@pytest.mark.parametrize("idle, backpressure", TRAFFIC)
def test_random_stream_bit_exact(idle, backpressure, parallel):
    """Seeded random codes and labels (some out of range), a capacity that fills up: every result
    and the final memories equal IntSFAM's."""
    X, y = random_stream(3, 60, n_classes=5)
    net = IntSFAM(spec=SPEC, rho=0.55, epsilon=1e-4, capacity=12, n_classes=5)
    history = []
    net.fit(X, y, history=history)
    assert net.n_refused_ > 0 and net.n_categories == 12  # the stream exercises refusal and a full memory
    out = simulate(
        learner_for(net, capacity=12, n_classes=5, parallel=parallel), X, y, idle=idle, backpressure=backpressure
    )
    check_against(net, out, history, X, y, 12)


@pytest.mark.parametrize("parallel", [1, 4])
@pytest.mark.parametrize("rho", [0.0, 0.3, 0.8])
def test_match_tracking_chains(rho, parallel):
    """Many classes on overlapping inputs: searches that track through several wrong-label categories."""
    X, y = random_stream(11, 50, n_classes=8, bad_labels=False)
    net = IntSFAM(spec=SPEC, rho=rho, epsilon=1e-4, capacity=40, n_classes=8)
    history = []
    net.fit(X, y, history=history)
    out = simulate(learner_for(net, capacity=40, n_classes=8, parallel=parallel), X, y)
    check_against(net, out, history, X, y, 40)


@pytest.mark.parametrize("parallel", [1, 3])
def test_step_zero(parallel):
    """epsilon = 0: match tracking leaves the threshold at the match, so the pass keeps only the
    candidates after the last one tried."""
    X, y = random_stream(5, 50, n_classes=4, bad_labels=False)
    net = IntSFAM(spec=SPEC, rho=0.3, epsilon=0.0, capacity=30, n_classes=4)
    assert net.step == 0
    history = []
    net.fit(X, y, history=history)
    out = simulate(learner_for(net, capacity=30, n_classes=4, parallel=parallel), X, y)
    check_against(net, out, history, X, y, 30)


@pytest.mark.parametrize("parallel", [1, 4])
@pytest.mark.parametrize("name, capacity, n_classes", [("famnn1", 16, 6), ("famnn2", 64, 30)])
def test_paper_training_sets(trained, name, capacity, n_classes, parallel):
    """The paper's FAMNN1 and FAMNN2 training sets, quantised, learnt in hardware from an empty
    memory: the models ``famnn train`` writes as ``fixed.trained``, result by result."""
    model, data = trained
    X, y = data[name]
    Xq = Quantiser(SPEC)(X)
    f = getattr(model, name)
    net = IntSFAM(spec=SPEC, rho=f.rho, epsilon=f.epsilon, capacity=capacity, n_classes=n_classes)
    history = []
    net.fit(Xq, y, history=history)
    out = simulate(learner_for(net, capacity=capacity, n_classes=n_classes, parallel=parallel), Xq, y)
    check_against(net, out, history, Xq, y, capacity)
    ref = getattr(model.fixed["trained"], name)
    assert np.array_equal(net.weights_, ref.weights_) and np.array_equal(net.labels_, ref.labels_)


@settings(max_examples=25, deadline=None)
@given(labelled_codes(q_max=15, max_m=4, max_n=14), st.integers(1, 4))
def test_hypothesis_streams(case, parallel):
    """Random codes (n = 4 bits, M = 1..4) and labels 0..3, label 0 out of range, a small capacity."""
    X, y, rho = case
    spec = FixedSpec(n=4, m=X.shape[1])
    net = IntSFAM(spec=spec, rho=rho, epsilon=1e-4, capacity=4, n_classes=3)
    history = []
    net.fit(X, y, history=history)
    out = simulate(learner_for(net, capacity=4, n_classes=3, parallel=parallel), X, y)
    check_against(net, out, history, X, y, 4)


def search_passes(net: IntSFAM, I, label) -> int:
    """The scans the learner makes for one sample: 1 + the match-tracking steps of IntSFAM's search."""
    return 1 + tracking_steps(net, I, label)


@pytest.mark.parametrize("parallel", [1, 3])
def test_latency_is_the_design_figure(parallel):
    """Measured cycles per sample equal :func:`learn_latency` for every sample of a stream with
    refusals, commits, acceptances and match tracking."""
    X, y = random_stream(3, 60, n_classes=5)
    C = 12
    net = IntSFAM(spec=SPEC, rho=0.55, epsilon=1e-4, capacity=C, n_classes=5)
    expected = []
    for k in range(len(X)):
        count = net.n_categories
        bad = not 1 <= y[k] <= 5
        passes = 0 if bad or count == 0 else search_passes(net, net.complement(X[k : k + 1])[0], y[k])
        h = []
        net.partial_fit(X[k : k + 1], y[k : k + 1], history=h)
        (_, J, created) = h[0]
        outcome = Outcome.REFUSED if J < 0 else Outcome.COMMITTED if created else Outcome.ACCEPTED
        expected.append(learn_latency(count=count, passes=passes, outcome=outcome, parallel=parallel))
    dut = SFAMLearner(spec=SPEC, capacity=C, n_classes=5, theta=net.theta, step=net.step, parallel=parallel)
    r = learning_cycles(dut, X, y)
    assert r["cycles"] == expected
    assert max(expected) > -(-C // parallel) + 5  # some samples track through more than one pass


@pytest.mark.parametrize(("capacity", "parallel"), [(16, 1), (16, 16), (64, 1)])
def test_the_worst_case_is_measured(capacity, parallel):
    """The worst case of docs/learning-hw.md, measured: a full memory of identical categories of label 1
    and a sample of label 2 that every one of them resonates with. With epsilon = 0 (step 0) match
    tracking leaves the threshold at the twins' equal match, so the search tries all C, one pass each,
    and one more pass finds none: C + 1 passes, then a refusal, 2 + (C + 1)(ceil(C/P) + 2) cycles."""
    w = np.concatenate([np.full(SPEC.m, 200), np.full(SPEC.m, SPEC.q_max - 600)])
    net = IntSFAM(spec=SPEC, rho=0.2, epsilon=0.0, capacity=capacity, n_classes=2)
    assert net.step == 0
    net.weights_, net.labels_ = np.tile(w, (capacity, 1)), np.ones(capacity, dtype=np.int64)
    dut = learner_for(net, capacity=capacity, n_classes=2, boot=True, parallel=parallel)
    X, y = np.array([[400] * SPEC.m]), np.array([2])
    assert search_passes(net, net.complement(X)[0], 2) == capacity + 1
    history = []
    net.partial_fit(X, y, history=history)
    assert history == [(0, -1, False)] and net.n_refused_ == 1
    r = learning_cycles(dut, X, y)
    want = 2 + (capacity + 1) * (-(-capacity // parallel) + 2)
    formula = learn_latency(count=capacity, passes=capacity + 1, outcome=Outcome.REFUSED, parallel=parallel)
    assert r["outcome"] == ["refused"]
    assert r["cycles"] == [want] == [formula]


# -- corner cases by name --------------------------------------------------------------------------


def test_capacity_full_refuses_and_writes_nothing():
    net = IntSFAM(spec=SPEC, rho=0.9, capacity=1, n_classes=2)
    X = np.array([[0] * SPEC.m, [SPEC.q_max] * SPEC.m, [0] * SPEC.m])
    y = np.array([1, 2, 1])
    history = []
    net.fit(X, y, history=history)
    out = simulate(learner_for(net, capacity=1, n_classes=2), X, y)
    check_against(net, out, history, X, y, 1)
    assert [r[2] for r in out["rows"]] == [Outcome.COMMITTED, Outcome.REFUSED, Outcome.ACCEPTED]
    assert out["refused"] == 1


@pytest.mark.parametrize("bad", [0, 3])
def test_label_out_of_range_refused(bad):
    """n_classes = 2: labels 0 and 3 fit the 2-bit label field but name no class."""
    net = IntSFAM(spec=SPEC, rho=0.5, capacity=4, n_classes=2)
    X = np.array([[100] * SPEC.m, [100] * SPEC.m, [900] * SPEC.m])
    y = np.array([bad, 1, bad])
    history = []
    net.fit(X, y, history=history)
    out = simulate(learner_for(net, capacity=4, n_classes=2), X, y)
    check_against(net, out, history, X, y, 4)
    assert out["refused"] == 2 and out["count"] == 1


@pytest.mark.parametrize("parallel", [1, 2])
@pytest.mark.parametrize("label", [1, 2])
def test_tie_goes_to_the_lower_index(label, parallel):
    """Two identical categories with different classes: the lower index is tried first; after a
    wrong label there, match tracking lifts the threshold above its twin's equal match."""
    w = np.concatenate([np.full(SPEC.m, 200), np.full(SPEC.m, SPEC.q_max - 600)])
    net = IntSFAM(spec=SPEC, rho=0.2, capacity=4, n_classes=2)
    net.weights_, net.labels_ = np.array([w, w]), np.array([1, 2])
    dut = learner_for(net, capacity=4, n_classes=2, boot=True, parallel=parallel)
    X, y = np.array([[400] * SPEC.m]), np.array([label])
    history = []
    net.partial_fit(X, y, history=history)
    out = simulate(dut, X, y)
    check_against(net, out, history, X, y, 4)
    assert out["rows"][0][2] == (Outcome.ACCEPTED if label == 1 else Outcome.COMMITTED)


@pytest.mark.parametrize("parallel", [1, 3])
def test_duplicate_inputs(parallel):
    X = np.array([[512, 3, 1000, 0, 77]] * 4)
    y = np.array([1, 1, 2, 1])
    net = IntSFAM(spec=SPEC, rho=0.4, capacity=4, n_classes=2)
    history = []
    net.fit(X, y, history=history)
    check_against(net, simulate(learner_for(net, capacity=4, n_classes=2, parallel=parallel), X, y), history, X, y, 4)


def test_vigilance_boundary():
    """A sample whose match equals theta resonates; one below it does not."""
    net = IntSFAM(spec=SPEC, rho=0.5, capacity=4, n_classes=1)
    theta = net.theta
    base = np.zeros(SPEC.m, dtype=np.int64)
    # I = [x, Q - x] against w = [0.., Q..]: S = sum(Q - x) = M Q - sum(x)
    at, rest = base.copy(), SPEC.norm_I - theta  # spread sum(x) = M Q - theta over the components
    for k in range(SPEC.m):
        at[k], rest = min(rest, SPEC.q_max), rest - min(rest, SPEC.q_max)
    assert rest == 0 and at[-1] < SPEC.q_max
    X, y = np.array([base, at]), np.array([1, 1])
    history = []
    net.fit(X, y, history=history)
    assert [h[2] for h in history] == [True, False]
    check_against(net, simulate(learner_for(net, capacity=4, n_classes=1), X, y), history, X, y, 4)
    net2 = IntSFAM(spec=SPEC, rho=0.5, capacity=4, n_classes=1)
    X2 = np.array([base, at + np.eye(SPEC.m, dtype=np.int64)[-1]])
    h2 = []
    net2.fit(X2, y[:2], history=h2)
    assert [h[2] for h in h2] == [True, True]
    check_against(net2, simulate(learner_for(net2, capacity=4, n_classes=1), X2, y[:2]), h2, X2, y[:2], 4)


# -- inference and the host port ------------------------------------------------------------------


@pytest.mark.parametrize("idle, backpressure", TRAFFIC[::3])
def test_inference_matches_explain(idle, backpressure):
    X, y = random_stream(7, 40, n_classes=5, bad_labels=False)
    net = IntSFAM(spec=SPEC, rho=0.5, capacity=16, n_classes=5).fit(X, y)
    Xi = np.random.default_rng(8).integers(0, SPEC.q_max + 1, size=(30, SPEC.m))
    out = simulate(
        learner_for(net, capacity=16, n_classes=5, boot=True),
        Xi,
        np.zeros(30),
        learn=0,
        idle=idle,
        backpressure=backpressure,
    )
    e = net.explain(Xi)
    assert out["rows"] == [
        (int(c), int(lab), Outcome.INFERRED, int(u)) for c, lab, u in zip(e.category, e.labels, e.unfamiliar)
    ]


@pytest.mark.parametrize("parallel", [1, 3])
def test_boot_image_written_and_read_back(trained, parallel):
    """The famnn1 words of ``famnn.model.memory.image`` written through the host port into an empty
    learner, read back word for word, then inference equals the model's."""
    model, _ = trained
    fixed = model.fixed["trained"]
    img = memory.image(fixed)
    net = fixed.famnn1
    C = img.layouts["famnn1.w"].depth
    dut = SFAMLearner(spec=SPEC, capacity=C, n_classes=6, theta=0, step=net.step, parallel=parallel)
    writes = [(Target.W, a, w) for a, w in enumerate(img.words["famnn1.w"])]
    writes += [(Target.LABEL, a, w) for a, w in enumerate(img.words["famnn1.label"])]
    writes += [(Target.THETA, 0, img.words["famnn1.theta"][0]), (Target.COUNT, 0, img.count["famnn1"])]

    async def host(ctx, dut):
        for t, a, w in writes:
            ctx.set(dut.wr.payload, {"target": t, "addr": a, "data": w})
            ctx.set(dut.wr.valid, 1)
            await ctx.tick().until(dut.wr.ready)
        ctx.set(dut.wr.valid, 0)
        back = []
        ctx.set(dut.rdata.ready, 1)
        for t, a, _ in writes:
            ctx.set(dut.rd.payload, {"target": t, "addr": a})
            ctx.set(dut.rd.valid, 1)
            await ctx.tick().until(dut.rd.ready)
            ctx.set(dut.rd.valid, 0)
            (word,) = await ctx.tick().sample(dut.rdata.payload).until(dut.rdata.valid)
            back.append(int(word))
        ctx.set(dut.rdata.ready, 0)
        return back

    Xi = np.random.default_rng(2).integers(0, SPEC.q_max + 1, size=(20, SPEC.m))
    out = simulate(dut, Xi, np.zeros(20), learn=0, host=host)
    assert out["host"] == [w for _, _, w in writes]
    assert out["count"] == net.n_categories
    e = net.explain(Xi)
    assert [r[:2] for r in out["rows"]] == [(int(c), int(lab)) for c, lab in zip(e.category, e.labels)]
    assert [r[3] for r in out["rows"]] == [int(u) for u in e.unfamiliar]


# -- parameters ------------------------------------------------------------------------------------


def test_parameters_are_checked():
    with pytest.raises(ValueError, match=r"^SFAMLearner capacity must lie in an integer >= 1, not 0$"):
        SFAMLearner(spec=SPEC, capacity=0, n_classes=2, theta=0, step=1)
    with pytest.raises(TypeError, match=r"^SFAMLearner n_classes must be an integer, not 2.0$"):
        SFAMLearner(spec=SPEC, capacity=2, n_classes=2.0, theta=0, step=1)
    with pytest.raises(ValueError, match=r"^SFAMLearner theta must lie in \[0, 10230\], not 10231$"):
        SFAMLearner(spec=SPEC, capacity=2, n_classes=2, theta=10231, step=1)
    with pytest.raises(ValueError, match=r"^SFAMLearner parallel must lie in \[1, 2\], not 3$"):
        SFAMLearner(spec=SPEC, capacity=2, n_classes=2, theta=0, step=1, parallel=3)
    with pytest.raises(ValueError, match=r"^SFAMLearner holds 3 categories, more than its capacity 2$"):
        SFAMLearner(spec=SPEC, capacity=2, n_classes=2, theta=0, step=1, weights=np.zeros((3, 10)), labels=np.ones(3))


def test_host_write_waits_for_the_command_in_flight():
    """A write offered during a search is taken only after that command's result: the search
    runs on the old contents, the next command on the new (here: a label rewritten)."""
    net = IntSFAM(spec=SPEC, rho=0.3, capacity=8, n_classes=3)
    X, y = random_stream(9, 6, n_classes=3, bad_labels=False)
    net.fit(X, y)
    dut = learner_for(net, capacity=8, n_classes=3, boot=True)
    probe = X[:1]
    J = int(net.explain(probe).category[0])
    new_label = 1 + int(net.labels_[J]) % 3
    seen = {}

    async def testbench(ctx):
        ctx.set(dut.o.ready, 1)
        ctx.set(dut.i.payload, {"x": [int(v) for v in probe[0]], "label": 0, "learn": 0})
        ctx.set(dut.i.valid, 1)
        await ctx.tick().until(dut.i.ready)
        ctx.set(dut.i.valid, 0)
        ctx.set(dut.wr.payload, {"target": Target.LABEL, "addr": J, "data": new_label})
        ctx.set(dut.wr.valid, 1)
        taken_before_result = False
        while True:
            _, _, o_valid, wr_ready, lab = await ctx.tick().sample(dut.o.valid, dut.wr.ready, dut.o.payload.label)
            if wr_ready:
                taken_before_result = "first" not in seen
                break
            if o_valid:
                seen["first"] = int(lab)
        ctx.set(dut.wr.valid, 0)
        seen["taken_before_result"] = taken_before_result
        ctx.set(dut.i.valid, 1)
        await ctx.tick().until(dut.i.ready)
        ctx.set(dut.i.valid, 0)
        (lab,) = await ctx.tick().sample(dut.o.payload.label).until(dut.o.valid)
        seen["second"] = int(lab)

    sim = Simulator(dut)
    sim.add_clock(streams.CLOCK_PERIOD_S)
    sim.add_testbench(testbench)
    sim.run()
    assert seen == {"first": int(net.labels_[J]), "taken_before_result": False, "second": new_label}


@pytest.mark.parametrize("parallel", [1, 4])
def test_verilog_generates(parallel):
    """The learner converts to Verilog with its two memories (what a top will instantiate): 16 / P
    words of P categories each."""
    dut = SFAMLearner(
        spec=SPEC, capacity=16, n_classes=6, theta=SPEC.vigilance_threshold(0.4), step=1, parallel=parallel
    )
    v = verilog.convert(dut, name="sfam_learner")
    assert "module sfam_learner" in v
    width = parallel * (2 * SPEC.m * SPEC.n + SPEC.sum_width)  # 114 bits a category: the weights, then the norm
    depth = 16 // parallel
    assert (
        f"reg [{width - 1}:0] wmem [{depth - 1}:0];" in v and f"reg [{3 * parallel - 1}:0] lmem [{depth - 1}:0];" in v
    )


@pytest.mark.parametrize("parallel", [1, 2])
def test_reset_in_the_middle_of_learning(parallel):
    """A reset during a search aborts that sample and keeps every category learnt before it; the
    samples after the reset learn on top, as IntSFAM does without the aborted sample."""
    X, y = random_stream(13, 30, n_classes=4, bad_labels=False)
    k = 20
    net = IntSFAM(spec=SPEC, rho=0.5, capacity=24, n_classes=4)
    keep = np.r_[0:k, k + 1 : len(X)]
    history = []
    net.fit(X[keep], y[keep], history=history)
    assert IntSFAM(spec=SPEC, rho=0.5, capacity=24, n_classes=4).fit(X[: k + 1], y[: k + 1]).n_categories >= 3
    dut = learner_for(net, capacity=24, n_classes=4, parallel=parallel)
    top = Module()
    top.domains.sync = cd = ClockDomain("sync")
    top.submodules.dut = dut
    items = [{"x": [int(v) for v in X[j]], "label": int(y[j]), "learn": 1} for j in range(len(X))]
    p = dut.o.payload
    out = {}

    async def testbench(ctx):
        first = await streams.transfer(ctx, dut, items[:k], fields=[p.category, p.outcome])
        ctx.set(dut.i.payload, items[k])
        ctx.set(dut.i.valid, 1)
        await ctx.tick().until(dut.i.ready)
        ctx.set(dut.i.valid, 0)
        await ctx.tick()  # in the middle of the first pass
        ctx.set(cd.rst, 1)
        await ctx.tick()
        ctx.set(cd.rst, 0)
        out["refused_after_reset"] = ctx.get(dut.refused)
        rest = await streams.transfer(ctx, dut, items[k + 1 :], fields=[p.category, p.outcome])
        out["rows"] = [(int(c), Outcome(o)) for c, o in first.rows + rest.rows]
        out["words"], out["labels"] = dut.contents(ctx)
        out["count"] = ctx.get(dut.count)

    sim = Simulator(top)
    sim.add_clock(streams.CLOCK_PERIOD_S)
    sim.add_testbench(testbench)
    sim.run()
    assert out["rows"] == [(J, Outcome.COMMITTED if new else Outcome.ACCEPTED) for _, J, new in history]
    words, labels = expected_words(net, 24)
    assert (out["words"], out["labels"], out["count"]) == (words, labels, net.n_categories)
    assert out["refused_after_reset"] == 0
