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


@st.composite
def tree_cases(draw, *, max_lanes: int, bits: int, max_cases: int = 20):
    """Inputs of one reduce tree: (lane count n, cases), each case (n values of ``bits`` bits, n ok flags).

    Few bits, so that ties are common; one lane count per example, so that a test builds one tree.
    """
    n = draw(st.integers(1, max_lanes))
    values = st.lists(st.integers(0, (1 << bits) - 1), min_size=n, max_size=n)
    oks = st.lists(st.booleans(), min_size=n, max_size=n)
    return n, draw(st.lists(st.tuples(values, oks), min_size=1, max_size=max_cases))


# -- scenario documents: mostly well-formed, with random damage -------------------------------

_point = st.lists(st.floats(-5, 25, allow_nan=False), min_size=2, max_size=2)
_junk = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-3, 3),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=4),
    st.lists(st.integers(), max_size=3),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
)
_value = st.one_of(_point, st.floats(-1, 5, allow_nan=False), _junk)


@st.composite
def scenario_documents(draw):
    """Dicts shaped like scenario files, with keys dropped, added or given wrong values."""
    doc = {"arena": draw(st.one_of(st.just([0.0, 0.0, 20.0, 20.0]), _value))}
    tables = {
        "circle": ("center", "radius"),
        "rect": ("min", "max"),
        "wall": ("from", "to"),
        "oscillator": ("from", "to", "radius", "speed", "phase"),
        "vehicle": ("start", "target", "heading_deg"),
    }
    for name, keys in tables.items():
        rows = []
        for _ in range(draw(st.integers(0, 3))):
            row = {k: draw(_value) for k in keys if draw(st.booleans()) or k in ("start", "target")}
            if draw(st.integers(0, 9)) == 0:
                row[draw(st.text(min_size=1, max_size=5))] = draw(_junk)
            rows.append(row)
        if rows or draw(st.booleans()):
            doc[name] = rows if draw(st.integers(0, 9)) else draw(_junk)
    if draw(st.booleans()):
        doc["params"] = draw(
            st.one_of(
                st.dictionaries(st.sampled_from(["step_m", "max_steps", "warp", "gate_at_target"]), _value, max_size=3),
                _junk,
            )
        )
    if draw(st.integers(0, 9)) == 0:
        doc[draw(st.text(min_size=1, max_size=6))] = draw(_junk)
    return doc


@st.composite
def learner_streams(draw, *, m: int = 5, q_max: int = 1023, max_n: int = 40, label_max: int = 7):
    """Learning streams for a hardware learner: (X, y, rho). Codes on 12 levels of [0, q_max], so that
    duplicates and ties are common; labels over a whole label field, 0..``label_max``."""
    n = draw(st.integers(1, max_n))
    levels = np.linspace(0, q_max, 12).round().astype(np.int64)
    X = levels[np.array(draw(st.lists(st.lists(st.integers(0, 11), min_size=m, max_size=m), min_size=n, max_size=n)))]
    y = np.array(draw(st.lists(st.integers(0, label_max), min_size=n, max_size=n)), dtype=np.int64)
    rho = draw(st.sampled_from([0.0, 0.4, 0.75, 0.9]))
    return X.astype(np.int64), y, rho
