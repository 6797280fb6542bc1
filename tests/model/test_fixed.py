from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from famnn.model.bundle import TrainedModel
from famnn.model.core.fixedpoint import FixedSpec, Quantiser
from famnn.model.core.situations import temperature
from famnn.model.fixed import FixedController, FixedModel, IntSFAM, choice_beats
from famnn.model.noise import LFSRNoise
from tests.strategies import labelled_codes

TINY = Fraction(1, 10**30)  # alpha for the exact reference: far below any code's resolution


def exact_choice(S, W):
    return Fraction(int(S), 1) / (TINY + int(W))


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 2046), st.integers(0, 2046)), min_size=2, max_size=2))
def test_choice_comparison_equals_exact_rationals(pair):
    (Sa, Wa), (Sb, Wb) = pair
    Sa, Sb = min(Sa, Wa), min(Sb, Wb)  # S = |I ^ w| <= |w|
    assert bool(choice_beats(Sa, Wa, Sb, Wb)) == (exact_choice(Sa, Wa) > exact_choice(Sb, Wb))


@pytest.mark.parametrize(
    ("a", "b", "beats"),
    [
        ((3, 6), (2, 4), True),  # equal ratio 1/2: the larger S wins (alpha > 0)
        ((2, 4), (3, 6), False),
        ((5, 5), (5, 5), False),  # a true tie: not "beats", so the lower index stays
        ((0, 0), (0, 7), False),  # both choices 0
        ((0, 7), (1, 9), False),
        ((1023, 1023), (1022, 1022), True),
    ],
)
def test_choice_comparison_corner_cases(a, b, beats):
    assert bool(choice_beats(a[0], a[1], b[0], b[1])) == beats
    assert (exact_choice(*a) > exact_choice(*b)) == beats


def reference_int_sfam(X, y, *, q_max, rho, epsilon):
    """A naive SFAM in exact rationals, written independently of famnn.model.fixed."""
    M = X.shape[1]
    norm = M * q_max
    W, L = [], []
    for x, label in zip(X.tolist(), y.tolist()):
        I = x + [q_max - v for v in x]
        Ts = []
        for j, w in enumerate(W):
            s = sum(min(a, b) for a, b in zip(I, w))
            Ts.append((Fraction(s) / (TINY + sum(w)), -j, s, j))
        r = Fraction(repr(rho))
        done = False
        for _, _, s, j in sorted(Ts, reverse=True):
            if Fraction(s, norm) < r:
                continue
            if L[j] == label:
                W[j] = [min(a, b) for a, b in zip(I, W[j])]
                done = True
                break
            r = Fraction(s, norm) + Fraction(repr(epsilon))
        if not done:
            W.append(I)
            L.append(label)
    return np.array(W), np.array(L)


@settings(max_examples=200, deadline=None)
@given(labelled_codes(q_max=15))
def test_integer_sfam_equals_an_exact_rational_reference(data):
    X, y, rho = data
    spec = FixedSpec(n=4, m=X.shape[1])
    net = IntSFAM(spec=spec, rho=rho, epsilon=1e-4).fit(X, y)
    W, L = reference_int_sfam(X, y, q_max=15, rho=rho, epsilon=1e-4)
    np.testing.assert_array_equal(net.weights_, W)
    np.testing.assert_array_equal(net.labels_, L)


@settings(max_examples=200, deadline=None)
@given(labelled_codes(q_max=15))
def test_integer_sfam_invariants(data):
    X, y, rho = data
    spec = FixedSpec(n=4, m=X.shape[1])
    net = IntSFAM(spec=spec, rho=rho)
    prev = None
    for k in range(1, len(X) + 1):
        net.fit(X[:k], y[:k])
        if prev is not None:
            assert np.all(net.weights_[: len(prev)] <= prev)  # weights never grow
        prev = net.weights_.copy()
    stable = IntSFAM(spec=spec, rho=rho).fit(X, y, epochs=len(X) + 2)
    assert np.array_equal(stable.predict(X), y)
    assert stable.weights_.dtype == np.int64 and stable.weights_.min() >= 0 and stable.weights_.max() <= 15


def test_prediction_ties_and_unfamiliar():
    spec = FixedSpec(n=4, m=2)
    net = IntSFAM(spec=spec, rho=0.0, epsilon=0.0).fit(np.array([[3, 12], [4, 11]]), [5, 7])
    # w0 = [3 12 12 3], w1 = [4 11 11 4]; input [3, 11]: I = [3 11 12 4], S = 29 and 29, W = 30 and 30: a tie.
    p = net.explain(np.array([[3, 11]]))
    assert p.category.tolist() == [0] and p.labels.tolist() == [5] and p.S.tolist() == [29]
    strict = IntSFAM(spec=spec, rho=0.99).fit(np.array([[0, 0]]), [1])
    assert strict.explain(np.array([[15, 15]])).unfamiliar.tolist() == [True]


SPEC_4_2 = FixedSpec(n=4, m=2)  # Q = 15, two inputs per row


@pytest.mark.parametrize(
    ("X", "exc", "msg"),
    [
        (np.array([[0.5, 0.5]]), TypeError, "IntSFAM inputs must be integer codes, not float64"),
        (np.array([[True, False]]), TypeError, "IntSFAM inputs must be integer codes, not bool"),
        (np.zeros((1, 1, 2), dtype=np.int64), ValueError, "IntSFAM input must be a 1-D or 2-D array, not 3-D"),
        (np.array([[1, 2, 3]]), ValueError, "IntSFAM input width must be 2, not 3"),
        (np.array([[0, 16]]), ValueError, "IntSFAM input codes must lie in [0, 15]; element (0, 1) is 16"),
        (np.array([[3, 4], [-1, 0]]), ValueError, "IntSFAM input codes must lie in [0, 15]; element (1, 0) is -1"),
    ],
)
def test_integer_sfam_refuses_bad_codes_in_fit_and_predict(X, exc, msg):
    with pytest.raises(exc) as e:
        IntSFAM(spec=SPEC_4_2, rho=0.5).fit(X, np.ones(len(X), dtype=np.int64))
    assert str(e.value) == msg
    net = IntSFAM(spec=SPEC_4_2, rho=0.5).fit(np.array([[1, 2]]), [1])
    with pytest.raises(exc) as e:
        net.predict(X)
    assert str(e.value) == msg


@pytest.mark.parametrize(
    ("call", "exc", "msg"),
    [
        (
            lambda n: n.fit(np.array([[1, 2], [3, 4]]), [1]),
            ValueError,
            "IntSFAM y must be a 1-D array with one label per row of Xq; got y of shape (1,) for Xq of shape (2, 2)",
        ),
        (
            lambda n: n.fit(np.array([[1, 2]]), [[1]]),
            ValueError,
            "IntSFAM y must be a 1-D array with one label per row of Xq; got y of shape (1, 1) for Xq of shape (1, 2)",
        ),
        (lambda n: n.fit(np.array([[1, 2]]), [1.0]), TypeError, "IntSFAM labels must be integers, not float64"),
        (
            lambda n: n.fit(np.array([[1, 2]]), [1], epochs=0),
            ValueError,
            "IntSFAM epochs must be a positive integer, not 0",
        ),
        (
            lambda n: n.fit(np.array([[1, 2]]), [1], epochs=1.5),
            TypeError,
            "IntSFAM epochs must be a positive integer, not 1.5",
        ),
        (
            lambda n: n.fit(np.array([[1, 2]]), [1], epochs=True),
            TypeError,
            "IntSFAM epochs must be a positive integer, not True",
        ),
        (
            lambda n: n.partial_fit(np.array([[1, 2]]), [1], until_stable=1),
            TypeError,
            "IntSFAM until_stable must be True or False, not 1",
        ),
        (lambda n: n.predict(np.array([[1, 2]])), RuntimeError, "IntSFAM is not fitted: call fit(Xq, y) first"),
    ],
)
def test_integer_sfam_fit_errors(call, exc, msg):
    with pytest.raises(exc) as e:
        call(IntSFAM(spec=SPEC_4_2, rho=0.5))
    assert str(e.value) == msg


@pytest.mark.parametrize(
    ("kwargs", "exc", "msg"),
    [
        ({"spec": SPEC_4_2, "rho": 1.5}, ValueError, "IntSFAM rho must lie in [0.0, 1.0], not 1.5"),
        ({"spec": SPEC_4_2, "rho": "x"}, TypeError, "IntSFAM rho must be a real number, not 'x'"),
        ({"spec": SPEC_4_2, "rho": 0.5, "epsilon": -1}, ValueError, "IntSFAM epsilon must lie in [0.0, inf), not -1.0"),
        ({"spec": 10, "rho": 0.5}, TypeError, "IntSFAM spec must be a FixedSpec, not 10"),
        (
            {"spec": SPEC_4_2, "rho": 0.5, "capacity": 0},
            ValueError,
            "IntSFAM capacity must be a positive integer or None, not 0",
        ),
        (
            {"spec": SPEC_4_2, "rho": 0.5, "capacity": 2.0},
            TypeError,
            "IntSFAM capacity must be a positive integer or None, not 2.0",
        ),
        (
            {"spec": SPEC_4_2, "rho": 0.5, "n_classes": True},
            TypeError,
            "IntSFAM n_classes must be a positive integer or None, not True",
        ),
    ],
)
def test_integer_sfam_parameter_errors(kwargs, exc, msg):
    with pytest.raises(exc) as e:
        IntSFAM(**kwargs)
    assert str(e.value) == msg


def test_integer_sfam_history_partial_fit_and_epochs():
    X = np.array([[3, 12], [4, 11], [12, 3], [3, 11]])
    y = np.array([1, 1, 2, 1])
    hist = []
    net = IntSFAM(spec=SPEC_4_2, rho=0.75).fit(X, y, history=hist)
    # [4, 11] resonates with w0 = [3 12 12 3] (S = 3+11+11+3 = 28 >= theta = ceil(.75 * 30) = 23);
    # [12, 3] matches w0 at S = 3+3+3+3 = 12 < 23, a new category; [3, 11] is inside w0's box.
    assert hist == [(0, 0, True), (1, 0, False), (2, 1, True), (3, 0, False)]
    assert net.n_categories == 2 and net.n_epochs_ == 1
    np.testing.assert_array_equal(net.weights_, [[3, 11, 11, 3], [12, 3, 3, 12]])
    # Learning in two calls is learning in one.
    part = IntSFAM(spec=SPEC_4_2, rho=0.75).fit(X[:2], y[:2]).partial_fit(X[2:], y[2:])
    np.testing.assert_array_equal(part.weights_, net.weights_)
    np.testing.assert_array_equal(part.labels_, net.labels_)
    assert part.n_epochs_ == 2
    # fit starts again from nothing.
    again = part.fit(X[2:3], y[2:3])
    assert again.n_categories == 1 and again.n_epochs_ == 1


def test_integer_sfam_until_stable_stops_at_the_first_pass_that_changes_nothing():
    # The float model's counter-example (tests/model/test_sfam.py), in 7-bit codes: one epoch is not perfect.
    spec = FixedSpec(n=7, m=2)
    X = np.rint(np.array([[0.09, 0.75], [0.21, 0.8], [0.34, 0.25], [0.49, 0.91], [0.56, 0.66], [0.56, 0.95]]) * 127)
    X, y = X.astype(np.int64), np.array([0, 1, 1, 1, 0, 0])
    once = IntSFAM(spec=spec, rho=0.5).fit(X, y)
    assert np.mean(once.predict(X) == y) < 1.0
    hist = []
    stable = IntSFAM(spec=spec, rho=0.5).fit(X, y, epochs=50, until_stable=True, history=hist)
    assert np.array_equal(stable.predict(X), y)
    assert 1 < stable.n_epochs_ < 50
    assert len(hist) == stable.n_epochs_ * len(X)
    assert not any(created for _, _, created in hist[-len(X) :])  # the last pass commits nothing
    # ... and changes nothing: one more pass gives the same weights.
    more = IntSFAM.from_dict(stable.to_dict(), spec).partial_fit(X, y)
    np.testing.assert_array_equal(more.weights_, stable.weights_)
    # Without until_stable every epoch runs.
    assert IntSFAM(spec=spec, rho=0.5).fit(X, y, epochs=7).n_epochs_ == 7


def test_the_two_integer_models_of_the_default_model(model):
    q, t = model.fixed["quantised"], model.fixed["trained"]
    assert q.spec == t.spec == FixedSpec()
    for net in (q.famnn1, q.famnn2, t.famnn1, t.famnn2):
        assert net.weights_.dtype == np.int64
    # Rounding is monotone, so it commutes with min: where quantisation changes no search
    # decision, SFAM trained on quantised inputs ends with the quantised float weights.
    np.testing.assert_array_equal(q.famnn2.weights_, t.famnn2.weights_)
    assert q.memory_bits()["total"] == (6 + 31) * 10 * 10 + 6 * 3 + 31 * 5 + 5 * 36 * q.spec.weight_width


def test_decision_path_is_integer_only(model, trained):
    fixed = model.fixed["quantised"]
    _, data = trained
    q = Quantiser(fixed.spec)
    X = q(data["famnn2"][0])
    xt = q(temperature(np.linspace(0.0, 360.0, len(X), endpoint=False)))
    r = fixed.decide_codes(xt, X, LFSRNoise(seed=5, bits=8).draw_ints(len(X)))
    for k in ("t_class", "o_class", "A", "noise", "action"):
        assert np.issubdtype(getattr(r, k).dtype, np.integer), k
    # The training set of FAMNN2, quantised, is still classified perfectly.
    assert np.array_equal(fixed.famnn2.predict(X), data["famnn2"][1])


def test_fixed_controller_needs_lfsr_noise_of_the_spec_width(model):
    with pytest.raises(ValueError) as e:
        FixedController(model.fixed["quantised"], noise=LFSRNoise(seed=1, bits=6))
    assert str(e.value) == "noise source gives 6-bit values; FixedSpec noise_bits is 8"


def test_model_file_keeps_both_integer_models(model, tmp_path):
    model.save(tmp_path)
    back = TrainedModel.load(tmp_path)
    for k in FixedModel.SOURCES:
        np.testing.assert_array_equal(back.fixed[k].famnn1.weights_, model.fixed[k].famnn1.weights_)
        np.testing.assert_array_equal(back.fixed[k].nn3.V, model.fixed[k].nn3.V)
        assert back.fixed[k].spec == model.fixed[k].spec


def test_a_full_capacity_refuses_what_no_category_accepts_and_overwrites_nothing():
    X = np.array([[3, 12], [12, 3], [4, 11], [8, 8], [12, 4], [0, 0]])
    y = np.array([1, 2, 1, 3, 2, 1])
    hist = []
    net = IntSFAM(spec=SPEC_4_2, rho=0.75, capacity=2).fit(X, y, history=hist)
    # Two categories fill the memory; [4, 11] and [12, 4] resonate with them and learn; [8, 8]
    # (class 3) and [0, 0] need a new category and are refused.
    assert hist == [(0, 0, True), (1, 1, True), (2, 0, False), (3, -1, False), (4, 1, False), (5, -1, False)]
    assert net.n_categories == 2 and net.n_refused_ == 2
    np.testing.assert_array_equal(net.weights_, [[3, 11, 11, 3], [12, 3, 3, 11]])
    np.testing.assert_array_equal(net.labels_, [1, 2])
    # Without the limit the same samples commit two more categories, and the first two are the same.
    free = IntSFAM(spec=SPEC_4_2, rho=0.75).fit(X, y)
    assert free.n_categories == 4 and free.n_refused_ == 0
    np.testing.assert_array_equal(free.weights_[:2], net.weights_)
    # The count of refusals goes on over partial_fit, and fit starts it again.
    net.partial_fit(X[3:4], y[3:4])
    assert net.n_refused_ == 3
    assert net.fit(X[:1], y[:1]).n_refused_ == 0


def test_a_label_outside_the_classes_is_refused_before_any_search():
    X = np.array([[3, 12], [3, 12], [12, 3], [12, 3]])
    y = np.array([1, 0, 3, 2])
    hist = []
    net = IntSFAM(spec=SPEC_4_2, rho=0.75, n_classes=2).fit(X, y, history=hist)
    assert hist == [(0, 0, True), (1, -1, False), (2, -1, False), (3, 1, True)]
    assert net.n_refused_ == 2
    np.testing.assert_array_equal(net.labels_, [1, 2])


def test_capacity_and_classes_survive_the_model_file_and_are_checked_there():
    net = IntSFAM(spec=SPEC_4_2, rho=0.75, capacity=3, n_classes=2).fit(np.array([[3, 12]]), np.array([1]))
    back = IntSFAM.from_dict(net.to_dict(), SPEC_4_2)
    assert (back.capacity, back.n_classes) == (3, 2)
    # A model without them writes no such keys (model files stay as they were).
    assert "capacity" not in IntSFAM(spec=SPEC_4_2, rho=0.75).fit(np.array([[3, 12]]), np.array([1])).to_dict()
    d = net.to_dict() | {"capacity": 0}
    with pytest.raises(ValueError) as e:
        IntSFAM.from_dict(d, SPEC_4_2)
    assert str(e.value) == "IntSFAM capacity must be a positive integer or None, not 0"
    d = net.to_dict() | {"weights": [[3, 12, 12, 3]] * 4, "labels": [1] * 4}
    with pytest.raises(ValueError) as e:
        IntSFAM.from_dict(d, SPEC_4_2)
    assert str(e.value) == "IntSFAM holds 4 categories, more than its capacity 3"
