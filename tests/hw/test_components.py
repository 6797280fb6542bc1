"""Each hardware component against the integer model, in the Amaranth simulator."""

import numpy as np
import pytest
from amaranth.sim import Simulator

from famnn.hw.famnn import NN3, ChoiceCompare, ComplementCoder, MinSum, NoiseLFSR, VigilanceTest, lfsr_leap
from famnn.model.core import lfsr
from famnn.model.core.fixedpoint import FixedSpec
from famnn.model.core.situations import ALL_BLOCKED
from famnn.model.fixed import choice_beats
from famnn.model.noise import LFSRNoise

SPEC = FixedSpec(n=6)


def run_comb(dut, check):
    sim = Simulator(dut)

    async def tb(ctx):
        await check(ctx)

    sim.add_testbench(tb)
    sim.run()


def test_complement_coder():
    dut = ComplementCoder(spec=SPEC)
    rows = [[0] * 5, [63] * 5, [0, 63, 1, 62, 31], list(np.random.default_rng(0).integers(0, 64, 5))]

    async def check(ctx):
        for x in rows:
            for k in range(5):
                ctx.set(dut.x[k], int(x[k]))
            got = [ctx.get(dut.i[k]) for k in range(10)]
            assert got == [int(v) for v in x] + [63 - int(v) for v in x]

    run_comb(dut, check)


def test_min_sum_against_numpy():
    dut = MinSum(spec=SPEC)
    rng = np.random.default_rng(1)
    cases = [(np.zeros(10), np.zeros(10)), (np.full(10, 63), np.full(10, 63)), (np.zeros(10), np.full(10, 63))]
    cases += [(rng.integers(0, 64, 10), rng.integers(0, 64, 10)) for _ in range(200)]

    async def check(ctx):
        for i, w in cases:
            for k in range(10):
                ctx.set(dut.i[k], int(i[k]))
                ctx.set(dut.w[k], int(w[k]))
            assert ctx.get(dut.s) == int(np.minimum(i, w).sum())

    run_comb(dut, check)


def test_choice_compare_against_the_model():
    dut = ChoiceCompare(spec=SPEC)
    top = SPEC.sum_max
    rng = np.random.default_rng(2)
    cases = [(3, 6, 2, 4), (2, 4, 3, 6), (5, 5, 5, 5), (0, 0, 0, 7), (top, top, top - 1, top - 1), (0, 0, 0, 0)]
    for _ in range(300):
        wa, wb = rng.integers(0, top + 1, 2)
        cases.append((int(rng.integers(0, wa + 1)), int(wa), int(rng.integers(0, wb + 1)), int(wb)))

    async def check(ctx):
        for sa, wa, sb, wb in cases:
            ctx.set(dut.s_a, sa)
            ctx.set(dut.w_a, wa)
            ctx.set(dut.s_b, sb)
            ctx.set(dut.w_b, wb)
            assert ctx.get(dut.a_beats_b) == int(choice_beats(sa, wa, sb, wb)), (sa, wa, sb, wb)

    run_comb(dut, check)


def test_vigilance_threshold_boundary():
    theta = SPEC.vigilance_threshold(0.4)
    dut = VigilanceTest(spec=SPEC, theta=theta)

    async def check(ctx):
        for s, want in ((theta - 1, 0), (theta, 1), (theta + 1, 1), (0, 0), (SPEC.sum_max, 1)):
            ctx.set(dut.s, s)
            assert ctx.get(dut.resonant) == want

    run_comb(dut, check)
    with pytest.raises(ValueError, match=r"VigilanceTest theta must lie in \[0, 630\], not 631"):
        VigilanceTest(spec=SPEC, theta=631)


def test_lfsr_leap_equals_the_model():
    outs, nxt = lfsr_leap(40)
    for seed in (1, 0xACE1, 0xFFFF):
        state, bits = lfsr.values(seed, 40, 1)

        def par(mask, seed=seed):
            return bin(seed & mask).count("1") & 1

        assert [par(m) for m in outs] == bits
        assert sum(par(m) << k for k, m in enumerate(nxt)) == state


def test_noise_generator_sequence():
    spec = FixedSpec()
    dut = NoiseLFSR(spec=spec, seed=0xBEEF)
    ref = LFSRNoise(seed=0xBEEF, bits=spec.noise_bits)
    sim = Simulator(dut)
    sim.add_clock(1e-8)

    async def tb(ctx):
        for k in range(300):
            want = ref.draw_ints(1)[0] - 1
            assert [ctx.get(dut.noise[a]) for a in range(5)] == want.tolist(), k
            ctx.set(dut.advance, 1)
            await ctx.tick()
            ctx.set(dut.advance, 0)
            await ctx.tick()  # holding advance low keeps the state

    sim.add_testbench(tb)
    sim.run()


def test_nn3_on_every_class_pair(fixed):
    spec = fixed.spec
    dut = NN3(spec=spec, U=fixed.nn3.U, V=fixed.nn3.V)
    rng = np.random.default_rng(3)

    async def check(ctx):
        for t in range(1, 7):
            for o in range(0, 32):
                for noise in (np.zeros(5, int), np.full(5, 255), rng.integers(0, 256, 5), np.array([7, 7, 7, 7, 7])):
                    ctx.set(dut.t_class, t)
                    ctx.set(dut.o_class, o)
                    for a in range(5):
                        ctx.set(dut.noise[a], int(noise[a]))
                    A = fixed.nn3.activations(t, 0 if o == ALL_BLOCKED else o, noise[None] + 1)[0]
                    stop = o == ALL_BLOCKED
                    if stop:
                        A[:] = 0
                    action = 0 if stop else int(np.argmax(A)) + 1
                    assert [ctx.get(dut.a[a]) for a in range(5)] == A.tolist()
                    assert ctx.get(dut.action) == action and ctx.get(dut.stop) == int(stop)

    run_comb(dut, check)
