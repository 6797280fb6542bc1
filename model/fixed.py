"""The bit-accurate integer model: what the hardware computes, in integers only.

No float enters the decision path: inputs arrive as ``n``-bit codes (see
:class:`famnn.model.core.fixedpoint.Quantiser`), and everything after is integer
arithmetic on Python ints or int64 numpy arrays, with the widths of
:class:`famnn.model.core.fixedpoint.FixedSpec`.

SFAM in integers
    ``I = [x, Q - x]``; ``S_j = |I ^ w_j|``; ``W_j = |w_j|``. The choice
    ``T_j = S_j / (alpha + W_j)`` is compared without a divider, with alpha
    taken as infinitesimal (the limit alpha -> 0+ of the paper's 1e-7):
    category ``a`` beats ``b`` iff ``S_a W_b > S_b W_a``, or the two cross
    products are equal and ``S_a > S_b``. Remaining ties go to the lowest index.
    This is the exact order of the rational choice values for any
    ``alpha < 1 / (M (2 M Q)^2)``. Vigilance is ``S_J >= ceil(rho M Q)``.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from famnn.model import kernels
from famnn.model.controller import Decision, NavDecision, nav_decision, turn_for
from famnn.model.core import situations as S
from famnn.model.core.fixedpoint import FixedSpec, Quantiser
from famnn.model.nn3 import column_sums
from famnn.model.sfam import check_fit_options, check_flag, check_labels, check_real, learn_epochs

_NO_NORMS = np.zeros(0, dtype=np.int64)  # IntSFAM.norms_ is None: the kernel sums the weights' rows


def quantise_weights(w_float, spec: FixedSpec) -> np.ndarray:
    """SFAM weights in [0, 1] to ``n``-bit codes, round half up."""
    return np.floor(np.asarray(w_float, dtype=float) * spec.q_max + 0.5).astype(np.int64)


def choice_beats(Sa, Wa, Sb, Wb):
    """True where category a's choice beats b's (alpha infinitesimal). Works on ints or arrays."""
    lhs = Sa * Wb
    rhs = Sb * Wa
    return (lhs > rhs) | ((lhs == rhs) & (Sa > Sb))


@dataclass(frozen=True)
class IntPrediction:
    labels: np.ndarray
    category: np.ndarray
    S: np.ndarray
    W: np.ndarray
    unfamiliar: np.ndarray


class IntArithmetic:
    """The integer SFAM's arithmetic: exact, with alpha infinitesimal (the module's Notes).

    * order: decreasing choice ``S_j / |w_j|`` as exact rationals, then decreasing ``S_j``, then
      increasing index: the order of :func:`choice_beats`;
    * vigilance: ``S_j >= theta``, ``theta = ceil(rho M Q)``;
    * match tracking: ``theta <- S_J + step``, ``step = ceil(epsilon M Q)``;
    * learning (fast, beta = 1): ``w <- I ^ w``.
    """

    dtype = np.int64

    def __init__(self, *, theta: int, step: int):
        self.baseline, self.step = theta, step

    def order(self, S, norms):
        return sorted(
            range(len(S)),
            key=lambda j: (-(Fraction(int(S[j]), int(norms[j])) if norms[j] else Fraction(0)), -int(S[j]), j),
        )

    def match(self, S):
        return S

    def learn(self, I, w):
        return np.minimum(I, w)

    def rule(self) -> kernels.IntRule:
        return kernels.IntRule(baseline=int(self.baseline), step=int(self.step))

    def kernel_ready(self, width, *arrays):
        return all(a.dtype == np.int64 for a in arrays) and kernels.int_ready(width, *arrays)


class IntSFAM:
    """Integer SFAM with fast learning (beta = 1): :class:`famnn.model.sfam.SFAM` in integers.

    Parameters
    ----------
    spec : FixedSpec
    rho : float in [0, 1]
        Baseline vigilance; it becomes the integer threshold ``theta = spec.vigilance_threshold(rho)``.
    epsilon : float >= 0
        Match-tracking increment; it becomes ``step = spec.tracking_step(epsilon)``.
    capacity : positive int, optional
        The most categories it may hold, as a hardware classifier generated with that capacity
        (``famnn verilog --capacity``). When it is full and no category accepts a sample, the
        sample is refused and nothing is overwritten. None (the default): no limit.
    n_classes : positive int, optional
        The classes ``1 .. n_classes`` a label may name (what the hardware's label memory holds);
        a sample with any other label is refused the same way. None: every integer label learns.

    Attributes
    ----------
    weights_ : (n_categories, 2M) int64 array of codes in [0, Q]
    labels_ : (n_categories,) int64 array
    n_epochs_ : int, the epochs run by the last ``fit`` (and the ``partial_fit`` calls since)
    n_refused_ : int, the samples refused by the last ``fit`` (and the ``partial_fit`` calls since)
    norms_ : None, or (n_categories,) int64 array
        The norms ``|w_j|`` the choice uses, when they are not the sums of the weights: the
        hardware stores each norm beside its weights (:mod:`famnn.model.memory`), so an upset
        can make them differ. None (always, but after such an upset): the sums. Learning
        recomputes them from the weights and sets this back to None.
    excluded_ : None, or (n_categories,) bool array
        The categories left out of the choice because a parity check of their weight or label
        word failed (a core generated with parity, :mod:`famnn.model.memory`): :meth:`explain`
        chooses among the others, keeping their indices, and with none left answers as an empty
        classifier does in the hardware (category 0, label 0, unfamiliar). None: every category
        takes part. Learning refuses to run while it is set.

    Notes
    -----
    The search is the float SFAM's (:func:`famnn.model.sfam.learn_epochs`) with the arithmetic
    of :class:`IntArithmetic`.
    """

    def __init__(
        self,
        *,
        spec: FixedSpec,
        rho: float,
        epsilon: float = 1e-4,
        capacity: int | None = None,
        n_classes: int | None = None,
    ):
        if not isinstance(spec, FixedSpec):
            raise TypeError(f"IntSFAM spec must be a FixedSpec, not {spec!r}")
        for name, v in (("capacity", capacity), ("n_classes", n_classes)):
            if v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
                raise TypeError(f"IntSFAM {name} must be a positive integer or None, not {v!r}")
            if v < 1:
                raise ValueError(f"IntSFAM {name} must be a positive integer or None, not {v!r}")
        self.spec = spec
        self.rho = check_real("IntSFAM", "rho", rho, low=0.0, high=1.0)
        self.epsilon = check_real("IntSFAM", "epsilon", epsilon, low=0.0, high=None)
        self.capacity = None if capacity is None else int(capacity)
        self.n_classes = None if n_classes is None else int(n_classes)
        self.theta = spec.vigilance_threshold(self.rho)
        self.step = spec.tracking_step(self.epsilon)
        self.weights_ = np.zeros((0, 2 * spec.m), dtype=np.int64)
        self.labels_ = np.zeros(0, dtype=np.int64)
        self.norms_ = None  # stored norms |w_j| that differ from the weights' sums (an upset: famnn.model.memory)
        self.excluded_ = None  # categories a parity check leaves out of the choice (famnn.model.memory)
        self.n_epochs_ = 0
        self.n_refused_ = 0

    @classmethod
    def from_float(cls, sfam, spec: FixedSpec) -> IntSFAM:
        """Quantise a trained float SFAM (first way to get an integer model)."""
        if sfam.weights_.shape[1] != 2 * spec.m:
            raise ValueError(f"FixedSpec m={spec.m} does not fit an SFAM of {sfam.weights_.shape[1] // 2} inputs")
        net = cls(spec=spec, rho=sfam.rho, epsilon=sfam.epsilon)
        net.weights_ = quantise_weights(sfam.weights_, spec)
        net.labels_ = sfam.labels_.copy()
        net.n_epochs_ = sfam.n_epochs_
        return net

    def arithmetic(self) -> IntArithmetic:
        """The search arithmetic of this SFAM (the float class's takes the input width, fixed here by the spec)."""
        return IntArithmetic(theta=self.theta, step=self.step)

    def _check_codes(self, Xq, *, values: bool = True) -> np.ndarray:
        """``Xq`` as a 2-D int64 array of codes (no copy when it is one), or the error that names the fault.

        ``values=False`` checks the dtype and the shape only: the caller checks the range (the kernel).
        """
        Xq = np.asarray(Xq)
        if Xq.ndim == 1:
            Xq = Xq[None]
        if not np.issubdtype(Xq.dtype, np.integer):
            raise TypeError(f"IntSFAM inputs must be integer codes, not {Xq.dtype}")
        if Xq.ndim != 2:
            raise ValueError(f"IntSFAM input must be a 1-D or 2-D array, not {Xq.ndim}-D")
        if Xq.shape[1] != self.spec.m:
            raise ValueError(f"IntSFAM input width must be {self.spec.m}, not {Xq.shape[1]}")
        if values and Xq.size and (Xq.min() < 0 or Xq.max() > self.spec.q_max):
            bad = np.argwhere((Xq < 0) | (Xq > self.spec.q_max))[0]
            raise ValueError(
                f"IntSFAM input codes must lie in [0, {self.spec.q_max}]; "
                f"element {tuple(int(i) for i in bad)} is {int(Xq[tuple(bad)])}"
            )
        return Xq.astype(np.int64, copy=False)

    def complement(self, Xq) -> np.ndarray:
        return np.concatenate([Xq, self.spec.q_max - Xq], axis=1)

    # -- learning (second way to get an integer model) --------------------------------
    def fit(
        self,
        Xq,
        y,
        *,
        epochs: int = 1,
        until_stable: bool = False,
        history: list | None = None,
        reference: bool = False,
    ):
        """Learn the codes ``Xq`` (n, M) with labels ``y`` (n,), from scratch; weights stay exact integers.

        Parameters
        ----------
        epochs : int
            Passes over the data (the paper uses one).
        until_stable : bool
            Stop early, before ``epochs``, once a whole pass neither creates a
            category nor changes a weight.
        history : list, optional
            If given, receives ``(sample_index, category, created)`` per sample.
        reference : bool
            Run the readable numpy search instead of the compiled one (the same result to the bit).
        """
        return self._learn(
            Xq, y, epochs=epochs, until_stable=until_stable, history=history, keep=False, reference=reference
        )

    def partial_fit(
        self,
        Xq,
        y,
        *,
        epochs: int = 1,
        until_stable: bool = False,
        history: list | None = None,
        reference: bool = False,
    ):
        """Like :meth:`fit`, but keep the categories already learnt."""
        return self._learn(
            Xq, y, epochs=epochs, until_stable=until_stable, history=history, keep=True, reference=reference
        )

    def _learn(self, Xq, y, *, epochs, until_stable, history, keep: bool, reference: bool):
        check_fit_options("IntSFAM", epochs=epochs, until_stable=until_stable)
        if getattr(self, "excluded_", None) is not None:
            raise ValueError(
                "IntSFAM cannot learn while categories are excluded by a parity error (excluded_ is set): "
                "learning with a failed word is not modelled"
            )
        reference = check_flag("IntSFAM", "reference", reference)
        Xq = self._check_codes(Xq)
        y = check_labels("IntSFAM", y, Xq, x_name="Xq")
        W, L, epochs_before, refused_before = (
            (self.weights_, self.labels_, self.n_epochs_, self.n_refused_)
            if keep
            else (self.weights_[:0], self.labels_[:0], 0, 0)
        )
        self.weights_, self.labels_, run, refused = learn_epochs(
            W,
            L,
            self.complement(Xq),
            y,
            self.arithmetic(),
            epochs=epochs,
            until_stable=until_stable,
            history=history,
            capacity=self.capacity,
            n_classes=self.n_classes,
            reference=reference,
        )
        self.n_epochs_ = epochs_before + run
        self.n_refused_ = refused_before + refused
        self.norms_ = None
        return self

    # -- recall -------------------------------------------------------------------------
    def explain(self, Xq, *, reference: bool = False) -> IntPrediction:
        """Winner by sequential comparison over categories, as the hardware does with P = 1.

        ``reference=True`` computes it with the numpy code below instead of the compiled
        :func:`famnn.model.kernels.explain`; the two agree exactly.
        """
        labels, best, bS, bW, unfamiliar = self._winners(Xq, reference=reference, want_all=True)
        return IntPrediction(labels=labels, category=best, S=bS, W=bW, unfamiliar=unfamiliar)

    def predict(self, Xq, *, reference: bool = False) -> np.ndarray:
        """The winners' classes (``reference`` as in :meth:`explain`)."""
        return self._winners(Xq, reference=reference, want_all=False)[0]

    def _winners(self, Xq, *, reference, want_all: bool):
        """``(labels, category, S, W, unfamiliar)`` of :meth:`explain`; without ``want_all``, the labels alone.

        The compiled path checks the codes' range and the 64-bit room (``int_ready``) in the kernel's
        own call (:func:`famnn.model.kernels.int_explain_checked`) and copies nothing that is int64 and
        contiguous already: on the paper's 150 samples a call's fixed cost was most of its time (issue
        15). A code out of range is then reported by :meth:`_check_codes`, with the same message.
        """
        reference = check_flag("IntSFAM", "reference", reference)
        W = self.weights_
        if len(W) == 0:
            raise RuntimeError("IntSFAM is not fitted: call fit(Xq, y) first")
        excluded = getattr(self, "excluded_", None)
        if excluded is not None and np.any(excluded):  # parity errors (issue 16): the others only
            p = self._explain_without(self._check_codes(Xq), np.asarray(excluded, dtype=bool), reference=reference)
            return p.labels, p.category, p.S, p.W, p.unfamiliar
        if not reference:
            X = self._check_codes(Xq, values=False)
            norms = _NO_NORMS if self.norms_ is None else np.asarray(self.norms_, dtype=np.int64)
            if W.dtype == np.int64 and norms.ndim == 1:
                status, labels, best, _, bS, bW, unfamiliar = kernels.int_explain_checked(
                    np.ascontiguousarray(X),
                    np.ascontiguousarray(W),
                    np.ascontiguousarray(norms),
                    np.asarray(self.labels_, dtype=np.int64),
                    kernels.IntRule(baseline=int(self.theta), step=int(self.step)),
                    int(self.spec.q_max),
                    want_all,
                )
                if status == 0:
                    return labels, best, bS, bW, unfamiliar
                if status == 1:
                    self._check_codes(Xq)  # raises the message of a code out of range
        Xq = self._check_codes(Xq)
        Wm = W.sum(axis=1) if self.norms_ is None else np.asarray(self.norms_, dtype=np.int64)  # (C,)
        I = self.complement(Xq)
        Sm = np.minimum(I[:, None, :], W[None]).sum(axis=2)  # (n, C)
        n = len(I)
        best = np.zeros(n, dtype=np.int64)
        bS, bW = Sm[:, 0].copy(), np.full(n, Wm[0])
        for j in range(1, len(Wm)):
            win = choice_beats(Sm[:, j], Wm[j], bS, bW)
            best[win] = j
            bS[win] = Sm[win, j]
            bW[win] = Wm[j]
        return self.labels_[best], best, bS, bW, bS < self.theta

    def _explain_without(self, Xq, excluded, *, reference: bool) -> IntPrediction:
        """:meth:`explain` among the categories not ``excluded``, their indices kept: the choice
        order is a strict weak order with ties to the lower index, so leaving a category out
        does not change the order of the others (as the hardware's ``ok`` lanes)."""
        if excluded.shape != (self.n_categories,):
            raise ValueError(f"IntSFAM excluded_ must be ({self.n_categories},) bools, not shape {excluded.shape}")
        keep = np.flatnonzero(~excluded)
        n = len(Xq)
        if len(keep) == 0:  # no category left: as an empty classifier in the hardware
            z = np.zeros(n, dtype=np.int64)
            return IntPrediction(labels=z, category=z.copy(), S=z.copy(), W=z.copy(), unfamiliar=np.ones(n, dtype=bool))
        sub = copy.copy(self)
        norms = self.weights_.sum(axis=1) if self.norms_ is None else np.asarray(self.norms_, dtype=np.int64)
        sub.weights_, sub.labels_, sub.excluded_ = self.weights_[keep], np.asarray(self.labels_)[keep], None
        sub.norms_ = None if self.norms_ is None else norms[keep]
        p = sub.explain(Xq, reference=reference)
        return IntPrediction(labels=p.labels, category=keep[p.category], S=p.S, W=p.W, unfamiliar=p.unfamiliar)

    @property
    def n_categories(self) -> int:
        return len(self.weights_)

    def to_dict(self) -> dict:
        d = {
            "rho": self.rho,
            "epsilon": self.epsilon,
            "epochs": self.n_epochs_,
            "weights": self.weights_.tolist(),
            "labels": self.labels_.tolist(),
        }
        # Written only when set, so that a model without them reads and writes as before.
        d.update({k: v for k, v in (("capacity", self.capacity), ("n_classes", self.n_classes)) if v is not None})
        return d

    @classmethod
    def from_dict(cls, d: dict, spec: FixedSpec) -> IntSFAM:
        net = cls(
            spec=spec, rho=d["rho"], epsilon=d["epsilon"], capacity=d.get("capacity"), n_classes=d.get("n_classes")
        )
        W = np.asarray(d["weights"], dtype=np.int64)
        if W.ndim != 2 or W.shape[1] != 2 * spec.m or len(d["labels"]) != len(W):
            raise ValueError(f"IntSFAM weights must be (n, {2 * spec.m}) with one label each; got {W.shape}")
        if net.capacity is not None and len(W) > net.capacity:
            raise ValueError(f"IntSFAM holds {len(W)} categories, more than its capacity {net.capacity}")
        if W.size and (W.min() < 0 or W.max() > spec.q_max):
            raise ValueError(f"IntSFAM weights must lie in [0, {spec.q_max}] for n={spec.n}")
        net.weights_, net.labels_ = W, np.asarray(d["labels"], dtype=np.int64)
        net.n_epochs_ = int(d.get("epochs", 1))
        return net


class IntNN3:
    """NN3 with quantised weights: ``A_int = relu(U_int[:, T] + V_int[:, O]) * N_int``."""

    def __init__(self, *, spec: FixedSpec, U, V):
        self.spec = spec
        self.U = np.asarray(U, dtype=np.int64)
        self.V = np.asarray(V, dtype=np.int64)
        lim = spec.weight_max
        for name, M in (("U", self.U), ("V", self.V)):
            if np.abs(M).max() > lim:
                raise ValueError(
                    f"IntNN3 {name} holds {int(np.abs(M).max())}, beyond the format's +-{lim}"
                    f" (FixedSpec weight_bound={spec.weight_bound}, weight_frac={spec.weight_frac})"
                )

    @classmethod
    def from_float(cls, nn3, spec: FixedSpec) -> IntNN3:
        scale = 1 << spec.weight_frac
        if max(np.abs(nn3.U).max(), np.abs(nn3.V).max()) > spec.weight_bound:
            raise ValueError(
                f"FixedSpec weight_bound={spec.weight_bound} is below the largest NN3 weight "
                f"{max(np.abs(nn3.U).max(), np.abs(nn3.V).max()):.6g}"
            )
        q = lambda M: np.floor(np.asarray(M) * scale + 0.5).astype(np.int64)  # noqa: E731
        return cls(spec=spec, U=q(nn3.U), V=q(nn3.V))

    def preactivation(self, t_class, o_class) -> np.ndarray:
        return column_sums(self.U, self.V, t_class, o_class)

    def activations(self, t_class, o_class, noise_int) -> np.ndarray:
        return np.maximum(self.preactivation(t_class, o_class), 0) * np.asarray(noise_int, dtype=np.int64)

    def to_dict(self) -> dict:
        return {"U": self.U.tolist(), "V": self.V.tolist()}


class FixedModel:
    """FAMNN1, FAMNN2 and NN3 in integers, with the spec that fixes their widths."""

    SOURCES = ("quantised", "trained")

    def __init__(self, *, spec: FixedSpec, famnn1: IntSFAM, famnn2: IntSFAM, nn3: IntNN3, source: str):
        if source not in self.SOURCES:
            raise ValueError(f"FixedModel source must be one of {self.SOURCES}, not {source!r}")
        self.spec, self.famnn1, self.famnn2, self.nn3, self.source = spec, famnn1, famnn2, nn3, source

    @classmethod
    def quantised(cls, model, spec: FixedSpec) -> FixedModel:
        """First way: quantise the trained float model."""
        return cls(
            spec=spec,
            famnn1=IntSFAM.from_float(model.famnn1, spec),
            famnn2=IntSFAM.from_float(model.famnn2, spec),
            nn3=IntNN3.from_float(model.nn3, spec),
            source="quantised",
        )

    @classmethod
    def trained(cls, model, data, spec: FixedSpec) -> FixedModel:
        """Second way: train SFAM on the quantised training sets (same samples as the float model)."""
        q = Quantiser(spec)
        nets = []
        for key, net in (("famnn1", model.famnn1), ("famnn2", model.famnn2)):
            X, y = data[key]
            nets.append(IntSFAM(spec=spec, rho=net.rho, epsilon=net.epsilon).fit(q(X), y, epochs=net.n_epochs_))
        return cls(spec=spec, famnn1=nets[0], famnn2=nets[1], nn3=IntNN3.from_float(model.nn3, spec), source="trained")

    def memory_bits(self) -> dict:
        return self.spec.memory_bits(
            n_categories=[self.famnn1.n_categories, self.famnn2.n_categories],
            n_classes=[S.N_TARGET_CLASSES, S.N_OBSTACLE_CLASSES],
        )

    def to_dict(self) -> dict:
        return {
            "spec": self.spec.describe()["chosen"],
            "source": self.source,
            "famnn1": self.famnn1.to_dict(),
            "famnn2": self.famnn2.to_dict(),
            "nn3": self.nn3.to_dict(),
        }

    @classmethod
    def from_dict(cls, d: dict) -> FixedModel:
        spec = FixedSpec(**d["spec"])
        return cls(
            spec=spec,
            famnn1=IntSFAM.from_dict(d["famnn1"], spec),
            famnn2=IntSFAM.from_dict(d["famnn2"], spec),
            nn3=IntNN3(spec=spec, U=d["nn3"]["U"], V=d["nn3"]["V"]),
            source=d["source"],
        )

    def decide_codes(self, xt_q, xo_q, noise_int) -> NavDecision:
        """The whole decision on integer codes (:func:`famnn.model.controller.nav_decision`): all integers.

        A reading is free when its code is ``Q``, the code of 1.0.
        """
        xo_q = np.asarray(xo_q)
        return nav_decision(
            self.famnn1,
            self.famnn2,
            self.nn3,
            x_t=np.asarray(xt_q),
            x_o=xo_q,
            free=xo_q == self.spec.q_max,
            noise=np.asarray(noise_int),
        )


def fixed_decision(d: NavDecision, spec: FixedSpec, *, xt_q, xo_q, **raw) -> Decision:
    """The controller's :class:`Decision` from an integer :class:`NavDecision` (the fixed and hdl backends).

    Activations and noise are given in real units, ``A_int / 2^(f+k)`` and ``N_int / 2^k`` (exact
    binary fractions). ``Decision.raw`` holds the integers: the codes ``xt_q`` and ``xo_q``,
    ``noise_int``, ``A_int``, and any further keyword (the hdl backend adds ``cycles``).
    """
    return Decision(
        t_class=d.t_class,
        o_class=d.o_class,
        activations=d.A / float(spec.activation_scale),
        noise=d.noise / float(spec.noise_max),
        action=d.action,
        stop=d.stop,
        unfamiliar_t=d.unfamiliar_t,
        unfamiliar_o=d.unfamiliar_o,
        turn_deg=turn_for(d.action),
        raw={"xt_q": xt_q, "xo_q": xo_q, "noise_int": d.noise, "A_int": d.A, **raw},
    )


class FixedController:
    """The fixed-point backend: quantise the readings, then decide in integers.

    ``noise`` must give integers (:class:`famnn.model.noise.LFSRNoise`). The Decision
    reports activations and noise in real units (``A_int / 2^(f+k)``,
    ``N_int / 2^k``, exact binary fractions); ``raw`` holds the integers.
    """

    def __init__(self, fixed: FixedModel, *, noise):
        self.fixed = fixed
        self.noise = noise
        self.quantiser = Quantiser(fixed.spec)
        if getattr(noise, "bits", None) != fixed.spec.noise_bits:
            raise ValueError(
                f"noise source gives {getattr(noise, 'bits', None)}-bit values; FixedSpec noise_bits is "
                f"{fixed.spec.noise_bits}"
            )

    def decide(self, obs) -> Decision:
        xt_q = self.quantiser(obs.x_t)
        xo_q = self.quantiser(obs.x_o)
        n_int = self.noise.draw_ints(len(xt_q))
        return fixed_decision(self.fixed.decide_codes(xt_q, xo_q, n_int), self.fixed.spec, xt_q=xt_q, xo_q=xo_q)
