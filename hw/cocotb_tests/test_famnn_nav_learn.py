"""famnn_nav built in learn mode (``famnn verilog --learn-mode``), on its own ports: learn commands on ``i``,
results on ``lo``, the host port, decisions on ``o``; every result, memory word and decision against IntSFAM
and the integer model.

Reads ``FAMNN_DESC`` (famnn_nav.json of a learn-mode build), ``FAMNN_FIXED`` (the integer model it boots
with) and ``FAMNN_LEARN_VECTORS`` (an .npz: ``t_x``, ``t_y``, ``o_x``, ``o_y``, the paper's training sets
quantised; ``nav_xt``, ``nav_xo``, recorded codes to decide).
"""

from __future__ import annotations

import copy
import os

import cocotb
import numpy as np

from famnn.hw.cocotb_tests.common import load_desc, load_fixed
from famnn.hw.reference import expected_rows
from famnn.hw.streams import bernoulli
from famnn.hw.tb import FamnnNavTB, PayloadCodec, StreamMonitor
from famnn.model.fixed import IntSFAM
from famnn.model.memory import layouts

W, LABEL, THETA, COUNT = 0, 1, 2, 3  # famnn.hw.sfam.Target
ACCEPTED, COMMITTED, REFUSED = 0, 1, 2  # famnn.hw.learner.Outcome
N_CLASSES = (6, 30)


def result_fields(capacity: int, n_classes: int):
    """The bit fields of one learner result on ``lo`` (SFAMLearner's ``o`` layout): (lsb, width) of
    category, label and outcome."""
    iw, lw = max(1, (capacity - 1).bit_length()), max(1, n_classes.bit_length())
    return {"category": (0, iw), "label": (iw, lw), "outcome": (iw + lw, 2)}


def decode(value: int, fields) -> tuple[int, int, int]:
    return tuple((value >> lsb) & ((1 << w) - 1) for lsb, w in (fields[k] for k in ("category", "label", "outcome")))


def history_rows(net: IntSFAM, X, y) -> list[tuple[int, int, int]]:
    """IntSFAM learning ``(X, y)`` one sample at a time: per sample (category, label, outcome) as lo has it."""
    rows = []
    for k in range(len(X)):
        h = []
        net.partial_fit(X[k : k + 1], y[k : k + 1], history=h)
        (_, J, created) = h[0]
        rows.append((max(J, 0), int(y[k]), REFUSED if J < 0 else COMMITTED if created else ACCEPTED))
    return rows


@cocotb.test()
async def paper_training_sets_through_the_top(dut):
    """Both classifiers emptied through the host port (count 0), then the paper's FAMNN1 and FAMNN2 training
    sets learnt through ``i`` (a command carries one sample of each while both sets last), with idle input
    cycles and back-pressure on ``lo``: every result equals IntSFAM's; the memories read back through
    ``rd`` equal its words; then recorded inputs decide as the learnt integer model does."""
    desc, fixed = load_desc(), load_fixed()
    assert desc["learn"], "run this module on a famnn_nav built with learn=True"
    tb = FamnnNavTB(dut, desc)
    lo_codec = PayloadCodec(desc["ports"]["lo__payload"]["fields"])
    lo = StreamMonitor(dut.clk, dut.lo__valid, dut.lo__ready, dut.lo__payload, lo_codec)
    await tb.start()
    cap = (desc["capacity"]["famnn1"], desc["capacity"]["famnn2"])
    z = np.load(os.environ["FAMNN_LEARN_VECTORS"])
    sets = [(z["t_x"], z["t_y"]), (z["o_x"], z["o_y"])]
    await tb.write([{"net": k, "target": COUNT, "addr": 0, "data": 0} for k in (0, 1)])
    refs = [
        IntSFAM(spec=fixed.spec, rho=net.rho, epsilon=net.epsilon, capacity=c, n_classes=K)
        for net, c, K in zip((fixed.famnn1, fixed.famnn2), cap, N_CLASSES)
    ]
    want = [history_rows(r, X, y) for r, (X, y) in zip(refs, sets)]
    n = max(len(X) for X, _ in sets)
    m = fixed.spec.m
    items = []
    for k in range(n):
        item = {"learn_t": 0, "learn_o": 0, "t_label": 0, "o_label": 0}
        item |= {f"xt[{j}]": 0 for j in range(m)} | {f"xo[{j}]": 0 for j in range(m)}
        for (X, y), side in zip(sets, ("t", "o")):
            if k < len(X):
                item |= {f"x{side}[{j}]": int(X[k][j]) for j in range(m)}
                item |= {f"learn_{side}": 1, f"{side}_label": int(y[k])}
        items.append(item)
    sender = cocotb.start_soon(tb.driver.send(items, bernoulli(0.3, 11)))
    got = await lo.receive(n, bernoulli(0.3, 12))
    await sender
    fields = [result_fields(c, K) for c, K in zip(cap, N_CLASSES)]
    for side, (name, f) in enumerate(zip(("t", "o"), fields)):
        rows = [decode(g[name], f) for g in got[: len(want[side])]]
        for k, (g, w) in enumerate(zip(rows, want[side])):
            assert g == w, f"famnn{side + 1} sample {k}: lo gave {g}, IntSFAM {w} (category, label, outcome)"
    lay = layouts(fixed.spec, capacity=cap)
    for k, (c, ref) in enumerate(zip(("famnn1", "famnn2"), refs)):
        (count,) = await tb.read([{"net": k, "target": COUNT, "addr": 0}])
        assert count == ref.n_categories, f"{c}: count {count}, IntSFAM {ref.n_categories}"
        words = await tb.read([{"net": k, "target": W, "addr": j} for j in range(count)])
        labels = await tb.read([{"net": k, "target": LABEL, "addr": j} for j in range(count)])
        lw = lay[f"{c}.w"]
        ww = [lw.pack(**{f"w{i}": int(v) for i, v in enumerate(r)}, norm=int(r.sum())) for r in ref.weights_]
        assert words == ww, f"{c}: the weight words read back differ from IntSFAM's"
        assert labels == [int(v) for v in ref.labels_], f"{c}: the labels read back differ"
    learnt = copy.deepcopy(fixed)
    learnt.famnn1, learnt.famnn2 = refs
    XT, XO = z["nav_xt"], z["nav_xo"]
    rows = await tb.run(XT, XO, backpressure=bernoulli(0.2, 13))
    msg = tb.rows.first_mismatch(rows, expected_rows(learnt, XT, XO, desc["lfsr_seed"]))
    assert msg is None, f"decisions after learning: {msg}"
    dut._log.info(
        f"paper training sets through famnn_nav's learn mode: {len(want[0])} + {len(want[1])} results, the "
        f"memories ({refs[0].n_categories} + {refs[1].n_categories} categories) and {len(XT)} decisions bit-exact"
    )
