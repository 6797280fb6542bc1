"""Property tests: the loader, NN3 and the quantiser (strategies in tests/strategies.py)."""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from famnn.model.core import situations as S
from famnn.model.core.fixedpoint import FixedSpec, Quantiser
from famnn.model.nn3 import NN3
from famnn.sim import scenario as SC
from tests.strategies import scenario_documents


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenario_documents())
def test_random_scenario_documents_fail_only_with_a_scenario_error(doc):
    try:
        sc = SC.parse(doc, src="fuzz.toml")
    except SC.ScenarioError as e:
        assert str(e).startswith("fuzz.toml: ")
    else:
        assert sc.n_vehicles >= 1 and np.isfinite(sc.starts).all()


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=200))
def test_random_bytes_fail_only_with_a_scenario_error(tmp_path_factory, blob):
    p = tmp_path_factory.mktemp("fuzz") / "x.toml"
    p.write_bytes(blob)
    try:
        SC.load(p)
    except SC.ScenarioError:
        pass


NN = NN3().fit()


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 6), st.integers(0, 30), st.lists(st.floats(1e-6, 1.0, allow_nan=False), min_size=5, max_size=5))
def test_nn3_invariants(t, o, noise):
    A = NN.activations(t, o, np.array([noise]))[0]
    assert (A >= 0).all()
    blocked = S.mask_to_blocked(o)
    assert (A[blocked] == 0).all()  # a blocked direction is never activated
    if o and not blocked.all():
        assert A[~blocked].max() > 0  # some free direction always is
        assert not blocked[NN.decide(A) - 1]


@settings(max_examples=200, deadline=None)
@given(st.integers(2, 16), st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=1, max_size=30))
def test_quantiser_properties(n, values):
    q = Quantiser(FixedSpec(n=n))
    v = np.array(values, dtype=float)
    codes = q(v)
    assert codes.dtype == np.int64 and codes.min() >= 0 and codes.max() <= (1 << n) - 1
    bad = ~np.isfinite(v) | (v < 0) | (v > 1)
    assert q.saturated == int(bad.sum())
    ok = ~bad
    order = np.argsort(v[ok], kind="stable")
    assert (np.diff(codes[ok][order]) >= 0).all()  # monotone on valid readings
    assert (np.abs(codes[ok] / ((1 << n) - 1) - v[ok]) <= 0.5 / ((1 << n) - 1) + 1e-12).all()  # within half a step
