import numpy as np
import pytest

from famnn.model.core.fixedpoint import Quantiser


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
