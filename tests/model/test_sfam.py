import numpy as np
import pytest
from hypothesis import given, settings

from famnn.model.sfam import SFAM, complement_code
from tests.strategies import labelled_sets

ALPHA = 1e-7


def test_complement_coding():
    np.testing.assert_array_equal(complement_code([0.25, 1.0]), [[0.25, 1.0, 0.75, 0.0]])


def test_resonance_shrinks_the_box_to_the_fuzzy_min():
    # I1 = [.2 .8 .8 .2]; I2 = [.4 .6 .6 .4]; |I2 ^ w| = 1.6 >= 0.5 * 2: same category.
    hist = []
    net = SFAM(rho=0.5, alpha=ALPHA).fit([[0.2, 0.8], [0.4, 0.6]], [1, 1], history=hist)
    assert net.n_categories == 1
    np.testing.assert_allclose(net.weights_, [[0.2, 0.6, 0.6, 0.2]])
    assert hist == [(0, 0, True), (1, 0, False)]


def test_vigilance_failure_creates_a_category():
    # |I2 ^ w1| = 1.6 < 0.9 * 2.
    net = SFAM(rho=0.9).fit([[0.2, 0.8], [0.4, 0.6]], [1, 1])
    assert net.n_categories == 2
    np.testing.assert_allclose(net.weights_, [[0.2, 0.8, 0.8, 0.2], [0.4, 0.6, 0.6, 0.4]])


def test_match_tracking_with_a_tie_and_epsilon():
    # Sample 3, I3 = [.25 .75 .75 .25], ties between w0 (class 1) and w1 (class 2): both give
    # T = 1.9 / (alpha + 2). The tie goes to w0, whose label is wrong, so rho becomes
    # 0.95 + epsilon; w1 then matches only 0.95 < rho, and a third category is made.
    X = [[0.2, 0.8], [0.3, 0.7], [0.25, 0.75]]
    hist = []
    net = SFAM(rho=0.0, epsilon=1e-4).fit(X, [1, 2, 2], history=hist)
    assert net.n_categories == 3
    assert net.labels_.tolist() == [1, 2, 2]
    assert [h[1] for h in hist] == [0, 1, 2]
    # With epsilon = 0 the search stops at w1 (match 0.95 >= 0.95) and learns there.
    net0 = SFAM(rho=0.0, epsilon=0.0).fit(X, [1, 2, 2])
    assert net0.n_categories == 2
    np.testing.assert_allclose(net0.weights_[1], [0.25, 0.7, 0.7, 0.25])


def test_prediction_ties_go_to_the_lowest_index():
    net = SFAM(rho=0.0, epsilon=0.0).fit([[0.2, 0.8], [0.3, 0.7]], [5, 7])
    # Equal choice for both categories: the first one (label 5) wins.
    p = net.explain([[0.25, 0.75]])
    assert p.category.tolist() == [0] and p.labels.tolist() == [5]


def test_all_zero_and_all_one_inputs_and_single_category():
    net = SFAM(rho=0.5).fit([[0.0, 0.0, 0.0]], [3])
    assert net.n_categories == 1
    assert net.predict([[1.0, 1.0, 1.0], [0.0, 0.0, 0.0]]).tolist() == [3, 3]
    # w = [0 0 0 1 1 1]: the all-one input shares nothing with it (match 0, unfamiliar),
    # the all-half input shares half (match 0.5, familiar at rho = 0.5).
    p = net.explain([[1.0, 1.0, 1.0], [0.5, 0.5, 0.5]])
    assert p.match.tolist() == [0.0, 0.5]
    assert p.unfamiliar.tolist() == [True, False]


def test_fast_learning_in_one_epoch_on_the_paper_training_sets(trained):
    model, data = trained
    for key, net in (("famnn1", model.famnn1), ("famnn2", model.famnn2)):
        X, y = data[key]
        assert net.n_epochs_ == 1
        assert net.score(X, y) == 1.0


def test_one_epoch_is_not_always_perfect():
    # A documented limit (docs/sfam.md): with rho > 0, a category that failed vigilance
    # during the search can still win the choice at prediction. Training to stability fixes it.
    X = [[0.09, 0.75], [0.21, 0.8], [0.34, 0.25], [0.49, 0.91], [0.56, 0.66], [0.56, 0.95]]
    y = [0, 1, 1, 1, 0, 0]
    assert SFAM(rho=0.5).fit(X, y).score(X, y) < 1.0
    assert SFAM(rho=0.5).fit(X, y, epochs=50, until_stable=True).score(X, y) == 1.0


def test_slow_learning_moves_part_way():
    net = SFAM(rho=0.0, beta=0.5).fit([[0.2, 0.8], [0.4, 0.6]], [1, 1])
    np.testing.assert_allclose(net.weights_, [[0.2, 0.7, 0.7, 0.2]])


@settings(max_examples=150, deadline=None)
@given(labelled_sets())
def test_weights_never_grow(data):
    X, y, rho = data
    net = SFAM(rho=rho)
    before = {}
    for x, label in zip(X, y):
        net.partial_fit([x], [label])
        for j, w in enumerate(net.weights_):
            if j in before:
                assert np.all(w <= before[j])
            before[j] = w.copy()


@settings(max_examples=150, deadline=None)
@given(labelled_sets())
def test_training_to_stability_learns_consistent_data_perfectly(data):
    X, y, rho = data
    net = SFAM(rho=rho).fit(X, y, epochs=100, until_stable=True)
    assert net.score(X, y) == 1.0
    # At most one new category per presentation; not one per sample (below).
    assert net.n_categories <= net.n_epochs_ * len(X)


def test_match_tracking_can_make_more_categories_than_samples():
    # Found by hypothesis for the test above. With rho = 0 the first category, (0, 1) of x = 0,
    # takes x = 1 and shrinks to (0, 0): it covers every input, with choice 0 / (alpha + 0) = 0.
    # x = 0.05 (class 1) resonates with it, match tracking raises rho above 0 and a new category
    # is made; in epoch 2, x = 0 and x = 1 both choose that class-1 category first, are refused,
    # and no earlier category passes the raised vigilance (their match is 0), so each makes its
    # own. The first category never wins again: 4 categories for 3 samples, all learnt.
    X, y = np.array([[0.0], [1.0], [0.05]]), np.array([0, 0, 1])
    net = SFAM(rho=0.0).fit(X, y, epochs=100, until_stable=True)
    assert net.score(X, y) == 1.0 and net.n_epochs_ == 3
    assert net.weights_.tolist() == [[0.0, 0.0], [0.05, 0.95], [0.0, 1.0], [1.0, 0.0]]
    assert net.labels_.tolist() == [0, 1, 0, 0]


@pytest.mark.parametrize(
    ("kwargs", "exc", "msg"),
    [
        ({"rho": 1.5}, ValueError, "SFAM rho must lie in [0.0, 1.0], not 1.5"),
        ({"rho": "x"}, TypeError, "SFAM rho must be a real number, not 'x'"),
        ({"rho": 0.5, "alpha": 0}, ValueError, "SFAM alpha must lie in (0.0, inf), not 0.0"),
        ({"rho": 0.5, "beta": 0}, ValueError, "SFAM beta must lie in (0.0, 1.0], not 0.0"),
        ({"rho": 0.5, "epsilon": -1}, ValueError, "SFAM epsilon must lie in [0.0, inf), not -1.0"),
    ],
)
def test_parameter_errors(kwargs, exc, msg):
    with pytest.raises(exc) as e:
        SFAM(**kwargs)
    assert str(e.value) == msg


@pytest.mark.parametrize(
    ("X", "msg"),
    [
        ([[0.5, 1.5]], "SFAM input must lie in [0, 1]; element (0, 1) is 1.5"),
        ([[0.5, -0.1]], "SFAM input must lie in [0, 1]; element (0, 1) is -0.1"),
        ([[np.nan, 0.5]], "SFAM input must be finite; element (0, 0) is nan"),
        ([[0.5, np.inf]], "SFAM input must be finite; element (0, 1) is inf"),
    ],
)
def test_inputs_outside_the_unit_interval_are_refused(X, msg):
    with pytest.raises(ValueError) as e:
        SFAM(rho=0.5).fit(X, [1])
    assert str(e.value) == msg
    net = SFAM(rho=0.5).fit([[0.5, 0.5]], [1])
    with pytest.raises(ValueError) as e:
        net.predict(X)
    assert str(e.value) == msg


def test_fit_errors():
    with pytest.raises(ValueError) as e:
        SFAM(rho=0.5).fit([[0.5]], [1], epochs=0)
    assert str(e.value) == "SFAM epochs must be a positive integer, not 0"
    with pytest.raises(ValueError) as e:
        SFAM(rho=0.5).fit([[0.5], [0.2]], [1])
    assert str(e.value) == (
        "SFAM y must be a 1-D array with one label per row of X; got y of shape (1,) for X of shape (2, 1)"
    )
    with pytest.raises(TypeError) as e:
        SFAM(rho=0.5).fit([[0.5]], [1], epochs=2.0)
    assert str(e.value) == "SFAM epochs must be a positive integer, not 2.0"
    with pytest.raises(TypeError) as e:
        SFAM(rho=0.5).fit([[0.5]], [1], until_stable="yes")
    assert str(e.value) == "SFAM until_stable must be True or False, not 'yes'"
    with pytest.raises(TypeError) as e:
        SFAM(rho=0.5).fit([[0.5]], [1.0])
    assert str(e.value) == "SFAM labels must be integers, not float64"
    with pytest.raises(ValueError) as e:
        SFAM(rho=0.5).fit([[0.5, 0.5]], [1]).partial_fit([[0.5]], [1])
    assert str(e.value) == "SFAM input width 1 does not match the 2 already learnt"
    with pytest.raises(RuntimeError) as e:
        SFAM(rho=0.5).predict([[0.5]])
    assert str(e.value) == "SFAM is not fitted: call fit(X, y) first"
    net = SFAM(rho=0.5).fit([[0.5, 0.5]], [1])
    with pytest.raises(ValueError) as e:
        net.predict([[0.5]])
    assert str(e.value) == "SFAM input width must be 2, not 1"
