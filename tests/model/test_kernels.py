"""The compiled SFAM kernels (famnn.model.kernels) against the readable numpy code, to the bit.

Every comparison is exact (``np.array_equal`` on float64, so bit for bit, and on the history):
corner cases by name first, then seeded random data (hypothesis), then the trained paper model.
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from famnn.model import kernels
from famnn.model.core.fixedpoint import FixedSpec
from famnn.model.fixed import IntSFAM
from famnn.model.sfam import SFAM
from tests.strategies import labelled_codes, labelled_sets

FIELDS_FLOAT = ("labels", "category", "choice", "match", "unfamiliar")
FIELDS_INT = ("labels", "category", "S", "W", "unfamiliar")


def fit_both(make, X, y, **kw):
    """The same model fitted by the numpy reference and by the kernels, with both histories."""
    hr, hc = [], []
    ref = make().fit(X, y, history=hr, reference=True, **kw)
    com = make().fit(X, y, history=hc, **kw)
    return ref, com, hr, hc


def assert_same_fit(ref, com, hr, hc):
    assert ref.weights_.dtype == com.weights_.dtype
    assert np.array_equal(ref.weights_, com.weights_)
    assert np.array_equal(ref.labels_, com.labels_)
    assert ref.n_epochs_ == com.n_epochs_
    assert hr == hc


def assert_same_explain(net, X, fields):
    a, b = net.explain(X, reference=True), net.explain(X)
    for f in fields:
        ra, rb = getattr(a, f), getattr(b, f)
        assert ra.dtype == rb.dtype, f
        assert np.array_equal(ra, rb), f


def float_sfam(rho, **kw):
    return lambda: SFAM(rho=rho, **kw)


def int_sfam(spec, rho, **kw):
    return lambda: IntSFAM(spec=spec, rho=rho, **kw)


# -- corner cases by name ----------------------------------------------------------------------------


def test_the_pairwise_sum_is_numpys_at_every_width_up_to_the_limit():
    rng = np.random.default_rng(3)
    for D in range(1, kernels.MAX_WIDTH + 1):
        a, b = rng.random(D) * 1e3, rng.random(D)
        assert kernels._pairwise(a, b, 0, D) == np.minimum(a, b).sum(), D
        assert kernels._pairwise_row(a, b) == np.minimum(a, b).sum(), D


def test_a_sequential_sum_would_differ_so_the_order_matters():
    # The premise of _pairwise: on these ten terms numpy's pairwise sum is not the sequential one.
    x = np.array([1e16, 1.0, -1e16, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0])
    seq = 0.0
    for v in x:
        seq += v
    assert x.sum() != seq
    assert kernels._pairwise_row(x, x) == x.sum()


def test_equal_zeros_of_opposite_sign_take_numpys_second_operand():
    assert np.signbit(kernels._nmin(0.0, -0.0)) == np.signbit(np.minimum(0.0, -0.0))
    assert np.signbit(kernels._nmin(-0.0, 0.0)) == np.signbit(np.minimum(-0.0, 0.0))


def test_ties_of_the_choice_go_to_the_lowest_index_in_both():
    # A coarse grid gives many exactly equal choice values, float and integer.
    X = np.array([[0.5, 0.5], [0.5, 0.5], [0.0, 1.0], [1.0, 0.0], [0.5, 0.0], [0.0, 0.5]])
    y = np.array([1, 2, 1, 2, 1, 2])
    ref, com, hr, hc = fit_both(float_sfam(0.0), X, y, epochs=3)
    assert_same_fit(ref, com, hr, hc)
    assert_same_explain(com, np.array([[0.5, 0.5], [0.25, 0.25], [1.0, 1.0]]), FIELDS_FLOAT)


def test_a_search_longer_than_the_lazy_visits_sorts_the_rest_the_same_way():
    # rho = 1 makes every sample a category of its own with labels alternating, so searches run past
    # LAZY_VISITS candidates through match tracking and into the sorted remainder.
    rng = np.random.default_rng(5)
    X = np.round(rng.random((60, 3)) * 8) / 8
    X = np.unique(X, axis=0)
    y = np.arange(len(X)) % 3
    for rho in (0.0, 0.5, 0.9):
        ref, com, hr, hc = fit_both(float_sfam(rho), X, y, epochs=2)
        assert ref.n_categories > kernels.LAZY_VISITS
        assert_same_fit(ref, com, hr, hc)


def test_more_categories_than_the_first_buffer_grows_it():
    rng = np.random.default_rng(6)
    X = rng.random((300, 2))
    y = np.arange(300)  # every sample a class of its own: 300 categories, past the 16 of the first buffer
    ref, com, hr, hc = fit_both(float_sfam(0.9), X, y)
    assert com.n_categories == 300
    assert_same_fit(ref, com, hr, hc)


def test_slow_learning_over_several_epochs_until_stable():
    rng = np.random.default_rng(7)
    X = rng.random((80, 4))
    y = (X[:, 0] > X[:, 1]).astype(np.int64)
    ref, com, hr, hc = fit_both(float_sfam(0.6, beta=0.5, alpha=0.01), X, y, epochs=6, until_stable=True)
    assert_same_fit(ref, com, hr, hc)
    assert_same_explain(com, rng.random((200, 4)), FIELDS_FLOAT)


def test_a_wide_row_past_the_kernels_width_goes_to_numpy_and_still_agrees():
    rng = np.random.default_rng(8)
    M = kernels.MAX_WIDTH // 2 + 1  # 2M > MAX_WIDTH
    X = rng.random((20, M))
    y = np.arange(20) % 2
    ref, com, hr, hc = fit_both(float_sfam(0.3), X, y)
    assert_same_fit(ref, com, hr, hc)
    assert_same_explain(com, X, FIELDS_FLOAT)


def test_partial_fit_continues_from_the_same_categories():
    rng = np.random.default_rng(9)
    X, y = rng.random((50, 3)), rng.integers(0, 3, 50)
    ref = SFAM(rho=0.5).fit(X[:25], y[:25], reference=True).partial_fit(X[25:], y[25:], reference=True)
    com = SFAM(rho=0.5).fit(X[:25], y[:25]).partial_fit(X[25:], y[25:])
    assert_same_fit(ref, com, [], [])


def test_an_integer_memory_full_refuses_the_same_samples():
    spec = FixedSpec()
    rng = np.random.default_rng(10)
    X = rng.integers(0, spec.q_max + 1, (60, spec.m))
    y = rng.integers(1, 5, 60)  # label 4 is outside n_classes = 3
    hr, hc = [], []
    ref = IntSFAM(spec=spec, rho=0.9, capacity=12, n_classes=3).fit(X, y, history=hr, reference=True)
    com = IntSFAM(spec=spec, rho=0.9, capacity=12, n_classes=3).fit(X, y, history=hc)
    assert ref.n_refused_ == com.n_refused_ > 0
    assert_same_fit(ref, com, hr, hc)


def test_a_zero_width_category_and_a_stored_norm_that_differs_from_the_sum():
    spec = FixedSpec()
    Q = spec.q_max
    net = IntSFAM(spec=spec, rho=0.25)
    net.weights_ = np.array([[0] * (2 * spec.m), [Q // 2] * (2 * spec.m), [1] * (2 * spec.m)], dtype=np.int64)
    net.labels_ = np.array([1, 2, 3], dtype=np.int64)
    X = np.random.default_rng(11).integers(0, Q + 1, (300, spec.m))
    assert_same_explain(net, X, FIELDS_INT)
    net.norms_ = np.array([7, 0, 3 * spec.m], dtype=np.int64)  # an upset in the norm memory
    assert_same_explain(net, X, FIELDS_INT)


def test_a_nan_weight_goes_to_numpy_and_agrees():
    net = SFAM(rho=0.0).fit(np.array([[0.2, 0.4], [0.8, 0.1]]), np.array([1, 2]))
    net.weights_[1, 0] = np.nan
    assert not net.arithmetic(2).kernel_ready(4, net.weights_)
    a, b = net.explain(np.array([[0.5, 0.5]]), reference=True), net.explain(np.array([[0.5, 0.5]]))
    assert np.array_equal(a.labels, b.labels)
    assert np.array_equal(a.choice, b.choice, equal_nan=True)


def test_integer_products_beyond_64_bits_go_to_numpy():
    assert kernels.int_ready(10, np.array([2**20]))
    assert not kernels.int_ready(10, np.array([2**30]))


def test_the_checked_integer_kernel_is_int_ready_at_its_edge_and_says_why_it_stops():
    # int_ready at the width 2M = 4: 4 * top < 2^31, so top = 2^29 - 1 is ready and 2^29 is not
    rule, L = kernels.IntRule(2, 1), np.array([1], dtype=np.int64)
    X = np.array([[1, 2]], dtype=np.int64)
    for top_w, ready in ((2**29 - 1, True), (2**29, False), (-(2**29), False), (2**62, False), (-(2**63), False)):
        W = np.array([[1, 1, 1, top_w]], dtype=np.int64)
        N = np.array([3], dtype=np.int64)  # a stored norm, so that the weight alone decides
        assert kernels.int_ready(4, W, N, np.array([3])) == ready
        assert kernels.int_explain_checked(X, W, N, L, rule, 3, True)[0] == (0 if ready else 2)
    W = np.array([[1, 1, 1, 1]], dtype=np.int64)
    assert kernels.int_explain_checked(X, W, np.array([2**29], dtype=np.int64), L, rule, 3, True)[0] == 2
    assert kernels.int_explain_checked(X, W, W.sum(axis=1)[:0], L, rule, 2**29, True)[0] == 2
    for bad in (-1, 4):  # a code outside [0, top]: status 1 and no rows, whatever the weights
        status, labels, *_ = kernels.int_explain_checked(np.array([[1, bad]]), W, N[:0], L, rule, 3, False)
        assert (status, len(labels)) == (1, 0)
    assert kernels.int_explain_checked(X, W[:, :3], N[:0], L, rule, 3, True)[0] == 2  # not 2M wide


def test_integer_weights_beyond_64_bits_go_to_numpy_through_predict_and_agree():
    spec = FixedSpec()
    net = IntSFAM(spec=spec, rho=0.25)
    net.weights_ = np.array([[0] * (2 * spec.m), [2**40] * (2 * spec.m)], dtype=np.int64)
    net.labels_ = np.array([1, 2], dtype=np.int64)
    X = np.random.default_rng(12).integers(0, spec.q_max + 1, (20, spec.m))
    assert_same_explain(net, X, FIELDS_INT)
    assert np.array_equal(net.predict(X), net.predict(X, reference=True))


def test_the_checked_float_kernel_refuses_bad_inputs_and_nan_weights():
    rule = SFAM(rho=0.5).arithmetic(2).rule()
    W, L = np.array([[0.2, 0.3, 0.4, 0.5]]), np.array([1], dtype=np.int64)
    assert kernels.float_explain_checked(np.array([[0.0, 1.0]]), W, L, rule, True)[0] == 0
    for bad in (np.nan, np.inf, -np.inf, -1e-300, 1.0000000000000002):
        status, labels, *_ = kernels.float_explain_checked(np.array([[0.5, bad]]), W, L, rule, True)
        assert (status, len(labels)) == (1, 0)
    Wn = W.copy()
    Wn[0, 2] = np.nan
    assert kernels.float_explain_checked(np.array([[0.5, 0.5]]), Wn, L, rule, True)[0] == 2
    assert kernels.float_explain_checked(np.array([[0.5, 0.5]]), np.full((1, 130), 0.5), L, rule, True)[0] == 2


def test_predict_is_explains_labels_and_takes_any_integer_dtype_and_layout():
    rng = np.random.default_rng(13)
    spec = FixedSpec()
    X = rng.integers(0, spec.q_max + 1, (200, spec.m))
    y = rng.integers(1, 4, 200)
    inet = IntSFAM(spec=spec, rho=0.8).fit(X, y)
    for Xv in (X, X.astype(np.uint16), np.asfortranarray(X), X[::2], X[0]):
        assert np.array_equal(inet.predict(Xv), inet.explain(Xv, reference=True).labels)
    Xf = X / spec.q_max
    net = SFAM(rho=0.8).fit(Xf, y)
    for Xv in (Xf, np.asfortranarray(Xf), Xf[::2], Xf[0], Xf.astype(np.float32)):
        assert np.array_equal(net.predict(Xv), net.explain(Xv, reference=True).labels)


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: SFAM(rho=0.5).fit([[0.5]], [1], reference=1), "SFAM reference must be True or False, not 1"),
        (
            lambda: SFAM(rho=0.5).fit([[0.5]], [1]).explain([[0.5]], reference="no"),
            "SFAM reference must be True or False, not 'no'",
        ),
        (
            lambda: SFAM(rho=0.5).fit([[0.5]], [1]).predict([[0.5]], reference=None),
            "SFAM reference must be True or False, not None",
        ),
        (
            lambda: IntSFAM(spec=FixedSpec(), rho=0.5).fit([[1] * 5], [1], reference=0),
            "IntSFAM reference must be True or False, not 0",
        ),
        (
            lambda: IntSFAM(spec=FixedSpec(), rho=0.5).fit([[1] * 5], [1]).explain([[1] * 5], reference=1.0),
            "IntSFAM reference must be True or False, not 1.0",
        ),
    ],
)
def test_reference_must_be_a_flag(call, message):
    with pytest.raises(TypeError) as e:
        call()
    assert str(e.value) == message


# -- seeded random data --------------------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(data=labelled_sets(), epochs=st.integers(1, 3), beta=st.sampled_from([1.0, 0.5]))
def test_float_sfam_is_bit_identical_with_and_without_kernels(data, epochs, beta):
    X, y, rho = data
    ref, com, hr, hc = fit_both(float_sfam(rho, beta=beta), X, y, epochs=epochs)
    assert_same_fit(ref, com, hr, hc)
    assert_same_explain(com, np.concatenate([X, np.random.default_rng(0).random((20, X.shape[1]))]), FIELDS_FLOAT)


@settings(max_examples=60, deadline=None)
@given(data=labelled_codes(), epochs=st.integers(1, 3))
def test_integer_sfam_is_identical_with_and_without_kernels(data, epochs):
    X, y, rho = data
    spec = FixedSpec(m=X.shape[1], n=4)
    ref, com, hr, hc = fit_both(int_sfam(spec, rho), X, y, epochs=epochs)
    assert_same_fit(ref, com, hr, hc)
    Xp = np.concatenate([X, np.random.default_rng(0).integers(0, spec.q_max + 1, (20, X.shape[1]))])
    assert_same_explain(com, Xp, FIELDS_INT)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_larger_seeded_sets_past_one_block(seed):
    rng = np.random.default_rng(seed)
    X = rng.random((1500, 5))
    y = 1 + (X[:, 0] + X[:, 2] > X[:, 1] + 0.5).astype(np.int64) + (X[:, 4] > 0.7)
    ref, com, hr, hc = fit_both(float_sfam(0.4), X, y)
    assert_same_fit(ref, com, hr, hc)
    Xp = rng.random((2 * kernels.BLOCK + 37, 5))  # two blocks and a partial one
    assert_same_explain(com, Xp, FIELDS_FLOAT)
    spec = FixedSpec()
    Xq = np.floor(X * spec.q_max + 0.5).astype(np.int64)
    ref, com, hr, hc = fit_both(int_sfam(spec, 0.4), Xq, y)
    assert_same_fit(ref, com, hr, hc)
    assert_same_explain(com, np.floor(Xp * spec.q_max + 0.5).astype(np.int64), FIELDS_INT)


# -- the trained paper model ---------------------------------------------------------------------------


@pytest.mark.parametrize("net", ["famnn1", "famnn2"])
def test_the_paper_model_trains_and_answers_the_same_with_and_without_kernels(trained, net, nav_readings):
    model, data = trained
    X, y = data[net]
    f = getattr(model, net)
    ref, com, hr, hc = fit_both(float_sfam(f.rho, alpha=f.alpha, beta=f.beta, epsilon=f.epsilon), X, y)
    assert_same_fit(ref, com, hr, hc)
    assert np.array_equal(com.weights_, f.weights_)
    readings = nav_readings[0] if net == "famnn1" else nav_readings[1]
    assert_same_explain(f, np.concatenate([X, readings]), FIELDS_FLOAT)
    for source in ("quantised", "trained"):
        fixed = model.fixed[source]
        inet = getattr(fixed, net)
        Xq = np.floor(np.concatenate([X, readings]) * fixed.spec.q_max + 0.5).astype(np.int64)
        assert_same_explain(inet, Xq, FIELDS_INT)
    spec = model.fixed["trained"].spec
    Xq = np.floor(X * spec.q_max + 0.5).astype(np.int64)
    inet = getattr(model.fixed["trained"], net)
    ref, com, hr, hc = fit_both(int_sfam(spec, inet.rho, epsilon=inet.epsilon), Xq, y)
    assert_same_fit(ref, com, hr, hc)
