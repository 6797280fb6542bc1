import numpy as np
import pytest

from famnn.model.core.fixedpoint import FixedSpec, Quantiser


def test_widths_at_n_8_by_hand():
    s = FixedSpec(n=8, weight_frac=8, noise_bits=8)
    assert s.q_max == 255 and s.norm_I == 1275
    assert s.sum_max == 2550 and s.sum_width == 12  # 2550 < 4096
    assert s.product_width == 23  # 2550^2 = 6,502,500 < 2^23
    assert s.weight_max == 2304 and s.weight_width == 13  # 9 * 256, signed
    assert s.pre_width == 14 and s.relu_width == 13  # |U + V| <= 4608
    assert s.noise_max == 256 and s.noise_width == 9
    assert s.activation_width == 21  # 4608 * 256 = 1,179,648 < 2^21
    assert s.activation_scale == 1 << 16


def test_default_spec_is_the_swept_one():
    s = FixedSpec()
    assert (s.n, s.weight_frac, s.noise_bits) == (10, 12, 8)
    assert s.describe()["derived"]["product_width"] == ((2 * 5 * 1023) ** 2).bit_length()


def test_vigilance_threshold_takes_rho_as_written():
    s = FixedSpec(n=8)
    assert s.vigilance_threshold(0.4) == 510  # exactly 0.4 * 1275, not 511 from the binary 0.4
    assert s.vigilance_threshold(0.25) == 319  # ceil(318.75)
    assert s.vigilance_threshold(0.0) == 0
    assert s.tracking_step(1e-4) == 1  # ceil(0.1275)
    assert s.tracking_step(0.0) == 0


def test_memory_bits():
    m = FixedSpec(n=8, weight_frac=8).memory_bits(n_categories=[6, 30], n_classes=[6, 30])
    assert m == {
        "sfam_weights": 36 * 10 * 8,
        "sfam_labels": 6 * 3 + 30 * 5,
        "nn3": 5 * 36 * 13,
        "total": 2880 + 168 + 2340,
    }


@pytest.mark.parametrize(
    ("kwargs", "exc", "msg"),
    [
        ({"n": 1}, ValueError, "FixedSpec n must lie in [2, 16], not 1"),
        ({"n": 17}, ValueError, "FixedSpec n must lie in [2, 16], not 17"),
        ({"n": 8.0}, TypeError, "FixedSpec n must be an integer, not 8.0"),
        ({"weight_frac": -1}, ValueError, "FixedSpec weight_frac must lie in [0, 16], not -1"),
        ({"noise_bits": 0}, ValueError, "FixedSpec noise_bits must lie in [1, 16], not 0"),
        ({"weight_bound": 0}, ValueError, "FixedSpec weight_bound must be a positive finite number, not 0"),
    ],
)
def test_impossible_specs_name_the_parameter(kwargs, exc, msg):
    with pytest.raises(exc) as e:
        FixedSpec(**kwargs)
    assert str(e.value) == msg


def test_quantiser_rounds_half_up():
    q = Quantiser(FixedSpec(n=8))
    # v * 255 = 0.49, 0.5, 1.5, 254.5 -> 0, 1, 2, 255.
    v = np.array([0.49, 0.5, 1.5, 254.5]) / 255
    assert q(v).tolist() == [0, 1, 2, 255]
    assert q([0.0, 1.0, 0.5]).tolist() == [0, 255, 128]
    assert q.saturated == 0


def test_quantiser_saturates_and_counts():
    q = Quantiser(FixedSpec(n=4))
    out = q([-0.1, 1.1, np.nan, np.inf, -np.inf, 0.5])
    assert out.tolist() == [0, 15, 0, 15, 0, 8]
    assert q.saturated == 5
    q(np.array([[2.0, 0.1]]))
    assert q.saturated == 6
