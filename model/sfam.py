"""Simplified Fuzzy ARTMAP (SFAM) classifier.

The algorithm is the one of Carpenter et al. (1992) in the simplified form of
Kasuba (1993) that the paper uses for FAMNN1 and FAMNN2 (Section 3.3.2):

* complement coding ``I = [x, 1 - x]``;
* choice ``T_j = |I ^ w_j| / (alpha + |w_j|)``;
* vigilance (resonance) ``|I ^ w_J| >= rho |I|``;
* match tracking: on a wrong label, ``rho <- |I ^ w_J| / |I| + epsilon`` and
  the search goes on;
* learning ``w_J <- beta (I ^ w_J) + (1 - beta) w_J``;
* a new category, initialised to ``I``, when the search is exhausted.

``^`` is the component-wise minimum and ``|.|`` the L1 norm. Ties of the choice
function go to the lowest category index, everywhere.

The search is written once (:func:`resonance_search`, :func:`learn_sample`,
:func:`learn_epochs`) and shared with the integer SFAM of :mod:`famnn.model.fixed`;
only the arithmetic differs (:class:`SearchArithmetic`: :class:`FloatArithmetic`
here, :class:`famnn.model.fixed.IntArithmetic` there).

That numpy code is the readable reference. ``fit``, ``partial_fit``, ``explain`` and ``predict``
run the same search and the same winner scan compiled (:mod:`famnn.model.kernels`, where the
arithmetic is a parameter too) and give the same results to the bit; ``reference=True`` runs the
numpy code instead (tests/model/test_kernels.py holds the two together).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from famnn.model import kernels


def check_real(owner: str, name: str, value, *, low: float, high: float | None, low_open: bool = False):
    """``value`` as a float in its interval, or an error naming ``owner``, the parameter, the rule and the value."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{owner} {name} must be a real number, not {value!r}")
    value = float(value)
    bad = not np.isfinite(value) or value < low or (low_open and value == low)
    if high is not None and value > high:
        bad = True
    if bad:
        lo = "(" if low_open else "["
        hi = f"{high}]" if high is not None else "inf)"
        raise ValueError(f"{owner} {name} must lie in {lo}{low}, {hi}, not {value!r}")
    return value


def check_unit_inputs(X, *, what: str = "SFAM input") -> np.ndarray:
    """Return ``X`` as a float 2-D array, refusing anything outside [0, 1].

    NaN and infinities are refused too: a float model must never decide on
    them silently (the fixed-point quantiser saturates instead, and counts).
    """
    X = np.asarray(X, dtype=float)
    if X.ndim == 1:
        X = X[None, :]
    if X.ndim != 2:
        raise ValueError(f"{what} must be a 1-D or 2-D array, not {X.ndim}-D")
    if not np.all(np.isfinite(X)):
        bad = np.argwhere(~np.isfinite(X))[0]
        raise ValueError(f"{what} must be finite; element {tuple(int(i) for i in bad)} is {float(X[tuple(bad)])!r}")
    if X.size and (X.min() < 0.0 or X.max() > 1.0):
        bad = np.argwhere((X < 0.0) | (X > 1.0))[0]
        raise ValueError(f"{what} must lie in [0, 1]; element {tuple(int(i) for i in bad)} is {float(X[tuple(bad)])!r}")
    return X


def check_fit_options(owner: str, *, epochs, until_stable) -> None:
    """The options of ``fit`` and ``partial_fit``, shared by :class:`SFAM` and ``IntSFAM``."""
    if isinstance(epochs, bool) or not isinstance(epochs, (int, np.integer)):
        raise TypeError(f"{owner} epochs must be a positive integer, not {epochs!r}")
    if epochs < 1:
        raise ValueError(f"{owner} epochs must be a positive integer, not {epochs!r}")
    check_flag(owner, "until_stable", until_stable)


def check_flag(owner: str, name: str, value) -> bool:
    """``value`` as a bool, or a TypeError naming ``owner`` and the parameter."""
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{owner} {name} must be True or False, not {value!r}")
    return bool(value)


def check_labels(owner: str, y, X: np.ndarray, *, x_name: str = "X") -> np.ndarray:
    """``y`` as a 1-D integer array with one label per row of ``X``."""
    y = np.asarray(y)
    if y.ndim != 1 or len(y) != len(X):
        raise ValueError(
            f"{owner} y must be a 1-D array with one label per row of {x_name}; "
            f"got y of shape {y.shape} for {x_name} of shape {X.shape}"
        )
    if not np.issubdtype(y.dtype, np.integer):
        raise TypeError(f"{owner} labels must be integers, not {y.dtype}")
    return y


def complement_code(X) -> np.ndarray:
    """Complement coding ``I = [x, 1 - x]`` (Carpenter et al., 1992), so ``|I| = M``."""
    X = check_unit_inputs(X)
    return np.concatenate([X, 1.0 - X], axis=1)


# -- the search, shared by the float and the integer SFAM ----------------------------------------


class SearchArithmetic(Protocol):
    """The arithmetic of one SFAM: everything in which the float and the integer search differ.

    Attributes
    ----------
    baseline : the vigilance threshold a search starts from (``rho``, or ``theta = ceil(rho M Q)``).
    step : the match-tracking increment (``epsilon``, or ``ceil(epsilon M Q)``).
    dtype : the weights' dtype (float64 or int64).
    """

    baseline: float | int
    step: float | int
    dtype: type

    def order(self, S: np.ndarray, norms: np.ndarray):
        """Category indices in decreasing choice, from ``S_j = |I ^ w_j|`` and ``|w_j|``; ties to the lowest index."""

    def match(self, S: np.ndarray) -> np.ndarray:
        """What the vigilance test compares with the threshold: ``S_j / |I|``, or ``S_j`` itself."""

    def learn(self, I: np.ndarray, w: np.ndarray) -> np.ndarray:
        """The new weights of a category that resonates with ``I`` and carries its label."""

    def rule(self):
        """The same arithmetic for the compiled kernels: a :class:`famnn.model.kernels.FloatRule` or ``IntRule``."""

    def kernel_ready(self, width: int, *arrays: np.ndarray) -> bool:
        """True when the kernels give this arithmetic's results on rows of ``width`` terms from ``arrays``."""


class FloatArithmetic:
    """The float SFAM's arithmetic, in double precision.

    * order: decreasing ``T_j = S_j / (alpha + |w_j|)``, a stable sort, so ties go to the lowest index;
    * vigilance: ``S_j / M >= rho`` (``|I| = M`` under complement coding);
    * match tracking: ``rho <- S_J / M + epsilon``;
    * learning: ``w <- beta (I ^ w) + (1 - beta) w``.
    """

    dtype = np.float64

    def __init__(self, *, m: int, rho: float, alpha: float, beta: float, epsilon: float):
        self.norm_I = float(m)
        self.baseline, self.step = rho, epsilon
        self.alpha, self.beta = alpha, beta

    def order(self, S, norms):
        return np.argsort(-(S / (self.alpha + norms)), kind="stable")

    def match(self, S):
        return S / self.norm_I

    def learn(self, I, w):
        return self.beta * np.minimum(I, w) + (1.0 - self.beta) * w

    def rule(self) -> kernels.FloatRule:
        return kernels.FloatRule(
            baseline=float(self.baseline),
            step=float(self.step),
            alpha=float(self.alpha),
            beta=float(self.beta),
            norm_I=self.norm_I,
        )

    def kernel_ready(self, width, *arrays):
        return (
            width <= kernels.MAX_WIDTH and all(a.dtype == np.float64 for a in arrays) and kernels.float_ready(*arrays)
        )


def resonance_search(order, match, labels, label, *, threshold, step) -> int:
    """The category that learns a sample: the first of ``order`` that resonates and carries ``label``.

    Parameters
    ----------
    order : sequence of int
        Candidate categories, in decreasing choice.
    match : (C,) array
        Each category's match, in the units of ``threshold`` (:meth:`SearchArithmetic.match`).
    labels : (C,) int array
        Each category's class.
    label : int
        The sample's class.
    threshold, step : number
        The baseline vigilance and the match-tracking increment.

    Returns
    -------
    int
        The category's index, or -1 when the search is exhausted (a new category is due).

    Notes
    -----
    A candidate ``J`` resonates when ``match[J] >= threshold``. One that does not is skipped, and
    the search goes on: candidates come in decreasing choice, not in decreasing match. One that
    resonates with a wrong label raises the threshold to ``match[J] + step`` (match tracking, MT+)
    before the search goes on.
    """
    for J in order:
        m = match[J]
        if m < threshold:
            continue
        if labels[J] == label:
            return int(J)
        threshold = m + step  # match tracking
    return -1


def learn_sample(weights, labels, n: int, I, label: int, arithmetic: SearchArithmetic) -> tuple[int, bool, bool]:
    """Present one complement-coded input ``I`` with its ``label``, in place.

    Parameters
    ----------
    weights : (capacity, 2M) array
        Rows ``0..n-1`` are the committed categories; the rest is room for new ones.
    labels : (capacity,) int array
        The committed categories' classes in ``0..n-1``.
    n : int
        The number of committed categories.
    I, label :
        The sample, complement coded, and its class.
    arithmetic : SearchArithmetic

    Returns
    -------
    (J, created, moved) : (int, bool, bool)
        The category that learnt the sample (``J == n`` for a new one); whether it was committed
        now; whether its weights changed. ``J = -1`` when the search is exhausted and there is no
        room left (``n == capacity``): the sample is refused, and nothing is written.
    """
    J = -1
    if n:
        W = weights[:n]
        S = np.minimum(W, I).sum(axis=1)
        J = resonance_search(
            arithmetic.order(S, W.sum(axis=1)),
            arithmetic.match(S),
            labels,
            label,
            threshold=arithmetic.baseline,
            step=arithmetic.step,
        )
    if J >= 0:
        new = arithmetic.learn(I, weights[J])
        moved = not np.array_equal(new, weights[J])
        weights[J] = new
        return J, False, moved
    if n == len(weights):
        return -1, False, False
    weights[n] = I
    labels[n] = label
    return n, True, True


def learn_epochs(
    weights,
    labels,
    I_all,
    y,
    arithmetic: SearchArithmetic,
    *,
    epochs: int,
    until_stable: bool,
    history,
    capacity: int | None = None,
    n_classes: int | None = None,
    reference: bool = False,
) -> tuple[np.ndarray, np.ndarray, int, int]:
    """SFAM learning over ``epochs`` passes of ``(I_all, y)``, starting from the categories ``(weights, labels)``.

    Returns the new ``(weights, labels, epochs_run, refused)``; the arguments are not changed.
    ``until_stable`` stops after the first pass that neither commits a category nor changes a
    weight; ``history``, if a list, receives ``(sample_index, category, created)`` per sample,
    with ``category = -1`` for a refused sample.

    Without ``capacity`` the category memory grows as needed. With it, the memory holds
    ``capacity`` categories, as the hardware's does: a sample that no category accepts when the
    memory is full is refused, and nothing is written. With ``n_classes``, a sample whose label
    is not a class ``1 .. n_classes`` (what the hardware's label memory can hold) is refused the
    same way, before any search. ``refused`` counts the refused samples.

    The loop below is the readable reference. Unless ``reference`` is True, the compiled
    :func:`famnn.model.kernels.learn_epochs` runs it instead, with ``arithmetic.rule()``, whenever
    the arithmetic says that the kernel reproduces it on these arrays (``kernel_ready``); the
    results are the same to the bit.
    """
    n = len(weights)
    if capacity is not None and n > capacity:
        raise ValueError(f"SFAM capacity {capacity} is below the {n} categories already learnt")
    if not reference:
        fast = _learn_compiled(
            weights, labels, I_all, y, arithmetic, epochs, until_stable, capacity, n_classes, history
        )
        if fast is not None:
            return fast
    size = capacity if capacity is not None else max(2 * n, 16)
    W = np.empty((size, I_all.shape[1]), dtype=arithmetic.dtype)
    L = np.empty(size, dtype=np.int64)
    W[:n], L[:n] = weights, labels
    run = refused = 0
    for _ in range(epochs):
        changed = False
        for k in range(len(I_all)):
            label = int(y[k])
            if n_classes is not None and not 1 <= label <= n_classes:
                J, created, moved = -1, False, False
            else:
                if capacity is None and n == len(W):  # no capacity limit: make room before the sample may need it
                    W = np.concatenate([W, np.empty_like(W)])
                    L = np.concatenate([L, np.empty_like(L)])
                J, created, moved = learn_sample(W, L, n, I_all[k], label, arithmetic)
            n += created
            refused += J < 0
            changed |= created or moved
            if history is not None:
                history.append((k, J, created))
        run += 1
        if until_stable and not changed:
            break
    return W[:n].copy(), L[:n].copy(), run, refused


def _learn_compiled(weights, labels, I_all, y, arithmetic, epochs, until_stable, capacity, n_classes, history):
    """:func:`learn_epochs` by the compiled kernel, or None where the kernel does not take these arguments."""
    dtype = getattr(arithmetic, "dtype", None)
    if not hasattr(arithmetic, "rule") or np.asarray(I_all).dtype != dtype or np.asarray(y).dtype.kind not in "iu":
        return None
    y = np.asarray(y)
    if y.dtype == np.uint64 and y.size and y.max() > np.iinfo(np.int64).max:
        return None
    W0 = np.ascontiguousarray(weights, dtype=dtype)
    I_all = np.ascontiguousarray(I_all)
    if not arithmetic.kernel_ready(I_all.shape[1], W0, I_all):
        return None
    W, L, run, refused, hist = kernels.learn_epochs(
        W0,
        np.ascontiguousarray(labels, dtype=np.int64),
        I_all,
        np.ascontiguousarray(y, dtype=np.int64),
        arithmetic.rule(),
        int(epochs),
        bool(until_stable),
        -1 if capacity is None else int(capacity),
        -1 if n_classes is None else int(n_classes),
        history is not None,
    )
    if history is not None:
        history.extend((k, J, bool(c)) for k, J, c in hist.tolist())
    return W, L, run, refused


@dataclass(frozen=True)
class Prediction:
    """What an SFAM answers for a batch of inputs.

    Attributes
    ----------
    labels : (n,) int array, the class of the winning category.
    category : (n,) int array, the index of the winning category.
    choice : (n,) float array, its choice value ``T_J``.
    match : (n,) float array, ``|I ^ w_J| / |I|``.
    unfamiliar : (n,) bool array, True where the winner fails the baseline
        vigilance ``rho``: the input lies far from everything learnt.
    """

    labels: np.ndarray
    category: np.ndarray
    choice: np.ndarray
    match: np.ndarray
    unfamiliar: np.ndarray


class SFAM:
    """Simplified Fuzzy ARTMAP classifier with an sklearn-like interface.

    Parameters
    ----------
    rho : float in [0, 1]
        Baseline vigilance. The paper uses 0.4 (FAMNN1) and 0.25 (FAMNN2).
    alpha : float > 0
        Choice parameter; the paper uses 1e-7. A small alpha makes the choice
        prefer the smallest box that contains the input.
    beta : float in (0, 1]
        Learning rate; 1.0 is fast learning, as in the paper.
    epsilon : float >= 0
        Match-tracking increment; the paper uses 1e-4.

    Attributes
    ----------
    weights_ : (n_categories, 2M) float array
    labels_ : (n_categories,) int array, the class of each category
    n_epochs_ : int, the epochs run by the last ``fit`` (and the ``partial_fit`` calls since)

    Notes
    -----
    For complement-coded inputs ``|I| = M``, so the vigilance test reads
    ``|I ^ w_J| >= rho M``. A category's weights describe a box
    ``[u, v]`` with ``u = w[:M]`` and ``v = 1 - w[M:]``; ``|w| = M - |v - u|``.
    With fast learning (beta = 1) a box only ever grows, so weights never grow.
    """

    def __init__(self, *, rho: float, alpha: float = 1e-7, beta: float = 1.0, epsilon: float = 1e-4):
        self.rho = check_real("SFAM", "rho", rho, low=0.0, high=1.0)
        self.alpha = check_real("SFAM", "alpha", alpha, low=0.0, high=None, low_open=True)
        self.beta = check_real("SFAM", "beta", beta, low=0.0, high=1.0, low_open=True)
        self.epsilon = check_real("SFAM", "epsilon", epsilon, low=0.0, high=None)
        self.weights_ = None
        self.labels_ = None
        self.n_epochs_ = 0

    def arithmetic(self, m: int) -> FloatArithmetic:
        """The search arithmetic of this SFAM for inputs of ``m`` components."""
        return FloatArithmetic(m=m, rho=self.rho, alpha=self.alpha, beta=self.beta, epsilon=self.epsilon)

    # -- learning ---------------------------------------------------------
    def fit(
        self, X, y, *, epochs: int = 1, until_stable: bool = False, history: list | None = None, reference: bool = False
    ):
        """Learn ``X`` (n, M) with labels ``y`` (n,), from scratch.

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
            X, y, epochs=epochs, until_stable=until_stable, history=history, keep=False, reference=reference
        )

    def partial_fit(
        self, X, y, *, epochs: int = 1, until_stable: bool = False, history: list | None = None, reference: bool = False
    ):
        """Like :meth:`fit`, but keep the categories already learnt."""
        return self._learn(
            X, y, epochs=epochs, until_stable=until_stable, history=history, keep=True, reference=reference
        )

    def _learn(self, X, y, *, epochs, until_stable, history, keep: bool, reference: bool):
        check_fit_options("SFAM", epochs=epochs, until_stable=until_stable)
        reference = check_flag("SFAM", "reference", reference)
        X = check_unit_inputs(X)
        y = check_labels("SFAM", y, X)
        M = X.shape[1]
        if not keep or self.weights_ is None:
            W, L, epochs_before = np.zeros((0, 2 * M)), np.zeros(0, dtype=np.int64), 0
        elif self.weights_.shape[1] != 2 * M:
            raise ValueError(f"SFAM input width {M} does not match the {self.weights_.shape[1] // 2} already learnt")
        else:
            W, L, epochs_before = self.weights_, self.labels_, self.n_epochs_
        self.weights_, self.labels_, run, _ = learn_epochs(
            W,
            L,
            np.concatenate([X, 1.0 - X], axis=1),
            y,
            self.arithmetic(M),
            epochs=epochs,
            until_stable=until_stable,
            history=history,
            reference=reference,
        )
        self.n_epochs_ = epochs_before + run
        return self

    # -- recall -----------------------------------------------------------
    def _check_fitted(self):
        if self.weights_ is None or len(self.weights_) == 0:
            raise RuntimeError("SFAM is not fitted: call fit(X, y) first")

    def explain(self, X, *, reference: bool = False) -> Prediction:
        """Winner, choice, match and the unfamiliar flag for each row of ``X``.

        ``reference=True`` computes it with the numpy code below instead of the compiled
        :func:`famnn.model.kernels.explain`; the two agree to the bit.
        """
        labels, J, T, match, unfamiliar = self._winners(X, reference=reference, want_all=True)
        return Prediction(labels=labels, category=J, choice=T, match=match, unfamiliar=unfamiliar)

    def predict(self, X, *, reference: bool = False) -> np.ndarray:
        """Class of the category with the highest choice for each row of ``X`` (``reference``: see :meth:`explain`)."""
        return self._winners(X, reference=reference, want_all=False)[0]

    def _winners(self, X, *, reference, want_all: bool):
        """``(labels, category, choice, match, unfamiliar)`` of :meth:`explain`; without ``want_all``, the labels.

        The compiled path checks the inputs (finite, in [0, 1]) and the weights (no NaN) in the kernel's
        own call (:func:`famnn.model.kernels.float_explain_checked`) and copies nothing that is float64
        and contiguous already (issue 15: a call's fixed cost). A bad input is then reported by
        :func:`check_unit_inputs`, with the same message.
        """
        reference = check_flag("SFAM", "reference", reference)
        self._check_fitted()
        M = self.weights_.shape[1] // 2
        if not reference:
            Xf = np.asarray(X, dtype=float)
            if Xf.ndim == 1:
                Xf = Xf[None, :]
            if Xf.ndim == 2 and Xf.shape[1] == M and self.weights_.dtype == np.float64:
                status, labels, J, T, S, _, unfamiliar = kernels.float_explain_checked(
                    np.ascontiguousarray(Xf),
                    np.ascontiguousarray(self.weights_),
                    self.labels_,
                    self.arithmetic(M).rule(),
                    want_all,
                )
                if status == 0:
                    return labels, J, T, S / M, unfamiliar
        X = check_unit_inputs(X)  # the message of a bad input
        if X.shape[1] != M:
            raise ValueError(f"SFAM input width must be {M}, not {X.shape[1]}")
        I = np.concatenate([X, 1.0 - X], axis=1)
        mins = np.minimum(I[:, None, :], self.weights_[None, :, :]).sum(axis=2)
        T = mins / (self.alpha + self.weights_.sum(axis=1))[None, :]
        J = np.argmax(T, axis=1)  # argmax returns the first maximum: lowest index
        rows = np.arange(len(X))
        match = mins[rows, J] / M
        return self.labels_[J], J, T[rows, J], match, match < self.rho

    def score(self, X, y) -> float:
        """Share of rows of ``X`` whose predicted class equals ``y``."""
        return float(np.mean(self.predict(X) == np.asarray(y)))

    @property
    def n_categories(self) -> int:
        return 0 if self.weights_ is None else len(self.weights_)

    # -- persistence ------------------------------------------------------
    def to_dict(self) -> dict:
        self._check_fitted()
        return {
            "rho": self.rho,
            "alpha": self.alpha,
            "beta": self.beta,
            "epsilon": self.epsilon,
            "epochs": self.n_epochs_,
            "weights": self.weights_.tolist(),
            "labels": self.labels_.tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict) -> SFAM:
        net = cls(rho=d["rho"], alpha=d["alpha"], beta=d["beta"], epsilon=d["epsilon"])
        W = np.asarray(d["weights"], dtype=float)
        L = np.asarray(d["labels"], dtype=np.int64)
        if W.ndim != 2 or W.shape[1] % 2 or len(L) != len(W):
            raise ValueError(
                f"SFAM weights must be (n, 2M) with one label per row; got weights {W.shape}, labels {L.shape}"
            )
        net.weights_, net.labels_, net.n_epochs_ = W, L, int(d.get("epochs", 1))
        return net
