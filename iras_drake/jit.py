"""Compiled per-step kernels (numba): the project's one way to compile a numeric function.

The loops call a few laws at every plant step (1 kHz in the 3.4.1 loop, 500 Hz in the training
loop) on 10-vectors, where each numpy call costs 0.3-0.6 us whatever it computes: a law of a
dozen ufuncs spends most of its time in call overhead. :func:`kernel` compiles a plain-Python
loop over the joints instead (numba's ``njit``: IEEE arithmetic as written, no fast-math, so no
contraction into fused multiply-adds; division by zero gives inf / NaN as numpy's does), cached
on disk beside the module (the first call in a fresh checkout compiles it, about 0.3-1 s; later
processes load it). A compiled call with a handful of array arguments costs 0.3-0.7 us here.
Kernels keep numpy's semantics where the readable law relies on them: :func:`npmax` /
:func:`npmin` are ``np.maximum`` / ``np.minimum`` of two scalars (NaN propagates; of two equal
values, signed zeros included, the second); transcendental functions whose numpy and libm
results differ in the last bit on this machine (``np.exp`` is numpy's own SIMD code) stay
numpy calls outside the kernels, so every kernel is bit for bit the numpy law it replaces
(``tests/test_speed_laws.py``). The one kernel that replaces Drake's arithmetic rather than a
numpy law, the trainer's gravity and mass-matrix diagonal (``trainer/dynamics.py``), equals
Drake's numbers within rounding instead.
"""

from __future__ import annotations

from numba import njit

__all__ = ["KERNELS", "kernel", "npmax", "npmin"]

#: Every kernel of the package (for checks: which signatures have been compiled).
KERNELS: list = []


def kernel(fn):
    """``fn`` compiled (numba ``njit``, cached on disk, IEEE arithmetic, numpy's error model)."""
    k = njit(cache=True, fastmath=False, error_model="numpy")(fn)
    KERNELS.append(k)
    return k


@kernel
def npmax(a: float, b: float) -> float:
    """``np.maximum(a, b)`` of two floats."""
    return a if (a > b or a != a) else b


@kernel
def npmin(a: float, b: float) -> float:
    """``np.minimum(a, b)`` of two floats."""
    return a if (a < b or a != a) else b
