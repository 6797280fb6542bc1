"""Compiled SFAM kernels (numba): the search of :mod:`famnn.model.sfam` and the winners of ``explain``.

The kernels compute what the readable numpy code of :mod:`famnn.model.sfam` and
:mod:`famnn.model.fixed` computes, bit for bit, and the tests pin them to it
(tests/model/test_kernels.py). As there, the search is written once (:func:`learn_epochs`) and
the winner scan once (:func:`explain`); the arithmetic is a parameter, a *rule*:
:class:`FloatRule` (``FloatArithmetic.rule()``) or :class:`IntRule` (``IntArithmetic.rule()``).
Each operation in which the two differ is one function with an implementation per rule
(:func:`numba.extending.overload`), chosen when numba compiles a kernel for that rule.

Notes
-----
Floating point is reproduced operation by operation:

* ``np.minimum(a, b)`` is ``a if a < b else b`` (:func:`_nmin`), which is also what it does
  with two zeros of opposite sign: it returns ``b``. Python's ``min`` would return ``a``.
* numpy sums a contiguous row from ``+0.0`` with its pairwise routine (``pairwise_sum``,
  numpy/_core/src/umath/loops_utils.h.src): fewer than 8 terms in order; up to 128 terms in
  eight accumulators ``r[i] = a[i] + a[i + 8] + ...``, then ``((r0 + r1) + (r2 + r3)) + ((r4 +
  r5) + (r6 + r7))``, then the remaining terms in order. ``np.minimum(W, I).sum(axis=1)``,
  ``W.sum(axis=1)`` and the ``(n, C, 2M)`` sum of ``SFAM.explain`` all sum so;
  :func:`_pairwise` does the same, for rows of at most :data:`MAX_WIDTH` terms (a wider row
  goes to the numpy code).
* The helpers (:func:`_nmin`, :func:`_pairwise`, ...) and the rules' operations are inlined into
  the kernels by numba (``inline="always"``): called, they cost a call per component, and the
  float fit ran at a seventh of its speed (docs/speed.md).
* numba compiles without ``fastmath``: no reassociation and no fused multiply-add, so
  ``S / (alpha + N)``, ``S / M`` and ``beta * min(I, w) + (1 - beta) * w`` round as numpy's do.
* The float search order is ``argsort(-T, kind="stable")``. The kernel visits the candidates
  lazily (the next is the first maximum of ``T`` among those not yet visited), which is the
  same sequence, and sorts the rest (a stable merge sort) only when a search goes past
  :data:`LAZY_VISITS` candidates.
* A NaN weight would make ``np.minimum`` and :func:`_nmin` differ; the callers send such
  weights to the numpy code (:func:`float_ready`). Inputs are finite by the models' checks.

Integer arithmetic is exact in any order; the order of candidates and the tie rules are those
of ``IntArithmetic.order`` and ``choice_beats``, and the callers check that every product fits
in 64 bits (:func:`int_ready`).

Every kernel is compiled on its first call and cached (``cache=True``: numba's cache beside this
file, or in ``NUMBA_CACHE_DIR``), so an installation compiles once (:func:`warm_up`) and every
later process loads the machine code. docs/speed.md gives the times.
"""

from __future__ import annotations

import warnings
from collections import namedtuple

import numpy as np
from numba import njit
from numba.core.errors import NumbaIRAssumptionWarning
from numba.extending import overload

# Inlining the rules' operations (``inline="always"`` below) makes numba's internal SSA check warn
# that inlined loop variables are "not in scope", once per variable, while it compiles; the check
# is pedantic (numba says so in the message) and the tests pin the results. Only that warning.
warnings.filterwarnings("ignore", category=NumbaIRAssumptionWarning)

# -- the two arithmetics ---------------------------------------------------------------------------

FloatRule = namedtuple("FloatRule", ["baseline", "step", "alpha", "beta", "norm_I"])
FloatRule.__doc__ = """:class:`famnn.model.sfam.FloatArithmetic` for the kernels; every field is a float.

Vigilance ``baseline = rho``, match tracking ``step = epsilon``, choice ``S / (alpha + N)``,
match ``S / norm_I``, learning ``beta min(I, w) + (1 - beta) w``."""

IntRule = namedtuple("IntRule", ["baseline", "step"])
IntRule.__doc__ = """:class:`famnn.model.fixed.IntArithmetic` for the kernels; every field is an int.

Vigilance ``baseline = theta``, match tracking ``step``, choice by cross products (alpha
infinitesimal), match ``S`` itself, learning ``min(I, w)``."""

MAX_WIDTH = 128  # the widest row (2M) the kernels take: numpy sums up to 128 terms in one pairwise block
LAZY_VISITS = 8  # candidates a search visits one by one before it sorts the rest
BLOCK = 256  # samples per block in explain: categories outside, the samples of a block in SIMD lanes


def float_ready(*arrays) -> bool:
    """True when the float kernels reproduce numpy on these arrays: no NaN (inputs are checked finite)."""
    return not any(np.isnan(a).any() for a in arrays)


def int_ready(width: int, *arrays) -> bool:
    """True when every cross product of sums of ``width`` terms of these arrays fits in 64 bits, with room."""
    # max |a| in Python ints: np.abs(-2**63) is -2**63 in int64, which would pass for small
    top = max((max(int(a.max()), -int(a.min())) for a in arrays if a.size), default=0)
    return (width * top) ** 2 < 2**62


def _is_float(rule) -> bool:
    return getattr(rule, "instance_class", None) is FloatRule


def _is_int(rule) -> bool:
    return getattr(rule, "instance_class", None) is IntRule


# -- float helpers: numpy's operations ---------------------------------------------------------------


@njit(cache=True, error_model="numpy", inline="always")
def _nmin(a, b):
    """``np.minimum(a, b)`` for numbers that are not NaN (equal zeros: ``b``)."""
    return a if a < b else b


@njit(cache=True, error_model="numpy", inline="always")
def _pairwise(a, b, lo, n):
    """numpy's ``np.minimum(a, b)[lo : lo + n].sum()``, ``n <= MAX_WIDTH``: from +0.0, pairwise."""
    if n < 8:
        s = 0.0
        for k in range(lo, lo + n):
            s += _nmin(a[k], b[k])
        return s
    r0 = _nmin(a[lo], b[lo])
    r1 = _nmin(a[lo + 1], b[lo + 1])
    r2 = _nmin(a[lo + 2], b[lo + 2])
    r3 = _nmin(a[lo + 3], b[lo + 3])
    r4 = _nmin(a[lo + 4], b[lo + 4])
    r5 = _nmin(a[lo + 5], b[lo + 5])
    r6 = _nmin(a[lo + 6], b[lo + 6])
    r7 = _nmin(a[lo + 7], b[lo + 7])
    i = lo + 8
    end = lo + n - (n % 8)
    while i < end:
        r0 += _nmin(a[i], b[i])
        r1 += _nmin(a[i + 1], b[i + 1])
        r2 += _nmin(a[i + 2], b[i + 2])
        r3 += _nmin(a[i + 3], b[i + 3])
        r4 += _nmin(a[i + 4], b[i + 4])
        r5 += _nmin(a[i + 5], b[i + 5])
        r6 += _nmin(a[i + 6], b[i + 6])
        r7 += _nmin(a[i + 7], b[i + 7])
        i += 8
    s = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < lo + n:
        s += _nmin(a[i], b[i])
        i += 1
    return 0.0 + s  # the reduction starts from +0.0: a sum of negative zeros is +0.0


@njit(cache=True, error_model="numpy", inline="always")
def _pairwise_row(a, b):
    """``np.minimum(a, b).sum()`` of two rows; the paper's width (10 terms) written out, same operations."""
    if len(a) == 10:
        s = ((_nmin(a[0], b[0]) + _nmin(a[1], b[1])) + (_nmin(a[2], b[2]) + _nmin(a[3], b[3]))) + (
            (_nmin(a[4], b[4]) + _nmin(a[5], b[5])) + (_nmin(a[6], b[6]) + _nmin(a[7], b[7]))
        )
        s += _nmin(a[8], b[8])
        return 0.0 + (s + _nmin(a[9], b[9]))
    return _pairwise(a, b, 0, len(a))


# -- the operations in which the two arithmetics differ: one function each, one implementation per rule --
# The Python functions only name the operation; numba compiles the implementation the overload returns.


def _min_sum(rule, I, w):
    """``S = |I ^ w|`` as ``learn_sample`` computes it: ``np.minimum(W, I).sum(axis=1)``."""


@overload(_min_sum, inline="always")
def _ov_min_sum(rule, I, w):
    if _is_float(rule):
        return lambda rule, I, w: _pairwise_row(w, I)
    if _is_int(rule):

        def impl(rule, I, w):
            s = 0
            for k in range(len(w)):
                s += min(w[k], I[k])
            return s

        return impl


def _sum(rule, w):
    """``N = |w|`` as numpy sums a row."""


@overload(_sum, inline="always")
def _ov_sum(rule, w):
    if _is_float(rule):
        return lambda rule, w: _pairwise_row(w, w)  # min(w, w) = w: the same additions as w.sum()
    if _is_int(rule):

        def impl(rule, w):
            s = 0
            for k in range(len(w)):
                s += w[k]
            return s

        return impl


def _lane_min_sums(rule, It, w, out, nb):
    """``out[b] = |I_b ^ w|`` for the ``nb`` samples of a block, as explain's ``np.minimum(I, W).sum(axis=2)``."""


@overload(_lane_min_sums, inline="always")
def _ov_lane_min_sums(rule, It, w, out, nb):
    if _is_float(rule):
        return lambda rule, It, w, out, nb: _lane_pairwise(It, w, out, nb)
    if _is_int(rule):

        def impl(rule, It, w, out, nb):
            for b in range(nb):
                out[b] = 0
            for k in range(len(w)):  # exact, so in any order: samples in the inner loop
                wk = w[k]
                for b in range(nb):
                    out[b] += min(It[k, b], wk)

        return impl


@njit(cache=True, error_model="numpy", inline="always")
def _lane_pairwise(It, w, out, nb):
    """The float :func:`_lane_min_sums`: the paper's width written out (samples in SIMD lanes), else row by row."""
    D = len(w)
    if D == 10:
        w0, w1, w2, w3, w4 = w[0], w[1], w[2], w[3], w[4]
        w5, w6, w7, w8, w9 = w[5], w[6], w[7], w[8], w[9]
        for b in range(nb):
            s = ((_nmin(It[0, b], w0) + _nmin(It[1, b], w1)) + (_nmin(It[2, b], w2) + _nmin(It[3, b], w3))) + (
                (_nmin(It[4, b], w4) + _nmin(It[5, b], w5)) + (_nmin(It[6, b], w6) + _nmin(It[7, b], w7))
            )
            s += _nmin(It[8, b], w8)
            out[b] = 0.0 + (s + _nmin(It[9, b], w9))
        return
    col = np.empty(D)
    wc = np.ascontiguousarray(w)
    for b in range(nb):
        for k in range(D):
            col[k] = It[k, b]
        out[b] = _pairwise(col, wc, 0, D)


def _choice(rule, S, N):
    """The float choice ``T = S / (alpha + N)``; the integer rule compares ``(S, N)`` themselves (0.0 here)."""


@overload(_choice, inline="always")
def _ov_choice(rule, S, N):
    if _is_float(rule):
        return lambda rule, S, N: S / (rule.alpha + N)
    if _is_int(rule):
        return lambda rule, S, N: 0.0


def _precedes(rule, Ta, Sa, Na, Tb, Sb, Nb):
    """True where candidate a comes strictly before b in the learning search (``SearchArithmetic.order``).

    Float: ``T_a > T_b``. Integer: ``Fraction(S_a, N_a)`` (0 when ``N_a = 0``) above ``Fraction(S_b,
    N_b)``, or equal to it with ``S_a > S_b``; by cross products, minding the denominators' signs.
    Candidates that precede each other in neither way keep their index order.
    """


@overload(_precedes, inline="always")
def _ov_precedes(rule, Ta, Sa, Na, Tb, Sb, Nb):
    if _is_float(rule):
        return lambda rule, Ta, Sa, Na, Tb, Sb, Nb: Ta > Tb
    if _is_int(rule):

        def impl(rule, Ta, Sa, Na, Tb, Sb, Nb):
            pa, qa = (Sa, Na) if Na != 0 else (0, 1)
            pb, qb = (Sb, Nb) if Nb != 0 else (0, 1)
            d = pa * qb - pb * qa  # (pa / qa - pb / qb) * qa * qb
            if (qa < 0) != (qb < 0):
                d = -d
            return d > 0 or (d == 0 and Sa > Sb)

        return impl


def _beats(rule, Ta, Sa, Na, Tb, Sb, Nb):
    """True where candidate a replaces the best so far b in explain's scan (categories in index order).

    Float: ``T_a > T_b`` (``np.argmax``: the first maximum). Integer: ``famnn.model.fixed.choice_beats``.
    """


@overload(_beats, inline="always")
def _ov_beats(rule, Ta, Sa, Na, Tb, Sb, Nb):
    if _is_float(rule):
        return lambda rule, Ta, Sa, Na, Tb, Sb, Nb: Ta > Tb
    if _is_int(rule):

        def impl(rule, Ta, Sa, Na, Tb, Sb, Nb):
            lhs = Sa * Nb
            rhs = Sb * Na
            return (lhs > rhs) | ((lhs == rhs) & (Sa > Sb))

        return impl


def _match(rule, S):
    """What vigilance compares with the threshold: ``S / |I|`` (float) or ``S`` (integer)."""


@overload(_match, inline="always")
def _ov_match(rule, S):
    if _is_float(rule):
        return lambda rule, S: S / rule.norm_I
    if _is_int(rule):
        return lambda rule, S: S


def _learn(rule, i, w):
    """One component of the learnt weights: ``beta np.minimum(I, w) + (1 - beta) w`` (float), ``min(I, w)``."""


@overload(_learn, inline="always")
def _ov_learn(rule, i, w):
    if _is_float(rule):
        return lambda rule, i, w: rule.beta * _nmin(i, w) + (1.0 - rule.beta) * w
    if _is_int(rule):
        return lambda rule, i, w: min(i, w)


# -- the search, once --------------------------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def _sort_by_choice(rule, idx, T, S, N):
    """``idx`` in search order: a stable merge sort by :func:`_precedes`."""
    n = len(idx)
    src = idx.copy()
    dst = np.empty_like(src)
    width = 1
    while width < n:
        for lo in range(0, n, 2 * width):
            mid = min(lo + width, n)
            hi = min(lo + 2 * width, n)
            a, b, o = lo, mid, lo
            while a < mid and b < hi:
                ja, jb = src[a], src[b]
                if _precedes(rule, T[jb], S[jb], N[jb], T[ja], S[ja], N[ja]):
                    dst[o] = jb
                    b += 1
                else:
                    dst[o] = ja
                    a += 1
                o += 1
            while a < mid:
                dst[o] = src[a]
                a += 1
                o += 1
            while b < hi:
                dst[o] = src[b]
                b += 1
                o += 1
        src, dst = dst, src
        width *= 2
    return src


@njit(cache=True, error_model="numpy")
def _search(rule, n, T, S, N, labels, label, visited):
    """:func:`famnn.model.sfam.resonance_search` with the candidates in search order: the category, or -1."""
    threshold = rule.baseline
    for j in range(n):
        visited[j] = False
    for _ in range(min(n, LAZY_VISITS)):
        best = -1
        for j in range(n):  # the next candidate: the first one that no other unvisited one precedes
            if not visited[j] and (best < 0 or _precedes(rule, T[j], S[j], N[j], T[best], S[best], N[best])):
                best = j
        visited[best] = True
        m = _match(rule, S[best])
        if m < threshold:
            continue
        if labels[best] == label:
            return best
        threshold = m + rule.step  # match tracking
    if n <= LAZY_VISITS:
        return -1
    rest = np.empty(n - LAZY_VISITS, np.int64)
    k = 0
    for j in range(n):
        if not visited[j]:
            rest[k] = j
            k += 1
    for J in _sort_by_choice(rule, rest, T, S, N):
        m = _match(rule, S[J])
        if m < threshold:
            continue
        if labels[J] == label:
            return J
        threshold = m + rule.step
    return -1


@njit(cache=True, error_model="numpy")
def learn_epochs(weights, labels, I_all, y, rule, epochs, until_stable, capacity, n_classes, record):
    """:func:`famnn.model.sfam.learn_epochs` (with ``learn_sample``), compiled for one rule.

    Parameters
    ----------
    weights, labels : (n, 2M) array of the rule's dtype, (n,) int64 array
        The categories learnt so far (not changed).
    I_all, y : (k, 2M) array, (k,) int64 array
        The complement-coded samples and their classes.
    rule : FloatRule or IntRule
    epochs : int
    until_stable : bool
    capacity, n_classes : int, -1 for none
    record : bool, whether to fill the history

    Returns
    -------
    (weights, labels, epochs_run, refused, history)
        The new categories, the passes run, the refused samples, and ``history``, a
        ``(passes * k, 3)`` int64 array of ``(sample, category, created)`` (empty without ``record``).
    """
    n = len(weights)
    D = I_all.shape[1]
    size = capacity if capacity >= 0 else max(2 * n, 16)
    W = np.empty((size, D), weights.dtype)
    L = np.empty(size, np.int64)
    N = np.empty(size, weights.dtype)  # |w_j|, recomputed whenever row j changes
    for j in range(n):
        W[j] = weights[j]
        L[j] = labels[j]
        N[j] = _sum(rule, W[j])
    S = np.empty(size, weights.dtype)
    T = np.empty(size)
    visited = np.empty(size, np.bool_)
    history = np.empty((epochs * len(I_all) if record else 0, 3), np.int64)
    h = 0
    run = refused = 0
    for _ in range(epochs):
        changed = False
        for k in range(len(I_all)):
            I = I_all[k]
            label = y[k]
            created = False
            J = -1
            if n_classes < 0 or 1 <= label <= n_classes:
                if capacity < 0 and n == len(W):  # no capacity limit: make room before the sample may need it
                    size = 2 * len(W)
                    W2 = np.empty((size, D), W.dtype)
                    W2[:n] = W[:n]
                    W = W2
                    L2 = np.empty(size, np.int64)
                    L2[:n] = L[:n]
                    L = L2
                    N2 = np.empty(size, N.dtype)
                    N2[:n] = N[:n]
                    N = N2
                    S = np.empty(size, S.dtype)
                    T = np.empty(size)
                    visited = np.empty(size, np.bool_)
                if n:
                    for j in range(n):
                        S[j] = _min_sum(rule, I, W[j])
                        T[j] = _choice(rule, S[j], N[j])
                    J = _search(rule, n, T, S, N, L, label, visited)
                if J >= 0:
                    w = W[J]
                    moved = False
                    for c in range(D):
                        new = _learn(rule, I[c], w[c])
                        moved |= new != w[c]
                        w[c] = new
                    if moved:
                        N[J] = _sum(rule, w)
                        changed = True
                elif n < len(W):
                    W[n] = I
                    L[n] = label
                    N[n] = _sum(rule, W[n])
                    J = n
                    n += 1
                    created = changed = True
            if J < 0:
                refused += 1
            if record:
                history[h, 0] = k
                history[h, 1] = J
                history[h, 2] = created
                h += 1
        run += 1
        if until_stable and not changed:
            break
    return W[:n].copy(), L[:n].copy(), run, refused, history[:h].copy()


# -- the winner scan of explain, once ----------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def explain(X, weights, norms, labels, rule, top, want_all):
    """The winner of every row of ``X``: ``SFAM.explain`` (float rule) or ``IntSFAM.explain`` (integer rule).

    Parameters
    ----------
    X : (n, M) array, inputs in the rule's units (not complement coded)
    weights, norms, labels : (C, 2M), (C,), (C,) arrays: the categories and the norms the choice uses
    rule : FloatRule or IntRule
    top : the complement coding's 1.0 (float) or Q (integer): ``I = [x, top - x]``
    want_all : bool; when False only ``labels`` is filled, and the other outputs are empty

    Returns
    -------
    (labels, category, T, S, N, unfamiliar)
        Per row, the winner's class and index, its choice ``T`` (float rule; 0.0 for the integer
        rule), ``S = |I ^ w|`` and norm, and whether its match fails the rule's baseline vigilance.

    Notes
    -----
    The categories are scanned in index order and a candidate replaces the best so far when it
    :func:`_beats` it, so that ties go to the lowest index. Per sample and category the arithmetic
    is the numpy code's; only the loops are interchanged (categories outside, a block of
    :data:`BLOCK` samples inside) so that the samples of a block run in SIMD lanes.
    """
    n, M = X.shape
    C, D = weights.shape
    lab = np.empty(n, labels.dtype)
    m_all = n if want_all else 0
    cat = np.empty(m_all, np.int64)
    T_out = np.empty(m_all)
    S_out = np.empty(m_all, weights.dtype)
    N_out = np.empty(m_all, norms.dtype)
    unf = np.empty(m_all, np.bool_)
    B = max(1, min(BLOCK, n))
    It = np.empty((D, B), X.dtype)
    Sj = np.empty(B, weights.dtype)
    bT = np.empty(B)
    bS = np.empty(B, weights.dtype)
    bN = np.empty(B, norms.dtype)
    bJ = np.empty(B, np.int64)
    for s0 in range(0, n, B):
        nb = min(B, n - s0)
        for k in range(M):
            for b in range(nb):
                x = X[s0 + b, k]
                It[k, b] = x
                It[M + k, b] = top - x
        for j in range(C):
            _lane_min_sums(rule, It, weights[j], Sj, nb)
            Nj = norms[j]
            for b in range(nb):
                t = _choice(rule, Sj[b], Nj)
                if j == 0 or _beats(rule, t, Sj[b], Nj, bT[b], bS[b], bN[b]):
                    bT[b] = t
                    bS[b] = Sj[b]
                    bN[b] = Nj
                    bJ[b] = j
        for b in range(nb):
            lab[s0 + b] = labels[bJ[b]]
        if want_all:
            for b in range(nb):
                cat[s0 + b] = bJ[b]
                T_out[s0 + b] = bT[b]
                S_out[s0 + b] = bS[b]
                N_out[s0 + b] = bN[b]
                unf[s0 + b] = _match(rule, bS[b]) < rule.baseline
    return lab, cat, T_out, S_out, N_out, unf


@njit(cache=True, error_model="numpy")
def int_explain_checked(X, weights, norms, labels, rule, top, want_all):
    """:func:`explain` for the integer rule, with ``IntSFAM.explain``'s per-call checks in the same call.

    One compiled call instead of a numpy pass per check (issue 15: on 150 samples a call's fixed
    cost dominated the integer prediction).

    Parameters
    ----------
    X : (n, M) int64 array, codes (not complement coded); their range is checked here
    weights, labels : (C, 2M) and (C,) int64 arrays
    norms : (C,) int64 array, the norms the choice uses; empty: the sums of the weights' rows
    rule, top, want_all : as in :func:`explain`

    Returns
    -------
    (status, labels, category, T, S, N, unfamiliar)
        ``status`` 0: the outputs of :func:`explain`. 1: a code of ``X`` lies outside ``[0, top]``.
        2: a cross product might not fit in 64 bits (:func:`int_ready` over the weights, the norms
        and ``top``, at the width ``2M``) or the weights are not ``2M`` wide. On 1 and 2 nothing is
        computed and the outputs have no rows: the caller raises its error or runs the numpy code.
    """
    n, M = X.shape
    C, D = weights.shape
    status = 0
    for i in range(n):
        for k in range(M):
            x = X[i, k]
            if x < 0 or x > top:
                status = 1
    if norms.shape[0] == 0:
        N = np.empty(C, weights.dtype)
        for j in range(C):
            N[j] = _sum(rule, weights[j])
    else:
        N = norms
    # int_ready: (width * max |a|)^2 < 2^62, i.e. width * max |a| < 2^31, without overflowing int64
    big = top < -(2**31) or top > 2**31 or D != 2 * M or len(N) != C or len(labels) != C
    for j in range(C):
        for k in range(D):
            if weights[j, k] < -(2**31) or weights[j, k] > 2**31:
                big = True
        if N[j] < -(2**31) or N[j] > 2**31:
            big = True
    if not big:
        m = abs(top)
        for j in range(C):
            m = max(m, abs(N[j]))
            for k in range(D):
                m = max(m, abs(weights[j, k]))
        big = D * m >= 2**31
    if status == 0 and big:
        status = 2
    if status:
        return (status,) + explain(X[:0], weights[:0], N[:0], labels[:0], rule, top, want_all)
    return (0,) + explain(X, weights, N, labels, rule, top, want_all)


@njit(cache=True, error_model="numpy")
def float_explain_checked(X, weights, labels, rule, want_all):
    """:func:`explain` for the float rule, with ``SFAM.explain``'s per-call checks in the same call.

    ``X`` (n, M) float64 inputs, checked finite and in [0, 1] here; ``weights`` (C, 2M) float64,
    whose norms are summed here as numpy sums a row (:func:`_sum`). Returns ``(status, labels,
    category, T, S, N, unfamiliar)``: ``status`` 0, the outputs of :func:`explain`; 1, an input is
    not finite or not in [0, 1]; 2, the kernel would not reproduce numpy (a NaN weight, rows wider
    than :data:`MAX_WIDTH`, or weights not ``2M`` wide). On 1 and 2 the outputs have no rows.
    """
    n, M = X.shape
    C, D = weights.shape
    status = 0
    for i in range(n):
        for k in range(M):
            x = X[i, k]
            if not (0.0 <= x <= 1.0):  # NaN fails both
                status = 1
    big = D > MAX_WIDTH or D != 2 * M or len(labels) != C
    for j in range(C):
        for k in range(D):
            if np.isnan(weights[j, k]):
                big = True
    if status == 0 and big:
        status = 2
    N = np.empty(C if status == 0 else 0)
    if status:
        return (status,) + explain(X[:0], weights[:0], N, labels[:0], rule, 1.0, want_all)
    for j in range(C):
        N[j] = _sum(rule, weights[j])
    return (0,) + explain(X, weights, N, labels, rule, 1.0, want_all)


def warm_up() -> None:
    """Compile every kernel for both rules (or load them from the cache), on a few samples."""
    X = np.array([[0.25, 0.5], [0.75, 0.5], [0.25, 0.5]])
    y = np.array([1, 2, 1], dtype=np.int64)
    for rule, Xr, top in (
        (FloatRule(0.5, 1e-4, 1e-7, 1.0, 2.0), X, 1.0),
        (IntRule(2, 1), np.rint(X * 4).astype(np.int64), 4),
    ):
        I_all = np.concatenate([Xr, top - Xr], axis=1)
        W, L, *_ = learn_epochs(I_all[:0], y[:0], I_all, y, rule, 1, False, -1, -1, True)
        explain(Xr, W, W.sum(axis=1), L, rule, top, True)
        for want_all in (True, False):
            if isinstance(rule, IntRule):
                int_explain_checked(Xr, W, W.sum(axis=1)[:0], L, rule, top, want_all)
                int_explain_checked(Xr, W, W.sum(axis=1), L, rule, top, want_all)
            else:
                float_explain_checked(Xr, W, L, rule, want_all)


if __name__ == "__main__":  # python -m famnn.model.kernels: fill numba's cache (make venv does)
    warm_up()
