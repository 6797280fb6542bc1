import numpy as np
import pytest

from famnn.hw import streams
from famnn.model.core.fixedpoint import Quantiser

# The four traffic patterns every stream test runs under: (share of idle input cycles, share of
# output cycles with ready low).
TRAFFIC = [
    pytest.param(0.0, 0.0, id="full-rate"),
    pytest.param(0.3, 0.0, id="idle"),
    pytest.param(0.0, 0.4, id="backpressure"),
    pytest.param(0.3, 0.4, id="idle+backpressure"),
]


@pytest.fixture(scope="session")
def fixed(model):
    return model.fixed["quantised"]


@pytest.fixture(scope="session")
def nav_codes(fixed, nav_readings):
    """A recorded navigation trace, quantised: (X_T codes, X_O codes)."""
    q = Quantiser(fixed.spec)
    return q(nav_readings[0]), q(nav_readings[1])


def corner_inputs(spec, m=5):
    """Named corner cases of inputs: all zero, all one, each single component, and halves."""
    Q = spec.q_max
    rows = [np.zeros(m), np.full(m, Q), np.full(m, Q // 2), np.full(m, Q - 1)]
    for k in range(m):
        e = np.zeros(m)
        e[k] = Q
        rows.append(e)
        rows.append(Q - e)
    return np.array(rows, dtype=np.int64)


def traffic(idle: float, backpressure: float, seed: int = 5) -> dict:
    """The idle and back-pressure generators of :func:`famnn.hw.streams.transfer`."""
    return {"idle": streams.bernoulli(idle, seed), "backpressure": streams.bernoulli(backpressure, seed + 1)}


def run_classifier(dut, X, *, idle=0.0, backpressure=0.0, fields=lambda p: (p.label, p.category, p.unfamiliar)):
    """Stream the rows of ``X`` through a classifier; one row of ``fields(o.payload)`` per result."""
    out = streams.run(dut, streams.payloads(x=X), fields=fields(dut.o.payload), **traffic(idle, backpressure))
    return np.array(out.rows).reshape(len(X), -1)


def measure_timing(dut, n: int, item=None):
    """Cycles at which ``n`` copies of ``item`` were accepted and their results delivered, at full rate."""
    out = streams.run(dut, [item or {}] * n)
    return out.accepted, out.delivered
