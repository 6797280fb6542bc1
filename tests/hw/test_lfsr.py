# amaranth: UnusedElaboratable=no
# (Amaranth's own linter option, as in its test suite: the error test builds refused components.)
"""NoiseLFSR (famnn.hw.lfsr) against the LFSR of the model, decision by decision."""

import pytest
from amaranth.sim import Simulator

from famnn.hw import streams
from famnn.hw.lfsr import NoiseLFSR
from famnn.model.core import lfsr
from famnn.model.core.fixedpoint import FixedSpec
from famnn.model.noise import LFSRNoise


def test_the_leap_masks_equal_the_model():
    """The XOR networks the component is made of: 40 shifts of the model's LFSR, for three seeds."""
    outs, nxt = lfsr.leap_masks(40)
    for seed in (1, 0xACE1, 0xFFFF):
        state, bits = lfsr.values(seed, 40, 1)

        def par(mask, seed=seed):
            return bin(seed & mask).count("1") & 1

        assert [par(m) for m in outs] == bits
        assert sum(par(m) << k for k, m in enumerate(nxt)) == state


@pytest.mark.parametrize("bits", [8, 3])
def test_noise_generator_sequence(bits):
    spec = FixedSpec(noise_bits=bits)
    dut = NoiseLFSR(spec=spec, seed=0xBEEF)
    ref = LFSRNoise(seed=0xBEEF, bits=spec.noise_bits)
    sim = Simulator(dut)
    sim.add_clock(streams.CLOCK_PERIOD_S)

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


def test_a_bad_seed_is_refused():
    with pytest.raises(ValueError) as e:
        NoiseLFSR(spec=FixedSpec(), seed=0)
    assert str(e.value) == "LFSR seed must lie in [1, 65535] (a 16-bit state that is not 0), not 0"
