"""The one decision function (famnn.model.controller.nav_decision), by the float and the integer model."""

import dataclasses

import numpy as np
import pytest

from famnn.model.controller import FloatController, NavDecision, float_decision
from famnn.model.core import situations as S
from famnn.model.core.fixedpoint import Quantiser
from famnn.model.core.sensors import Observation
from famnn.model.noise import LFSRNoise, UniformNoise


def reference_decision(famnn1, famnn2, U, V, x_t, x_o, free, noise) -> dict:
    """Section 3.3 one input at a time, written apart from famnn.model.controller and famnn.model.nn3."""
    out = {f.name: [] for f in dataclasses.fields(NavDecision)}
    for k in range(len(x_t)):
        pt = famnn1.explain(x_t[k : k + 1])
        t = int(pt.labels[0])
        if free[k].all():
            o, unf_o = 0, False
        elif not free[k].any():
            o, unf_o = 31, False
        else:
            po = famnn2.explain(x_o[k : k + 1])
            o, unf_o = int(po.labels[0]), bool(po.unfamiliar[0])
        if o == 31:
            A, action = np.zeros(5, dtype=np.asarray(noise).dtype), 0
        else:
            pre = U[:, t - 1] + (V[:, o - 1] if o else 0)
            A = np.maximum(pre, 0) * noise[k]
            action = int(np.flatnonzero(A == A.max())[0]) + 1
        for name, v in (
            ("action", action),
            ("t_class", t),
            ("o_class", o),
            ("stop", o == 31),
            ("unfamiliar_t", bool(pt.unfamiliar[0])),
            ("unfamiliar_o", unf_o),
            ("A", A),
            ("noise", noise[k]),
        ):
            out[name].append(v)
    return {k: np.array(v) for k, v in out.items()}


def with_corners(x_t, x_o, free_value):
    """The trace, with named corner rows first: all free, all blocked, all-zero and all-one X_T."""
    x_t, x_o = x_t.copy(), x_o.copy()
    x_o[0], x_o[1] = free_value, 0  # gated "no obstacle", gated "all blocked"
    x_t[2] = 0
    x_t[3], x_o[3] = free_value, free_value
    x_o[4] = [0, free_value, 0, free_value, 0]  # O = 21: blocked towards 30, 90 and 150
    return x_t, x_o


def assert_same(got: NavDecision, want: dict):
    for name, v in want.items():
        np.testing.assert_array_equal(getattr(got, name), v, err_msg=name)


def test_float_decision_on_the_recorded_trace_equals_a_reference(model, nav_readings):
    x_t, x_o = with_corners(*nav_readings, 1.0)
    noise = UniformNoise(seed=3).draw(len(x_t))
    got = float_decision(model, x_t, x_o, noise)
    assert_same(
        got, reference_decision(model.famnn1, model.famnn2, model.nn3.U, model.nn3.V, x_t, x_o, x_o >= 1, noise)
    )
    assert got.o_class[:2].tolist() == [S.NO_OBSTACLE, S.ALL_BLOCKED] and got.stop[:2].tolist() == [False, True]
    assert got.action[1] == 0 and not got.A[1].any() and got.o_class[4] == 21


def test_integer_decision_on_the_recorded_trace_equals_a_reference(model, nav_readings):
    fixed = model.fixed["quantised"]
    q = Quantiser(fixed.spec)
    Q = fixed.spec.q_max
    xt, xo = with_corners(q(nav_readings[0]), q(nav_readings[1]), Q)
    n_int = LFSRNoise(seed=5, bits=fixed.spec.noise_bits).draw_ints(len(xt))
    got = fixed.decide_codes(xt, xo, n_int)
    assert_same(got, reference_decision(fixed.famnn1, fixed.famnn2, fixed.nn3.U, fixed.nn3.V, xt, xo, xo == Q, n_int))
    for name in ("action", "t_class", "o_class", "A", "noise"):
        assert np.issubdtype(getattr(got, name).dtype, np.integer), name
    for name in NavDecision.FLAGS:
        assert getattr(got, name).dtype == bool, name


def test_the_float_controller_reports_the_decision_function(model, nav_readings):
    x_t, x_o = nav_readings
    n = len(x_t)
    obs = Observation(
        x_t=x_t,
        x_o=x_o,
        rays=np.zeros((n, 5, 1)),
        target_bearing_deg=np.zeros(n),
        target_distance_m=np.zeros(n),
        range_m=1.0,
    )
    d = FloatController(model, noise=UniformNoise(seed=9)).decide(obs)
    want = float_decision(model, x_t, x_o, UniformNoise(seed=9).draw(n))
    np.testing.assert_array_equal(d.activations, want.A)
    np.testing.assert_array_equal(d.noise, want.noise)
    for name in ("action", "t_class", "o_class", "stop", "unfamiliar_t", "unfamiliar_o"):
        np.testing.assert_array_equal(getattr(d, name), getattr(want, name), err_msg=name)


def test_the_decision_is_frozen(model, nav_readings):
    d = float_decision(model, *nav_readings, UniformNoise(seed=0).draw(len(nav_readings[0])))
    with pytest.raises(dataclasses.FrozenInstanceError):
        d.action = None
