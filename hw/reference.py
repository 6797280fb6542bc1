"""What famnn_nav must output, from the fixed-point model: the reference of every HDL testbench.

A decision leaves famnn_nav as one payload of its output layout (``nav_output_layout``). Host and
testbench code hold decisions as *rows*: one integer column per bit field of that layout, in the
layout's order, named as ``famnn_nav.json`` names the fields (``action``, ``t_class``, ...,
``a[0]``, ..., ``noise[4]``). :class:`RowCodec` derives the columns from the layout and converts
rows to and from the model's :class:`~famnn.model.controller.NavDecision` by field name, so a field
added to the layout either finds its place in every row or is refused; it never shifts a column.
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np

from famnn.hw.build import layout_fields
from famnn.hw.top import nav_output_layout
from famnn.model.controller import NavDecision
from famnn.model.core.fixedpoint import FixedSpec
from famnn.model.noise import LFSRNoise

# Payload fields are named as in Verilog; the model uses the paper's symbol.
DECISION_FIELD = {"a": "A"}

_COLUMN = re.compile(r"(?P<field>\w+)(?:\[(?P<index>\d+)\])?")


class RowCodec:
    """Rows of famnn_nav decisions <-> :class:`NavDecision`, with the columns of the output layout.

    Parameters
    ----------
    spec : FixedSpec
        The spec the design was generated for (the layout's widths and lane count follow it).

    Attributes
    ----------
    columns : tuple of str
        The row's column names: the flattened fields of ``nav_output_layout(spec)``, in order.
    fields : tuple of (str, int or None)
        Per column, the payload field and the lane index (None for a scalar field).
    """

    def __init__(self, spec: FixedSpec):
        if not isinstance(spec, FixedSpec):
            raise TypeError(f"RowCodec spec must be a FixedSpec, not {spec!r}")
        self.spec = spec
        self.columns = tuple(f["name"] for f in layout_fields(nav_output_layout(spec)))
        self.fields = tuple(self._split(c) for c in self.columns)
        payload = list(dict.fromkeys(f for f, _ in self.fields))
        decision = [f.name for f in dataclasses.fields(NavDecision)]
        mapped = [DECISION_FIELD.get(f, f) for f in payload]
        if sorted(mapped) != sorted(decision):
            raise ValueError(
                f"famnn_nav's output fields {payload} do not match NavDecision's {decision}: "
                f"only in the payload {sorted(set(mapped) - set(decision))}, "
                f"only in NavDecision {sorted(set(decision) - set(mapped))}"
            )

    @staticmethod
    def _split(column: str) -> tuple[str, int | None]:
        m = _COLUMN.fullmatch(column)
        if m is None:
            raise ValueError(f"famnn_nav output column {column!r} is neither 'name' nor 'name[k]'")
        return m["field"], None if m["index"] is None else int(m["index"])

    def rows(self, d: NavDecision) -> np.ndarray:
        """(n, len(columns)) int64: one row per decision of ``d`` (integer model)."""
        cols = []
        for field, k in self.fields:
            v = np.asarray(getattr(d, DECISION_FIELD.get(field, field)))
            cols.append(v if k is None else v[:, k])
        return np.column_stack(cols).astype(np.int64)

    def decision(self, rows) -> NavDecision:
        """The :class:`NavDecision` of rows (n, len(columns)); flags become bool arrays."""
        rows = np.asarray(rows, dtype=np.int64)
        if rows.ndim != 2 or rows.shape[1] != len(self.columns):
            raise ValueError(f"famnn_nav rows must be (n, {len(self.columns)}), not {rows.shape}")
        lanes: dict[str, dict] = {}
        for c, (field, k) in enumerate(self.fields):
            lanes.setdefault(field, {})[k] = rows[:, c]
        values = {}
        for field, by_index in lanes.items():
            name = DECISION_FIELD.get(field, field)
            if None in by_index:
                v = by_index[None]
                values[name] = v.astype(bool) if name in NavDecision.FLAGS else v
            else:
                values[name] = np.column_stack([by_index[k] for k in sorted(by_index)])
        return NavDecision(**values)

    def signals(self, payload) -> list:
        """The Amaranth values of a payload view (``dut.o.payload``), one per column."""
        return [getattr(payload, f) if k is None else getattr(payload, f)[k] for f, k in self.fields]

    def first_mismatch(self, got: np.ndarray, want: np.ndarray) -> str | None:
        """A readable description of the first row where ``got`` differs from ``want``, or None."""
        if got.shape != want.shape:
            return f"shape {got.shape} != expected {want.shape}"
        bad = np.flatnonzero((got != want).any(axis=1))
        if not len(bad):
            return None
        i = int(bad[0])
        cols = [
            f"{c}: got {got[i, k]}, want {want[i, k]}" for k, c in enumerate(self.columns) if got[i, k] != want[i, k]
        ]
        return f"{len(bad)} of {len(want)} decisions differ; first at vector {i}: " + "; ".join(cols)


def tracking_steps(net, I, label: int) -> int:
    """The match-tracking steps of IntSFAM's search for the complement-coded input ``I`` and
    ``label`` on ``net`` as it is: the wrong-label categories that resonate before a category of
    ``label`` accepts, or all of them when none does (the learner scans once more per step)."""
    W = net.weights_
    S = np.minimum(W, I).sum(axis=1)
    a = net.arithmetic()
    thr, steps = a.baseline, 0
    for J in a.order(S, W.sum(axis=1)):
        if S[J] < thr:
            continue
        if net.labels_[J] == label:
            return steps
        thr, steps = S[J] + a.step, steps + 1
    return steps


def expected_rows(fixed, XT, XO, seed: int, n_int=None) -> np.ndarray:
    """The rows famnn_nav must output for the codes XT, XO (:class:`RowCodec` columns).

    The noise is the LFSR's from ``seed`` (the design's reset state) unless ``n_int`` is given.
    """
    if n_int is None:
        n_int = LFSRNoise(seed=seed, bits=fixed.spec.noise_bits).draw_ints(len(XT))
    return RowCodec(fixed.spec).rows(fixed.decide_codes(np.asarray(XT), np.asarray(XO), n_int))
