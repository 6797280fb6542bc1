import pytest

from famnn.sim.run import noise_for


@pytest.mark.parametrize(
    "backend,noise,expected",
    [
        ("float", None, "uniform"),
        ("float", "lfsr", "lfsr"),
        ("float", "uniform", "uniform"),
        ("fixed", None, "lfsr"),
        ("hdl", None, "lfsr"),
        ("hdl", "lfsr", "lfsr"),
    ],
)
def test_noise_for_gives_the_noise_or_the_backends_default(backend, noise, expected):
    assert noise_for(backend, noise) == expected


@pytest.mark.parametrize(
    "backend,noise,message",
    [
        ("gpu", None, "backend must be one of float, fixed, hdl, not 'gpu'"),
        ("float", "white", "noise must be one of uniform, lfsr, not 'white'"),
        ("fixed", "uniform", "the fixed backend draws its noise from the LFSR: use noise='lfsr'"),
        ("hdl", "uniform", "the hdl backend draws its noise from the LFSR: use noise='lfsr'"),
    ],
)
def test_noise_for_refuses_a_pair_that_cannot_be(backend, noise, message):
    with pytest.raises(ValueError) as e:
        noise_for(backend, noise)
    assert str(e.value) == message
