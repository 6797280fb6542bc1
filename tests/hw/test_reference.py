"""famnn_nav's decision rows: columns from the output layout, converted by field name."""

import dataclasses

import numpy as np
import pytest
from amaranth import unsigned
from amaranth.lib import data

from famnn.hw import reference
from famnn.hw.build import layout_fields
from famnn.hw.reference import RowCodec, expected_rows
from famnn.hw.top import nav_output_layout
from famnn.model.controller import NavDecision
from famnn.model.core.fixedpoint import FixedSpec
from famnn.model.noise import LFSRNoise

COLUMNS = (
    "action",
    "t_class",
    "o_class",
    "stop",
    "unfamiliar_t",
    "unfamiliar_o",
    *(f"a[{k}]" for k in range(5)),
    *(f"noise[{k}]" for k in range(5)),
)


def test_the_columns_are_the_output_payload_fields_in_layout_order(fixed):
    codec = RowCodec(fixed.spec)
    assert codec.columns == COLUMNS
    assert codec.columns == tuple(f["name"] for f in layout_fields(nav_output_layout(fixed.spec)))
    assert codec.fields[6] == ("a", 0) and codec.fields[0] == ("action", None)


def test_rows_and_decisions_convert_both_ways(fixed, nav_codes):
    XT, XO = nav_codes
    n_int = LFSRNoise(seed=3, bits=fixed.spec.noise_bits).draw_ints(len(XT))
    d = fixed.decide_codes(XT, XO, n_int)
    codec = RowCodec(fixed.spec)
    rows = codec.rows(d)
    assert rows.shape == (len(XT), 16) and rows.dtype == np.int64
    np.testing.assert_array_equal(rows[:, COLUMNS.index("o_class")], d.o_class)
    np.testing.assert_array_equal(rows[:, COLUMNS.index("a[3]")], d.A[:, 3])
    np.testing.assert_array_equal(rows[:, COLUMNS.index("noise[4]")], n_int[:, 4])
    back = codec.decision(rows)
    for f in dataclasses.fields(NavDecision):
        np.testing.assert_array_equal(getattr(back, f.name), getattr(d, f.name), err_msg=f.name)
        assert getattr(back, f.name).dtype == getattr(d, f.name).dtype, f.name
    np.testing.assert_array_equal(expected_rows(fixed, XT, XO, 3), rows)


def test_a_reordered_layout_moves_the_columns_with_it(fixed, nav_codes, monkeypatch):
    spec = fixed.spec
    base = dict(nav_output_layout(spec).members)
    reordered = {"noise": base["noise"], "stop": 1, **{k: v for k, v in base.items() if k not in ("noise", "stop")}}
    monkeypatch.setattr(reference, "nav_output_layout", lambda s: data.StructLayout(reordered))
    codec = RowCodec(spec)
    assert codec.columns[:6] == ("noise[0]", "noise[1]", "noise[2]", "noise[3]", "noise[4]", "stop")
    XT, XO = nav_codes
    d = fixed.decide_codes(XT, XO, LFSRNoise(seed=1, bits=spec.noise_bits).draw_ints(len(XT)))
    rows = codec.rows(d)
    np.testing.assert_array_equal(rows[:, 5], d.stop)
    np.testing.assert_array_equal(rows[:, :5], d.noise)
    np.testing.assert_array_equal(codec.decision(rows).A, d.A)


def test_a_field_the_decision_does_not_have_is_refused(fixed, monkeypatch):
    fields = {"parity": unsigned(1), **dict(nav_output_layout(fixed.spec).members)}
    monkeypatch.setattr(reference, "nav_output_layout", lambda s: data.StructLayout(fields))
    with pytest.raises(ValueError) as e:
        RowCodec(fixed.spec)
    assert str(e.value) == (
        "famnn_nav's output fields ['parity', 'action', 't_class', 'o_class', 'stop', 'unfamiliar_t', "
        "'unfamiliar_o', 'a', 'noise'] do not match NavDecision's ['action', 't_class', 'o_class', 'stop', "
        "'unfamiliar_t', 'unfamiliar_o', 'A', 'noise']: only in the payload ['parity'], only in NavDecision []"
    )


def test_a_field_missing_from_the_layout_is_refused(fixed, monkeypatch):
    fields = {k: v for k, v in nav_output_layout(fixed.spec).members.items() if k != "unfamiliar_o"}
    monkeypatch.setattr(reference, "nav_output_layout", lambda s: data.StructLayout(fields))
    with pytest.raises(ValueError, match=r"only in the payload \[\], only in NavDecision \['unfamiliar_o'\]$"):
        RowCodec(fixed.spec)


def test_codec_errors():
    with pytest.raises(TypeError) as e:
        RowCodec(10)
    assert str(e.value) == "RowCodec spec must be a FixedSpec, not 10"
    with pytest.raises(ValueError) as e:
        RowCodec(FixedSpec()).decision(np.zeros((3, 15), dtype=np.int64))
    assert str(e.value) == "famnn_nav rows must be (n, 16), not (3, 15)"


def test_first_mismatch_names_the_row_and_every_column_that_differs(fixed):
    codec = RowCodec(fixed.spec)
    want = np.zeros((4, 16), dtype=np.int64)
    got = want.copy()
    got[2, 0], got[2, 7], got[3, 15] = 3, 9, 1
    assert codec.first_mismatch(want, want) is None
    assert codec.first_mismatch(got, want) == (
        "2 of 4 decisions differ; first at vector 2: action: got 3, want 0; a[1]: got 9, want 0"
    )
    assert codec.first_mismatch(got[:3], want) == "shape (3, 16) != expected (4, 16)"
