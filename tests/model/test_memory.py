import dataclasses

import numpy as np
import pytest

from famnn.model import memory as MEM
from famnn.model.core.fixedpoint import FixedSpec, Quantiser


@pytest.fixture(scope="module")
def fixed(model):
    return model.fixed["quantised"]


@pytest.fixture(scope="module")
def nav_codes(fixed, nav_readings):
    q = Quantiser(fixed.spec)
    return q(nav_readings[0]), q(nav_readings[1])


def test_the_layout_of_the_default_core():
    spec = FixedSpec()
    lays = MEM.layouts(spec)
    assert list(lays) == [
        "famnn1.w", "famnn1.label", "famnn1.theta", "famnn2.w", "famnn2.label", "famnn2.theta", "nn3.u", "nn3.v",
    ]  # fmt: skip
    w = lays["famnn2.w"]
    assert (w.depth, w.width) == (64, 10 * 10 + spec.sum_width)
    assert [(f.name, f.lsb, f.width) for f in w.fields[:2]] == [("w0", 0, 10), ("w1", 10, 10)]
    assert (w.fields[-1].name, w.fields[-1].lsb) == ("norm", 100)
    assert (lays["famnn1.w"].depth, lays["famnn1.label"].width, lays["famnn2.label"].width) == (16, 3, 5)
    assert (lays["nn3.u"].depth, lays["nn3.v"].depth, lays["nn3.u"].width) == (6, 30, 5 * spec.weight_width)
    assert MEM.layouts(spec, capacity=(8, 40))["famnn2.label"].depth == 40
    assert MEM.layouts(spec, capacity={"famnn1": 9})["famnn1.w"].depth == 9


@pytest.mark.parametrize(
    ("capacity", "msg"),
    [
        ((0, 64), "memory capacity of famnn1 must be a positive integer, not 0"),
        ({"famnn3": 4}, "memory capacity names unknown classifiers ['famnn3']; known: famnn1, famnn2"),
        ((16, 2.5), "memory capacity of famnn2 must be a positive integer, not 2.5"),
    ],
)
def test_bad_capacities_are_refused(capacity, msg):
    with pytest.raises(ValueError) as e:
        MEM.layouts(FixedSpec(), capacity=capacity)
    assert str(e.value) == msg


def test_fields_pack_and_unpack_twos_complement():
    f = MEM.Field("a", 3, 5, signed=True)
    for v in (-16, -1, 0, 7, 15):
        assert f.get(f.put(0b111, v)) == v and f.put(0b111, v) & 0b111 == 0b111
    with pytest.raises(ValueError) as e:
        f.put(0, 16)
    assert str(e.value) == "memory field a holds -16..15; 16 does not fit"


def test_the_image_decodes_back_into_the_same_model(fixed, nav_codes):
    img = MEM.image(fixed)
    assert img.count == {"famnn1": fixed.famnn1.n_categories, "famnn2": fixed.famnn2.n_categories}
    back = img.fixed()
    for c in ("famnn1", "famnn2"):
        np.testing.assert_array_equal(getattr(back, c).weights_, getattr(fixed, c).weights_)
        np.testing.assert_array_equal(getattr(back, c).labels_, getattr(fixed, c).labels_)
        assert getattr(back, c).theta == getattr(fixed, c).theta and getattr(back, c).norms_ is None
    np.testing.assert_array_equal(back.nn3.U, fixed.nn3.U)
    np.testing.assert_array_equal(back.nn3.V, fixed.nn3.V)
    # Words beyond the committed categories are 0, and the bits a decision reads are the live ones.
    assert img.words["famnn1.w"][img.count["famnn1"] :] == [0] * (16 - img.count["famnn1"])
    mb = fixed.memory_bits()
    extra = sum(n * fixed.spec.sum_width for n in img.count.values()) + 2 * fixed.spec.sum_width
    assert len(img.bits()) == mb["total"] + extra
    XT, XO = nav_codes
    noise = np.ones((len(XT), 5), dtype=np.int64)
    got, want = back.decide_codes(XT, XO, noise), fixed.decide_codes(XT, XO, noise)
    for f in dataclasses.fields(want):
        np.testing.assert_array_equal(getattr(got, f.name), getattr(want, f.name))


def test_an_upset_changes_exactly_its_field(fixed):
    img = MEM.image(fixed)
    spec = fixed.spec
    # A weight bit: that one weight changes by 2^bit.
    up = img.flip("famnn2.w", 3, 2 * spec.n + 4)
    net = up.fixed().famnn2
    diff = net.weights_ - fixed.famnn2.weights_
    assert np.count_nonzero(diff) == 1 and abs(int(diff[3, 2])) == 16
    # A norm bit: the weights stay, the choice sees the stored norm.
    up = img.flip("famnn1.w", 0, 2 * spec.m * spec.n)
    net = up.fixed().famnn1
    np.testing.assert_array_equal(net.weights_, fixed.famnn1.weights_)
    assert net.norms_[0] == fixed.famnn1.weights_[0].sum() ^ 1
    # A sign bit of an NN3 weight: two's complement.
    ww = spec.weight_width
    up = img.flip("nn3.v", 4, 2 * ww + ww - 1)
    v = int(fixed.nn3.V[2, 4])
    assert up.fixed().nn3.V[2, 4] == (v - (1 << (ww - 1)) if v >= 0 else v + (1 << (ww - 1)))
    assert np.count_nonzero(up.fixed().nn3.V != fixed.nn3.V) == 1
    # A threshold bit.
    assert img.flip("famnn1.theta", 0, 0).fixed().famnn1.theta == fixed.famnn1.theta ^ 1
    # The original is untouched.
    np.testing.assert_array_equal(img.fixed().famnn2.weights_, fixed.famnn2.weights_)


def test_an_upset_label_outside_the_classes_contributes_no_column(fixed, nav_codes):
    XT, XO = nav_codes
    noise = np.ones((len(XT), 5), dtype=np.int64)
    ref = fixed.decide_codes(XT, XO, noise)
    j = int(np.bincount(fixed.famnn1.explain(XT).category).argmax())  # a category that wins often
    word = MEM.image(fixed).read("famnn1.label", j)
    bad = MEM.image(fixed).write("famnn1.label", j, 7 if word != 7 else 0).fixed()
    d = bad.decide_codes(XT, XO, noise)
    hit = fixed.famnn1.explain(XT).category == j
    assert hit.any() and np.all(d.t_class[hit] == 7)
    pre = fixed.nn3.preactivation(np.full(int(hit.sum()), 7), np.where(d.stop[hit], 0, d.o_class[hit]))
    o = np.where(d.stop[hit], 0, d.o_class[hit])
    expect = np.where((o >= 1) & (o <= 30), 1, 0)[:, None] * fixed.nn3.V[:, np.clip(o - 1, 0, 29)].T
    np.testing.assert_array_equal(pre, expect)
    np.testing.assert_array_equal(d.action[~hit], ref.action[~hit])


def test_parity_is_even_over_the_word_and_its_bit():
    for w in (0, 1, 0b1011, (1 << 113) | 5):
        assert (bin(w).count("1") + MEM.parity(w)) % 2 == 0


@pytest.mark.parametrize(
    ("call", "exc", "msg"),
    [
        (lambda img: img.read("famnn3.w", 0), KeyError, None),
        (lambda img: img.read("famnn1.w", 16), ValueError, "memory famnn1.w address must lie in [0, 15], not 16"),
        (lambda img: img.flip("nn3.u", 0, 85), ValueError, "memory nn3.u bit must lie in [0, 84], not 85"),
        (
            lambda img: img.write("famnn1.label", 0, 8),
            ValueError,
            "memory famnn1.label words are 3 bits; 8 does not fit",
        ),
    ],
)
def test_bad_addresses_are_refused(fixed, call, exc, msg):
    with pytest.raises(exc) as e:
        call(MEM.image(fixed))
    if msg:
        assert str(e.value) == msg


def test_a_model_larger_than_the_capacity_is_refused(fixed):
    with pytest.raises(ValueError) as e:
        MEM.image(fixed, capacity=(4, 64))
    assert str(e.value) == f"famnn1 has {fixed.famnn1.n_categories} categories, more than its capacity 4"


# -- parity (famnn verilog --parity) ------------------------------------------------------------


def test_a_parity_core_has_one_more_bit_in_every_word_it_writes_and_none_in_nn3():
    spec = FixedSpec()
    plain, prot = MEM.layouts(spec), MEM.layouts(spec, parity=True)
    for name in plain:
        extra = 1 if name in MEM.PROTECTED else 0
        assert prot[name].width == plain[name].width + extra
    assert prot["famnn1.w"].fields[-1] == MEM.Field("parity", plain["famnn1.w"].width, 1)
    assert MEM.PROTECTED == (
        "famnn1.w", "famnn1.label", "famnn1.theta", "famnn2.w", "famnn2.label", "famnn2.theta",
    )  # fmt: skip
    with pytest.raises(TypeError) as e:
        MEM.layouts(spec, parity=1)
    assert str(e.value) == "memory parity must be a bool, not 1"


def test_a_parity_image_passes_every_check_and_decodes_into_the_same_model(fixed, nav_codes):
    img = MEM.image(fixed, parity=True)
    assert img.parity and not MEM.image(fixed).parity
    assert not img.parity_error() and all(v == [] for v in img.failing().values())
    assert set(img.failing()) == set(MEM.PROTECTED)
    for name in MEM.PROTECTED:  # even parity over the whole word, parity bit included
        assert all(MEM.parity(w) == 0 for w in img.words[name])
    back = img.fixed()
    assert back.famnn1.excluded_ is None and back.famnn2.excluded_ is None
    XT, XO = nav_codes
    noise = np.ones((len(XT), 5), dtype=np.int64)
    got, want = back.decide_codes(XT, XO, noise), fixed.decide_codes(XT, XO, noise)
    for f in dataclasses.fields(want):
        np.testing.assert_array_equal(getattr(got, f.name), getattr(want, f.name))
    # Every bit of a protected word is one more than without parity: the parity bits.
    extra = sum(img.live(n) for n in MEM.PROTECTED)
    assert len(img.bits()) == len(MEM.image(fixed).bits()) + extra


@pytest.mark.parametrize(
    ("memory", "address", "bit"),
    [("famnn1.w", 2, 0), ("famnn1.w", 2, 110), ("famnn2.label", 5, 4), ("famnn2.label", 5, 5), ("famnn1.theta", 0, 3)],
)
def test_every_single_flip_of_a_protected_word_is_detected(fixed, memory, address, bit):
    img = MEM.image(fixed, parity=True).flip(memory, address, bit)
    assert img.parity_error() and img.failing()[memory] == [address]
    net = memory.split(".")[0]
    back = img.fixed()
    if memory.endswith(".theta"):  # used as read, only marked
        assert getattr(back, net).excluded_ is None
    else:
        assert np.flatnonzero(getattr(back, net).excluded_).tolist() == [address]
    # A second flip in the same word is silent: parity sees odd counts only.
    other = 1 if bit == 0 else 0
    assert not img.flip(memory, address, other).parity_error()


def test_nn3_flips_are_silent_in_a_parity_image(fixed):
    img = MEM.image(fixed, parity=True).flip("nn3.v", 3, 7)
    assert not img.parity_error() and img.fixed().famnn2.excluded_ is None


def test_an_excluded_category_takes_no_part_in_the_choice(fixed, nav_codes):
    XT, _ = nav_codes
    net = fixed.famnn1
    full = net.explain(XT)
    j = int(np.bincount(full.category).argmax())  # the most frequent winner
    img = MEM.image(fixed, parity=True).flip("famnn1.w", j, 0)
    got = img.fixed().famnn1.explain(XT)
    # Against the model with category j deleted (indices above j shift down by one).
    ref = img.fixed().famnn1
    ref.excluded_ = None
    keep = np.delete(np.arange(net.n_categories), j)
    ref.weights_, ref.labels_, ref.norms_ = ref.weights_[keep], ref.labels_[keep], None  # the others' norms are sums
    want = ref.explain(XT)
    np.testing.assert_array_equal(got.labels, want.labels)
    np.testing.assert_array_equal(got.category, keep[want.category])
    np.testing.assert_array_equal(got.unfamiliar, want.unfamiliar)
    assert (got.category != j).all() and (full.category == j).any()
    slow = img.fixed().famnn1.explain(XT, reference=True)  # the numpy search agrees
    np.testing.assert_array_equal(slow.category, got.category)
    np.testing.assert_array_equal(slow.unfamiliar, got.unfamiliar)
    # The image of that model writes the failing word again: it round-trips.
    again = MEM.image(img.fixed(), parity=True)
    assert again.words == img.words


def test_with_every_category_excluded_a_classifier_answers_as_an_empty_one(fixed, nav_codes):
    XT, _ = nav_codes
    img = MEM.image(fixed, parity=True)
    for j in range(img.count["famnn1"]):
        img = img.flip("famnn1.label", j, 0)
    p = img.fixed().famnn1.explain(XT)
    assert (p.labels == 0).all() and (p.category == 0).all() and p.unfamiliar.all()


def test_learning_refuses_while_categories_are_excluded(fixed, nav_codes):
    XT, _ = nav_codes
    net = MEM.image(fixed, parity=True).flip("famnn1.w", 0, 1).fixed().famnn1
    with pytest.raises(ValueError) as e:
        net.partial_fit(XT[:2], np.array([1, 1]))
    assert str(e.value) == (
        "IntSFAM cannot learn while categories are excluded by a parity error (excluded_ is set): "
        "learning with a failed word is not modelled"
    )


def test_an_exclusion_mask_of_the_wrong_shape_is_refused(fixed, nav_codes):
    XT, _ = nav_codes
    net = MEM.image(fixed, parity=True).flip("famnn1.w", 0, 1).fixed().famnn1
    net.excluded_ = np.array([True, False])
    with pytest.raises(ValueError) as e:
        net.explain(XT[:2])
    assert str(e.value) == f"IntSFAM excluded_ must be ({net.n_categories},) bools, not shape (2,)"
