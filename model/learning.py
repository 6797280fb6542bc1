"""Lifelong learning in the loop: the learners, and the learning controller of a run (docs/learning.md).

Fuzzy ARTMAP learns as it works (Carpenter et al., 1992; the paper's Section 6 names lifelong
vehicle learning as future work). Here a controller goes on learning while it drives: after the
decisions of a step, each vehicle's inputs are presented with their labels (decide first with
the current weights, then learn, as ARTMAP does).

Two parts, so that every backend learns the same way:

* a :class:`Learner` holds one learning model and learns one sample on one classifier. It is
  implemented here for the float model (:class:`FloatLearner`, ``SFAM.partial_fit``, no
  capacity) and the integer model (:class:`FixedLearner`, ``IntSFAM.partial_fit`` with the
  hardware's capacity and classes); the hdl backend's learner is the hardware session's
  (``HilSession.learner``), which streams the sample through the simulated on-chip learner.
* :class:`OnlineLearning` is the learning controller of a run. It sees only the controllers'
  :class:`~famnn.model.controller.Decision` (the contract of every backend) and a learner per
  vehicle, labels each observation by :mod:`famnn.model.labels` (the rules of the training
  sets), chooses what to present (``learn_on``), presents it, and keeps the record.
"""

from __future__ import annotations

import copy
from collections import Counter
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from famnn.model.core import situations as S
from famnn.model.labels import observation_labels
from famnn.model.memory import layouts

CLASSIFIERS = ("famnn1", "famnn2")
N_CLASSES = {"famnn1": S.N_TARGET_CLASSES, "famnn2": S.N_OBSTACLE_CLASSES}
LEARN_ON = ("all", "errors")

# What a classifier did with a sample (the trace's learn_t / learn_o columns).
NOT_PRESENTED, LEARNT, CREATED, REFUSED = "none", "learnt", "created", "refused"


@dataclass(frozen=True)
class Learnt:
    """What a learner did with one sample.

    Attributes
    ----------
    category : int
        The category that learnt the sample (0-based; ``== committed - 1`` for a new one), or -1
        when the sample was refused.
    created : bool
        A new category was committed for it (``w = I``).
    refused : bool
        The memory was full and no category accepted it, or its label is not a class the label
        memory holds: nothing was written.
    committed : int
        The categories committed after the sample.
    """

    category: int
    created: bool
    refused: bool
    committed: int

    @property
    def action(self) -> str:
        """Its name in the trace: "created", "refused", or "learnt" (an existing category took the sample)."""
        return CREATED if self.created else REFUSED if self.refused else LEARNT


class Learner(Protocol):
    """One learning model of a run: FAMNN1 and FAMNN2 as they learn.

    Every backend's learner answers these three and says its ``capacity``; the controllers of
    the run decide with the model it learns, so a sample learnt now counts from the next decision
    on.

    Attributes
    ----------
    capacity : {"famnn1": C1, "famnn2": C2}, or None (the float learner: no limit)
        The categories each classifier's memory holds.
    """

    capacity: dict | None

    def learn(self, classifier: str, x: np.ndarray, label: int) -> Learnt:
        """Present the input ``x`` with its ``label`` to ``classifier`` ("famnn1" or "famnn2").

        ``x`` is the input as the classifier takes it, the one the decision used: five readings in
        [0, 1] (float), or five ``n``-bit codes (fixed, hdl). One sample of SFAM fast learning
        with MT+ (:func:`famnn.model.sfam.learn_sample`), starting from the committed categories.
        """

    def categories(self, classifier: str) -> int:
        """The categories ``classifier`` has committed."""

    def state(self):
        """The model as learnt so far: a TrainedModel (float) or a FixedModel (fixed, hdl)."""


def _check_classifier(owner: str, classifier) -> str:
    if classifier not in CLASSIFIERS:
        raise ValueError(f"{owner} classifier must be 'famnn1' or 'famnn2', not {classifier!r}")
    return classifier


def _one(x, dtype) -> np.ndarray:
    return np.asarray(x, dtype=dtype).reshape(1, -1)


class FloatLearner:
    """The float backend's learner: ``SFAM.partial_fit``, one sample at a time, without a capacity.

    Parameters
    ----------
    model : famnn.model.bundle.TrainedModel
        The starting model; the learner learns a copy of it (:attr:`model`), never the one given.
    """

    capacity = None

    def __init__(self, model):
        self.model = copy.deepcopy(model)

    def learn(self, classifier: str, x, label: int) -> Learnt:
        net = getattr(self.model, _check_classifier("FloatLearner", classifier))
        history = []
        net.partial_fit(_one(x, float), np.array([label], dtype=np.int64), history=history)
        _, J, created = history[0]
        return Learnt(category=int(J), created=bool(created), refused=False, committed=net.n_categories)

    def categories(self, classifier: str) -> int:
        return getattr(self.model, _check_classifier("FloatLearner", classifier)).n_categories

    def state(self):
        return self.model


class FixedLearner:
    """The fixed backend's learner: ``IntSFAM.partial_fit`` on the codes, as the hardware learns.

    Parameters
    ----------
    fixed : famnn.model.fixed.FixedModel
        The starting integer model; the learner learns a copy of it (:attr:`fixed`).
    capacity : (C1, C2), {"famnn1": C1, "famnn2": C2} or None
        The categories each classifier's memory holds (:func:`famnn.model.memory.layouts`);
        None: the hardware's defaults (``famnn.model.memory.DEFAULT_CAPACITY``, 16 and 64).

    Notes
    -----
    Each classifier learns with the capacity and the classes of the hardware
    (``IntSFAM(capacity=C, n_classes=K)``, K = 6 and 30): a sample that no category accepts
    when the memory is full, or whose label is not a class 1..K, is refused and nothing is
    written (:attr:`~famnn.model.fixed.IntSFAM.n_refused_` counts them).
    """

    def __init__(self, fixed, *, capacity=None):
        lay = layouts(fixed.spec, capacity=capacity)
        self.capacity = {c: lay[f"{c}.w"].depth for c in CLASSIFIERS}
        self.fixed = copy.deepcopy(fixed)
        for c in CLASSIFIERS:
            net = getattr(self.fixed, c)
            if net.n_categories > self.capacity[c]:
                raise ValueError(
                    f"FixedLearner capacity of {c} is {self.capacity[c]}, "
                    f"below the {net.n_categories} categories the model holds"
                )
            net.capacity, net.n_classes = self.capacity[c], N_CLASSES[c]

    def learn(self, classifier: str, x, label: int) -> Learnt:
        net = getattr(self.fixed, _check_classifier("FixedLearner", classifier))
        history = []
        net.partial_fit(_one(x, np.int64), np.array([label], dtype=np.int64), history=history)
        _, J, created = history[0]
        return Learnt(category=int(J), created=bool(created), refused=J < 0, committed=net.n_categories)

    def categories(self, classifier: str) -> int:
        return getattr(self.fixed, _check_classifier("FixedLearner", classifier)).n_categories

    def state(self):
        return self.fixed


@dataclass(frozen=True)
class Presentation:
    """What one classifier did with one vehicle's sample of a step (a trace row's learning columns).

    ``label`` is the online label (:mod:`famnn.model.labels`), ``action`` one of "none" (not
    presented), "learnt", "created", "refused"; ``category`` the category that learnt it (-1 when
    not presented or refused); ``categories`` the classifier's committed categories after the step.
    """

    label: int
    action: str
    category: int
    categories: int


def classifier_inputs(obs, k: int, decision) -> tuple[np.ndarray, np.ndarray]:
    """The inputs the classifiers of ``decision`` saw for row ``k`` of ``obs``: X_T and X_O.

    An integer backend (fixed, hdl) decides on codes and reports them in ``Decision.raw``
    (``xt_q``, ``xo_q``, :func:`famnn.model.fixed.fixed_decision`); the float backend on the readings.
    """
    raw = decision.raw or {}
    if "xt_q" in raw:
        return np.asarray(raw["xt_q"])[0], np.asarray(raw["xo_q"])[0]
    return obs.x_t[k], obs.x_o[k]


TALLY = ("decisions", "misclassified", "unfamiliar", "unfamiliar_only", "presented", LEARNT, CREATED, REFUSED)


class OnlineLearning:
    """The learning controller of a run: after each step's decisions, present each input with its label.

    Parameters
    ----------
    learners : sequence of Learner
        One per vehicle, in vehicle order. The same object for every vehicle is fleet learning
        (one model for the run); distinct objects give each vehicle its own model.
    learn_on : "all" or "errors"
        "all": every input is presented. "errors": only the inputs whose decision's class differs
        from the label, or whose winning category failed the baseline vigilance (unfamiliar).

    Notes
    -----
    For each vehicle of a step, in vehicle order, after every decision of the step:

    1. label the observation (:func:`famnn.model.labels.observation_labels`): T from the true
       target bearing, O from what the sensors detect;
    2. FAMNN1: present ``(X_T, T)`` (always with "all"; with "errors" when ``t_class != T`` or
       ``unfamiliar_t``);
    3. FAMNN2: if O is a class 1..30, present ``(X_O, O)`` by the same rule on ``o_class`` and
       ``unfamiliar_o``; a gated observation (O = 0 or 31) gives FAMNN2 nothing to learn.

    The decisions of a step are all made with the weights of the start of the step, so with
    fleet learning the vehicles of a step do not see each other's samples until the next step.
    """

    def __init__(self, learners, *, learn_on: str = "all"):
        if learn_on not in LEARN_ON:
            raise ValueError(f"learn_on must be one of {', '.join(LEARN_ON)}, not {learn_on!r}")
        self.learners = list(learners)
        if not self.learners:
            raise ValueError("OnlineLearning needs one learner per vehicle, not none")
        self.learn_on = learn_on
        self.models = list({id(lr): lr for lr in self.learners}.values())  # distinct learners, in vehicle order
        self.capacity = self.models[0].capacity
        self.start = [{c: int(lr.categories(c)) for c in CLASSIFIERS} for lr in self.models]
        self._count = {id(lr): dict(s) for lr, s in zip(self.models, self.start)}
        self.tally = {c: Counter({k: 0 for k in TALLY}) for c in CLASSIFIERS}
        self.tally["famnn2"]["gated"] = 0

    @property
    def fleet(self) -> bool:
        """True when every vehicle learns the one model of the run."""
        return len(self.models) == 1

    def _present(self, learner, classifier, x, label, decided, unfamiliar) -> tuple[str, int]:
        tally = self.tally[classifier]
        wrong = decided != label
        tally["decisions"] += 1
        tally["misclassified"] += wrong
        tally["unfamiliar"] += unfamiliar
        tally["unfamiliar_only"] += unfamiliar and not wrong
        if self.learn_on == "errors" and not (wrong or unfamiliar):
            return NOT_PRESENTED, -1
        r = learner.learn(classifier, x, label)
        tally["presented"] += 1
        tally[r.action] += 1
        self._count[id(learner)][classifier] = int(r.committed)
        return r.action, int(r.category)

    def learn_step(self, vehicles, obs, decisions) -> list[tuple[Presentation, Presentation]]:
        """Learn the samples of one step: vehicle ``vehicles[k]`` observed ``obs.row(k)`` and decided ``decisions[k]``.

        Returns, per vehicle in the order given, what FAMNN1 and FAMNN2 did with its samples.
        """
        labels = observation_labels(obs)
        done = []
        for k, v in enumerate(vehicles):
            d, learner = decisions[k], self.learners[int(v)]
            x_t, x_o = classifier_inputs(obs, k, d)
            t, o = int(labels.t[k]), int(labels.o[k])
            act_t = self._present(learner, "famnn1", x_t, t, int(d.t_class[0]), bool(d.unfamiliar_t[0]))
            if labels.o_learnable[k]:
                act_o = self._present(learner, "famnn2", x_o, o, int(d.o_class[0]), bool(d.unfamiliar_o[0]))
            else:
                self.tally["famnn2"]["gated"] += 1
                act_o = (NOT_PRESENTED, -1)
            done.append((learner, t, act_t, o, act_o))
        # The counts after the step: with fleet learning, those after every vehicle's samples.
        return [
            (
                Presentation(t, *act_t, self._count[id(lr)]["famnn1"]),
                Presentation(o, *act_o, self._count[id(lr)]["famnn2"]),
            )
            for lr, t, act_t, o, act_o in done
        ]

    def categories(self) -> list[dict]:
        """Each model's committed categories now, per classifier (one entry per distinct learner)."""
        return [dict(self._count[id(lr)]) for lr in self.models]

    def summary(self) -> dict:
        """The counts of the run: per classifier the decisions (FAMNN2: on learnable observations), the
        misclassified and unfamiliar ones, the samples presented, learnt by an existing category,
        created and refused, and FAMNN2's gated observations; the capacity; each model's categories
        at the start and end."""
        return {
            "learn_on": self.learn_on,
            "capacity": self.capacity,
            **{c: dict(self.tally[c]) for c in CLASSIFIERS},
            "models": [
                {c: {"start": s[c], "end": e[c]} for c in CLASSIFIERS} for s, e in zip(self.start, self.categories())
            ],
        }
