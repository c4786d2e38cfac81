"""Initial (pilot) bandwidths for the mean shift of thesis 4.1.2 / 4.2.2.

Two plug-in rules, both for a Gaussian kernel and one scalar bandwidth in the latent space:

* :func:`normal_reference_bandwidth` (default): the zero-stage plug-in rule that plugs the
  normal density into the AMISE-optimal bandwidth (Silverman 1986, eq 4.14).
* :func:`sheather_jones_bandwidth`: the "solve-the-equation" plug-in of Sheather & Jones (1991)
  per latent axis, combined by the geometric mean. Density-optimal, and measured too small for
  counting modes (measured: 227 modes for 5 true clusters; docs/architecture.md), so it is an option only.

Both run in well under a millisecond to a few milliseconds on 8,538 rows: the pairwise sums of
Sheather-Jones are evaluated on linearly binned data by FFT convolution.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import brentq
from scipy.signal import fftconvolve

_SQRT_2PI = np.sqrt(2.0 * np.pi)


def _as_2d(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or len(x) < 2:
        raise ValueError(f"bandwidth needs (N, d) data with N >= 2, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("bandwidth: the data contain NaN or infinite values")
    return x


def normal_reference_bandwidth(x: np.ndarray) -> float:
    """Normal-reference bandwidth ``h = sigma (4 / ((d + 2) N))^(1 / (d + 4))`` (data units).

    ``sigma`` is the root mean of the per-axis variances (one isotropic kernel).
    """
    x = _as_2d(x)
    n, d = x.shape
    sigma = float(np.sqrt(np.mean(x.var(axis=0, ddof=1))))
    if sigma <= 0:
        raise ValueError("bandwidth: the data have zero variance")
    return sigma * (4.0 / ((d + 2.0) * n)) ** (1.0 / (d + 4.0))


def _binned_pair_sum(counts: np.ndarray, delta: float, g: float, order: int) -> float:
    """sum_{i != j} phi^(order)((x_i - x_j) / g) on binned data (order 4 or 6)."""
    m = len(counts)
    lags = np.arange(-(m - 1), m) * (delta / g)
    phi = np.exp(-0.5 * lags**2) / _SQRT_2PI
    if order == 4:
        kern = (lags**4 - 6 * lags**2 + 3) * phi
        k0 = 3.0 / _SQRT_2PI
    else:
        kern = (lags**6 - 15 * lags**4 + 45 * lags**2 - 15) * phi
        k0 = -15.0 / _SQRT_2PI
    conv = fftconvolve(counts, kern, mode="valid")  # length m: lags aligned to bins
    total = float(counts @ conv)
    return total - float(counts.sum()) * k0


def _sheather_jones_1d(x: np.ndarray, n_bins: int = 1024) -> float:
    n = len(x)
    lo, hi = float(x.min()), float(x.max())
    if hi <= lo:
        raise ValueError("bandwidth: an axis has zero variance")
    span = hi - lo
    lo, hi = lo - 0.05 * span, hi + 0.05 * span
    delta = (hi - lo) / (n_bins - 1)
    pos = (x - lo) / delta
    i0 = np.floor(pos).astype(int).clip(0, n_bins - 2)
    w1 = pos - i0
    counts = np.bincount(i0, weights=1 - w1, minlength=n_bins) + np.bincount(
        i0 + 1, weights=w1, minlength=n_bins)
    q75, q25 = np.percentile(x, [75, 25])
    lam = q75 - q25
    if lam <= 0:
        lam = float(np.std(x, ddof=1)) * 1.349
    a = 0.920 * lam * n ** (-1.0 / 7.0)
    b = 0.912 * lam * n ** (-1.0 / 9.0)
    nn = n * (n - 1.0)
    s_a = _binned_pair_sum(counts, delta, a, 4) / (nn * a**5)
    t_b = -_binned_pair_sum(counts, delta, b, 6) / (nn * b**7)
    ratio = abs(s_a / t_b)
    rk = 1.0 / (2.0 * np.sqrt(np.pi))

    def eq(h: float) -> float:
        g = 1.357 * ratio ** (1.0 / 7.0) * h ** (5.0 / 7.0)
        psi4 = _binned_pair_sum(counts, delta, g, 4) / (nn * g**5)
        return h - (rk / (n * abs(psi4))) ** 0.2

    h_nr = 1.06 * min(np.std(x, ddof=1), lam / 1.349) * n ** (-0.2)
    lo_h, hi_h = h_nr * 1e-2, h_nr * 4.0
    try:
        return float(brentq(eq, lo_h, hi_h, xtol=1e-6 * h_nr))
    except ValueError:
        return float(h_nr)


def sheather_jones_bandwidth(x: np.ndarray) -> float:
    """Sheather-Jones solve-the-equation bandwidth per axis, geometric mean over axes (data units)."""
    x = _as_2d(x)
    hs = [_sheather_jones_1d(x[:, k]) for k in range(x.shape[1])]
    return float(np.exp(np.mean(np.log(hs))))


def initial_bandwidth(x: np.ndarray, method: str = "normal_reference") -> float:
    """The pilot bandwidth ``h_o`` of eq 4.5 by ``method`` (``normal_reference`` or ``sheather_jones``)."""
    if method == "normal_reference":
        return normal_reference_bandwidth(x)
    if method == "sheather_jones":
        return sheather_jones_bandwidth(x)
    raise ValueError(f"bandwidth method = {method!r}: must be 'normal_reference' or 'sheather_jones'")
