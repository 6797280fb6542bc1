"""Hypothesis strategies shared by the property tests."""

import numpy as np
from hypothesis import strategies as st


@st.composite
def labelled_codes(draw, *, q_max: int = 15, max_m: int = 4, max_n: int = 12):
    """Consistent labelled data sets of integer codes in [0, q_max]: (X, y, rho)."""
    M = draw(st.integers(1, max_m))
    n = draw(st.integers(1, max_n))
    X = np.array(draw(st.lists(st.lists(st.integers(0, q_max), min_size=M, max_size=M), min_size=n, max_size=n)))
    y = np.array(draw(st.lists(st.integers(0, 3), min_size=n, max_size=n)))
    _, keep = np.unique(X, axis=0, return_index=True)  # one label per input
    keep.sort()
    rho = draw(st.sampled_from([0.0, 0.25, 0.4, 0.75]))
    return X[keep].astype(np.int64), y[keep], rho


@st.composite
def labelled_sets(draw):
    """Consistent labelled float data sets on a 1/20 grid in [0, 1]: (X, y, rho)."""
    X, y, rho = draw(labelled_codes(q_max=20))
    return X / 20.0, y, rho
