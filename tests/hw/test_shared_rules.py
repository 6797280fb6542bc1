# amaranth: UnusedElaboratable=no
"""One comparison rule and one vigilance rule: the classifier (FAMNNClassifier) and the learner
(SFAMLearner) are built from the same components of famnn.hw.sfam (issue 13, item 5), so a
change to one of them changes both, as the mutations below show."""

import collections

import numpy as np
import pytest
from amaranth import Module
from amaranth.hdl import Fragment

from famnn.hw import sfam
from famnn.hw.learner import Outcome, SFAMLearner
from famnn.hw.proofs import _ChoiceTieWins as TieWins  # a full tie counts as a win, in every output
from famnn.hw.sfam import FAMNNClassifier
from famnn.model.core.fixedpoint import FixedSpec
from famnn.model.fixed import IntSFAM
from tests.hw.conftest import run_classifier
from tests.hw.test_learner import expected_rows, simulate

SPEC = FixedSpec(n=6)


def components(dut) -> collections.Counter:
    """The classes of every elaboratable under ``dut``, counted, from its elaborated hierarchy."""
    found = collections.Counter()

    def walk(frag):
        for sub, _name, _loc in frag.subfragments:
            found.update(type(o).__name__ for o in sub.origins[:1])
            walk(sub)

    walk(Fragment.get(dut, None))
    return found


@pytest.mark.parametrize("step", [0, 1])
@pytest.mark.parametrize("parallel", [1, 4])
def test_the_learner_is_built_from_the_classifiers_components(parallel, step):
    dut = SFAMLearner(spec=SPEC, capacity=8, n_classes=3, theta=300, step=step, parallel=parallel)
    got = components(dut)
    P = parallel
    # per lane a MinSum and a VigilanceTest (S >= thr), one more VigilanceTest for the unfamiliar
    # flag; the argmax: P - 1 choices in the lanes' tree and one that folds the block into the
    # best so far, and with step 0 one per lane for "after the last candidate tried"
    choices = P + (P if step == 0 else 0)
    assert got["ComplementCoder"] == 1
    assert got["MinSum"] == P
    assert got["VigilanceTest"] == P + 1
    assert got["ChoiceCompare"] == choices and got["CrossProducts"] == choices


def vigilance_boundary():
    """A category and an input whose match is exactly theta: familiar, and a sample that is learnt
    by that category (a strict test would call it unfamiliar, and commit a new one)."""
    net = IntSFAM(spec=SPEC, rho=0.5, capacity=4, n_classes=1)
    base = np.zeros(SPEC.m, dtype=np.int64)
    at, rest = base.copy(), SPEC.norm_I - net.theta  # S = M Q - sum(x) against w = [0.., Q..]
    for k in range(SPEC.m):
        at[k], rest = min(rest, SPEC.q_max), rest - min(rest, SPEC.q_max)
    assert rest == 0
    return net, np.array([base, at]), np.array([1, 1])


def classifier_ok(parallel) -> bool:
    net, X, y = vigilance_boundary()
    net.fit(X[:1], y[:1])
    e = net.explain(X)
    assert not e.unfamiliar[1]  # the match is theta: familiar
    dut = FAMNNClassifier(spec=SPEC, net=net, n_classes=1, parallel=parallel, capacity=2)
    got = run_classifier(dut, X)
    return bool((got == np.stack([e.labels, e.category, e.unfamiliar.astype(int)], axis=1)).all())


def learner_ok(parallel) -> bool:
    net, X, y = vigilance_boundary()
    history = []
    net.fit(X, y, history=history)
    assert [h[2] for h in history] == [True, False]  # the second sample is learnt, not committed
    dut = SFAMLearner(spec=SPEC, capacity=4, n_classes=1, theta=net.theta, step=net.step, parallel=parallel)
    return simulate(dut, X, y)["rows"] == expected_rows(history, y)


def twins():
    """Two identical categories of different classes: every input ties them."""
    w = np.concatenate([np.full(SPEC.m, 10), np.full(SPEC.m, SPEC.q_max - 40)])
    net = IntSFAM(spec=SPEC, rho=0.2, capacity=4, n_classes=2)
    net.weights_, net.labels_ = np.array([w, w]), np.array([1, 2])
    return net


def classifier_ties_ok(parallel) -> bool:
    net = twins()
    X = np.array([[20] * SPEC.m, [0] * SPEC.m, [SPEC.q_max] * SPEC.m])
    e = net.explain(X)
    assert (e.category == 0).all()
    got = run_classifier(FAMNNClassifier(spec=SPEC, net=net, n_classes=2, parallel=parallel), X)
    return bool((got == np.stack([e.labels, e.category, e.unfamiliar.astype(int)], axis=1)).all())


def learner_ties_ok(parallel) -> bool:
    net = twins()
    dut = SFAMLearner(
        spec=SPEC, capacity=4, n_classes=2, theta=net.theta, step=net.step, parallel=parallel,
        weights=net.weights_, labels=net.labels_,
    )  # fmt: skip
    X, y = np.array([[20] * SPEC.m]), np.array([1])
    history = []
    net.partial_fit(X, y, history=history)
    assert history[0][1:] == (0, False)  # the lower twin learns it
    rows = simulate(dut, X, y)["rows"]
    return rows == expected_rows(history, y) and rows[0][2] == Outcome.ACCEPTED


class StrictVigilance(sfam.VigilanceTest):
    """A mutant: ``S > theta`` for ``S >= theta``."""

    def elaborate(self, platform):
        m = Module()
        m.d.comb += self.resonant.eq(self.s > (self.threshold if self.theta is None else self.theta))
        return m


@pytest.mark.parametrize("parallel", [1, 2])
def test_one_vigilance_rule_serves_both(monkeypatch, parallel):
    assert classifier_ok(parallel) and learner_ok(parallel)
    # Both build their tests from famnn.hw.sfam's VigilanceTest: its mutant breaks both.
    monkeypatch.setattr(sfam.VigilanceTest, "elaborate", StrictVigilance.elaborate)
    assert not classifier_ok(parallel)
    assert not learner_ok(parallel)


@pytest.mark.parametrize("parallel", [1, 2])
def test_one_comparison_rule_serves_both(monkeypatch, parallel):
    assert classifier_ties_ok(parallel) and learner_ties_ok(parallel)
    monkeypatch.setattr(sfam.ChoiceCompare, "elaborate", TieWins.elaborate)
    assert not classifier_ties_ok(parallel)
    assert not learner_ties_ok(parallel)
