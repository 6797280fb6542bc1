"""NN3 (famnn.hw.nn3) against the integer model, combinational and with its two pipeline stages."""

import numpy as np
import pytest
from amaranth.sim import Simulator

from famnn.hw import streams
from famnn.hw.nn3 import NN3
from famnn.model.core.situations import ALL_BLOCKED


def expected(fixed, t, o, noise):
    A = fixed.nn3.activations(t, 0 if o == ALL_BLOCKED else o, noise[None] + 1)[0]
    stop = o == ALL_BLOCKED
    if stop:
        A[:] = 0
    return A.tolist(), 0 if stop else int(np.argmax(A)) + 1, int(stop)


def noise_cases(rng):
    # Zero, full and random noise, and equal noise (ties in A are then common: the lowest action wins).
    return (np.zeros(5, int), np.full(5, 255), rng.integers(0, 256, 5), np.array([7, 7, 7, 7, 7]))


def test_nn3_on_every_class_pair(fixed):
    dut = NN3(spec=fixed.spec, U=fixed.nn3.U, V=fixed.nn3.V)
    assert dut.latency == 0 and "en" not in dut.signature.members
    rng = np.random.default_rng(3)

    async def check(ctx):
        for t in range(1, 7):
            for o in range(0, 32):
                for noise in noise_cases(rng):
                    ctx.set(dut.t_class, t)
                    ctx.set(dut.o_class, o)
                    ctx.set(dut.noise, [int(v) for v in noise])
                    A, action, stop = expected(fixed, t, o, noise)
                    assert [ctx.get(dut.a[a]) for a in range(5)] == A
                    assert ctx.get(dut.action) == action and ctx.get(dut.stop) == stop

    sim = Simulator(dut)
    sim.add_testbench(check)
    sim.run()


@pytest.mark.parametrize("products", ["dsp", "fabric"])
@pytest.mark.parametrize("hold_every", [0, 3])
def test_pipelined_nn3_as_the_top_uses_it(fixed, hold_every, products):
    """Five stages loaded on en: a result comes five enabled cycles after its input; en low holds.
    The same with the products in multiplier blocks or in the fabric's adders."""
    dut = NN3(spec=fixed.spec, U=fixed.nn3.U, V=fixed.nn3.V, pipelined=True, products=products)
    assert dut.latency == 5
    rng = np.random.default_rng(4)
    inputs = [(int(rng.integers(1, 7)), int(rng.integers(0, 32)), rng.integers(0, 256, 5)) for _ in range(150)]
    inputs += [(1, ALL_BLOCKED, np.zeros(5, int)), (6, 0, np.full(5, 255))]
    got = []

    async def tb(ctx):
        k = 0
        for cycle in range(3 * len(inputs) + 4):
            en = not (hold_every and cycle % hold_every == 0)
            t, o, noise = inputs[min(k, len(inputs) - 1)]
            ctx.set(dut.t_class, t)
            ctx.set(dut.o_class, o)
            ctx.set(dut.noise, [int(v) for v in noise])
            ctx.set(dut.en, en)
            await ctx.tick()
            if en:  # after the k-th enabled edge the outputs belong to input k - latency
                k += 1
                if dut.latency <= k < len(inputs) + dut.latency:
                    got.append(([ctx.get(dut.a[a]) for a in range(5)], ctx.get(dut.action), ctx.get(dut.stop)))

    sim = Simulator(dut)
    sim.add_clock(streams.CLOCK_PERIOD_S)
    sim.add_testbench(tb)
    sim.run()
    assert len(got) == len(inputs)
    for (t, o, noise), row in zip(inputs, got):
        assert row == expected(fixed, t, o, noise), (t, o, noise)
