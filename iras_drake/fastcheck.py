"""Whole-array tests for the per-step callbacks: the same truth values as ``ndarray.all()``,
``ndarray.any()`` and ``np.isfinite(x).all()``, through ``np.count_nonzero`` (about 0.2 us on a
10-vector against 0.6-0.7 us for the ``.all()`` / ``.any()`` reductions, 1.6-2.2 us for ``np.all``
/ ``np.any``; docs/architecture.md "Speed and rates"). NaN counts as nonzero, as in ``.any()``."""

from __future__ import annotations

import numpy as np


def every(b: np.ndarray) -> bool:
    """``b.all()`` for an array ``b`` (bool or numbers)."""
    return np.count_nonzero(b) == b.size


def some(b: np.ndarray) -> bool:
    """``b.any()`` for an array ``b`` (bool or numbers: NaN is nonzero)."""
    return np.count_nonzero(b) != 0


def all_finite(x: np.ndarray) -> bool:
    """``np.isfinite(x).all()`` for an array ``x``."""
    return np.count_nonzero(np.isfinite(x)) == x.size


__all__ = ["all_finite", "every", "some"]
