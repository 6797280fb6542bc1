"""numpy's SeedSequence in arrays (famnn.model.core.seeds) gives numpy's words, word for word."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from famnn.model.core.lfsr import seed_from, seeds_from
from famnn.model.core.seeds import child_words, first_words

EDGES = [0, 1, 2, 0xFFFF, 0x10000, 0x7FFFFFFF, 0xFFFFFFFF]


def numpy_first(s):
    return int(np.random.SeedSequence(int(s)).generate_state(1)[0])


def numpy_child(s, c):
    return int(np.random.SeedSequence(int(s)).spawn(c + 1)[c].generate_state(1)[0])


def test_edge_seeds():
    assert first_words(EDGES).tolist() == [numpy_first(s) for s in EDGES]
    for c in (0, 1, 5):
        assert child_words(EDGES, c).tolist() == [numpy_child(s, c) for s in EDGES]


def test_seeds_beyond_one_word_go_through_numpy():
    big = [2**32, 2**40 + 3, 2**63 - 1]
    assert first_words(big).tolist() == [numpy_first(s) for s in big]
    assert child_words(big, 0).tolist() == [numpy_child(s, 0) for s in big]


def test_an_empty_batch():
    assert first_words(np.zeros(0, dtype=np.int64)).shape == (0,)
    assert child_words(np.zeros(0, dtype=np.int64)).shape == (0,)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.integers(0, 2**32 - 1), min_size=1, max_size=20), st.integers(0, 3))
def test_property_words_equal_numpys(seeds, child):
    assert first_words(seeds).tolist() == [numpy_first(s) for s in seeds]
    assert child_words(seeds, child).tolist() == [numpy_child(s, child) for s in seeds]


@settings(max_examples=40, deadline=None)
@given(st.lists(st.integers(0, 2**32 - 1), min_size=1, max_size=20))
def test_property_lfsr_states_are_nonzero_16_bit_and_equal_seed_from(seeds):
    states = seeds_from(seeds)
    ref = [(numpy_first(s) & 0xFFFF) or 1 for s in seeds]
    assert states.tolist() == ref == [seed_from(s) for s in seeds]
