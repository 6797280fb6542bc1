"""Named scenarios for the sfam_learner Verilog: every result, count and memory word equal to IntSFAM's.

The design's configuration comes from ``FAMNN_LEARNER_DESC`` (sfam_learner.json,
:func:`famnn.hw.learning.describe_learner`); ``FAMNN_LEARNER_VECTORS`` is an .npz with ``paper_x``,
``paper_y``: a paper training set, quantised, whose classes fit the configuration. The other streams
are drawn here from fixed seeds.

The memories and the count are reset-less, so one test's categories would stay for the next: each
test first clears the memories through the host port (every word 0, count 0, theta the generation
value), which also exercises the port.
"""

from __future__ import annotations

import os

import cocotb
import numpy as np
from cocotb.triggers import FallingEdge, ReadOnly, RisingEdge

from famnn.hw.cocotb_tests.common import load_learner_desc
from famnn.hw.reference import tracking_steps
from famnn.hw.streams import bernoulli
from famnn.hw.tb import LearnerTB, stalls
from famnn.model.core.fixedpoint import FixedSpec
from famnn.model.fixed import IntSFAM
from famnn.model.memory import layouts

W, LABEL, THETA, COUNT = 0, 1, 2, 3  # famnn.hw.learner.Target
ACCEPTED, COMMITTED, REFUSED, INFERRED = 0, 1, 2, 3  # famnn.hw.learner.Outcome


class Case:
    """The design's configuration, its reference IntSFAM, and the word layout of its weight memory."""

    def __init__(self):
        self.desc = load_learner_desc()
        c = self.desc["config"]
        self.spec = FixedSpec(**c["spec"])
        self.C, self.K, self.theta, self.step = c["capacity"], c["n_classes"], c["theta"], c["step"]
        self.parallel = c["parallel"]
        self.lay = layouts(self.spec, capacity=(self.C, self.C))["famnn1.w"]

    def net(self) -> IntSFAM:
        """An empty IntSFAM with the design's threshold, step, capacity and classes."""
        net = IntSFAM(spec=self.spec, rho=0.0, capacity=self.C, n_classes=self.K)
        net.theta, net.step = self.theta, self.step
        return net

    def word(self, weights, norm=None) -> int:
        w = [int(v) for v in weights]
        return self.lay.pack(**{f"w{i}": v for i, v in enumerate(w)}, norm=sum(w) if norm is None else int(norm))

    def memories(self, net: IntSFAM) -> tuple[list[int], list[int]]:
        """The words of every address that ``net`` fills (0 beyond its categories), and its labels."""
        pad = [0] * (self.C - net.n_categories)
        return [self.word(w) for w in net.weights_] + pad, [int(v) for v in net.labels_] + pad

    def random_stream(self, seed: int, n: int, *, bad_labels: bool = True):
        """Random codes, half of them near-duplicates of the first half; labels over the whole label
        field (0 and above K out of range) unless ``bad_labels`` is False."""
        rng = np.random.default_rng(seed)
        Q, m = self.spec.q_max, self.spec.m
        X = rng.integers(0, Q + 1, size=(n, m))
        h = n - n // 2
        X[n // 2 :] = np.clip(X[:h] + rng.integers(-Q // 25, Q // 25 + 1, size=(h, m)), 0, Q)
        hi = (1 << max(1, self.K.bit_length())) - 1 if bad_labels else self.K
        return X, rng.integers(0 if bad_labels else 1, hi + 1, size=n)


def expected(net: IntSFAM, X, y, start: int = 0):
    """Learn ``(X, y)`` into ``net`` one sample at a time: per sample (category, label, outcome, unfamiliar,
    count after it), as the learner delivers it."""
    rows = []
    for k in range(len(X)):
        h = []
        net.partial_fit(X[k : k + 1], y[k : k + 1], history=h)
        (_, J, created) = h[0]
        out = REFUSED if J < 0 else COMMITTED if created else ACCEPTED
        rows.append((max(J, 0), int(y[k]), out, 0, net.n_categories))
    return rows


async def clear(tb: LearnerTB, case: Case):
    """Every word 0, the count 0, theta the generation value: an empty learner."""
    await tb.write(
        [(W, j, 0) for j in range(case.C)]
        + [(LABEL, j, 0) for j in range(case.C)]
        + [(THETA, 0, case.theta), (COUNT, 0, 0)]
    )


async def read_memories(tb: LearnerTB, case: Case):
    words = await tb.read([(W, j) for j in range(case.C)])
    labels = await tb.read([(LABEL, j) for j in range(case.C)])
    (count,) = await tb.read([(COUNT, 0)])
    return words, labels, count


def first_difference(got, want) -> str | None:
    for k, (g, w) in enumerate(zip(got, want)):
        if tuple(g) != tuple(w):
            return (
                f"sample {k}: the learner gave {tuple(g)}, IntSFAM {tuple(w)} "
                "(category, label, outcome, unfamiliar, count)"
            )
    if len(got) != len(want):
        return f"{len(got)} results for {len(want)} samples"
    return None


async def learn_and_check(dut, name, X, y, *, idle=0.0, backpressure=0.0, expect_full=False):
    case = Case()
    tb = LearnerTB(dut, case.desc)
    await tb.start()
    await clear(tb, case)
    items = [([int(v) for v in X[k]], int(y[k]), 1) for k in range(len(X))]
    rows, cycles = await tb.commands(items, idle=stalls(idle, 5), backpressure=stalls(backpressure, 6))
    net = case.net()
    want = expected(net, X, y)
    msg = first_difference(rows, want)
    assert msg is None, f"{name} (idle {idle}, back-pressure {backpressure}): {msg}"
    words, labels, count = await read_memories(tb, case)
    assert (words, labels) == case.memories(net), f"{name}: the memories differ from IntSFAM's"
    assert count == net.n_categories
    _, refused = await tb.status()
    assert refused == net.n_refused_, f"{name}: refused counter {refused}, IntSFAM refused {net.n_refused_}"
    if expect_full:
        assert net.n_categories == case.C and net.n_refused_ > 0, "the stream must fill the memory and be refused"
    dut._log.info(
        f"{name}: {len(X)} samples bit-exact (results, counts, memories), {net.n_categories} categories, "
        f"{net.n_refused_} refused, {sum(cycles)} cycles (idle {idle}, back-pressure {backpressure})"
    )


def paper_set():
    z = np.load(os.environ["FAMNN_LEARNER_VECTORS"])
    return z["paper_x"], z["paper_y"]


def full_stream(case: Case):
    """A random stream long enough to fill the capacity, with out-of-range labels."""
    return case.random_stream(3, 6 * case.C)


@cocotb.test()
async def paper_training_set(dut):
    """The paper's training set of this classifier, quantised, learnt from an empty memory."""
    X, y = paper_set()
    await learn_and_check(dut, "paper training set", X, y)


@cocotb.test()
async def random_full_rate(dut):
    """Seeded random codes and labels, some out of range, until the memory is full and refuses."""
    await learn_and_check(dut, "random stream", *full_stream(Case()), expect_full=True)


@cocotb.test()
async def random_idle(dut):
    """The same stream with valid low on 30 % of the cycles before a command."""
    await learn_and_check(dut, "random stream", *full_stream(Case()), idle=0.3, expect_full=True)


@cocotb.test()
async def random_backpressure(dut):
    """The same stream with o.ready low on 40 % of the cycles: the learner must hold its result."""
    await learn_and_check(dut, "random stream", *full_stream(Case()), backpressure=0.4, expect_full=True)


@cocotb.test()
async def random_idle_and_backpressure(dut):
    await learn_and_check(dut, "random stream", *full_stream(Case()), idle=0.3, backpressure=0.4, expect_full=True)


@cocotb.test()
async def host_write_read_back_and_inference(dut):
    """A model written through the host port (weights, norms, labels, theta, count) reads back word for
    word, and inference on it equals IntSFAM.explain."""
    case = Case()
    tb = LearnerTB(dut, case.desc)
    await tb.start()
    net = case.net()
    X, y = case.random_stream(21, 4 * case.C, bad_labels=False)
    net.partial_fit(X, y)
    words, labels = case.memories(net)
    theta = case.theta + 1  # a run-time threshold that differs from the generation value
    writes = [(W, j, w) for j, w in enumerate(words)] + [(LABEL, j, v) for j, v in enumerate(labels)]
    writes += [(THETA, 0, theta), (COUNT, 0, net.n_categories)]
    await tb.write(writes)
    back = await tb.read([(t, a) for t, a, _ in writes])
    assert back == [d for _, _, d in writes], "a word read back differs from the word written"
    net.theta = theta
    Xi = np.random.default_rng(22).integers(0, case.spec.q_max + 1, size=(200, case.spec.m))
    rows, _ = await tb.commands([([int(v) for v in x], 0, 0) for x in Xi], backpressure=bernoulli(0.3, 7))
    e = net.explain(Xi)
    want = [
        (int(c), int(lab), INFERRED, int(u), net.n_categories) for c, lab, u in zip(e.category, e.labels, e.unfamiliar)
    ]
    msg = first_difference(rows, want)
    assert msg is None, f"inference after a host load: {msg}"
    await tb.write([(THETA, 0, case.theta)])
    dut._log.info(f"host port: {len(writes)} words written and read back word for word; {len(Xi)} inferences bit-exact")


@cocotb.test()
async def reset_in_the_middle_of_learning(dut):
    """A reset during a search aborts that sample and keeps every category learnt before it; what follows
    equals IntSFAM on the stream without that sample."""
    case = Case()
    tb = LearnerTB(dut, case.desc)
    await tb.start()
    await clear(tb, case)
    X, y = case.random_stream(13, 3 * case.C, bad_labels=False)
    k = len(X) // 2
    items = [([int(v) for v in X[j]], int(y[j]), 1) for j in range(len(X))]
    first, _ = await tb.commands(items[:k])
    # sample k: accepted at a rising edge E0; the reset is applied at the next edge, in its first pass
    await tb.driver.send([tb.item(*items[k])])  # returns on the falling edge after E0, valid low
    dut.rst.value = 1
    await RisingEdge(dut.clk)
    await FallingEdge(dut.clk)
    dut.rst.value = 0
    await ReadOnly()
    assert int(dut.o__valid.value) == 0, "o.valid is high right after reset"
    _, refused = await tb.status()
    assert refused == 0, "the reset must clear the refusal counter"
    rest, _ = await tb.commands(items[k + 1 :])
    net = case.net()
    keep = np.r_[0:k, k + 1 : len(X)]
    want = expected(net, X[keep], y[keep])
    msg = first_difference(first + rest, want)
    assert msg is None, f"around a reset mid-learning: {msg}"
    words, labels, count = await read_memories(tb, case)
    assert (words, labels, count) == (*case.memories(net), net.n_categories), "memories after the reset"
    dut._log.info(f"reset mid-learning: sample {k} aborted, the other {len(keep)} bit-exact")


@cocotb.test()
async def vigilance_boundary(dut):
    """A category and a second sample whose match is S: with a run-time theta of S the sample resonates
    (S >= theta) and is learnt; with S + 1 it is not, and a new category is committed. A duplicate of the
    first sample is then learnt by its own category."""
    case = Case()
    tb = LearnerTB(dut, case.desc)
    await tb.start()
    Q = case.spec.q_max
    a = np.array([Q // 4, Q // 2, Q // 3, 3 * Q // 4, Q // 5][: case.spec.m])
    b = np.clip(a + np.array([Q // 10, -Q // 9, Q // 8, -Q // 7, Q // 6][: case.spec.m]), 0, Q)
    I = lambda x: np.concatenate([x, Q - x])  # noqa: E731
    S = int(np.minimum(I(a), I(b)).sum())
    X, y = np.stack([a, b, a]), np.array([1, 1, 1])
    outcomes = []
    for theta in (S, S + 1):
        await clear(tb, case)
        await tb.write([(THETA, 0, theta)])
        rows, _ = await tb.commands([([int(v) for v in x], int(lab), 1) for x, lab in zip(X, y)])
        net = case.net()
        net.theta = theta
        msg = first_difference(rows, expected(net, X, y))
        assert msg is None, f"vigilance boundary, theta = S {'+ 1' if theta > S else ''}: {msg}"
        outcomes.append([r[2] for r in rows])
    assert outcomes == [[COMMITTED, ACCEPTED, ACCEPTED], [COMMITTED, COMMITTED, ACCEPTED]], outcomes
    await tb.write([(THETA, 0, case.theta)])
    dut._log.info(f"vigilance boundary at S = {S}: theta = S accepts, theta = S + 1 commits; bit-exact")


@cocotb.test()
async def match_tracking_chains(dut):
    """Overlapping inputs with labels over every class, at run-time thresholds for rho 0, 0.3 and 0.8:
    searches that track through two or more wrong-label categories before one accepts (or none does),
    every result, count and memory word equal to IntSFAM's."""
    case = Case()
    tb = LearnerTB(dut, case.desc)
    await tb.start()
    chains = 0
    for rho in (0.0, 0.3, 0.8):
        theta = case.spec.vigilance_threshold(rho)
        await clear(tb, case)
        await tb.write([(THETA, 0, theta)])
        X, y = case.random_stream(11, 3 * case.C, bad_labels=False)
        net = case.net()
        net.theta = theta
        steps, want = [], []
        for k in range(len(X)):
            label = int(y[k])
            ok = net.n_categories > 0 and 1 <= label <= net.n_classes
            steps.append(tracking_steps(net, net.complement(np.asarray(X[k])[None])[0], label) if ok else 0)
            want += expected(net, X[k : k + 1], y[k : k + 1])
        rows, _ = await tb.commands([([int(v) for v in X[k]], int(y[k]), 1) for k in range(len(X))])
        msg = first_difference(rows, want)
        assert msg is None, f"match tracking at rho {rho}: {msg}"
        words, labels, count = await read_memories(tb, case)
        assert (words, labels, count) == (*case.memories(net), net.n_categories), f"memories at rho {rho}"
        chains += sum(s >= 2 for s in steps)
    assert chains > 0, "the streams must make searches that track through two or more categories"
    await tb.write([(THETA, 0, case.theta)])
    dut._log.info(f"match tracking: {chains} searches tracked through 2 or more categories; bit-exact")


@cocotb.test()
async def tie_goes_to_the_lower_index(dut):
    """Two identical categories with labels 1 and 2, written through the host port: a sample of label 1
    is learnt by category 0 (the lower index of the tie); one of label 2 tracks past category 0, and
    the raised threshold is above its twin's equal match, so a new category is committed."""
    case = Case()
    tb = LearnerTB(dut, case.desc)
    await tb.start()
    Q, m = case.spec.q_max, case.spec.m
    w = np.concatenate([np.full(m, Q // 5), np.full(m, Q - 3 * Q // 5)])
    theta = case.spec.vigilance_threshold(0.2)
    x = np.full(m, 2 * Q // 5)
    outcomes = []
    for label in (1, 2):
        await clear(tb, case)
        await tb.write([(W, j, case.word(w)) for j in (0, 1)] + [(LABEL, 0, 1), (LABEL, 1, 2)])
        await tb.write([(THETA, 0, theta), (COUNT, 0, 2)])
        net = case.net()
        net.theta = theta
        net.weights_, net.labels_ = np.array([w, w]), np.array([1, 2])
        rows, _ = await tb.commands([([int(v) for v in x], label, 1)])
        msg = first_difference(rows, expected(net, x[None], np.array([label])))
        assert msg is None, f"a tie, label {label}: {msg}"
        outcomes.append((rows[0][0], rows[0][2]))
    assert outcomes == [(0, ACCEPTED), (2, COMMITTED)], outcomes
    await tb.write([(THETA, 0, case.theta)])
    dut._log.info("a tie goes to the lower index, and match tracking skips its twin; bit-exact")


@cocotb.test()
async def host_write_waits_for_the_command_in_flight(dut):
    """A label write offered in the cycle after a command is taken waits for that command's result: the
    search answers with the old label, ``wr.ready`` stays low until the result has left, and the next
    command sees the new label."""
    case = Case()
    tb = LearnerTB(dut, case.desc)
    await tb.start()
    await clear(tb, case)
    X, y = case.random_stream(9, 2 * case.C, bad_labels=False)
    net = case.net()
    rows, _ = await tb.commands([([int(v) for v in X[k]], int(y[k]), 1) for k in range(len(X))])
    assert first_difference(rows, expected(net, X, y)) is None, "the model learnt before the write"
    probe = X[0]
    J = int(net.explain(probe[None]).category[0])
    old, new = int(net.labels_[J]), 1 + int(net.labels_[J]) % case.K
    await tb.driver.send([tb.item(probe, 0, 0)])  # returns on the falling edge after it was taken
    dut.wr__payload.value = tb.wdriver.codec.pack({"target": LABEL, "addr": J, "data": new})
    dut.wr__valid.value = 1
    dut.o__ready.value = 1
    first, taken_before_result, waited = None, None, 0
    budget = (case.C + 1) * (case.C + 4) + 100  # a search's worst case, with margin: a hang fails here
    while True:
        await ReadOnly()
        if int(dut.wr__ready.value):  # taken on the next edge
            taken_before_result = first is None
            break
        if int(dut.o__valid.value):
            first = tb.monitor.codec.unpack(int(dut.o__payload.value))["label"]
        waited += 1
        assert waited < budget, f"the host write was not taken within {budget} cycles"
        await FallingEdge(dut.clk)
    await FallingEdge(dut.clk)
    dut.wr__valid.value = 0
    dut.o__ready.value = 0
    (second,), _ = await tb.commands([([int(v) for v in probe], 0, 0)])
    seen = {"first": first, "taken_before_result": taken_before_result, "second": second[1]}
    assert seen == {"first": old, "taken_before_result": False, "second": new}, seen
    dut._log.info(f"a host write waited {waited} cycles for the command in flight; results bit-exact")
