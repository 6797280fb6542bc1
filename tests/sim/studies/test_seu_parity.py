"""famnn seu-map --parity: detected and silent flips, the exclusion of a failing category in the
shortcut (Upset, Stack) against the upset model and brute force, the map and the command."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from famnn.model.memory import PROTECTED, image
from famnn.model.training import fixed_model_for
from famnn.sim.cli import main
from famnn.sim.studies.evaluate import random_worlds
from famnn.sim.studies.jobs import Campaign, Cluster
from famnn.sim.studies.seu import (
    DECISION_FIELDS,
    UNPROTECTED_FIELDS,
    Stack,
    Upset,
    _flips,
    effects,
    entries,
    full_run,
    record_fault_free,
    resimulate,
    screen,
    seu_bits,
    seu_map,
    seu_table,
    shared_for,
    upset,
)
from tests.sim.studies.test_seu import CHOSEN

N_WORLDS = 4


@pytest.fixture(scope="module")
def setup(model):
    fixed = fixed_model_for(model, source="quantised")
    img = image(fixed, parity=True)
    scenarios = [sc for sc, _ in random_worlds(model.world_params(), range(N_WORLDS), cluster=Cluster.here())]
    rec = record_fault_free(fixed, scenarios, range(N_WORLDS))
    return fixed, img, scenarios, rec, shared_for(fixed, img, scenarios, rec)


@pytest.fixture(scope="module")
def flips(setup):
    """The plain map's chosen flips, the parity bit of some words, and a seeded sample."""
    img = setup[1]
    par = [
        (m, a, img.layouts[m].field("parity").lsb)
        for m, a in (("famnn1.w", 1), ("famnn2.label", 10), ("famnn2.theta", 0))
    ]
    return CHOSEN + par + seu_bits(img, sample=12, seed=3)


def test_every_flip_of_a_protected_word_is_detected_and_every_nn3_flip_is_silent(setup, flips):
    img = setup[1]
    for f in flips + seu_bits(img, sample=200, seed=5):
        u = Upset(img, f)
        assert u.detected == (f[0] in PROTECTED), f
        assert u.excluded == (f[0] in PROTECTED and not f[0].endswith(".theta")), f


def test_a_stack_decides_each_row_as_its_own_upset_model_with_parity(setup, flips):
    fixed, img, _, rec, sh = setup
    upsets = [Upset(img, f) for f in flips]
    g = np.random.default_rng(0).integers(0, len(flips), size=len(rec.action))
    d = Stack(fixed, upsets).decide_codes(rec.xt, rec.xo, rec.noise, g)
    changed = 0
    for k, (f, u) in enumerate(zip(flips, upsets)):
        rows = np.flatnonzero(g == k)
        whole = upset(img, f).decide_codes(rec.xt[rows], rec.xo[rows], rec.noise[rows])
        for name in DECISION_FIELDS:
            assert np.array_equal(getattr(d, name)[rows], getattr(whole, name)), (f, name)
        changed += int(np.sum(whole.action != rec.action[rows])) * u.excluded
        # Upset.rows is a superset of the rows an exclusion changes; decide equals the upset model.
        full = upset(img, f).decide_codes(rec.xt, rec.xo, rec.noise)
        rows_u = u.rows(sh.answers)
        assert np.array_equal(full.action[~rows_u], sh.answers.d.action[~rows_u]), f
    assert changed > 0  # some exclusion changes some decision


def test_the_shortcut_equals_brute_force_with_parity(setup, flips):
    _, img, _, rec, sh = setup
    brute = full_run(sh, flips)
    screened = screen(sh, flips)
    pairs = [(f, w, r) for f, s in zip(flips, screened) for w, r in zip(s["worlds"], s["first"])]
    status = np.repeat(rec.outcome[None], len(flips), axis=0)
    for (f, w, _), s in zip(pairs, resimulate(sh, pairs)):
        status[flips.index(f), w] = s
    fast = entries(img, flips, screened, status, rec.outcome)
    slow = entries(img, flips, brute, [b["status"] for b in brute], rec.outcome)
    assert fast == slow
    assert [e["detected"] for e in fast] == [f[0] in PROTECTED for f in flips]


def test_the_parity_map_counts_detected_and_silent_flips_and_compares_with_no_parity(model):
    kw = dict(n_worlds=2, sample=40, seed=7, progress=False, cluster=Cluster.here())
    r = seu_map(model, parity=True, **kw)
    assert r["parity"] is True and "parity" not in seu_map(
        model, sample=3, n_worlds=1, progress=False, cluster=Cluster.here()
    )
    img = image(fixed_model_for(model), parity=True)
    assert r["bits_in_memories"] == len(img.bits())
    assert r["memories"]["famnn1.w"]["fields"][-1][0] == "parity"
    for e in r["bits"]:
        assert e["detected"] == (e["memory"] in PROTECTED)
        is_parity_bit = e["field"] == "parity"
        assert (e["unprotected"] is None) == is_parity_bit
        if e["memory"].startswith("nn3") or e["memory"].endswith(".theta"):
            if not is_parity_bit:  # the same model with and without parity: the same figures
                assert e["unprotected"] == {k: e[k] for k in UNPROTECTED_FIELDS}
    p = r["protection"]
    assert p["all"]["detected"] + p["all"]["silent"] == p["all"]["bits"] == 40
    assert p["all"]["detected"] == sum(e["memory"] in PROTECTED for e in r["bits"])
    assert p["all"]["data_bits"] + p["all"]["parity_bits"] == 40
    for mem, v in p.items():
        if mem.startswith("nn3"):
            assert v["detected"] == 0 and v["with_parity"] == v["without_parity"]
    assert "with parity (famnn verilog --parity)" in seu_table(r)


def test_seu_map_refuses_a_bad_parity(model):
    with pytest.raises(TypeError) as e:
        seu_map(model, n_worlds=1, sample=1, parity="yes", cluster=Cluster.here())
    assert str(e.value) == "seu_map parity must be a bool, not 'yes'"


def test_the_command_maps_with_parity(model_dir, tmp_path):
    out = tmp_path / "seu"
    args = ["seu-map", "--model", str(model_dir), "--out", str(out), "--worlds", "2", "--sample", "20"]
    r = CliRunner().invoke(main, [*args, "--seed", "4", "--workers", "1", "--parity"])
    assert r.exit_code == 0, r.output
    report = json.loads((out / "seu_map.json").read_text())
    assert report["parity"] and all("detected" in e for e in report["bits"])
    assert "with parity (famnn verilog --parity)" in r.output
    assert (out / "seu_map.png").stat().st_size > 10_000


def test_flips_of_one_word_that_exclude_its_category_are_measured_once_and_equal(setup):
    """effects groups a category's detected flips (any bit of its weight or label word); the map's
    entries are the same grouped as measured one by one."""
    _, img, _, rec, sh = setup
    bits = [("famnn1.w", 1, b) for b in (0, 57, 112, 114)] + [("famnn1.label", 1, 0), ("famnn1.label", 1, 3)]
    bits += [("famnn2.w", 8, 112), ("famnn2.label", 8, 2), ("famnn1.theta", 0, 2), ("nn3.u", 0, 84)]
    same = effects(img, bits)
    assert same == [0, 0, 0, 0, 0, 0, 6, 6, 8, 9]
    assert effects(image(setup[0]), bits) == list(range(len(bits)))  # without parity, each its own
    with Campaign(Cluster.here()) as c:
        grouped = _flips(c, sh, bits, {}, shortcut=True, progress=False)
        alone = _flips(c, sh, bits, {}, shortcut=True, progress=False, group=False)
    assert len(grouped[2]) < len(alone[2])  # fewer pairs simulated
    a = entries(img, bits, grouped[0], grouped[1], rec.outcome)
    b = entries(img, bits, alone[0], alone[1], rec.outcome)
    assert a == b and any(e["outcomes_changed"] for e in a)
