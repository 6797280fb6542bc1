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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def _check_real(name: str, value, *, low: float, high: float | None, low_open: bool = False):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"SFAM {name} must be a real number, not {value!r}")
    value = float(value)
    bad = not np.isfinite(value) or value < low or (low_open and value == low)
    if high is not None and value > high:
        bad = True
    if bad:
        lo = "(" if low_open else "["
        hi = f"{high}]" if high is not None else "inf)"
        raise ValueError(f"SFAM {name} must lie in {lo}{low}, {hi}, not {value!r}")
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


def complement_code(X) -> np.ndarray:
    """Complement coding ``I = [x, 1 - x]`` (Carpenter et al., 1992), so ``|I| = M``."""
    X = check_unit_inputs(X)
    return np.concatenate([X, 1.0 - X], axis=1)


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
    n_epochs_ : int, the epochs run by the last ``fit``

    Notes
    -----
    For complement-coded inputs ``|I| = M``, so the vigilance test reads
    ``|I ^ w_J| >= rho M``. A category's weights describe a box
    ``[u, v]`` with ``u = w[:M]`` and ``v = 1 - w[M:]``; ``|w| = M - |v - u|``.
    With fast learning (beta = 1) a box only ever grows, so weights never grow.
    """

    def __init__(self, *, rho: float, alpha: float = 1e-7, beta: float = 1.0, epsilon: float = 1e-4):
        self.rho = _check_real("rho", rho, low=0.0, high=1.0)
        self.alpha = _check_real("alpha", alpha, low=0.0, high=None, low_open=True)
        self.beta = _check_real("beta", beta, low=0.0, high=1.0, low_open=True)
        self.epsilon = _check_real("epsilon", epsilon, low=0.0, high=None)
        self.weights_ = None
        self.labels_ = None
        self.n_epochs_ = 0

    # -- learning ---------------------------------------------------------
    def fit(self, X, y, *, epochs: int = 1, until_stable: bool = False, history: list | None = None):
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
        """
        self.weights_ = None
        self.labels_ = None
        self.n_epochs_ = 0
        return self.partial_fit(X, y, epochs=epochs, until_stable=until_stable, history=history)

    def partial_fit(self, X, y, *, epochs: int = 1, until_stable: bool = False, history=None):
        """Like :meth:`fit`, but keep the categories already learnt."""
        if isinstance(epochs, bool) or not isinstance(epochs, (int, np.integer)) or epochs < 1:
            raise ValueError(f"SFAM epochs must be a positive integer, not {epochs!r}")
        X = check_unit_inputs(X)
        y = np.asarray(y)
        if y.ndim != 1 or len(y) != len(X):
            raise ValueError(
                f"SFAM y must be a 1-D array with one label per row of X; "
                f"got y of shape {y.shape} for X of shape {X.shape}"
            )
        if not np.issubdtype(y.dtype, np.integer):
            raise TypeError(f"SFAM labels must be integers, not {y.dtype}")
        M = X.shape[1]
        if self.weights_ is not None and self.weights_.shape[1] != 2 * M:
            raise ValueError(f"SFAM input width {M} does not match the {self.weights_.shape[1] // 2} already learnt")
        I_all = np.concatenate([X, 1.0 - X], axis=1)
        W = [] if self.weights_ is None else [w for w in self.weights_]
        L = [] if self.labels_ is None else [int(c) for c in self.labels_]
        for _ in range(epochs):
            changed = False
            for n, (I, label) in enumerate(zip(I_all, y)):
                J, created, moved = self._learn_one(W, L, I, int(label))
                changed |= created or moved
                if history is not None:
                    history.append((n, J, created))
            self.n_epochs_ += 1
            if until_stable and not changed:
                break
        self.weights_ = np.array(W, dtype=float).reshape(len(W), 2 * M)
        self.labels_ = np.array(L, dtype=np.int64)
        return self

    def _learn_one(self, W, L, I, label):
        M = len(I) // 2
        norm_I = float(M)  # |I| = M under complement coding
        rho = self.rho
        if W:
            Wa = np.array(W)
            mins = np.minimum(Wa, I).sum(axis=1)
            T = mins / (self.alpha + Wa.sum(axis=1))
            # Stable sort by descending choice: ties go to the lowest index.
            order = np.argsort(-T, kind="stable")
            for J in order:
                match = mins[J] / norm_I
                if match < rho:
                    # Candidates come in decreasing T, not decreasing match:
                    # a later one may still resonate, so keep searching.
                    continue
                if L[J] == label:
                    new = self.beta * np.minimum(I, W[J]) + (1.0 - self.beta) * W[J]
                    moved = not np.array_equal(new, W[J])
                    W[J] = new
                    return int(J), False, moved
                rho = match + self.epsilon  # match tracking
        W.append(I.copy())
        L.append(label)
        return len(W) - 1, True, True

    # -- recall -----------------------------------------------------------
    def _check_fitted(self):
        if self.weights_ is None or len(self.weights_) == 0:
            raise RuntimeError("SFAM is not fitted: call fit(X, y) first")

    def explain(self, X) -> Prediction:
        """Winner, choice, match and the unfamiliar flag for each row of ``X``."""
        self._check_fitted()
        X = check_unit_inputs(X)
        M = self.weights_.shape[1] // 2
        if X.shape[1] != M:
            raise ValueError(f"SFAM input width must be {M}, not {X.shape[1]}")
        I = np.concatenate([X, 1.0 - X], axis=1)
        mins = np.minimum(I[:, None, :], self.weights_[None, :, :]).sum(axis=2)
        T = mins / (self.alpha + self.weights_.sum(axis=1))[None, :]
        J = np.argmax(T, axis=1)  # argmax returns the first maximum: lowest index
        rows = np.arange(len(X))
        match = mins[rows, J] / M
        return Prediction(
            labels=self.labels_[J],
            category=J,
            choice=T[rows, J],
            match=match,
            unfamiliar=match < self.rho,
        )

    def predict(self, X) -> np.ndarray:
        """Class of the category with the highest choice, for each row of ``X``."""
        return self.explain(X).labels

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
