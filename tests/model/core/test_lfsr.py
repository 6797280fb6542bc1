import pytest

from famnn.model.core import lfsr
from famnn.model.noise import LFSRNoise


def reference_bits(seed: int, count: int):
    """An independent Fibonacci LFSR on a list of bits: x^16 + x^14 + x^13 + x^11 + 1."""
    reg = [(seed >> (15 - i)) & 1 for i in range(16)]  # reg[0] is bit 15 (the output end)
    out = []
    for _ in range(count):
        out.append(reg[0])
        fb = reg[0] ^ reg[2] ^ reg[3] ^ reg[5]  # bits 15, 13, 12, 10
        reg = reg[1:] + [fb]
    return out


def test_period_is_maximal():
    s, n = 1, 0
    seen = set()
    while True:
        seen.add(s)
        s, _ = lfsr.step(s)
        n += 1
        if s == 1:
            break
    assert n == lfsr.PERIOD == 65535 and len(seen) == 65535 and 0 not in seen


@pytest.mark.parametrize("seed", [1, 0xACE1, 0xFFFF, 0x8000])
def test_sequence_matches_an_independent_implementation(seed):
    s, v = lfsr.values(seed, 40, 1)
    assert v == reference_bits(seed, 40)


def test_values_are_msb_first_and_noise_is_v_plus_one():
    bits = reference_bits(0xACE1, 5 * 8)
    expect = [int("".join(map(str, bits[8 * i : 8 * i + 8])), 2) for i in range(5)]
    src = LFSRNoise(seed=0xACE1, bits=8)
    assert src.draw_ints(1)[0].tolist() == [e + 1 for e in expect]
    again = LFSRNoise(seed=0xACE1, bits=8)
    again.draw_ints(1)
    f = again.draw(1)[0]
    src_next = src.draw_ints(1)[0]
    assert (f * 256).tolist() == src_next.tolist()
    assert 0 < f.min() and f.max() <= 1.0


def test_seed_errors():
    with pytest.raises(ValueError) as e:
        lfsr.LFSR(seed=0, bits=8)
    assert str(e.value) == "LFSR seed must lie in [1, 65535] (a 16-bit state that is not 0), not 0"
    with pytest.raises(ValueError) as e:
        lfsr.LFSR(seed=1, bits=17)
    assert str(e.value) == "LFSR noise bits must be an integer in [1, 16], not 17"
    assert all(1 <= lfsr.seed_from(s) <= 0xFFFF for s in range(100))
