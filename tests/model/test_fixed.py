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


def test_integer_sfam_refuses_floats_and_out_of_range_codes():
    net = IntSFAM(spec=FixedSpec(n=4, m=2), rho=0.5).fit(np.array([[1, 2]]), [1])
    with pytest.raises(TypeError, match="IntSFAM inputs must be integer codes, not float64"):
        net.predict(np.array([[0.5, 0.5]]))
    with pytest.raises(ValueError, match=r"IntSFAM input codes must lie in \[0, 15\]; got 0..16"):
        net.predict(np.array([[0, 16]]))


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
    for k in ("t_class", "o_class", "A", "action"):
        assert np.issubdtype(r[k].dtype, np.integer), k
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
