"""The one SFAM search loop (famnn.model.sfam) under both arithmetics, float and integer."""

import numpy as np
import pytest
from hypothesis import event, given, settings

from famnn.model.core.fixedpoint import FixedSpec
from famnn.model.fixed import IntArithmetic, IntSFAM
from famnn.model.sfam import SFAM, FloatArithmetic, learn_epochs, learn_sample, resonance_search
from tests.strategies import labelled_codes

# -- the search on its own: corner cases by name --------------------------------------------------


def test_an_empty_memory_exhausts_the_search():
    assert resonance_search([], np.zeros(0), np.zeros(0, dtype=np.int64), 1, threshold=0, step=1) == -1


def test_a_candidate_that_fails_vigilance_is_skipped_not_the_end():
    # Candidates in choice order 0, 1: 0 fails vigilance (3 < 5), 1 passes with the right label.
    assert resonance_search([0, 1], np.array([3, 7]), np.array([1, 1]), 1, threshold=5, step=1) == 1


def test_match_tracking_raises_the_threshold_above_the_wrong_match():
    labels = np.array([2, 1])
    # 0 resonates (7 >= 5) with a wrong label: the threshold becomes 7 + 1, and 1 (match 7) fails it.
    assert resonance_search([0, 1], np.array([7, 7]), labels, 1, threshold=5, step=1) == -1
    # With step 0 (epsilon = 0) a tie in match is still accepted.
    assert resonance_search([0, 1], np.array([7, 7]), labels, 1, threshold=5, step=0) == 1
    # A higher match passes the raised threshold.
    assert resonance_search([0, 1], np.array([7, 8]), labels, 1, threshold=5, step=1) == 1


def test_the_search_follows_the_order_it_is_given():
    match, labels = np.array([9, 9, 9]), np.array([1, 1, 1])
    assert resonance_search([2, 0, 1], match, labels, 1, threshold=0, step=1) == 2


def test_a_full_memory_refuses_a_sample_and_writes_nothing():
    arith = IntArithmetic(theta=30, step=1)  # vigilance 30 of 30: only an identical input resonates
    W = np.array([[3, 12, 12, 3]], dtype=np.int64)
    L = np.array([1])
    assert learn_sample(W, L, 1, np.array([4, 11, 11, 4]), 1, arith) == (-1, False, False)
    np.testing.assert_array_equal(W, [[3, 12, 12, 3]])
    np.testing.assert_array_equal(L, [1])
    # With room, the same sample commits a category at row n.
    W2, L2 = np.zeros((2, 4), dtype=np.int64), np.zeros(2, dtype=np.int64)
    W2[0], L2[0] = W[0], 1
    assert learn_sample(W2, L2, 1, np.array([4, 11, 11, 4]), 1, arith) == (1, True, True)
    np.testing.assert_array_equal(W2[1], [4, 11, 11, 4])
    # A resonating sample with the right label updates w <- min(I, w); the same one again moves nothing.
    assert learn_sample(W2, L2, 2, np.array([4, 11, 11, 4]), 1, arith) == (1, False, False)


def test_learning_grows_the_memory_and_leaves_its_arguments_alone():
    codes = np.array([[a, b] for a in range(6) for b in range(6)])  # 36 distinct inputs, more than the first buffer
    I_all = np.concatenate([codes, 15 - codes], axis=1)
    W0, L0 = np.array([[0, 0, 15, 15]], dtype=np.int64), np.array([7])
    hist = []
    W, L, run, refused = learn_epochs(
        W0, L0, I_all, np.arange(36), IntArithmetic(theta=60, step=1), epochs=1, until_stable=False, history=hist
    )
    assert run == 1 and refused == 0 and len(W) == 37 and hist[-1] == (35, 36, True)
    np.testing.assert_array_equal(W[1:], I_all)
    np.testing.assert_array_equal(L, [7, *range(36)])
    np.testing.assert_array_equal(W0, [[0, 0, 15, 15]])


def test_the_float_arithmetic_orders_by_choice_with_ties_to_the_lowest_index():
    arith = FloatArithmetic(m=2, rho=0.0, alpha=1e-7, beta=1.0, epsilon=1e-4)
    S = np.array([1.0, 1.5, 1.5, 1.0])
    norms = np.array([2.0, 2.0, 2.0, 1.0])
    assert arith.order(S, norms).tolist() == [3, 1, 2, 0]
    np.testing.assert_array_equal(arith.match(S), S / 2.0)


def test_the_integer_arithmetic_orders_exactly():
    arith = IntArithmetic(theta=0, step=1)
    # Choices 1/2, 2/4 (equal ratio, larger S first), 0/0 (ratio 0), 3/4, 1/2 again (index order).
    S = np.array([1, 2, 0, 3, 1])
    norms = np.array([2, 4, 0, 4, 2])
    assert list(arith.order(S, norms)) == [3, 1, 0, 4, 2]


# -- float and integer agree where their arithmetic does ------------------------------------------


def arithmetic_agrees(fnet, inet, x_f, x_q, rho):
    """True when, on the categories learnt so far, both arithmetics give the same candidate order, the
    same baseline vigilance verdicts and the same match-tracking verdicts: the search must then agree."""
    if inet.n_categories == 0:
        return True
    fa, ia = fnet.arithmetic(len(x_f)), inet.arithmetic()
    I_f, I_q = np.concatenate([x_f, 1.0 - x_f]), np.concatenate([x_q, inet.spec.q_max - x_q])
    S_f = np.minimum(fnet.weights_, I_f).sum(axis=1)
    S_q = np.minimum(inet.weights_, I_q).sum(axis=1)
    m_f, m_q = fa.match(S_f), ia.match(S_q)
    return (
        list(fa.order(S_f, fnet.weights_.sum(axis=1))) == list(ia.order(S_q, inet.weights_.sum(axis=1)))
        and np.array_equal(m_f >= rho, m_q >= inet.theta)
        and np.array_equal(m_f[:, None] >= m_f[None, :] + fa.step, m_q[:, None] >= m_q[None, :] + ia.step)
    )


@settings(max_examples=300, deadline=None)
@given(labelled_codes(q_max=15))
def test_float_and_integer_sfam_learn_alike_where_their_arithmetic_agrees(data):
    X, y, rho = data
    Q = 15
    fnet = SFAM(rho=rho, epsilon=1e-4)
    inet = IntSFAM(spec=FixedSpec(n=4, m=X.shape[1]), rho=rho, epsilon=1e-4)
    agreed = 0
    for k in range(len(X)):
        if not arithmetic_agrees(fnet, inet, X[k] / Q, X[k], rho):
            break
        hf, hq = [], []
        fnet.partial_fit(X[k : k + 1] / Q, y[k : k + 1], history=hf)
        inet.partial_fit(X[k : k + 1], y[k : k + 1], history=hq)
        assert hf == hq
        np.testing.assert_array_equal(fnet.labels_, inet.labels_)
        np.testing.assert_array_equal(np.rint(fnet.weights_ * Q), inet.weights_)
        agreed += 1
    event("the arithmetic agreed on every sample" if agreed == len(X) else "it disagreed on a sample")


def test_float_and_integer_sfam_learn_alike_on_seeded_random_codes():
    """Where the arithmetic agrees on every sample, the whole fit agrees; it does on most seeded sets."""
    rng = np.random.default_rng(0)
    whole = 0
    for _ in range(40):
        M, n, rho = int(rng.integers(1, 5)), int(rng.integers(5, 25)), float(rng.choice([0.0, 0.25, 0.5, 0.75]))
        X = np.unique(rng.integers(0, 16, (n, M)), axis=0)
        X = X[rng.permutation(len(X))]
        y = rng.integers(0, 3, len(X))
        fnet, inet = SFAM(rho=rho), IntSFAM(spec=FixedSpec(n=4, m=M), rho=rho)
        ok = True
        for k in range(len(X)):
            ok &= arithmetic_agrees(fnet, inet, X[k] / 15, X[k], rho)
            fnet.partial_fit(X[k : k + 1] / 15, y[k : k + 1])
            inet.partial_fit(X[k : k + 1], y[k : k + 1])
        if ok:
            whole += 1
            assert fnet.n_categories == inet.n_categories
            np.testing.assert_array_equal(fnet.labels_, inet.labels_)
            np.testing.assert_array_equal(np.rint(fnet.weights_ * 15), inet.weights_)
            np.testing.assert_array_equal(fnet.predict(X / 15), inet.predict(X))
    # 22 of the 40 sets agree throughout; in the others float rounding breaks a tie of the exact choice.
    assert whole >= 20, whole


@pytest.mark.parametrize("key", ["famnn1", "famnn2"])
def test_the_paper_training_sets_give_the_same_categories_in_float_and_integers(trained, key):
    """The default model: its integer "trained" SFAM is the float SFAM's, quantised (docs/fixed-point.md)."""
    model, _ = trained
    f, t = getattr(model, key), getattr(model.fixed["trained"], key)
    assert f.n_categories == t.n_categories
    np.testing.assert_array_equal(f.labels_, t.labels_)
    assert f.n_epochs_ == t.n_epochs_ == 1
