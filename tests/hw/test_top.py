# amaranth: UnusedElaboratable=no
# (Amaranth's own linter option, as in its test suite: the error tests build refused components.)
"""The famnn_nav top (famnn.hw.top) against the fixed-point model: under idle cycles and
back-pressure, with measured latency and throughput, and a reset in the middle of a stream."""

import numpy as np
import pytest
from amaranth import Signal
from amaranth.hdl import ResetInserter
from amaranth.sim import Simulator

from famnn.hw import streams
from famnn.hw.reference import expected_rows
from famnn.hw.top import FamnnNav, NavFork
from famnn.model.core.fixedpoint import FixedSpec, Quantiser
from famnn.model.fixed import FixedModel, IntNN3
from tests.hw.conftest import TRAFFIC, measure_timing
from tests.hw.top import run_top, top_fields, top_inputs


@pytest.mark.parametrize("parallel", [1, 5, "all"])
@pytest.mark.parametrize(("idle", "backpressure"), TRAFFIC)
def test_top_is_bit_exact_with_the_fixed_model(fixed, nav_codes, parallel, idle, backpressure):
    XT, XO = top_inputs(fixed, nav_codes)
    dut = FamnnNav(fixed=fixed, parallel=parallel, seed=0x1234)
    got = run_top(dut, XT, XO, idle=idle, backpressure=backpressure)
    np.testing.assert_array_equal(got, expected_rows(fixed, XT, XO, 0x1234))


def test_top_with_nn3_products_in_the_fabric_is_bit_exact(fixed, nav_codes):
    """``nn3_products="fabric"`` (the P = all point on the ECP5): the same decisions, the same latency."""
    XT, XO = top_inputs(fixed, nav_codes)
    dut = FamnnNav(fixed=fixed, parallel="all", seed=0x4321, nn3_products="fabric")
    assert dut.latency == FamnnNav(fixed=fixed, parallel="all").latency
    got = run_top(dut, XT, XO, idle=0.2, backpressure=0.2)
    np.testing.assert_array_equal(got, expected_rows(fixed, XT, XO, 0x4321))


@pytest.mark.parametrize("parallel", [1, 4, 6, 16, "all"])
def test_top_latency_and_one_decision_per_clock_at_full_parallelism(fixed, parallel):
    dut = FamnnNav(fixed=fixed, parallel=parallel)
    accepted, delivered = measure_timing(dut, 8, {"xo": [3] * 5})
    assert delivered[0] - accepted[0] == dut.latency
    assert np.all(np.diff(delivered[:6]) == dut.interval)
    if parallel == "all":
        # Both classifiers have a lane per category of their capacity, 16 and 64: 6 tree levels,
        # depth 4 + 4 * 6 = 28.
        assert dut.capacity == (16, 64)
        assert dut.interval == 1 and dut.latency == 1 + (1 + 28 + 1) + 1 + 5 + 1 + 1


def test_the_fork_gives_each_input_to_both_classifiers_or_to_neither(fixed):
    dut = NavFork(spec=fixed.spec)
    Q = fixed.spec.q_max

    async def check(ctx):
        for xo, gates in (([Q] * 5, 0b01), ([0] * 5, 0b10), ([Q, 0, Q, Q, Q], 0b00), ([Q - 1] * 5, 0b10)):
            ctx.set(dut.i.payload, {"xt": [1, 2, 3, 4, 5], "xo": xo})
            assert ctx.get(dut.famnn2.payload.tag) == gates, xo
            assert [ctx.get(dut.famnn1.payload.x[k]) for k in range(5)] == [1, 2, 3, 4, 5]
            for valid, r1, r2 in ((1, 1, 1), (1, 0, 1), (1, 1, 0), (0, 1, 1)):
                ctx.set(dut.i.valid, valid)
                ctx.set(dut.famnn1.ready, r1)
                ctx.set(dut.famnn2.ready, r2)
                assert ctx.get(dut.i.ready) == (r1 and r2)
                assert ctx.get(dut.famnn1.valid) == (valid and r2)
                assert ctx.get(dut.famnn2.valid) == (valid and r1)

    sim = Simulator(dut)
    sim.add_testbench(check)
    sim.run()


@pytest.mark.parametrize("parallel", [2, "all"])
def test_reset_in_the_middle_of_a_stream(fixed, nav_codes, parallel):
    XT, XO = top_inputs(fixed, nav_codes, k=60)
    rst = Signal()
    dut = FamnnNav(fixed=fixed, parallel=parallel, seed=0x0F0F)
    sim = Simulator(ResetInserter(rst)(dut))
    sim.add_clock(streams.CLOCK_PERIOD_S)
    got = []

    async def tb(ctx):
        # Part of a stream, then a reset while inputs and results are in flight.
        ctx.set(dut.o.ready, 1)
        for item in streams.payloads(xt=XT[:7], xo=XO[:7]):
            ctx.set(dut.i.payload, item)
            ctx.set(dut.i.valid, 1)
            await ctx.tick().until(dut.i.ready)
        ctx.set(dut.i.valid, 0)
        ctx.set(rst, 1)
        await ctx.tick()
        ctx.set(rst, 0)
        assert ctx.get(dut.o.valid) == 0
        # After the reset: the LFSR starts again from its seed, nothing old comes out.
        out = await streams.transfer(ctx, dut, streams.payloads(xt=XT, xo=XO), fields=top_fields(dut))
        got.extend(out.rows)

    sim.add_testbench(tb)
    sim.run()
    np.testing.assert_array_equal(np.array(got), expected_rows(fixed, XT, XO, 0x0F0F))


def test_top_with_other_widths_and_the_trained_model(model, trained):
    _, data = trained
    for n in (6, 12):
        spec = FixedSpec(n=n)
        fx = FixedModel.trained(model, data, spec)
        assert isinstance(fx.nn3, IntNN3)
        q = Quantiser(spec)
        rng = np.random.default_rng(n)
        XT = q(rng.random((40, 5)))
        XO = q(np.where(rng.random((40, 5)) < 0.5, rng.random((40, 5)) * 0.5, 1.0))
        got = run_top(FamnnNav(fixed=fx, parallel=8, seed=77), XT, XO, backpressure=0.2)
        np.testing.assert_array_equal(got, expected_rows(fx, XT, XO, 77))


def test_parameter_errors(fixed):
    with pytest.raises(ValueError) as e:
        FamnnNav(fixed=fixed, nn3_products="lut")
    assert str(e.value) == "FamnnNav nn3_products style must be one of dsp, fabric, not 'lut'"
    with pytest.raises(ValueError) as e:
        FamnnNav(fixed=fixed, parallel=0)
    assert str(e.value) == "FamnnNav parallel must be a positive integer or 'all', not 0"
    with pytest.raises(TypeError) as e:
        FamnnNav(fixed=fixed, parallel=2.5)
    assert str(e.value) == "FamnnNav parallel must be a positive integer or 'all', not 2.5"
    with pytest.raises(ValueError) as e:
        FamnnNav(fixed=fixed, seed=0)
    assert str(e.value) == "LFSR seed must lie in [1, 65535] (a 16-bit state that is not 0), not 0"
