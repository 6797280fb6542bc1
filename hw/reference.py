"""What famnn_nav must output, from the fixed-point model: the reference of every HDL testbench."""

from __future__ import annotations

import numpy as np

from famnn.model.noise import LFSRNoise

OUT_FIELDS = ("action", "t_class", "o_class", "stop", "unfamiliar_t", "unfamiliar_o")
ROW_COLUMNS = OUT_FIELDS + tuple(f"a[{k}]" for k in range(5)) + tuple(f"noise[{k}]" for k in range(5))


def expected_rows(fixed, XT, XO, seed: int, n_int=None) -> np.ndarray:
    """(n, 16) integers: OUT_FIELDS, then a[0..4] and noise[0..4], for codes XT, XO.

    The noise is the LFSR's from ``seed`` (the design's reset state) unless ``n_int`` is given.
    """
    if n_int is None:
        n_int = LFSRNoise(seed=seed, bits=fixed.spec.noise_bits).draw_ints(len(XT))
    r = fixed.decide_codes(np.asarray(XT), np.asarray(XO), n_int)
    return np.column_stack([getattr(r, f) for f in OUT_FIELDS] + [r.A, n_int]).astype(np.int64).reshape(len(XT), 16)


def first_mismatch(got: np.ndarray, want: np.ndarray) -> str | None:
    """A readable description of the first row where ``got`` differs from ``want``, or None."""
    if got.shape != want.shape:
        return f"shape {got.shape} != expected {want.shape}"
    bad = np.flatnonzero((got != want).any(axis=1))
    if not len(bad):
        return None
    i = int(bad[0])
    cols = [f"{c}: got {got[i, k]}, want {want[i, k]}" for k, c in enumerate(ROW_COLUMNS) if got[i, k] != want[i, k]]
    return f"{len(bad)} of {len(want)} decisions differ; first at vector {i}: " + "; ".join(cols)
