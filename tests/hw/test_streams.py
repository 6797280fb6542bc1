# amaranth: UnusedElaboratable=no
# (Amaranth's own linter option, as in its test suite: an error test leaves a design unsimulated.)
"""The stream driver of famnn.hw.streams: what it offers, what it counts, and its errors."""

import itertools

import numpy as np
import pytest
from amaranth import unsigned

from famnn.hw import streams
from famnn.hw.pipeline import OutputRegister
from tests.hw.conftest import TRAFFIC, traffic


def test_a_full_rate_stream_through_one_register_is_counted_cycle_by_cycle():
    dut = OutputRegister(layout=unsigned(8))
    out = streams.run(dut, list(range(10)))
    assert [r[0] for r in out.rows] == list(range(10))
    assert out.accepted == list(range(10)) and out.delivered == list(range(1, 11))
    assert out.cycles == 11  # from the cycle that takes the first item to the one that delivers the last


def test_idle_cycles_and_back_pressure_follow_their_generators():
    dut = OutputRegister(layout=unsigned(8))
    idle = itertools.cycle([True, True, False])  # two idle cycles before each item
    out = streams.run(dut, [7, 8, 9], idle=idle)
    assert out.accepted == [2, 5, 8]
    hold = itertools.cycle([True, False])  # ready low every other cycle
    out = streams.run(dut, [7, 8, 9], backpressure=hold)
    assert [r[0] for r in out.rows] == [7, 8, 9] and all(d % 2 == 1 for d in out.delivered)


@pytest.mark.parametrize(("idle", "backpressure"), TRAFFIC)
def test_every_item_arrives_once_under_every_traffic(idle, backpressure):
    out = streams.run(OutputRegister(layout=unsigned(8)), list(range(50)), **traffic(idle, backpressure))
    assert [r[0] for r in out.rows] == list(range(50))
    assert len(out.accepted) == len(out.delivered) == 50 and all(np.diff(out.delivered) > 0)


def test_stream_cycles_of_a_register():
    c = streams.stream_cycles(OutputRegister(layout=unsigned(8)), list(range(8)))
    assert c == {
        "cycles_one_at_a_time": 2,
        "cycles_streamed": 1.0,
        "stream": 8,
        "design_latency": 1,
        "design_interval": 1,
        "matches_design": True,
    }


def test_payloads_and_their_errors():
    assert streams.payloads(x=np.array([[1, 2], [3, 4]]), t=[0, 1]) == [{"x": [1, 2], "t": 0}, {"x": [3, 4], "t": 1}]
    with pytest.raises(ValueError) as e:
        streams.payloads(x=[[1], [2]], t=[0])
    assert str(e.value) == "the columns have different lengths: [1, 2]"
    with pytest.raises(ValueError) as e:
        streams.stream_cycles(OutputRegister(layout=unsigned(8)), [1])
    assert str(e.value) == "stream_cycles needs at least 2 items to measure a slope, not 1"


def test_bernoulli():
    assert list(itertools.islice(streams.bernoulli(0.0, 1), 5)) == [False] * 5
    draws = list(itertools.islice(streams.bernoulli(0.3, 1), 2000))
    assert 0.25 < np.mean(draws) < 0.35
    assert draws[:50] == list(itertools.islice(streams.bernoulli(0.3, 1), 50))  # seeded
    with pytest.raises(ValueError) as e:
        streams.bernoulli(1.0, 0)
    assert str(e.value) == "a stall probability must lie in [0, 1), not 1.0"
