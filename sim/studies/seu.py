"""Every single-bit upset of the hardware's memories, one at a time (famnn seu-map, docs/robustness.md).

For each bit of :meth:`famnn.model.memory.Image.bits` (every bit a decision reads: the committed
FAMNN1 and FAMNN2 weight words with their stored norms, the labels, the two vigilance thresholds,
the NN3 tables U and V), the memory image of the booted core gets that one bit inverted, is
decoded into the integer model that computes what the upset hardware computes
(:meth:`~famnn.model.memory.Image.fixed`), and drives the batched fixed backend over the first
``N`` random worlds of ``famnn bench-worlds`` (world ``k`` with the LFSR noise of seed ``k``, as
a single fixed run of that world has it).

The shortcut, and why it is exact
---------------------------------
A trajectory depends on the controller only through its decisions: the world moves a vehicle by
its action (a turn, or a stop when the action is 0), and the LFSR advances by one draw per
decision whatever is decided. So:

1. the fault-free batch runs once and records, for every world and step, the decision's inputs
   (the codes X_T and X_O, the noise N_int), its action, and the state of the world before it
   (:func:`record_fault_free`);
2. for each flip, the upset model decides on all those recorded inputs at once
   (:func:`screen`). Where every action of world ``k`` equals the recorded one, world ``k``
   under the upset follows the fault-free trajectory step by step (by induction over the
   steps: the same position gives the same readings, the same codes, the same noise, hence the
   same action) and ends with the fault-free outcome, which is reused as it is;
3. in a world with some differing action, the upset run is the fault-free one up to the first
   (the same induction): it is simulated again with the upset model from the state recorded
   before that decision (:func:`resimulate`, :class:`ResumedBatch`), all of a job's (flip,
   world) pairs in one batch, every step's rows decided by their own upsets in one decision
   (:class:`Stack`).

``tests/sim/studies/test_seu.py`` checks that the shortcut equals brute force (:func:`full_run`,
``shortcut=False``: each upset model decides every recorded row and runs every world from its
start), every field of every entry, for a sample of flips in every memory.

The screening decides through :func:`famnn.model.controller.nav_decision`, the one decision of
the integer model; only the classifier that the flip cannot touch is not asked again: its
answers on the recorded inputs are known (:class:`Recalled`).

Decision disagreement of a flip: the share of the fault-free run's decisions (all vehicle-steps
of the ``N`` worlds) at which the upset model, given the same codes and the same noise, decides
another action. A flip *causes a collision* when some world collides under it that does not
collide without it.
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass

import numpy as np

from famnn.model.controller import NavDecision, gate_obstacles, nav_decision
from famnn.model.core.fixedpoint import Quantiser
from famnn.model.fixed import FixedController, IntPrediction, choice_beats, fixed_decision
from famnn.model.memory import image
from famnn.model.training import fixed_model_for
from famnn.sim.batch import BatchWorld, LFSRBank, fixed_batch
from famnn.sim.motion import COLLISION, OUTCOMES
from famnn.sim.run import first_vehicle_lfsr_states
from famnn.sim.studies.evaluate import OUTCOME_NAMES, random_worlds
from famnn.sim.studies.jobs import Campaign
from famnn.sim.world import oscillator_positions

FLIPS_PER_JOB = 150  # screening: flips per job
PAIRS_PER_JOB = 2000  # re-simulation: (flip, world) pairs per batch


class SelectingBank(LFSRBank):
    """The batch's LFSRs, which also say for which worlds the next draw is (``selected``)."""

    def select(self, idx):
        super().select(idx)
        self.selected = np.asarray(idx)


def lfsr_bank(spec, seeds) -> SelectingBank:
    """One LFSR per world, world ``i`` starting where a single fixed run with seed ``seeds[i]`` starts."""
    states = first_vehicle_lfsr_states(np.asarray(list(seeds), dtype=np.int64))
    return SelectingBank(states, bits=spec.noise_bits)


class Recorder:
    """A controller that passes decisions through and records what each was made of, per step.

    Before each decision it also keeps the LFSR states of the selected worlds (the draw advances them).
    """

    def __init__(self, inner, bank: SelectingBank):
        self.inner, self.bank, self.steps = inner, bank, []

    def decide(self, obs):
        lfsr = self.bank.state[self.bank.selected].copy()
        d = self.inner.decide(obs)
        self.steps.append((self.bank.selected.copy(), d.raw["xt_q"], d.raw["xo_q"], d.raw["noise_int"], d.action, lfsr))
        return d


class RecordingBatch(BatchWorld):
    """A batch that keeps, before every step, the state of each active world's vehicle (``states``)."""

    def __init__(self, scenarios, controller, *, noise):
        super().__init__(scenarios, controller, noise=noise)
        self.states = []

    def step(self):
        act = self.active()
        if len(act):
            self.states.append(
                (
                    act,
                    self.pos[act].copy(),
                    self.heading[act].copy(),
                    self.path_length[act].copy(),
                    self.blocked_run[act].copy(),
                )
            )
        return super().step()


@dataclass(frozen=True)
class Recording:
    """The fault-free run's decisions, one row per vehicle-step: world, step, codes, noise and action.

    With each row, the state its world was in just before that decision (``pos``, ``heading``,
    ``path_length``, ``blocked_run``, the LFSR's ``lfsr``; ``steps_taken`` is ``step``, the
    status active): a run of that world can be resumed from any of its rows (:class:`ResumedBatch`).
    """

    world: np.ndarray
    step: np.ndarray
    xt: np.ndarray
    xo: np.ndarray
    noise: np.ndarray
    action: np.ndarray
    outcome: np.ndarray  # (N,) each world's final status (famnn.sim.motion)
    steps_taken: np.ndarray  # (N,)
    pos: np.ndarray  # (rows, 2)
    heading: np.ndarray
    path_length: np.ndarray
    blocked_run: np.ndarray
    lfsr: np.ndarray


def record_fault_free(fixed, scenarios, seeds) -> Recording:
    """Run the fault-free batch once, recording every decision's inputs, action and the state before it."""
    bank = lfsr_bank(fixed.spec, seeds)
    rec = Recorder(FixedController(fixed, noise=bank), bank)
    world = RecordingBatch(scenarios, rec, noise=bank)
    world.run()
    cat = lambda steps, k: np.concatenate([s[k] for s in steps])  # noqa: E731
    return Recording(
        world=cat(rec.steps, 0),
        step=np.concatenate([np.full(len(s[0]), t) for t, s in enumerate(rec.steps)]),
        xt=cat(rec.steps, 1),
        xo=cat(rec.steps, 2),
        noise=cat(rec.steps, 3),
        action=cat(rec.steps, 4),
        outcome=world.status.copy(),
        steps_taken=world.steps_taken.copy(),
        pos=cat(world.states, 1),
        heading=cat(world.states, 2),
        path_length=cat(world.states, 3),
        blocked_run=cat(world.states, 4),
        lfsr=cat(rec.steps, 5),
    )


class Recalled:
    """A classifier whose answers on the recorded inputs are known: ``explain`` gives them back.

    Only the inputs it was made with are accepted, so it cannot answer for another question.
    """

    def __init__(self, X, prediction):
        self.X, self.prediction = X, prediction

    def explain(self, X):
        if X.shape != self.X.shape or not np.array_equal(X, self.X):
            raise ValueError("Recalled answers only for the inputs it recorded")
        return self.prediction


def take(p: IntPrediction, rows) -> IntPrediction:
    """The rows ``rows`` of a prediction."""
    return IntPrediction(p.labels[rows], p.category[rows], p.S[rows], p.W[rows], p.unfamiliar[rows])


@dataclass(frozen=True)
class Answers:
    """The fault-free model's answers on rows of codes: its decision and both classifiers' predictions.

    ``p1`` is FAMNN1's on every row, ``p2`` FAMNN2's on the rows it is asked about (``todo``: some
    but not every cone blocked), in their order; ``p2_row[i]`` is row ``i``'s place in ``p2``.
    """

    xt: np.ndarray
    xo: np.ndarray
    noise: np.ndarray
    todo: np.ndarray
    p1: IntPrediction
    p2: IntPrediction
    d: NavDecision

    @property
    def p2_row(self) -> np.ndarray:
        return np.cumsum(self.todo) - 1

    @classmethod
    def of(cls, fixed, xt, xo, noise) -> Answers:
        free = xo == fixed.spec.q_max
        todo = gate_obstacles(free) < 0
        p1, p2 = fixed.famnn1.explain(xt), fixed.famnn2.explain(xo[todo])
        d = nav_decision(Recalled(xt, p1), Recalled(xo[todo], p2), fixed.nn3, x_t=xt, x_o=xo, free=free, noise=noise)
        return cls(xt, xo, noise, todo, p1, p2, d)


class Upset:
    """One flipped bit: the integer model it gives, and the rows whose decision it may change.

    :meth:`rows` is a superset, found from the fault-free answers without deciding again:

    * a weight or norm of category ``j`` (``c.w``): the rows that ``c`` is asked about where ``j``
      wins without the upset, or where the fault-free winner ``b`` does not beat ``j``'s upset
      value (``choice_beats(S_b, W_b, S'_j, W'_j)`` false). Elsewhere ``b`` still beats every
      category: the others did not change, and the choice order (:func:`famnn.model.fixed.choice_beats`,
      ties to the lowest index) is a strict weak order, so the sequential search keeps ``b``;
    * a label of category ``j``: the rows where ``j`` wins;
    * a vigilance threshold: every row ``c`` is asked about (it changes only the unfamiliar flag);
    * an NN3 column of class ``t`` (``nn3.u``) or ``o`` (``nn3.v``): the rows of that class, as the
      activation of a row reads only the columns of its classes.

    The upset model then decides those rows (:meth:`decide`): its decision is the fault-free one on
    every other row. There, the classifiers that the flip does not touch are not asked again: the
    upset model's are decoded from the same words, so their answers are the fault-free ones
    (:class:`Recalled`). ``tests/sim/studies/test_seu.py`` checks both against the upset model on
    every row.
    """

    def __init__(self, img, flip):
        self.flip = tuple(flip)
        memory, self.address, _ = self.flip
        self.net, self.kind = memory.split(".")
        flipped = img.flip(*flip)
        self.model = flipped.fixed()
        # With parity, a flip in a protected word is detected; in a weight or label word it leaves
        # the category out of the choice (famnn.model.memory).
        self.detected = flipped.parity_error()
        self.excluded = self.detected and self.kind in ("w", "label")
        if self.kind == "w":
            net = getattr(self.model, self.net)
            self.w = net.weights_[self.address]
            self.W = (net.weights_.sum(axis=1) if net.norms_ is None else net.norms_)[self.address]

    def rows(self, a: Answers) -> np.ndarray:
        """A boolean mask of the rows of ``a`` whose decision the upset may change."""
        if self.net == "nn3":
            cls = a.d.t_class if self.kind == "u" else a.d.o_class
            return cls == self.address + 1
        p, X = (a.p1, a.xt) if self.net == "famnn1" else (a.p2, a.xo[a.todo])
        if self.excluded:  # the others keep their order: only where the category won does the winner change
            hit = p.category == self.address
        elif self.kind == "w":
            I = np.concatenate([X, self.model.spec.q_max - X], axis=1)
            S = np.minimum(I, self.w).sum(axis=1)
            hit = (p.category == self.address) | ~choice_beats(p.S, p.W, S, self.W)
        elif self.kind == "label":
            hit = p.category == self.address
        else:
            hit = np.ones(len(p.labels), dtype=bool)
        if self.net == "famnn1":
            return hit
        out = np.zeros(len(a.xt), dtype=bool)
        out[np.flatnonzero(a.todo)[hit]] = True
        return out

    def decide(self, a: Answers, mask=None) -> tuple[np.ndarray, NavDecision | None]:
        """The rows (of ``mask``, default all) that the upset may change, and the upset model's decision on them."""
        rows = self.rows(a) if mask is None else self.rows(a) & mask
        idx = np.flatnonzero(rows)
        if len(idx) == 0:
            return idx, None
        m, xt, xo = self.model, a.xt[idx], a.xo[idx]
        todo = a.todo[idx]
        f1 = m.famnn1 if self.net == "famnn1" else Recalled(xt, take(a.p1, idx))
        f2 = m.famnn2 if self.net == "famnn2" else Recalled(xo[todo], take(a.p2, a.p2_row[idx][todo]))
        return idx, nav_decision(f1, f2, m.nn3, x_t=xt, x_o=xo, free=xo == m.spec.q_max, noise=a.noise[idx])


@dataclass(frozen=True)
class Shared:
    """What every job of a map reads: the boot image, the worlds, and the fault-free run with its answers."""

    fixed: object
    image: object
    scenarios: list
    rec: Recording
    answers: Answers


def shared_for(fixed, img, scenarios, rec: Recording) -> Shared:
    return Shared(fixed, img, scenarios, rec, Answers.of(fixed, rec.xt, rec.xo, rec.noise))


def upset(img, flip):
    """The integer model of the image with the bit ``flip = (memory, address, bit)`` inverted."""
    return img.flip(*flip).fixed()


def recorded_actions(sh: Shared, flip) -> np.ndarray:
    """The actions of the model upset by ``flip`` on every recorded decision's inputs."""
    idx, d = Upset(sh.image, flip).decide(sh.answers)
    action = sh.rec.action.copy()
    if d is not None:
        action[idx] = d.action
    return action


def screen(sh: Shared, flips) -> list[dict]:
    """Per flip: its decision disagreement, the worlds in which some decision differs, and in each the first.

    ``first[i]`` is the recorded row of the earliest decision of world ``worlds[i]`` that the
    flip changes (rows are in step order).
    """
    out = []
    for flip in flips:
        mask = recorded_actions(sh, flip) != sh.rec.action
        differs = np.flatnonzero(mask)
        worlds, at = np.unique(sh.rec.world[differs], return_index=True)
        out.append(
            {
                "disagreement": float(np.mean(mask)),
                "worlds": worlds.tolist(),
                "first": differs[at].tolist(),
            }
        )
    return out


DECISION_FIELDS = ("action", "t_class", "o_class", "stop", "unfamiliar_t", "unfamiliar_o", "A")


class PerRowNN3:
    """NN3 in which row ``i`` reads its upset's column: ``relu(U[:, T] + V[:, O] + delta_i) * N`` (IntNN3's).

    ``delta_i`` is the change that row ``i``'s flip makes to the NN3 column of class ``cls[i]`` of
    table ``table[i]`` ("u" or "v"), added where the row reads that column; 0 elsewhere.
    """

    def __init__(self, nn3, table, cls, delta):
        self.nn3, self.table, self.cls, self.delta = nn3, table, cls, delta

    def activations(self, t_class, o_class, noise_int):
        reads = ((self.table == 1) & (t_class == self.cls)) | ((self.table == 2) & (o_class == self.cls))
        x = self.nn3.preactivation(t_class, o_class) + np.where(reads[:, None], self.delta, 0)
        return np.maximum(x, 0) * np.asarray(noise_int, dtype=np.int64)


class Stack:
    """Many upsets of ``fixed`` decided together: each row of a step by its own upset, in one decision.

    Every flip changes one word of one memory, so each row's upset model is the fault-free one but
    for one thing, which is patched into the fault-free answers row by row:

    * a FAMNN weight word (or norm) of category ``j``: on the rows where it may change the winner
      (those of :meth:`Upset.rows`), column ``j`` of the row's choice values ``S`` and norms
      ``W``, whose winner is then searched as :meth:`famnn.model.fixed.IntSFAM.explain` searches
      it (sequential :func:`~famnn.model.fixed.choice_beats`, ties to the lowest index);
    * a FAMNN label of category ``j``: the row's class where ``j`` wins;
    * a FAMNN threshold: the row's unfamiliar flag (``S < theta``);
    * an NN3 column: the row's pre-activation where it reads that column (:class:`PerRowNN3`);
    * with parity, a detected flip of a weight or label word of category ``j``: on the rows where
      ``j`` wins, the winner searched again without ``j`` (:attr:`famnn.model.fixed.IntSFAM.excluded_`).

    The decision of every row is then :func:`famnn.model.controller.nav_decision` over those
    answers, once for all rows. ``tests/sim/studies/test_seu.py`` checks it against each upset
    model's own decision on every recorded row.
    """

    NETS = ("famnn1", "famnn2", "nn3")

    def __init__(self, fixed, upsets):
        self.fixed, G = fixed, len(upsets)
        self.net = np.array([self.NETS.index(u.net) for u in upsets], dtype=np.int64)
        self.kind = ["excl" if u.excluded else u.kind for u in upsets]
        self.address = np.array([u.address for u in upsets], dtype=np.int64)
        self.w = np.zeros((G, 2 * fixed.spec.m), dtype=np.int64)
        self.W = np.zeros(G, dtype=np.int64)
        self.label = np.zeros(G, dtype=np.int64)
        self.theta = np.zeros(G, dtype=np.int64)
        self.table = np.zeros(G, dtype=np.int64)  # 1: U, 2: V
        self.delta = np.zeros((G, fixed.spec.n_actions), dtype=np.int64)
        for g, u in enumerate(upsets):
            if u.net == "nn3":
                attr = u.kind.upper()
                self.table[g] = 1 if u.kind == "u" else 2
                self.delta[g] = getattr(u.model.nn3, attr)[:, u.address] - getattr(fixed.nn3, attr)[:, u.address]
                continue
            net = getattr(u.model, u.net)
            if self.kind[g] == "w":
                self.w[g], self.W[g] = u.w, u.W
            elif self.kind[g] == "label":
                self.label[g] = net.labels_[u.address]
            self.theta[g] = net.theta
        kinds = ("w", "label", "theta", "excl")
        self.is_kind = {k: np.array([x == k for x in self.kind], dtype=bool) for k in kinds}

    def _explain(self, c, X, g) -> IntPrediction:
        """Classifier ``c``'s answers on ``X``, row ``i`` with the upset of group ``g[i]``."""
        net = getattr(self.fixed, c)
        p = net.explain(X)
        mine = self.net[g] == self.NETS.index(c)
        labels, category, S, W, unfamiliar = (x.copy() for x in (p.labels, p.category, p.S, p.W, p.unfamiliar))
        w_rows = np.flatnonzero(mine & self.is_kind["w"][g])
        if len(w_rows):  # as Upset.rows: elsewhere the fault-free winner still wins
            Sj = np.minimum(net.complement(X[w_rows]), self.w[g[w_rows]]).sum(axis=1)
            may = (category[w_rows] == self.address[g[w_rows]]) | ~choice_beats(
                S[w_rows], W[w_rows], Sj, self.W[g[w_rows]]
            )
            w_rows = w_rows[may]
        if len(w_rows):
            gw = g[w_rows]
            I = net.complement(X[w_rows])
            Sm = np.minimum(I[:, None, :], net.weights_[None]).sum(axis=2)  # (n, C)
            norms = net.weights_.sum(axis=1) if net.norms_ is None else np.asarray(net.norms_, dtype=np.int64)
            Wm = np.repeat(norms[None], len(w_rows), axis=0)
            at = (np.arange(len(w_rows)), self.address[gw])
            Sm[at] = np.minimum(I, self.w[gw]).sum(axis=1)
            Wm[at] = self.W[gw]
            best = np.zeros(len(w_rows), dtype=np.int64)
            bS, bW = Sm[:, 0].copy(), Wm[:, 0].copy()
            for j in range(1, Sm.shape[1]):
                win = choice_beats(Sm[:, j], Wm[:, j], bS, bW)
                best[win] = j
                bS[win] = Sm[win, j]
                bW[win] = Wm[win, j]
            labels[w_rows], category[w_rows], S[w_rows], W[w_rows] = net.labels_[best], best, bS, bW
            unfamiliar[w_rows] = bS < self.theta[gw]
        x_rows = np.flatnonzero(mine & self.is_kind["excl"][g] & (category == self.address[g]))
        if len(x_rows):  # the winner left out: search again among the others (IntSFAM.explain)
            gx = g[x_rows]
            I = net.complement(X[x_rows])
            Sm = np.minimum(I[:, None, :], net.weights_[None]).sum(axis=2)
            norms = net.weights_.sum(axis=1) if net.norms_ is None else np.asarray(net.norms_, dtype=np.int64)
            ok = np.ones(Sm.shape, dtype=bool)
            ok[np.arange(len(x_rows)), self.address[gx]] = False
            best = np.zeros(len(x_rows), dtype=np.int64)
            found = ok[:, 0].copy()
            bS, bW = Sm[:, 0].copy(), np.full(len(x_rows), norms[0])
            for j in range(1, Sm.shape[1]):
                win = ok[:, j] & (~found | choice_beats(Sm[:, j], norms[j], bS, bW))
                best[win], bS[win], bW[win] = j, Sm[win, j], norms[j]
                found |= ok[:, j]
            labels[x_rows] = np.where(found, net.labels_[best], 0)
            category[x_rows] = np.where(found, best, 0)
            S[x_rows], W[x_rows] = np.where(found, bS, 0), np.where(found, bW, 0)
            unfamiliar[x_rows] = ~found | (bS < self.theta[gx])
        l_rows = np.flatnonzero(mine & self.is_kind["label"][g] & (category == self.address[g]))
        labels[l_rows] = self.label[g[l_rows]]
        t_rows = np.flatnonzero(mine & self.is_kind["theta"][g])
        unfamiliar[t_rows] = S[t_rows] < self.theta[g[t_rows]]
        return IntPrediction(labels, category, S, W, unfamiliar)

    def decide_codes(self, xt, xo, noise, g) -> NavDecision:
        """The decision of every row, row ``i`` by the upset of group ``g[i]``."""
        free = xo == self.fixed.spec.q_max
        todo = gate_obstacles(free) < 0
        f1 = Recalled(xt, self._explain("famnn1", xt, g))
        f2 = Recalled(xo[todo], self._explain("famnn2", xo[todo], g[todo]))
        nn3 = PerRowNN3(self.fixed.nn3, self.table[g], self.address[g] + 1, self.delta[g])
        return nav_decision(f1, f2, nn3, x_t=xt, x_o=xo, free=free, noise=noise)


class ModelPerWorld:
    """The fixed controller of a batch in which world ``i`` has the upset ``upsets[group[i]]`` of ``fixed``.

    Each step draws the noise once for every active world (each from its own LFSR) and decides all
    of them in one :class:`Stack` decision.
    """

    def __init__(self, fixed, upsets, group, *, noise: SelectingBank):
        self.fixed, self.stack, self.group, self.noise = fixed, Stack(fixed, upsets), np.asarray(group), noise
        self.quantiser = Quantiser(fixed.spec)

    def decide(self, obs):
        xt_q, xo_q = self.quantiser(obs.x_t), self.quantiser(obs.x_o)
        n_int = self.noise.draw_ints(len(xt_q))
        d = self.stack.decide_codes(xt_q, xo_q, n_int, self.group[self.noise.selected])
        return fixed_decision(d, self.fixed.spec, xt_q=xt_q, xo_q=xo_q)


class ResumedBatch(BatchWorld):
    """A batch whose world ``i`` resumes the fault-free run of ``sh.scenarios[worlds[i]]`` at recorded row ``rows[i]``.

    Each vehicle starts in the state recorded before that row's decision (position, heading, path
    length, blocked run, steps taken, the LFSR), each world on its own clock: its oscillators are
    where they were at that step (:meth:`disc_table`), so from there it runs as the whole run did.
    """

    def __init__(self, rec: Recording, scenarios, rows, controller, *, noise: LFSRBank):
        super().__init__(scenarios, controller, noise=noise)
        rows = np.asarray(rows, dtype=np.int64)
        self.pos[:] = rec.pos[rows]
        self.heading[:] = rec.heading[rows]
        self.path_length[:] = rec.path_length[rows]
        self.blocked_run[:] = rec.blocked_run[rows]
        self.steps_taken[:] = rec.step[rows]
        self.clock = rec.step[rows]
        noise.state[:] = rec.lfsr[rows]

    def disc_table(self, step) -> np.ndarray:
        """The discs of the active worlds ``step`` steps after their resumption (each at its step ``clock + step``).

        Only the active worlds' rows are brought up to date: sensing and clearance read no other.
        """
        C, act = self.circles.shape[1], self.active()
        now = (self.clock[act] + step)[:, None]
        self._discs[act, C:, :2] = oscillator_positions(
            self.osc_a[act], self.osc_b[act], self.osc_speed[act], self.osc_phase[act], now
        )
        return self._discs


def resimulate(sh: Shared, pairs) -> list[int]:
    """The final status of each ``(flip, world, row)``, simulated again with the upset model from ``row`` on.

    ``row`` is the recorded row of the first decision of that world that the flip changes
    (:func:`screen`): up to it, the upset run is the fault-free one, so it resumes from the state
    recorded there (:class:`ResumedBatch`).
    """
    flips = list(dict.fromkeys(tuple(f) for f, _, _ in pairs))
    upsets = [Upset(sh.image, f) for f in flips]
    which = {f: k for k, f in enumerate(flips)}
    worlds = [w for _, w, _ in pairs]
    rows = np.array([r for _, _, r in pairs], dtype=np.int64)
    if not np.array_equal(sh.rec.world[rows], worlds):
        raise ValueError("resimulate: each row must be a recorded decision of its pair's world")
    bank = lfsr_bank(sh.fixed.spec, worlds)
    batch = ResumedBatch(
        sh.rec,
        [sh.scenarios[w] for w in worlds],
        rows,
        ModelPerWorld(sh.fixed, upsets, [which[tuple(f)] for f, _, _ in pairs], noise=bank),
        noise=bank,
    )
    batch.run()
    return batch.status.tolist()


def full_run(sh: Shared, flips) -> list[dict]:
    """Brute force, without any shortcut: per flip, what :func:`screen` gives and every world's final status.

    The upset model decides every recorded row itself (``decide_codes``) and runs every world
    again from its start (the reference of the shortcut's tests, and ``seu_map(shortcut=False)``).
    """
    seeds = range(len(sh.scenarios))
    out = []
    for flip in flips:
        model = upset(sh.image, flip)
        mask = model.decide_codes(sh.rec.xt, sh.rec.xo, sh.rec.noise).action != sh.rec.action
        worlds = [w for w in range(len(sh.scenarios)) if mask[sh.rec.world == w].any()]
        first = [int(np.flatnonzero(mask & (sh.rec.world == w))[0]) for w in worlds]
        b = fixed_batch(model, sh.scenarios, seeds)
        b.run()
        out.append(
            {"disagreement": float(np.mean(mask)), "worlds": worlds, "first": first, "status": b.status.tolist()}
        )
    return out


def entries(img, bits, screened, status, ref) -> list[dict]:
    """The map's entries (``seu_map.json`` ``bits``): per flip, from its screening and its worlds' final statuses.

    With a parity image, each entry also says whether the flip is ``detected``.
    """
    rows = []
    for (mem, addr, bit), s, st in zip(bits, screened, np.asarray(status)):
        field, field_bit = _field(img.layouts[mem], bit)
        counts = Counter(OUTCOMES[int(x)] for x in st)
        detected = {"detected": img.flip(mem, addr, bit).parity_error()} if img.parity else {}
        rows.append(
            {
                "memory": mem,
                "address": int(addr),
                "bit": int(bit),
                "field": field,
                "field_bit": int(field_bit),
                **{o: counts.get(o, 0) / len(st) for o in OUTCOME_NAMES},
                "disagreement": s["disagreement"],
                "worlds_with_changed_decisions": len(s["worlds"]),
                "outcomes_changed": int(np.sum(st != ref)),
                "new_collisions": int(np.sum((st == COLLISION) & (ref != COLLISION))),
                **detected,
            }
        )
    return rows


def _field(layout, bit: int):
    for f in layout.fields:
        if f.lsb <= bit < f.lsb + f.width:
            return f.name, bit - f.lsb
    raise ValueError(f"bit {bit} lies in no field of memory {layout.name}")


def seu_bits(img, *, sample: int | None = None, seed: int = 0) -> list[tuple[str, int, int]]:
    """The bits a map flips: every bit of ``img.bits()``, or a sample of ``sample`` of them drawn with ``seed``.

    The sample keeps the order of ``img.bits()``.
    """
    bits = img.bits()
    _check_sample(sample, seed, len(bits))
    if sample is None:
        return bits
    pick = np.sort(np.random.default_rng(seed).choice(len(bits), size=sample, replace=False))
    return [bits[i] for i in pick]


def _check_sample(sample, seed, total):
    if sample is not None:
        if isinstance(sample, bool) or not isinstance(sample, (int, np.integer)):
            raise TypeError(f"seu_map sample must be a positive integer or None, not {sample!r}")
        if not 1 <= sample <= total:
            raise ValueError(f"seu_map sample must lie in [1, {total}] (the bits of the memories), not {sample!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"seu_map seed must be an integer, not {seed!r}")


def seu_map(
    model,
    *,
    n_worlds: int = 100,
    sample: int | None = None,
    seed: int = 0,
    source: str = "quantised",
    shortcut: bool = True,
    cluster=None,
    progress: bool = True,
    parity: bool = False,
) -> dict:
    """Flip every bit of the memories (or a seeded sample of ``sample`` of them) and measure each (seu_map.json).

    ``cluster`` (:class:`famnn.sim.studies.jobs.Cluster`) runs the worlds' generation, the
    screening and the re-simulations; ``shortcut=False`` re-simulates every world of every flip.

    ``parity``: the memories of a core generated with parity (:mod:`famnn.model.memory`): the
    bits include each protected word's parity bit, each entry says whether its flip is
    ``detected``, and the same data bits are also mapped without parity (each entry's
    ``unprotected``; ``protection`` compares the two).
    """
    if not isinstance(parity, bool):
        raise TypeError(f"seu_map parity must be a bool, not {parity!r}")
    if isinstance(n_worlds, bool) or not isinstance(n_worlds, (int, np.integer)):
        raise TypeError(f"seu_map n_worlds must be a positive integer, not {n_worlds!r}")
    if n_worlds < 1:
        raise ValueError(f"seu_map n_worlds must be a positive integer, not {n_worlds!r}")
    fixed = fixed_model_for(model, source=source)
    img = image(fixed, parity=parity)
    bits = seu_bits(img, sample=sample, seed=seed)
    t = {"start": time.perf_counter()}
    with Campaign(cluster) as c:
        worlds = random_worlds(model.world_params(), range(n_worlds), campaign=c, progress=progress)
        scenarios = [sc for sc, _ in worlds]
        t["worlds"] = time.perf_counter()
        rec = record_fault_free(fixed, scenarios, range(n_worlds))
        sh = shared_for(fixed, img, scenarios, rec)
        t["fault_free"] = time.perf_counter()
        screened, status, pairs = _flips(c, sh, bits, t, shortcut=shortcut, progress=progress)
        t["resimulate"] = time.perf_counter()
        if parity:  # the same data bits without protection, on the same worlds and fault-free run
            plain_img = image(fixed)
            plain_bits = [b for b in bits if b[2] < plain_img.layouts[b[0]].width]
            plain_sh = Shared(fixed, plain_img, scenarios, rec, sh.answers)
            t2 = {}
            p_screened, p_status, _ = _flips(c, plain_sh, plain_bits, t2, shortcut=shortcut, progress=progress)
            plain = dict(zip(plain_bits, entries(plain_img, plain_bits, p_screened, p_status, rec.outcome)))
            t["unprotected"] = time.perf_counter()
    rows = entries(img, bits, screened, status, rec.outcome)
    if parity:
        for b, r in zip(bits, rows):
            u = plain.get(b)
            r["unprotected"] = None if u is None else {k: u[k] for k in UNPROTECTED_FIELDS}
    ref = rec.outcome
    ref_counts = Counter(OUTCOMES[int(x)] for x in ref)
    return {
        "n_worlds": n_worlds,
        "worlds": "random_world(k) for k < n_worlds, as famnn bench-worlds makes them (seed 0), LFSR noise seed k",
        "backend": "fixed, batched (famnn.sim.batch.BatchWorld)",
        "source": source,
        "spec": fixed.spec.describe()["chosen"],
        "capacity": {m.split(".")[0]: lay.depth for m, lay in img.layouts.items() if m.endswith(".w")},
        "bits_in_memories": len(img.bits()),
        "memories": {
            name: {
                "addresses": img.live(name),
                "width": lay.width,
                "fields": [[f.name, f.lsb, f.width] for f in lay.fields],
            }
            for name, lay in img.layouts.items()
        },
        "sample": sample,
        "seed": seed if sample is not None else None,
        "shortcut": shortcut,
        "fault_free": {
            **{o: ref_counts.get(o, 0) / n_worlds for o in OUTCOME_NAMES},
            "decisions": int(len(rec.action)),
        },
        "resimulated_pairs": len(pairs),
        "seconds": {
            "worlds": t["worlds"] - t["start"],
            "fault_free_run": t["fault_free"] - t["worlds"],
            "screen": t["screen"] - t["fault_free"],
            "resimulate": t["resimulate"] - t["screen"],
            **({"unprotected_map": t["unprotected"] - t["resimulate"]} if parity else {}),
            "total": t.get("unprotected", t["resimulate"]) - t["start"],
        },
        "definitions": {
            "disagreement": "share of the fault-free run's decisions (every vehicle-step of the worlds) at which the "
            "upset model, given the same codes X_T, X_O and the same noise N_int, decides another action",
            "new_collisions": "worlds that collide under the flip and do not collide without it",
            "outcomes_changed": "worlds whose final outcome differs from the fault-free one",
        },
        "summary": summarise(rows),
        **({"parity": True, "protection": protection(rows)} if parity else {}),
        "collision_bits": [
            {k: r[k] for k in ("memory", "address", "bit", "field", "field_bit", "collision", "new_collisions")}
            for r in rows
            if r["new_collisions"]
        ],
        "bits": rows,
    }


def effects(img, bits) -> list[int]:
    """For each of ``bits``, the index of the first of them whose flip gives the same upset model.

    Without parity every flip is its own. With parity, a detected flip of category ``j``'s weight
    or label word, whichever its bit, leaves the model with ``j`` excluded and nothing else
    changed (:meth:`famnn.model.memory.Image.fixed`): all of them are one upset.
    """
    first, out = {}, []
    for k, (mem, addr, bit) in enumerate(bits):
        key = (mem, addr, bit)
        if img.parity and mem.endswith((".w", ".label")) and img.flip(mem, addr, bit).parity_error():
            key = (mem.split(".")[0], "excluded", addr)
        out.append(first.setdefault(key, k))
    return out


def _flips(c, sh: Shared, bits, t: dict, *, shortcut: bool, progress: bool, group: bool = True):
    """Screen and re-simulate ``bits`` on the campaign ``c``: (screened, final statuses, pairs).

    With ``group``, flips that give the same upset model (:func:`effects`) are measured once and
    their results shared; ``pairs`` are those simulated.
    """
    if group:
        same = effects(sh.image, bits)
        reps = sorted(set(same))
        if len(reps) < len(bits):
            screened, status, pairs = _flips(
                c, sh, [bits[k] for k in reps], t, shortcut=shortcut, progress=progress, group=False
            )
            at = {k: i for i, k in enumerate(reps)}
            return [screened[at[k]] for k in same], np.asarray(status)[[at[k] for k in same]], pairs
    rec = sh.rec
    kw = dict(shared=sh, name=str, progress=progress)
    if shortcut:
        screened = c.run(screen, bits, desc="seu-map screen", chunk=FLIPS_PER_JOB, **kw)
        t["screen"] = time.perf_counter()
        pairs = [(f, w, r) for f, s in zip(bits, screened) for w, r in zip(s["worlds"], s["first"])]
        done = c.run(resimulate, pairs, desc="seu-map re-simulate", chunk=PAIRS_PER_JOB, **kw)
        status = np.repeat(rec.outcome[None], len(bits), axis=0)
        k = {f: i for i, f in enumerate(bits)}
        for (f, w, _), s in zip(pairs, done):
            status[k[f], w] = s
    else:
        t["screen"] = time.perf_counter()
        pairs = [(f, w) for f in bits for w in range(len(sh.scenarios))]
        screened = c.run(full_run, bits, desc="seu-map full", chunk=10, **kw)
        status = np.array([s["status"] for s in screened])
    return screened, status, pairs


# What an entry of a parity map keeps of the same flip without parity (``unprotected``).
UNPROTECTED_FIELDS = ("reached", "collision", "disagreement", "outcomes_changed", "new_collisions")


def protection(rows) -> dict:
    """Per memory of a parity map: flips detected and silent; over the data bits (those that exist
    without parity too), the bits causing a collision and the mean reach and collision rates, with
    parity and without; the parity bits' own flips apart."""
    out = {}
    for mem in [*dict.fromkeys(r["memory"] for r in rows), "all"]:
        sel = [r for r in rows if mem in ("all", r["memory"])]
        data = [r for r in sel if r["unprotected"] is not None]
        side = {}
        for name, get in (("with_parity", lambda r: r), ("without_parity", lambda r: r["unprotected"])):
            side[name] = {
                "bits_causing_collisions": sum(get(r)["new_collisions"] > 0 for r in data),
                "bits_changing_outcomes": sum(get(r)["outcomes_changed"] > 0 for r in data),
                "collision_mean": float(np.mean([get(r)["collision"] for r in data])) if data else None,
                "reached_mean": float(np.mean([get(r)["reached"] for r in data])) if data else None,
            }
        par = [r for r in sel if r["unprotected"] is None]
        excluded = [r for r in sel if r["detected"] and r["memory"].endswith((".w", ".label"))]
        out[mem] = {
            "bits": len(sel),
            "detected": sum(r["detected"] for r in sel),
            # a detected flip of a weight or label word acts as the loss of its category, whichever the bit
            "excluded_categories": len({(r["memory"].split(".")[0], r["address"]) for r in excluded}),
            "excluded_categories_causing_collisions": len(
                {(r["memory"].split(".")[0], r["address"]) for r in excluded if r["new_collisions"]}
            ),
            "silent": sum(not r["detected"] for r in sel),
            "silent_causing_collisions": sum(r["new_collisions"] > 0 for r in sel if not r["detected"]),
            "detected_causing_collisions": sum(r["new_collisions"] > 0 for r in sel if r["detected"]),
            "data_bits": len(data),
            **side,
            "parity_bits": len(par),
            "parity_bits_causing_collisions": sum(r["new_collisions"] > 0 for r in par),
        }
    return out


def summarise(rows) -> dict:
    """Per memory: its bits, those that change some decision, some outcome, cause a collision; the worst."""
    out = {}
    for mem in dict.fromkeys(r["memory"] for r in rows):
        sel = [r for r in rows if r["memory"] == mem]
        out[mem] = {
            "bits": len(sel),
            "bits_changing_decisions": sum(r["disagreement"] > 0 for r in sel),
            "bits_changing_outcomes": sum(r["outcomes_changed"] > 0 for r in sel),
            "bits_causing_collisions": sum(r["new_collisions"] > 0 for r in sel),
            "disagreement_max": max(r["disagreement"] for r in sel),
            "collision_max": max(r["collision"] for r in sel),
            "reached_min": min(r["reached"] for r in sel),
        }
    return out


def seu_table(report: dict) -> str:
    """Per memory of a :func:`seu_map`: bits, those that change decisions, outcomes, collisions; the worst case."""
    ff = report["fault_free"]
    lines = [
        f"{len(report['bits'])} single-bit upsets of {report['bits_in_memories']} memory bits, each over "
        f"{report['n_worlds']} random worlds (fault-free: reached {100 * ff['reached']:.1f} %, collision "
        f"{100 * ff['collision']:.1f} %, {ff['decisions']} decisions)",
        "",
        f"{'memory':<14}{'bits':>6}{'decisions':>11}{'outcomes':>10}{'collisions':>12}{'max disagr.':>13}"
        f"{'max coll.':>11}{'min reached':>13}",
    ]
    for mem, v in report["summary"].items():
        lines.append(
            f"{mem:<14}{v['bits']:>6}{v['bits_changing_decisions']:>11}{v['bits_changing_outcomes']:>10}"
            f"{v['bits_causing_collisions']:>12}{100 * v['disagreement_max']:>12.2f}%{100 * v['collision_max']:>10.1f}%"
            f"{100 * v['reached_min']:>12.1f}%"
        )
    if report.get("parity"):
        lines += [
            "",
            "with parity (famnn verilog --parity): flips detected and silent; over the data bits, with parity and "
            "without",
            f"{'memory':<14}{'bits':>6}{'detected':>10}{'silent':>8}{'coll. bits':>12}{'(without)':>11}"
            f"{'mean coll.':>12}{'(without)':>11}{'mean reached':>14}{'(without)':>11}",
        ]
        for mem, v in report["protection"].items():
            w, wo = v["with_parity"], v["without_parity"]

            def pct(x):
                return "-" if x is None else f"{100 * x:.2f}%"

            lines.append(
                f"{mem:<14}{v['bits']:>6}{v['detected']:>10}{v['silent']:>8}{w['bits_causing_collisions']:>12}"
                f"{wo['bits_causing_collisions']:>11}{pct(w['collision_mean']):>12}{pct(wo['collision_mean']):>11}"
                f"{pct(w['reached_mean']):>14}{pct(wo['reached_mean']):>11}"
            )
    s = report["seconds"]
    lines += [
        "",
        f"{len(report['collision_bits'])} bits cause a collision; {report['resimulated_pairs']} (flip, world) pairs "
        f"simulated again; {s['total']:.0f} s (worlds {s['worlds']:.0f} s, fault-free run {s['fault_free_run']:.1f} s, "
        f"screen {s['screen']:.0f} s, re-simulate {s['resimulate']:.0f} s)",
    ]
    return "\n".join(lines)


def collision_list(report: dict) -> str:
    """The bits whose flip causes a collision, one a line (seu_collisions.txt)."""
    lines = ["memory address bit field field_bit collision new_collisions"]
    for r in report["collision_bits"]:
        lines.append(
            f"{r['memory']} {r['address']} {r['bit']} {r['field']} {r['field_bit']} {r['collision']:.2f} "
            f"{r['new_collisions']}"
        )
    return "\n".join(lines)
