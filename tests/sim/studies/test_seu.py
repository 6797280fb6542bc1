"""famnn seu-map: the exact shortcut against brute force, the fault-free recording, the bits, the command."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from famnn.model.fixed import FixedController
from famnn.model.memory import image
from famnn.model.training import fixed_model_for
from famnn.sim.cli import main
from famnn.sim.motion import COLLISION, OUTCOMES
from famnn.sim.run import make_controllers, run_world
from famnn.sim.studies.evaluate import OUTCOME_NAMES, random_worlds
from famnn.sim.studies.jobs import Cluster
from famnn.sim.studies.seu import (
    DECISION_FIELDS,
    Answers,
    ResumedBatch,
    Stack,
    Upset,
    entries,
    full_run,
    lfsr_bank,
    record_fault_free,
    resimulate,
    screen,
    seu_bits,
    seu_map,
    shared_for,
    upset,
)

N_WORLDS = 4

# Flips that change some world's outcome over the first four random worlds of the default model
# (a norm MSB, label bits, an NN3 entry), and a spread of others: LSBs, a threshold, a label MSB.
CHOSEN = [
    ("famnn1.w", 1, 112),
    ("famnn1.label", 3, 1),
    ("famnn1.label", 3, 2),
    ("famnn2.w", 8, 112),
    ("famnn2.label", 10, 0),
    ("nn3.u", 0, 84),
    ("nn3.u", 0, 15),
    ("famnn1.w", 0, 0),
    ("famnn2.w", 5, 57),
    ("famnn1.theta", 0, 0),
    ("famnn2.theta", 0, 5),
    ("nn3.v", 3, 20),
]


@pytest.fixture(scope="module")
def setup(model):
    fixed = fixed_model_for(model, source="quantised")
    img = image(fixed)
    scenarios = [sc for sc, _ in random_worlds(model.world_params(), range(N_WORLDS), cluster=Cluster.here())]
    rec = record_fault_free(fixed, scenarios, range(N_WORLDS))
    return fixed, img, scenarios, rec, shared_for(fixed, img, scenarios, rec)


@pytest.fixture(scope="module")
def flips(setup):
    """The chosen flips and a seeded sample of 12 others."""
    img = setup[1]
    return CHOSEN + seu_bits(img, sample=12, seed=3)


@pytest.fixture(scope="module")
def brute(setup, flips):
    """Brute force: each flip's upset model decides every recorded row and runs every world again."""
    return full_run(setup[4], flips)


@pytest.fixture(scope="module")
def brute_status(brute):
    """(flips, worlds) final statuses of the brute force."""
    return np.array([b["status"] for b in brute])


def test_the_chosen_flips_exist_and_some_change_an_outcome(setup, flips, brute_status):
    """So that the shortcut's tests below re-simulate real divergences and collisions, in every memory."""
    img, rec, sh = setup[1], setup[3], setup[4]
    bits = set(img.bits())
    assert all(f in bits for f in CHOSEN)
    assert {f[0] for f in flips} == set(img.layouts)  # every memory
    changed = [w for s in screen(sh, CHOSEN) for w in s["worlds"]]
    assert changed  # some decisions differ ...
    assert (brute_status[: len(CHOSEN)] != rec.outcome[None]).any()  # ... and some outcomes do ...
    new = (brute_status == COLLISION) & (rec.outcome[None] != COLLISION)
    assert new.any(axis=1).sum() >= 3  # ... and some flips add a collision


def test_the_fault_free_batch_is_the_single_fixed_run_of_each_world(model, setup):
    _, _, scenarios, rec, _ = setup
    for k, sc in enumerate(scenarios):
        r = run_world(sc.world(make_controllers(model, n=1, seed=k, backend="fixed")), record=False)
        assert OUTCOMES[int(rec.outcome[k])] == r.outcomes[0]
        assert rec.steps_taken[k] == r.steps[0]


def test_an_upset_changes_no_decision_outside_its_rows(setup, flips):
    """Upset.rows is a superset of the rows whose decision changes; Upset.decide equals the upset model."""
    fixed, img, _, rec, sh = setup
    a = sh.answers
    for flip in flips:
        u = Upset(img, flip)
        whole = upset(img, flip).decide_codes(rec.xt, rec.xo, rec.noise)
        rows = u.rows(a)
        assert np.array_equal(whole.action[~rows], a.d.action[~rows]), flip
        idx, d = u.decide(a)
        if d is not None:
            for name in DECISION_FIELDS:
                assert np.array_equal(getattr(d, name), getattr(whole, name)[idx]), (flip, name)


def test_a_stack_decides_each_row_as_its_own_upset_model(setup, flips):
    """Stack: every recorded row, each given to one flip, decided at once as that flip's upset model decides it."""
    fixed, img, _, rec, _ = setup
    upsets = [Upset(img, f) for f in flips]
    g = np.random.default_rng(0).integers(0, len(flips), size=len(rec.action))
    d = Stack(fixed, upsets).decide_codes(rec.xt, rec.xo, rec.noise, g)
    assert {u.net + "." + u.kind for u in upsets} == set(img.layouts)
    changed = 0
    for k, f in enumerate(flips):
        rows = np.flatnonzero(g == k)
        whole = upset(img, f).decide_codes(rec.xt[rows], rec.xo[rows], rec.noise[rows])
        for name in DECISION_FIELDS:
            assert np.array_equal(getattr(d, name)[rows], getattr(whole, name)), (f, name)
        changed += int(np.sum(whole.action != rec.action[rows]))
    assert changed > 0  # some rows decide otherwise under their flip


def test_a_stack_of_one_upset_decides_every_row_as_the_upset_model(setup, flips):
    """Each of the chosen flips and 200 sampled ones alone on every recorded row: its upset model's decision."""
    fixed, img, _, rec, _ = setup
    all_rows = np.zeros(len(rec.action), dtype=np.int64)
    changed = set()
    for f in flips + seu_bits(img, sample=200, seed=11):
        d = Stack(fixed, [Upset(img, f)]).decide_codes(rec.xt, rec.xo, rec.noise, all_rows)
        whole = upset(img, f).decide_codes(rec.xt, rec.xo, rec.noise)
        for name in DECISION_FIELDS:
            assert np.array_equal(getattr(d, name), getattr(whole, name)), (f, name)
        if (whole.action != rec.action).any():
            changed.add(f[0])
    assert changed >= {"famnn1.w", "famnn1.label", "famnn2.w", "famnn2.label", "nn3.u", "nn3.v"}


def test_a_resumed_batch_follows_the_fault_free_run_from_any_recorded_row(setup):
    """ResumedBatch with the fault-free model, each world resumed at a random one of its rows: the same ends."""
    fixed, _, scenarios, rec, _ = setup
    rng = np.random.default_rng(1)
    rows = np.array([rng.choice(np.flatnonzero(rec.world == w)) for w in range(N_WORLDS)])
    assert (rec.step[rows] > 0).any() and any(len(sc.obstacles.osc_speed) for sc in scenarios)
    bank = lfsr_bank(fixed.spec, range(N_WORLDS))
    b = ResumedBatch(rec, scenarios, rows, FixedController(fixed, noise=bank), noise=bank)
    b.run()
    assert np.array_equal(b.status, rec.outcome) and np.array_equal(b.steps_taken, rec.steps_taken)


def test_the_recorded_answers_are_the_fault_free_decisions(setup):
    fixed, _, _, rec, _ = setup
    a = Answers.of(fixed, rec.xt, rec.xo, rec.noise)
    assert np.array_equal(a.d.action, rec.action)
    assert np.array_equal(a.d.action, fixed.decide_codes(rec.xt, rec.xo, rec.noise).action)


def test_the_shortcut_equals_brute_force(setup, flips, brute_status):
    """Screening + re-simulation of the worlds that diverge gives every world's outcome of a full run."""
    _, _, _, rec, sh = setup
    screened = screen(sh, flips)
    pairs = [(f, w, r) for f, s in zip(flips, screened) for w, r in zip(s["worlds"], s["first"])]
    status = np.repeat(rec.outcome[None], len(flips), axis=0)
    for (f, w, _), s in zip(pairs, resimulate(sh, pairs)):
        status[flips.index(f), w] = s
    assert np.array_equal(status, brute_status)
    assert 0 < len(pairs) < len(flips) * N_WORLDS  # the shortcut skipped some worlds, and re-ran some
    assert (rec.step[[r for _, _, r in pairs]] > 0).any()  # and resumed some after their first step


def test_every_field_of_every_entry_equals_brute_force(setup, flips, brute):
    """The map's entries from the shortcut (screen, resume from the first changed decision) and from brute force."""
    _, img, _, rec, sh = setup
    screened = screen(sh, flips)
    assert [(s["worlds"], s["first"]) for s in screened] == [(b["worlds"], b["first"]) for b in brute]
    pairs = [(f, w, r) for f, s in zip(flips, screened) for w, r in zip(s["worlds"], s["first"])]
    status = np.repeat(rec.outcome[None], len(flips), axis=0)
    for (f, w, _), s in zip(pairs, resimulate(sh, pairs)):
        status[flips.index(f), w] = s
    fast = entries(img, flips, screened, status, rec.outcome)
    slow = entries(img, flips, brute, [b["status"] for b in brute], rec.outcome)
    assert fast == slow and sum(e["new_collisions"] for e in fast) >= 3


def test_the_map_is_the_same_with_and_without_the_shortcut(model):
    kw = dict(n_worlds=2, sample=12, seed=7, progress=False, cluster=Cluster.here())
    fast, slow = seu_map(model, **kw), seu_map(model, shortcut=False, **kw)
    assert fast["bits"] == slow["bits"] and fast["collision_bits"] == slow["collision_bits"]
    assert any(r["disagreement"] > 0 for r in fast["bits"])


def test_the_map_is_the_same_in_this_process_and_on_a_local_cluster(model):
    kw = dict(n_worlds=2, sample=8, seed=5, progress=False)
    here = seu_map(model, cluster=Cluster.here(), **kw)
    local = seu_map(model, cluster=Cluster(workers=2), **kw)
    assert here["bits"] == local["bits"]
    assert here["summary"] == local["summary"] and here["collision_bits"] == local["collision_bits"]
    assert len(here["bits"]) == 8 and here["bits_in_memories"] == len(image(fixed_model_for(model)).bits())
    for r in here["bits"]:
        assert 0 <= r["disagreement"] <= 1 and abs(sum(r[o] for o in OUTCOME_NAMES) - 1) < 1e-12


def test_the_bits_are_every_bit_of_the_image_or_a_seeded_sample(setup):
    img = setup[1]
    assert seu_bits(img) == img.bits()
    s = seu_bits(img, sample=30, seed=1)
    assert s == seu_bits(img, sample=30, seed=1) and s != seu_bits(img, sample=30, seed=2)
    order = {b: i for i, b in enumerate(img.bits())}
    assert [order[b] for b in s] == sorted(order[b] for b in s) and len(set(s)) == 30


@pytest.mark.parametrize(
    "kw, error, message",
    [
        ({"sample": 0}, ValueError, "seu_map sample must lie in [1, {total}] (the bits of the memories), not 0"),
        (
            {"sample": 10**6},
            ValueError,
            "seu_map sample must lie in [1, {total}] (the bits of the memories), not 1000000",
        ),
        ({"sample": 2.0}, TypeError, "seu_map sample must be a positive integer or None, not 2.0"),
        ({"sample": 5, "seed": "a"}, TypeError, "seu_map seed must be an integer, not 'a'"),
    ],
)
def test_seu_bits_refuses_a_bad_sample(setup, kw, error, message):
    img = setup[1]
    with pytest.raises(error) as e:
        seu_bits(img, **kw)
    assert str(e.value) == message.format(total=len(img.bits()))


@pytest.mark.parametrize("n_worlds, error", [(0, ValueError), (True, TypeError), (2.5, TypeError)])
def test_seu_map_refuses_a_bad_world_count(model, n_worlds, error):
    with pytest.raises(error) as e:
        seu_map(model, n_worlds=n_worlds, sample=1, cluster=Cluster.here())
    assert str(e.value) == f"seu_map n_worlds must be a positive integer, not {n_worlds!r}"


def test_the_command_writes_the_map_the_table_the_list_and_the_figure(model_dir, tmp_path):
    out = tmp_path / "seu"
    args = ["seu-map", "--model", str(model_dir), "--out", str(out), "--worlds", "3", "--sample", "25"]
    r = CliRunner().invoke(main, [*args, "--seed", "2", "--workers", "1"])
    assert r.exit_code == 0, r.output
    report = json.loads((out / "seu_map.json").read_text())
    assert len(report["bits"]) == 25 and report["sample"] == 25 and report["seed"] == 2
    for key in ("memory", "address", "bit", "reached", "collision", "disagreement", "new_collisions"):
        assert key in report["bits"][0]
    assert "single-bit upsets of" in r.output and (out / "seu_map.txt").read_text() in r.output + "\n"
    lines = (out / "seu_collisions.txt").read_text().splitlines()
    assert lines[0] == "memory address bit field field_bit collision new_collisions"
    assert len(lines) == 1 + len(report["collision_bits"])
    assert (out / "seu_map.png").stat().st_size > 10_000


def test_the_command_refuses_a_sample_larger_than_the_memories(model_dir, tmp_path):
    r = CliRunner().invoke(main, ["seu-map", "--model", str(model_dir), "--out", str(tmp_path), "--sample", "99999"])
    assert r.exit_code == 2 and "seu_map sample must lie in [1, " in r.output
