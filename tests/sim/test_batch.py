"""Batched worlds follow exactly the trajectories of the same worlds run one by one."""

import dataclasses
import json

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

from famnn.model.noise import LFSRNoise
from famnn.sim import scenario as SC
from famnn.sim.batch import (
    TAIL_SHARE,
    BatchWorld,
    LFSRBank,
    ReferenceBatchWorld,
    ReferenceLFSRBank,
    SplitBatch,
    famnn_batch,
)
from famnn.sim.cli import main
from famnn.sim.randomworld import random_world
from famnn.sim.run import TRACE_COLUMNS, make_controllers, run_world


def test_lfsr_bank_equals_one_lfsr_per_world():
    seeds = [1, 0xACE1, 0xFFFF, 12345]
    bank = LFSRBank(seeds, bits=8)
    one = [LFSRNoise(seed=s, bits=8) for s in seeds]
    for step in range(30):
        idx = [k for k in range(4) if (k + step) % 3]  # some worlds sit a step out
        bank.select(idx)
        got = bank.draw_ints(len(idx))
        np.testing.assert_array_equal(got, np.vstack([one[k].draw_ints(1) for k in idx]))
    with pytest.raises(ValueError, match="selected"):
        bank.draw_ints(1)


@pytest.mark.parametrize("bits", [1, 5, 8, 12, 16])
def test_the_compiled_bank_draws_every_state_as_the_reference_bank(bits):
    """The table leap (leap_tables, two look-ups per value) against the parities, from all 65,535 states."""
    states = np.arange(1, 1 << 16)
    a, b = LFSRBank(states, bits=bits), ReferenceLFSRBank(states, bits=bits)
    for _ in range(2):  # the states after one decision are all the states again, in another order
        np.testing.assert_array_equal(a.draw_ints(len(states)), b.draw_ints(len(states)))
        np.testing.assert_array_equal(a.state, b.state)
    one = LFSRNoise(seed=0xACE1, bits=bits)
    c = LFSRBank([0xACE1], bits=bits)
    for _ in range(20):
        np.testing.assert_array_equal(c.draw_ints(1), one.draw_ints(1))


def test_batch_equals_single_runs(model):
    params = model.world_params()
    scs = [random_world(k, params=params)[0] for k in range(16)]
    singles = [
        run_world(sc.world(make_controllers(model, n=1, seed=k, noise="lfsr")), record=False)
        for k, sc in enumerate(scs)
    ]
    b = famnn_batch(model, scs, range(16))
    steps = b.run()
    assert steps == sum(int(r.steps[0]) for r in singles)
    assert b.outcomes() == [r.outcomes[0] for r in singles]
    np.testing.assert_array_equal(b.steps_taken, [r.steps[0] for r in singles])
    np.testing.assert_array_equal(b.path_length, [r.path_length[0] for r in singles])  # to the last bit


def test_batch_refuses_mixed_worlds(model):
    sc = SC.load("vehicles", base=model.world_params())
    with pytest.raises(ValueError, match="one vehicle"):
        BatchWorld([sc], controller=None)
    with pytest.raises(ValueError, match="at least one"):
        BatchWorld([], controller=None)


def test_bench_quick_writes_a_report(model, tmp_path):
    d = tmp_path / "m"
    model.save(d)
    r = CliRunner().invoke(
        main, ["bench", "--model", str(d), "--out", str(tmp_path / "b"), "--quick", "--repeats", "1"]
    )
    assert r.exit_code == 0, r.output
    rep = json.loads((tmp_path / "b" / "bench_report.json").read_text())
    v = rep["vehicle_steps_per_s"]
    # Figures are measurements, never asserted against each other (a shared machine is noisy).
    assert v["single"]["units"] > 0 and v["single"]["per_s"] > 0
    assert v["batched"]["worlds"] == 100 and v["batched"]["steps"] == 20
    assert 0 < v["batched"]["units"] <= 100 * 20  # vehicle-steps of the worlds still active
    assert rep["random_world_benchmark"]["worlds"] == 50
    assert {h["simulator"] for h in rep["hardware_simulation"]["runs"]} == {"amaranth"}
    assert rep["hardware_simulation"]["native"] is None  # built and timed only by the full bench
    for key in ("famnn1", "famnn2"):  # artlib, the [bench] extra, is installed by make venv
        ratios = rep["sfam_vs_artlib"][key]
        assert ratios["fit_ratio"] == min(v for k, v in ratios["cells"].items() if k.endswith(".fit")) > 0
        assert set(ratios["cells"]) == {
            f"{key}_paper.{kind}.{op}" for kind in ("float", "int") for op in ("fit", "predict")
        }
    assert rep["command"] == "famnn bench --model M --out D --repeats 1 --quick"
    assert "batched / single" in (tmp_path / "b" / "bench_report.txt").read_text()


# -- the compiled path against the numpy reference ----------------------------------------------

FIELDS = ("pos", "heading", "status", "steps_taken", "path_length", "blocked_run")


def test_compiled_and_reference_batches_agree_at_every_step(model):
    """famnn_batch against famnn_batch(reference=True): every state array, after every step, to the last bit."""
    params = model.world_params()
    scs = [random_world(k, params=params)[0] for k in range(24)]
    a, b = famnn_batch(model, scs, range(24)), famnn_batch(model, scs, range(24), reference=True)
    assert isinstance(b, ReferenceBatchWorld) and isinstance(b.noise, ReferenceLFSRBank)
    while True:
        act = a.step()
        np.testing.assert_array_equal(act, b.step())
        for f in FIELDS:
            np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
        np.testing.assert_array_equal(a.noise.state, b.noise.state)
        if len(act) == 0:
            break
    assert set(a.outcomes()) >= {"reached"}


def test_fixed_backend_batch_equals_fixed_single_runs(model):
    params = model.world_params()
    scs = [random_world(k, params=params)[0] for k in range(6)]
    singles = [
        run_world(sc.world(make_controllers(model, n=1, seed=k, backend="fixed")), record=False)
        for k, sc in enumerate(scs)
    ]
    b = famnn_batch(model, scs, range(6), backend="fixed")
    b.run()
    assert b.outcomes() == [r.outcomes[0] for r in singles]
    np.testing.assert_array_equal(b.path_length, [r.path_length[0] for r in singles])


def test_worlds_split_over_threads_follow_the_same_trajectories(model):
    params = model.world_params()
    scs = [random_world(k, params=params)[0] for k in range(9)]
    one = famnn_batch(model, scs, range(9))
    two = famnn_batch(model, scs, range(9), threads=2)
    assert isinstance(two, SplitBatch) and [p.n_worlds for p in two.parts] == [5, 4] and two.n_worlds == 9
    # interleaved: part 0 has worlds 0, 2, .., 8 and part 1 worlds 1, 3, .., 7 (alike loads as worlds finish)
    assert [w.tolist() for w in two.worlds] == [[0, 2, 4, 6, 8], [1, 3, 5, 7]]
    assert [p.target.tolist() for p in two.parts] == [one.target[0::2].tolist(), one.target[1::2].tolist()]
    assert two.run() == one.run()
    assert two.outcomes() == one.outcomes()
    np.testing.assert_array_equal(two.steps_taken, one.steps_taken)
    np.testing.assert_array_equal(two.path_length, one.path_length)
    np.testing.assert_array_equal(two.status, one.status)


def test_a_split_batch_puts_every_world_back_in_its_place(model):
    params = model.world_params()
    scs = [random_world(k, params=params)[0] for k in range(7)]
    one = famnn_batch(model, scs, range(7))
    three = famnn_batch(model, scs, range(7), threads=3)
    assert [w.tolist() for w in three.worlds] == [[0, 3, 6], [1, 4], [2, 5]]
    assert three.run(steps=40) == one.run(steps=40)
    for name in ("status", "steps_taken", "path_length"):
        np.testing.assert_array_equal(getattr(three, name), getattr(one, name))
    assert three.outcomes() == one.outcomes()
    consecutive = SplitBatch(three.parts)  # without worlds: the parts' worlds one after the other
    assert [w.tolist() for w in consecutive.worlds] == [[0, 1, 2], [3, 4], [5, 6]]
    with pytest.raises(ValueError, match=r"^SplitBatch worlds must name every world of the batch once$"):
        SplitBatch(three.parts, [[0, 3, 6], [1, 4], [2, 2]])
    with pytest.raises(ValueError, match=r"^SplitBatch worlds must give one index per world of each part$"):
        SplitBatch(three.parts, [[0, 3], [1, 4, 6], [2, 5]])


def test_famnn_batch_checks_its_parameters(model):
    sc = [random_world(0, params=model.world_params())[0]]
    with pytest.raises(ValueError, match=r"^famnn_batch threads must be a positive integer, not 0$"):
        famnn_batch(model, sc, [0], threads=0)
    with pytest.raises(ValueError, match=r"^famnn_batch threads must be a positive integer, not True$"):
        famnn_batch(model, sc, [0], threads=True)
    with pytest.raises(TypeError, match=r"^famnn_batch reference must be a bool, not 1$"):
        famnn_batch(model, sc, [0], reference=1)
    with pytest.raises(ValueError, match=r"^famnn_batch needs one seed per world; got 2 for 1$"):
        famnn_batch(model, sc, [0, 1])


def test_reference_lfsr_bank_equals_the_compiled_bank():
    seeds = [1, 0xACE1, 0xFFFF, 12345, 777]
    a, b = LFSRBank(seeds, bits=8), ReferenceLFSRBank(seeds, bits=8)
    for step in range(40):
        idx = [k for k in range(5) if (k + step) % 4]
        a.select(idx)
        b.select(idx)
        np.testing.assert_array_equal(a.draw_ints(len(idx)), b.draw_ints(len(idx)))
    np.testing.assert_array_equal(a.state, b.state)


def test_oscillators_at_their_turning_points(model):
    """The disc table updated in place equals the reference's gathered discs, at the ends of the sweep too."""
    params = model.world_params()
    scs = [random_world(k, params=params)[0] for k in range(3)]
    a, b = famnn_batch(model, scs, range(3)), famnn_batch(model, scs, range(3), reference=True)
    for w in (a, b):  # a sweep of exactly 2 m at 0.5 m a step: at b after 4 steps, back at a after 8
        w.osc_b = w.osc_a + np.array([2.0, 0.0])
        w.osc_speed = np.full_like(w.osc_speed, 0.5)
        w.osc_phase = np.zeros_like(w.osc_phase)
    idx = np.array([2, 0])
    C = a.circles.shape[1]
    for step in [0, 3, 4, 5, 8, 12, 4, 0]:  # back and forth: the in-place table follows
        got = a.discs(idx, step)
        np.testing.assert_array_equal(got, b.discs(idx, step))
        np.testing.assert_array_equal(got[:, :C], a.circles[idx])
    # at the ends, within a rounding: |b - a| is 2 m only to the last bit
    np.testing.assert_allclose(a.discs(idx, 4)[:, C:, :2], a.osc_b[idx], rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.discs(idx, 8)[:, C:, :2], a.osc_a[idx], rtol=0, atol=1e-12)


def test_compiled_motion_equals_the_reference_under_both_blocked_policies(model):
    """move and settle of BatchWorld (kernels) against ReferenceBatchWorld's numpy, on random decisions."""
    rng = np.random.default_rng(3)
    for policy in ("rotate", "stop"):
        params = dataclasses.replace(model.world_params(), blocked_policy=policy)
        scs = [random_world(k, params=params)[0] for k in range(8)]
        a, b = BatchWorld(scs, controller=None), ReferenceBatchWorld(scs, controller=None)
        for _ in range(60):
            act = a.active()
            if len(act) == 0:
                break
            stop = rng.random(len(act)) < 0.3
            turn = rng.choice([-90.0, -45.0, 0.0, 45.0, 90.0], len(act))
            a.move(act, stop, turn)
            b.move(act, stop, turn)
            gap = rng.uniform(-0.01, 1.0, len(act))
            a.settle(act, gap)
            b.settle(act, gap)
            for f in FIELDS:
                np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
        assert len(set(a.status.tolist())) > 1


# -- the one-call step against the step in parts and the single runs -----------------------------


def _parts(b):
    """The same batch stepped by sense, controller.decide, move and settle (no one-call step)."""
    b.one_call_step = False
    return b


@pytest.mark.parametrize("backend", ["float", "fixed"])
def test_one_call_step_equals_the_step_in_parts_at_every_step(model, backend):
    """BatchWorld.compiled_step against the step in parts: every state array and LFSR state, after every
    step, to the last bit; the fixed quantiser's saturation count too."""
    params = model.world_params()
    scs = [random_world(k, params=params)[0] for k in range(40, 60)]
    a = famnn_batch(model, scs, range(20), backend=backend)
    b = _parts(famnn_batch(model, scs, range(20), backend=backend))
    assert a._step_tables() and not b._step_tables()
    tail = 0  # steps in which the one-call step moved the active worlds' oscillators only
    while True:
        tail += 0 < len(a.active()) * TAIL_SHARE <= a.n_worlds
        act = a.step()
        np.testing.assert_array_equal(act, b.step())
        for f in FIELDS:
            np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
        np.testing.assert_array_equal(a.noise.state, b.noise.state)
        assert a.step_index == b.step_index
        if len(act) == 0:
            break
    assert tail > 10
    every = np.arange(a.n_worlds)  # after the tail's partial tables, every world's discs are asked for again
    np.testing.assert_array_equal(a.discs(every, a.step_index), b.discs(every, b.step_index))
    if backend == "fixed":
        assert a.controller.quantiser.saturated == b.controller.quantiser.saturated
    assert set(a.outcomes()) >= {"reached"}


@pytest.mark.parametrize("backend", ["float", "fixed"])
@pytest.mark.parametrize("name", ["static", "oscillating", "random-7", "random-23"])
def test_one_call_step_follows_the_single_run_trace_step_by_step(model, backend, name):
    """World by world, each compiled step's position, O class and action equal the single run's trace row."""
    params = model.world_params()
    sc = random_world(int(name[7:]), params=params)[0] if name.startswith("random") else SC.load(name, base=params)
    seed = 3
    single = run_world(sc.world(make_controllers(model, n=1, seed=seed, backend=backend, noise="lfsr")))
    o_col, a_col = TRACE_COLUMNS.index("o_class"), TRACE_COLUMNS.index("action")
    b = famnn_batch(model, [sc], [seed], backend=backend)
    for step, row in enumerate(single.rows):
        o_class, action = b.compiled_step(b.active())
        assert (int(o_class[0]), int(action[0])) == (row[o_col], row[a_col]), step
        np.testing.assert_array_equal(b.pos[0], single.paths[0][step + 1], err_msg=str(step))
    assert len(b.active()) == 0
    assert b.outcomes() == single.outcomes and b.steps_taken[0] == single.steps[0]
    assert b.path_length[0] == single.path_length[0]


def test_compiled_step_names_what_it_cannot_run(model, fixed_action):
    sc = random_world(0, params=model.world_params())[0]
    b = BatchWorld([sc], fixed_action(1))
    with pytest.raises(
        ValueError,
        match=r"^BatchWorld compiled_step runs the float and the fixed controller with their own LFSRBank, "
        r"not FixedAction with NoneType$",
    ):
        b.compiled_step(b.active())


@settings(max_examples=8, deadline=None)
@given(worlds=st.lists(st.integers(0, 10**6), min_size=1, max_size=5, unique=True), rotate=st.booleans())
def test_one_call_step_equals_the_parts_on_drawn_worlds(model, worlds, rotate):
    """Drawn random worlds, both blocked policies: the one-call and the in-parts batch end alike, to the bit."""
    params = dataclasses.replace(model.world_params(), blocked_policy="rotate" if rotate else "stop")
    scs = [random_world(k, params=params)[0] for k in worlds]
    a = famnn_batch(model, scs, worlds)
    b = _parts(famnn_batch(model, scs, worlds))
    assert a.run() == b.run()
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
